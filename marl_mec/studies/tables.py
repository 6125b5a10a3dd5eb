"""A batch's results as tables: each run's summary, the statistics over its training seeds (mean, bootstrap
interval, IQM, per-seed values, missing seeds), the floors' rows, error bars and CSV files."""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np


# ------------------------------------------------------------------------------------------- results
def summaries(run_dirs: Sequence[str | Path]) -> list[dict[str, Any]]:
    """The ``summary.json`` of each run that finished (a run that failed twice is left out of the tables)."""
    return [
        json.loads((Path(d) / "summary.json").read_text()) for d in run_dirs if (Path(d) / "summary.json").is_file()
    ]


def finished_runs(run_dirs: Sequence[str | Path]) -> list[tuple[dict[str, Any], list[dict[str, Any]]]]:
    """The summary and the ``eval.csv`` rows of each run that finished (``summary.json`` written)."""
    from marl_mec.training.recorder import read_eval_csv

    return [
        (json.loads((Path(d) / "summary.json").read_text()), read_eval_csv(Path(d) / "eval.csv"))
        for d in run_dirs
        if (Path(d) / "summary.json").is_file()
    ]


def finished_evaluations(run_dirs: Sequence[str | Path]) -> list[list[dict[str, Any]]]:
    """The ``eval.csv`` rows of each run that finished."""
    return [rows for _, rows in finished_runs(run_dirs)]


def core_seconds(record: dict[str, Any], population: int | None = None) -> float:
    """A run's share of its training core-seconds from its summary or one of its evaluation rows: the CPU time its
    process recorded (``cpu_s``, over all its threads), else its wall-clock time (runs that predate the CPU clock,
    or resumed from a checkpoint that does, trained on one thread: there the wall-clock seconds are its
    core-seconds when it ran alone), over the ``population`` that trained in that process (default: the record's
    own ``population``, which summaries carry and evaluation rows do not)."""
    cpu = float(record.get("cpu_s", math.nan))
    seconds = cpu if math.isfinite(cpu) else float(record["wall_s"])
    return seconds / (population if population is not None else record.get("population", 1))


def per_evaluation(
    runs: Sequence[Sequence[Any]],
    key: str | Callable[[Any], float] = "energy_J_mean",
    every_run: bool = False,
) -> list[list[float]]:
    """Each evaluation's ``key`` (a column of its rows, or a function of the row) over the runs (a run out of time ends before
    its budget): over the runs that reached it, for the longest run's evaluations, or, with ``every_run``, only for
    the evaluations every run reached."""
    value = key if callable(key) else lambda row: row[key]
    n = min((len(r) for r in runs), default=0) if every_run else max((len(r) for r in runs), default=0)
    return [[float(value(run[j])) for run in runs if j < len(run)] for j in range(n)]


def energy_curve(
    runs: Sequence[Sequence[dict[str, Any]]], xs: Sequence[float] | None = None, x: str = "step"
) -> list[dict[str, Any]]:
    """A curve over the runs' evaluations: at each, ``x`` (from ``xs``, default the longest run's steps), the
    evaluation energy's mean and 95% bootstrap interval over the runs that reached it, and how many runs there are."""
    from marl_mec.evaluation.significance import point

    at = xs if xs is not None else [r["step"] for r in max(runs, key=len, default=[])]
    rows = []
    for where, values in zip(at, per_evaluation(runs), strict=True):
        st = point(values)
        rows.append(
            {
                x: where,
                "energy_J_mean": st["mean"],
                "energy_J_ci_lo": st["ci_lo"],
                "energy_J_ci_hi": st["ci_hi"],
                "seeds": len(runs),
            }
        )
    return rows


def energy_curve_over_seconds(
    runs: Sequence[Sequence[dict[str, Any]]], seconds: Sequence[Sequence[float]], x: str = "seconds"
) -> list[dict[str, Any]]:
    """A curve against training core-seconds: runs whose evaluations fall at different seconds (a budget of seconds
    on machines of different speeds, evaluations spaced in steps) are compared at the same seconds, not at the same
    evaluation's index (which drew a curve that ran backwards where one run had fewer evaluations). At each second
    any run was evaluated, each run evaluated by then gives its latest evaluation (a run that ended keeps its last
    policy): the mean and 95% bootstrap interval over them, and how many they are (``seeds``)."""
    from bisect import bisect_right

    from marl_mec.evaluation.significance import point

    rows = []
    for t in sorted({s for ts in seconds for s in ts}):
        values = [
            run[bisect_right(ts, t) - 1]["energy_J_mean"] for run, ts in zip(runs, seconds, strict=True) if ts[0] <= t
        ]
        st = point(values)
        rows.append(
            {
                x: t,
                "energy_J_mean": st["mean"],
                "energy_J_ci_lo": st["ci_lo"],
                "energy_J_ci_hi": st["ci_hi"],
                "seeds": len(values),
            }
        )
    return rows


