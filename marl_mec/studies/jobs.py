"""Many training runs as one resumable batch that never deletes a run.

- A finished run (``summary.json``) made with the job's settings is reused.
- A finished or partial run made with *other* settings is never deleted: the batch refuses before any work
  starts (``BatchConflict``, exit 2), naming the runs and the settings that differ, unless asked to move them
  aside (``supersede``: under ``ROOT/superseded/<time>/``) and run them again.
- An interrupted off-policy run resumes from its latest checkpoint (a population from its population's); a run
  that cannot resume (SB3 learners, the reference, a run with no checkpoint yet) is moved aside, restarted, and
  said so.
- Same-shaped off-policy jobs are packed into populations (``population``; by default enough to keep every worker
  busy, at most ``MAX_POPULATION``), trained together in one process; the packing is computed over all of a
  batch's jobs, finished or not, so a rerun finds the same populations and their checkpoints.
- Units (a solo run or a population) run as separate processes, at most ``workers`` at once, one torch thread
  each, or as Ray Tune trials; a unit that fails (an exception, or its process killed) is retried once, resuming
  from its checkpoint; the jobs that failed twice are returned, and the callers exit non-zero naming them.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import sys
import time
import traceback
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


def finished(job: Job) -> bool:
    """The run has its ``summary.json`` and was made with this job's configuration."""
    return (Path(job.run_dir) / "summary.json").is_file() and settings_diff(job) == []


def _has_files(d: Path) -> bool:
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
        if algo_spec(cfg.run.algo).kind == "off_policy" and cfg.run.env == "marl_mec" and population != 1:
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
        raise BatchConflict(f"{len(conflicts)} run(s) in {root} were made with other settings (nothing was run or "
                            "changed):\n" + "\n".join(lines) + more +
                            f"\nkeep them and choose another --out, or pass --supersede to move them aside to "
                            f"{root / 'superseded' / '<time>'} and run them again")  # fmt: skip
    for j, _ in conflicts:
        move_aside(j.run_dir, root, stamp, "made with other settings")
    return todo, stamp


def _resumable(unit: Unit) -> Path | None:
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

    if unit.population_dir is None or _resumable(unit) is not None:
        return
    mine = [str(Path(j.run_dir).resolve()) for j in unit.jobs]
    for other in sorted((root / "populations").glob(f"*/{POPULATION_FILE}")):
        try:
            theirs = [str(Path(d).resolve()) for d in json.loads(other.read_text())["run_dirs"]]
        except (OSError, ValueError, KeyError, TypeError):
            continue
        if theirs == mine and (other.parent / "checkpoints" / "latest.pt").is_file() and _same_settings(unit, other.parent):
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
        saved = [relevant(config_from_dict(c)) for c in load_checkpoint(population_dir / "checkpoints" / "latest.pt")["configs"]]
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
    resume = _resumable(unit)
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


def _die_with_parent() -> None:
    """Linux: SIGTERM this worker when the batch's process dies (even by SIGKILL), so no orphan trains on; the
    worker then checkpoints and exits (the loop's signal handler)."""
    import ctypes
    import signal

    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _unit_main(unit: Unit, err_file: str) -> None:
    """A worker process: one unit; on failure its error goes to ``err_file`` and the exit status is 1."""
    _die_with_parent()
    try:
        run_unit(unit)
    except BaseException as exc:  # noqa: BLE001 - reported by the parent, which retries
        Path(err_file).write_text(f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}")
        sys.exit(1)


BACKENDS = ("local", "ray")


def run_jobs(jobs: Sequence[Job], workers: int | None = None, desc: str = "runs", backend: str = "local",
             ray_address: str | None = None, population: int | None = None, supersede: bool = False,
             root: str | Path | None = None) -> list[Job]:  # fmt: skip
    """Train every job that has not finished (see the module's description), on ``backend``: ``local``, separate
    processes, at most ``workers`` at once (default: the cores); ``ray``, Ray Tune trials of one CPU each
    (``ray_address``: a cluster, else a local Ray). Returns the jobs that failed twice.

    :param population: members per population (1: no populations; ``None``: ``default_population``).
    :param supersede: move runs made with other settings aside and run them again, instead of refusing.
    :param root: the batch's directory (default: the run directories' common parent).
    :raises BatchConflict: runs made with other settings, without ``supersede``.
    """
    from tqdm import tqdm

    if backend not in BACKENDS:
        raise ValueError(f"backend: {backend!r} is not one of {', '.join(BACKENDS)}")
    if not jobs:
        return []
    root = Path(root) if root is not None else Path(os.path.commonpath([str(Path(j.run_dir).resolve()) for j in jobs]))
    if len(jobs) == 1 and root == Path(jobs[0].run_dir).resolve():
        root = root.parent
    todo, stamp = prepare(jobs, root, supersede)
    workers = workers or max(1, os.cpu_count() or 1)
    pending = set(todo)
    units = [Unit(tuple(j for j in u.jobs if j in pending), u.population_dir) for u in plan(jobs, root, workers, population)]
    units = [u for u in units if u.jobs]
    for u in units:
        adopt_population(u, root)
    for u in units:  # a unit left half-way without a checkpoint cannot resume: its files are moved aside
        if _resumable(u) is None:
            for j in u.jobs:
                if _has_files(Path(j.run_dir)):
                    move_aside(j.run_dir, root, stamp, "interrupted with no checkpoint to resume from (SB3 runs and "
                               "the reference cannot resume); starting it again")  # fmt: skip
        elif u.population_dir is None:
            tqdm.write(f"{u.jobs[0].run_dir}: resuming from its checkpoint")
        else:
            tqdm.write(f"{u.name}: resuming the population from its checkpoint")
    if backend == "ray":
        return _run_ray(units, ray_address, desc)
    return _run_local(units, workers, len(jobs), len(jobs) - len(todo), desc, root)


