"""What a batch runs, planned: jobs and units (a solo run, or a population of same-shaped off-policy jobs), the
check of existing runs against their jobs' settings, moving runs aside, packing jobs into populations, and
running one unit, resuming it from its checkpoint where it has one. ``marl_mec.studies.jobs`` runs the units.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

from marl_mec.config import ConfigError

MAX_POPULATION = 8


class Job(NamedTuple):
    run_dir: str
    overrides: tuple[str, ...]  # --set items on top of the base config
    base: str | None = None  # base config file (None: the paper's defaults)


class BatchConflict(ConfigError):
    """Runs in the batch's directory were made with other settings; nothing was run or changed."""


@dataclass(frozen=True)
class Unit:
    """What one worker runs: one job, or a population of same-shaped off-policy jobs (``population_dir`` set)."""

    jobs: tuple[Job, ...]
    population_dir: str | None = None

    @property
    def name(self) -> str:
        return self.jobs[0].run_dir if self.population_dir is None else f"{self.population_dir} ({len(self.jobs)} runs)"


def job_config(job: Job) -> Any:
    from marl_mec.config import load_config

    return load_config(job.base, [*job.overrides, "run.progress=false", "run.threads=1"])


def relevant(cfg: Any) -> dict[str, Any]:
    """What decides a run's numbers: the scenario and the run settings with only its own learner's section (a
    changed default of another learner must not invalidate finished runs), less what a resume may change."""
    from marl_mec.algos.registry import ALGOS, algo_spec
    from marl_mec.config import config_to_dict, flat_keys
    from marl_mec.training.loop import RESUMABLE_CHANGES

    data = config_to_dict(cfg)
    own = algo_spec(cfg.run.algo).section
    data["run"] = {k: v for k, v in data["run"].items() if k == own or k not in {a.section for a in ALGOS.values()}}
    return {k: v for k, v in flat_keys(data).items() if k not in RESUMABLE_CHANGES}


def settings_diff(job: Job) -> list[str] | None:
    """The settings in which the run in ``job.run_dir`` differs from the job (``[]``: none); ``None`` when the
    directory holds no readable run configuration."""
    from marl_mec.training.recorder import read_run_config
    from marl_mec.training.run import resolve_run

    d = Path(job.run_dir)
    if not (d / "config.yaml").is_file():
        return None
    try:
        theirs = relevant(read_run_config(d))
    except ConfigError:
        return ["config.yaml (unreadable)"]
    mine = relevant(resolve_run(job_config(job)))
    return sorted(k for k in set(theirs) | set(mine) if theirs.get(k) != mine.get(k))


def finished_summary(job: Job) -> dict[str, Any] | None:
    """The run's ``summary.json`` if the run is finished: made with this job's configuration and trained the job's
    whole budget (a run of a smaller budget is not finished: it resumes from its last checkpoint and is extended);
    None otherwise."""
    summary = Path(job.run_dir) / "summary.json"
    if not summary.is_file() or settings_diff(job) != []:
        return None
    try:
        facts = json.loads(summary.read_text())
    except (OSError, ValueError):
        return None
    steps = facts.get("steps")
    cfg = job_config(job)
    from marl_mec.algos.registry import algo_spec

    # the reference trains nothing (its steps are 0): its budget is its evaluation; a run of a time budget ends when
    # the budget is spent, whatever its steps
    done = (
        algo_spec(cfg.run.algo).kind == "planner"
        or bool(facts.get("out_of_time"))
        or (steps is not None and steps >= cfg.run.total_steps)
    )
    return facts if done else None


def finished(job: Job) -> bool:
    """The run is finished (:func:`finished_summary`)."""
    return finished_summary(job) is not None


def has_files(d: Path) -> bool:
    return d.is_dir() and any(d.iterdir())


def move_aside(run_dir: str | Path, root: Path, stamp: str, why: str) -> Path:
    """Move a run directory under ``root/superseded/<stamp>/`` (its path below ``root`` kept); nothing is deleted."""
    from tqdm import tqdm

    src = Path(run_dir)
    try:
        rel = src.resolve().relative_to(root.resolve())
    except ValueError:
        rel = Path(src.name)
    dst = root / "superseded" / stamp / rel
    dst.parent.mkdir(parents=True, exist_ok=True)
    shutil.move(str(src), str(dst))
    tqdm.write(f"{run_dir}: {why}; moved aside to {dst}")
    return dst


def default_population(group: int, workers: int) -> int:
    """Members per population for ``group`` same-shaped jobs on ``workers`` workers: every worker busy, at most
    ``MAX_POPULATION`` (beyond it a population's step outgrows the caches for little gain, ``bench redq``)."""
    return max(1, min(MAX_POPULATION, math.ceil(group / max(workers, 1))))


def plan(jobs: Sequence[Job], root: Path, workers: int, population: int | None) -> list[Unit]:
    """Units over *all* the jobs (finished or not, in job order): same-shaped off-policy jobs packed into
    populations of ``population`` (``None``: ``default_population``), the rest one job a unit."""
    from marl_mec.algos.registry import algo_spec
    from marl_mec.training.resolve import population_key
    from marl_mec.training.run import population_dir_of

    groups: dict[str, list[Job]] = {}
    units: list[tuple[int, Unit]] = []  # (position of the unit's first job, unit): units run in the jobs' order
    at = {j: i for i, j in enumerate(jobs)}
    for j in jobs:
        try:
            cfg = job_config(j)
        except ConfigError:  # a bad job runs alone, fails in its worker and is reported with the others
            units.append((at[j], Unit((j,))))
            continue
        # A run with a wall-clock budget trains alone: in a population its members would share its seconds.
        packable = (
            algo_spec(cfg.run.algo).kind == "off_policy" and cfg.run.env == "marl_mec" and not cfg.run.time_budget_s
        )
        if packable and population != 1:
            groups.setdefault(json.dumps(population_key(cfg), sort_keys=True, default=str), []).append(j)
        else:
            units.append((at[j], Unit((j,))))
    for members in groups.values():
        size = population or default_population(len(members), workers)
        for i in range(0, len(members), size):
            chunk = tuple(members[i : i + size])
            settings = json.dumps([relevant(job_config(c)) for c in chunk], sort_keys=True, default=str)
            pop = None if len(chunk) == 1 else str(population_dir_of([c.run_dir for c in chunk], root, settings))
            units.append((at[chunk[0]], Unit(chunk, pop)))
    return [u for _, u in sorted(units, key=lambda x: x[0])]


