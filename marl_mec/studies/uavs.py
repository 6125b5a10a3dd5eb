"""``marl-mec reproduce``: experiments as figures with their numbers (PNG, PDF and CSV), each a resumable batch
of runs (``marl_mec.studies.jobs``).

``uavs``: total user energy against the number of UAVs, M in {1, 2, 3} at K = 30 (docs/formulations.md#several-uavs), for multi-agent
REDQ and single-agent REDQ, mean and 95% bootstrap interval over training seeds, with uniform random actions and the
optimisation reference (its slot solved per UAV, its UAVs flying greedily in turn) on the same evaluation seeds for
scale.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from marl_mec.algos.registry import algo_spec
from marl_mec.config import load_config
from marl_mec.evaluation.evaluate import optimisation_reference, random_reference
from marl_mec.studies import files
from marl_mec.studies.jobs import Job, run_jobs
from marl_mec.studies.tables import error_bars, over_seeds, reference_row, summaries, write_csv

LABELS = {
    "ma-redq": "MA-REDQ",
    "redq": "REDQ (single agent)",
    "random": "uniform random",
    "reference": "optimisation reference",
    "hybrid": "hybrid (learned flight, solved slots)",
}
FLOORS = ("random", "reference")  # evaluated, not trained: one value on the evaluation seeds


def _profile(profile: str | Path) -> files.UavsProfile:
    return files.section(files.profile(profile), "uavs", profile)  # type: ignore[no-any-return]


def uav_overrides(profile: str | Path, method: str, uavs: int, seed: int) -> list[str]:
    p = _profile(profile)
    section = algo_spec(method).section
    return [
        f"scenario.num_users={p.users}",
        f"scenario.num_uavs={uavs}",
        *p.common,
        *(f"{section}.{kv}" for kv in p.learner),
        f"run.algo={method}",
        f"run.seed={seed}",
    ]


def uav_jobs(profile: str | Path, seeds: int | None, out: Path) -> list[Job]:
    """Every run of ``reproduce uavs``: each method at each number of UAVs, for each seed."""
    p = _profile(profile)
    return [
        Job(str(out / "uavs" / f"{m}_M{u}_seed{s}"), tuple(uav_overrides(profile, m, u, s)))
        for u in p.uav_counts
        for m in p.methods
        for s in range(seeds or p.seeds)
    ]


def reproduce_uavs(
    profile: str | Path = "smoke",
    seeds: int | None = None,
    out: str | Path = "runs/reproduce",
    workers: int | None = None,
    backend: str = "local",
    ray_address: str | None = None,
    population: int | None = None,
    supersede: bool = False,
    train: bool = True,
) -> dict[str, Any]:
    """Train (or reuse) every run, then write ``uavs.csv`` and ``uavs.png``/``.pdf`` into ``out``; ``train`` False:
    only those of the runs finished so far."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    p = _profile(profile)
    n = seeds or p.seeds
    jobs = uav_jobs(profile, seeds, out)
    failed = run_jobs(
        jobs if train else [],  # no jobs: run_jobs trains nothing and returns none failed
        workers,
        desc=f"reproduce uavs ({files.stem(profile)})",
        backend=backend,
        ray_address=ray_address,
        population=population,
        supersede=supersede,
        root=out,
    )
    rows = []
    for u in p.uav_counts:
        rows += [
            {"method": m, "num_uavs": u}
            | over_seeds(summaries([out / "uavs" / f"{m}_M{u}_seed{s}" for s in range(n)]), n)
            for m in p.methods
        ]
        cfg = load_config(None, uav_overrides(profile, p.methods[0], u, 0))
        rows.append({"method": "random", "num_uavs": u} | reference_row(random_reference(cfg)))
        rows.append({"method": "reference", "num_uavs": u} | reference_row(optimisation_reference(cfg)))
    write_csv(out / "uavs.csv", rows)
    _plot_uavs(out, rows, n, profile)
    return {"rows": rows, "failed": [j.run_dir for j in failed]}


def _plot_uavs(out: Path, rows: list[dict[str, Any]], n: int, profile: str | Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from marl_mec.evaluation.significance import seed_count
    from marl_mec.studies.plots import dodged, save_figure

    fig, ax = plt.subplots(figsize=(5.6, 4.0), dpi=120)
    p = _profile(profile)
    span = max(p.uav_counts) - min(p.uav_counts)
    for i, m in enumerate((*p.methods, *FLOORS)):
        r = [x for x in rows if x["method"] == m]
        label = LABELS[m] if m in FLOORS else f"{LABELS[m]} ({seed_count(n)})"
        xs = [x["num_uavs"] for x in r]
        ax.errorbar(
            xs if m in FLOORS else dodged(xs, i, len(p.methods), span),  # the learners apart, the floors at M
            [x["energy_J_mean"] for x in r],
            yerr=error_bars(r),
            fmt="s--" if m in FLOORS else "o-",
            capsize=4,
            color=f"C{i}",
            label=label,
        )
    ax.set_xticks(list(p.uav_counts))
    ax.set_xlabel("number of UAVs M")
    ax.set_ylabel("total user energy per episode (J)")
    ax.set_title(
        f"K = {p.users} users, profile {files.stem(profile)} (mean, 95% bootstrap interval over seeds)", fontsize=9
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, out / "uavs")
