"""``marl-mec compare {formulations | algorithms | utd | precision} ...``: variants side by side on one scenario and
one budget in environment steps, S training seeds each, evaluated on the same seeds, with uniform random actions
on those seeds as the floor. Several comparisons given together are one batch: the runs they share (REDQ at
the profile's settings) are trained once, and same-shaped runs are packed into populations. Runs already
finished in ``--out`` are reused and interrupted ones resume from their checkpoints (``marl_mec.experiments.jobs``).

``formulations``: single-agent REDQ (the paper's MDP), multi-agent REDQ (decentralised actors, one centralised
critic ensemble) and shared-policy PPO (``ippo``). ``algorithms``: the paper's REDQ against PPO and A2C (its
headline at K = 15). ``utd``: REDQ at G = 5, 10 and 20 critic updates per step. ``precision``: REDQ in float32
and under bfloat16 autocast.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from marl_mec.algos.registry import algo_spec
from marl_mec.config import Config, ConfigError, load_config
from marl_mec.experiments.evaluate import random_reference
from marl_mec.experiments.jobs import (
    Job,
    job_config,
    over_seeds,
    per_seed,
    reference_row,
    relevant,
    run_jobs,
    summaries,
    write_csv,
)

# Each comparison: its variants as (label, learner, extra settings), and its figure's title.
COMPARISONS: dict[str, dict[str, tuple[str, str, list[str]]]] = {
    "formulations": {"redq": ("REDQ (single agent)", "redq", []), "ma-redq": ("MA-REDQ (CTDE)", "ma-redq", []),
                     "ippo": ("IPPO (shared PPO)", "ippo", [])},
    "algorithms": {"redq": ("REDQ (proposed)", "redq", []), "ppo": ("PPO", "ppo", []), "a2c": ("A2C", "a2c", [])},
    # at the converged and paper profiles G = 20 is their REDQ: those runs are trained once (``compare``)
    "utd": {"redq_g5": ("REDQ, G = 5", "redq", ["redq.utd_ratio=5"]), "redq_g10": ("REDQ, G = 10", "redq", ["redq.utd_ratio=10"]),
            "redq_g20": ("REDQ, G = 20", "redq", ["redq.utd_ratio=20"])},
    "precision": {"float32": ("REDQ, float32", "redq", ["redq.precision=float32"]),
                  "bfloat16": ("REDQ, bfloat16 autocast", "redq", ["redq.precision=bfloat16"])},
}  # fmt: skip
TITLES = {"formulations": "single- vs multi-agent formulations", "precision": "REDQ in float32 and bfloat16",
          "algorithms": "REDQ against PPO and A2C", "utd": "REDQ's update-to-data ratio G"}  # fmt: skip
RANDOM_LABEL = "uniform random"

def _redq_family(*settings: str) -> dict[str, list[str]]:
    """The same learner settings for single- and multi-agent REDQ, each in its own config section."""
    return {m: [f"{algo_spec(m).section}.{kv}" for kv in settings] for m in ("redq", "ma-redq")}


# Each profile: the shared scenario/run settings, then each learner's own. Budgets are environment steps.
PROFILES: dict[str, dict[str, Any]] = {
    "smoke": {  # CI: the plumbing, in about ten seconds
        "seeds": 2,
        "common": ["scenario.num_users=3", "scenario.num_slots=10", "run.total_steps=300", "run.eval_every=150",
                   "run.eval_episodes=2", "run.checkpoint_every=100000", "run.log_every=50"],
        **_redq_family("random_steps=100", "utd_ratio=1", "batch_size=32", "hidden_sizes=32", "num_critics=3",
                       "buffer_size=1000"),
        "ippo": ["ippo.n_steps=16", "ippo.batch_size=64", "ippo.n_epochs=2", "ippo.hidden_sizes=32", "ippo.copies=2"],
        "ppo": ["ppo.batch_size=32", "ppo.n_epochs=2", "ppo.hidden_sizes=32", "ppo.copies=2"],
        "a2c": ["a2c.hidden_sizes=32", "a2c.copies=2"],
    },
    "quick": {  # the paper scenario (K = 15), 8,000 steps, G = 5: about 50 minutes on a 2-core machine
        "seeds": 3,
        "common": ["run.total_steps=8000", "run.eval_every=1000", "run.eval_episodes=5", "run.checkpoint_every=2000",
                   "run.log_every=500"],
        **_redq_family("random_steps=1000", "utd_ratio=5"),
        "ippo": ["ippo.n_steps=128", "ippo.copies=4"], "ppo": [], "a2c": [],
    },
    "converged": {  # every learner 20,000 steps (the REDQ curve is flat from about 16k), REDQ-family G = 20, 5 seeds
        "seeds": 5, "seeds_utd": 3,
        "common": ["run.total_steps=20000", "run.eval_every=2000", "run.eval_episodes=10", "run.checkpoint_every=2000",
                   "run.log_every=500"],
        **_redq_family(), "ippo": [], "ppo": [], "a2c": [],
    },
    "paper": {  # the paper's budget: 40,000 steps, G = 20, 5 seeds (a cluster or a GPU)
        "seeds": 5,
        "common": ["run.total_steps=40000", "run.eval_every=2000", "run.eval_episodes=10"],
        **_redq_family(),
        "ippo": [], "ppo": [], "a2c": [],
    },
}  # fmt: skip


def run_overrides(profile: str, method: str, seed: int, comparison: str = "formulations") -> list[str]:
    p = PROFILES[profile]
    _, algo, extra = COMPARISONS[comparison][method]
    return [*p["common"], *p[algo], *extra, f"run.algo={algo}", f"run.seed={seed}"]


def run_config(profile: str, method: str, seed: int, base: str | Path | None = None,
               comparison: str = "formulations") -> Config:  # fmt: skip
    return load_config(base, run_overrides(profile, method, seed, comparison))


def n_seeds_of(profile: str, comparison: str, seeds: int | None) -> int:
    """Training seeds per variant: ``seeds``, else the profile's (``seeds_<comparison>`` where it sets one)."""
    p = PROFILES[profile]
    return seeds or p.get(f"seeds_{comparison}", p["seeds"])


