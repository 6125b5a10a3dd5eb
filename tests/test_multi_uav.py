"""Several UAVs (docs/formulations.md): association, per-UAV CPU split and relays, separation, agents and flattening; and
M = 1 exactly the single-UAV model."""

import sys
from pathlib import Path

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from marl_mec import model
from marl_mec.config import ConfigError, load_config
from marl_mec.envs import Decisions, MecCore, MecEnv, parallel_env
from marl_mec.envs.parallel import episode_info, slot_info

# The single-UAV model before the multi-UAV extension, recorded by ``record`` on commit 0c2ec08's code: from a
# worktree of that commit, ``PYTHONPATH=<worktree> python tests/test_multi_uav.py tests/data/single_uav_model_0c2ec08.npz``.
FIXTURE = Path(__file__).parent / "data" / "single_uav_model_0c2ec08.npz"
CASES = {
    "k6": {"num_users": 6},
    "k4_sampled_projection": {"num_users": 4, "fading": "sampled", "scheme": "projection", "num_slots": 20},
}


def record(**cfg):
    """50 slots (``num_slots``) of the state, the reward and every slot quantity (docs/info.md) under uniform random
    decisions, the episode's totals, and every agent's first observation: the model's own quantities (float64,
    decisions in [0, 1]), as the envs produced them before they moved to float32 spaces and [-1, 1] actions. Reads
    0c2ec08's API too (``observe_state``, ``_observations``), so that the same function recorded the fixture."""
    par = parallel_env(**cfg)
    par.reset(seed=0)
    core = par.core
    rng = np.random.default_rng(0)
    rows = {}
    for _ in range(cfg.get("num_slots", 50)):
        result = core.step(core.split_flat_actions(rng.random((1, core.action_dim))))
        state = core.observe("state") if hasattr(core, "observe") else core.observe_state(with_slot=False)
        rows.setdefault("state", []).append(np.asarray(state[0], dtype=np.float64))
        rows.setdefault("reward", []).append(np.float64(result.reward[0]))
        for k, v in slot_info(result, 0).items():
            if k not in ("penalty_separation", "min_separation_m"):  # the two keys the extension added
                rows.setdefault(f"slot/{k}", []).append(np.asarray(v, dtype=np.float64))
    out = {k: np.stack(v) for k, v in rows.items()}
    out |= {f"episode/{k}": np.float64(v) for k, v in episode_info(core.episode_stats(), 0).items()}
    fresh = parallel_env(**cfg)
    fresh.reset(seed=0)
    if hasattr(fresh.core, "observe_groups"):
        uavs, users = fresh.core.observe_groups()
        first = dict(zip(fresh.uav_agents, uavs[0], strict=True)) | dict(zip(fresh.user_agents, users[0], strict=True))
    else:
        first = fresh._observations()
    return out | {f"first_obs/{a}": np.asarray(o, dtype=np.float64) for a, o in first.items()}


def differences(case, got, expected):
    """The quantities of ``got`` that differ from the fixture's ``case``, and any missing or extra one. Within
    1e-10 relative: one machine gives the same bits as 0c2ec08's code did (checked when recorded), but numpy's
    vectorised exp and log round their last bit differently on other CPUs (AVX-512 against AVX2)."""
    theirs = {k.split("/", 1)[1]: expected[k] for k in expected.files if k.startswith(case + "/")}
    bad = sorted(set(got) ^ set(theirs))
    return bad + [
        k
        for k in sorted(set(got) & set(theirs))
        if not np.allclose(got[k], theirs[k], rtol=1e-10, atol=1e-12, equal_nan=True)
    ]


def test_one_uav_is_exactly_the_single_uav_model():
    expected = np.load(FIXTURE)
    for case, cfg in CASES.items():
        assert differences(case, record(**cfg), expected) == [], case
    # the check can fail: another scheme than the fixture's
    assert "slot/gamma" in differences("k6", record(num_users=6, scheme="no_compression"), expected)
    e = MecEnv(num_users=3)
    e.reset(seed=0)
    info = e.step(e.action_space.sample())[-1]
    assert info["slot"]["penalty_separation"] == 1.0 and info["slot"]["min_separation_m"] == np.inf


