"""The three environment views: API conformance, equivalence, schemes, bad input, rendering."""

import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from marl_mec.config import ScenarioConfig
from marl_mec.envs import MecEnv, MecVectorEnv, env, parallel_env
from marl_mec.envs.core import SLOT_KEYS, MecCore

SMALL = dict(num_users=4, num_slots=12)


def random_joint(par, rng):
    return {a: rng.random(par.action_space(a).shape) for a in par.agents}


def flatten(par, actions):
    return par.joint_action(actions)[0]


def test_parallel_api_test():
    from pettingzoo.test import parallel_api_test

    parallel_api_test(parallel_env(**SMALL), num_cycles=30)


def test_parallel_seed_test():
    from pettingzoo.test import parallel_seed_test

    parallel_seed_test(lambda: parallel_env(**SMALL))


@pytest.mark.filterwarnings("ignore:Agents have different:UserWarning", "ignore:Observations are different:UserWarning")
def test_aec_api_and_state():
    from pettingzoo.test import api_test

    api_test(env(**SMALL), num_cycles=20)
    par = parallel_env(**SMALL)
    par.reset(seed=3)
    s = par.state()
    assert par.state_space.contains(s) and s.shape == par.state_space.shape
    assert s[-1] == 0.0
    par.step(random_joint(par, np.random.default_rng(0)))
    assert par.state()[-1] == pytest.approx(1 / 12)


@pytest.mark.parametrize(
    "kwargs",
    [SMALL, SMALL | {"num_uavs": 2, "num_users": 6}, SMALL | {"observation": "agents"}],
    ids=["M1", "M2", "agents"],
)
def test_gymnasium_and_sb3_check_env(kwargs):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the checkers are silent: float32 spaces, a symmetric action box
        check_env(MecEnv(**kwargs), skip_render_check=True)
        sb3_check_env(MecEnv(**kwargs))
    e = gym.make("marl_mec/UavMec-v0", num_users=9)
    assert e.observation_space.shape == (2 * 9 + 4,) and e.action_space.shape == (3 * 9 + 3,)


def test_spaces_and_agents():
    par = parallel_env()
    assert par.possible_agents[0] == "uav_0" and par.possible_agents[-1] == "user_14" and len(par.possible_agents) == 16
    assert par.action_space("uav_0").shape == (18,) and par.action_space("user_3").shape == (2,)
    assert par.observation_space("uav_0").shape == (35,) and par.observation_space("user_0").shape == (9,)
    assert par.observation_space("user_0") is par.observation_space("user_1")  # built once
    single = MecEnv()
    assert single.observation_space.shape == (34,) and single.action_space.shape == (48,)


def test_factory_takes_yaml_path_and_overrides():
    path = Path(__file__).resolve().parents[1] / "configs" / "paper.yaml"
    par = parallel_env(config=str(path), num_users=9)
    assert par.scenario.num_users == 9 and len(par.possible_agents) == 10


def run_episode_parallel(seed, steps, cfg=SMALL):
    par = parallel_env(**cfg)
    obs, _ = par.reset(seed=seed)
    rng = np.random.default_rng(seed + 100)
    out = []
    for _ in range(steps):
        actions = random_joint(par, rng)
        obs, rew, term, trunc, infos = par.step(actions)
        out.append((obs, rew, infos))
        if not par.agents:
            break
    return out


def assert_tree_equal(a, b):
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            assert_tree_equal(a[k], b[k])
    else:
        np.testing.assert_array_equal(a, b)


