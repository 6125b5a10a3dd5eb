"""``--plan``: what a batch would do and what it would cost, before it trains anything.

Every job is classified as its batch would classify it (``marl_mec.studies.units``): reused (finished with the
job's settings), resumed (its unit has a checkpoint), trained from step 0, or in conflict (made with other
settings: the batch would refuse, or move it aside with ``--supersede``). Jobs are packed into units exactly as
the batch packs them. The cost of each job still to run is its remaining environment steps times a cost per step
measured on the spot on this machine (this process's CPU-seconds), one torch thread, once per shape of run:

- off-policy learners (REDQ, MA-REDQ): the run's own loop is built (collector, learner, buffer) and one step of it
  timed (the collector's step and the learner's update, median of a few), with the buffer filled with random
  transitions; the warm-up's random steps, evaluation and checkpointing are left out (seconds a run);
- the SB3 learners: a short run of the job's configuration (a few thousand steps, one evaluation episode) timed
  whole and scaled to the job's steps (startup and evaluation included, so the projection errs high);
- the reference: one evaluation episode timed and scaled to the job's episodes.

Where the batch already holds finished solo runs of a shape, trained on a machine that reads like this one (their
``summary.json``'s ``machine``: CPU model, flags, cores, torch), their own CPU-seconds per updating step replace the
measurement: that cost includes what a one-step timing leaves out (evaluations, checkpoints, the warm-up, and two
workers sharing the machine's caches and memory): on a 2-core AVX2 machine 44.3 core-minutes a K = 15 REDQ run (the
median of six) where the timing on the spot read 40.5.

A population of P members is costed as P solo runs (on CPUs whose update is bound by arithmetic, packing buys
little, ``marl-mec bench redq``). The projected wall time schedules the units in the batch's order on
``workers`` processes.
"""

from __future__ import annotations

import json
import math
import os
import statistics
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from marl_mec.studies.units import (
    Job,
    Unit,
    finished_summary,
    job_config,
    plan,
    relevant,
    resumable,
    settings_diff,
)

STATUSES = ("reuse", "resume", "train", "conflict")
MEASURE_STEPS = 2048  # the SB3 learners' timed run
MEASURE_UPDATES = 5  # the off-policy learners' timed steps (after one warm-up)


MACHINE_KEYS = ("cpu", "flags", "cores", "torch")  # what must read alike for a run's seconds to cost another's


@dataclass
class StepCosts:
    """Seconds per unit of work (an updating step, or an evaluation episode), by shape of run, and where each
    came from: ``"measured"`` on the spot, or the number of finished runs it is the median of."""

    seconds: dict[str, float] = field(default_factory=dict)
    source: dict[str, str | int] = field(default_factory=dict)


@dataclass
class PlannedJob:
    job: Job
    status: str
    steps_left: int
    unit: str
    cost_s: float


def _done(run_dir: Path, clock: str) -> tuple[int, float]:
    """The last evaluated step of an interrupted run and its seconds on ``clock`` (``run.time_clock``) by then (its
    checkpoint is at or near it: the profiles checkpoint where they evaluate)."""
    from marl_mec.training.recorder import read_eval_csv

    try:
        rows = read_eval_csv(run_dir / "eval.csv")
    except (OSError, ValueError, KeyError):
        return 0, 0.0
    if not rows:
        return 0, 0.0
    seconds = rows[-1].get("cpu_s" if clock == "cpu" else "wall_s", 0.0)
    return int(rows[-1]["step"]), 0.0 if math.isnan(seconds) else float(seconds)  # NaN: a run that predates the clock


def _shape(cfg: Any) -> str:
    """What decides a run's cost per step: its relevant settings less the seed, the budgets and cadences, and the
    scenario's per-row values."""
    from marl_mec.envs.core import ROW_FIELDS

    drop = {
        "run.seed",
        "run.total_steps",
        "run.eval_every",
        "run.eval_episodes",
        "run.eval_seed",
        "run.checkpoint_every",
        "run.log_every",
        "run.progress",
    }
    return json.dumps(
        {k: v for k, v in relevant(cfg).items() if k not in drop and k.removeprefix("scenario.") not in ROW_FIELDS},
        sort_keys=True,
        default=str,
    )


