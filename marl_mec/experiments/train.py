"""The training loop shared by the learners: collection, evaluation, logging, checkpoints and resume.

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
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import Any

import gymnasium as gym
import numpy as np
import torch
import yaml

from marl_mec import __version__
from marl_mec.algos.buffer import ReplayBuffer
from marl_mec.algos.policy import ActorPolicy
from marl_mec.algos.redq import REDQ, TrainStats
from marl_mec.config import Config, ConfigError, config_from_dict, config_to_dict, dump_config
from marl_mec.experiments.checkpoint import CheckpointError, load_checkpoint, save_checkpoint, to_arrays, to_tensors
from marl_mec.experiments.env_state import EpisodeLog, env_state, restore_env
from marl_mec.experiments.evaluate import evaluate_policy, summarise
from marl_mec.rng import generator_from_state

EVAL_FIELDS = ("step", "wall_s", "return_mean", "return_ci95", "energy_J_mean", "energy_J_ci95",
               "deadline_violation_rate_mean", "outage_rate_mean", "battery_violation_mean")  # fmt: skip


class TrainingInterrupted(Exception):
    """SIGINT/SIGTERM arrived; a checkpoint was written at ``step``."""

    def __init__(self, signum: int, step: int, path: Path) -> None:
        super().__init__(f"interrupted by signal {signum} at step {step}; checkpoint {path}; resume with --resume")
        self.signum, self.step, self.path = signum, step, path


def make_env(cfg: Config) -> gym.Env:
    """The training/evaluation env: the scenario's single-agent MDP, or any Gymnasium id."""
    from marl_mec.envs import MecEnv  # also registers the marl_mec/* Gymnasium ids

    if cfg.run.env == "marl_mec":
        return MecEnv(cfg.scenario)
    try:
        return gym.make(cfg.run.env)
    except gym.error.Error as exc:
        raise ConfigError(f"run.env: {cfg.run.env!r} is not 'marl_mec' nor a registered Gymnasium id ({exc})") from None


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise ConfigError("run.device: 'cuda' was asked for but torch sees no CUDA device; use cpu or auto")
    return torch.device(name)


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
    ep_return: float = 0.0
    wall_s: float = 0.0
    eval_rows: list[dict[str, float]] = field(default_factory=list)
    last_eval_energy: float = float("nan")


