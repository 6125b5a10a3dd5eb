"""Agent groups in the core, decentralised actors, the centralised critic, and multi-agent REDQ on the loop."""

import json

import numpy as np
import pytest
import torch

from marl_mec.algos import kernels, networks
from marl_mec.algos.redq import REDQ
from marl_mec.algos.registry import ALGOS, ma_actor_spec
from marl_mec.config import ALGOS as CONFIG_ALGOS
from marl_mec.config import ConfigError, load_config
from marl_mec.envs import MecCore, MecEnv, parallel_env
from marl_mec.envs.actions import to_decisions
from marl_mec.training.recorder import read_eval_csv
from marl_mec.training.run import train

SMALL = dict(num_users=3, num_slots=10)


def test_registry_is_the_config_choices():
    assert tuple(ALGOS) == CONFIG_ALGOS
    cfg = load_config(None)
    for spec in ALGOS.values():
        assert hasattr(cfg.run, spec.section)


def test_bare_key_of_two_sections_is_an_error():
    with pytest.raises(ConfigError, match=r"run\.redq\.utd_ratio and run\.ma_redq\.utd_ratio"):
        load_config(None, ["utd_ratio=3"])
    assert load_config(None, ["ma_redq.utd_ratio=3"]).run.ma_redq.utd_ratio == 3


def test_group_index_map_against_joint_action():
    par = parallel_env(**SMALL)
    par.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = {a: rng.random(par.action_space(a).shape) for a in par.agents}
    flat, _ = par.joint_action(actions)
    idx = par.core.action_index
    np.testing.assert_array_equal(flat[idx["uav"][0]], actions["uav_0"])
    for k in range(3):
        np.testing.assert_array_equal(flat[idx["user"][k]], actions[f"user_{k}"])  # (gamma, alpha)
        assert flat[3 + 3 + 3 + k] == actions[f"user_{k}"][0] and flat[3 + 3 + k] == actions[f"user_{k}"][1]
    assert sorted(np.concatenate([i.ravel() for i in idx.values()]).tolist()) == list(range(par.core.action_dim))


def test_batched_group_observations_equal_the_parallel_envs():
    core = MecCore(load_config(None, ["scenario.num_users=3", "scenario.num_slots=10"]).scenario, batch_size=3)
    pars = [parallel_env(**SMALL) for _ in range(3)]
    obs = [p.reset(seed=5 + i)[0] for i, p in enumerate(pars)]
    core.reset([np.random.Generator(np.random.PCG64(5 + i)) for i in range(3)])  # what reset(seed=5 + i) draws from
    rng = np.random.default_rng(1)
    for _ in range(4):
        uavs, users = core.observe_groups()  # the envs observe the core's float64 values as float32
        uavs, users, joint = (
            uavs.astype(np.float32),
            users.astype(np.float32),
            core.observe("agents").astype(np.float32),
        )
        for i, p in enumerate(pars):
            np.testing.assert_array_equal(uavs[i, 0], obs[i]["uav_0"])
            for k in range(3):
                np.testing.assert_array_equal(users[i, k], obs[i][f"user_{k}"])
            lay = core.agent_layout()
            np.testing.assert_array_equal(joint[i, : lay["state_dim"]], p.state())
        acts = rng.random((3, core.action_dim))  # in [0, 1]: valid actions of the envs and decisions of the core
        core.step(core.split_flat_actions(to_decisions(acts)))
        for i, p in enumerate(pars):
            obs[i] = p.step(
                {
                    a: acts[i][core.action_index["uav" if a.startswith("uav") else "user"][int(a.split("_")[1])]]
                    for a in p.agents
                }
            )[0]


def ma_learner(share=True):
    env = MecEnv(observation="agents", **SMALL)
    lay = env.agent_layout()
    cfg = load_config(None, ["ma_redq.hidden_sizes=16", "ma_redq.num_critics=3", f"ma_redq.share_user_actor={share}"])
    spec = ma_actor_spec(lay, 16, 2, share)
    return (
        env,
        lay,
        REDQ(
            env.observation_space.shape[0],
            env.action_space.shape[0],
            cfg.run.ma_redq,
            seed=0,
            actor_spec=spec,
            critic_obs_dim=lay["state_dim"],
        ),
    )