def test_fifty_step_determinism():
    cfg = dict(num_users=5, num_slots=50)
    a, b = run_episode_parallel(7, 50, cfg), run_episode_parallel(7, 50, cfg)
    assert len(a) == 50
    for (o1, r1, i1), (o2, r2, i2) in zip(a, b):
        assert_tree_equal(o1, o2)
        assert r1 == r2
        assert_tree_equal(i1, i2)
    c = run_episode_parallel(8, 50, cfg)
    assert any(x[1]["uav_0"] != y[1]["uav_0"] for x, y in zip(a, c))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_flattening_equivalence(seed):
    cfg = dict(num_users=6, num_slots=50)
    par, single = parallel_env(**cfg), MecEnv(**cfg)
    par.reset(seed=seed)
    s_obs, _ = single.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(50):
        assert np.array_equal(par.state()[:-1], s_obs)
        actions = random_joint(par, rng)
        flat = flatten(par, actions)
        _, rew, _, trunc, infos = par.step(actions)
        s_obs, s_rew, s_term, s_trunc, s_info = single.step(flat)
        assert rew["uav_0"] == s_rew and rew["user_3"] == s_rew and not s_term
        assert trunc["uav_0"] == s_trunc
        assert_tree_equal(infos["user_2"]["slot"], s_info["slot"])
    assert s_trunc and "episode_totals" in s_info and "episode" not in s_info


def test_slot_info_contract():
    par = parallel_env()
    par.reset(seed=0)
    _, _, _, _, infos = par.step(random_joint(par, np.random.default_rng(0)))
    slot = infos["uav_0"]["slot"]
    K, M = 15, 1
    shapes = {
        "n": (),
        "uav_planned": (M, 3),
        "uav_actual": (M, 3),
        "uav_next_planned": (M, 3),
        "user_positions": (K, 3),
        "task_bits": (K,),
        "task_density": (K,),
        "gamma": (K,),
        "alpha": (K,),
        "cpu_hz": (K,),
        "association": (K,),
        "rate_up": (K,),
        "rate_relay": (K,),
        "delay": (K,),
        "compression_energy": (K,),
        "offload_energy": (K,),
        "user_energy": (K,),
        "flight_energy": (M,),
        "uav_energy": (M,),
        "uav_energy_cumulative": (M,),
        "speed_ok_probability": (M,),
        "speed_violation": (M,),
        "penalty_delay": (),
        "penalty_energy": (),
        "penalty_jitter": (),
        "penalty_separation": (),
        "min_separation_m": (),
        "energy_sum": (),
    }
    assert set(slot) == set(shapes) == set(SLOT_KEYS)
    for k, shape in shapes.items():
        assert np.shape(slot[k]) == shape, k
    assert slot["association"].dtype.kind == "i" and slot["speed_violation"].dtype == bool
    assert slot["energy_sum"] == pytest.approx(slot["user_energy"].sum())
    assert slot["user_energy"] == pytest.approx(slot["compression_energy"] + slot["offload_energy"])
    assert slot["cpu_hz"].sum() == pytest.approx(30e9)
    assert np.all((slot["gamma"] >= 0.5) & (slot["gamma"] <= 1))


def test_episode_info_at_truncation():
    e = MecEnv(**SMALL)
    e.reset(seed=0)
    energies, viol = [], 0
    for t in range(12):
        _, _, _, trunc, info = e.step(e.action_space.sample())
        energies.append(info["slot"]["energy_sum"])
        viol += int((info["slot"]["delay"] > 1.5).sum())
        assert trunc == (t == 11)
    ep = info["episode_totals"]
    assert ep["energy_J"] == pytest.approx(sum(energies))
    assert ep["deadline_violation_rate"] == pytest.approx(viol / (12 * 4))
    assert {"outage_rate", "battery_violation", "mean_speed_ok_probability", "return", "length"} <= ep.keys()
    with pytest.raises(RuntimeError, match="reset"):
        e.step(e.action_space.sample())


def test_slot_order_and_trajectory():
    e = MecEnv(**SMALL)
    e.reset(seed=0)
    a = np.zeros(e.action_space.shape)  # actions in [-1, 1]: decisions 0.5
    a[:3] = [1.0, 1.0, 0.0]  # full speed towards +x +y: clipped onto the ball of radius 30 m
    _, _, _, _, info = e.step(a)
    s = info["slot"]
    np.testing.assert_allclose(s["uav_planned"][0], [0, 0, 150])
    np.testing.assert_allclose(s["uav_next_planned"][0], [30 / np.sqrt(2), 30 / np.sqrt(2), 150])
    assert np.linalg.norm(s["uav_actual"][0] - s["uav_planned"][0]) > 0  # jitter applied
    back = np.full(e.action_space.shape, -1.0)
    back[2] = 0.0
    _, _, _, _, info2 = e.step(back)  # towards -x -y: 30 m along the diagonal brings it home exactly
    np.testing.assert_allclose(info2["slot"]["uav_next_planned"][0], [0, 0, 150], atol=1e-9)
    _, _, _, _, info3 = e.step(back)  # further out is clipped by the box: the commanded displacement is zero
    np.testing.assert_allclose(info3["slot"]["uav_next_planned"][0], [0, 0, 150])
    # flight energy uses the commanded (clipped) displacement: hovering
    assert info3["slot"]["flight_energy"][0] == pytest.approx(1.5 * (79.86 + 88.63))


