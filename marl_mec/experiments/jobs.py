"""Many training runs as one resumable batch: finished runs of the same configuration are reused, a run
interrupted half-way (or made with other settings) is started again, and the rest go to a process pool (one torch
thread a worker) with a progress bar."""

from __future__ import annotations

import concurrent.futures as cf
import csv
import json
import multiprocessing
import os
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple


class Job(NamedTuple):
    run_dir: str
    overrides: tuple[str, ...]  # --set items on top of the base config
    base: str | None = None  # base config file (None: the paper's defaults)


def _train(job: Job) -> str:
    import torch

    from marl_mec.experiments.train import train

    torch.set_num_threads(1)
    if Path(job.run_dir).exists():  # a retry (here or a Ray trial's) starts from an empty directory
        shutil.rmtree(job.run_dir)
    train(job_config(job), job.run_dir)
    return job.run_dir


def job_config(job: Job) -> Any:
    from marl_mec.config import load_config

    return load_config(job.base, [*job.overrides, "run.progress=false", "run.threads=1"])


def finished(job: Job) -> bool:
    """The run has its ``summary.json`` and was made with this job's configuration (else it is run again)."""
    from marl_mec.config import ConfigError
    from marl_mec.experiments.train import read_run_config, resolve_run

    d = Path(job.run_dir)
    if not (d / "summary.json").is_file():
        return False
    try:
        return relevant(read_run_config(d)) == relevant(resolve_run(job_config(job)))
    except ConfigError:
        return False


def relevant(cfg: Any) -> dict[str, Any]:
    """What decides a run's numbers: the scenario and the run settings with only its own learner's section (a
    changed default of another learner must not invalidate finished runs)."""
    from marl_mec.algos.registry import ALGOS, algo_spec
    from marl_mec.config import config_to_dict

    data = config_to_dict(cfg)
    own = algo_spec(cfg.run.algo).section
    data["run"] = {k: v for k, v in data["run"].items() if k == own or k not in {a.section for a in ALGOS.values()}}
    return data


BACKENDS = ("local", "ray")


def run_jobs(jobs: Sequence[Job], workers: int | None = None, desc: str = "runs", backend: str = "local",
             ray_address: str | None = None) -> list[Job]:  # fmt: skip
    """Train every job that has not finished, on ``backend``: ``local``, a process pool of ``workers`` processes
    (default: the cores), one torch thread each; ``ray``, Ray Tune trials of one CPU each (``ray_address``: a
    cluster, else a local Ray). A failed run is reported and retried once while the others go on; returns the
    jobs that failed twice."""
    from tqdm import tqdm

    if backend not in BACKENDS:
        raise ValueError(f"backend: {backend!r} is not one of {', '.join(BACKENDS)}")
    todo = [j for j in jobs if not finished(j)]
    for j in todo:  # a partial directory (an interrupted run, or other settings): start that run again
        if Path(j.run_dir).exists():
            tqdm.write(f"{j.run_dir}: unfinished or made with other settings; running it again")
            shutil.rmtree(j.run_dir)
    if backend == "ray":
        return _run_ray(todo, ray_address, desc)
    workers = workers or max(1, min(len(todo), os.cpu_count() or 1))
    failed: list[Job] = []
    tries = dict.fromkeys(todo, 0)
    with tqdm(total=len(jobs), initial=len(jobs) - len(todo), unit="run", desc=desc) as bar:
        def fail(job: Job, exc: BaseException) -> bool:
            tries[job] += 1
            again = tries[job] < 2
            tqdm.write(f"{job.run_dir}: failed ({type(exc).__name__}: {exc}); {'retrying' if again else 'giving up'}")
            if Path(job.run_dir).exists():
                shutil.rmtree(job.run_dir)
            if not again:
                failed.append(job)
                bar.update(1)
            return again

        if workers == 1 or len(todo) <= 1:
            for j in todo:
                while True:
                    try:
                        _train(j)
                        bar.update(1)
                        break
                    except Exception as exc:  # noqa: BLE001 - reported, retried once, the batch goes on
                        if not fail(j, exc):
                            break
            return failed
        with cf.ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            pending = {pool.submit(_train, j): j for j in todo}
            while pending:
                done, _ = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
                for fut in done:
                    j = pending.pop(fut)
                    exc = fut.exception()
                    if exc is None:
                        bar.update(1)
                    elif fail(j, exc):
                        pending[pool.submit(_train, j)] = j
    return failed