def compare(comparison: str | Sequence[str] = "formulations", profile: str = "smoke", seeds: int | None = None,
            out: str | Path = "runs/compare", workers: int | None = None, base: str | Path | None = None,
            population: int | None = None, supersede: bool = False, train: bool = True) -> dict[str, Any]:  # fmt: skip
    """Train every variant of every comparison for every seed in one batch (reusing finished runs, resuming
    interrupted ones; ``train`` False: only the tables of the runs finished so far), then write ``curves.png``/``.pdf``,
    ``table.csv`` and ``table.md`` per comparison: into
    ``out`` for one comparison, into ``out/<comparison>/`` for several. Returns the table rows and the jobs that
    failed twice (their rows are marked missing)."""
    names = [comparison] if isinstance(comparison, str) else list(comparison)
    if profile not in PROFILES:
        raise ConfigError(f"--profile: {profile!r} is not one of {', '.join(PROFILES)}")
    for name in names:
        if name not in COMPARISONS:
            raise ConfigError(f"compare: {name!r} is not one of {', '.join(COMPARISONS)}")
    out = Path(out)
    # A variant whose settings equal another's (REDQ at G = 20 in "utd" and REDQ in "formulations") is one run.
    jobs: dict[str, Job] = {}
    by_settings: dict[str, str] = {}
    dirs: dict[tuple[str, int], Path] = {}
    for name in names:
        for m in COMPARISONS[name]:
            for s in range(n_seeds_of(profile, name, seeds)):
                job = Job(str(out / f"{m}_seed{s}"), tuple(run_overrides(profile, m, s, name)), None if base is None else str(base))
                key = json.dumps(relevant(job_config(job)), sort_keys=True, default=str)
                run_dir = by_settings.setdefault(key, job.run_dir)
                jobs.setdefault(run_dir, job._replace(run_dir=run_dir))
                dirs[(m, s)] = Path(run_dir)
    failed: list[Job] = []
    if train:
        failed = run_jobs(list(jobs.values()), workers, desc=f"compare {' '.join(names)} ({profile})",
                          population=population, supersede=supersede, root=out)  # fmt: skip
    rows = {}
    for name in names:
        where = out if len(names) == 1 else out / name
        where.mkdir(parents=True, exist_ok=True)
        n = n_seeds_of(profile, name, seeds)
        rows[name] = table(dirs, n, profile, base, name, where)
        curves(dirs, n, name, where, [r for r in rows[name] if r["method"] in ("random", "reference")])
    return {"profile": profile, "rows": rows, "failed": [j.run_dir for j in failed]}


