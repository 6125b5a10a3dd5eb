"""The one batched simulator behind every environment view.

State arrays carry a leading batch axis B (B scenarios simulated by one numpy expression per quantity). All the
randomness an episode needs (jitter, tasks, random-move actions, sampled fading) is drawn from the episode's
own generator at reset, in a fixed order, onto per-episode "tapes"; a step only reads its slot's row. So B
batched scenarios give exactly the trajectories of B single environments seeded alike, and the schemes see
common random numbers (a jitter level scales the same standard-normal draws).

Slot order (docs/model.md): observe q^[n]; decide; communicate and compute at q[n] = q^[n] + dq[n]; fly
q^[n+1] = clip(q^[n] + d^[n]); draw dq[n+1] and the next tasks.

Why one file of about 560 lines: the core is one state machine (its arrays, their reset, the slot's step, its
observations and its saved state), and its invariants (the tape order, the lockstep, the slot order) must be read
together; the equations themselves live in ``marl_mec.model``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import fields
from typing import Any, NamedTuple, cast

import numpy as np
from numpy.typing import NDArray

from marl_mec import model
from marl_mec.config import ScenarioConfig
from marl_mec.type_aliases import Array


class Decisions(NamedTuple):
    """Raw actions in [0, 1] (already validated and clipped), batch first."""

    trajectory: Array  # (B, M, 3)
    cpu_weights: Array  # (B, M, K): UAV m's weights over all users (restricted to those it serves)
    alpha: Array  # (B, K)
    gamma: Array  # (B, K)


class SlotResult(NamedTuple):
    """One simulated slot, batch first; the fields are docs/info.md's ``info["slot"]`` keys (plus the reward)."""

    n: NDArray[np.int64]
    uav_planned: Array
    uav_actual: Array
    uav_next_planned: Array
    user_positions: Array
    task_bits: Array
    task_density: Array
    gamma: Array
    alpha: Array
    cpu_hz: Array
    association: NDArray[np.int64]
    rate_up: Array
    rate_relay: Array
    delay: Array
    compression_energy: Array
    offload_energy: Array
    user_energy: Array
    flight_energy: Array
    uav_energy: Array
    uav_energy_cumulative: Array
    speed_ok_probability: Array
    speed_violation: NDArray[np.bool_]
    penalty_delay: Array
    penalty_energy: Array
    penalty_jitter: Array
    penalty_separation: Array
    min_separation_m: Array
    energy_sum: Array
    reward: Array


SLOT_KEYS = tuple(k for k in SlotResult._fields if k != "reward")


class EpisodeStats(NamedTuple):
    """Totals of the episode that just ended, per batch element."""

    energy_j: Array
    deadline_violation_rate: Array
    outage_rate: Array
    battery_violation: NDArray[np.bool_]
    mean_speed_ok_probability: Array
    episode_return: Array
    length: NDArray[np.int64]

    def as_info(self) -> dict[str, np.ndarray]:
        """``info["episode_totals"]``'s keys (energy in J, rates, battery violation, mean P_ok, return, length),
        batched. (``info["episode"]`` belongs to Gymnasium's ``RecordEpisodeStatistics`` and SB3's ``Monitor``.)"""
        return {
            "energy_J": self.energy_j,
            "deadline_violation_rate": self.deadline_violation_rate,
            "outage_rate": self.outage_rate,
            "battery_violation": self.battery_violation,
            "mean_speed_ok_probability": self.mean_speed_ok_probability,
            "return": self.episode_return,
            "length": self.length,
        }


def _where_rows(mask: NDArray[np.bool_], yes: Array | float, no: Array) -> Array:
    """``yes`` in the rows of ``mask`` and ``no`` elsewhere (arrays batch first); no copy when all rows agree."""
    if mask.all():
        return np.broadcast_to(yes, no.shape).copy() if np.ndim(yes) == 0 else yes  # type: ignore[return-value]  # not 0-d: an array
    if not mask.any():
        return no
    return np.where(mask.reshape(-1, *([1] * (no.ndim - 1))), yes, no)


