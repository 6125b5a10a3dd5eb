"""The training loop shared by the off-policy learners: collection from the batched core (``run.num_envs``
scenarios a step), random warm-up, UTD, evaluation, logging, checkpoints, signals and resume. It asks the
registry (``marl_mec.algos.registry``) for the learner and never names one.

A run directory holds ``config.yaml`` (resolved config, package version, git revision), TensorBoard events,
``eval.csv``, ``checkpoints/{latest,previous}.pt``, ``actor.pt`` and, when finished, ``summary.json``.
"""

from __future__ import annotations

import csv
import hashlib
import json
import os
import shutil
import signal
import subprocess
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import FrameType
from typing import Any

import gymnasium as gym
import numpy as np
import torch
import yaml

from marl_mec import __version__
from marl_mec.algos.base import Learner, Stats
from marl_mec.algos.buffer import ReplayBuffer
from marl_mec.algos.policy import ActorPolicy
from marl_mec.algos.precision import resolve_precision
from marl_mec.algos.registry import algo_spec, hyperparameters
from marl_mec.config import Config, ConfigError, config_from_dict, config_to_dict, dump_config
from marl_mec.experiments.checkpoint import CheckpointError, load_checkpoint, save_checkpoint, to_arrays, to_tensors
from marl_mec.experiments.collect import CoreCollector, GymCollector, restore_collector
from marl_mec.experiments.evaluate import eval_seeds, evaluate_policy, summarise
from marl_mec.rng import generator_from_state

EVAL_FIELDS = ("step", "wall_s", "return_mean", "return_ci95", "energy_J_mean", "energy_J_ci95",
               "deadline_violation_rate_mean", "outage_rate_mean", "battery_violation_mean")  # fmt: skip


class TrainingInterrupted(Exception):
    """SIGINT/SIGTERM arrived; a checkpoint was written at ``step``."""

    def __init__(self, signum: int, step: int, path: Path) -> None:
        super().__init__(f"interrupted by signal {signum} at step {step}; checkpoint {path}; resume with --resume")
        self.signum, self.step, self.path = signum, step, path


def make_env(cfg: Config, observation: str | None = None) -> gym.Env:
    """The evaluation env: the scenario's single-agent MDP (observing what ``run.algo`` learns from, or
    ``observation``), or any Gymnasium id."""
    from marl_mec.envs import MecEnv  # also registers the marl_mec/* Gymnasium ids

    if cfg.run.env == "marl_mec":
        return MecEnv(cfg.scenario, observation=observation or algo_spec(cfg.run.algo).observation)
    try:
        return gym.make(cfg.run.env)
    except gym.error.Error as exc:
        raise ConfigError(f"run.env: {cfg.run.env!r} is not 'marl_mec' nor a registered Gymnasium id ({exc})") from None


def make_collector(cfg: Config) -> CoreCollector | GymCollector:
    """The training env: ``run.num_envs`` scenarios of the batched core, or a Gymnasium id as a batch of one."""
    from marl_mec.envs import MecVectorEnv

    run = cfg.run
    if run.env == "marl_mec":
        return CoreCollector(MecVectorEnv(run.num_envs, cfg.scenario, observation=algo_spec(run.algo).observation))
    if run.num_envs != 1:
        raise ConfigError(f"run.num_envs: {run.num_envs} needs run.env: marl_mec (the batched core); a Gymnasium id "
                          "is collected one env at a time, allowed [1, 1]")  # fmt: skip
    return GymCollector(make_env(cfg))


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise ConfigError("run.device: 'cuda' was asked for but torch sees no CUDA device; use cpu or auto")
    return torch.device(name)


def resolve_run(cfg: Config) -> Config:
    """The config with its device-dependent choices made: ``precision: auto`` of the learner sections resolved
    for ``run.device`` (``marl_mec.algos.precision``). The run's ``config.yaml`` records this one."""
    device = resolve_device(cfg.run.device)
    sections = {}
    for name in ("redq", "ma_redq"):
        section = getattr(cfg.run, name)
        sections[name] = replace(section, precision=resolve_precision(section.precision, device))
    return replace(cfg, run=replace(cfg.run, **sections))


