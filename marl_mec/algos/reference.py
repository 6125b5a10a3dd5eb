"""The non-learning optimisation reference (docs/learners.md): every slot, direct optimisation of the
users' compression, the relay shares and the UAV's CPU split at the current position, and a one-step greedy flight
within the robust speed radius. Every learner's energy is stated as a ratio to it.

Per slot, with the rates fixed by the UAVs' planned positions (the jitter is zero-mean and unknown when acting):
- for a CPU share F of user k and a compression ratio gamma, the relay share that finishes first balances the UAV
  and the BS branches, ``alpha* = a / (a + b)`` with ``a = C D / F`` and ``b = gamma D / r_relay + C D / F_BS``;
  ``alpha`` and ``F`` change the user's delay only, never its energy (docs/model.md);
- user energy ``e_k(gamma)`` is convex in gamma; over a grid of gamma the cheapest one meeting the deadline gives
  ``V_k(F)`` (when none meets it, the one of least delay, ranked after every feasible choice);
- the CPU, in ``cpu_units`` equal units, goes to the users by an exact dynamic programme on ``sum_k V_k``.
The optimum is over these grids: a test holds it against a brute-force search of the same model. With several UAVs
each user is served by the UAV of its best uplink at the planned positions (the env's rule at the actual ones), and
the slot is one such problem per UAV, over the users it serves, on its own CPU and relay link.

Flight: among candidate displacements on a grid inside the ball of radius ``max_safe_displacement`` (the largest
step whose speed constraint holds with probability 1 - rho_trj), the one whose next planned position minimises the
users' energy for tasks of mean size and an equal CPU split, every user at its cheapest deadline-feasible gamma.
Several UAVs choose in turn (UAV m given the moves of UAVs before it and the positions of those after it), each
keeping ``safe_separation`` from the others (the planned distance at which the actual one stays above the minimum
separation with probability 1 - rho_trj) where a move can.

The policy reads only the observation (the paper's state) and the scenario it was built for (the user layout is
the scenario's fixed one).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from marl_mec import model
from marl_mec.algos.base import Reporter, RunClock
from marl_mec.config import ConfigError, ReferenceConfig, ScenarioConfig
from marl_mec.envs.actions import to_actions
from marl_mec.envs.core import MecCore
from marl_mec.type_aliases import Array, Operand

#: A slot's plan: float arrays (gamma, alpha, CPU Hz, predicted costs) and int ones (serving UAV, CPU units), (K,).
Plan = dict[str, NDArray[Any]]

# Infeasible choices rank after every feasible one: their score is this many joules plus their delay in seconds.
INFEASIBLE_J = 1e6


class ReferencePolicy:
    """Per-slot optimisation of (gamma, alpha, F_u) and a greedy robust flight, acting in the [0, 1] action box.

    :param scenario: the scenario it acts in (any number of UAVs, fixed user layout).
    :param cfg: the grid sizes of its searches.
    """

    def __init__(self, scenario: ScenarioConfig, cfg: ReferenceConfig | None = None) -> None:
        if scenario.randomize_layout:
            raise ConfigError(
                "scenario.randomize_layout: the reference plans for the scenario's fixed layout (allowed: false)"
            )
        self.cfg = cfg or ReferenceConfig()
        self.scenario = c = scenario
        self.core = core = MecCore(scenario)
        self.K = K = c.num_users
        self.M = c.num_uavs
        self.nodes = core.nodes[:1]  # (1, K+1, 3): users, then the BS
        if c.scheme == "no_compression":
            self.gammas = np.ones(1)
        else:
            self.gammas = np.linspace(c.gamma_min, 1.0, self.cfg.gamma_points)
        S = self.cfg.cpu_units
        self.units = np.arange(S + 1)
        self.radius = model.max_safe_displacement(c.max_step_m, c.modelled_jitter_std_m, c.rho_trj)
        p = self.cfg.move_points
        axis = np.linspace(-1.0, 1.0, p)
        grid = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3)
        grid = grid[np.sqrt((grid**2).sum(-1)) <= 1.0 + 1e-12]
        self.moves = np.unique(np.vstack([np.zeros((1, 3)), grid * self.radius]), axis=0)  # always includes hovering
        self.separation = model.safe_separation(c.min_separation_m, c.modelled_jitter_std_m, c.rho_trj)
        self.mean_bits = np.full(K, np.mean(c.task_bits_range))
        self.mean_density = np.full(K, np.mean(c.task_density_range))

    # ------------------------------------------------------------------------------------- one slot
    def rates(self, positions: Array) -> tuple[Array, Array]:
        """(uplink rates (P, K, M), UAV-BS rates (P, M)) for the UAVs' positions (P, M, 3), logistic channel power."""
        dist, _, gain = self.core.channel(positions, self.nodes)
        r = self.core.link_rates(gain, dist)  # (P, K+1, M)
        return r[:, : self.K], r[:, self.K]

    def serving(self, positions: Array) -> tuple[NDArray[np.int64], Array, Array]:
        """(each user's serving UAV (P, K), its uplink rate (P, K), its UAV's rate to the BS (P, K)) at the UAVs'
        positions (P, M, 3): every user is served by the UAV of its best uplink, as the env serves them."""
        up, relay = self.rates(positions)
        uav = up.argmax(-1)
        return uav, np.take_along_axis(up, uav[..., None], -1)[..., 0], np.take_along_axis(relay, uav, -1)

    def costs(
        self, bits: Array, density: Array, rate_up: Array, rate_relay: Array, cpu_hz: Operand
    ) -> tuple[model.TaskCosts, Array]:
        """(the model's costs, the balancing relay share) on the gamma grid (last axis); the task and rates broadcast
        as (..., K, 1), the CPU as (..., K, F) or (..., 1, 1)."""
        c = self.scenario
        g = self.gammas
        t_uav_all, _ = model.uav_computing(0.0, density, bits, cpu_hz, c.kappa_uav)  # a = C D / F (inf at F = 0)
        t_relay_all, _ = model.relay(1.0, g, bits, rate_relay, c.uav_tx_power_w)
        b = t_relay_all + model.bs_computing(1.0, density, bits, c.bs_cpu_hz)
        with np.errstate(invalid="ignore"):
            alpha = np.where(np.isinf(t_uav_all), 1.0, t_uav_all / (t_uav_all + b))
        return model.task_costs(
            task_bits=bits,
            task_density=density,
            gamma=g,
            alpha=alpha,
            uav_cpu_hz=cpu_hz,
            rate_up=rate_up,
            rate_relay=rate_relay,
            **self.core.cost_constants,
        ), alpha

    def score(self, costs: model.TaskCosts) -> Array:
        """Per choice: the user energy where the deadline holds, else INFEASIBLE_J + the delay."""
        late = costs.delay > self.scenario.deadline_s
        return np.where(late, INFEASIBLE_J + np.minimum(costs.delay, 1e9), costs.user_energy)

    def plan_slot(self, positions: Array, bits: Array, density: Array) -> Plan:
        """The slot's decisions at the UAVs' planned ``positions`` (M, 3) (or (3,) for one UAV) for tasks ``bits``,
        ``density`` (K,): each user's serving UAV, gamma, alpha, CPU units (of its UAV's ``cpu_units``), CPU Hz and
        predicted energy, delay and score. One problem per UAV, over the users it serves."""
        uav, up, relay = self.serving(np.reshape(positions, (1, self.M, 3)))
        uav, up, relay = uav[0], up[0], relay[0]
        plan = {"uav": uav} | {
            key: np.zeros(self.K, dtype=np.int64 if key == "units" else np.float64)
            for key in ("gamma", "alpha", "units", "cpu_hz", "energy", "delay", "score")
        }
        for m in range(self.M):
            served = uav == m
            if served.all():  # one UAV, or every user on one of them: the whole slot at once
                return plan | self.plan_users(bits, density, up, relay)
            if served.any():
                for key, value in self.plan_users(bits[served], density[served], up[served], relay[served]).items():
                    plan[key][served] = value
        return plan

    def plan_users(self, bits: Array, density: Array, rate_up: Array, rate_relay: Array) -> Plan:
        """One UAV's slot over the users it serves (their tasks and rates (n,)): gamma, alpha, its CPU units per
        user, CPU Hz, and each user's predicted energy, delay and score."""
        S, F_max = self.cfg.cpu_units, self.scenario.uav_cpu_hz
        n = bits.shape[0]
        value, first, energy = self.slot_values(bits, density, rate_up, rate_relay)
        units = allocate(value, S)
        k = np.arange(n)
        # the cheapest gamma feasible at the units given (the first on the grid among equals), else the least late
        feasible = first <= units[:, None]  # (n, G)
        cheapest = np.where(feasible, energy, np.inf).argmin(-1)
        if not feasible.any(-1).all():
            cpu = (units * (F_max / S))[:, None]
            late = self.score(
                self.costs(bits[:, None], density[:, None], rate_up[:, None], rate_relay[:, None], cpu)[0]
            )
            cheapest = np.where(feasible.any(-1), cheapest, late.argmin(-1))
        g = cheapest
        # The env splits the CPU in proportion to the weights (units left over by ties go to everyone): at that
        # split the chosen gamma keeps its energy and is no slower; alpha rebalances for it.
        total = units.sum()
        applied = F_max * (units / total if total else np.full(n, 1.0 / n))
        costs, alpha = self.costs(
            bits[:, None], density[:, None], rate_up[:, None], rate_relay[:, None], applied[:, None]
        )
        pick = lambda a: np.broadcast_to(a, costs.delay.shape)[k, g]  # noqa: E731
        return {
            "gamma": self.gammas[g],
            "alpha": pick(alpha),
            "units": units,
            "cpu_hz": applied,
            "energy": pick(costs.user_energy),
            "delay": pick(costs.delay),
            "score": value[k, units],
        }

    def slot_values(
        self, bits: Array, density: Array, rate_up: Array, rate_relay: Array
    ) -> tuple[Array, NDArray[np.int64], Array]:
        """``V_k(s)`` of one UAV's users (n, S + 1), their tasks and rates (n,): each user's score with s CPU units at
        its best gamma (its least energy among the gammas that meet the deadline, else INFEASIBLE_J + its least delay),
        with the units from which each gamma meets the deadline (n, G; S + 1: never) and each gamma's energy (n, G).

        The relay share that balances the branches gives a delay ``t_pre(gamma) + a b / (a + b)`` with
        ``a = C D / F`` falling in F, so each gamma meets the deadline from one CPU share on: ``F >= C D (b - R) /
        (R b)`` with ``R`` the time left after compression and upload (any F when ``b <= R``, none when ``R <= 0``).
        That share, rounded to the grid of units and confirmed by the model at the units around it, replaces
        evaluating every (units, gamma) pair; only the users' units where no gamma is in time are evaluated on the
        gamma grid (for their delays)."""
        c, S = self.scenario, self.cfg.cpu_units
        unit = c.uav_cpu_hz / S
        g = self.gammas
        D, C = bits[:, None], density[:, None]
        t_lr, e_lr = model.local_compression(
            D, model.compression_density(g, c.compression_eps), c.user_cpu_hz, c.kappa_user
        )
        t_off, e_off = model.offload(g, D, rate_up[:, None], c.user_tx_power_w)
        energy = model.user_energy(e_lr, e_off)  # (K, G): the CPU share changes the delay only
        b = model.relay(1.0, g, D, rate_relay[:, None], c.uav_tx_power_w)[0] + model.bs_computing(
            1.0, C, D, c.bs_cpu_hz
        )
        left = c.deadline_s - (t_lr + t_off)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            share = np.where(left <= 0, np.inf, np.where(b <= left, 0.0, C * D * (b - left) / (left * b)))
            guess = np.clip(np.ceil(share / unit), 0, S + 1)
        guess = np.where(np.isfinite(guess), guess, S + 1).astype(np.int64)
        # the model decides at the grid points around the rounded share (its arithmetic, not the formula's)
        first = np.full_like(guess, S + 1)
        for offset in (1, 0, -1):
            at = np.clip(guess + offset, 0, S)
            costs, _ = self.costs(bits[:, None], density[:, None], rate_up[:, None], rate_relay[:, None], at * unit)
            ok = (costs.delay <= c.deadline_s) & (guess + offset >= 0) & (guess + offset <= S)
            first = np.where(ok, guess + offset, first)
        K = bits.shape[0]
        value = np.full((K, S + 1), np.inf)
        rows = np.broadcast_to(np.arange(K)[:, None], first.shape)
        reach = first <= S
        np.minimum.at(value, (rows[reach], first[reach]), energy[reach])
        value = np.minimum.accumulate(value, axis=1)
        late_k, late_s = np.nonzero(np.isinf(value))
        if late_k.size:  # no gamma in time with these units: ranked by the least delay, after every feasible choice
            costs, _ = self.costs(
                bits[late_k, None],
                density[late_k, None],
                rate_up[late_k, None],
                rate_relay[late_k, None],
                (late_s * unit)[:, None],
            )
            value[late_k, late_s] = self.score(costs).min(-1)
        return value, first, energy

    def plan_move(self, positions: Array) -> Array:
        """The displacements (M, 3) (or (3,) for ``positions`` (3,)) whose next planned positions are cheapest for
        mean tasks and an equal split of each UAV's CPU over the users it serves, the UAVs choosing in turn."""
        c, core = self.scenario, self.core
        current = np.array(np.reshape(positions, (self.M, 3)), dtype=np.float64)
        start = current.copy()
        P = self.moves.shape[0]
        for m in range(self.M):
            nxt = np.clip(current[m] + self.moves, core.box_lo, core.box_hi)  # (P, 3)
            candidates = np.repeat(current[None], P, axis=0)
            candidates[:, m] = nxt
            uav, up, relay = self.serving(candidates)  # (P, K) each
            if self.M == 1:
                cpu = np.full((1, 1, 1), c.uav_cpu_hz / self.K)
            else:
                count = (uav[..., None] == np.arange(self.M)).sum(1)  # (P, M): the users each UAV serves
                cpu = (c.uav_cpu_hz / np.take_along_axis(count, uav, -1))[..., None]
            costs, _ = self.costs(
                self.mean_bits[None, :, None], self.mean_density[None, :, None], up[..., None], relay[..., None], cpu
            )  # (P, K, G)
            total = self.score(costs).min(-1).sum(-1)  # (P,)
            if self.M > 1:  # keep clear of the others where a move can; else the move that keeps farthest
                others = np.delete(current, m, axis=0)
                gap = np.linalg.norm(nxt[:, None] - others[None], axis=-1).min(-1)  # (P,)
                clear = gap >= self.separation
                total = np.where(clear, total, np.inf) if clear.any() else np.where(gap >= gap.max(), total, np.inf)
            # Ties (a plateau): the shortest move, so the UAV hovers rather than wanders.
            best = np.flatnonzero(total <= total.min() * (1.0 + 1e-12))
            current[m] = nxt[best[np.argmin(np.linalg.norm(self.moves[best], axis=-1))]]
        move = current - start
        return move.reshape(np.shape(positions))

    # ------------------------------------------------------------------------------------- acting
    def decode(self, obs: Array) -> tuple[Array, Array, Array]:
        """(planned positions (M, 3), task bits (K,), densities (K,)) from the paper's scaled state."""
        core, K, M = self.core, self.K, self.M
        positions = core.box_lo + obs[: 3 * M].reshape(M, 3) * core.box_span
        i = 4 * M
        bits = core.bits_lo + obs[i : i + K] * (core.bits_hi - core.bits_lo)
        density = core.dens_lo + obs[i + K : i + 2 * K] * (core.dens_hi - core.dens_lo)
        return positions, bits, density

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float64)
        if x.ndim == 2:
            return np.stack([self.act(row) for row in x])
        return np.concatenate([self.flight_actions(x), self.slot_actions(x)])

    def flight_actions(self, obs: np.ndarray) -> np.ndarray:
        """The greedy flight in the envs' [-1, 1] actions (3 M: UAV after UAV); (B, 3 M) for a batch."""
        x = np.asarray(obs, dtype=np.float64)
        if x.ndim == 2:
            return np.stack([self.flight_actions(row) for row in x])
        positions, _, _ = self.decode(x)
        move = self.plan_move(positions).ravel()
        return to_actions(np.clip((move / self.scenario.max_step_m + 1.0) / 2.0, 0.0, 1.0))  # inside the ball

    def hybrid_actions(self, obs: np.ndarray, flown: np.ndarray, residual_scale: float = 0.0) -> np.ndarray:
        """The whole action of the hybrid learner, whose actor acted ``flown`` (3 M numbers in [-1, 1]) on ``obs``:
        its flight (``residual_scale`` 0) or a residual flight, then the slot solver's decisions; (B, ...) for a
        batch. The residual flight is the greedy flight plus ``residual_scale`` times ``flown``, each UAV's move
        shrunk into the robust ball the greedy one keeps (its speed chance constraint): the greedy moves run at that
        ball's edge, so a correction outward would otherwise buy energy with speed outages."""
        flight = np.asarray(flown, dtype=np.float64)
        if residual_scale:
            moves = (self.flight_actions(obs) + residual_scale * flight).reshape(*flight.shape[:-1], -1, 3)
            limit = self.radius / self.scenario.max_step_m  # the robust radius in the actions' units
            norm = np.sqrt((moves * moves).sum(-1, keepdims=True))
            # the greedy moves lie on the ball up to rounding: only what leaves it by more is shrunk (so that a zero
            # correction is the greedy flight bit for bit)
            flight = (moves * np.where(norm > limit * (1 + 1e-9), limit / norm, 1.0)).reshape(flight.shape)
        return np.concatenate([flight, self.slot_actions(obs)], axis=-1)

    def slot_actions(self, obs: np.ndarray) -> np.ndarray:
        """The slot's decisions but the flight, in the envs' [-1, 1] actions ((M + 2) K: each UAV's CPU weights, the
        relay shares, the compression ratios), planned at the state's planned positions; (B, (M + 2) K) for a batch.
        Every UAV weighs a user by the units its serving UAV gave it: a UAV splits its CPU over the users it serves
        only, so the weights act where the plan's association holds and keep each user's share where the jitter
        hands it to another UAV."""
        x = np.asarray(obs, dtype=np.float64)
        if x.ndim == 2:
            return np.stack([self.slot_actions(row) for row in x])
        c, K, M = self.scenario, self.K, self.M
        plan = self.plan_slot(*self.decode(x))
        u = np.empty((M + 2) * K)  # the model's decisions in [0, 1]
        u[: M * K] = np.tile(plan["units"] / self.cfg.cpu_units, M)
        u[M * K : (M + 1) * K] = plan["alpha"]
        span = 1.0 - c.gamma_min
        u[(M + 1) * K :] = (plan["gamma"] - c.gamma_min) / span if span > 0 else 1.0
        return to_actions(np.clip(u, 0.0, 1.0))