def user_layout(cfg: ScenarioConfig, rng: np.random.Generator) -> Array:
    """User positions w_k = [x_k, y_k, 0] drawn uniformly over the region, shape (K, 3)."""
    out = np.zeros((cfg.num_users, 3))
    out[:, 0] = rng.uniform(*cfg.region_x_m, size=cfg.num_users)
    out[:, 1] = rng.uniform(*cfg.region_y_m, size=cfg.num_users)
    return out


# Scenario values that may differ from row to row of one batch (a population's members): none changes a shape.
ROW_FIELDS = ("scheme", "jitter_std_m", "task_bits_range", "task_density_range", "layout_seed")


def check_rows(scenario: ScenarioConfig, rows: Sequence[ScenarioConfig]) -> None:
    """Rows of one batch may differ from ``scenario`` only in ``ROW_FIELDS``; a ``ValueError`` names the others."""
    for b, row in enumerate(rows):
        other = [
            f.name
            for f in fields(ScenarioConfig)
            if f.name not in ROW_FIELDS and getattr(row, f.name) != getattr(scenario, f.name)
        ]
        if other:
            raise ValueError(
                f"scenario rows: row {b} differs in {', '.join(other)}; rows of one batch may differ only "
                f"in {', '.join(ROW_FIELDS)}"
            )


