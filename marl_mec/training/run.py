"""Training entry points: a run of any learner of the registry (the shared off-policy loop, or a learner's own
loop on the same recorder and evaluator), and a population.

A run directory holds ``config.yaml`` (resolved config, package version, git revision), TensorBoard events,
``eval.csv``, ``checkpoints/{latest,previous}.pt`` (a population's: in its own directory, with
``population.json``), ``actor.pt`` and, when finished, ``summary.json``.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from marl_mec.algos.registry import algo_spec
from marl_mec.config import Config, ConfigError, config_from_dict
from marl_mec.training.checkpoint import (
    CheckpointError,
    load_checkpoint,
    save_checkpoint,
    to_arrays,
    to_tensors,
)
from marl_mec.training.loop import Trainer, checkpoint_header, refuse_other_configuration
from marl_mec.training.recorder import Recorder, atomic_write
from marl_mec.training.resolve import make_env, resolve_run


def train(cfg: Config, run_dir: str | Path, resume: str | Path | None = None) -> dict[str, Any]:
    """Train (or resume) a run of ``run.algo``: the shared off-policy loop, or the registry entry's own loop
    (SB3's rollouts, the reference's planning) on the same recorder and evaluator."""
    cfg = resolve_run(cfg)  # every kind's config.yaml records the resolved settings (jobs.finished compares them)
    spec = algo_spec(cfg.run.algo)
    if spec.run is not None:
        if resume is not None and not spec.resumable:
            why = (
                "does not train; run it again (it only evaluates)"
                if spec.kind == "planner"
                else "runs are not resumable (their own loop's state is not checkpointed); start the run again"
            )
            raise ConfigError(f"--resume: {cfg.run.algo} {why}")
        store = RunCheckpoints(cfg, Path(run_dir), Path(resume) if resume is not None else None, spec.section)
        # the recorder is opened by the learner once its settings are checked: a refused run leaves no files
        return spec.run(cfg, lambda: Recorder(cfg, Path(run_dir), purge_step=store.step), lambda: make_env(cfg), store)
    trainer = Trainer(cfg, run_dir)
    return trainer.run(Path(resume) if resume is not None else None)[0]


class RunCheckpoints:
    """The checkpoints of a learner with its own loop (``Checkpoints``): ``run_dir/checkpoints/{latest,previous}.pt``,
    written atomically with the run's configuration; the state's ``"arrays"`` travel as tensors.

    :param resume: the checkpoint to resume from; loaded and checked here (``CheckpointError``, nothing written,
        when it is not this very run's), its state then in ``resumed`` and its step in ``step``.
    :param section: the learner's config section (``run.<section>`` must be the checkpoint's).
    """

    def __init__(self, cfg: Config, run_dir: Path, resume: Path | None, section: str) -> None:
        self.cfg, self.run_dir, self.directory = cfg, run_dir, run_dir / "checkpoints"
        self.resumed: dict[str, Any] | None = None
        self.step: int | None = None
        self.path: Path | None = None
        if resume is None:
            return
        payload = load_checkpoint(resume)
        try:
            theirs = [config_from_dict(c) for c in payload["configs"]]
            state, step = payload["state"], int(payload["step"])
            state = state | {"arrays": to_arrays(state["arrays"])}
        except (KeyError, TypeError, ValueError, ConfigError) as exc:
            raise CheckpointError(f"checkpoint {resume} is not a checkpoint of a {cfg.run.algo} run ({exc})") from None
        refuse_other_configuration(resume, theirs, [cfg], section)
        self.path, self.resumed, self.step = resume, state, step

    def unfit(self, reason: str) -> CheckpointError:
        return CheckpointError(f"checkpoint {self.path} does not fit this {self.cfg.run.algo} run: {reason}")

    def save(self, state: dict[str, Any], step: int) -> Path:
        payload = checkpoint_header([self.cfg], [self.run_dir]) | {
            "step": int(step),
            "state": state | {"arrays": to_tensors(state["arrays"])},
        }
        return save_checkpoint(self.directory, payload)


POPULATION_FILE = "population.json"


def population_dir_of(run_dirs: Sequence[str | Path], root: str | Path, settings: str = "") -> Path:
    """Where a population of these member run directories keeps its checkpoints and ``population.json``:
    ``root/populations/<name>``, the name a digest of the members' directories and ``settings`` (what decides their
    numbers), so the same batch finds it again and a batch of other settings never resumes it."""
    names = "\n".join(str(Path(d).resolve()) for d in run_dirs) + "\n" + settings
    return Path(root) / "populations" / f"pop-{hashlib.sha256(names.encode()).hexdigest()[:10]}"


def train_population(
    cfgs: Sequence[Config],
    run_dirs: Sequence[str | Path],
    population_dir: str | Path,
    resume: bool | str | Path | None = False,
) -> list[dict[str, Any]]:
    """Train P same-shaped off-policy runs in one process (``Trainer``); ``population_dir`` holds the population's
    checkpoints and ``population.json`` (its members' run directories and seeds). ``resume``: continue from its
    latest checkpoint (``True``) or from the checkpoint file given."""
    pop = Path(population_dir)
    trainer = Trainer(cfgs, run_dirs, pop / "checkpoints")
    pop.mkdir(parents=True, exist_ok=True)
    members = {"run_dirs": [str(d) for d in trainer.run_dirs], "seeds": trainer.seeds, "algo": trainer.cfg.run.algo}
    atomic_write(pop / POPULATION_FILE, json.dumps(members, indent=2) + "\n")
    if resume is True:
        resume = pop / "checkpoints" / "latest.pt"
    return trainer.run(Path(resume) if resume else None)
