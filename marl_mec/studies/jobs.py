"""Many training runs as one resumable batch that never deletes a run.

- A finished run (``summary.json``) made with the job's settings is reused.
- A finished or partial run made with *other* settings is never deleted: the batch refuses before any work
  starts (``BatchConflict``, exit 2), naming the runs and the settings that differ, unless asked to move them
  aside (``supersede``: under ``ROOT/superseded/<time>/``) and run them again.
- An interrupted run resumes from its latest checkpoint (a population from its population's; SB3's learners from
  where a rollout started); a run that cannot resume (the reference, BenchMARL's learners, a run with no
  checkpoint yet) is moved aside, restarted, and said so.
- Same-shaped off-policy jobs are packed into populations (``population``; by default enough to keep every worker
  busy, at most ``MAX_POPULATION``), trained together in one process; the packing is computed over all of a
  batch's jobs, finished or not, so a rerun finds the same populations and their checkpoints.
- Units (a solo run or a population) run as separate processes, at most ``workers`` at once, one torch thread
  each, or as Ray Tune trials; a unit that fails (an exception, or its process killed) is retried once, resuming
  from its checkpoint; the jobs that failed twice are returned, and the callers exit non-zero naming them.

The first four are planned in ``marl_mec.studies.units``; this module runs the units (the last) and is the batch's
interface.
"""

from __future__ import annotations

import os
import select
import signal
import sys
import threading
import time
import traceback
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from marl_mec.studies.units import (
    MAX_POPULATION,
    BatchConflict,
    Job,
    Unit,
    adopt_population,
    finished,
    has_files,
    move_aside,
    plan,
    prepare,
    resumable,
    run_unit,
)

# The batch API: jobs in, failed jobs out (``units`` plans what runs).
__all__ = ["BACKENDS", "MAX_POPULATION", "BatchConflict", "Job", "finished", "run_jobs"]