class MecCore:
    """B copies of the scenario, stepped together; each row may carry its own scenario values (``rows``).

    :param scenario: the validated scenario configuration.
    :param batch_size: B, the number of scenarios simulated together.
    :param rows: B scenarios, one per row, differing from ``scenario`` only in ``ROW_FIELDS`` (scheme, jitter,
        task ranges, layout): the per-row parameters that let one call step a population's members (gymnax-style
        explicit parameters). ``None``: every row is ``scenario``.
    """

    def __init__(
        self, scenario: ScenarioConfig, batch_size: int = 1, rows: Sequence[ScenarioConfig] | None = None
    ) -> None:
        if batch_size < 1:
            raise ValueError(f"batch_size: {batch_size} must be >= 1")
        rows = [scenario] * batch_size if rows is None else list(rows)
        if len(rows) != batch_size:
            raise ValueError(f"rows: {len(rows)} scenarios for batch size {batch_size}")
        check_rows(scenario, rows)
        self.rows = rows
        c = self.cfg = scenario
        self.B, self.K, self.M, self.N = batch_size, c.num_users, c.num_uavs, c.num_slots
        self.box_lo = np.array([c.region_x_m[0], c.region_y_m[0], c.altitude_m[0]])
        self.box_hi = np.array([c.region_x_m[1], c.region_y_m[1], c.altitude_m[1]])
        self.box_span = self.box_hi - self.box_lo
        self.start = np.array(c.uav_start_m, dtype=float)  # (M, 3)
        self.bs = np.array(c.bs_position_m, dtype=float)
        self.max_step = c.max_step_m
        self.bits_lo, self.bits_hi = c.task_bits_range  # the base scenario's (what a planner of one row reads)
        self.dens_lo, self.dens_hi = c.task_density_range
        # Per-row values, shaped to broadcast against the slot-major tapes (N + 1, B, ...); the products are the
        # same floats a scalar would give, so a row equals a solo core of its scenario.
        col = lambda values: np.array(values, dtype=float)[None, :, None]  # noqa: E731
        self._world_std = col([r.world_jitter_std_m for r in rows])[..., None]  # (1, B, 1, 1)
        self._bits_lo, self._bits_span = (
            col([r.task_bits_range[0] for r in rows]),
            col([r.task_bits_range[1] - r.task_bits_range[0] for r in rows]),
        )
        self._dens_lo, self._dens_span = (
            col([r.task_density_range[0] for r in rows]),
            col([r.task_density_range[1] - r.task_density_range[0] for r in rows]),
        )
        model_std = np.array([r.modelled_jitter_std_m for r in rows])
        # P_ok per distinct modelled jitter (rows of one value in one call: the solo expression, row for row).
        self._std_groups = [(float(v), np.flatnonzero(model_std == v)) for v in np.unique(model_std)]
        safe = [
            model.max_safe_displacement(self.max_step, r.modelled_jitter_std_m, c.rho_trj)
            if r.scheme == "projection"
            else np.inf
            for r in rows
        ]
        self._limit = np.minimum(self.max_step, np.array(safe))[:, None]  # (B, 1): the radius actions are scaled onto
        self._random_move = np.array([r.scheme == "random_move" for r in rows])
        self._no_compression = np.array([r.scheme == "no_compression" for r in rows])
        self.sampled = c.fading == "sampled"
        self._propulsion = c.propulsion_params()
        self._link = dict(
            gain_ref=c.channel_gain_ref,
            noise_psd_w_per_hz=c.noise_psd_w_per_hz,
            path_loss_exponent=c.path_loss_exponent,
        )
        self._fading = (c.fading_b1, c.fading_b2, c.fading_c1, c.fading_c2)
        # the scenario's constants of model.task_costs, for every caller of it (the env, the reference's slot solver)
        self.cost_constants = dict(
            eps=c.compression_eps,
            user_cpu_hz=c.user_cpu_hz,
            bs_cpu_hz=c.bs_cpu_hz,
            kappa_user=c.kappa_user,
            kappa_uav=c.kappa_uav,
            user_tx_power_w=c.user_tx_power_w,
            uav_tx_power_w=c.uav_tx_power_w,
        )
        self._bw = c.user_bandwidth_hz
        B, K, M, N = self.B, self.K, self.M, self.N
        self.nodes = np.empty((B, K + 1, 3))  # users, then the BS: every link in one array
        layouts = {seed: user_layout(c, np.random.default_rng(seed)) for seed in {r.layout_seed for r in rows}}
        for b, r in enumerate(rows):
            self.nodes[b, :K] = layouts[r.layout_seed]
        self.nodes[:, K] = self.bs
        self._node_tx_power = np.array([c.user_tx_power_w] * K + [c.uav_tx_power_w])[:, None]
        self._slot_index = np.repeat(np.arange(N + 1)[:, None], B, axis=1)
        self._ones_k = np.ones((1, K))
        self._violation_sq = (self.max_step * (1.0 + 1e-9)) ** 2  # rounding on the ball's surface is no outage
        self._diag = (
            float(np.linalg.norm(self.box_span[:2]) ** 2 + self.box_hi[2] ** 2) ** 0.5
        )  # user obs' distance scale
        self.action_index = self.group_action_index()
        self._ones_b, self._no_separation = np.ones(B), np.full(B, np.inf)  # M = 1: no pair, P_sep = 1
        self._self_pair = np.where(np.eye(M, dtype=bool), np.inf, 0.0)
        # Tapes are slot-major, (N + 1, B, ...), so that a slot's row is a cheap view.
        self.tape_jitter = np.zeros((N + 1, B, M, 3))
        self.tape_bits = np.zeros((N + 1, B, K))
        self.tape_density = np.zeros((N + 1, B, K))
        self.tape_move = np.zeros((N, B, M, 3))
        self.tape_fading = np.zeros((N, B, K * M + M, 2)) if self.sampled else None
        self.reset([np.random.default_rng(0) for _ in range(B)])
        self.n = self.N  # not started: step() refuses until reset()

    # ----------------------------------------------------------------------------------------- reset
    def reset(self, rngs: list[np.random.Generator]) -> None:
        """Start new episodes in every batch element, element ``b`` drawing from ``rngs[b]``.

        The batch runs in lockstep (every episode has N slots), so all elements start together. The order of the
        draws below is part of the API: it is what makes B batched scenarios equal B single ones.
        """
        if len(rngs) != self.B:
            raise ValueError(f"rngs: {len(rngs)} generators for batch size {self.B}")
        c, K, M, N = self.cfg, self.K, self.M, self.N
        if c.randomize_layout:
            self.nodes = self.nodes.copy()  # earlier slots' infos keep their layout
        for b, rng in enumerate(rngs):
            if c.randomize_layout:
                self.nodes[b, :K] = user_layout(c, rng)
            self.tape_jitter[:, b] = rng.standard_normal((N + 1, M, 3))
            self.tape_bits[:, b] = rng.random((N + 1, K))
            self.tape_density[:, b] = rng.random((N + 1, K))
            self.tape_move[:, b] = rng.random((N, M, 3))
            if self.tape_fading is not None:
                self.tape_fading[:, b] = rng.standard_normal((N, K * M + M, 2))
        self._scale_tapes()
        self.planned = np.broadcast_to(self.start, (self.B, M, 3)).copy()
        self.energy_cum = np.zeros((self.B, M))
        self.n = 0
        self._episode: list[SlotResult] = []

    def _scale_tapes(self) -> None:
        """The episode's jitter (m), task sizes (bit) and densities (cycles/bit) from its uniform/normal tapes."""
        self.jitter = self._world_std * self.tape_jitter
        self.bits = self._bits_lo + self._bits_span * self.tape_bits
        self.density = self._dens_lo + self._dens_span * self.tape_density

    # ------------------------------------------------------------------------------------ state
    _STATE_ARRAYS = (
        "nodes",
        "tape_jitter",
        "tape_bits",
        "tape_density",
        "tape_move",
        "tape_fading",
        "planned",
        "energy_cum",
    )

    def state_dict(self) -> dict[str, Any]:
        """The episodes in flight as plain data (arrays, ints): enough to continue them bit for bit.

        Tapes, positions, cumulative energy, the slot index and the slots simulated so far (for the episode
        totals), stacked per field. No object is pickled, so a checkpoint holding this is data only.
        """
        out: dict[str, Any] = {"batch_size": self.B, "shape": (self.K, self.M, self.N), "n": self.n}
        out |= {k: None if getattr(self, k) is None else getattr(self, k).copy() for k in self._STATE_ARRAYS}
        slots = self._episode
        out["episode"] = {f: np.stack([getattr(s, f) for s in slots]) for f in SlotResult._fields} if slots else {}
        return out

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore ``state_dict()``'s output; raises ``ValueError`` (changing nothing) when it does not fit."""
        want = (self.B, (self.K, self.M, self.N))
        got = (state.get("batch_size"), tuple(state.get("shape", ())))
        if got != want:
            raise ValueError(f"env state: batch size and (K, M, N) are {got}, this env has {want}")
        arrays = {}
        for k in self._STATE_ARRAYS:
            mine, theirs = getattr(self, k), cast(Any, state.get(k))
            if (mine is None) != (theirs is None) or (mine is not None and np.shape(theirs) != mine.shape):
                raise ValueError(f"env state: {k} has shape {np.shape(theirs)}, expected {np.shape(mine)}")
            arrays[k] = None if theirs is None else np.array(theirs, dtype=mine.dtype)
        n = int(state["n"])
        episode = state["episode"]
        if not 0 <= n <= self.N or (n and (set(episode) != set(SlotResult._fields) or len(episode["n"]) != n)):
            raise ValueError(
                f"env state: slot {n} of {self.N} does not match the {len(episode.get('n', ()))} slots recorded"
            )
        slots = [SlotResult(*(np.asarray(episode[f][i]) for f in SlotResult._fields)) for i in range(n)]
        for k, v in arrays.items():
            setattr(self, k, v)
        self._scale_tapes()
        self.n, self._episode = n, slots

    # -------------------------------------------------------------------------------------- observe
    @property
    def users(self) -> Array:
        """User positions w_k, (B, K, 3)."""
        return self.nodes[:, : self.K]

    @property
    def state_dim(self) -> int:
        """Size of ``observe_state`` without the slot index: 3M + M + 2K (+ 2K user positions)."""
        return 4 * self.M + 2 * self.K + (2 * self.K if self.cfg.randomize_layout else 0)

    def observe_state(self, with_slot: bool) -> Array:
        """The paper's state scaled to [0, 1], (B, state_dim (+1)): q^, battery left, D_k, C_k, [w_k], [n/N]."""
        B, M, K = self.B, self.M, self.K
        out = np.empty((B, self.state_dim + with_slot))
        out[:, : 3 * M] = ((self.planned - self.box_lo) / self.box_span).reshape(B, 3 * M)
        battery = self.cfg.uav_battery_j
        out[:, 3 * M : 4 * M] = np.maximum(battery - self.energy_cum, 0.0) / battery
        i = 4 * M
        out[:, i : i + K] = self.tape_bits[self.n]
        out[:, i + K : i + 2 * K] = self.tape_density[self.n]
        if self.cfg.randomize_layout:
            out[:, i + 2 * K : i + 4 * K] = ((self.users[..., :2] - self.box_lo[:2]) / self.box_span[:2]).reshape(
                B, 2 * K
            )
        if with_slot:
            out[:, -1] = self.n / self.N
        return out

    @property
    def user_obs_dim(self) -> int:
        """A user's observation: D_k, C_k, its (x, y), every UAV's planned q^ (3M), distance to its UAV, n/N."""
        return 2 + 2 + 3 * self.M + 1 + 1

    @property
    def uav_obs_dim(self) -> int:
        """A UAV's observation: the global state with the slot index, then (M > 1) its one-hot index."""
        return self.state_dim + 1 + (self.M if self.M > 1 else 0)

    def observe_groups(self, state: Array | None = None) -> tuple[Array, Array]:
        """Every agent's own observation, batched by group: UAVs (B, M, uav_obs_dim), users (B, K, user_obs_dim).

        :param state: ``observe_state(with_slot=True)`` when the caller has it already.
        """
        B, K, M = self.B, self.K, self.M
        s = self.observe_state(with_slot=True) if state is None else state
        uavs = np.repeat(s[:, None, :], M, axis=1)  # a writable array: agents' observations are theirs to keep
        if M > 1:
            uavs = np.concatenate([uavs, np.broadcast_to(np.eye(M), (B, M, M))], axis=-1)
        users = self.nodes[:, :K]
        planned = self.planned  # (B, M, 3)
        diff = users[:, :, None, :] - planned[:, None, :, :]
        dist = np.sqrt(np.add.reduce(diff * diff, axis=-1))  # (B, K, M)
        u = np.empty((B, K, self.user_obs_dim))
        u[..., 0] = self.tape_bits[self.n]
        u[..., 1] = self.tape_density[self.n]
        u[..., 2:4] = (users[..., :2] - self.box_lo[:2]) / self.box_span[:2]
        u[..., 4 : 4 + 3 * M] = s[:, None, : 3 * M]
        u[..., 4 + 3 * M] = np.minimum(dist.min(axis=-1) / self._diag, 1.0)
        u[..., 5 + 3 * M] = s[:, None, -1]
        return uavs, u

    OBSERVATIONS = ("state", "agents")

    def observation_dim(self, mode: str) -> int:
        """Width of ``observe(mode)``; a ``ValueError`` for a mode that is not one of ``OBSERVATIONS``."""
        if mode not in self.OBSERVATIONS:
            raise ValueError(f"observation: {mode!r} is not one of {self.OBSERVATIONS}")
        if mode == "state":
            return self.state_dim
        return self.state_dim + 1 + self.M * self.uav_obs_dim + self.K * self.user_obs_dim

    def observe(self, mode: str) -> Array:
        """(B, observation_dim(mode)): ``"state"``, the paper's MDP state; ``"agents"``, the joint observation of
        centralised training: the global state (with n/N), then every UAV's and every user's own observation,
        flattened, as ``agent_layout()`` places them."""
        if mode == "state":
            return self.observe_state(with_slot=False)
        state = self.observe_state(with_slot=True)
        uavs, users = self.observe_groups(state)
        return np.concatenate([state, uavs.reshape(self.B, -1), users.reshape(self.B, -1)], axis=1)

    def agent_layout(self) -> dict[str, Any]:
        """Where ``observe("agents")`` holds the state and each group's observations, and where each group's
        actions go in the flat joint action (plain data: ints and lists)."""
        K, M, S = self.K, self.M, self.state_dim + 1
        index = self.action_index
        return {
            "state_dim": S,
            "groups": {
                "uav": {
                    "n_agents": M,
                    "obs_dim": self.uav_obs_dim,
                    "act_dim": 3 + K,
                    "obs_offset": S,
                    "act_index": index["uav"].tolist(),
                    "indexed": M > 1,
                },  # the index is in the observation
                "user": {
                    "n_agents": K,
                    "obs_dim": self.user_obs_dim,
                    "act_dim": 2,
                    "obs_offset": S + M * self.uav_obs_dim,
                    "act_index": index["user"].tolist(),
                },
            },
        }

    # ------------------------------------------------------------------------------------------ step
    def map_decisions(self, d: Decisions, served: NDArray[np.bool_] | None = None) -> tuple[Array, Array, Array, Array]:
        """Raw [0, 1] actions -> (planned displacement (B, M, 3), CPU Hz (B, K), alpha, gamma) (docs/formulations.md).

        :param served: (B, K, M), user k served by UAV m (needed when M > 1): each UAV splits its own CPU over the
            users it serves by its own weights, equally when they are all zero.
        """
        c = self.cfg
        traj = _where_rows(self._random_move, self.tape_move[self.n], d.trajectory)
        disp = traj * (2.0 * self.max_step) - self.max_step
        norm = np.sqrt(np.add.reduce(disp * disp, axis=-1))
        disp *= (self._limit / np.maximum(norm, self._limit))[..., None]  # onto the ball of radius limit
        if self.M == 1:
            w = d.cpu_weights[:, 0]
            total = np.add.reduce(w, axis=-1, keepdims=True)
            if total.all():
                share = w / total
            else:  # an all-zero weight vector means an equal split
                share = np.where(total > 0.0, w / np.maximum(total, 1e-300), 1.0 / self.K)
        else:
            if served is None:
                raise ValueError("map_decisions: the association is needed to split the CPUs of several UAVs")
            w = np.einsum("bmk,bkm->bk", d.cpu_weights, served)  # each user's weight from its own UAV
            total = np.einsum("bk,bkm->bm", w, served)  # (B, M): each UAV's weights over the users it serves
            count = served.sum(axis=1)  # (B, M)
            total_k = np.einsum("bm,bkm->bk", total, served)
            count_k = np.einsum("bm,bkm->bk", count, served)
            share = np.where(total_k > 0.0, w / np.maximum(total_k, 1e-300), 1.0 / np.maximum(count_k, 1))
        gamma = _where_rows(self._no_compression, 1.0, d.gamma * (1.0 - c.gamma_min) + c.gamma_min)
        return disp, share * c.uav_cpu_hz, d.alpha, gamma

    def channel(self, uavs: Array, nodes: Array) -> tuple[Array, Array, Array]:
        """(distance, elevation sine, logistic channel power), each (X, K+1, M), from every node (K users, then the
        BS; ``nodes`` (X or 1, K+1, 3)) to every UAV at ``uavs`` (X, M, 3)."""
        diff = uavs[:, None, :, :] - nodes[:, :, None, :]  # (X, K+1, M, 3)
        dist = np.sqrt(np.add.reduce(diff * diff, axis=-1))
        u = model.elevation_sine(diff[..., 2], dist)
        return dist, u, model.logistic_fading(u, *self._fading)

    def link_rates(self, gain: Array, dist: Array) -> Array:
        """Rates (X, K+1, M) in bit/s of the users' uplinks and the UAV-BS links (the last node) for ``channel``'s
        channel powers and distances."""
        return model.link_rate(self._bw, self._node_tx_power, gain, dist, **self._link)

    def step(self, decisions: Decisions) -> SlotResult:
        """Simulate one slot for every batch element; returns its results and advances the state."""
        if self.n >= self.N:
            raise RuntimeError("the episodes are over; reset() first")
        c, n, B, K, M = self.cfg, self.n, self.B, self.K, self.M
        bits, dens = self.bits[n], self.density[n]
        planned = self.planned
        actual = planned + self.jitter[n]  # (B, M, 3)

        # Links node -> UAV m at the actual positions, nodes = K users then the BS, in one expression; each user
        # is served by its best UAV.
        dist, u, gain = self.channel(actual, self.nodes)
        if self.tape_fading is not None:
            # Sampled: a unit-mean Rician draw on top of the logistic mean power, so both modes agree on average.
            k_factor = model.rician_k_factor(u, c.rician_k_min_db, c.rician_k_max_db)
            gain = gain * model.rician_power(k_factor, self.tape_fading[n].reshape(B, K + 1, M, 2))
        rates = self.link_rates(gain, dist)  # (B, K+1, M)
        if M == 1:
            assoc = np.zeros((B, K), dtype=np.int64)
            served = None
            rate_up = rates[:, :K, 0]
            rate_relay = rates[:, K] * self._ones_k  # (B, K): every user relays over the one UAV-BS link
        else:  # every user is served by the UAV with its best uplink at the actual positions (docs/formulations.md#several-uavs)
            assoc = np.argmax(rates[:, :K], axis=-1)
            served = assoc[..., None] == np.arange(M)  # (B, K, M)
            rate_up = np.take_along_axis(rates[:, :K], assoc[..., None], axis=-1)[..., 0]
            rate_relay = np.take_along_axis(rates[:, K], assoc, axis=-1)  # over its own UAV's link to the BS
        disp, cpu_hz, alpha, gamma = self.map_decisions(decisions, served)

        costs = model.task_costs(
            task_bits=bits,
            task_density=dens,
            gamma=gamma,
            alpha=alpha,
            uav_cpu_hz=cpu_hz,
            rate_up=rate_up,
            rate_relay=rate_relay,
            **self.cost_constants,
        )

        # Flight: clip into the box; the commanded displacement is what was actually flown.
        nxt = np.minimum(np.maximum(planned + disp, self.box_lo), self.box_hi)
        cmd = nxt - planned
        v_h, v_v = model.flight_speeds(cmd, c.slot_s)
        e_fly = model.flight_energy(model.propulsion_power(v_h, v_v, **self._propulsion), c.slot_s)
        if M == 1:
            e_uav_sum = model.uav_slot_energy(costs.e_relay, costs.e_uav, e_fly[:, 0])[:, None]
        else:  # each UAV pays for the users it serves
            e_uav_sum = np.einsum("bk,bkm->bm", costs.e_relay + costs.e_uav, served) + e_fly  # type: ignore[arg-type]  # float by bool
        energy_cum = self.energy_cum + e_uav_sum
        cmd_norm = np.sqrt(np.add.reduce(cmd * cmd, axis=-1))
        if len(self._std_groups) == 1:
            p_ok = model.speed_ok_probability(cmd_norm, self.max_step, self._std_groups[0][0])
        else:
            p_ok = np.empty_like(cmd_norm)
            for std, at in self._std_groups:
                p_ok[at] = model.speed_ok_probability(cmd_norm[at], self.max_step, std)

        moved = (nxt + self.jitter[n + 1]) - actual
        violation = np.add.reduce(moved * moved, axis=-1) > self._violation_sq

        p_t = model.delay_penalty(costs.delay, c.deadline_s)
        p_e = model.energy_penalty(energy_cum, c.uav_battery_j)
        p_j = model.jitter_penalty(p_ok, c.rho_trj)
        if M == 1:
            p_e, p_j = p_e[:, 0], p_j[:, 0]
            sep, p_sep = self._no_separation, self._ones_b
        else:  # products over UAVs, and the separation of the closest pair at the actual positions
            p_e, p_j = np.prod(p_e, axis=-1), np.prod(p_j, axis=-1)
            gap = actual[:, :, None, :] - actual[:, None, :, :]
            pair = np.sqrt(np.add.reduce(gap * gap, axis=-1)) + self._self_pair  # (B, M, M), +inf on the diagonal
            sep = pair.min(axis=(1, 2))
            p_sep = model.separation_penalty(sep, c.min_separation_m)
        e_sum = np.add.reduce(costs.user_energy, axis=-1)
        r = model.reward(e_sum, p_t, p_e, p_j, c.reward_scale, p_sep)

        result = SlotResult(
            self._slot_index[n],
            planned,
            actual,
            nxt,
            self.users.copy(),
            bits,
            dens,
            gamma,
            alpha,
            cpu_hz,
            assoc,
            rate_up,
            rate_relay,
            costs.delay,
            costs.e_lr,
            costs.e_off,
            costs.user_energy,
            e_fly,
            e_uav_sum,
            energy_cum,
            p_ok,
            violation,
            p_t,
            p_e,
            p_j,
            p_sep,
            sep,
            e_sum,
            r,
        )

        self._episode.append(result)  # totals are summed once, at episode_stats()
        self.planned = nxt
        self.energy_cum = energy_cum
        self.n = n + 1
        return result

    @property
    def truncated(self) -> bool:
        return self.n >= self.N

    def episode_stats(self) -> EpisodeStats:
        """Totals over the slots simulated so far in each batch element's episode."""
        slots = self._episode
        if not slots:
            zeros = np.zeros(self.B)
            return EpisodeStats(zeros, zeros, zeros, np.zeros(self.B, bool), zeros, zeros, np.zeros(self.B, np.int64))
        n = len(slots)
        misses = sum(np.count_nonzero(s.delay > self.cfg.deadline_s, axis=-1) for s in slots)
        return EpisodeStats(
            energy_j=np.sum([s.energy_sum for s in slots], axis=0),
            deadline_violation_rate=np.asarray(misses / (n * self.K)),
            outage_rate=np.sum([s.speed_violation for s in slots], axis=(0, 2)) / (n * self.M),
            battery_violation=np.asarray((self.energy_cum > self.cfg.uav_battery_j).any(axis=-1)),
            mean_speed_ok_probability=np.sum([s.speed_ok_probability for s in slots], axis=(0, 2)) / (n * self.M),
            episode_return=np.sum([s.reward for s in slots], axis=0),
            length=np.full(self.B, n),
        )

    # --------------------------------------------------------------------------------------- helpers
    def split_flat_actions(self, flat: Array) -> Decisions:
        """(B, 3M + MK + 2K) in the flat order of docs/formulations.md (trajectories, each UAV's K weights, alpha, gamma) ->
        Decisions."""
        B, K, M = flat.shape[0], self.K, self.M
        t, w = 3 * M, 3 * M + M * K
        return Decisions(
            trajectory=flat[:, :t].reshape(B, M, 3),
            cpu_weights=flat[:, t:w].reshape(B, M, K),
            alpha=flat[:, w : w + K],
            gamma=flat[:, w + K : w + 2 * K],
        )

    @property
    def action_dim(self) -> int:
        """3M trajectory, M x K CPU weights, K alpha, K gamma (3K + 3 for one UAV)."""
        return 3 * self.M + self.M * self.K + 2 * self.K

    def group_action_index(self) -> dict[str, NDArray[np.int64]]:
        """Where each agent's action components go in the flat joint action (the flat order of docs/formulations.md).

        ``uav``: (M, 3 + K), UAV m's (3 trajectory, its K CPU weights); ``user``: (K, 2), user k's (gamma, alpha).
        The flat order stores alpha before gamma while a user acts (gamma, alpha): this map is the one place
        that knows it. ``flat[..., index[g]] = group_actions[g]`` scatters; ``flat[..., index[g]]`` gathers.
        """
        K, M = self.K, self.M
        t, w = 3 * M, 3 * M + M * K
        uav = np.empty((M, 3 + K), dtype=np.int64)
        for m in range(M):
            uav[m, :3] = np.arange(3 * m, 3 * m + 3)
            uav[m, 3:] = np.arange(t + m * K, t + (m + 1) * K)
        user = np.stack([w + K + np.arange(K), w + np.arange(K)], axis=1)
        return {"uav": uav, "user": user}

    def joint_from_groups(self, uav: Array, user: Array) -> Array:
        """Group actions (B, M, 3 + K) and (B, K, 2) -> the flat joint action (B, action_dim)."""
        flat = np.empty((uav.shape[0], self.action_dim))
        flat[:, self.action_index["uav"]] = uav
        flat[:, self.action_index["user"]] = user
        return flat


def group_observations(joint: Any, group: dict[str, Any]) -> Any:
    """One agent group's observations, ``(..., n_agents, obs_dim)``, out of joint observations ``(..., D)`` laid out
    as ``agent_layout()["groups"][name]`` says (``group``); numpy arrays and torch tensors alike."""
    n, d, off = group["n_agents"], group["obs_dim"], group["obs_offset"]
    return joint[..., off : off + n * d].reshape(*joint.shape[:-1], n, d)


def group_action_positions(group: dict[str, Any]) -> np.ndarray:
    """Where one agent group's actions, agent after agent, go in the flat joint action."""
    return np.asarray(group["act_index"], dtype=np.int64).ravel()