def git_revision() -> str | None:
    """The checkout's commit when the package runs from one (an editable install), else None."""
    git = shutil.which("git")
    if git is None:
        return None
    try:
        out = subprocess.run([git, "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5,  # noqa: S603
                             cwd=Path(__file__).resolve().parent)  # fmt: skip
        return (out.stdout.strip() or None) if out.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


def params_checksum(module: torch.nn.Module) -> str:
    """SHA-256 of a module's parameters: equal runs give equal checksums."""
    h = hashlib.sha256()
    for p in module.state_dict().values():
        h.update(p.detach().cpu().numpy().tobytes())
    return h.hexdigest()[:16]


def hyperparameter_table(cfg: Config) -> str:
    from marl_mec.config import describe_fields

    rows = describe_fields(cfg.run, "run.") + describe_fields(cfg.scenario, "scenario.")
    return "|parameter|value|\n|-|-|\n" + "\n".join(f"|{name}|{json.dumps(value)}|" for name, value, *_ in rows)


@dataclass
class LoopState:
    """Everything besides the learner and buffer that a resumed run needs."""

    step: int = 0
    episodes: int = 0
    ep_return: list[float] = field(default_factory=list)
    wall_s: float = 0.0
    eval_rows: list[dict[str, float]] = field(default_factory=list)
    last_eval_energy: float = float("nan")


# Changing these does not change what a run computes, so a resumed run may differ in them.
RESUMABLE_CHANGES = {"run.total_steps", "run.device", "run.threads", "run.progress", "run.eval_every", "run.log_every",
                     "run.checkpoint_every"}  # fmt: skip


def crossed(before: int, after: int, every: int) -> bool:
    """Whether a multiple of ``every`` lies in (before, after]: a step of B env-steps passed a schedule point."""
    return before // every != after // every


class Recorder:
    """The run directory's files, for every learner and loop: ``config.yaml``, TensorBoard, ``eval.csv``,
    ``summary.json``, and evaluation on the shared seeds.

    :param cfg: the resolved configuration.
    :param run_dir: the run directory.
    :param purge_step: on resume, TensorBoard events after this step are dropped (they are written again).
    """

    def __init__(self, cfg: Config, run_dir: Path, purge_step: int | None = None) -> None:
        from torch.utils.tensorboard import SummaryWriter

        self.cfg, self.run_dir = cfg, run_dir
        run_dir.mkdir(parents=True, exist_ok=True)
        meta = {"version": __version__, "git_revision": git_revision()}
        _atomic_write(run_dir / "config.yaml", dump_config(cfg) + yaml.safe_dump({"meta": meta}, sort_keys=False))
        self.writer = SummaryWriter(str(run_dir), purge_step=purge_step)
        if purge_step is None:
            self.writer.add_text("hyperparameters", hyperparameter_table(cfg))

    def stats(self, stats: Stats, step: int) -> None:
        """Log a learner's named statistics as they come (``losses/...``, ``charts/...``)."""
        for name, value in stats.items():
            self.writer.add_scalar(name, float(value), step)

    def episodes(self, returns: list[float], totals: list[dict[str, float]], step: int) -> None:
        """Training episodes that ended at ``step`` (their mean when several ended together)."""
        if not returns:
            return
        self.writer.add_scalar("charts/episodic_return", float(np.mean(returns)), step)
        for key, tag in (("energy_J", "episodic_energy_J"), ("outage_rate", "outage_rate"),
                         ("deadline_violation_rate", "deadline_violation_rate")):  # fmt: skip
            vals = [t[key] for t in totals if key in t]
            if vals:
                self.writer.add_scalar(f"charts/{tag}", float(np.mean(vals)), step)

    def evaluate(self, policy: Any, make_env: Callable[[], gym.Env], rows: list[dict[str, float]], step: int,
                 wall_s: float) -> dict[str, float]:  # fmt: skip
        """Evaluate ``policy`` deterministically on seeds ``eval_seed + i``; append the row, write ``eval.csv``."""
        summ = summarise(evaluate_policy(make_env, policy, eval_seeds(self.cfg)))
        rows.append({"step": step, "wall_s": wall_s} | summ)
        self.writer.add_scalar("eval/return", summ["return_mean"], step)
        if "energy_J_mean" in summ:
            self.writer.add_scalar("eval/energy_J", summ["energy_J_mean"], step)
            self.writer.add_scalar("eval/outage_rate", summ["outage_rate_mean"], step)
            self.writer.add_scalar("eval/deadline_violation_rate", summ["deadline_violation_rate_mean"], step)
        lines = [",".join(EVAL_FIELDS)] + [",".join(_fmt(r.get(k, float("nan"))) for k in EVAL_FIELDS) for r in rows]
        _atomic_write(self.run_dir / "eval.csv", "\n".join(lines) + "\n")
        return summ

    def export(self, policy_file: dict[str, Any]) -> None:
        """The trained policy as weights-only data (``actor.pt``)."""
        torch.save(policy_file | {"config": config_to_dict(self.cfg)}, self.run_dir / "actor.pt")

    def summary(self, fields: dict[str, Any], rows: list[dict[str, float]]) -> dict[str, Any]:
        """``summary.json``: the run's facts and its final evaluation."""
        cfg = self.cfg
        final = rows[-1] if rows else {}
        summary = {"algo": cfg.run.algo, "env": cfg.run.env, "scheme": cfg.scenario.scheme,
                   "num_users": cfg.scenario.num_users, "seed": cfg.run.seed, "num_envs": cfg.run.num_envs,
                   "eval_episodes": cfg.run.eval_episodes} | fields  # fmt: skip
        summary |= {k: v for k, v in final.items() if k not in ("step", "wall_s", "episodes")}
        _atomic_write(self.run_dir / "summary.json", json.dumps(summary, indent=2) + "\n")
        return summary

    def close(self) -> None:
        self.writer.flush()
        self.writer.close()


class Trainer:
    """Runs one off-policy learner of the registry for ``run.total_steps`` environment steps, resumable.

    :param cfg: the resolved configuration.
    :param run_dir: where the run's files go.
    """

    def __init__(self, cfg: Config, run_dir: str | Path) -> None:
        self.cfg = cfg = resolve_run(cfg)
        self.run_dir = Path(run_dir)
        run = cfg.run
        self.spec = algo_spec(run.algo)
        if self.spec.kind != "off_policy":
            raise ConfigError(f"run.algo: {run.algo!r} brings its own rollout loop; train it with marl_mec.experiments.train.train")
        self.hp = hyperparameters(run)
        if run.threads:
            torch.set_num_threads(run.threads)
        self.device = resolve_device(run.device)
        self.collector = make_collector(cfg)
        obs_space, act_space = self.collector.observation_space, self.collector.action_space
        if not isinstance(act_space, gym.spaces.Box) or not isinstance(obs_space, gym.spaces.Box):
            raise ConfigError(f"run.env: {run.algo} needs Box observation and action spaces")
        self.obs_dim, self.act_dim = int(np.prod(obs_space.shape)), int(np.prod(act_space.shape))
        self.learner = self._new_learner()
        self.buffer = ReplayBuffer(self.obs_dim, self.act_dim, self.hp.buffer_size, self.device)
        self.policy = ActorPolicy(self.learner.actor, act_space, self.device)
        self.rng = np.random.default_rng(run.seed)
        self.state = LoopState()
        self.obs: np.ndarray | None = None
        self._signal: int | None = None

    def _new_learner(self) -> Learner:
        assert self.spec.build is not None
        return self.spec.build(self.obs_dim, self.act_dim, self.hp, self.device, self.cfg.run.seed,
                               self.collector.agent_layout())  # fmt: skip

    def make_eval_env(self) -> gym.Env:
        return make_env(self.cfg)

    # ------------------------------------------------------------------------------------- checkpoint
    def _payload(self) -> dict[str, Any]:
        return {
            "format": 2, "version": __version__, "config": config_to_dict(self.cfg), "algo": self.cfg.run.algo,
            "obs_dim": self.obs_dim, "act_dim": self.act_dim,
            "learner": self.learner.state_dict(), "buffer": self.buffer.state_dict(),
            "numpy_rng": self.rng.bit_generator.state, "torch_rng": torch.get_rng_state(),
            "cuda_rng": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else None,
            "env": self.collector.state_dict(), "obs": to_tensors(self.obs),
            "loop": to_tensors(self.state.__dict__.copy()),
        }  # fmt: skip

    def checkpoint(self) -> Path:
        return save_checkpoint(self.run_dir / "checkpoints", self._payload())

    def restore(self, path: Path) -> None:
        """Load a checkpoint of this very run configuration; refuses (changing nothing) on any mismatch."""
        payload = load_checkpoint(path)  # weights-only: tensors and plain data, nothing that runs
        try:
            theirs = config_from_dict(payload["config"])
            dims = (payload["obs_dim"], payload["act_dim"])
        except (KeyError, TypeError, ConfigError) as exc:
            raise CheckpointError(f"checkpoint {path} has no readable run configuration: {exc}") from None
        mine = self.cfg
        section = self.spec.section
        same = (theirs.scenario == mine.scenario and theirs.run.algo == mine.run.algo and theirs.run.env == mine.run.env
                and theirs.run.num_envs == mine.run.num_envs
                and getattr(theirs.run, section) == getattr(mine.run, section))  # fmt: skip
        if not same:
            mine_flat = _flat(config_to_dict(mine))
            diff = [k for k, v in _flat(config_to_dict(theirs)).items() if mine_flat.get(k) != v]
            diff = [k for k in diff if k not in RESUMABLE_CHANGES]
            raise CheckpointError(f"checkpoint {path} belongs to another configuration (differs in {', '.join(diff)})")
        if dims != (self.obs_dim, self.act_dim):
            raise CheckpointError(f"checkpoint {path}: dimensions {dims[0]}/{dims[1]} differ")
        obs = to_arrays(payload.get("obs"))
        if not isinstance(obs, np.ndarray) or obs.shape != (self.collector.num_envs, self.obs_dim):
            raise CheckpointError(f"checkpoint {path}: no observation batch of shape ({self.collector.num_envs}, {self.obs_dim})")
        collector = restore_collector(lambda: make_collector(self.cfg), payload.get("env", {}), obs)
        try:
            learner = self._new_learner()
            learner.load_state_dict(payload["learner"])
            buffer = ReplayBuffer(self.obs_dim, self.act_dim, self.hp.buffer_size, self.device)
            buffer.load_state_dict(payload["buffer"])
            rng = generator_from_state(payload["numpy_rng"])
            loop = LoopState(**payload["loop"])
            torch_rng = payload["torch_rng"]
            if not (isinstance(torch_rng, torch.Tensor) and torch_rng.dtype == torch.uint8):
                raise TypeError("torch_rng is not a byte tensor")
        except (KeyError, RuntimeError, ValueError, TypeError) as exc:
            collector.close()
            raise CheckpointError(f"checkpoint {path} does not fit this run: {exc}") from None
        # Everything loaded: only now replace the live objects.
        self.collector.close()
        self.collector, self.learner, self.buffer = collector, learner, buffer
        self.policy = ActorPolicy(self.learner.actor, self.collector.action_space, self.device)
        self.rng, self.obs, self.state = rng, obs, loop
        torch.set_rng_state(torch_rng)
        if payload.get("cuda_rng") is not None and torch.cuda.is_available():
            torch.cuda.set_rng_state_all(payload["cuda_rng"])

    # -------------------------------------------------------------------------------------------- loop
    def _on_signal(self, signum: int, frame: FrameType | None) -> None:
        self._signal = signum

    def run(self, resume: Path | None = None) -> dict[str, Any]:
        """Train to ``run.total_steps``; returns the summary (also written to ``summary.json``)."""
        from tqdm import tqdm

        run, hp = self.cfg.run, self.hp
        self.run_dir.mkdir(parents=True, exist_ok=True)
        if resume is not None:
            self.restore(resume)
        st = self.state
        rec = Recorder(self.cfg, self.run_dir, purge_step=st.step if resume is not None else None)
        B = self.collector.num_envs
        if resume is None:
            self.obs = self.collector.reset(seed=run.seed)
            st.ep_return = [0.0] * B
        collector, learner, buffer = self.collector, self.learner, self.buffer
        space = collector.action_space
        low, high = space.low, space.high
        # Interrupts checkpoint and stop cleanly; Python delivers signals to the main thread only, so a run in a
        # worker thread (a Ray Tune trial) leaves them to its host.
        in_main = threading.current_thread() is threading.main_thread()
        old_handlers = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)} if in_main else {}
        bar = tqdm(total=run.total_steps, initial=st.step, disable=not run.progress, unit="step", dynamic_ncols=True)
        t_start, step_at_start = time.perf_counter(), st.step
        wall_at_start = st.wall_s
        stats: Stats | None = None
        sps_t, sps_step = time.perf_counter(), st.step
        try:
            while st.step < run.total_steps:
                if self._signal is not None:
                    st.wall_s = wall_at_start + time.perf_counter() - t_start
                    path = self.checkpoint()
                    raise TrainingInterrupted(self._signal, st.step, path)
                obs = self.obs
                if st.step < hp.random_steps:
                    a_env = self.rng.uniform(low, high, size=(B, *low.shape))
                else:
                    a_env = self.policy.act(obs, deterministic=False)
                out = collector.step(a_env)
                buffer.add_batch(obs, self.policy.from_env(a_env), out.reward, out.next_obs, out.terminated)
                st.ep_return = [g + float(r) for g, r in zip(st.ep_return, out.reward, strict=True)]
                before, st.step = st.step, st.step + B
                step = st.step
                if out.done.any():
                    ended = np.flatnonzero(out.done)
                    st.episodes += len(ended)
                    rec.episodes([st.ep_return[b] for b in ended], out.totals, step)
                    for b in ended:
                        st.ep_return[b] = 0.0
                self.obs = out.obs
                if step > hp.random_steps and buffer.size >= hp.batch_size:
                    for _ in range(B):  # UTD is per environment step: B of them were just taken
                        stats = learner.update(buffer)
                if crossed(before, step, run.log_every):
                    now = time.perf_counter()
                    sps = (step - sps_step) / max(now - sps_t, 1e-9)
                    sps_t, sps_step = now, step
                    rec.writer.add_scalar("charts/SPS", sps, step)
                    if stats is not None:
                        rec.stats(stats, step)
                    bar.set_postfix(SPS=f"{sps:.0f}", eval_J=f"{st.last_eval_energy:.3g}", refresh=False)
                if crossed(before, step, run.eval_every) or step >= run.total_steps:
                    st.wall_s = wall_at_start + time.perf_counter() - t_start
                    learner.actor.eval()
                    summ = rec.evaluate(self.policy, self.make_eval_env, st.eval_rows, step, st.wall_s)
                    learner.actor.train()
                    st.last_eval_energy = summ.get("energy_J_mean", summ["return_mean"])
                    bar.set_postfix(eval_J=f"{st.last_eval_energy:.3g}", refresh=False)
                if crossed(before, step, run.checkpoint_every):
                    st.wall_s = wall_at_start + time.perf_counter() - t_start
                    self.checkpoint()
                bar.update(step - before)
        finally:
            bar.close()
            rec.close()
            for s, h in old_handlers.items():
                signal.signal(s, h)
        st.wall_s = wall_at_start + time.perf_counter() - t_start
        self.checkpoint()
        rec.export(learner.export())
        return rec.summary({
            "steps": st.step, "train_episodes": st.episodes, "wall_s": st.wall_s,
            "steps_this_session": st.step - step_at_start, "threads": torch.get_num_threads(),
            "device": str(self.device), "precision": getattr(self.hp, "precision", "float32"),
            "actor_checksum": params_checksum(learner.actor), "critic_updates": learner.updates,
        }, st.eval_rows)  # fmt: skip