def test_vector_env_equals_single_envs_through_autoreset():
    cfg = dict(num_users=3, num_slots=5)
    B = 4
    vec = MecVectorEnv(B, **cfg)
    singles = [MecEnv(**cfg) for _ in range(B)]
    obs, _ = vec.reset(seed=10)
    s_obs = [s.reset(seed=10 + i)[0] for i, s in enumerate(singles)]
    np.testing.assert_array_equal(obs, np.stack(s_obs))
    rng = np.random.default_rng(0)
    autoresets = 0
    for t in range(13):
        actions = rng.random((B, 12))
        obs, rew, term, trunc, infos = vec.step(actions)
        if t in (5, 11):  # next-step autoreset: actions ignored, reset observations
            autoresets += 1
            s_obs = [s.reset()[0] for s in singles]
            np.testing.assert_array_equal(obs, np.stack(s_obs))
            assert not trunc.any() and not rew.any()
            continue
        for i, s in enumerate(singles):
            o, r, _, tr, info = s.step(actions[i])
            np.testing.assert_array_equal(obs[i], o)
            assert rew[i] == r and trunc[i] == tr
            for k in SLOT_KEYS:
                np.testing.assert_array_equal(infos["slot"][k][i], info["slot"][k])
            if tr:
                assert infos["_episode_totals"][i] and infos["episode_totals"]["energy_J"][i] == pytest.approx(
                    info["episode_totals"]["energy_J"]
                )
    assert autoresets == 2
    ve = gym.make_vec("marl_mec/UavMec-v0", num_envs=3, vectorization_mode="vector_entry_point", num_users=3)
    assert ve.observation_space.shape == (3, 10)


@pytest.mark.parametrize(
    "bad,match",
    [
        ({"uav_0": np.full(7, np.nan)}, "uav_0: action has NaN"),
        ({"uav_0": np.zeros(3)}, r"uav_0: action has shape \(3,\), expected \(7,\)"),
        ({"user_2": "abc"}, "user_2: action 'abc' is not numeric"),
    ],
)
def test_bad_parallel_actions_rejected_and_state_unchanged(bad, match):
    par = parallel_env(**SMALL)
    par.reset(seed=0)
    rng = np.random.default_rng(0)
    par.step(random_joint(par, rng))
    before = (par.state().copy(), par.core.n, par.core.energy_cum.copy())
    actions = random_joint(par, rng)
    actions.update(bad)
    with pytest.raises(ValueError, match=match):
        par.step(actions)
    assert np.array_equal(par.state(), before[0]) and par.core.n == before[1]
    assert np.array_equal(par.core.energy_cum, before[2])


def test_parallel_clipping_is_counted():
    par = parallel_env(**SMALL)
    par.reset(seed=0)
    actions = {a: np.full(par.action_space(a).shape, 0.5) for a in par.agents}
    actions["user_0"] = np.array([1.5, -1.5])  # (gamma, alpha) outside [-1, 1]: onto decisions 1 and 0
    actions["user_1"] = np.array([1e308, -1e308])  # finite, out of the box
    actions["uav_0"][0] = 2.0
    _, _, _, _, infos = par.step(actions)
    assert infos["uav_0"]["clipped_actions"] == 5
    assert infos["uav_0"]["slot"]["gamma"][0] == 1.0 and infos["uav_0"]["slot"]["alpha"][0] == 0.0