def steps_to_final(run_dirs: Sequence[str | Path], tolerance: float = 0.02) -> float:
    """How soon a learner gets where it ends: the first evaluation step from which the evaluation energy, mean over
    the finished runs, stays within ``tolerance`` of its final value (over the evaluations every run reached; NaN
    with none)."""
    runs = finished_evaluations(run_dirs)
    values = per_evaluation(runs, every_run=True)
    if not values:
        return math.nan
    mean = np.array([np.mean(v) for v in values])
    outside = np.flatnonzero(np.abs(mean - mean[-1]) > tolerance * abs(mean[-1]))
    first = int(outside[-1] + 1) if outside.size else 0
    return float(runs[0][first]["step"])


def over_seeds(runs: Sequence[dict[str, Any]], expected: int | None = None) -> dict[str, Any]:
    """One method's runs (one per training seed): final energy with its mean, 95% bootstrap interval and IQM over
    the seeds (``marl_mec.evaluation.significance``), outage with its interval, the mean violation rates, wall
    time (the process's, and each run's share of it where a population trained several in one process) and core-seconds
    (``core_seconds``, each run's share).
    ``expected``: the seeds asked for; ``missing`` counts those that failed."""
    from marl_mec.evaluation.significance import point

    e = point([s["energy_J_mean"] for s in runs])
    o = point([s["outage_rate_mean"] for s in runs])
    mean = lambda key: float(np.mean([s[key] for s in runs])) if runs else math.nan  # noqa: E731
    return {
        "seeds": e["seeds"],
        "missing": max(0, (expected or len(runs)) - len(runs)),
        "energy_J_mean": e["mean"],
        "energy_J_ci_lo": e["ci_lo"],
        "energy_J_ci_hi": e["ci_hi"],
        "energy_J_iqm": e["iqm"],
        "energy_J_per_seed": " ".join(f"{s['energy_J_mean']:.4f}" for s in runs),
        "deadline_violation_rate": mean("deadline_violation_rate_mean"),
        "outage_rate": o["mean"],
        "outage_rate_ci_lo": o["ci_lo"],
        "outage_rate_ci_hi": o["ci_hi"],
        "outage_rate_per_seed": " ".join(f"{s['outage_rate_mean']:.6f}" for s in runs),
        "return_mean": mean("return_mean"),
        "wall_s_mean": mean("wall_s"),
        # a population's members share its process: each run's share is its process time over the members
        "wall_s_per_member": float(np.mean([s["wall_s"] / s.get("population", 1) for s in runs])) if runs else math.nan,
        "core_s_per_member": float(np.mean([core_seconds(s) for s in runs])) if runs else math.nan,
        "critic_updates": mean("critic_updates") if runs and "critic_updates" in runs[0] else math.nan,
        "steps": runs[0]["steps"] if runs else 0,
    }


def per_seed(row: dict[str, Any], key: str = "energy_J") -> list[float]:
    """The per-seed final values of ``key`` (``energy_J``, ``outage_rate``) a row of ``over_seeds`` was made
    from."""
    return [float(v) for v in str(row.get(f"{key}_per_seed", "")).split()]


def reference_row(summary: dict[str, float]) -> dict[str, Any]:
    """A non-learning policy's evaluation (``evaluate.summarise``) in the same columns; its interval (Student-t)
    is over the evaluation episodes, not over training seeds."""
    e, h = summary["energy_J_mean"], summary["energy_J_ci95"]
    o, oh = summary["outage_rate_mean"], summary["outage_rate_ci95"]
    return {
        "seeds": 1,
        "missing": 0,
        "energy_J_mean": e,
        "energy_J_ci_lo": e - h,
        "energy_J_ci_hi": e + h,
        "energy_J_iqm": math.nan,
        "energy_J_per_seed": f"{e:.4f}",
        "deadline_violation_rate": summary["deadline_violation_rate_mean"],
        "outage_rate": o,
        "outage_rate_ci_lo": o - oh,
        "outage_rate_ci_hi": o + oh,
        "outage_rate_per_seed": f"{o:.6f}",
        "return_mean": summary["return_mean"],
        "wall_s_mean": 0.0,
        "wall_s_per_member": 0.0,
        "core_s_per_member": 0.0,
        "critic_updates": 0,
        "steps": 0,
    }


def error_bars(rows: Sequence[dict[str, Any]], key: str = "energy_J") -> list[list[float]]:
    """matplotlib's asymmetric ``yerr`` of the rows' intervals, [[below], [above]]."""
    mean = [r[f"{key}_mean" if f"{key}_mean" in r else key] for r in rows]
    return [
        [m - r[f"{key}_ci_lo"] for m, r in zip(mean, rows, strict=True)],
        [r[f"{key}_ci_hi"] - m for m, r in zip(mean, rows, strict=True)],
    ]


def write_csv(path: Path, rows: Sequence[dict[str, Any]]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