def _off_policy_step_s(cfg: Any) -> float:
    import numpy as np
    import torch

    from marl_mec.training.loop import Trainer

    with tempfile.TemporaryDirectory() as tmp:
        loop = Trainer(cfg, tmp)
        rng = np.random.default_rng(0)
        n, P = max(2 * loop.hp.batch_size, 1000), loop.P
        loop.buffer.add_batch(
            rng.random((P, n, loop.obs_dim)),
            rng.uniform(-1, 1, (P, n, loop.act_dim)),
            -rng.random((P, n)),
            rng.random((P, n, loop.obs_dim)),
            np.zeros((P, n)),
        )
        loop.state.step = loop.hp.random_steps  # past the warm-up: the actor acts and every step updates
        obs = loop.collector.reset(seed=[cfg.run.seed])
        flush = torch.set_flush_denormal(True)
        times = []
        try:
            for i in range(MEASURE_UPDATES + 1):
                t0 = time.process_time()
                obs = loop.collector.step(loop.actions(obs)).obs
                loop.learner.update(loop.buffer)
                if i:
                    times.append(time.process_time() - t0)
        finally:
            if flush:
                torch.set_flush_denormal(False)
    return statistics.median(times)


def _run_s(job: Job, extra: Sequence[str]) -> float:
    """Seconds of a short run of ``job`` changed by ``extra`` (--set items), in a temporary directory."""
    from marl_mec.config import load_config
    from marl_mec.training.run import train

    with tempfile.TemporaryDirectory() as tmp:
        cfg = load_config(job.base, [*job.overrides, "run.progress=false", "run.threads=1", *extra])
        t0 = time.process_time()
        train(cfg, Path(tmp) / "run")
        return time.process_time() - t0


def finished_costs(summaries: dict[Job, dict[str, Any] | None], here: dict[str, Any], costs: StepCosts) -> None:
    """Into ``costs``: for each shape of the learners' runs, the median CPU-seconds per updating step of the
    finished solo runs made on a machine like ``here`` (the module's description). ``summaries``: each job's
    :func:`finished_summary` (None: not finished)."""
    from marl_mec.algos.registry import algo_spec
    from marl_mec.training.resolve import resolve_run

    per: dict[str, list[float]] = {}
    for j, facts in summaries.items():
        if facts is None:
            continue
        theirs = facts.get("machine") or {}
        cfg = resolve_run(job_config(j))
        cpu_s, steps = facts.get("cpu_s"), _costed_steps(cfg, cfg.run.total_steps)
        if (
            algo_spec(cfg.run.algo).kind == "planner"  # an episode's cost: measured, it is cheap
            or facts.get("population", 1) != 1
            or cfg.run.time_budget_s  # ended by its seconds, not its steps
            or any(theirs.get(k) != here.get(k) for k in MACHINE_KEYS)
            or not isinstance(cpu_s, int | float)
            or not cpu_s > 0  # also NaN: a run that predates the clock
            or steps <= 0
        ):
            continue
        per.setdefault(_shape(cfg), []).append(cpu_s / steps)
    for key, values in per.items():
        costs.seconds[key], costs.source[key] = statistics.median(values), len(values)


def step_cost(job: Job, costs: StepCosts) -> tuple[str, float, str]:
    """(unit, seconds, shape): what one unit of ``job``'s work costs on this machine: an environment step of a
    learner, or an evaluation episode of the reference. From ``costs`` where it has the job's shape, else measured
    once per shape and kept there."""
    from marl_mec.algos.registry import algo_spec
    from marl_mec.training.resolve import resolve_run

    cfg = resolve_run(job_config(job))
    kind = algo_spec(cfg.run.algo).kind
    key = _shape(cfg)
    cache = costs.seconds
    if key not in cache:
        costs.source[key] = "measured"
        import torch

        threads = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            if kind == "off_policy":
                cache[key] = _off_policy_step_s(cfg)
            elif kind == "planner":
                cache[key] = _run_s(job, ["run.eval_episodes=1"])
            else:
                # a BenchMARL learner trains in whole batches: one of them is its timed run
                steps = (
                    cfg.run.benchmarl.frames_per_batch
                    if kind == "benchmarl"
                    else min(cfg.run.total_steps, MEASURE_STEPS)
                )
                cache[key] = (
                    _run_s(job, [f"run.total_steps={steps}", f"run.eval_every={steps}", "run.eval_episodes=1"]) / steps
                )
        finally:
            torch.set_num_threads(threads)
    return ("episode" if kind == "planner" else "step"), cache[key], key


def _costed_steps(cfg: Any, left: int) -> int:
    """The steps of the ``left`` still to run that update the learner (an off-policy learner's warm-up of
    uniform random actions costs an env step only)."""
    from marl_mec.algos.registry import algo_spec, hyperparameters

    if algo_spec(cfg.run.algo).kind != "off_policy":
        return left
    done = cfg.run.total_steps - left
    return max(0, left - max(0, hyperparameters(cfg.run).random_steps - done))


