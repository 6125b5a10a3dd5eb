"""``marl-mec compare {formulations | algorithms | utd | precision | FILE.yaml} ...``: variants side by side on one scenario and
one budget in environment steps, S training seeds each, evaluated on the same seeds, with uniform random actions
on those seeds as the floor. Several comparisons given together are one batch: the runs they share (REDQ at
the profile's settings) are trained once, and same-shaped runs are packed into populations. Runs already
finished in ``--out`` are reused and interrupted ones resume from their checkpoints (``marl_mec.studies.jobs``).

``formulations``: single-agent REDQ (the paper's MDP), multi-agent REDQ (decentralised actors, one centralised
critic ensemble) and shared-policy PPO (``ippo``). ``algorithms``: the paper's REDQ against PPO and A2C (its
headline at K = 15). ``utd``: REDQ at G = 5, 10 and 20 critic updates per step. ``precision``: REDQ in float32
and under bfloat16 autocast. Each is a study file (``configs/studies/comparisons/``, ``marl_mec.studies.files``),
its profiles too (``configs/studies/profiles/``).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from marl_mec.config import Config, ConfigError, load_config
from marl_mec.evaluation.evaluate import random_reference
from marl_mec.studies import files
from marl_mec.studies.jobs import Job, run_jobs
from marl_mec.studies.tables import (
    core_seconds,
    energy_curve,
    energy_curve_over_seconds,
    finished_runs,
    over_seeds,
    per_seed,
    reference_row,
    steps_to_final,
    summaries,
    write_csv,
)
from marl_mec.studies.units import finished, job_config, relevant

RANDOM_LABEL = "uniform random"


def _profile(profile: str | Path) -> files.CompareProfile:
    return files.section(files.profile(profile), "compare", profile)  # type: ignore[no-any-return]


def run_overrides(profile: str | Path, method: str, seed: int, comparison: str | Path = "formulations") -> list[str]:
    """A variant's run: the profile's common settings and its learner's, then the variant's own."""
    p = _profile(profile)
    v = files.comparison(comparison).variants[method]
    return [*p.common, *p.learners.get(v.algo, ()), *v.settings, f"run.algo={v.algo}", f"run.seed={seed}"]


def run_config(
    profile: str | Path, method: str, seed: int, base: str | Path | None = None, comparison: str | Path = "formulations"
) -> Config:
    return load_config(base, run_overrides(profile, method, seed, comparison))


def n_seeds_of(profile: str | Path, comparison: str | Path, seeds: int | None) -> int:
    """Training seeds per variant: ``seeds``, else the profile's (``seeds_by_comparison`` where it sets one)."""
    p = _profile(profile)
    return seeds or p.seeds_by_comparison.get(files.stem(comparison), p.seeds)


def compare_jobs(
    names: Sequence[str | Path], profile: str | Path, seeds: int | None, out: Path, base: str | Path | None
) -> tuple[dict[str, Job], dict[tuple[str, int], Path]]:
    """The batch's jobs by run directory, and each (variant, seed)'s run directory. A variant whose settings equal
    another's (REDQ at G = 20 in "utd" and REDQ in "formulations") is one run. In the order they run: seed 0 of
    every variant, then seed 1, ..."""
    _profile(profile)  # validates the profile and every comparison file before any work
    jobs: dict[str, Job] = {}
    by_settings: dict[str, str] = {}
    dirs: dict[tuple[str, int], Path] = {}
    for name in names:
        # seed-major: a batch cut short holds every variant at its first seeds rather than some variants at all
        for s in range(n_seeds_of(profile, name, seeds)):
            for m in files.comparison(name).variants:
                job = Job(
                    str(out / f"{m}_seed{s}"),
                    tuple(run_overrides(profile, m, s, name)),
                    None if base is None else str(base),
                )
                cfg = job_config(job)  # the budget too: variants that differ only in it are different runs
                key = json.dumps([relevant(cfg), cfg.run.total_steps], sort_keys=True, default=str)
                run_dir = by_settings.setdefault(key, job.run_dir)
                jobs.setdefault(run_dir, job._replace(run_dir=run_dir))
                dirs[(m, s)] = Path(run_dir)
    return jobs, dirs


