"""Slow training checks, kept out of CI: ``pytest -m slow``."""

from pathlib import Path

import pytest

from marl_mec.config import load_config
from marl_mec.training.run import train

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_redq_pendulum_5000_steps(tmp_path):
    summary = train(load_config(ROOT / "configs" / "pendulum.yaml", ["run.progress=false"]), tmp_path / "pendulum")
    print(summary)
    assert summary["return_mean"] >= -250.0, summary


@pytest.mark.slow
def test_sb3_ppo_defaults_on_the_registered_env_beat_uniform_random():
    """The README's snippet at SB3's defaults (4 envs, no tuning), 60,000 steps, on the shared evaluation seeds.
    Control: the same policy untrained (its deterministic action is the box's centre) does not beat random."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    from marl_mec.algos.sb3 import StatePolicy
    from marl_mec.envs import MecEnv
    from marl_mec.evaluation.evaluate import eval_seeds, evaluate_policy, random_reference, summarise

    torch.set_num_threads(1)
    cfg = load_config(None, [])
    model = PPO("MlpPolicy", make_vec_env("marl_mec/UavMec-v0", n_envs=4, seed=0), seed=0, device="cpu")

    def energy() -> float:
        rows = evaluate_policy(lambda: MecEnv(cfg.scenario), StatePolicy(model.policy), eval_seeds(cfg))
        return summarise(rows)["energy_J_mean"]

    untrained = energy()
    model.learn(60_000)
    trained, random = energy(), random_reference(cfg)["energy_J_mean"]
    print(f"SB3 PPO defaults, 60k steps: {trained:.2f} J; untrained {untrained:.2f} J; uniform random {random:.2f} J")
    assert untrained > random  # the control: without learning it does not beat random
    assert trained < random