class Trainer:
    """Runs one learner on one env for ``run.total_steps`` steps, resumable.

    :param cfg: the resolved configuration.
    :param run_dir: where the run's files go.
    :param make_env_fn: builds the env (default: ``make_env(cfg)``).
    """

    def __init__(self, cfg: Config, run_dir: str | Path, make_env_fn: Callable[[], gym.Env] | None = None) -> None:
        self.cfg = cfg
        self.run_dir = Path(run_dir)
        self.make_env = make_env_fn or (lambda: make_env(cfg))
        run = cfg.run
        if run.threads:
            torch.set_num_threads(run.threads)
        self.device = resolve_device(run.device)
        self.env = self.make_env()
        obs_space, act_space = self.env.observation_space, self.env.action_space
        if not isinstance(act_space, gym.spaces.Box) or not isinstance(obs_space, gym.spaces.Box):
            raise ValueError("REDQ needs Box observation and action spaces")
        self.obs_dim, self.act_dim = int(np.prod(obs_space.shape)), int(np.prod(act_space.shape))
        self.learner = REDQ(self.obs_dim, self.act_dim, run.redq, self.device, seed=run.seed)
        self.buffer = ReplayBuffer(self.obs_dim, self.act_dim, run.redq.buffer_size, self.device)
        self.policy = ActorPolicy(self.learner.actor, act_space, self.device)
        self.rng = np.random.default_rng(run.seed)
        self.episode_log = EpisodeLog()
        self.state = LoopState()
        self.obs: np.ndarray | None = None
        self._signal: int | None = None

    # ------------------------------------------------------------------------------------- checkpoint
    def _payload(self) -> dict[str, Any]:
        return {
            "format": 2, "version": __version__, "config": config_to_dict(self.cfg),
            "obs_dim": self.obs_dim, "act_dim": self.act_dim,
            "learner": self.learner.state_dict(), "buffer": self.buffer.state_dict(),
            "numpy_rng": self.rng.bit_generator.state, "torch_rng": torch.get_rng_state(),
            "cuda_rng": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else None,
            "env": env_state(self.env, self.episode_log), "obs": to_tensors(self.obs),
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
        if theirs.scenario != mine.scenario or theirs.run.redq != mine.run.redq or theirs.run.env != mine.run.env:
            mine_flat = _flat(config_to_dict(mine))
            diff = [k for k, v in _flat(config_to_dict(theirs)).items() if mine_flat.get(k) != v]
            allowed = {"run.total_steps", "run.device", "run.threads", "run.progress", "run.eval_every", "run.log_every",
                       "run.checkpoint_every"}  # fmt: skip
            diff = [k for k in diff if k not in allowed]
            raise CheckpointError(f"checkpoint {path} belongs to another configuration (differs in {', '.join(diff)})")
        if dims != (self.obs_dim, self.act_dim):
            raise CheckpointError(f"checkpoint {path}: dimensions {dims[0]}/{dims[1]} differ")
        log = EpisodeLog()
        obs = to_arrays(payload.get("obs"))
        env = restore_env(self.make_env, payload.get("env", {}), obs, log)
        try:
            learner = REDQ(self.obs_dim, self.act_dim, self.cfg.run.redq, self.device, seed=self.cfg.run.seed)
            learner.load_state_dict(payload["learner"])
            buffer = ReplayBuffer(self.obs_dim, self.act_dim, self.cfg.run.redq.buffer_size, self.device)
            buffer.load_state_dict(payload["buffer"])
            rng = generator_from_state(payload["numpy_rng"])
            loop = LoopState(**payload["loop"])
            torch_rng = payload["torch_rng"]
            if not (isinstance(torch_rng, torch.Tensor) and torch_rng.dtype == torch.uint8):
                raise TypeError("torch_rng is not a byte tensor")
        except (KeyError, RuntimeError, ValueError, TypeError) as exc:
            env.close()
            raise CheckpointError(f"checkpoint {path} does not fit this run: {exc}") from None
        # Everything loaded: only now replace the live objects.
        self.env.close()
        self.env, self.learner, self.buffer, self.episode_log = env, learner, buffer, log
        self.policy = ActorPolicy(self.learner.actor, self.env.action_space, self.device)
        self.rng, self.obs, self.state = rng, obs, loop
        torch.set_rng_state(torch_rng)
        if payload.get("cuda_rng") is not None and torch.cuda.is_available():
            torch.cuda.set_rng_state_all(payload["cuda_rng"])

    # ------------------------------------------------------------------------------------------- files
    def _write_config(self) -> None:
        meta = {"version": __version__, "git_revision": git_revision()}
        text = dump_config(self.cfg) + yaml.safe_dump({"meta": meta}, sort_keys=False)
        _atomic_write(self.run_dir / "config.yaml", text)

    def _write_eval_csv(self) -> None:
        lines = [",".join(EVAL_FIELDS)]
        for row in self.state.eval_rows:
            lines.append(",".join(_fmt(row.get(k, float("nan"))) for k in EVAL_FIELDS))
        _atomic_write(self.run_dir / "eval.csv", "\n".join(lines) + "\n")

    def evaluate(self) -> dict[str, float]:
        run = self.cfg.run
        seeds = [run.eval_seed + i for i in range(run.eval_episodes)]
        self.learner.actor.eval()
        rows = evaluate_policy(self.make_env, self.policy, seeds)
        self.learner.actor.train()
        return summarise(rows)

    # -------------------------------------------------------------------------------------------- loop
    def _on_signal(self, signum: int, frame: FrameType | None) -> None:
        self._signal = signum

    def run(self, resume: Path | None = None) -> dict[str, Any]:
        """Train to ``run.total_steps``; returns the summary (also written to ``summary.json``)."""
        from torch.utils.tensorboard import SummaryWriter
        from tqdm import tqdm

        cfg, run, redq = self.cfg, self.cfg.run, self.cfg.run.redq
        self.run_dir.mkdir(parents=True, exist_ok=True)
        if resume is not None:
            self.restore(resume)
        self._write_config()
        st = self.state
        writer = SummaryWriter(str(self.run_dir), purge_step=st.step if resume is not None else None)
        if resume is None:
            writer.add_text("hyperparameters", hyperparameter_table(cfg))
            self.obs, _ = self.episode_log.reset(self.env, run.seed)
        env, learner, buffer, log = self.env, self.learner, self.buffer, self.episode_log
        low, high = env.action_space.low, env.action_space.high
        old_handlers = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        bar = tqdm(total=run.total_steps, initial=st.step, disable=not run.progress, unit="step", dynamic_ncols=True)
        t_start, step_at_start = time.perf_counter(), st.step
        wall_at_start = st.wall_s
        stats: TrainStats | None = None
        sps_t, sps_step = time.perf_counter(), st.step
        try:
            while st.step < run.total_steps:
                if self._signal is not None:
                    st.wall_s = wall_at_start + time.perf_counter() - t_start
                    path = self.checkpoint()
                    raise TrainingInterrupted(self._signal, st.step, path)
                obs = self.obs
                if st.step < redq.random_steps:
                    a_env = self.rng.uniform(low, high)
                else:
                    a_env = self.policy.act(obs, deterministic=False)
                next_obs, reward, terminated, truncated, info = log.step(env, a_env)
                buffer.add(obs, self.policy.from_env(a_env), float(reward), next_obs, bool(terminated))
                st.ep_return += float(reward)
                st.step += 1
                step = st.step
                if terminated or truncated:
                    st.episodes += 1
                    writer.add_scalar("charts/episodic_return", st.ep_return, step)
                    ep = info.get("episode_totals", {})
                    for key, tag in (("energy_J", "episodic_energy_J"), ("outage_rate", "outage_rate"),
                                     ("deadline_violation_rate", "deadline_violation_rate")):  # fmt: skip
                        if key in ep:
                            writer.add_scalar(f"charts/{tag}", ep[key], step)
                    st.ep_return = 0.0
                    next_obs, _ = log.reset(env)
                self.obs = next_obs
                if step > redq.random_steps and buffer.size >= redq.batch_size:
                    stats = learner.train(buffer)
                if step % run.log_every == 0:
                    now = time.perf_counter()
                    sps = (step - sps_step) / max(now - sps_t, 1e-9)
                    sps_t, sps_step = now, step
                    writer.add_scalar("charts/SPS", sps, step)
                    if stats is not None:
                        writer.add_scalar("losses/critic", stats.critic_loss, step)
                        writer.add_scalar("losses/actor", stats.actor_loss, step)
                        writer.add_scalar("losses/alpha", stats.alpha_loss, step)
                        writer.add_scalar("charts/alpha", stats.alpha, step)
                        writer.add_scalar("losses/q_mean", stats.q_mean, step)
                        writer.add_scalar("losses/log_prob", stats.log_prob, step)
                    bar.set_postfix(SPS=f"{sps:.0f}", eval_J=f"{st.last_eval_energy:.3g}", refresh=False)
                if step % run.eval_every == 0 or step == run.total_steps:
                    summ = self.evaluate()
                    st.wall_s = wall_at_start + time.perf_counter() - t_start
                    row = {"step": step, "wall_s": st.wall_s} | summ
                    st.eval_rows.append(row)
                    st.last_eval_energy = summ.get("energy_J_mean", summ["return_mean"])
                    writer.add_scalar("eval/return", summ["return_mean"], step)
                    if "energy_J_mean" in summ:
                        writer.add_scalar("eval/energy_J", summ["energy_J_mean"], step)
                        writer.add_scalar("eval/outage_rate", summ["outage_rate_mean"], step)
                        writer.add_scalar("eval/deadline_violation_rate", summ["deadline_violation_rate_mean"], step)
                    self._write_eval_csv()
                    bar.set_postfix(eval_J=f"{st.last_eval_energy:.3g}", refresh=False)
                if step % run.checkpoint_every == 0:
                    st.wall_s = wall_at_start + time.perf_counter() - t_start
                    self.checkpoint()
                bar.update(1)
        finally:
            bar.close()
            writer.flush()
            writer.close()
            for s, h in old_handlers.items():
                signal.signal(s, h)
        st.wall_s = wall_at_start + time.perf_counter() - t_start
        self.checkpoint()
        torch.save({"actor": learner.actor.state_dict(), "obs_dim": self.obs_dim, "act_dim": self.act_dim,
                    "config": config_to_dict(cfg)}, self.run_dir / "actor.pt")  # fmt: skip
        final = st.eval_rows[-1] if st.eval_rows else {}
        summary = {
            "algo": run.algo, "env": run.env, "scheme": cfg.scenario.scheme, "num_users": cfg.scenario.num_users,
            "seed": run.seed, "steps": st.step, "train_episodes": st.episodes, "wall_s": st.wall_s,
            "steps_this_session": st.step - step_at_start, "threads": torch.get_num_threads(),
            "device": str(self.device), "eval_episodes": run.eval_episodes,
            "actor_checksum": params_checksum(learner.actor), "critic_updates": learner.updates,
        } | {k: v for k, v in final.items() if k not in ("step", "wall_s", "episodes")}  # fmt: skip
        _atomic_write(self.run_dir / "summary.json", json.dumps(summary, indent=2) + "\n")
        return summary


def train(cfg: Config, run_dir: str | Path, resume: str | Path | None = None,
          make_env_fn: Callable[[], gym.Env] | None = None) -> dict[str, Any]:  # fmt: skip
    """Train (or resume) a run; see ``Trainer``."""
    trainer = Trainer(cfg, run_dir, make_env_fn)
    return trainer.run(Path(resume) if resume is not None else None)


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


def read_eval_csv(path: str | Path) -> list[dict[str, float]]:
    with open(path, newline="") as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]