@pytest.mark.parametrize("share", [True, False])
def test_ctde_an_agents_action_depends_on_its_own_observation_only(share):
    env, lay, learner = ma_learner(share)
    obs, _ = env.reset(seed=0)
    x = torch.as_tensor(obs, dtype=torch.float32)[None]
    a0 = learner.act(x[None], deterministic=True)[0]
    idx = env.parallel.core.action_index
    users = lay["groups"]["user"]
    for j in range(3):  # perturb user j's observation: only user j's action moves
        y = x.clone()
        off = users["obs_offset"] + j * users["obs_dim"]
        y[0, off : off + users["obs_dim"]] += 0.5
        a1 = learner.act(y[None], deterministic=True)[0][0]
        changed = set(np.flatnonzero((a1 != a0[0]).numpy()).tolist())
        assert changed and changed <= set(idx["user"][j].tolist())
    y = x.clone()  # perturb the UAV's observation (and the critic's state): no user action moves
    y[0, : lay["state_dim"] + lay["groups"]["uav"]["obs_dim"]] += 0.5
    a1 = learner.act(y[None], deterministic=True)[0][0]
    assert set(np.flatnonzero((a1 != a0[0]).numpy()).tolist()) <= set(idx["uav"][0].tolist())
    assert learner.critic.layers[0].weight.shape[1] == lay["state_dim"] + env.action_space.shape[0]
    assert lay["state_dim"] == 2 * 3 + 4 + 1 and env.action_space.shape[0] == 3 * 1 + 3 * 3
    assert torch.equal(learner.target_entropy, -torch.tensor([6.0, 6.0]))  # -(3 + K) and -(2K)


def test_independent_user_actors_are_one_stacked_ensemble():
    _, _, learner = ma_learner(share=False)
    user = learner.actor.groups["user"].net
    assert user.mu.weight.shape == (3, 16, 2)  # [K users, hidden, act]
    assert not any(isinstance(m, torch.nn.Linear) for m in user.modules())


@pytest.mark.parametrize("precision", ["float32", "bfloat16"])
@pytest.mark.parametrize("share", [True, False])
def test_a_gradient_free_draw_in_blocks_of_rows_equals_one_pass(monkeypatch, share, precision):
    """The targets' next-action draw runs the actors in blocks of rows (cache-sized): the values of one pass over
    all rows (to the BLAS's rounding: it may pick another kernel for a block's shape), with blocks that do not
    divide the rows evenly."""
    env, lay, learner = ma_learner(share)
    obs = torch.rand(1, 101, env.observation_space.shape[0])

    def draw():
        learner.generators[0].manual_seed(5)
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=precision == "bfloat16"):
            a, logp = learner.actor(obs, generators=learner.generators)
        return a.detach(), logp.detach()

    with torch.enable_grad():  # a forward that records a gradient is never blocked
        whole = draw()
    monkeypatch.setattr(kernels, "CHUNK_BYTES", 4 * 16 * 7 * 3)
    user = learner.actor.groups["user"].net
    agents = lay["groups"]["user"]["n_agents"]
    members, rows = (1, 101 * agents) if share else (agents, 101)
    assert (
        user.chunk_rows(members, agents if share else 0, itemsize=2 if precision == "bfloat16" else 4) < rows
    )  # blocks
    with torch.no_grad():
        blocked = draw()
    tol = {"atol": 1e-5, "rtol": 1e-5} if precision == "float32" else {"atol": 3e-2, "rtol": 1e-2}
    torch.testing.assert_close(blocked[0], whole[0], **tol)
    torch.testing.assert_close(blocked[1], whole[1], **tol)


def test_blocks_are_an_eighth_of_the_last_level_cache(tmp_path, monkeypatch):
    for index, (level, kind, size) in enumerate([(1, "Data", "32K"), (2, "Unified", "512K"), (3, "Unified", "16384K")]):
        d = tmp_path / f"index{index}"
        d.mkdir()
        (d / "level").write_text(f"{level}\n")
        (d / "type").write_text(kind)
        (d / "size").write_text(f"{size}\n")
    assert kernels.last_level_cache_bytes(str(tmp_path)) == 16 * 2**20
    assert kernels.last_level_cache_bytes(str(tmp_path / "none")) is None
    assert kernels.block_bytes(16 * 2**20) == 2 * 2**20  # 16 MiB / 8
    assert kernels.block_bytes(105 * 2**20) == 8 * 2**20 and kernels.block_bytes(None) == 8 * 2**20  # at most 8 MiB
    assert kernels.block_bytes(2 * 2**20) == 2**20  # at least 1 MiB
    monkeypatch.setattr(kernels, "CHUNK_BYTES", 2 * 2**20)
    net = networks.EnsembleSquashedGaussianActor(1, 4, 2, 128, 2)
    # 2 MiB over 128 units and 15 agents a row group: 2^21 / (4 * 128 * 15) = 273.07 -> 273 * 15 rows of float32,
    # 546 * 15 of bfloat16, 34 * 15 for 8 members
    assert net.chunk_rows(1, 15, itemsize=4) == 4095 and net.chunk_rows(1, 15, itemsize=2) == 8190
    assert net.chunk_rows(8, 15, itemsize=4) == 510
    assert net.chunk_rows(1, 15, total=6000, itemsize=4) == 3000  # two equal blocks, not 4095 + 1905