def test_missing_and_unknown_agents_rejected():
    par = parallel_env(**SMALL)
    par.reset(seed=0)
    actions = random_joint(par, np.random.default_rng(0))
    del actions["user_1"]
    with pytest.raises(ValueError, match=r"missing actions for agents \['user_1'\]"):
        par.step(actions)
    actions["user_1"] = np.zeros(2)
    actions["user_9"] = np.zeros(2)
    with pytest.raises(ValueError, match=r"unknown agents \['user_9'\]"):
        par.step(actions)


def test_single_env_bad_actions_and_clipping():
    e = MecEnv(**SMALL)
    e.reset(seed=0)
    with pytest.raises(ValueError, match="agent: action has NaN or inf at index"):
        e.step(np.array([np.inf] + [0.5] * 14))
    with pytest.raises(ValueError, match=r"shape \(3,\), expected \(15,\)"):
        e.step(np.zeros(3))
    a = np.full(15, 0.5)
    a[0], a[5], a[6] = 1.7, -1.2, -0.2  # -0.2 is inside the [-1, 1] box
    _, _, _, _, info = e.step(a)
    assert info["clipped_actions"] == 2
    b = MecEnv(**SMALL)
    b.reset(seed=0)
    _, _, _, _, info_b = b.step(np.clip(a, -1, 1))
    assert_tree_equal(info["slot"], info_b["slot"])


def test_vector_env_bad_actions():
    v = MecVectorEnv(3, **SMALL)
    v.reset(seed=0)
    a = np.full((3, 15), 0.5)
    a[1, 2] = np.nan
    with pytest.raises(ValueError, match=r"sub-envs \[1\]"):
        v.step(a)
    with pytest.raises(ValueError, match="shape"):
        v.step(np.zeros((2, 15)))


# ------------------------------------------------------------------------------------------------ schemes
def scheme_env(scheme, **kw):
    return MecEnv(num_users=4, num_slots=30, scheme=scheme, **kw)


def roll(e, seed=0, policy=None):
    e.reset(seed=seed)
    rng = np.random.default_rng(seed)
    infos = []
    for _ in range(e.scenario.num_slots):
        a = rng.random(e.action_space.shape) if policy is None else policy(rng)
        infos.append(e.step(a)[4])
    return infos


def test_scheme_untreated_ignores_jitter_in_penalty():
    for info in roll(scheme_env("untreated", jitter_std_m=5.0)):
        assert info["slot"]["penalty_jitter"] == 1.0
    robust = roll(scheme_env("robust", jitter_std_m=5.0))
    assert any(i["slot"]["penalty_jitter"] > 1.0 for i in robust)


def test_scheme_conventional_has_no_jitter():
    for info in roll(scheme_env("conventional")):
        np.testing.assert_array_equal(info["slot"]["uav_actual"], info["slot"]["uav_planned"])
        assert not info["slot"]["speed_violation"].any()


def test_scheme_no_compression():
    for info in roll(scheme_env("no_compression")):
        assert np.all(info["slot"]["gamma"] == 1.0) and np.all(info["slot"]["compression_energy"] == 0.0)


def test_scheme_random_move_ignores_the_trajectory_action():
    def zeros(rng):
        a = rng.random(15)
        a[:3] = 0.0
        return a

    def ones(rng):
        a = rng.random(15)
        a[:3] = 1.0
        return a

    a, b = roll(scheme_env("random_move"), policy=zeros), roll(scheme_env("random_move"), policy=ones)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x["slot"]["uav_next_planned"], y["slot"]["uav_next_planned"])
    moved = [np.linalg.norm(x["slot"]["uav_next_planned"] - x["slot"]["uav_planned"]) for x in a]
    assert np.std(moved) > 0


def test_scheme_projection_meets_the_chance_constraint():
    for std in (2.0, 5.0):
        e = scheme_env("projection", jitter_std_m=std)
        for info in roll(e, policy=lambda rng: np.concatenate([rng.integers(0, 2, 3).astype(float), rng.random(12)])):
            assert info["slot"]["speed_ok_probability"][0] >= 0.9 - 1e-12
            assert info["slot"]["penalty_jitter"] == 1.0


