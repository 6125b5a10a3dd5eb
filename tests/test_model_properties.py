"""Property tests (hypothesis) of the cost model."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from marl_mec import model
from marl_mec.config import ScenarioConfig
from marl_mec.envs.core import MecCore

unit = st.floats(0.0, 1.0, allow_nan=False)


@settings(deadline=None)  # no timing in tests: a loaded CI machine must not fail a correct property
@given(st.floats(0.05, 1.0), st.floats(0.05, 1.0), st.floats(0.1, 5.0))
def test_J_decreasing_and_zero_at_one(g1, g2, eps):
    assert model.compression_density(1.0, eps) == 0.0
    if g1 < g2 - 1e-9:
        assert model.compression_density(g1, eps) > model.compression_density(g2, eps)


@settings(deadline=None)
@given(st.floats(0.0, 800.0), st.floats(1.0, 300.0), st.floats(0.5, 1.0), st.floats(100.0, 200.0))
def test_user_energy_increases_with_distance(x, dx, gamma, h):
    c = ScenarioConfig()

    def energy(horizontal):
        d = np.hypot(horizontal, h)
        v = model.logistic_fading(h / d, c.fading_b1, c.fading_b2, c.fading_c1, c.fading_c2)
        r = model.link_rate(c.user_bandwidth_hz, c.user_tx_power_w, v, d, c.channel_gain_ref, c.noise_psd_w_per_hz, 2.0)
        j = model.compression_density(gamma, c.compression_eps)
        _, e_lr = model.local_compression(2e6, j, c.user_cpu_hz, c.kappa_user)
        _, e_off = model.offload(gamma, 2e6, r, c.user_tx_power_w)
        return model.user_energy(e_lr, e_off)

    assert energy(x + dx) > energy(x)


@settings(max_examples=60, deadline=None)
@given(st.floats(0.0, 40.0), st.floats(0.0, 40.0), st.floats(0.1, 6.0))
def test_p_ok_in_unit_interval_and_decreasing(r1, r2, std):
    p1, p2 = model.speed_ok_probability(np.array([r1, r2]), 30.0, std)
    assert 0.0 <= p1 <= 1.0 and 0.0 <= p2 <= 1.0
    if r1 < r2:
        assert p1 >= p2


@settings(max_examples=10, deadline=None)
@given(st.floats(0.0, 32.0), st.sampled_from([0.5, 1.0, 2.0, 3.0, 5.0]))
def test_p_ok_agrees_with_monte_carlo(r, std):
    rng = np.random.default_rng(int(r * 1000) + int(std * 10))
    n = 200_000
    disp = np.array([r, 0.0, 0.0]) + rng.normal(0, std, (n, 3)) - rng.normal(0, std, (n, 3))
    mc = np.mean(np.linalg.norm(disp, axis=1) <= 30.0)
    assert abs(mc - model.speed_ok_probability(r, 30.0, std)) < 0.01


@settings(max_examples=40, deadline=None)
@given(st.floats(5.0, 50.0), st.floats(0.1, 8.0), st.floats(0.01, 0.5))
def test_inverse_of_p_ok_round_trips(step, std, rho):
    r = model.max_safe_displacement(step, std, rho)
    assert 0.0 <= r <= step
    if 0.0 < r < step:
        assert model.speed_ok_probability(r, step, std) >= 1 - rho
        assert model.speed_ok_probability(r * (1 + 1e-6) + 1e-9, step, std) <= 1 - rho + 1e-6


@settings(max_examples=40, deadline=None)
@given(st.lists(unit, min_size=48, max_size=48), unit, unit, unit)
def test_no_nan_over_region_and_action_box(action, fx, fy, fz):
    cfg = ScenarioConfig()
    core = MecCore(cfg, 1)
    core.reset([np.random.default_rng(0)])
    core.planned = np.array([[[500 * fx, 500 * fy, 100 + 100 * fz]]])
    a = np.array(action)[None]
    a[:, 3:18] *= fx > 0.5  # sometimes all-zero CPU weights
    res = core.step(core.split_flat_actions(a))
    for name in ("rate_up", "rate_relay", "user_energy", "uav_energy", "speed_ok_probability", "energy_sum", "reward"):
        assert not np.isnan(getattr(res, name)).any(), name
    assert not np.isnan(res.delay).any()