def plan_batch(
    jobs: Sequence[Job], root: Path, workers: int | None, population: int | None, costs: StepCosts | None = None
) -> dict[str, Any]:
    """The batch's jobs classified, packed into units and costed (see the module's description); trains nothing.
    ``costs``: shared by the batches of one plan, so that a shape is measured once and finished runs of one batch
    cost the same shape in the others."""
    from marl_mec.training.machine import machine

    costs = StepCosts() if costs is None else costs
    summaries = {j: finished_summary(j) for j in jobs}  # each finished run's settings compared once a plan
    finished_costs(summaries, machine(), costs)
    workers = workers or max(1, os.cpu_count() or 1)
    units = plan(jobs, root, workers, population)
    unit_of = {j: u for u in units for j in u.jobs}
    rows: list[PlannedJob] = []
    used: set[str] = set()  # the shapes costing a run still to train
    for j in jobs:
        cfg = job_config(j)
        u = unit_of[j]
        if summaries[j] is not None:
            status, left = "reuse", 0
        elif settings_diff(j):
            status, left = "conflict", cfg.run.total_steps
        elif resumable(u) is not None:
            done, spent = _done(Path(j.run_dir), cfg.run.time_clock)
            status, left = "resume", max(0, cfg.run.total_steps - done)
        else:
            status, left = "train", cfg.run.total_steps
        cost = 0.0
        if status != "reuse":
            what, per, shape = step_cost(j, costs)
            used.add(shape)
            cost = per * (cfg.run.eval_episodes if what == "episode" else _costed_steps(cfg, left))
            if cfg.run.time_budget_s:  # a run at equal compute ends once its seconds are spent, whatever its steps
                cost = min(cost, max(0.0, cfg.run.time_budget_s - (spent if status == "resume" else 0.0)))
        rows.append(PlannedJob(j, status, left, _unit_name(u, root), cost))
    return {
        "jobs": rows,
        "units": units,
        "workers": workers,
        "core_s": sum(r.cost_s for r in rows),
        "wall_s": _schedule(units, {r.job: r.cost_s for r in rows}, workers),
        "sources": {key: costs.source[key] for key in used},
    }


def _unit_name(u: Unit, root: Path) -> str:
    if u.population_dir is None:
        return "solo"
    return f"population {_rel(Path(u.population_dir), root)} ({len(u.jobs)} runs)"


def _rel(p: Path, root: Path) -> str:
    try:
        return str(p.resolve().relative_to(root.resolve()))
    except ValueError:
        return str(p)


def _schedule(units: Sequence[Unit], cost: dict[Job, float], workers: int) -> float:
    """The batch's wall time: units started in order on the first free of ``workers`` processes."""
    free = [0.0] * workers
    for u in units:
        c = sum(cost[j] for j in u.jobs)
        if c > 0:
            i = free.index(min(free))
            free[i] += c
    return max(free)


def format_plan(title: str, result: dict[str, Any], root: Path) -> str:
    """The plan as text: one line a job, then the counts and the projected core-hours."""
    rows: list[PlannedJob] = result["jobs"]
    lines = [f"{title}: {len(rows)} runs in {root}", f"  {'status':<8} {'steps left':>10} {'core-min':>8}  run  [unit]"]
    for r in rows:
        lines.append(
            f"  {r.status:<8} {r.steps_left:>10,} {r.cost_s / 60:>8.1f}  {_rel(Path(r.job.run_dir), root)}  [{r.unit}]"
        )
    counts = ", ".join(f"{sum(r.status == s for r in rows)} {s}" for s in STATUSES)
    lines.append(f"  {counts}")
    return "\n".join(lines)


def format_total(results: Sequence[dict[str, Any]]) -> str:
    core = sum(r["core_s"] for r in results)
    wall = sum(r["wall_s"] for r in results)
    workers = results[0]["workers"] if results else 1
    sources = {k: v for r in results for k, v in r["sources"].items()}
    from_runs = [v for v in sources.values() if v != "measured"]
    how = [f"{len(sources) - len(from_runs)} measured just now on this machine, one thread"]
    if from_runs:
        how.insert(
            0,
            f"{len(from_runs)} from the CPU-seconds of {sum(int(v) for v in from_runs)} finished runs made on a machine like this one",
        )
    return (
        f"projected: {core / 3600:.2f} core-hours, about {wall / 3600:.2f} h on {workers} worker(s) "
        f"(costs per step of {len(sources)} shape(s) of run: {'; '.join(how)}; nothing was trained)"
    )
