"""What the flight is worth: the reference's slot solver under different flights, K = 15, on the converged study's
10 evaluation seeds (10000 + i). Writes ``flights.csv`` beside this file.

    python reports/hybrid/flights.py RUN_DIR...   # the hybrid runs whose learned flights to add

Flights: hovering at the start (the solver alone), the reference's greedy flight (its grid of 7 and of 15 moves an
axis), and each run's learned flight (its ``actor.pt``, loaded weights-only). Per flight: the energy with its
Student-t half-width over the episodes, the outage and deadline-violation rates, the mean probability that the
speed constraint holds, the path the UAV flies (m) and the slot from which it stays within 10 m of where it ends.
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import numpy as np
import torch

from marl_mec.algos.reference import HybridPolicy, ReferencePolicy
from marl_mec.config import load_config
from marl_mec.envs import MecEnv
from marl_mec.evaluation.evaluate import eval_seeds, evaluate_policy, policy_from_file, summarise

OVERRIDES = ["scenario.num_users=15", "run.eval_episodes=10"]  # the converged study's scenario and seeds


class Hover:
    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        return np.zeros(3)


class Greedy:
    def __init__(self, ref: ReferencePolicy) -> None:
        self.ref = ref

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        return self.ref.act(obs)[:3]


def path(policy, cfg, ref: ReferencePolicy, seed: int) -> tuple[float, int]:
    env = MecEnv(cfg.scenario)
    obs, _ = env.reset(seed=seed)
    where = []
    while True:
        where.append(ref.core.box_lo + obs[:3] * ref.core.box_span)
        obs, _, terminated, truncated, _ = env.step(policy.act(obs, True))
        if terminated or truncated:
            break
    p = np.array(where)
    far = np.flatnonzero(np.linalg.norm(p - p[-1], axis=1) > 10.0)
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()), int(far[-1] + 1 if far.size else 0)


def main(run_dirs: list[str]) -> None:
    rows = []
    for name, moves, flight in [
        ("hover", 7, "hover"),
        ("greedy (reference)", 7, "greedy"),
        ("greedy, 15 moves an axis", 15, "greedy"),
    ]:
        cfg = load_config(None, [*OVERRIDES, f"reference.move_points={moves}"])
        ref = ReferencePolicy(cfg.scenario, cfg.run.reference)
        rows.append((name, cfg, ref, HybridPolicy(Hover() if flight == "hover" else Greedy(ref), ref)))
    cfg = load_config(None, OVERRIDES)
    ref = ReferencePolicy(cfg.scenario, cfg.run.reference)
    for d in run_dirs:
        saved = torch.load(Path(d) / "actor.pt", weights_only=True)
        rows.append((f"learned: {Path(d).name}", cfg, ref, policy_from_file(saved, MecEnv(cfg.scenario))))
    out = []
    for name, c, r, policy in rows:
        s = summarise(evaluate_policy(lambda c=c: MecEnv(c.scenario), policy, eval_seeds(c)))
        paths = [path(policy, c, r, seed) for seed in eval_seeds(c)]
        out.append(
            {
                "flight": name,
                "energy_J": round(s["energy_J_mean"], 4),
                "energy_J_ci95": round(s["energy_J_ci95"], 4),
                "outage_rate": s["outage_rate_mean"],
                "deadline_violation_rate": s["deadline_violation_rate_mean"],
                "speed_ok_probability": round(s["mean_speed_ok_probability_mean"], 4),
                "path_m": round(float(np.mean([p for p, _ in paths])), 1),
                "settled_from_slot": round(float(np.mean([k for _, k in paths])), 1),
            }
        )
        print(out[-1])
    with (Path(__file__).parent / "flights.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(out[0]))
        w.writeheader()
        w.writerows(out)


if __name__ == "__main__":
    main(sys.argv[1:])
