"""``marl-mec reproduce``: experiments as figures with their numbers (PNG, PDF and CSV), each a resumable batch
of runs (``marl_mec.experiments.jobs``).

``uavs``: total user energy against the number of UAVs, M in {1, 2, 3} at K = 30 (docs/formulations.md#several-uavs), for multi-agent
REDQ and single-agent REDQ, mean and 95% bootstrap interval over training seeds, with uniform random actions on the same
evaluation seeds for scale.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from marl_mec.algos.registry import algo_spec
from marl_mec.config import load_config
from marl_mec.experiments.evaluate import random_reference
from marl_mec.experiments.jobs import Job, error_bars, over_seeds, reference_row, run_jobs, summaries, write_csv

UAV_COUNTS = (1, 2, 3)
UAV_METHODS = ("ma-redq", "redq")
LABELS = {"ma-redq": "MA-REDQ", "redq": "REDQ (single agent)", "random": "uniform random"}

UAV_PROFILES: dict[str, dict[str, Any]] = {
    "smoke": {"seeds": 2, "users": 4,
              "common": ["scenario.num_slots=10", "run.total_steps=200", "run.eval_every=200", "run.eval_episodes=2",
                         "run.checkpoint_every=100000", "run.log_every=50"],
              "learner": ["random_steps=60", "utd_ratio=1", "batch_size=32", "hidden_sizes=32", "num_critics=3",
                          "buffer_size=500"]},
    "quick": {"seeds": 3, "users": 30,  # about 40 minutes on a 2-core machine
              "common": ["run.total_steps=5000", "run.eval_every=1000", "run.eval_episodes=5",
                         "run.checkpoint_every=2500", "run.log_every=500"],
              "learner": ["random_steps=1000", "utd_ratio=3"]},
    "paper": {"seeds": 5, "users": 30,
              "common": ["run.total_steps=40000", "run.eval_every=2000", "run.eval_episodes=10"],
              "learner": []},
}  # fmt: skip


def uav_overrides(profile: str, method: str, uavs: int, seed: int) -> list[str]:
    p = UAV_PROFILES[profile]
    section = algo_spec(method).section
    return [f"scenario.num_users={p['users']}", f"scenario.num_uavs={uavs}", *p["common"],
            *(f"{section}.{kv}" for kv in p["learner"]), f"run.algo={method}", f"run.seed={seed}"]  # fmt: skip


def reproduce_uavs(profile: str = "smoke", seeds: int | None = None, out: str | Path = "runs/reproduce",
                   workers: int | None = None, backend: str = "local", ray_address: str | None = None,
                   population: int | None = None, supersede: bool = False) -> dict[str, Any]:  # fmt: skip
    """Train (or reuse) every run, then write ``uavs.csv`` and ``uavs.png``/``.pdf`` into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    n = seeds or UAV_PROFILES[profile]["seeds"]
    jobs = [Job(str(out / "uavs" / f"{m}_M{u}_seed{s}"), tuple(uav_overrides(profile, m, u, s)))
            for u in UAV_COUNTS for m in UAV_METHODS for s in range(n)]  # fmt: skip
    failed = run_jobs(jobs, workers, desc=f"reproduce uavs ({profile})", backend=backend, ray_address=ray_address,
                      population=population, supersede=supersede, root=out)  # fmt: skip
    rows = []
    for u in UAV_COUNTS:
        rows += [{"method": m, "num_uavs": u} | over_seeds(summaries([out / "uavs" / f"{m}_M{u}_seed{s}" for s in range(n)]), n)
                 for m in UAV_METHODS]  # fmt: skip
        random = random_reference(load_config(None, uav_overrides(profile, "redq", u, 0)))
        rows.append({"method": "random", "num_uavs": u} | reference_row(random))
    write_csv(out / "uavs.csv", rows)
    _plot_uavs(out, rows, n, profile)
    return {"rows": rows, "failed": [j.run_dir for j in failed]}


def _plot_uavs(out: Path, rows: list[dict[str, Any]], n: int, profile: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.6, 4.0), dpi=120)
    for i, m in enumerate((*UAV_METHODS, "random")):
        r = [x for x in rows if x["method"] == m]
        label = f"{LABELS[m]} ({n} seeds)" if m != "random" else LABELS[m]
        ax.errorbar([x["num_uavs"] for x in r], [x["energy_J_mean"] for x in r], yerr=error_bars(r),
                    fmt="o-" if m != "random" else "s--", capsize=4, color=f"C{i}", label=label)  # fmt: skip
    ax.set_xticks(list(UAV_COUNTS))
    ax.set_xlabel("number of UAVs M")
    ax.set_ylabel("total user energy per episode (J)")
    users = UAV_PROFILES[profile]["users"]
    ax.set_title(f"K = {users} users, profile {profile} (mean, 95% bootstrap interval over seeds)", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    for suffix in (".png", ".pdf"):
        fig.savefig(out / f"uavs{suffix}")
    plt.close(fig)
