"""Deterministic evaluation on a fixed set of seeds, and the summary statistics every report uses."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from scipy import stats

from marl_mec.algos.policy import Policy

EPISODE_KEYS = (
    "return",
    "energy_J",
    "deadline_violation_rate",
    "outage_rate",
    "battery_violation",
    "mean_speed_ok_probability",
)


def run_episode(env: gym.Env, policy: Policy, seed: int, deterministic: bool = True) -> dict[str, float]:
    """One episode from ``reset(seed=seed)``; the env's ``info["episode_totals"]`` where it gives them."""
    obs, _ = env.reset(seed=seed)
    total, length = 0.0, 0
    info: dict[str, Any] = {}
    while True:
        obs, r, terminated, truncated, info = env.step(policy.act(obs, deterministic))
        total += float(r)
        length += 1
        if terminated or truncated:
            break
    row = {"seed": seed, "return": total, "length": length}
    for key, value in info.get("episode_totals", {}).items():
        if key in EPISODE_KEYS and key != "return":
            row[key] = float(value)
    return row


def evaluate_policy(
    make_env: Callable[[], gym.Env], policy: Policy, seeds: Sequence[int], deterministic: bool = True
) -> list[dict[str, float]]:
    """One row per seed, from a fresh env (the training env's RNG is never touched)."""
    env = make_env()
    try:
        return [run_episode(env, policy, s, deterministic) for s in seeds]
    finally:
        env.close()


def mean_ci95(values: Sequence[float]) -> tuple[float, float]:
    """(mean, half-width of the Student-t 95% interval); half-width 0 for fewer than two values."""
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        return math.nan, math.nan
    if x.size < 2:
        return float(x.mean()), 0.0
    half = stats.t.ppf(0.975, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size)
    return float(x.mean()), float(half)


def summarise(rows: Sequence[dict[str, float]]) -> dict[str, float]:
    """Mean and 95% half-width of every episode metric present in ``rows``."""
    out: dict[str, float] = {"episodes": len(rows)}
    for key in EPISODE_KEYS:
        vals = [r[key] for r in rows if key in r]
        if vals:
            m, h = mean_ci95(vals)
            out[f"{key}_mean"], out[f"{key}_ci95"] = m, h
    return out


def policy_from_file(saved: dict[str, Any], env: gym.Env) -> Policy:
    """The acting policy of an exported ``actor.pt`` (already loaded weights-only) for ``env``: the registry's
    rebuild for the file's kind (``marl_mec.algos.registry.POLICY_FILES``).

    :raises ValueError: when the file's sizes do not fit the env's spaces.
    """
    from marl_mec.algos.registry import policy_from_file as rebuild

    return rebuild(saved, env)


def eval_seeds(cfg: Any) -> list[int]:
    """The run's evaluation seeds, shared by every learner and baseline: ``eval_seed + i``."""
    return [cfg.run.eval_seed + i for i in range(cfg.run.eval_episodes)]


def random_reference(cfg: Any) -> dict[str, float]:
    """Uniform random actions on the scenario's single-agent MDP, on the run's evaluation seeds: the floor every
    learner's table shows (a learner worse than this is a bug to find)."""
    from marl_mec.algos.policy import RandomPolicy
    from marl_mec.envs import MecEnv

    space = MecEnv(cfg.scenario).action_space
    return summarise(evaluate_policy(lambda: MecEnv(cfg.scenario), RandomPolicy(space, seed=0), eval_seeds(cfg)))


def optimisation_reference(cfg: Any) -> dict[str, float]:
    """The non-learning optimisation reference (``marl_mec.algos.reference``) on the run's evaluation seeds: the
    mark every learner's energy is stated against."""
    from marl_mec.algos.reference import ReferencePolicy
    from marl_mec.envs import MecEnv

    policy = ReferencePolicy(cfg.scenario, cfg.run.reference)
    return summarise(evaluate_policy(lambda: MecEnv(cfg.scenario), policy, eval_seeds(cfg)))
