"""The BenchMARL task family and learners (the ``benchmarl`` extra; skipped where it is not installed)."""

import json
import warnings

import numpy as np
import pytest
import torch

pytest.importorskip("benchmarl")

from torchrl.envs import PettingZooWrapper, check_env_specs  # noqa: E402
from torchrl.envs.utils import step_mdp  # noqa: E402

from marl_mec.algos.benchmarl.learner import BenchmarlPolicy, build_experiment  # noqa: E402
from marl_mec.algos.benchmarl.task import MarlMecTask, MarlMecTaskClass, task_names  # noqa: E402
from marl_mec.algos.benchmarl.torchrl_env import MecTorchEnv, make_torchrl_env  # noqa: E402
from marl_mec.cli import main  # noqa: E402
from marl_mec.config import load_config, scenario_from  # noqa: E402
from marl_mec.envs import MecVectorEnv, parallel_env  # noqa: E402
from marl_mec.training.checkpoint import load_policy_file  # noqa: E402

SMALL = dict(num_users=3, num_slots=4, num_uavs=2)
# a run of two batches of 200 steps from 2 scenarios, few updates: the plumbing, in seconds
TINY = [
    "--frames",
    "400",
    "--set",
    "run.benchmarl.frames_per_batch=200",
    "--set",
    "run.benchmarl.n_envs=2",
    "--set",
    "run.benchmarl.off_policy_n_optimizer_steps=8",
    "--set",
    "run.benchmarl.on_policy_n_minibatch_iters=2",
    "--set",
    "run.benchmarl.on_policy_minibatch_size=100",
    "--set",
    "run.benchmarl.hidden_sizes=32",
    "--set",
    "run.eval_every=200",
    "--set",
    "run.eval_episodes=2",
    "--no-progress",
    "--no-baselines",
]


@pytest.mark.parametrize("name", ["paper", "users_9", "uavs_2"])
def test_each_named_task_builds_and_rolls_out_under_check_env_specs(name):
    assert name in task_names()
    task = MarlMecTask[name.upper()].get_from_yaml()
    sc = task.scenario
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warnings from the task, its env or its specs
        env = task.get_env_fun(num_envs=3, continuous_actions=True, seed=0, device="cpu")()
        check_env_specs(env)
        td = env.rollout(sc.num_slots + 1, break_when_any_done=False)
    assert task.group_map(env) == {
        "uav": [f"uav_{m}" for m in range(sc.num_uavs)],
        "user": [f"user_{k}" for k in range(sc.num_users)],
    }
    assert task.max_steps(env) == sc.num_slots
    assert td["next", "done"][:, sc.num_slots - 1].all() and not td["next", "done"][:, 0].any()
    for spec in (task.observation_spec(env), task.state_spec(env), task.action_spec(env)):
        assert all(leaf.dtype == torch.float32 for leaf in spec.values(True, True))
    assert task.state_spec(env)["state"].shape == (env.venv.agent_layout()["state_dim"],)
    assert "state" not in task.observation_spec(env).keys()
    assert float(task.action_spec(env)["user", "action"].space.low.min()) == -1.0


def test_the_batched_env_is_the_parallel_env_step_for_step():
    """Scenario i of MecTorchEnv seeded s is the parallel env seeded s + i: observations, state, reward and
    done flags, over two episodes (the second from the continued generators), with M = 2 UAVs."""
    sc = scenario_from(None, **SMALL)
    B = 2
    env = MecTorchEnv(sc, B, seed=5)
    td = env.reset()
    ps = [parallel_env(sc) for _ in range(B)]
    obs = [p.reset(seed=5 + i)[0] for i, p in enumerate(ps)]
    rng = np.random.default_rng(0)
    for _ in range(2 * sc.num_slots):
        for i, p in enumerate(ps):
            np.testing.assert_allclose(td["state"][i].numpy(), p.state(), atol=1e-6)
            for name in ("uav", "user"):
                theirs = np.stack([obs[i][a] for a in env.group_map[name]])
                np.testing.assert_allclose(td[name, "observation"][i].numpy(), theirs, atol=1e-6)
        acts = {k: rng.uniform(-1, 1, (B, *env.action_spec[k, "action"].shape[1:])) for k in ("uav", "user")}
        for k, a in acts.items():
            td[k, "action"] = torch.as_tensor(a, dtype=torch.float32)
        out = env.step(td)
        for i, p in enumerate(ps):
            joint = {agent: acts[k][i][j].astype(np.float32) for k in acts for j, agent in enumerate(env.group_map[k])}
            obs[i], reward, _, truncated, _ = p.step(joint)
            for name in ("uav", "user"):
                np.testing.assert_allclose(out["next", name, "reward"][i].numpy().ravel(), reward["user_0"], rtol=1e-6)
            assert bool(out["next", "done"][i]) == truncated["user_0"] == bool(out["next", "user", "done"][i].all())
        if out["next", "done"].all():
            td = env.reset()
            obs = [p.reset()[0] for p in ps]
        else:
            td = step_mdp(out)