def test_default_starts_spread_along_the_edge_and_bad_starts_are_refused():
    s = load_config(None, ["scenario.num_uavs=3"]).scenario
    assert s.uav_start_m == ((0, 0, 150), (0, 250, 150), (0, 500, 150))
    with pytest.raises(ConfigError, match="2 start positions given for num_uavs = 3"):
        load_config(None, ["scenario.num_uavs=3", "scenario.uav_start_m=[[0, 0, 150], [10, 0, 150]]"])
    with pytest.raises(ConfigError, match=r"num_uavs: 9 .*\[1, 8\]"):
        load_config(None, ["scenario.num_uavs=9"])


def core_with(users_xy, uavs_xyz, **kw):
    """A 2-user-or-more core with no jitter, users and UAVs where the test puts them."""
    cfg = load_config(
        None,
        [
            f"scenario.num_users={len(users_xy)}",
            f"scenario.num_uavs={len(uavs_xyz)}",
            "scenario.jitter_std_m=0",
            f"scenario.uav_start_m={[list(u) for u in uavs_xyz]}",
        ]
        + [f"scenario.{k}={v}" for k, v in kw.items()],
    ).scenario
    core = MecCore(cfg, batch_size=1)
    core.reset([np.random.default_rng(0)])
    core.nodes[0, : len(users_xy), :2] = users_xy
    return core


def decisions(core, weights, alpha=0.5, gamma=1.0):
    K, M = core.K, core.M
    return Decisions(
        np.full((1, M, 3), 0.5),
        np.asarray(weights, float).reshape(1, M, K),
        np.full((1, K), alpha),
        np.full((1, K), gamma),
    )


def test_association_is_the_best_uplink_and_each_uav_relays_its_own_users():
    # users 0 and 2 near UAV 0 (x = 0), user 1 near UAV 1 (x = 400); rates recomputed here from docs/model.md
    core = core_with([[10, 0], [390, 0], [20, 10]], [[0, 0, 150], [400, 0, 150]])
    res = core.step(decisions(core, np.ones((2, 3))))
    np.testing.assert_array_equal(res.association[0], [0, 1, 0])
    c = core.cfg
    for k, m in enumerate([0, 1, 0]):
        u = np.array([*core.users[0, k, :2], 0.0])
        d = np.linalg.norm(res.uav_actual[0, m] - u)
        rate = c.user_bandwidth_hz * np.log2(
            1
            + c.channel_gain_ref
            * c.user_tx_power_w
            * model.logistic_fading(150 / d, c.fading_b1, c.fading_b2, c.fading_c1, c.fading_c2)
            / (c.user_bandwidth_hz * c.noise_psd_w_per_hz * d**2)
        )
        assert res.rate_up[0, k] == pytest.approx(rate, rel=1e-12)
        d_bs = np.linalg.norm(res.uav_actual[0, m] - np.array([500, 500, 0.0]))
        relay = c.user_bandwidth_hz * np.log2(
            1
            + c.channel_gain_ref
            * c.uav_tx_power_w
            * model.logistic_fading(150 / d_bs, c.fading_b1, c.fading_b2, c.fading_c1, c.fading_c2)
            / (c.user_bandwidth_hz * c.noise_psd_w_per_hz * d_bs**2)
        )
        assert res.rate_relay[0, k] == pytest.approx(relay, rel=1e-12)


def test_each_uav_splits_its_own_cpu_over_the_users_it_serves():
    core = core_with([[10, 0], [390, 0], [20, 10], [380, 5]], [[0, 0, 150], [400, 0, 150]])
    # UAV 0 serves users 0, 2 with weights 1 and 3 (its weights for users 1, 3 do not count);
    # UAV 1 serves users 1, 3 with all-zero weights: an equal split.
    w = [[1.0, 9.0, 3.0, 9.0], [5.0, 0.0, 5.0, 0.0]]
    res = core.step(decisions(core, w))
    np.testing.assert_array_equal(res.association[0], [0, 1, 0, 1])
    np.testing.assert_allclose(res.cpu_hz[0], [7.5e9, 15e9, 22.5e9, 15e9])
    e = res.uav_energy[0] - res.flight_energy[0]  # each UAV pays for its own users' relaying and computing
    costs = model.task_costs(
        task_bits=core.bits[0, 0],
        task_density=core.density[0, 0],
        gamma=res.gamma[0],
        alpha=res.alpha[0],
        uav_cpu_hz=res.cpu_hz[0],
        rate_up=res.rate_up[0],
        rate_relay=res.rate_relay[0],
        eps=2.5,
        user_cpu_hz=1.5e9,
        bs_cpu_hz=15e9,
        kappa_user=1e-29,
        kappa_uav=1e-29,
        user_tx_power_w=0.1,
        uav_tx_power_w=0.5,
    )
    per_user = costs.e_relay + costs.e_uav
    np.testing.assert_allclose(e, [per_user[[0, 2]].sum(), per_user[[1, 3]].sum()], rtol=1e-12)