MA = [
    "run.algo=ma-redq",
    "scenario.num_users=3",
    "scenario.num_slots=10",
    "run.eval_episodes=2",
    "run.log_every=20",
    "run.progress=false",
    "ma_redq.random_steps=60",
    "ma_redq.utd_ratio=2",
    "ma_redq.batch_size=32",
    "ma_redq.hidden_sizes=32",
    "ma_redq.buffer_size=1000",
    "ma_redq.num_critics=4",
]


def ma(steps, **kw):
    return load_config(None, MA + [f"run.total_steps={steps}"] + [f"{k}={v}" for k, v in kw.items()])


def eval_rows(d):
    return read_eval_csv(d / "eval.csv", clocks=False)


def test_ma_redq_is_deterministic_and_resumes_exactly(tmp_path):
    a = train(ma(1000, **{"run.eval_every": 500}), tmp_path / "a")
    b = train(ma(1000, **{"run.eval_every": 500}), tmp_path / "b")
    assert a["actor_checksum"] == b["actor_checksum"] and eval_rows(tmp_path / "a") == eval_rows(tmp_path / "b")
    sets = {"run.eval_every": 100, "run.checkpoint_every": 150}
    full = train(ma(300, **sets), tmp_path / "full")
    train(ma(150, **sets), tmp_path / "part")
    resumed = train(ma(300, **sets), tmp_path / "part", resume=tmp_path / "part")
    assert resumed["actor_checksum"] == full["actor_checksum"]
    assert [r for r in eval_rows(tmp_path / "part") if r["step"] != 150] == eval_rows(tmp_path / "full")

    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(tmp_path / "a"))
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    assert {
        "losses/actor_uav",
        "losses/actor_user",
        "charts/alpha_uav",
        "charts/alpha_user",
        "losses/critic",
        "eval/energy_J",
    } <= tags


def test_num_envs_collects_b_scenarios_a_step(tmp_path):
    s = train(ma(400, **{"run.num_envs": 4, "run.eval_every": 200}), tmp_path / "b4")
    assert s["steps"] == 400 and s["train_episodes"] == 40 and s["num_envs"] == 4
    assert [r["step"] for r in read_eval_csv(tmp_path / "b4" / "eval.csv")] == [200, 400]
    assert s["critic_updates"] == (400 - 60) * 2


LEARN = [
    "run.algo=ma-redq",
    "scenario.num_users=3",
    "run.progress=false",
    "run.total_steps=3000",
    "run.eval_every=3000",
    "run.eval_episodes=5",
    "run.checkpoint_every=100000",
    "ma_redq.random_steps=500",
    "ma_redq.utd_ratio=2",
    "ma_redq.batch_size=128",
    "ma_redq.hidden_sizes=64",
    "ma_redq.num_critics=5",
    "ma_redq.buffer_size=5000",
]


@pytest.mark.slow  # minutes of training: `pytest -m slow`
def test_ma_redq_learns_and_a_frozen_critic_does_not(tmp_path):
    """K = 3: a CI-sized MA-REDQ run beats uniform random actions on the evaluation seeds by a clear margin;
    the same run with a critic learning rate of 1e-12 does not reach that threshold."""
    from marl_mec.evaluation.evaluate import random_reference

    cfg = load_config(None, LEARN)
    random_j = random_reference(cfg)["energy_J_mean"]
    threshold = 0.8 * random_j
    learned = train(cfg, tmp_path / "ok")
    broken = train(load_config(None, LEARN + ["ma_redq.critic_lr=1e-12"]), tmp_path / "broken")
    print(random_j, learned["energy_J_mean"], broken["energy_J_mean"])
    assert learned["energy_J_mean"] < threshold < broken["energy_J_mean"]


IPPO = [
    "run.algo=ippo",
    "scenario.num_users=3",
    "scenario.num_slots=10",
    "run.total_steps=300",
    "run.eval_every=150",
    "run.eval_episodes=2",
    "run.progress=false",
    "ippo.n_steps=16",
    "ippo.batch_size=64",
    "ippo.n_epochs=2",
    "ippo.hidden_sizes=32",
    "ippo.copies=2",
]