def only_jobs(
    names: Sequence[str | Path], jobs: dict[str, Job], dirs: dict[tuple[str, int], Path], only: Sequence[str] | None
) -> list[Job]:
    """The batch's jobs, or those of the variants in ``only`` (``--only``: a batch in stages, e.g. the short variants
    first); ``ConfigError`` for a name that is no variant of the comparisons."""
    if not only:
        return list(jobs.values())
    variants = sorted({m for name in names for m in files.comparison(name).variants})
    unknown = [m for m in only if m not in variants]
    if unknown:
        raise ConfigError(
            f"--only: {unknown[0]!r} is not a variant of {', '.join(map(str, names))} (variants: {', '.join(variants)})"
        )
    picked = dict.fromkeys(str(d) for (m, _), d in dirs.items() if m in only)
    return [jobs[d] for d in picked]


def compare(
    comparison: str | Sequence[str] = "formulations",
    profile: str | Path = "smoke",
    seeds: int | None = None,
    out: str | Path = "runs/compare",
    workers: int | None = None,
    base: str | Path | None = None,
    population: int | None = None,
    supersede: bool = False,
    train: bool = True,
    only: Sequence[str] | None = None,
) -> dict[str, Any]:
    """Train every variant of every comparison for every seed in one batch (reusing finished runs, resuming
    interrupted ones; ``train`` False: only the tables of the runs finished so far), then write ``curves.png``/``.pdf``,
    ``table.csv`` and ``table.md`` per comparison: into
    ``out`` for one comparison, into ``out/<comparison>/`` for several. Returns the table rows and the jobs that
    failed twice (their rows are marked missing). ``only``: train those variants alone (the tables hold them all).
    """
    names = [comparison] if isinstance(comparison, str | Path) else list(comparison)
    specs = {files.stem(n): files.comparison(n) for n in names}
    out = Path(out)
    jobs, dirs = compare_jobs(names, profile, seeds, out, base)
    selected = only_jobs(names, jobs, dirs, only)
    failed: list[Job] = []
    if train:
        failed = run_jobs(
            selected,
            workers,
            desc=f"compare {' '.join(specs)} ({files.stem(profile)})",
            population=population,
            supersede=supersede,
            root=out,
        )
    # Only runs that trained their variant's whole budget enter the tables: a shorter run copied into a longer
    # variant to be extended has a summary.json of its own budget until it is.
    done = {k: d for k, d in dirs.items() if finished(jobs[str(d)])}
    rows = {}
    for name in names:
        where = out if len(names) == 1 else out / files.stem(name)
        where.mkdir(parents=True, exist_ok=True)
        n = n_seeds_of(profile, name, seeds)
        rows[name] = table(done, n, profile, base, name, where)
        if specs[files.stem(name)].calibrate is not None:
            from marl_mec.studies.calibration import calibration_report

            calibration_report(specs[files.stem(name)], done, n, where)
        floors = [r for r in rows[name] if r["method"] in files.FLOORS]
        for x in specs[files.stem(name)].curves:
            curves(done, n, name, where, floors, x)
    return {
        "profile": files.stem(profile),
        "rows": {files.stem(k): v for k, v in rows.items()},
        "failed": [j.run_dir for j in failed],
    }


_FLOORS: dict[str, list[dict[str, Any]]] = {}