class HybridPolicy:
    """The hybrid learner's acting policy: its actor flies (the UAVs' displacements, 3 numbers each in [-1, 1]) and the
    slot solver decides the rest of the slot on the same state (``ReferencePolicy.slot_actions``).

    :param flight: a policy acting the displacement on the paper's state.
    :param solver: the reference of the scenario, for its slot solver (and its greedy flight).
    :param residual_scale: > 0: ``flight`` acts a correction to the greedy flight (``run.hybrid.residual_scale``).
    """

    def __init__(self, flight: Any, solver: ReferencePolicy, residual_scale: float = 0.0) -> None:
        self.flight, self.solver, self.residual_scale = flight, solver, residual_scale

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        move = np.asarray(self.flight.act(obs, deterministic=deterministic))
        return self.solver.hybrid_actions(obs, move, self.residual_scale)


def allocate(value: Array, units: int) -> NDArray[np.int64]:
    """The CPU units per user (K,) minimising sum_k value[k, s_k] subject to sum_k s_k <= units: an exact dynamic
    programme over the users (value (K, units + 1))."""
    K, S = value.shape[0], units
    s = np.arange(S + 1)
    valid = s[None, :] <= s[:, None]  # [c, t]: t of c units to the next user
    left = np.clip(s[:, None] - s[None, :], 0, S)
    best = np.zeros(S + 1)  # best[c]: the optimum of the users so far with at most c units (none yet: 0)
    choice = np.zeros((K, S + 1), dtype=np.int64)
    for k in range(K):
        total = np.where(valid, best[left], np.inf) + value[k][None, :]
        choice[k] = total.argmin(1)
        best = total[s, choice[k]]
    out = np.zeros(K, dtype=np.int64)
    c = S
    for k in range(K - 1, -1, -1):
        out[k] = choice[k, c]
        c -= out[k]
    return out


