"""``marl-mec compare {formulations | precision}``: variants side by side on one scenario and one budget in
environment steps, S training seeds each, evaluated on the same seeds, with uniform random actions on those
seeds as the floor. Runs already finished in ``--out`` are reused, so an interrupted comparison resumes.

``formulations``: single-agent REDQ (the paper's MDP), multi-agent REDQ (decentralised actors, one centralised
critic ensemble) and shared-policy PPO (``ippo``). ``precision``: REDQ in float32 and under bfloat16 autocast.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from marl_mec.algos.registry import algo_spec
from marl_mec.config import Config, load_config
from marl_mec.experiments.evaluate import mean_ci95, random_reference
from marl_mec.experiments.jobs import Job, over_seeds, reference_row, run_jobs, summaries, write_csv

# Each comparison: its variants as (label, learner, extra settings), and its figure's title.
COMPARISONS: dict[str, dict[str, tuple[str, str, list[str]]]] = {
    "formulations": {"redq": ("REDQ (single agent)", "redq", []), "ma-redq": ("MA-REDQ (CTDE)", "ma-redq", []),
                     "ippo": ("IPPO (shared PPO)", "ippo", [])},
    "precision": {"float32": ("REDQ, float32", "redq", ["redq.precision=float32"]),
                  "bfloat16": ("REDQ, bfloat16 autocast", "redq", ["redq.precision=bfloat16"])},
}  # fmt: skip
TITLES = {"formulations": "single- vs multi-agent formulations", "precision": "REDQ in float32 and bfloat16"}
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
    },
    "quick": {  # the paper scenario (K = 15), 8,000 steps, G = 5: about 50 minutes on a 2-core machine
        "seeds": 3,
        "common": ["run.total_steps=8000", "run.eval_every=1000", "run.eval_episodes=5", "run.checkpoint_every=2000",
                   "run.log_every=500"],
        **_redq_family("random_steps=1000", "utd_ratio=5"),
        "ippo": ["ippo.n_steps=128", "ippo.copies=4"],
    },
    "paper": {  # the paper's budget: 40,000 steps, G = 20, 5 seeds (a cluster or a GPU)
        "seeds": 5,
        "common": ["run.total_steps=40000", "run.eval_every=2000", "run.eval_episodes=10"],
        **_redq_family(),
        "ippo": [],
    },
}  # fmt: skip


def run_overrides(profile: str, method: str, seed: int, comparison: str = "formulations") -> list[str]:
    p = PROFILES[profile]
    _, algo, extra = COMPARISONS[comparison][method]
    return [*p["common"], *p[algo], *extra, f"run.algo={algo}", f"run.seed={seed}"]


def run_config(profile: str, method: str, seed: int, base: str | Path | None = None,
               comparison: str = "formulations") -> Config:  # fmt: skip
    return load_config(base, run_overrides(profile, method, seed, comparison))


def compare(comparison: str = "formulations", profile: str = "smoke", seeds: int | None = None,
            out: str | Path = "runs/compare", workers: int | None = None,
            base: str | Path | None = None) -> dict[str, Any]:  # fmt: skip
    """Train every variant for every seed (reusing finished runs), then write ``curves.png``/``.pdf``,
    ``table.csv`` and ``table.md`` into ``out``; returns the table rows."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    n_seeds = seeds or PROFILES[profile]["seeds"]
    jobs = [Job(str(out / f"{m}_seed{s}"), tuple(run_overrides(profile, m, s, comparison)),
                None if base is None else str(base))
            for m in COMPARISONS[comparison] for s in range(n_seeds)]  # fmt: skip
    run_jobs(jobs, workers, desc=f"compare {comparison} ({profile})")
    rows = table(out, n_seeds, profile, base, comparison)
    curves(out, n_seeds, comparison)
    return {"profile": profile, "seeds": n_seeds, "rows": rows}


def table(out: Path, n_seeds: int, profile: str, base: str | Path | None = None,
          comparison: str = "formulations") -> list[dict[str, Any]]:  # fmt: skip
    """Final energy (mean and 95% interval over training seeds), violation rates and wall time per variant."""
    variants = COMPARISONS[comparison]
    labels = {m: v[0] for m, v in variants.items()} | {"random": RANDOM_LABEL}
    rows = [{"method": m} | over_seeds(summaries([out / f"{m}_seed{s}" for s in range(n_seeds)])) for m in variants]
    first = next(iter(variants))
    rows.append({"method": "random"} | reference_row(random_reference(run_config(profile, first, 0, base, comparison))))
    write_csv(out / "table.csv", rows)
    lines = ["| method | final energy (J), mean ± 95% CI over seeds | vs random | deadline violations | outage | wall time / run |",
             "|---|---|---|---|---|---|"]  # fmt: skip
    floor = rows[-1]["energy_J_mean"]
    for r in rows:
        ci = f" ± {r['energy_J_ci95']:.2f}" if r["method"] != "random" else f" ± {r['energy_J_ci95']:.2f} (over episodes)"
        lines.append(f"| {labels[r['method']]} | {r['energy_J_mean']:.2f}{ci} | {r['energy_J_mean'] / floor:.2f}× | "
                     f"{100 * r['deadline_violation_rate']:.1f}% | {100 * r['outage_rate']:.1f}% | {r['wall_s_mean']:.0f} s |")  # fmt: skip
    steps = rows[0]["steps"]
    (out / "table.md").write_text(f"Profile `{profile}`: {steps:,} environment steps per run, {n_seeds} training seeds "
                                  f"per method, evaluation on the same {run_config(profile, first, 0, base, comparison).run.eval_episodes} "
                                  "seeds.\n\n" + "\n".join(lines) + "\n")  # fmt: skip
    return rows


def curves(out: Path, n_seeds: int, comparison: str = "formulations") -> list[Path]:
    """Evaluation energy against environment steps: mean and 95% band over training seeds, per variant."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from marl_mec.experiments.plots import finish_figure
    from marl_mec.experiments.train import read_eval_csv

    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=120)
    for i, (m, (label, _, _)) in enumerate(COMPARISONS[comparison].items()):
        runs = [read_eval_csv(out / f"{m}_seed{s}" / "eval.csv") for s in range(n_seeds)]
        steps = [r["step"] for r in runs[0]]
        stats = [mean_ci95([run[j]["energy_J_mean"] for run in runs if j < len(run)]) for j in range(len(steps))]
        mean = np.array([s[0] for s in stats])
        half = np.array([s[1] for s in stats])
        ax.plot(steps, mean, "o-", ms=3, color=f"C{i}", label=f"{label} ({n_seeds} seeds)")
        ax.fill_between(steps, mean - half, mean + half, color=f"C{i}", alpha=0.2)
    ax.set_ylabel("total user energy per episode (J)")
    ax.set_title(f"{TITLES[comparison]} (mean, 95% band over seeds)", fontsize=9)
    return finish_figure(fig, ax, out / "curves")