def prepare(jobs: Sequence[Job], root: Path, supersede: bool) -> tuple[list[Job], str]:
    """Classify the jobs; refuse (``BatchConflict``) or move aside runs made with other settings; returns the jobs
    left to run and the time stamp of this batch's ``superseded/`` folder."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    conflicts: list[tuple[Job, list[str]]] = []
    todo = []
    for j in jobs:
        diff = settings_diff(j)
        if diff:
            conflicts.append((j, diff))
        if not finished(j):
            todo.append(j)
    if conflicts and not supersede:
        lines = [f"  {j.run_dir}: {', '.join(d[:6])}{' ...' if len(d) > 6 else ''}" for j, d in conflicts[:20]]
        more = f"\n  ... and {len(conflicts) - 20} more" if len(conflicts) > 20 else ""
        raise BatchConflict(
            f"{len(conflicts)} run(s) in {root} were made with other settings (nothing was run or "
            "changed):\n"
            + "\n".join(lines)
            + more
            + f"\nkeep them and choose another --out, or pass --supersede to move them aside to "
            f"{root / 'superseded' / '<time>'} and run them again"
        )
    for j, _ in conflicts:
        move_aside(j.run_dir, root, stamp, "made with other settings")
    return todo, stamp


def resumable(unit: Unit) -> Path | None:
    """The checkpoint a unit resumes from, when it has one."""
    d = Path(unit.population_dir) if unit.population_dir else Path(unit.jobs[0].run_dir)
    latest = d / "checkpoints" / "latest.pt"
    return latest if latest.is_file() else None


def adopt_population(unit: Unit, root: Path) -> None:
    """A population whose checkpoints sit under another name (``root/populations/*``, e.g. written by a version
    that named them otherwise) but hold exactly this unit's members is moved to the unit's own directory, so that
    it resumes instead of restarting; its checkpoint's configuration is still checked when it loads."""
    from tqdm import tqdm

    from marl_mec.training.run import POPULATION_FILE

    if unit.population_dir is None or resumable(unit) is not None:
        return
    mine = [str(Path(j.run_dir).resolve()) for j in unit.jobs]
    for other in sorted((root / "populations").glob(f"*/{POPULATION_FILE}")):
        try:
            theirs = [str(Path(d).resolve()) for d in json.loads(other.read_text())["run_dirs"]]
        except (OSError, ValueError, KeyError, TypeError):
            continue
        if (
            theirs == mine
            and (other.parent / "checkpoints" / "latest.pt").is_file()
            and _same_settings(unit, other.parent)
        ):
            target = Path(unit.population_dir)
            if target.exists():
                move_aside(target, root, time.strftime("%Y%m%d-%H%M%S"), "an empty population directory")
            os.replace(other.parent, target)
            tqdm.write(f"{unit.name}: its checkpoints were in {other.parent}; moved to {target} to resume")
            return


def _same_settings(unit: Unit, population_dir: Path) -> bool:
    """Whether a population's latest checkpoint was made with exactly the unit's settings, member for member."""
    from marl_mec.config import config_from_dict
    from marl_mec.training.checkpoint import CheckpointError, load_checkpoint
    from marl_mec.training.run import resolve_run

    try:
        saved = [
            relevant(config_from_dict(c))
            for c in load_checkpoint(population_dir / "checkpoints" / "latest.pt")["configs"]
        ]
    except (CheckpointError, ConfigError, KeyError, TypeError):
        return False
    return saved == [relevant(resolve_run(job_config(j))) for j in unit.jobs]


def run_unit(unit: Unit) -> None:
    """Train one unit: resume it from its checkpoint when it has one (from the one before, ``previous.pt``, when the
    latest is corrupt: a crash while writing), else start it (a partial run without a checkpoint was moved aside
    before). One torch thread; memory as the process's environment says (a worker of ``marl-mec`` inherits the
    CLI's ``marl_mec.training.memory`` settings)."""
    import torch

    from marl_mec.training.checkpoint import PREVIOUS, CheckpointError
    from marl_mec.training.run import train, train_population

    torch.set_num_threads(1)
    resume = resumable(unit)
    cfgs = [job_config(j) for j in unit.jobs]

    def go(path: Path | None) -> None:
        if unit.population_dir is None:
            train(cfgs[0], unit.jobs[0].run_dir, resume=path)
        else:
            train_population(cfgs, [j.run_dir for j in unit.jobs], unit.population_dir, resume=path)

    try:
        go(resume)
    except CheckpointError as exc:
        previous = None if resume is None else resume.with_name(PREVIOUS)
        if previous is None or "corrupt" not in str(exc) or not previous.is_file():
            raise
        print(f"{unit.name}: {exc}; resuming from {previous}", file=sys.stderr, flush=True)
        go(previous)