def _floors(profile: str | Path, comparison: str | Path, base: str | Path | None) -> list[dict[str, Any]]:
    """Uniform random actions and the optimisation reference on the comparison's scenario and evaluation seeds
    (computed once per scenario and seeds: comparisons of one batch share them)."""
    from marl_mec.config import config_to_dict
    from marl_mec.evaluation.evaluate import optimisation_reference

    cfg = run_config(profile, next(iter(files.comparison(comparison).variants)), 0, base, comparison)
    key = json.dumps(
        [config_to_dict(cfg.scenario), cfg.run.eval_seed, cfg.run.eval_episodes, config_to_dict(cfg.run.reference)]
    )
    if key not in _FLOORS:
        rows = [{"method": "random"} | reference_row(random_reference(cfg))]
        if not cfg.scenario.randomize_layout:
            rows.append({"method": "reference"} | reference_row(optimisation_reference(cfg)))
        _FLOORS[key] = rows
    return [dict(r) for r in _FLOORS[key]]


def table(
    dirs: dict[tuple[str, int], Path],
    n_seeds: int,
    profile: str | Path,
    base: str | Path | None = None,
    comparison: str | Path = "formulations",
    where: Path = Path(),
) -> list[dict[str, Any]]:
    """Per variant: final energy (mean, 95% bootstrap interval and IQM over training seeds), violation rates, wall
    time, missing seeds; then every claimed ordering with the difference, its interval and P(A < B).
    ``dirs``: each (variant, seed)'s run directory. ``table.csv``, ``orderings.csv`` and ``table.md`` in ``where``."""
    from marl_mec.evaluation.significance import describe, ordering, verdict

    spec = files.comparison(comparison)
    variants = spec.variants
    labels = {m: v.label for m, v in variants.items()} | {"random": RANDOM_LABEL, "reference": "optimisation reference"}
    rows: list[dict[str, Any]] = [
        {"method": m}
        | over_seeds(summaries(runs := [dirs[(m, s)] for s in range(n_seeds) if (m, s) in dirs]), n_seeds)
        | {"steps_to_2pct_of_final": steps_to_final(runs)}
        for m in variants
    ]
    rows += _floors(profile, comparison, base)
    write_csv(where / "table.csv", rows)
    by = {r["method"]: r for r in rows}
    floor = by["random"]["energy_J_mean"]
    ref = by.get("reference", {}).get("energy_J_mean", float("nan"))
    lines = [
        "| method | seeds | final energy (J): mean [95% bootstrap CI] | IQM | vs random | vs reference | "
        "deadline violations | outage | core-seconds / run | critic updates | steps to within 2% of final |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        floor_row = r["method"] in files.FLOORS
        if not floor_row and r["seeds"] == 0:
            lines.append(
                f"| {labels[r['method']]} | 0 (**{r['missing']} missing**) | — | — | — | — | — | — | — | — | — |"
            )
            continue
        seeds = "—" if floor_row else f"{r['seeds']}" + (f" (**{r['missing']} missing**)" if r["missing"] else "")
        ci = f"[{r['energy_J_ci_lo']:.2f}, {r['energy_J_ci_hi']:.2f}]" + (" (over episodes)" if floor_row else "")
        iqm = "—" if math.isnan(r["energy_J_iqm"]) else f"{r['energy_J_iqm']:.2f}"
        upd = "—" if floor_row or math.isnan(r["critic_updates"]) else f"{r['critic_updates']:,.0f}"
        core, wall_s = r.get("core_s_per_member", r["wall_s_mean"]), r["wall_s_mean"]
        reach = r.get("steps_to_2pct_of_final", math.nan)
        to_final = "—" if floor_row or math.isnan(reach) else f"{reach:,.0f}"
        # a population's members share one process's seconds; a run sharing its cores waits beyond its CPU time
        wall = (
            "—"
            if floor_row
            else f"{core:,.0f} s" + (f" (wall {wall_s:,.0f} s)" if round(wall_s) != round(core) else "")
        )
        lines.append(
            f"| {labels[r['method']]} | {seeds} | {r['energy_J_mean']:.2f} {ci} | {iqm} | "
            f"{r['energy_J_mean'] / floor:.2f}× | {r['energy_J_mean'] / ref:.2f}× | "
            f"{100 * r['deadline_violation_rate']:.1f}% | {100 * r['outage_rate']:.1f}% | {wall} | {upd} | {to_final} |"
        )
    claims = []
    lines += [
        "",
        "| claim: A uses less energy than B | paper | ours: saving, mean difference A − B [95% bootstrap CI], "
        "P(A < B) [95% CI], seeds | holds? |",
        "|---|---|---|---|",
    ]
    for a, b, paper in ((c.better, c.worse, c.paper) for c in spec.claims):
        o = ordering(per_seed(by.get(a, {})), per_seed(by.get(b, {})), fixed_b=b in files.FLOORS)  # n/a: no floor here
        claims.append({"a": a, "b": b, "paper": paper} | o)
        lines.append(f"| {labels[a]} < {labels[b]} | {paper or '—'} | {describe(o)} | {verdict(o)} |")
    if claims:
        write_csv(where / "orderings.csv", claims)
    lines += _machines(dirs, n_seeds, labels)
    cfg = run_config(profile, next(iter(variants)), 0, base, comparison)
    (where / "table.md").write_text(
        f"Profile `{files.stem(profile)}`: {_budgets(profile, base, comparison)}, {n_seeds} training seeds per method, every policy "
        f"evaluated on the same {cfg.run.eval_episodes} seeds ({cfg.run.eval_seed} + i). Intervals are 95% percentile "
        "bootstrap intervals over training seeds (the floors': Student-t over evaluation episodes); IQM where seeds "
        '>= 5; "significant": the interval of the difference excludes 0. Core-seconds: each run\'s training CPU '
        "time (its wall-clock time where it predates the CPU clock), its share where a population trained several "
        "runs in one process; the process's wall-clock time beside it where that differs (a population's, or a run "
        "that waited for a core); runs trained side by side or packed differently are compared by core-seconds "
        "and critic updates, not by wall time. Steps to within 2% of final: the "
        "first evaluation from which the mean curve over seeds stays within 2% of its last value.\n\n"
        + "\n".join(lines)
        + "\n"
    )
    return rows


def _machines(dirs: dict[tuple[str, int], Path], n_seeds: int, labels: dict[str, str]) -> list[str]:
    """The table's lines naming where each run trained and how fast that machine was a CPU-second (its summary's
    ``machine``), where any run recorded one: core-seconds are one budget only between machines that read alike."""
    found = {key: s.get("machine") for key, d in dirs.items() if key[1] < n_seeds for s in summaries([d])}
    if not any(found.values()):
        return []
    lines = [
        "",
        "Where each run trained (its `summary.json`'s `machine`): core-seconds are one budget only between runs "
        "whose machines read alike.",
        "",
        "| run | machine | env steps / CPU-second | float32 GFLOP / CPU-second |",
        "|---|---|---|---|",
    ]
    for (m, seed), mach in sorted(found.items(), key=lambda kv: (list(labels).index(kv[0][0]), kv[0][1])):
        if not mach:
            lines.append(f"| {labels[m]}, seed {seed} | not recorded (trained before runs recorded it) | — | — |")
            continue
        flags = ", ".join(mach["flags"]) or "none of those listed"
        speed = mach["speed"]
        lines.append(
            f"| {labels[m]}, seed {seed} | {mach['cpu']} ({flags}) | {speed['env_steps_per_cpu_s']:,.0f} | "
            f"{speed['matmul_float32_gflop_per_cpu_s']:.1f} |"
        )
    return lines


def _budgets(profile: str | Path, base: str | Path | None, comparison: str | Path) -> str:
    """What each run is given, for the table's first line: the steps when every variant has the same, else each
    variant's (a budget of seconds is named with its clock: the run takes as many steps as fit)."""
    spec = files.comparison(comparison)
    budgets = {}
    for m, variant in spec.variants.items():
        run = run_config(profile, m, 0, base, comparison).run
        budgets[variant.label] = (
            f"{run.time_budget_s:,.0f} {'CPU' if run.time_clock == 'cpu' else 'wall-clock'}-seconds (as many "
            f"steps as fit, at most {run.total_steps:,})"
            if run.time_budget_s > 0
            else f"{run.total_steps:,} environment steps"
        )
    if len(set(budgets.values())) == 1:
        return f"{next(iter(budgets.values()))} per run"
    return "per run " + "; ".join(f"{label}: {b}" for label, b in budgets.items())


def curve_rows(
    dirs: dict[tuple[str, int], Path], n_seeds: int, comparison: str | Path = "formulations", x: str = "steps"
) -> list[dict[str, Any]]:
    """The curves' points, per variant and evaluation: ``x`` (environment steps, or with ``x`` "seconds" the
    training core-seconds of ``tables.core_seconds``, each run's share of its population's process, the runs compared
    at the same seconds: ``tables.energy_curve_over_seconds``), the evaluation energy's mean and 95% bootstrap
    interval over the training seeds that finished, and their count."""
    spec = files.comparison(comparison)
    out: list[dict[str, Any]] = []
    for m, variant in spec.variants.items():
        done = finished_runs([dirs[(m, s)] for s in range(n_seeds) if (m, s) in dirs])
        if not done:
            continue
        runs = [rows for _, rows in done]
        if x == "steps":
            curve = energy_curve(runs, x="steps")
        else:
            # a population's rows carry its process's seconds: each member is drawn at its share of them
            shares = [[core_seconds(r, summary.get("population", 1)) for r in rows] for summary, rows in done]
            curve = energy_curve_over_seconds(runs, shares, x)
        out += [{"method": m, "label": variant.label} | r for r in curve]
    return out


def curves(
    dirs: dict[tuple[str, int], Path],
    n_seeds: int,
    comparison: str | Path = "formulations",
    where: Path = Path(),
    floors: Sequence[dict[str, Any]] = (),
    x: str = "steps",
) -> list[Path]:
    """``curve_rows`` drawn and written (``curves.csv``/``.png``/``.pdf`` against steps, ``curves_seconds.*``
    against core-seconds): mean and 95% bootstrap band per variant (its seed count in the legend); the floors
    (uniform random, the reference) as lines. The x axis is logarithmic where the variants' spans differ by more
    than 20x (learners at equal compute take steps at rates 100x apart)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from marl_mec.evaluation.significance import seed_count
    from marl_mec.studies.plots import finish_figure, series_style

    stem = where / ("curves" if x == "steps" else "curves_seconds")
    rows = curve_rows(dirs, n_seeds, comparison, x)
    if rows:
        write_csv(stem.with_suffix(".csv"), rows)
    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=120)
    spans: list[float] = []
    methods = list(dict.fromkeys(r["method"] for r in rows))
    for i, m in enumerate(methods):
        series = [r for r in rows if r["method"] == m]
        xs = [r[x] for r in series]
        spans.append(max(xs))
        style = series_style(i)
        label = f"{series[0]['label']} ({seed_count(max(r['seeds'] for r in series))})"
        ax.plot(xs, [r["energy_J_mean"] for r in series], marker="o", ms=3, label=label, **style)  # type: ignore[arg-type]
        lo, hi = [r["energy_J_ci_lo"] for r in series], [r["energy_J_ci_hi"] for r in series]
        ax.fill_between(xs, lo, hi, color=style["color"], alpha=0.2)
    for r, line in zip(floors, (":", "--"), strict=False):
        name = RANDOM_LABEL if r["method"] == "random" else "optimisation reference"
        ax.axhline(r["energy_J_mean"], ls=line, color="k", lw=1, label=name)
    if spans and max(spans) > 20 * min(spans):
        ax.set_xscale("log")
    ax.set_ylabel("total user energy per episode (J)")
    ax.set_title(f"{files.comparison(comparison).title}\n(mean, 95% bootstrap band over training seeds)", fontsize=9)
    xlabel = "environment steps" if x == "steps" else "training core-seconds a run"
    return finish_figure(fig, ax, stem, xlabel=xlabel)
