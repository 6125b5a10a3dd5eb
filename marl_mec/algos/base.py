"""What the training loop asks of a learner, what a learner with its own loop reports into, and the aliases the
learners and the loop share."""

from __future__ import annotations

import hashlib
import signal
import threading
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Protocol

import gymnasium as gym
import torch
from torch import Tensor, nn

from marl_mec.algos.buffer import ReplayBuffer

Stats = Mapping[str, Tensor]
"""Named statistics of one update, one value per population member (tensors [P]), e.g.
``{"losses/critic": ..., "charts/alpha": ...}``: logged as they come."""


class TrainingInterrupted(Exception):
    """SIGINT/SIGTERM arrived; a checkpoint was written at ``step``."""

    def __init__(self, signum: int, step: int, path: Path) -> None:
        super().__init__(f"interrupted by signal {signum} at step {step}; checkpoint {path}; resume with --resume")
        self.signum, self.step, self.path = signum, step, path


INTERRUPTS = (signal.SIGINT, signal.SIGTERM)


def defer_interrupts(record: Callable[[int], None]) -> dict[int, Any]:
    """Route SIGINT/SIGTERM to ``record`` (their number), for the learner to answer where it can checkpoint; the
    handlers they replace, for ``restore_interrupts``. Python delivers signals to the main thread only, so a run in
    a worker thread (a Ray Tune trial) leaves them to its host and replaces nothing."""
    if threading.current_thread() is not threading.main_thread():
        return {}
    return {s: signal.signal(s, lambda signum, _: record(signum)) for s in INTERRUPTS}


def restore_interrupts(old: Mapping[int, Any]) -> None:
    """Put back the handlers ``defer_interrupts`` replaced."""
    for s, h in old.items():
        signal.signal(s, h)


Times = Mapping[str, float]
"""A run's training seconds so far on both clocks, ``{"wall_s": ..., "cpu_s": ...}`` (``RunClock.times``)."""


class Learner(Protocol):
    """An off-policy learner on the shared loop (``marl_mec.training.loop``): the loop collects, stores,
    evaluates, logs and checkpoints; the learner only updates.

    A learner holds ``population`` members (P; a solo run is 1): ``act`` maps observations [P, batch, obs_dim] to
    actions [P, batch, act_dim] in [-1, 1]; ``update`` returns statistics with one value per member ([P]);
    ``export(p)`` is member p's acting policy as weights-only data (what its ``actor.pt`` holds).
    """

    updates: int
    population: int

    @property
    def actor(self) -> nn.Module: ...  # read-only here, so a learner's own actor class satisfies it

    def update(self, buffer: ReplayBuffer) -> Stats: ...

    def act(self, obs: Tensor, deterministic: bool = False) -> Tensor: ...

    def state_dict(self) -> dict[str, Any]: ...

    def load_state_dict(self, state: dict[str, Any]) -> None: ...

    def export(self, member: int = 0) -> dict[str, Any]: ...


class Reporter(Protocol):
    """The run directory a learner with its own loop (SB3's, the reference's) reports into: the training layer's
    ``Recorder`` (``marl_mec.training.recorder``); the registry entry's ``run`` is handed a function that opens
    it, to call once its settings are checked (a refused run leaves no files), and closes it."""

    def stats(self, stats: Mapping[str, Any], step: int) -> None: ...

    def episodes(self, returns: list[float], totals: list[dict[str, float]], step: int) -> None: ...

    def evaluate(
        self, policy: Any, make_env: Callable[[], gym.Env], rows: list[dict[str, float]], step: int, times: Times
    ) -> dict[str, float]: ...

    def export(self, policy_file: dict[str, Any]) -> None: ...

    def summary(self, fields: dict[str, Any], rows: list[dict[str, float]]) -> dict[str, Any]: ...

    def close(self) -> None: ...


class Checkpoints(Protocol):
    """The checkpoints of a learner with its own loop (``AlgoSpec.resumable``): the training layer's
    ``RunCheckpoints`` (``marl_mec.training.run``) writes the file (atomic, weights-only, with the run's configuration)
    and checks, before the learner sees it, that a checkpoint resumed from belongs to this very run.

    A state is a dict whose ``"arrays"`` entry holds numpy arrays and plain data (carried as tensors in the file and
    given back as arrays) and whose other entries hold tensors and plain data as they are (state dicts, RNG states).
    ``resumed``: the state of the checkpoint this run resumes from, ``None`` on a fresh start."""

    resumed: dict[str, Any] | None

    def save(self, state: dict[str, Any], step: int) -> Path: ...

    def unfit(self, reason: str) -> Exception:
        """The error to raise when the resumed state does not fit the learner (naming the checkpoint)."""
        ...


class RunClock:
    """A run's seconds of training (collection, updates, evaluations) on two clocks, carried over a resume:
    wall-clock, and this process's CPU time over all its threads (core-seconds: a run that shares its cores with
    other work is not charged while it waits for one). ``run.time_budget_s`` (when set) counts the one
    ``run.time_clock`` names; once it is spent every learner's loop ends on the step it is on, evaluates there and
    says so in its summary (``out_of_time``)."""

    def __init__(self, run: Any, wall_s: float = 0.0, cpu_s: float = 0.0) -> None:
        self.budget_s, self.clock = float(run.time_budget_s), run.time_clock
        self._wall0 = time.perf_counter() - wall_s
        self._cpu0 = time.process_time() - cpu_s

    @property
    def wall_s(self) -> float:
        return time.perf_counter() - self._wall0

    @property
    def cpu_s(self) -> float:
        return time.process_time() - self._cpu0

    def times(self) -> dict[str, float]:
        return {"wall_s": self.wall_s, "cpu_s": self.cpu_s}

    def out_of_time(self) -> bool:
        return bool(self.budget_s) and (self.cpu_s if self.clock == "cpu" else self.wall_s) >= self.budget_s


def params_checksum(module: nn.Module | dict[str, torch.Tensor]) -> str:
    """SHA-256 of a module's parameters (or of a state dict): equal runs give equal checksums."""
    h = hashlib.sha256()
    state = module.state_dict() if isinstance(module, nn.Module) else module
    for p in state.values():
        h.update(p.detach().cpu().numpy().tobytes())
    return h.hexdigest()[:16]
