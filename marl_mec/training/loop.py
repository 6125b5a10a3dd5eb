"""The training loop shared by the off-policy learners, for a solo run or a population of P same-shaped runs in
one process: collection from the batched core (``run.num_envs`` scenarios a step per member), random warm-up,
UTD, evaluation, logging, checkpoints, signals and resume. It asks the registry (``marl_mec.algos.registry``) for
the learner and never names one."""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from marl_mec import __version__
from marl_mec.algos.base import (
    Learner,
    RunClock,
    Stats,
    TrainingInterrupted,
    defer_interrupts,
    params_checksum,
    restore_interrupts,
)
from marl_mec.algos.buffer import ReplayBuffer
from marl_mec.algos.policy import ActorPolicy, BoxScaling, Policy
from marl_mec.algos.precision import resolve_device
from marl_mec.algos.registry import algo_spec, hyperparameters
from marl_mec.config import Config, ConfigError, config_from_dict, config_to_dict, flat_keys
from marl_mec.rng import generator_from_state
from marl_mec.training.checkpoint import (
    FORMAT,
    CheckpointError,
    load_checkpoint,
    save_checkpoint,
    to_arrays,
    to_tensors,
)
from marl_mec.training.collect import restore_collector
from marl_mec.training.recorder import Recorder
from marl_mec.training.resolve import check_population, make_collector, make_env, resolve_run


@dataclass
class LoopState:
    """Everything besides the learner and buffer that a resumed run (or population) needs; per-member fields are
    lists with one entry per member."""

    step: int = 0
    episodes: int = 0
    ep_return: list[list[float]] = field(default_factory=list)  # [P][B]
    wall_s: float = 0.0
    cpu_s: float = 0.0  # CPU seconds of training (RunClock); NaN resumed from a checkpoint that predates it
    eval_rows: list[list[dict[str, float]]] = field(default_factory=list)  # [P][evaluations]
    last_eval_energy: list[float] = field(default_factory=list)  # [P]
    out_of_time: bool = False  # run.time_budget_s spent: the run ended on this step


# Changing these does not change what a run computes, so a resumed run may differ in them.
RESUMABLE_CHANGES = {
    "run.total_steps",
    "run.device",
    "run.threads",
    "run.progress",
    "run.eval_every",
    "run.log_every",
    "run.checkpoint_every",
}


def crossed(before: int, after: int, every: int) -> bool:
    """Whether a multiple of ``every`` lies in (before, after]: a step of B env-steps passed a schedule point."""
    return before // every != after // every


def checkpoint_header(cfgs: Sequence[Config], run_dirs: Sequence[Path]) -> dict[str, Any]:
    """What every checkpoint begins with: its format and the package's version, and the run's (or population's)
    configurations, directories and learner, which ``refuse_other_configuration`` checks on resume."""
    return {
        "format": FORMAT,
        "version": __version__,
        "configs": [config_to_dict(c) for c in cfgs],
        "run_dirs": [str(d) for d in run_dirs],
        "algo": cfgs[0].run.algo,
    }


def refuse_other_configuration(
    path: Path, theirs_all: Sequence[Config], mine_all: Sequence[Config], section: str
) -> None:
    """Raise ``CheckpointError`` unless the checkpoint at ``path`` was made by this very run (or population): the
    same members, each with the same scenario, learner, env, seed and learner settings (``run.<section>``); the
    settings of ``RESUMABLE_CHANGES`` may differ."""
    if len(theirs_all) != len(mine_all):
        raise CheckpointError(f"checkpoint {path} holds {len(theirs_all)} members; this run has {len(mine_all)}")
    for p, (theirs, mine) in enumerate(zip(theirs_all, mine_all, strict=True)):
        same = (
            theirs.scenario == mine.scenario
            and theirs.run.algo == mine.run.algo
            and theirs.run.env == mine.run.env
            and theirs.run.num_envs == mine.run.num_envs
            and theirs.run.seed == mine.run.seed
            and getattr(theirs.run, section) == getattr(mine.run, section)
        )
        if not same:
            mine_flat = flat_keys(config_to_dict(mine))
            diff = [k for k, v in flat_keys(config_to_dict(theirs)).items() if mine_flat.get(k) != v]
            diff = [k for k in diff if k not in RESUMABLE_CHANGES]
            who = "" if len(mine_all) == 1 else f" (member {p})"
            raise CheckpointError(
                f"checkpoint {path} belongs to another configuration{who} (differs in {', '.join(diff)})"
            )


