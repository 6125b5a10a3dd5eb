"""How much any flight could gain over the reference's greedy one, K = 15: a lower bound on the cost the greedy
flight minimises, against that flight's own total. Writes ``best_flight.csv`` beside this file.

    python reports/hybrid/best_flight.py [--spacing 5]

The greedy flight (``ReferencePolicy.plan_move``) chooses, each slot, the move whose next planned position is cheapest
for tasks of mean size and an equal CPU split: a cost C(p) of the planned position alone. The users do not move,
tasks are drawn anew each slot and the planned positions follow the commands exactly, so C is the same every slot
and a flight's episode costs sum_t C(p_t). No flight, however far it looks ahead, can be at slot t anywhere but
within t robust radii of the start, so sum_t min {C(p) : |p - start| <= t r, p in the box} bounds every flight's
total from below. The minimum of each ball is taken over a grid of ``--spacing`` metres and refined by a local
search (SLSQP) from its best grid point. The greedy flight is also flown in the environment with the reference's
slot solver, to show how C's total tracks the episode's energy.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

from marl_mec.algos.reference import HybridPolicy, ReferencePolicy
from marl_mec.config import load_config
from marl_mec.envs import MecEnv
from marl_mec.evaluation.evaluate import eval_seeds, evaluate_policy, summarise

OVERRIDES = ["scenario.num_users=15", "run.eval_episodes=10"]  # the converged study's scenario and seeds


def position_cost(ref: ReferencePolicy, points: np.ndarray, chunk: int = 4096) -> np.ndarray:
    """C(p) for planned positions (P, 3): users' energy for mean tasks at an equal CPU split, each at its cheapest
    deadline-feasible gamma (``plan_move``'s score with one UAV)."""
    points = np.atleast_2d(points)
    cpu = np.full((1, 1, 1), ref.scenario.uav_cpu_hz / ref.K)
    out = np.empty(len(points))
    for i in range(0, len(points), chunk):
        _, up, relay = ref.serving(points[i : i + chunk, None, :])
        costs, _ = ref.costs(
            ref.mean_bits[None, :, None], ref.mean_density[None, :, None], up[..., None], relay[..., None], cpu
        )
        out[i : i + chunk] = ref.score(costs).min(-1).sum(-1)
    return out


class Greedy:
    def __init__(self, ref: ReferencePolicy) -> None:
        self.ref = ref

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        return self.ref.act(obs)[:3]


def greedy_path(ref: ReferencePolicy) -> np.ndarray:
    """The greedy flight's planned positions (N, 3) (they do not depend on the tasks or the jitter)."""
    p = [np.asarray(ref.scenario.uav_start_m[0], dtype=np.float64)]
    for _ in range(ref.scenario.num_slots - 1):
        p.append(np.clip(p[-1] + ref.plan_move(p[-1]), ref.core.box_lo, ref.core.box_hi))
    return np.array(p)


def reachable_minima(ref: ReferencePolicy, spacing: float) -> np.ndarray:
    """min {C(p) : |p - start| <= t r, p in the box} for every slot t (N,)."""
    lo, hi = ref.core.box_lo, ref.core.box_hi
    start = np.asarray(ref.scenario.uav_start_m[0], dtype=np.float64)
    axes = [np.linspace(lo[a], hi[a], int(np.ceil((hi[a] - lo[a]) / spacing)) + 1) for a in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    cost = position_cost(ref, grid)
    dist = np.linalg.norm(grid - start, axis=1)
    out = np.empty(ref.scenario.num_slots)
    for t in range(ref.scenario.num_slots):
        reach = t * ref.radius
        if t == 0:
            out[t] = position_cost(ref, start)[0]
            continue
        inside = dist <= reach
        x0 = grid[inside][np.argmin(cost[inside])]
        res = minimize(
            lambda p: position_cost(ref, p)[0],
            x0,
            method="SLSQP",
            bounds=list(zip(lo, hi, strict=True)),
            constraints=[{"type": "ineq", "fun": lambda p, r=reach: r - np.linalg.norm(p - start)}],
            options={"ftol": 1e-12, "maxiter": 200},
        )
        ok = res.success and np.linalg.norm(res.x - start) <= reach + 1e-6
        out[t] = min(cost[inside].min(), res.fun if ok else np.inf)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spacing", type=float, default=5.0, help="grid spacing (m) of each ball's first search")
    args = ap.parse_args()
    cfg = load_config(None, OVERRIDES)
    ref = ReferencePolicy(cfg.scenario, cfg.run.reference)
    path = greedy_path(ref)
    greedy = position_cost(ref, path)
    bound = reachable_minima(ref, args.spacing)
    s = summarise(evaluate_policy(lambda: MecEnv(cfg.scenario), HybridPolicy(Greedy(ref), ref), eval_seeds(cfg)))
    rows = [
        {
            "slots": f"{t0}-{t1 - 1}",
            "greedy_cost_J": round(float(greedy[t0:t1].sum()), 4),
            "lower_bound_J": round(float(bound[t0:t1].sum()), 4),
            "gap_J": round(float(greedy[t0:t1].sum() - bound[t0:t1].sum()), 4),
        }
        for t0, t1 in [(0, len(path)), (0, 16), (16, len(path))]
    ]
    rows[0]["greedy_episode_energy_J"] = round(s["energy_J_mean"], 4)
    rows[0]["greedy_episode_energy_J_ci95"] = round(s["energy_J_ci95"], 4)
    for r in rows:
        print(r)
    with (Path(__file__).parent / "best_flight.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


if __name__ == "__main__":
    main()