def _die_with_batch(batch_pid: int) -> None:
    """SIGTERM this worker when the batch's process dies (even by SIGKILL), so no orphan trains on; the worker then
    checkpoints and exits (the loop's signal handler). A daemon thread watches the batch's process itself, not the
    worker's parent (with ``forkserver`` that is the fork server, which outlives the batch while it has workers):
    through a pidfd, readable once the process has ended (Linux), else by polling its pid (other POSIX systems)."""
    if os.name != "posix":  # (os.kill with signal 0 would terminate the process on Windows)
        return

    def alive() -> bool:
        try:
            os.kill(batch_pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:  # it exists, under another user
            pass
        return True

    def watch() -> None:
        try:
            fd = os.pidfd_open(batch_pid)
        except (AttributeError, OSError):  # no pidfd here, or the batch has ended already
            while alive():
                time.sleep(1.0)
        else:
            select.select([fd], [], [])
        os.kill(os.getpid(), signal.SIGTERM)

    threading.Thread(target=watch, name="die-with-batch", daemon=True).start()


def _unit_main(unit: Unit, err_file: str, batch_pid: int) -> None:
    """A worker process: one unit; on failure its error goes to ``err_file`` and the exit status is 1."""
    _die_with_batch(batch_pid)
    try:
        run_unit(unit)
    except BaseException as exc:  # noqa: BLE001 - reported by the parent, which retries
        Path(err_file).write_text(f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}")
        sys.exit(1)


BACKENDS = ("local", "ray")

# What a worker imports to train any unit, imported once by the server its processes are forked from.
WORKER_PRELOAD = [
    "marl_mec.studies.units",
    "marl_mec.training.run",
    "marl_mec.algos.sb3",
    "stable_baselines3",
    "supersuit",
]


def _worker_context() -> Any:
    """Where the OS has it, workers forked from a server process that has imported the training stack once
    (``forkserver``): a worker starts in a fraction of a second instead of importing torch, TensorBoard and SB3
    again (about 4 s of CPU a unit, most of a smoke-sized unit's time). Each unit still gets a fresh process of
    its own, forked from one that has imported modules and run nothing (no torch thread pool started yet).
    Elsewhere (Windows) spawned, each importing afresh. Workers watch the batch's process themselves
    (``_die_with_batch``); the server ends when the batch and the last worker have. The server lives as long as
    the process that started it and keeps the modules it imported then: in a long Python session (a notebook),
    batches run after editing the package's code run the code as it was at the first batch."""
    import multiprocessing

    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(WORKER_PRELOAD)
    return ctx


def run_jobs(
    jobs: Sequence[Job],
    workers: int | None = None,
    desc: str = "runs",
    backend: str = "local",
    ray_address: str | None = None,
    population: int | None = None,
    supersede: bool = False,
    root: str | Path | None = None,
) -> list[Job]:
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
    units = [
        Unit(tuple(j for j in u.jobs if j in pending), u.population_dir) for u in plan(jobs, root, workers, population)
    ]
    units = [u for u in units if u.jobs]
    for u in units:
        adopt_population(u, root)
    for u in units:  # a unit left half-way without a checkpoint cannot resume: its files are moved aside
        if resumable(u) is None:
            for j in u.jobs:
                if has_files(Path(j.run_dir)):
                    move_aside(
                        j.run_dir,
                        root,
                        stamp,
                        "interrupted with no checkpoint to resume from (the reference and "
                        "BenchMARL's learners cannot resume); starting it again",
                    )
        elif u.population_dir is None:
            tqdm.write(f"{u.jobs[0].run_dir}: resuming from its checkpoint")
        else:
            tqdm.write(f"{u.name}: resuming the population from its checkpoint")
    if backend == "ray":
        return _run_ray(units, ray_address, desc)
    return _run_local(units, workers, len(jobs), len(jobs) - len(todo), desc, root)


def _run_local(units: list[Unit], workers: int, total: int, done: int, desc: str, root: Path) -> list[Job]:
    """The units as worker processes (``_worker_context``), at most ``workers`` at once; each failure retried once."""
    from multiprocessing.connection import wait

    from tqdm import tqdm

    ctx = _worker_context()
    errors = root / ".batch"
    errors.mkdir(parents=True, exist_ok=True)
    queue = list(units)
    tries = dict.fromkeys(units, 0)
    running: dict[Any, tuple[Unit, Path, Any]] = {}  # a process's sentinel -> its unit, error file, process
    failed: list[Job] = []
    with tqdm(total=total, initial=done, unit="run", desc=desc) as bar:
        while queue or running:
            while queue and len(running) < workers:
                u = queue.pop(0)
                err = errors / f"unit-{abs(hash(u)) % 10**10}.err"
                err.unlink(missing_ok=True)
                proc = ctx.Process(target=_unit_main, args=(u, str(err), os.getpid()), daemon=False)
                proc.start()
                running[proc.sentinel] = (u, err, proc)
            for s in wait(list(running)):
                u, err, proc = running.pop(s)
                proc.join()
                if proc.exitcode == 0:
                    bar.update(len(u.jobs))
                    continue
                why = (
                    err.read_text().splitlines()[0]
                    if err.is_file()
                    else f"its process ended with status {proc.exitcode}"
                )
                tries[u] += 1
                again = tries[u] < 2
                tqdm.write(
                    f"{u.name}: failed ({why}); {'retrying (resuming from its checkpoint)' if again else 'giving up'}"
                )
                if again:
                    if resumable(u) is None:
                        for j in u.jobs:
                            if has_files(Path(j.run_dir)):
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
    unit = Unit(
        tuple(Job(j["run_dir"], tuple(j["overrides"]), j["base"]) for j in spec["jobs"]), spec["population_dir"]
    )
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
        space = [
            {
                "jobs": [
                    {"run_dir": absolute(j.run_dir), "overrides": list(j.overrides), "base": absolute(j.base)}
                    for j in u.jobs
                ],
                "population_dir": absolute(u.population_dir),
            }
            for u in units
        ]
        storage = Path(units[0].jobs[0].run_dir).resolve().parent / "_ray"
        tuner = tune.Tuner(
            tune.with_resources(_ray_trial, {"cpu": 1}),
            param_space={"unit": tune.grid_search(space)},
            run_config=tune.RunConfig(
                name=desc.replace(" ", "_").replace("(", "").replace(")", ""),
                storage_path=str(storage),
                verbose=1,
                failure_config=tune.FailureConfig(max_failures=1),
            ),
        )
        grid = tuner.fit()
    finally:
        if started:
            ray.shutdown()
    failed: list[Any] = []
    for result in grid:
        if result.error is not None:
            dirs = {j["run_dir"] for j in result.config["unit"]["jobs"]}
            unit = next(u for u in units if {absolute(j.run_dir) for j in u.jobs} == dirs)
            print(f"{unit.name}: failed twice under Ray ({result.error}); giving up", flush=True)
            failed.extend(unit.jobs)
    return failed