@pytest.mark.parametrize("gap,expect", [(80.0, 1.0), (50.0, 1.0), (25.0, 2 - np.exp(-0.5)), (0.0, 2 - np.exp(-1.0))])
def test_separation_penalty_hand_computed(gap, expect):
    assert model.separation_penalty(gap, 50.0) == pytest.approx(expect)
    core = core_with([[200, 200], [300, 300]], [[100, 100, 150], [100, 100 + gap, 150]])
    res = core.step(decisions(core, np.ones((2, 2))))
    assert res.min_separation_m[0] == pytest.approx(gap)
    assert res.penalty_separation[0] == pytest.approx(expect)
    ratio = res.reward[0] / (
        -10 * res.energy_sum[0] * res.penalty_delay[0] * res.penalty_energy[0] * res.penalty_jitter[0]
    )
    assert ratio == pytest.approx(expect)


def test_products_over_uavs_and_three_uav_separation():
    core = core_with([[200, 200]], [[0, 0, 150], [0, 30, 150], [0, 500, 150]])
    res = core.step(decisions(core, np.ones((3, 1))))
    assert res.min_separation_m[0] == pytest.approx(30.0)
    p_e = model.energy_penalty(res.uav_energy_cumulative[0], 20000.0)
    p_j = model.jitter_penalty(res.speed_ok_probability[0], 0.1)
    assert res.penalty_energy[0] == pytest.approx(np.prod(p_e)) and res.penalty_jitter[0] == pytest.approx(np.prod(p_j))


@pytest.mark.parametrize("M", [2, 3])
def test_parallel_api_and_agents_for_several_uavs(M):
    par = parallel_env(num_users=4, num_uavs=M, num_slots=6)
    parallel_api_test(par, num_cycles=12)
    obs, _ = par.reset(seed=0)
    assert par.possible_agents[:M] == [f"uav_{m}" for m in range(M)]
    S = 4 * M + 2 * 4 + 1
    for m in range(M):  # the global state plus the UAV's one-hot index
        np.testing.assert_array_equal(obs[f"uav_{m}"][:S], par.state())
        np.testing.assert_array_equal(obs[f"uav_{m}"][S:], np.eye(M)[m])
    assert obs["user_0"].shape == (4 + 3 * M + 2,)
    e = MecEnv(num_users=4, num_uavs=M)
    assert e.observation_space.shape == (4 * M + 2 * 4,) and e.action_space.shape == (3 * M + M * 4 + 2 * 4,)


@pytest.mark.parametrize("M", [2, 3])
def test_flattening_equivalence_for_several_uavs(M):
    cfg = dict(num_users=4, num_uavs=M, num_slots=10)
    par, single = parallel_env(**cfg), MecEnv(**cfg)
    par.reset(seed=1)
    s_obs, _ = single.reset(seed=1)
    rng = np.random.default_rng(1)
    K = 4

    def flat_position(agent: str, j: int) -> int:
        """The flat joint action written out by hand: [3M trajectories | M x K CPU weights | K alpha | K gamma];
        uav_m acts (3 trajectory, its K weights), user_k acts (gamma, alpha)."""
        kind, i = agent.split("_")
        i = int(i)
        if kind == "uav":
            return 3 * i + j if j < 3 else 3 * M + i * K + (j - 3)
        return 3 * M + M * K + K + i if j == 0 else 3 * M + M * K + i

    for _ in range(10):
        actions = {a: rng.random(par.action_space(a).shape) for a in par.agents}
        flat = np.full(single.action_space.shape, np.nan)
        for a, v in actions.items():
            for j, x in enumerate(v):
                flat[flat_position(a, j)] = x
        assert not np.isnan(flat).any()  # every position written once
        _, rew, _, _, infos = par.step(actions)
        s_obs, s_rew, _, _, s_info = single.step(flat)
        assert rew["uav_0"] == s_rew
        for k, v in s_info["slot"].items():
            np.testing.assert_array_equal(infos["user_1"]["slot"][k], v)