def _run_local(units: list[Unit], workers: int, total: int, done: int, desc: str, root: Path) -> list[Job]:
    """The units as worker processes (spawned), at most ``workers`` at once; each failure retried once."""
    import multiprocessing
    from multiprocessing.connection import wait

    from tqdm import tqdm

    ctx = multiprocessing.get_context("spawn")
    errors = root / ".batch"
    errors.mkdir(parents=True, exist_ok=True)
    queue = list(units)
    tries = dict.fromkeys(units, 0)
    running: dict[int, tuple[Unit, Path, Any]] = {}  # a process's sentinel -> its unit, error file, process
    failed: list[Job] = []
    with tqdm(total=total, initial=done, unit="run", desc=desc) as bar:
        while queue or running:
            while queue and len(running) < workers:
                u = queue.pop(0)
                err = errors / f"unit-{abs(hash(u)) % 10**10}.err"
                err.unlink(missing_ok=True)
                proc = ctx.Process(target=_unit_main, args=(u, str(err)), daemon=False)
                proc.start()
                running[proc.sentinel] = (u, err, proc)
            for s in wait(list(running)):
                u, err, proc = running.pop(s)  # type: ignore[call-overload]
                proc.join()
                if proc.exitcode == 0:
                    bar.update(len(u.jobs))
                    continue
                why = err.read_text().splitlines()[0] if err.is_file() else f"its process ended with status {proc.exitcode}"
                tries[u] += 1
                again = tries[u] < 2
                tqdm.write(f"{u.name}: failed ({why}); {'retrying (resuming from its checkpoint)' if again else 'giving up'}")
                if again:
                    if _resumable(u) is None:
                        for j in u.jobs:
                            if _has_files(Path(j.run_dir)):
                                move_aside(j.run_dir, root, time.strftime("%Y%m%d-%H%M%S"), "failed with no checkpoint")
                    queue.append(u)
                else:
                    failed.extend(u.jobs)
                    bar.update(len(u.jobs))
    return failed


def _ray_trial(config: dict[str, Any]) -> None:
    """One Ray Tune trial: one unit (a run or a population), into its own run directories (a local run's layout)."""
    from ray import tune

    spec = config["unit"]
    unit = Unit(tuple(Job(j["run_dir"], tuple(j["overrides"]), j["base"]) for j in spec["jobs"]), spec["population_dir"])
    run_unit(unit)
    tune.report({"finished": 1})


def _run_ray(units: list[Unit], address: str | None, desc: str) -> list[Job]:
    """The units as Ray Tune trials: ``tune.Tuner`` over a grid of them, one CPU each, each failed trial retried
    once (``FailureConfig(max_failures=1)``), resuming from its checkpoint."""
    try:
        import ray
        from ray import tune
    except ImportError:
        raise ValueError("backend ray needs the extra: pip install 'marl-mec[sweep]' (ray[tune])") from None
    if not units:
        return []
    started = not ray.is_initialized()
    if started:
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    absolute = lambda p: None if p is None else str(Path(p).resolve())  # noqa: E731
    try:
        space = [{"jobs": [{"run_dir": absolute(j.run_dir), "overrides": list(j.overrides), "base": absolute(j.base)}
                           for j in u.jobs], "population_dir": absolute(u.population_dir)} for u in units]  # fmt: skip
        storage = Path(units[0].jobs[0].run_dir).resolve().parent / "_ray"
        tuner = tune.Tuner(
            tune.with_resources(_ray_trial, {"cpu": 1}),
            param_space={"unit": tune.grid_search(space)},
            run_config=tune.RunConfig(name=desc.replace(" ", "_").replace("(", "").replace(")", ""),
                                      storage_path=str(storage), verbose=1,
                                      failure_config=tune.FailureConfig(max_failures=1)),  # fmt: skip
        )
        grid = tuner.fit()
    finally:
        if started:
            ray.shutdown()
    failed = []
    for result in grid:
        if result.error is not None:
            dirs = {j["run_dir"] for j in result.config["unit"]["jobs"]}
            unit = next(u for u in units if {absolute(j.run_dir) for j in u.jobs} == dirs)
            print(f"{unit.name}: failed twice under Ray ({result.error}); giving up", flush=True)
            failed.extend(unit.jobs)
    return failed
