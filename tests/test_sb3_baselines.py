"""PPO and A2C (SB3) on the single-agent MDP: the batched-core VecEnv against single envs, SB3's conventions,
learning with a negative control, the shared run directory, weights-only export, and resume bit for bit (IPPO's
too)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from marl_mec.algos.sb3 import CoreVecEnv
from marl_mec.config import ConfigError, load_config
from marl_mec.envs import MecEnv
from marl_mec.training.run import train

SMALL = ["scenario.num_users=3", "scenario.num_slots=10", "run.threads=1", "run.progress=false"]


def test_core_vec_env_equals_single_envs_with_sb3_autoreset():
    from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

    cfg = load_config(None, SMALL)
    B = 3
    vec = CoreVecEnv(cfg, B)
    assert isinstance(vec, VecEnv) and not isinstance(vec, DummyVecEnv) and vec.env.core.B == B  # one core, B rows
    vec.seed(7)
    obs = vec.reset()
    singles = [MecEnv(cfg.scenario) for _ in range(B)]
    ref = np.stack([e.reset(seed=7 + b)[0] for b, e in enumerate(singles)])
    assert np.allclose(obs, ref, atol=1e-6)
    rng = np.random.default_rng(0)
    for t in range(cfg.scenario.num_slots):
        a = 2 * rng.random((B, vec.action_space.shape[0])) - 1  # both act in [-1, 1]
        obs, rew, done, infos = vec.step(a)
        steps = [e.step(a[b]) for b, e in enumerate(singles)]
        assert np.allclose(rew, [s[1] for s in steps], rtol=1e-5)
        if t < cfg.scenario.num_slots - 1:
            assert not done.any() and np.allclose(obs, [s[0] for s in steps], atol=1e-6)
    assert done.all()
    for b in range(B):
        info = infos[b]
        assert np.allclose(info["terminal_observation"], steps[b][0], atol=1e-6)
        assert info["TimeLimit.truncated"] is True  # truncation: SB3 bootstraps the value of the last state
        assert info["episode_totals"]["energy_J"] == pytest.approx(steps[b][4]["episode_totals"]["energy_J"])
        assert "episode" not in info
    # the returned observations are the next episodes' first, as SB3's same-step autoreset has it
    assert np.allclose(obs, [e.reset()[0] for e in singles], atol=1e-6)


@pytest.mark.parametrize("algo", ["ppo", "a2c"])
def test_sb3_learner_beats_random_and_its_control_does_not(tmp_path, algo):
    from marl_mec.evaluation.evaluate import random_reference

    base = [*SMALL, "run.total_steps=6000", "run.eval_every=3000", "run.eval_episodes=10", f"run.algo={algo}"]
    random = random_reference(load_config(None, base))["energy_J_mean"]
    learned = train(load_config(None, base), tmp_path / "learn")
    control = train(load_config(None, [*base, f"{algo}.learning_rate=1e-9"]), tmp_path / "control")
    assert learned["energy_J_mean"] < 0.92 * random, (learned["energy_J_mean"], random)
    assert control["energy_J_mean"] > 0.92 * random  # the same check fails without learning
    assert learned["steps"] == 6000 and learned["agent_steps"] == 6000


def test_sb3_run_directory_and_weights_only_policy(tmp_path, capsys):
    from marl_mec.cli import main
    from marl_mec.training.checkpoint import load_weights_only

    run = tmp_path / "ppo"
    assert (
        main(
            [
                "train",
                "--algo",
                "ppo",
                "--total-steps",
                "400",
                "--no-progress",
                "--no-baselines",
                "--run-dir",
                str(run),
                "--set",
                "scenario.num_users=3",
                "--set",
                "scenario.num_slots=10",
                "--set",
                "run.eval_every=200",
                "--set",
                "run.eval_episodes=2",
            ]
        )
        == 0
    )
    summary = json.loads(capsys.readouterr().out)
    assert summary["algo"] == "ppo" and summary["steps"] == 400
    rows = (run / "eval.csv").read_text().splitlines()
    assert rows[0].startswith("step,") and [r.split(",")[0] for r in rows[1:]] == ["200", "400"]
    assert list(run.glob("events.out.tfevents.*"))
    saved = load_weights_only(run / "actor.pt", run / "actor.pt")
    assert saved["kind"] == "sb3_single_agent" and saved["algo"] == "ppo"
    assert main(["evaluate", str(run)]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["energy_J_mean"] == pytest.approx(summary["energy_J_mean"], rel=1e-9)


def test_sb3_learners_refuse_run_num_envs_and_another_runs_checkpoint(tmp_path):
    from marl_mec.training.checkpoint import CheckpointError

    with pytest.raises(ConfigError, match="a2c.copies"):
        train(load_config(None, [*SMALL, "run.algo=a2c", "run.num_envs=2"]), tmp_path / "x")
    with pytest.raises(CheckpointError, match="does not exist"):
        train(load_config(None, [*SMALL, "run.algo=ppo"]), tmp_path / "y", resume=tmp_path / "y")
    ppo = [*SMALL, "run.algo=ppo", "run.total_steps=600", "run.checkpoint_every=400", "run.eval_every=600"]
    train(load_config(None, ppo), tmp_path / "ppo")
    with pytest.raises(CheckpointError, match="another configuration"):  # another learner's, or another seed's
        train(load_config(None, [*ppo, "run.algo=a2c"]), tmp_path / "a2c", resume=tmp_path / "ppo")
    with pytest.raises(CheckpointError, match="another configuration"):
        train(load_config(None, [*ppo, "run.seed=1"]), tmp_path / "seed1", resume=tmp_path / "ppo")
    assert not (tmp_path / "a2c").exists() and not (tmp_path / "seed1").exists()  # refused before any file
    with pytest.raises(ConfigError, match="does not train"):
        train(load_config(None, [*SMALL, "run.algo=reference"]), tmp_path / "ref", resume=tmp_path / "ppo")


def _eval_rows(run_dir):
    from marl_mec.training.recorder import read_eval_csv

    return read_eval_csv(run_dir / "eval.csv", clocks=False)


@pytest.mark.parametrize("algo", ["ppo", "a2c", "ippo"])
def test_an_sb3_run_resumed_from_its_checkpoint_equals_the_uninterrupted_run(tmp_path, algo):
    """The part run stops mid-rollout at 600 steps; its checkpoint is where a rollout started after 400 (rollouts of
    128 env steps for PPO, 40 for A2C, 512 for IPPO): resumed to 1,200, every evaluation and the weights equal the
    run that went through."""
    from marl_mec.training.checkpoint import load_checkpoint

    sets = [*SMALL, f"run.algo={algo}", "run.eval_every=400", "run.checkpoint_every=400", "run.eval_episodes=2"]
    full = train(load_config(None, [*sets, "run.total_steps=1200"]), tmp_path / "full")
    train(load_config(None, [*sets, "run.total_steps=600"]), tmp_path / "part")
    step = load_checkpoint(tmp_path / "part")["step"]
    assert 400 <= step < 600
    resumed = train(load_config(None, [*sets, "run.total_steps=1200"]), tmp_path / "part", resume=tmp_path / "part")
    assert resumed["steps"] == full["steps"] == 1200
    assert resumed["actor_checksum"] == full["actor_checksum"]
    assert resumed["energy_J_mean"] == full["energy_J_mean"]
    assert _eval_rows(tmp_path / "part") == _eval_rows(tmp_path / "full")  # the part's own end at 600 replaced
    assert resumed["cpu_s"] >= load_checkpoint(tmp_path / "part")["state"]["arrays"]["loop"]["times"]["cpu_s"]


def test_a_sigterm_checkpoints_an_sb3_run_at_its_next_rollout_and_the_resumed_run_equals_the_uninterrupted(tmp_path):
    import signal
    import sys

    from interrupt import sigterm_when

    from marl_mec.training.checkpoint import load_checkpoint

    sets = [*SMALL, "run.algo=ppo", "run.total_steps=8192", "run.eval_every=4096", "run.checkpoint_every=512"]
    sets += ["run.eval_episodes=2"]
    full = train(load_config(None, sets), tmp_path / "full")
    run = tmp_path / "run"
    args = [sys.executable, "-m", "marl_mec.cli", "train", "--no-baselines", "--run-dir", str(run)]
    args += [a for s in sets for a in ("--set", s)]
    rc, err = sigterm_when(args, run / "checkpoints" / "latest.pt")  # the first checkpoint: training is under way
    assert rc == 128 + signal.SIGTERM, err
    assert "interrupted by signal" in err and "--resume" in err and "Traceback" not in err
    step = load_checkpoint(run)["step"]
    # the first checkpoint at 512; the signal answered where a later rollout started (PPO's: 16 steps x 8 copies)
    assert 640 <= step < 8192 and step % 128 == 0
    assert not (run / "summary.json").exists()
    resumed = train(load_config(None, sets), run, resume=run)
    assert resumed["actor_checksum"] == full["actor_checksum"] and resumed["steps"] == 8192
    assert _eval_rows(run) == _eval_rows(tmp_path / "full")


@pytest.mark.slow  # minutes of training: `pytest -m slow`
def test_ippo_beats_random_and_its_control_does_not(tmp_path):
    from marl_mec.evaluation.evaluate import random_reference

    base = [*SMALL, "run.total_steps=6000", "run.eval_every=3000", "run.eval_episodes=10", "run.algo=ippo"]
    random = random_reference(load_config(None, base))["energy_J_mean"]
    learned = train(load_config(None, base), tmp_path / "learn")
    control = train(load_config(None, [*base, "ippo.learning_rate=1e-9"]), tmp_path / "control")
    print(f"IPPO {learned['energy_J_mean']:.3f} J, control {control['energy_J_mean']:.3f} J, random {random:.3f} J")
    assert learned["energy_J_mean"] < 0.92 * random, (learned["energy_J_mean"], random)
    assert control["energy_J_mean"] > 0.92 * random  # the same check fails without learning
    assert learned["steps"] == 6000 and learned["agent_steps"] == 6000 * 4  # 3 users and the UAV, each a step