def test_the_batched_env_has_the_keys_and_specs_of_torchrls_wrapper():
    sc = scenario_from(None, **SMALL)
    ours = MecTorchEnv(sc, 1, seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        theirs = PettingZooWrapper(parallel_env(sc), return_state=True, use_mask=False, seed=0)
    assert ours.group_map == theirs.group_map
    for a, b in (
        (ours.full_observation_spec_unbatched, theirs.full_observation_spec),
        (ours.full_action_spec_unbatched, theirs.full_action_spec),
        (ours.full_reward_spec_unbatched, theirs.full_reward_spec),
        (ours.full_done_spec_unbatched, theirs.full_done_spec),
    ):
        assert sorted(map(str, a.keys(True, True))) == sorted(map(str, b.keys(True, True)))
        for key in a.keys(True, True):
            assert (a[key].shape, a[key].dtype) == (b[key].shape, b[key].dtype), key
            if hasattr(b[key], "space") and hasattr(b[key].space, "low"):
                assert torch.equal(a[key].space.low, b[key].space.low) and torch.equal(
                    a[key].space.high, b[key].space.high
                )
    # and the single-env wrapper the task family also gives is the wrapper
    assert make_torchrl_env(sc).group_map == theirs.group_map


def test_the_policy_on_the_joint_observation_acts_as_benchmarls_on_the_groups(tmp_path):
    """BenchmarlPolicy (the evaluator's view: one flat joint observation, one flat joint action) gives the actions
    the experiment's policy gives on the batched env's grouped observations, each in its place."""
    cfg = load_config(
        None, [f"scenario.{k}={v}" for k, v in SMALL.items()] + ["run.algo=benchmarl-masac"]
    ).with_overrides(["run.total_steps=400", "run.benchmarl.frames_per_batch=200", "run.benchmarl.n_envs=2"])
    exp = build_experiment(cfg, tmp_path)
    grouped = MecTorchEnv(cfg.scenario, 3, seed=7).reset()
    flat_env = MecVectorEnv(3, cfg.scenario, observation="agents")
    joint, _ = flat_env.reset(seed=7)
    layout = flat_env.agent_layout()
    actions = BenchmarlPolicy(exp.policy, layout).act(joint)
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        out = exp.policy(grouped)
    for name, g in layout["groups"].items():
        np.testing.assert_allclose(
            actions[:, np.asarray(g["act_index"]).ravel()], out[name, "action"].reshape(3, -1).numpy(), atol=1e-6
        )
    exp.close()


@pytest.mark.parametrize("algorithm", ["masac", "mappo"])
def test_a_benchmarl_learner_leaves_an_evaluated_run_directory(tmp_path, algorithm, capsys):
    run = tmp_path / "run"
    args = ["benchmarl", "--algorithm", algorithm, "--task", "users_9", "--seed", "3", "--run-dir", str(run), *TINY]
    assert main(args) == 0
    assert "%|" not in capsys.readouterr().err  # --no-progress (TINY): BenchMARL's own bar is off too
    summary = json.loads((run / "summary.json").read_text())
    assert summary["algo"] == f"benchmarl-{algorithm}" and summary["steps"] == 400 and summary["iterations"] == 2
    assert summary["num_users"] == 9 and summary["seed"] == 3
    rows = (run / "eval.csv").read_text().splitlines()
    assert [r.split(",")[0] for r in rows[1:]] == ["200", "400"]
    saved = load_policy_file(run / "actor.pt")  # weights-only
    assert saved["kind"] == "benchmarl" and saved["algorithm"] == algorithm
    assert not list(run.glob("*.pkl")) and not (run / "checkpoints").exists()  # BenchMARL's pickles stay out
    capsys.readouterr()
    assert main(["evaluate", str(run), "--episodes", "2"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["energy_J_mean"] == pytest.approx(summary["energy_J_mean"], rel=1e-9)
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(run))
    events.Reload()
    assert [e.step for e in events.Scalars("eval/energy_J")] == [200, 400]
    assert any(t.startswith("losses/user_") for t in events.Tags()["scalars"])


def test_the_same_seed_gives_the_same_numbers(tmp_path):
    out = []
    for d in ("a", "b"):
        args = ["benchmarl", "--algorithm", "mappo", "--task", "users_9", "--run-dir", str(tmp_path / d), *TINY]
        assert main(args) == 0
        out.append(json.loads((tmp_path / d / "summary.json").read_text()))
    assert out[0]["actor_checksum"] == out[1]["actor_checksum"]
    assert out[0]["energy_J_mean"] == out[1]["energy_J_mean"]


def test_a_budget_of_no_whole_number_of_batches_is_refused_naming_the_fields(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["benchmarl", "--algorithm", "masac", "--frames", "300", "--run-dir", str(run)]) == 2
    err = capsys.readouterr().err
    assert "run.total_steps: 300" in err and "run.benchmarl.frames_per_batch = 4000" in err
    assert not (run / "config.yaml").exists()
    assert main(["benchmarl", "--algorithm", "masac", "--task", "nine", "--run-dir", str(run)]) == 2
    assert "--task: 'nine' is not one of" in capsys.readouterr().err


def test_a_task_of_unknown_fields_is_refused_naming_the_field():
    with pytest.raises(Exception, match="num_user"):
        MarlMecTaskClass("mine", {"num_user": 9})