def test_ma_redq_with_several_uavs_shares_one_uav_actor_and_stays_decentralised():
    import torch

    from marl_mec.algos.redq import REDQ
    from marl_mec.algos.registry import ma_actor_spec

    env = MecEnv(observation="agents", num_users=3, num_uavs=2)
    lay = env.agent_layout()
    cfg = load_config(None, ["ma_redq.hidden_sizes=16", "ma_redq.num_critics=2"]).run.ma_redq
    learner = REDQ(
        env.observation_space.shape[0],
        env.action_space.shape[0],
        cfg,
        seed=0,
        critic_obs_dim=lay["state_dim"],
        actor_spec=ma_actor_spec(lay, 16, 2, True),
    )
    uav = learner.actor.groups["uav"]
    assert uav.shared and not uav.with_index  # one actor; the index comes in the observation
    assert uav.net.trunk[0].weight.shape[1] == lay["groups"]["uav"]["obs_dim"] == 4 * 2 + 2 * 3 + 1 + 2
    x = torch.as_tensor(env.reset(seed=0)[0], dtype=torch.float32)[None]
    a0 = learner.act(x[None], deterministic=True)[0][0]
    g = lay["groups"]["uav"]
    y = x.clone()
    y[0, g["obs_offset"] + g["obs_dim"] : g["obs_offset"] + 2 * g["obs_dim"]] += 0.3  # UAV 1's own observation
    changed = set(np.flatnonzero((learner.act(y[None], deterministic=True)[0][0] != a0).numpy()).tolist())
    assert changed and changed <= set(env.parallel.core.action_index["uav"][1].tolist())


def test_shared_agent_policy_matches_supersuit_with_several_uavs():
    from marl_mec.algos.sb3 import SharedAgentPolicy, ippo_vec_env

    cfg = load_config(None, ["scenario.num_users=3", "scenario.num_uavs=2"])
    vec, concat = ippo_vec_env(cfg, copies=1)
    try:
        ss_obs, _ = concat.reset(seed=2)
        env = MecEnv(cfg.scenario, observation="agents")
        mine = SharedAgentPolicy(None, env.agent_layout()).agent_observations(env.reset(seed=2)[0][None])
        np.testing.assert_allclose(mine, ss_obs, atol=1e-6)
    finally:
        vec.close()


def test_a_uavs_profile_may_compare_the_hybrid(tmp_path):
    """The hybrid is a REDQ-family learner of any M: a uavs profile may list it, its settings go to its own section."""
    import yaml

    from marl_mec.studies.uavs import LABELS, uav_jobs

    profile = tmp_path / "mine.yaml"
    profile.write_text(
        yaml.safe_dump({"uavs": {"methods": ["redq", "hybrid"], "users": 6, "learner": ["utd_ratio=3"]}})
    )
    jobs = {Path(j.run_dir).name: j.overrides for j in uav_jobs(profile, 1, tmp_path)}
    assert {"run.algo=hybrid", "scenario.num_uavs=3", "hybrid.utd_ratio=3"} <= set(jobs["hybrid_M3_seed0"])
    assert "hybrid" in LABELS


def test_reproduce_uavs_smoke(tmp_path):
    import csv

    from marl_mec.cli import main

    out = tmp_path / "rep"
    assert main(["reproduce", "uavs", "--profile", "smoke", "--out", str(out), "--workers", "1"]) == 0
    rows = list(csv.DictReader(open(out / "uavs.csv")))
    assert {(r["method"], r["num_uavs"]) for r in rows} == {
        (m, str(u)) for m in ("ma-redq", "redq", "random", "reference") for u in (1, 2, 3)
    }
    assert all(float(r["energy_J_mean"]) > 0 for r in rows)
    energy = {(r["method"], r["num_uavs"]): float(r["energy_J_mean"]) for r in rows}
    assert all(energy["reference", u] < energy["random", u] for u in "123")
    assert (out / "uavs.png").stat().st_size > 5000 and (out / "uavs.pdf").stat().st_size > 1000


if __name__ == "__main__":  # records the fixture (see FIXTURE)
    np.savez_compressed(sys.argv[1], **{f"{c}/{k}": v for c, cfg in CASES.items() for k, v in record(**cfg).items()})