def _ray_trial(config: dict[str, Any]) -> None:
    """One Ray Tune trial: one run, into its own run directory (the same layout as a local run)."""
    from ray import tune

    spec = config["job"]
    job = Job(spec["run_dir"], tuple(spec["overrides"]), spec["base"])
    _train(job)
    tune.report({"finished": 1})


def _run_ray(todo: list[Job], address: str | None, desc: str) -> list[Job]:
    """The runs as Ray Tune trials: ``tune.Tuner`` over a grid of the jobs, one CPU each, each failed trial
    retried once (``FailureConfig(max_failures=1)``)."""
    try:
        import ray
        from ray import tune
    except ImportError:
        raise ValueError("backend ray needs the extra: pip install 'marl-mec[sweep]' (ray[tune])") from None
    if not todo:
        return []
    started = not ray.is_initialized()
    if started:
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    try:
        space = [{"run_dir": str(Path(j.run_dir).resolve()), "overrides": list(j.overrides),
                  "base": None if j.base is None else str(Path(j.base).resolve())} for j in todo]  # fmt: skip
        storage = Path(todo[0].run_dir).resolve().parent / "_ray"
        tuner = tune.Tuner(
            tune.with_resources(_ray_trial, {"cpu": 1}),
            param_space={"job": tune.grid_search(space)},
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
            job = next(j for j in todo if str(Path(j.run_dir).resolve()) == result.config["job"]["run_dir"])
            print(f"{job.run_dir}: failed twice under Ray ({result.error}); giving up", flush=True)
            failed.append(job)
    return failed


# ------------------------------------------------------------------------------------------- results
def summaries(run_dirs: Sequence[str | Path]) -> list[dict[str, Any]]:
    """The ``summary.json`` of each run that finished (a run that failed twice is left out of the tables)."""
    return [json.loads((Path(d) / "summary.json").read_text()) for d in run_dirs if (Path(d) / "summary.json").is_file()]


def over_seeds(runs: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """One method's runs (one per training seed): final energy with its 95% interval over the seeds, the mean
    violation rates and wall time."""
    from marl_mec.experiments.evaluate import mean_ci95

    if not runs:
        nan = float("nan")
        return {"seeds": 0, "energy_J_mean": nan, "energy_J_ci95": nan, "deadline_violation_rate": nan,
                "outage_rate": nan, "outage_rate_ci95": nan, "return_mean": nan, "wall_s_mean": nan, "steps": 0}  # fmt: skip
    e, h = mean_ci95([s["energy_J_mean"] for s in runs])
    o, oh = mean_ci95([s["outage_rate_mean"] for s in runs])
    mean = lambda key: float(sum(s[key] for s in runs) / len(runs))  # noqa: E731
    return {"seeds": len(runs), "energy_J_mean": e, "energy_J_ci95": h,
            "deadline_violation_rate": mean("deadline_violation_rate_mean"), "outage_rate": o, "outage_rate_ci95": oh,
            "return_mean": mean("return_mean"), "wall_s_mean": mean("wall_s"), "steps": runs[0]["steps"]}  # fmt: skip


def reference_row(summary: dict[str, float]) -> dict[str, Any]:
    """A non-learning policy's evaluation (``evaluate.summarise``) in the same columns; its interval is over the
    evaluation episodes."""
    return {"seeds": 1, "energy_J_mean": summary["energy_J_mean"], "energy_J_ci95": summary["energy_J_ci95"],
            "deadline_violation_rate": summary["deadline_violation_rate_mean"],
            "outage_rate": summary["outage_rate_mean"], "outage_rate_ci95": summary["outage_rate_ci95"],
            "return_mean": summary["return_mean"], "wall_s_mean": 0.0, "steps": 0}  # fmt: skip


def write_csv(path: Path, rows: Sequence[dict[str, Any]]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