def test_outage_frequency_matches_analytic():
    # A fixed planned displacement of 28 m along x (well inside the box for 20k slots: reset every 10 slots).
    cfg = ScenarioConfig(num_users=2, num_slots=10, region_x_m=(0.0, 500.0), uav_start_m=((0.0, 250.0, 150.0),))
    core = MecCore(cfg, batch_size=2000)
    rngs = [np.random.default_rng(i) for i in range(2000)]
    core.reset(rngs)
    a = np.full((2000, core.action_dim), 0.5)
    a[:, 0] = 0.5 + 28.0 / 60.0
    viol, p_ok = [], []
    for _ in range(10):
        res = core.step(core.split_flat_actions(a))
        viol.append(res.speed_violation[:, 0])
        p_ok.append(res.speed_ok_probability[:, 0])
    viol, p_ok = np.concatenate(viol), np.concatenate(p_ok)
    assert viol.size == 20000
    np.testing.assert_allclose(p_ok, p_ok[0])
    assert abs(viol.mean() - (1 - p_ok.mean())) < 0.01


def test_schemes_share_random_numbers():
    a = roll(scheme_env("robust"))
    b = roll(scheme_env("untreated"))
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x["slot"]["uav_actual"], y["slot"]["uav_actual"])


def test_randomize_layout_observes_positions():
    e = MecEnv(num_users=3, num_slots=5, randomize_layout=True)
    o1, _ = e.reset(seed=0)
    o2, _ = e.reset(seed=1)
    assert o1.shape == (3 * 2 + 4 + 6,)
    assert not np.array_equal(o1[-6:], o2[-6:])
    fixed = MecEnv(num_users=3, num_slots=5)
    _, _, _, _, i1 = (fixed.reset(seed=0), fixed.step(np.full(12, 0.5)))[1]
    _, _, _, _, i2 = (fixed.reset(seed=1), fixed.step(np.full(12, 0.5)))[1]
    np.testing.assert_array_equal(i1["slot"]["user_positions"], i2["slot"]["user_positions"])


def test_sampled_fading_runs_and_differs():
    a = roll(MecEnv(num_users=4, num_slots=30, fading="sampled"))
    b = roll(MecEnv(num_users=4, num_slots=30))
    ra = np.array([i["slot"]["rate_up"] for i in a])
    rb = np.array([i["slot"]["rate_up"] for i in b])
    assert np.all(np.isfinite(ra)) and not np.allclose(ra, rb)
    assert 0.5 < ra.mean() / rb.mean() < 2.0


def test_render_rgb_array(tmp_path):
    par = parallel_env(render_mode="rgb_array", **SMALL)
    par.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(12):
        par.step(random_joint(par, rng))
    frame = par.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3 and frame.shape[0] > 100
    assert frame.std() > 5  # something is drawn
    import matplotlib.pyplot as plt

    plt.imsave(tmp_path / "frame.png", frame)
    assert (tmp_path / "frame.png").stat().st_size > 1000
    par.close()


def test_pettingzoo_registry():
    import pettingzoo

    if not hasattr(pettingzoo, "make"):
        pytest.skip("this PettingZoo has no registry")
    par = pettingzoo.make("parallel", "marl_mec/UavMec-v0", num_users=3)
    assert par.possible_agents == ["uav_0", "user_0", "user_1", "user_2"]
    aec = pettingzoo.make("aec", "marl_mec/UavMec-v0", num_users=3)
    aec.reset(seed=0)
    assert aec.agent_selection == "uav_0"


def test_bench_env_cli_json(capsys, tmp_path):
    import json

    from marl_mec.cli import main

    saved = tmp_path / "env.json"
    assert (
        main(
            [
                "bench",
                "env",
                "--num-users",
                "3",
                "--batch",
                "8",
                "--repeats",
                "1",
                "--steps",
                "60",
                "--json",
                "--out",
                str(saved),
            ]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert json.loads(saved.read_text())["machine"]["cores"] >= 1
    assert {"single_steps_per_s", "parallel_steps_per_s", "vector_env_steps_per_s"} <= out.keys()
    assert all(out[k] > 0 for k in ("single_steps_per_s", "parallel_steps_per_s", "vector_env_steps_per_s"))
    with pytest.raises(SystemExit) as exc:
        main(["bench", "env", "--batch", "0"])
    assert exc.value.code == 2