# Each comparison's claimed orderings "A uses less energy than B" (with the paper's figure where it gives one).
CLAIMS: dict[str, list[tuple[str, str, str]]] = {
    "formulations": [("ma-redq", "redq", "(the mission's question)"), ("ma-redq", "ippo", ""), ("redq", "ippo", "")],
    "algorithms": [("redq", "ppo", "21.9% less"), ("redq", "a2c", "35.4% less"), ("ppo", "a2c", "17.3% less (implied)")],
    "utd": [("redq_g20", "redq_g10", ""), ("redq_g20", "redq_g5", ""), ("redq_g10", "redq_g5", "")],
    "precision": [("bfloat16", "float32", "")],
}


_FLOORS: dict[str, list[dict[str, Any]]] = {}


def _floors(profile: str, comparison: str, base: str | Path | None) -> list[dict[str, Any]]:
    """Uniform random actions and the optimisation reference on the comparison's scenario and evaluation seeds
    (computed once per scenario and seeds: comparisons of one batch share them)."""
    from marl_mec.config import config_to_dict
    from marl_mec.experiments.evaluate import optimisation_reference

    cfg = run_config(profile, next(iter(COMPARISONS[comparison])), 0, base, comparison)
    key = json.dumps([config_to_dict(cfg.scenario), cfg.run.eval_seed, cfg.run.eval_episodes, config_to_dict(cfg.run.reference)])
    if key not in _FLOORS:
        rows = [{"method": "random"} | reference_row(random_reference(cfg))]
        if cfg.scenario.num_uavs == 1 and not cfg.scenario.randomize_layout:
            rows.append({"method": "reference"} | reference_row(optimisation_reference(cfg)))
        _FLOORS[key] = rows
    return [dict(r) for r in _FLOORS[key]]