def test_shared_agent_policy_sees_what_supersuit_builds():
    """The evaluator's IPPO policy pads and tags each agent's observation exactly as SuperSuit's wrappers do."""
    from marl_mec.algos.sb3 import SharedAgentPolicy, ippo_vec_env

    cfg = load_config(None, IPPO)
    vec, concat = ippo_vec_env(cfg, copies=1)
    try:
        ss_obs, _ = concat.reset(seed=4)
        env = MecEnv(cfg.scenario, observation="agents")
        joint, _ = env.reset(seed=4)
        mine = SharedAgentPolicy(None, env.agent_layout()).agent_observations(joint[None])
        np.testing.assert_allclose(mine, ss_obs, rtol=0, atol=1e-6)
    finally:
        vec.close()


def test_ippo_trains_on_environment_steps_and_evaluates_from_its_file(tmp_path, capsys):
    from marl_mec.cli import main

    run = tmp_path / "ippo"
    assert (
        main(
            ["train", "--algo", "ippo", "--run-dir", str(run), "--no-progress"] + sum((["--set", s] for s in IPPO), [])
        )
        == 0
    )
    s = json.loads((run / "summary.json").read_text())
    assert (
        s["steps"] == 300 and s["agent_steps"] == 300 * 4 and s["train_episodes"] == 300 // 10
    )  # env steps summed over the copies
    assert [r["step"] for r in read_eval_csv(run / "eval.csv")] == [150, 300]
    capsys.readouterr()
    assert main(["evaluate", str(run), "--episodes", "2"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["energy_J_mean"] == pytest.approx(s["energy_J_mean"])
    assert main(["train", "--resume", str(run), "--no-progress"]) == 2


def test_compare_formulations_smoke(tmp_path):
    from marl_mec.cli import main

    out = tmp_path / "cmp"
    assert main(["compare", "formulations", "--profile", "smoke", "--out", str(out), "--workers", "1"]) == 0
    for name in ("curves.png", "curves.pdf", "table.csv", "table.md"):
        assert (out / name).stat().st_size > 300, name
    text = (out / "table.md").read_text()
    assert all(label in text for label in ("REDQ (single agent)", "MA-REDQ", "IPPO", "uniform random"))
    before = (out / "redq_seed0" / "summary.json").stat().st_mtime_ns
    assert main(["compare", "formulations", "--profile", "smoke", "--out", str(out), "--workers", "1"]) == 0
    assert (out / "redq_seed0" / "summary.json").stat().st_mtime_ns == before  # finished runs are reused


def test_group_policy_acts_on_the_cores_batched_group_observations():
    env, lay, learner = ma_learner()
    core = env.parallel.core
    env.reset(seed=3)
    uavs, users = core.observe_groups()
    out = learner.actor.act_groups(
        {"uav": torch.as_tensor(uavs, dtype=torch.float32), "user": torch.as_tensor(users, dtype=torch.float32)}
    )
    assert out["uav"].shape == (1, 1, 6) and out["user"].shape == (1, 3, 2)
    flat = learner.act(torch.as_tensor(core.observe("agents"), dtype=torch.float32)[None], deterministic=True)[0]
    idx = core.action_index
    assert torch.equal(flat[0, idx["uav"][0]], out["uav"][0, 0])
    for k in range(3):
        assert torch.equal(flat[0, idx["user"][k]], out["user"][0, k])


def test_jobs_reuse_only_runs_of_the_same_settings(tmp_path):
    from marl_mec.studies.compare import run_overrides
    from marl_mec.studies.jobs import BatchConflict, Job, finished, run_jobs

    job = Job(str(tmp_path / "r"), tuple(run_overrides("smoke", "redq", 0)))
    run_jobs([job], workers=1)
    assert finished(job)
    other = job._replace(overrides=(*job.overrides, "run.eval_episodes=1"))
    assert not finished(other)
    with pytest.raises(BatchConflict, match="run.eval_episodes"):  # never deleted: refused, nothing run
        run_jobs([other], workers=1)
    assert finished(job)
    run_jobs([other], workers=1, supersede=True)  # moved aside on request, then run again
    assert finished(other) and not finished(job)
    assert len(list((tmp_path / "superseded").glob("*/r/summary.json"))) == 1
    # Another learner's settings do not decide this run's numbers: a change there keeps it finished.
    assert finished(other._replace(overrides=(*other.overrides, "ppo.learning_rate=0.5", "a2c.n_steps=7")))
