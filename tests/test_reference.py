"""The optimisation reference: its CPU allocation and its per-slot optimum against brute-force searches of the
same model, its actions as the env applies them, and its place in the run pipeline."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

from marl_mec import model
from marl_mec.algos.reference import INFEASIBLE_J, ReferencePolicy, allocate
from marl_mec.config import ConfigError, ReferenceConfig, ScenarioConfig, load_config
from marl_mec.envs import MecEnv

# Two users, a small UAV CPU and large tasks: the deadline binds, so the CPU split and alpha matter.
TIGHT = dict(
    num_users=2,
    uav_cpu_hz=2.0e9,
    bs_cpu_hz=2.0e9,
    deadline_s=0.8,
    task_bits_range=(2.0e6, 2.5e6),
    jitter_std_m=0.0,
    scheme="conventional",
)


def test_allocation_is_the_exact_optimum_of_a_brute_force_enumeration():
    rng = np.random.default_rng(3)
    for _ in range(20):
        K, S = 3, 7
        # non-increasing values per user, as more CPU never slows a task
        value = np.sort(rng.random((K, S + 1)) * 10, axis=1)[:, ::-1]
        units = allocate(value, S)
        assert units.sum() <= S
        got = value[np.arange(K), units].sum()
        best = min(
            sum(value[k, s[k]] for k in range(K)) for s in itertools.product(range(S + 1), repeat=K) if sum(s) <= S
        )
        assert got == pytest.approx(best, abs=1e-12)


def one_uav_rates(policy: ReferencePolicy, position):
    """(uplink rates (K,), UAV-BS rate (1,)) of one UAV at ``position`` (3,)."""
    up, relay = policy.rates(np.reshape(position, (1, 1, 3)))
    return up[0, :, 0], relay[0]


def brute_force(policy: ReferencePolicy, position, bits, density, n=81):
    """The best deadline-feasible total user energy over independent grids of gamma_k, alpha_k and the CPU share,
    evaluated by the model's own task_costs (not the reference's search)."""
    c = policy.scenario
    up, relay = one_uav_rates(policy, position)
    gam = np.linspace(c.gamma_min, 1.0, n)
    alp = np.linspace(0.0, 1.0, n)
    share = np.linspace(0.0, 1.0, n)  # user 0's share; user 1 gets the rest
    G, A, F = np.meshgrid(gam, alp, share, indexing="ij")
    per_user = []
    for k, f in ((0, F), (1, 1.0 - F)):
        costs = model.task_costs(
            task_bits=bits[k],
            task_density=density[k],
            gamma=G,
            alpha=A,
            uav_cpu_hz=f * c.uav_cpu_hz,
            rate_up=up[k],
            rate_relay=relay[0],
            eps=c.compression_eps,
            user_cpu_hz=c.user_cpu_hz,
            bs_cpu_hz=c.bs_cpu_hz,
            kappa_user=c.kappa_user,
            kappa_uav=c.kappa_uav,
            user_tx_power_w=c.user_tx_power_w,
            uav_tx_power_w=c.uav_tx_power_w,
        )
        e = np.where(costs.delay <= c.deadline_s, costs.user_energy, np.inf)
        per_user.append(e.min(axis=(0, 1)))  # best (gamma, alpha) of user k for each share: (n,)
    total = per_user[0] + per_user[1]
    return float(total.min())


@pytest.mark.parametrize(
    ("where", "deadline"), [((250.0, 250.0, 150.0), 0.8), ((500.0, 0.0, 200.0), 0.8), ((250.0, 250.0, 150.0), 0.79)]
)
def test_per_slot_optimum_matches_a_brute_force_grid(where, deadline):
    sc = ScenarioConfig(**(TIGHT | {"deadline_s": deadline}))
    policy = ReferencePolicy(sc)
    position = np.array(where)
    bits, density = np.array([2.3e6, 2.45e6]), np.array([950.0, 800.0])
    plan = policy.plan_slot(position, bits, density)
    best = brute_force(policy, position, bits, density)
    assert np.isfinite(best), "the case must be feasible for the comparison to mean something"
    assert (plan["delay"] <= sc.deadline_s + 1e-9).all()
    assert plan["units"].sum() <= policy.cfg.cpu_units
    got = float(plan["energy"].sum())
    # Never worse than the brute-force grid beyond its resolution, and never better than the true optimum allows.
    assert got <= best * (1 + 2e-3)
    assert got >= best * (1 - 2e-2)
    # The deadline binds here: the cheapest gamma with no deadline would miss it (else the CPU split is idle).
    free = policy.costs(
        bits[:, None],
        density[:, None],
        one_uav_rates(policy, position)[0][:, None],
        one_uav_rates(policy, position)[1][:, None],
        np.full((1, 1), sc.uav_cpu_hz / 2),
    )[0]
    cheapest = free.user_energy.argmin(-1)
    assert (free.delay[np.arange(2), cheapest] > sc.deadline_s).any()


def grid_plan_slot(policy, position, bits, density, rates=None):
    """The per-slot optimum by evaluating every (user, CPU units, gamma) on the grids: the reference's first
    implementation, kept as the oracle of its closed-form one (one UAV at ``position``, or given ``rates``: its
    users' uplinks (n,) and its relay rate)."""
    S, F_max, K = policy.cfg.cpu_units, policy.scenario.uav_cpu_hz, bits.shape[0]
    up, relay = one_uav_rates(policy, position) if rates is None else rates
    cpu = (policy.units * (F_max / S))[None, :, None]
    costs, _ = policy.costs(bits[:, None, None], density[:, None, None], up[:, None, None], relay[:, None, None], cpu)
    score = policy.score(costs)
    best_g = score.argmin(-1)
    value = np.take_along_axis(score, best_g[..., None], -1)[..., 0]
    units = allocate(value, S)
    k = np.arange(K)
    return units, best_g[k, units], value


@pytest.mark.parametrize(
    "overrides",
    [
        {},
        {"deadline_s": 0.4},  # most users late with few units: the infeasible ranking decides
        {"scheme": "no_compression"},
        TIGHT,
        {"num_users": 6, "uav_cpu_hz": 1.0e9, "deadline_s": 0.6, "task_bits_range": (2.0e6, 2.25e6)},
    ],
)
def test_the_closed_form_slot_solver_equals_the_grid_of_every_choice(overrides):
    """The minimal CPU share per (user, gamma) in closed form gives the grid's decisions exactly: the same units, the
    same gamma, the same scores, on random slots of scenarios where the deadline binds and where it does not."""
    sc = ScenarioConfig(**overrides)
    policy = ReferencePolicy(sc, ReferenceConfig(gamma_points=61, cpu_units=40))
    core, rng = policy.core, np.random.default_rng(3)
    late = 0
    for _ in range(12):
        position = core.box_lo + rng.random(3) * core.box_span
        bits = core.bits_lo + rng.random(policy.K) * (core.bits_hi - core.bits_lo)
        density = core.dens_lo + rng.random(policy.K) * (core.dens_hi - core.dens_lo)
        plan = policy.plan_slot(position, bits, density)
        units, g, value = grid_plan_slot(policy, position, bits, density)
        np.testing.assert_array_equal(plan["units"], units)
        np.testing.assert_array_equal(plan["gamma"], policy.gammas[g])
        np.testing.assert_array_equal(plan["score"], value[np.arange(policy.K), units])
        up, relay = one_uav_rates(policy, position)
        np.testing.assert_array_equal(
            policy.slot_values(bits, density, up, np.broadcast_to(relay, up.shape))[0], value
        )  # every V_k(s)
        late += int((value >= INFEASIBLE_J).sum())
    if overrides.get("deadline_s") == 0.4:
        assert late > 0, "the tight case must reach the infeasible ranking"


def test_a_finer_grid_does_not_beat_the_reference_by_more_than_its_resolution():
    sc = ScenarioConfig(**TIGHT)
    coarse = ReferencePolicy(sc).plan_slot(
        np.array([250.0, 250.0, 150.0]), np.array([2.3e6, 2.45e6]), np.array([950.0, 800.0])
    )
    fine = ReferencePolicy(sc, ReferenceConfig(gamma_points=2001, cpu_units=600)).plan_slot(
        np.array([250.0, 250.0, 150.0]), np.array([2.3e6, 2.45e6]), np.array([950.0, 800.0])
    )
    assert fine["energy"].sum() <= coarse["energy"].sum() + 1e-12
    assert coarse["energy"].sum() <= fine["energy"].sum() * (1 + 2e-3)


@pytest.mark.parametrize("uavs", [1, 2, 3])
def test_the_env_applies_what_the_reference_planned(uavs):
    """Its action, stepped through the env (no jitter), gives the energy, delays and association it predicted, for
    one UAV and for several (each serving the users of their best uplink, on its own CPU)."""
    sc = ScenarioConfig(num_users=4 * uavs, num_uavs=uavs, jitter_std_m=0.0, scheme="conventional")
    env = MecEnv(sc)
    policy = ReferencePolicy(sc)
    obs, _ = env.reset(seed=5)
    served = set()
    for _ in range(6):
        position, bits, density = policy.decode(obs)
        plan = policy.plan_slot(position, bits, density)
        move = policy.plan_move(position)
        obs, _, _, _, info = env.step(policy.act(obs))
        slot = info["slot"]
        assert np.allclose(slot["uav_planned"], position)
        np.testing.assert_array_equal(slot["association"], plan["uav"])
        served |= set(plan["uav"].tolist())
        # the plan decodes the float32 observation; the env steps the exact tasks: float32's relative precision
        assert np.allclose(slot["user_energy"], plan["energy"], rtol=1e-6)
        assert np.allclose(slot["delay"], plan["delay"], rtol=1e-6)
        assert np.allclose(slot["gamma"], plan["gamma"]) and np.allclose(slot["alpha"], plan["alpha"])
        assert np.allclose(slot["uav_next_planned"] - position, move, atol=1e-4)  # m: position from float32
        assert (np.linalg.norm(move, axis=-1) <= policy.radius * (1 + 1e-9)).all()
    assert served == set(range(uavs)), "every UAV must serve someone for the split to be tested"


def test_infeasible_users_take_their_fastest_choice():
    sc = ScenarioConfig(
        num_users=1,
        uav_cpu_hz=1e6,
        task_bits_range=(2.4e6, 2.5e6),
        deadline_s=0.01,
        jitter_std_m=0.0,
        scheme="conventional",
    )
    policy = ReferencePolicy(sc)
    plan = policy.plan_slot(np.array([250.0, 250.0, 150.0]), np.array([2.45e6]), np.array([900.0]))
    assert plan["score"][0] > INFEASIBLE_J and plan["delay"][0] > sc.deadline_s
    up, relay = one_uav_rates(policy, np.array([250.0, 250.0, 150.0]))
    costs, _ = policy.costs(
        np.array([[2.45e6]]), np.array([[900.0]]), up[:, None], relay[:, None], np.full((1, 1), sc.uav_cpu_hz)
    )
    assert plan["delay"][0] == pytest.approx(costs.delay.min())


def test_the_robust_radius_bounds_every_move_and_no_compression_fixes_gamma():
    sc = ScenarioConfig(num_users=3, jitter_std_m=4.0)
    policy = ReferencePolicy(sc)
    assert policy.radius == pytest.approx(model.max_safe_displacement(sc.max_step_m, 4.0, sc.rho_trj))
    assert policy.radius < sc.max_step_m
    assert (np.linalg.norm(policy.moves, axis=-1) <= policy.radius * (1 + 1e-12)).all()
    assert ReferencePolicy(ScenarioConfig(num_users=3, scheme="no_compression")).gammas.tolist() == [1.0]


def test_several_uavs_solve_one_slot_per_uav_over_the_users_each_serves():
    """With M UAVs every user is served by the UAV of its best uplink at the planned positions (the env's rule), and
    each UAV's users get the one-UAV optimum on its own CPU and relay link: the grid oracle, run per UAV on the rates
    computed from the core's channel, gives the same units, gammas and scores."""
    sc = ScenarioConfig(num_users=9, num_uavs=3, uav_cpu_hz=2.0e9, deadline_s=0.6)
    policy = ReferencePolicy(sc, ReferenceConfig(gamma_points=61, cpu_units=30))
    core, rng = policy.core, np.random.default_rng(4)
    shared = 0
    for _ in range(10):
        positions = core.box_lo + rng.random((3, 3)) * core.box_span
        bits = core.bits_lo + rng.random(9) * (core.bits_hi - core.bits_lo)
        density = core.dens_lo + rng.random(9) * (core.dens_hi - core.dens_lo)
        plan = policy.plan_slot(positions, bits, density)
        dist, _, gain = core.channel(positions[None], core.nodes[:1])
        rates = core.link_rates(gain, dist)[0]  # (K + 1, M): the users, then the BS
        uav = rates[:9].argmax(-1)
        np.testing.assert_array_equal(plan["uav"], uav)
        for m in range(3):
            mine = np.flatnonzero(uav == m)
            if mine.size == 0:
                continue
            shared += mine.size > 1
            units, g, value = grid_plan_slot(
                policy, None, bits[mine], density[mine], rates=(rates[mine, m], rates[9, m : m + 1])
            )
            np.testing.assert_array_equal(plan["units"][mine], units)  # of UAV m's own cpu_units
            np.testing.assert_array_equal(plan["gamma"][mine], policy.gammas[g])
            np.testing.assert_array_equal(plan["score"][mine], value[np.arange(mine.size), units])
            assert plan["cpu_hz"][mine].sum() == pytest.approx(sc.uav_cpu_hz)
    assert shared > 5, "the case must make UAVs split their CPU over several users"


def test_several_uavs_keep_their_separation_by_the_jitter_where_a_move_can():
    """One user, two UAVs at the lowest altitude 56 m apart on either side of it: the first would fly over the
    user (the cheapest uplink), 28 m from the other. The greedy flight keeps their planned distance at
    ``safe_separation`` or more; without it (the negative control) they close in below the minimum separation."""
    user = ReferencePolicy(ScenarioConfig(num_users=1)).core.users[0, 0]
    low = ScenarioConfig().altitude_m[0]
    start = ((user[0] - 28.0, user[1], low), (user[0] + 28.0, user[1], low))
    sc = ScenarioConfig(num_users=1, num_uavs=2, uav_start_m=start)
    policy = ReferencePolicy(sc)
    assert (
        policy.separation == pytest.approx(model.safe_separation(sc.min_separation_m, sc.jitter_std_m, sc.rho_trj))
        and policy.separation > sc.min_separation_m
    )

    def closest(policy):
        positions, closest = np.array(start), np.inf
        for _ in range(10):
            positions = positions + policy.plan_move(positions)
            closest = min(closest, float(np.linalg.norm(positions[0] - positions[1])))
        return closest

    assert closest(policy) >= policy.separation - 1e-9
    policy.separation = 0.0
    assert closest(policy) < sc.min_separation_m


def test_reference_refuses_what_it_cannot_plan():
    with pytest.raises(ConfigError, match="randomize_layout"):
        ReferencePolicy(ScenarioConfig(num_users=4, randomize_layout=True))


def test_reference_run_directory_evaluates_again_identically(tmp_path, capsys):
    from marl_mec.cli import main

    run = tmp_path / "ref"
    args = [
        "train",
        "--algo",
        "reference",
        "--set",
        "scenario.num_users=4",
        "--set",
        "scenario.num_slots=8",
        "--set",
        "run.eval_episodes=3",
        "--run-dir",
        str(run),
        "--no-progress",
    ]
    assert main(args) == 0
    out = capsys.readouterr().out
    summary = json.loads((run / "summary.json").read_text())
    assert summary["algo"] == "reference" and summary["steps"] == 0
    assert "uniform random" in out and (run / "eval.csv").is_file()
    baselines = json.loads((run / "baselines.json").read_text())
    # Strong: well below uniform random on the same seeds.
    assert baselines["reference"]["energy_J_mean"] < 0.8 * baselines["uniform random"]["energy_J_mean"]
    assert main(["evaluate", str(run)]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["energy_J_mean"] == pytest.approx(summary["energy_J_mean"], rel=1e-12)
    cfg = load_config(None, ["scenario.num_users=4"])
    assert cfg.run.reference == ReferenceConfig()
