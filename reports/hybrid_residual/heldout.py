"""The residual hybrid against the optimisation reference on held-out episodes, paired episode by episode.
Writes ``heldout.csv`` beside this file.

    python reports/hybrid_residual/heldout.py RUN_DIR... [--episodes 50] [--first-seed 20000]

The comparison's table judges the runs on the converged study's 10 evaluation seeds. Their difference from the
reference is a fraction of a percent, so this evaluates every run's policy (its ``actor.pt``, weights only) and the
reference on other seeds (``--first-seed`` + i, never seen in training or in the table), the same episodes for all:
the same tasks and jitter draws, so each episode's energy difference is the policy's alone. Per run: its mean
difference from the reference with a 95% bootstrap interval over the episodes; over runs: the mean of the runs'
differences with a 95% bootstrap interval over training seeds.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from marl_mec.algos.reference import ReferencePolicy
from marl_mec.evaluation.evaluate import evaluate_policy, policy_from_file
from marl_mec.evaluation.significance import bootstrap_ci
from marl_mec.training.checkpoint import load_policy_file
from marl_mec.training.recorder import read_run_config
from marl_mec.training.run import make_env


def energies(cfg, policy, seeds: list[int]) -> np.ndarray:
    return np.array([r["energy_J"] for r in evaluate_policy(lambda: make_env(cfg), policy, seeds)])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--first-seed", type=int, default=20000)
    args = ap.parse_args()
    seeds = [args.first_seed + i for i in range(args.episodes)]
    cfg = read_run_config(Path(args.runs[0]))
    ref = energies(cfg, ReferencePolicy(cfg.scenario, cfg.run.reference), seeds)
    rows, means = [], []
    for d in args.runs:
        run_cfg = read_run_config(Path(d))
        if repr(run_cfg.scenario) != repr(cfg.scenario):
            raise SystemExit(f"{d}: another scenario than {args.runs[0]}'s")
        policy = policy_from_file(load_policy_file(Path(d) / "actor.pt"), make_env(run_cfg))
        diff = energies(run_cfg, policy, seeds) - ref
        lo, hi = bootstrap_ci(diff)
        means.append(float(diff.mean()))
        rows.append(
            {
                "run": Path(d).name,
                "episodes": len(seeds),
                "reference_J": round(float(ref.mean()), 4),
                "run_J": round(float(ref.mean() + diff.mean()), 4),
                "difference_J": round(means[-1], 4),
                "difference_lo": round(lo, 4),
                "difference_hi": round(hi, 4),
                "episodes_below_reference": int((diff < 0).sum()),
            }
        )
        print(rows[-1], flush=True)
    lo, hi = bootstrap_ci(means) if len(means) > 1 else (float("nan"), float("nan"))
    rows.append(
        {
            "run": f"mean over {len(means)} runs",
            "episodes": len(seeds),
            "reference_J": rows[0]["reference_J"],
            "run_J": round(float(ref.mean() + np.mean(means)), 4),
            "difference_J": round(float(np.mean(means)), 4),
            "difference_lo": round(lo, 4),
            "difference_hi": round(hi, 4),
            "episodes_below_reference": "",
        }
    )
    print(rows[-1])
    with (Path(__file__).parent / "heldout.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


if __name__ == "__main__":
    main()