def table(dirs: dict[tuple[str, int], Path], n_seeds: int, profile: str, base: str | Path | None = None,
          comparison: str = "formulations", where: Path = Path()) -> list[dict[str, Any]]:  # fmt: skip
    """Per variant: final energy (mean, 95% bootstrap interval and IQM over training seeds), violation rates, wall
    time, missing seeds; then every claimed ordering with the difference, its interval and P(A < B).
    ``dirs``: each (variant, seed)'s run directory. ``table.csv``, ``orderings.csv`` and ``table.md`` in ``where``."""
    from marl_mec.experiments.significance import describe, ordering, verdict

    variants = COMPARISONS[comparison]
    labels = {m: v[0] for m, v in variants.items()} | {"random": RANDOM_LABEL, "reference": "optimisation reference"}
    rows = [{"method": m} | over_seeds(summaries([dirs[(m, s)] for s in range(n_seeds)]), n_seeds) for m in variants]
    rows += _floors(profile, comparison, base)
    write_csv(where / "table.csv", rows)
    by = {r["method"]: r for r in rows}
    floor = by["random"]["energy_J_mean"]
    ref = by.get("reference", {}).get("energy_J_mean", float("nan"))
    lines = ["| method | seeds | final energy (J): mean [95% bootstrap CI] | IQM | vs random | vs reference | "
             "deadline violations | outage | wall time / run | critic updates |", "|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in rows:
        floor_row = r["method"] in ("random", "reference")
        if not floor_row and r["seeds"] == 0:
            lines.append(f"| {labels[r['method']]} | 0 (**{r['missing']} missing**) | — | — | — | — | — | — | — | — |")
            continue
        seeds = "—" if floor_row else f"{r['seeds']}" + (f" (**{r['missing']} missing**)" if r["missing"] else "")
        ci = f"[{r['energy_J_ci_lo']:.2f}, {r['energy_J_ci_hi']:.2f}]" + (" (over episodes)" if floor_row else "")
        iqm = "—" if r["energy_J_iqm"] != r["energy_J_iqm"] else f"{r['energy_J_iqm']:.2f}"
        upd = "—" if floor_row or r["critic_updates"] != r["critic_updates"] else f"{r['critic_updates']:,.0f}"
        wall = "—" if floor_row else f"{r['wall_s_mean']:.0f} s"
        lines.append(f"| {labels[r['method']]} | {seeds} | {r['energy_J_mean']:.2f} {ci} | {iqm} | "
                     f"{r['energy_J_mean'] / floor:.2f}× | {r['energy_J_mean'] / ref:.2f}× | "
                     f"{100 * r['deadline_violation_rate']:.1f}% | {100 * r['outage_rate']:.1f}% | {wall} | {upd} |")  # fmt: skip
    claims = []
    lines += ["", "| claim: A uses less energy than B | paper | ours: saving, mean difference A − B [95% bootstrap CI], "
              "P(A < B) [95% CI], seeds | holds? |", "|---|---|---|---|"]  # fmt: skip
    for a, b, paper in CLAIMS.get(comparison, []):
        o = ordering(per_seed(by[a]), per_seed(by[b]))
        claims.append({"a": a, "b": b, "paper": paper} | o)
        lines.append(f"| {labels[a]} < {labels[b]} | {paper or '—'} | {describe(o)} | {verdict(o)} |")
    if claims:
        write_csv(where / "orderings.csv", claims)
    cfg = run_config(profile, next(iter(variants)), 0, base, comparison)
    (where / "table.md").write_text(
        f"Profile `{profile}`: {cfg.run.total_steps:,} environment steps per run, {n_seeds} training seeds per method, every policy "
        f"evaluated on the same {cfg.run.eval_episodes} seeds ({cfg.run.eval_seed} + i). Intervals are 95% percentile "
        "bootstrap intervals over training seeds (the floors': Student-t over evaluation episodes); IQM where seeds "
        ">= 5; \"significant\": the interval of the difference excludes 0.\n\n" + "\n".join(lines) + "\n")  # fmt: skip
    return rows


def curves(dirs: dict[tuple[str, int], Path], n_seeds: int, comparison: str = "formulations", where: Path = Path(),
           floors: Sequence[dict[str, Any]] = ()) -> list[Path]:  # fmt: skip
    """Evaluation energy against environment steps: mean and 95% bootstrap band over the training seeds that
    finished, per variant (its seed count in the legend); the floors (uniform random, the reference) as lines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from marl_mec.experiments.plots import finish_figure
    from marl_mec.experiments.significance import bootstrap_ci
    from marl_mec.experiments.train import read_eval_csv

    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=120)
    for i, (m, (label, _, _)) in enumerate(COMPARISONS[comparison].items()):
        runs = [read_eval_csv(dirs[(m, s)] / "eval.csv") for s in range(n_seeds) if (dirs[(m, s)] / "summary.json").is_file()]
        if not runs:
            continue
        steps = [r["step"] for r in runs[0]]
        per_step = [[run[j]["energy_J_mean"] for run in runs if j < len(run)] for j in range(len(steps))]
        mean = np.array([np.mean(v) for v in per_step])
        band = np.array([bootstrap_ci(v) for v in per_step])
        ax.plot(steps, mean, "o-", ms=3, color=f"C{i}", label=f"{label} ({len(runs)} seeds)")
        ax.fill_between(steps, band[:, 0], band[:, 1], color=f"C{i}", alpha=0.2)
    for r, style in zip(floors, (":", "--"), strict=False):
        name = RANDOM_LABEL if r["method"] == "random" else "optimisation reference"
        ax.axhline(r["energy_J_mean"], ls=style, color="k", lw=1, label=name)
    ax.set_ylabel("total user energy per episode (J)")
    ax.set_title(f"{TITLES[comparison]} (mean, 95% bootstrap band over seeds)", fontsize=9)
    return finish_figure(fig, ax, where / "curves")
