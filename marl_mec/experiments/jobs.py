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
    train(job_config(job), job.run_dir)
    return job.run_dir


def job_config(job: Job) -> Any:
    from marl_mec.config import load_config

    return load_config(job.base, [*job.overrides, "run.progress=false", "run.threads=1"])


def finished(job: Job) -> bool:
    """The run has its ``summary.json`` and was made with this job's configuration (else it is run again)."""
    from marl_mec.config import ConfigError, config_from_dict, yaml_load
    from marl_mec.experiments.train import resolve_run

    d = Path(job.run_dir)
    if not (d / "summary.json").is_file() or not (d / "config.yaml").is_file():
        return False
    data = yaml_load((d / "config.yaml").read_text())
    data.pop("meta", None)
    try:
        return bool(config_from_dict(data) == resolve_run(job_config(job)))
    except ConfigError:
        return False


def run_jobs(jobs: Sequence[Job], workers: int | None = None, desc: str = "runs") -> None:
    """Train every job that has not finished; ``workers`` processes (default: the cores)."""
    from tqdm import tqdm

    todo = [j for j in jobs if not finished(j)]
    for j in todo:  # a partial directory (an interrupted run, or other settings): start that run again
        if Path(j.run_dir).exists():
            tqdm.write(f"{j.run_dir}: unfinished or made with other settings; running it again")
            shutil.rmtree(j.run_dir)
    workers = workers or max(1, min(len(todo), os.cpu_count() or 1))
    with tqdm(total=len(jobs), initial=len(jobs) - len(todo), unit="run", desc=desc) as bar:
        if workers == 1 or len(todo) <= 1:
            for j in todo:
                _train(j)
                bar.update(1)
            return
        with cf.ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            for fut in cf.as_completed([pool.submit(_train, j) for j in todo]):
                fut.result()
                bar.update(1)


# ------------------------------------------------------------------------------------------- results
def summaries(run_dirs: Sequence[str | Path]) -> list[dict[str, Any]]:
    """The ``summary.json`` of each run."""
    return [json.loads((Path(d) / "summary.json").read_text()) for d in run_dirs]


def over_seeds(runs: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """One method's runs (one per training seed): final energy with its 95% interval over the seeds, the mean
    violation rates and wall time."""
    from marl_mec.experiments.evaluate import mean_ci95

    e, h = mean_ci95([s["energy_J_mean"] for s in runs])
    mean = lambda key: float(sum(s[key] for s in runs) / len(runs))  # noqa: E731
    return {"seeds": len(runs), "energy_J_mean": e, "energy_J_ci95": h,
            "deadline_violation_rate": mean("deadline_violation_rate_mean"), "outage_rate": mean("outage_rate_mean"),
            "wall_s_mean": mean("wall_s"), "steps": runs[0]["steps"]}  # fmt: skip


def reference_row(summary: dict[str, float]) -> dict[str, Any]:
    """A non-learning policy's evaluation (``evaluate.summarise``) in the same columns; its interval is over the
    evaluation episodes."""
    return {"seeds": 1, "energy_J_mean": summary["energy_J_mean"], "energy_J_ci95": summary["energy_J_ci95"],
            "deadline_violation_rate": summary["deadline_violation_rate_mean"],
            "outage_rate": summary["outage_rate_mean"], "wall_s_mean": 0.0, "steps": 0}  # fmt: skip


def write_csv(path: Path, rows: Sequence[dict[str, Any]]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