def train(cfg: Config, run_dir: str | Path, resume: str | Path | None = None) -> dict[str, Any]:
    """Train (or resume) a run of ``run.algo``: the shared off-policy loop, or an SB3 learner's own rollout loop
    on the same recorder and evaluator."""
    cfg = resolve_run(cfg)  # every kind's config.yaml records the resolved settings (jobs.finished compares them)
    kind = algo_spec(cfg.run.algo).kind
    if kind == "planner":
        if resume is not None:
            raise ConfigError(f"--resume: {cfg.run.algo} does not train; run it again (it only evaluates)")
        return evaluate_reference(cfg, Path(run_dir))
    if kind == "sb3":
        from marl_mec.experiments.sb3 import train_sb3

        if resume is not None:
            raise ConfigError(f"--resume: {cfg.run.algo} runs are not resumable (SB3's rollout state is not "
                              "checkpointed); start the run again")  # fmt: skip
        return train_sb3(cfg, Path(run_dir))
    trainer = Trainer(cfg, run_dir)
    return trainer.run(Path(resume) if resume is not None else None)


def evaluate_reference(cfg: Config, run_dir: Path) -> dict[str, Any]:
    """The non-learning reference's run directory: its evaluation on the shared seeds (at step 0, nothing is
    trained), ``summary.json`` and ``actor.pt`` (its grid sizes only)."""
    from marl_mec.algos.reference import ReferencePolicy, reference_policy_file

    if cfg.run.env != "marl_mec":
        raise ConfigError(f"run.env: {cfg.run.env!r}; the reference plans on the marl_mec model only (allowed: marl_mec)")
    policy = ReferencePolicy(cfg.scenario, cfg.run.reference)
    rec = Recorder(cfg, run_dir)
    rows: list[dict[str, float]] = []
    t0 = time.perf_counter()
    try:
        rec.evaluate(policy, lambda: make_env(cfg), rows, 0, 0.0)
    finally:
        rec.close()
    rec.export(reference_policy_file(cfg.scenario, cfg.run.reference))
    return rec.summary({"steps": 0, "train_episodes": 0, "wall_s": time.perf_counter() - t0,
                        "threads": torch.get_num_threads(), "device": "cpu"}, rows)  # fmt: skip


def _flat(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out |= _flat(v, f"{prefix}{k}.")
        else:
            out[prefix + k] = v
    return out


def _fmt(x: Any) -> str:
    return f"{x:.10g}" if isinstance(x, float) else str(x)


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def read_run_config(run_dir: str | Path) -> Config:
    """A run directory's configuration, from its ``config.yaml``.

    :raises ConfigError: when there is none or it does not validate.
    """
    from marl_mec.config import yaml_load

    path = Path(run_dir) / "config.yaml"
    if not path.is_file():
        raise ConfigError(f"{run_dir}: no config.yaml; is this a run directory?")
    data = yaml_load(path.read_text())
    data.pop("meta", None)
    return config_from_dict(data)


def read_eval_csv(path: str | Path) -> list[dict[str, float]]:
    with open(path, newline="") as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]