def reference_policy_file(scenario: ScenarioConfig, cfg: ReferenceConfig) -> dict[str, Any]:
    """``actor.pt`` of a reference run: plain data (the grid sizes), no weights; the scenario comes from the env."""
    from dataclasses import asdict

    return {
        "kind": "reference",
        "reference": asdict(cfg),
        "obs_dim": MecCore(scenario).state_dim,
        "act_dim": MecCore(scenario).action_dim,
    }


def run_reference(cfg: Any, open_reporter: Callable[[], Reporter], make_env: Callable[[], Any]) -> dict[str, Any]:
    """The reference's run directory: its evaluation on the shared seeds (at step 0, nothing is trained),
    ``summary.json`` and ``actor.pt`` (its grid sizes only)."""
    import torch

    if cfg.run.env != "marl_mec":
        raise ConfigError(
            f"run.env: {cfg.run.env!r}; the reference plans on the marl_mec model only (allowed: marl_mec)"
        )
    policy = ReferencePolicy(cfg.scenario, cfg.run.reference)
    rows: list[dict[str, float]] = []
    clock = RunClock(cfg.run)
    rec = open_reporter()
    try:
        rec.evaluate(policy, make_env, rows, 0, {"wall_s": 0.0, "cpu_s": 0.0})  # nothing trained before it
    finally:
        rec.close()
    rec.export(reference_policy_file(cfg.scenario, cfg.run.reference))
    return rec.summary(
        {
            "steps": 0,
            "train_episodes": 0,
            **clock.times(),
            "threads": torch.get_num_threads(),
            "device": "cpu",
        },
        rows,
    )


def reference_from_export(saved: dict[str, Any], env: Any) -> ReferencePolicy:
    """The reference policy of a reference run's ``actor.pt`` (its grid sizes) for ``env``'s scenario."""
    return ReferencePolicy(env.unwrapped.scenario, ReferenceConfig(**saved["reference"]))