class Trainer:
    """Runs one off-policy learner of the registry for ``run.total_steps`` environment steps, resumable: a solo run,
    or a population of P same-shaped runs trained in one process (``cfgs`` a list; ``population_key`` equal).

    A population's members are stacked in the learner, the buffer and the batched core (member p's scenarios are
    rows ``p*B ... p*B + B - 1``, with its own scenario values); each draws from its own generators, seeded by its
    own seed, and writes exactly a solo run's directory (config.yaml, TensorBoard, eval.csv, actor.pt,
    summary.json). The population checkpoints as one, into ``checkpoint_dir``.

    :param cfgs: the configuration, or one per member.
    :param run_dirs: the run directory, or one per member.
    :param checkpoint_dir: where checkpoints go (default: the solo run's ``checkpoints/``).
    """

    def __init__(
        self,
        cfgs: Config | Sequence[Config],
        run_dirs: str | Path | Sequence[str | Path],
        checkpoint_dir: str | Path | None = None,
    ) -> None:
        members = [cfgs] if isinstance(cfgs, Config) else list(cfgs)
        dirs = [run_dirs] if isinstance(run_dirs, str | Path) else list(run_dirs)
        if len(dirs) != len(members) or not members:
            raise ConfigError(f"population: {len(members)} configs for {len(dirs)} run directories")
        self.cfgs = [resolve_run(c) for c in members]
        check_population(self.cfgs)
        self.cfg = cfg = self.cfgs[0]
        self.run_dirs = [Path(d) for d in dirs]
        self.run_dir = self.run_dirs[0]
        self.P = len(self.cfgs)
        self.checkpoint_dir = Path(checkpoint_dir) if checkpoint_dir is not None else self.run_dir / "checkpoints"
        run = cfg.run
        self.spec = algo_spec(run.algo)
        if self.spec.kind != "off_policy":
            raise ConfigError(
                f"run.algo: {run.algo!r} brings its own rollout loop; train it with marl_mec.training.run.train"
            )
        self.hp = hyperparameters(run)
        if run.threads:
            torch.set_num_threads(run.threads)
        self.device = resolve_device(run.device)
        self.collector = make_collector(cfg, self.cfgs)
        self.B = run.num_envs
        obs_space, act_space = self.collector.observation_space, self.collector.action_space
        if not isinstance(act_space, gym.spaces.Box) or not isinstance(obs_space, gym.spaces.Box):
            raise ConfigError(f"run.env: {run.algo} needs Box observation and action spaces")
        self.obs_dim, self.act_dim = int(np.prod(obs_space.shape)), int(np.prod(act_space.shape))
        self.scaling = BoxScaling(act_space)
        self.learner = self._new_learner()
        self.buffer = self._new_buffer()
        self.rngs = [np.random.default_rng(c.run.seed) for c in self.cfgs]
        self.state = LoopState()
        self.obs: np.ndarray | None = None
        self._signal: int | None = None

    @property
    def seeds(self) -> list[int]:
        return [c.run.seed for c in self.cfgs]

    def _new_learner(self) -> Learner:
        assert self.spec.build is not None
        return self.spec.build(
            self.obs_dim, self.act_dim, self.hp, self.device, self.seeds, self.collector.agent_layout()
        )

    def _new_buffer(self) -> ReplayBuffer:
        return ReplayBuffer(self.obs_dim, self.act_dim, self.hp.buffer_size, self.device, population=self.P)

    def member_policy(self, p: int) -> Policy:
        """Member p's deterministic policy as its ``actor.pt`` will hold it (a solo actor of its weights; with the
        slot solver of its scenario for a learner that flies only)."""
        from marl_mec.algos.actors import actor_from_export

        policy = ActorPolicy(actor_from_export(self.learner.export(p)), self.collector.action_space)
        if not self.spec.solves_slots:
            return policy
        from marl_mec.algos.reference import HybridPolicy, ReferencePolicy

        c = self.cfgs[p]
        return HybridPolicy(policy, ReferencePolicy(c.scenario, c.run.reference), c.run.hybrid.residual_scale)

    def policy_file(self, p: int) -> dict[str, Any]:
        """Member p's ``actor.pt``: its actor's export (and, for a learner that flies only, the solver's grids)."""
        exported = self.learner.export(p)
        if self.spec.solves_slots:
            from dataclasses import asdict

            run = self.cfgs[p].run
            exported |= {
                "kind": "hybrid",
                "reference": asdict(run.reference),
                "residual_scale": float(run.hybrid.residual_scale),
            }
        return exported

    # ------------------------------------------------------------------------------------- checkpoint
    def _payload(self) -> dict[str, Any]:
        return checkpoint_header(self.cfgs, self.run_dirs) | {
            "obs_dim": self.obs_dim,
            "act_dim": self.act_dim,
            "learner": self.learner.state_dict(),
            "buffer": self.buffer.state_dict(),
            "numpy_rngs": [r.bit_generator.state for r in self.rngs],
            "torch_rng": torch.get_rng_state(),
            "cuda_rng": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else None,
            "env": self.collector.state_dict(),
            "obs": to_tensors(self.obs),
            "loop": to_tensors(self.state.__dict__.copy()),
        }

    def checkpoint(self) -> Path:
        return save_checkpoint(self.checkpoint_dir, self._payload())

    def restore(self, path: Path) -> None:
        """Load a checkpoint of this very run (or population) configuration; refuses (changing nothing) on any
        mismatch."""
        payload = load_checkpoint(path)  # weights-only: tensors and plain data, nothing that runs
        try:
            theirs_all = [config_from_dict(c) for c in payload["configs"]]
            dims = (payload["obs_dim"], payload["act_dim"])
        except (KeyError, TypeError, ConfigError) as exc:
            raise CheckpointError(f"checkpoint {path} has no readable run configuration: {exc}") from None
        refuse_other_configuration(path, theirs_all, self.cfgs, self.spec.section)
        if dims != (self.obs_dim, self.act_dim):
            raise CheckpointError(f"checkpoint {path}: dimensions {dims[0]}/{dims[1]} differ")
        obs = to_arrays(payload.get("obs"))
        if not isinstance(obs, np.ndarray) or obs.shape != (self.collector.num_envs, self.obs_dim):
            raise CheckpointError(
                f"checkpoint {path}: no observation batch of shape ({self.collector.num_envs}, {self.obs_dim})"
            )
        collector = restore_collector(lambda: make_collector(self.cfg, self.cfgs), payload.get("env", {}), obs)
        try:
            learner = self._new_learner()
            learner.load_state_dict(payload["learner"])
            buffer = self._new_buffer()
            buffer.load_state_dict(payload["buffer"])
            rngs = [generator_from_state(s) for s in payload["numpy_rngs"]]
            loop = LoopState(**({"cpu_s": math.nan} | payload["loop"]))  # an older checkpoint: its CPU time unknown
            torch_rng = payload["torch_rng"]
            if not (isinstance(torch_rng, torch.Tensor) and torch_rng.dtype == torch.uint8):
                raise TypeError("torch_rng is not a byte tensor")
            if len(rngs) != self.P or len(loop.ep_return) != self.P:
                raise ValueError(f"{len(rngs)} generators and {len(loop.ep_return)} loop states for {self.P} members")
        except (KeyError, RuntimeError, ValueError, TypeError) as exc:
            collector.close()
            raise CheckpointError(f"checkpoint {path} does not fit this run: {exc}") from None
        # Everything loaded: only now replace the live objects.
        self.collector.close()
        self.collector, self.learner, self.buffer = collector, learner, buffer
        self.rngs, self.obs, self.state = rngs, obs, loop
        torch.set_rng_state(torch_rng)
        if payload.get("cuda_rng") is not None and torch.cuda.is_available():
            torch.cuda.set_rng_state_all(payload["cuda_rng"])

    # -------------------------------------------------------------------------------------------- loop
    def _on_signal(self, signum: int) -> None:
        self._signal = signum

    def actions(self, obs: np.ndarray) -> np.ndarray:
        """Every member's actions for its B scenarios, in the env's box, (P x B, act_dim): uniform random during
        the warm-up (each member from its own generator), else its actor's samples."""
        P, B = self.P, self.B
        if self.state.step < self.hp.random_steps:
            low, high = self.collector.action_space.low, self.collector.action_space.high
            return np.concatenate([rng.uniform(low, high, size=(B, *low.shape)) for rng in self.rngs])
        x = torch.as_tensor(obs, dtype=torch.float32, device=self.device).reshape(P, B, self.obs_dim)
        a = self.learner.act(x, deterministic=False).reshape(P * B, self.act_dim)
        return self.scaling.to_env(a.cpu().numpy().astype(np.float64))

    def run(self, resume: Path | None = None) -> list[dict[str, Any]]:
        """Train to ``run.total_steps``; returns every member's summary (also written to its ``summary.json``)."""
        from tqdm import tqdm

        run, hp, P, B = self.cfg.run, self.hp, self.P, self.B
        if resume is not None:
            self.restore(resume)
        st = self.state
        recs = [
            Recorder(c, d, purge_step=st.step if resume is not None else None)
            for c, d in zip(self.cfgs, self.run_dirs, strict=True)
        ]
        if resume is None:
            seeds = [c.run.seed + i for c in self.cfgs for i in range(B)]  # member p's rows as its solo run's
            self.obs = self.collector.reset(seed=seeds)
            st.ep_return = [[0.0] * B for _ in range(P)]
            st.eval_rows = [[] for _ in range(P)]
            st.last_eval_energy = [float("nan")] * P
        collector, learner, buffer = self.collector, self.learner, self.buffer
        # Interrupts checkpoint and stop cleanly (answered where a step ends).
        # Flush denormals to zero while training on a CPU: early in training Adam's second moments and some
        # gradients fall into the denormal range, where x86 arithmetic is many times slower (measured on the
        # performance page). Values below 1e-38 change nothing a learner can see. The processor flag is per thread and global to it, so it is cleared again at the end.
        flush = self.device.type == "cpu" and torch.set_flush_denormal(True)
        old_handlers = defer_interrupts(self._on_signal)
        desc = None if P == 1 else f"population of {P}"
        bar = tqdm(
            total=run.total_steps, initial=st.step, disable=not run.progress, unit="step", dynamic_ncols=True, desc=desc
        )
        clock, step_at_start = RunClock(run, st.wall_s, st.cpu_s), st.step
        wall_at_start = st.wall_s
        stats: dict[str, np.ndarray] | None = None
        last: Stats | None = None
        sps_t, sps_step = time.perf_counter(), st.step
        try:
            while st.step < run.total_steps and not st.out_of_time:
                if self._signal is not None:
                    st.wall_s, st.cpu_s = clock.wall_s, clock.cpu_s
                    path = self.checkpoint()
                    raise TrainingInterrupted(self._signal, st.step, path)
                obs = self.obs
                assert obs is not None
                a_env = self.actions(obs)
                out = collector.step(a_env)
                buffer.add_batch(
                    obs.reshape(P, B, -1),
                    self.scaling.from_env(a_env).reshape(P, B, -1),
                    out.reward.reshape(P, B),
                    out.next_obs.reshape(P, B, -1),
                    out.terminated.reshape(P, B),
                )
                st.ep_return = (np.asarray(st.ep_return) + out.reward.reshape(P, B)).tolist()
                before, st.step = st.step, st.step + B
                step = st.step
                if out.done.any():
                    ended = np.flatnonzero(out.done)
                    st.episodes += len(ended) // P
                    for p, rec in enumerate(recs):
                        mine = [i for i, row in enumerate(ended) if row // B == p]
                        rec.episodes([st.ep_return[p][ended[i] % B] for i in mine], [out.totals[i] for i in mine], step)
                        for i in mine:
                            st.ep_return[p][ended[i] % B] = 0.0
                self.obs = out.obs
                if step > hp.random_steps and buffer.size >= hp.batch_size:
                    for _ in range(B):  # UTD is per environment step: B of them were just taken
                        last = learner.update(buffer)
                if crossed(before, step, run.log_every):
                    now = time.perf_counter()
                    sps = (step - sps_step) / max(now - sps_t, 1e-9)
                    sps_t, sps_step = now, step
                    stats = (
                        None if last is None else {k: torch.as_tensor(v).float().cpu().numpy() for k, v in last.items()}
                    )
                    for p, rec in enumerate(recs):
                        rec.writer.add_scalar("charts/SPS", sps, step)
                        if P > 1:
                            rec.writer.add_scalar("charts/population_run_SPS", sps * P, step)
                        if stats is not None:
                            rec.stats({k: v[p] for k, v in stats.items()}, step)
                    bar.set_postfix(SPS=f"{sps * P:.0f}", eval_J=_fmt_energies(st.last_eval_energy), refresh=False)
                st.out_of_time = clock.out_of_time()
                if crossed(before, step, run.eval_every) or step >= run.total_steps or st.out_of_time:
                    times = clock.times()
                    for p, (rec, c) in enumerate(zip(recs, self.cfgs, strict=True)):
                        summ = rec.evaluate(
                            self.member_policy(p), functools.partial(make_env, c), st.eval_rows[p], step, times
                        )
                        st.last_eval_energy[p] = summ.get("energy_J_mean", summ["return_mean"])
                    bar.set_postfix(eval_J=_fmt_energies(st.last_eval_energy), refresh=False)
                if crossed(before, step, run.checkpoint_every):
                    st.wall_s, st.cpu_s = clock.wall_s, clock.cpu_s
                    self.checkpoint()
                bar.update(step - before)
        finally:
            if flush:
                torch.set_flush_denormal(False)
            bar.close()
            for rec in recs:
                rec.close()
            restore_interrupts(old_handlers)
        st.wall_s, st.cpu_s = clock.wall_s, clock.cpu_s
        self.checkpoint()
        summaries = []
        for p, rec in enumerate(recs):
            exported = self.policy_file(p)
            rec.export(exported)
            summaries.append(
                rec.summary(
                    {
                        "steps": st.step,
                        "train_episodes": st.episodes,
                        "wall_s": st.wall_s,
                        "cpu_s": st.cpu_s,
                        "time_budget_s": run.time_budget_s,
                        "time_clock": run.time_clock,
                        "out_of_time": st.out_of_time,
                        "steps_this_session": st.step - step_at_start,
                        "threads": torch.get_num_threads(),
                        "device": str(self.device),
                        "precision": getattr(self.hp, "precision", "float32"),
                        "actor_checksum": params_checksum(exported["actor"]),
                        "critic_updates": learner.updates,
                        "population": P,
                        "run_steps_per_s": P * (st.step - step_at_start) / max(st.wall_s - wall_at_start, 1e-9),
                    },
                    st.eval_rows[p],
                )
            )
        return summaries


def _fmt_energies(values: Sequence[float]) -> str:
    return "/".join(f"{v:.3g}" for v in values)
