"""``marl-mec reproduce {convergence | users | jitter | task-size | trajectory | all | FIGURE.yaml}``: the
paper's figures as PNG and PDF, each with its CSV (mean and 95% bootstrap interval over training seeds), and
``headline.md``: the paper's headline percentages beside ours, and every learner's energy as a ratio to the
optimisation reference.

The figures, the methods and the profiles are study files (``configs/studies/``, ``marl_mec.studies.files``): a
new figure or profile is a new YAML file. Every figure is a set of points (``marl_mec.studies.points``: a method
in a scenario, K users, jitter eps0, task sizes), each trained for S seeds; points that several figures share (REDQ at the paper's defaults) are trained once. Before them, a small
sweep picks PPO's and A2C's learning rate and rollout length per profile on validation seeds (``sweep.csv``), so
that the baselines are tuned, not strawmen. Runs already finished in ``--out`` are reused; the batch runs on a
local process pool or as Ray Tune trials (``marl_mec.studies.jobs``).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from marl_mec.config import ConfigError
from marl_mec.studies import files
from marl_mec.studies.figures import PLOTS
from marl_mec.studies.headline import headline
from marl_mec.studies.jobs import Job, run_jobs
from marl_mec.studies.points import Batch, Point, figure_points, with_references
from marl_mec.studies.tables import over_seeds, summaries, write_csv

# The validation seeds of the sweep: never the evaluation seeds (10,000 + i) of the figures.
SWEEP_EVAL_SEED = 20_000
SWEEP_SEED_OFFSET = 100


# ----------------------------------------------------------------------------------------------- sweep
def sweep_trials(
    profile: str | Path, out: Path, swept: Sequence[str] | None = None
) -> tuple[Batch, list[tuple[str, dict[str, Any], list[str], list[Path]]], list[Job]]:
    """The sweep's trials (learner, its settings as values and as --set items, the trial's run directories) and
    its jobs. ``swept``: the learners to sweep (default: every learner of the profile's ``sweep_grid``)."""
    batch = Batch(profile, None, out / "sweep", {})
    p = batch.p
    batch.seeds = p.sweep_seeds
    by_algo = {m.algo: name for name, m in files.methods().items() if m.scheme == "robust"}  # a method per learner
    trials, jobs = [], []
    for algo, grid in p.sweep_grid.items():
        if swept is not None and algo not in swept:
            continue
        for lr in grid.learning_rate:
            for n in grid.n_steps:
                hp = {"learning_rate": lr, "n_steps": n}
                settings = [f"{algo}.learning_rate={lr!r}", f"{algo}.n_steps={n}"]
                pt = Point(by_algo[algo], p.default_users)
                dirs = [out / "sweep" / f"{algo}_lr{lr:g}_n{n}_seed{s}" for s in range(batch.seeds)]
                trials.append((algo, hp, settings, dirs))
                for s, d in enumerate(dirs):
                    over = [
                        *pt.overrides(p, SWEEP_SEED_OFFSET + s, {algo: settings}),
                        f"run.eval_seed={SWEEP_EVAL_SEED}",
                    ]
                    jobs.append(Job(str(d), tuple(over)))
    return batch, trials, jobs


def sweep(
    profile: str | Path,
    out: Path,
    workers: int | None,
    backend: str,
    ray_address: str | None,
    supersede: bool = False,
    swept: Sequence[str] | None = None,
) -> dict[str, list[str]]:
    """The swept learners' (PPO's and A2C's) learning rate x rollout length at the profile's budget and default scenario, on
    validation seeds; writes ``sweep.csv`` and returns each learner's winning settings (highest mean return).
    ``swept``: the learners to sweep (default: every learner of the profile's ``sweep_grid``)."""
    batch, trials, jobs = sweep_trials(profile, out, swept)
    run_jobs(
        jobs,
        workers,
        desc=f"sweep ({batch.profile})",
        backend=backend,
        ray_address=ray_address,
        supersede=supersede,
        root=out,
    )
    rows: list[dict[str, Any]] = []
    best: dict[str, tuple[dict[str, Any], list[str]]] = {}  # algo -> (its best row, its settings)
    for algo, hp, settings, dirs in trials:
        r = {"algo": algo} | hp | over_seeds(summaries(dirs), len(dirs))
        rows.append(r)
        # Ranked by the return, the penalised objective every learner maximises: energy bought with missed
        # deadlines or speed outages does not win the sweep.
        if algo not in best or r["return_mean"] > best[algo][0]["return_mean"]:
            best[algo] = (r, settings)
    for r in rows:
        r["chosen"] = r is best[r["algo"]][0]
    write_csv(out / "sweep.csv", rows)
    return {algo: settings for algo, (_, settings) in best.items()}


# ------------------------------------------------------------------------------------------------ entry
def paper_batch(
    figure: str | Path, profile: str | Path, seeds: int | None, out: Path, only: Sequence[str] | None = None
) -> tuple[Batch, dict[str, files.Figure], list[Point], list[str]]:
    """The reproduction's batch, its figures (``all``: every named figure, in their ``order``), the points it trains
    (every figure's and their references, or, with ``only``, the points of those methods) and the learners its
    sweep tunes (those among the points trained); validates the profile, every figure and ``only`` before any work."""
    batch = Batch(profile, seeds, out, {})
    names = files.all_figures() if str(figure) == "all" else [figure]
    figures = {files.stem(f): files.figure(f) for f in names}
    points = with_references([pt for spec in figures.values() for pt in figure_points(spec, batch.p)])
    if only:
        methods = sorted({pt.method for pt in points})
        unknown = [m for m in only if m not in methods]
        if unknown:
            raise ConfigError(f"--only: {unknown[0]!r} is not a method of {figure} (methods: {', '.join(methods)})")
        points = [pt for pt in points if pt.method in only]
    algos = {files.methods()[pt.method].algo for pt in points}
    return batch, figures, points, [a for a in batch.p.sweep_grid if a in algos]


def _tuned(out: Path, swept: Sequence[str]) -> dict[str, list[str]]:
    """The settings an earlier sweep chose (``out/tuned.json``), of the learners not in ``swept``."""
    file = out / "tuned.json"
    earlier = json.loads(file.read_text()) if file.is_file() else {}
    return {algo: settings for algo, settings in earlier.items() if algo not in swept}


def paper_plan_jobs(
    figure: str | Path, profile: str | Path, seeds: int | None, out: Path, only: Sequence[str] | None = None
) -> list[tuple[str, list[Job]]]:
    """The reproduction's jobs as its batches run them: the sweep's, then the figures' (their PPO and A2C
    settings from ``out/tuned.json`` where the sweep has run, else the grid's first point: the same cost)."""
    batch, _, points, swept = paper_batch(figure, profile, seeds, out, only)
    _, trials, sweep_jobs = sweep_trials(profile, out, swept) if swept else (batch, [], [])
    batch.tuned = {algo: settings for algo, _, settings, _ in reversed(trials)} | _tuned(out, ())
    return [("sweep", sweep_jobs), ("figures", batch.jobs(points))]


def reproduce_paper(
    figure: str | Path,
    profile: str | Path = "smoke",
    seeds: int | None = None,
    out: str | Path = "runs/reproduce",
    workers: int | None = None,
    backend: str = "local",
    ray_address: str | None = None,
    population: int | None = None,
    supersede: bool = False,
    only: Sequence[str] | None = None,
    train: bool = True,
) -> dict[str, Any]:
    """Sweep the swept baselines, train (or reuse) every run of ``figure`` (a name, a path to a figure file, or
    ``all``: every named figure, in their ``order``), then write the figures, their CSVs and ``headline.md`` into ``out``.
    ``only``: train the points of those methods alone (a campaign in stages: the cheap learners first); the figures
    and the headline hold every point, those not finished marked missing. ``train`` False: no sweep and no run, only
    the figures and the headline of the runs finished so far (a campaign's state between its stages)."""
    batch, figures, points, swept = paper_batch(figure, profile, seeds, Path(out), only)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if not train:
        swept = []
    tuned = _tuned(out, swept) | (sweep(profile, out, workers, backend, ray_address, supersede, swept) if swept else {})
    batch.tuned = tuned
    jobs = batch.jobs(points)
    failed = run_jobs(
        jobs if train else [],  # no jobs: run_jobs trains nothing and returns none failed
        workers,
        desc=f"reproduce {files.stem(figure)} ({batch.profile})",
        backend=backend,
        ray_address=ray_address,
        population=population,
        supersede=supersede,
        root=out,
    )
    results = {name: PLOTS[spec.plot](batch, spec, name) for name, spec in figures.items()}
    text = headline(batch, figures)
    (out / "tuned.json").write_text(json.dumps(tuned, indent=2) + "\n")
    return {
        "figures": list(figures),
        "runs": len(jobs),
        "failed": [j.run_dir for j in failed],
        "headline": text,
        "swept": list(swept),
        "rows": {f: len(r) for f, r in results.items()},
    }
