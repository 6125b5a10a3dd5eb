"""Each equation of the model (docs/model.md) against a value computed by hand here, and its sanity figures."""

import math

import numpy as np
import pytest
from scipy import stats

from marl_mec import model
from marl_mec.config import ScenarioConfig

C = ScenarioConfig()
N0 = 10 ** (-174 / 10) * 1e-3  # W/Hz
BK = 30e6 / 15


def uplink(horizontal_m, altitude_m=150.0):
    d = math.hypot(horizontal_m, altitude_m)
    v = model.logistic_fading(altitude_m / d, C.fading_b1, C.fading_b2, C.fading_c1, C.fading_c2)
    return float(model.link_rate(BK, 0.1, v, d, 1e-6, N0, 2.0))


def prop(vh, vv=0.0):
    return model.propulsion_power(vh, vv, **C.propulsion_params())


def test_noise_and_gain_conversions():
    assert C.noise_psd_w_per_hz == pytest.approx(3.981e-21, rel=1e-3)
    assert C.channel_gain_ref == pytest.approx(1e-6)
    assert C.user_bandwidth_hz == 2e6


def test_logistic_fading_by_hand():
    # u = 1: 1 / (1 + exp(-(-4.3221 + 6.0750))) = 1 / (1 + 0.173271) = 0.852318
    assert model.logistic_fading(1.0, -4.3221, 6.075, 0.0, 1.0) == pytest.approx(0.852318, rel=1e-5)
    # C1 + C2 shifts and scales
    assert model.logistic_fading(0.0, 0.0, 1.0, 0.2, 2.0) == pytest.approx(0.2 + 2.0 / 2.0)


def test_link_rate_by_hand():
    # B = 1 MHz, p = 1 W, v = 0.5, d = 100 m, beta0 = 1e-6, N0 = 1e-20, alpha = 2
    # snr = 1e-6 * 1 * 0.5 / (1e6 * 1e-20 * 1e4) = 5000 -> r = 1e6 * log2(5001) = 12.28800 Mbit/s
    r = model.link_rate(1e6, 1.0, 0.5, 100.0, 1e-6, 1e-20, 2.0)
    assert r == pytest.approx(1e6 * 12.288001, rel=1e-6)
    # alpha = 3 uses d^3: snr = 50
    r3 = model.link_rate(1e6, 1.0, 0.5, 100.0, 1e-6, 1e-20, 3.0)
    assert r3 == pytest.approx(1e6 * math.log2(51.0), rel=1e-9)


@pytest.mark.parametrize("horizontal,expected", [(0.0, 17.8e6), (300.0, 8.6e6), (700.0, 2.2e6)])
def test_sanity_uplink_rates(horizontal, expected):
    # docs/model.md states the figures to two or three digits; 2.2 is 2.15 rounded, hence 2.5% there.
    tol = 0.025 if horizontal == 700.0 else 0.01
    assert uplink(horizontal) == pytest.approx(expected, rel=tol)


def test_uplink_700m_exact_figure():
    # d = 715.89 m, u = 0.209529, v = 1 / (1 + exp(3.049276)) = 0.045245
    # snr = 1e-7 * 0.045245 / (2e6 * 3.98107e-21 * 512500) = 1.108844 -> 2e6 * log2(2.108844) = 2.15330 Mbit/s
    assert uplink(700.0) == pytest.approx(2.1533e6, rel=1e-3)


def test_compression_density_by_hand():
    assert model.compression_density(1.0, 2.5) == 0.0
    # gamma = 0.5: exp(5) - exp(2.5) = 148.413159 - 12.182494 = 136.230665
    assert model.compression_density(0.5, 2.5) == pytest.approx(136.230665, rel=1e-7)


def test_local_offload_relay_uav_bs_by_hand():
    D, J, F, kappa = 2e6, 10.0, 1e9, 1e-28
    t, e = model.local_compression(D, J, F, kappa)
    assert t == pytest.approx(0.02)  # 2e7 cycles / 1e9 Hz
    assert e == pytest.approx(2e7 * 1e18 * 1e-28)  # = 2e-3 J
    t, e = model.offload(0.6, D, 4e6, 0.1)
    assert (t, e) == pytest.approx((0.3, 0.03))
    t, e = model.relay(0.25, 0.6, D, 6e6, 0.5)
    assert (t, e) == pytest.approx((0.05, 0.025))
    t, e = model.uav_computing(0.25, 800.0, D, 2e9, 1e-28)
    assert t == pytest.approx(0.75 * 800 * 2e6 / 2e9)  # 0.6 s
    assert e == pytest.approx(1.2e9 * 1e-28 * 4e18)  # 0.48 J
    assert model.bs_computing(0.25, 800.0, D, 15e9) == pytest.approx(0.25 * 1.6e9 / 15e9)


def test_delay_takes_the_max_of_uav_and_relay_plus_bs():
    assert model.task_delay(0.1, 0.2, 0.5, 0.1, 0.3) == pytest.approx(0.8)
    assert model.task_delay(0.1, 0.2, 0.3, 0.1, 0.3) == pytest.approx(0.7)
    assert model.user_energy(0.01, 0.02) == pytest.approx(0.03)


def test_zero_cpu_share_gives_inf_never_nan():
    t, e = model.uav_computing(np.array([0.5, 1.0]), 800.0, 1e6, np.array([0.0, 0.0]), 1e-29)
    assert t[0] == np.inf and t[1] == 0.0
    assert np.all(np.isfinite(e))
    p = model.delay_penalty(np.array([[np.inf, 0.5]]), 1.5)
    assert p == pytest.approx([(2.0 + 1.0) / 2])


def test_propulsion_by_hand_and_sanity():
    assert prop(0.0) == pytest.approx(79.86 + 88.63)  # 168.49 W
    assert prop(0.0) == pytest.approx(168.5, rel=0.01)
    # 20 m/s: 79.86 (1 + 3*400/14400) + 0.5*0.6*1.225*0.05*0.503*8000 + 88.63 (sqrt(1 + 160000/(4*4.03^4)) - 400/(2*4.03^2))^0.5
    blade = 79.86 * (1 + 1200 / 14400)
    parasite = 0.5 * 0.6 * 1.225 * 0.05 * 0.503 * 8000
    induced = 88.63 * math.sqrt(math.sqrt(1 + 160000 / (4 * 4.03**4)) - 400 / (2 * 4.03**2))
    assert prop(20.0) == pytest.approx(blade + parasite + induced, rel=1e-6)
    assert prop(20.0) == pytest.approx(178.0, rel=0.01)
    v = np.linspace(0, 30, 3001)
    p = prop(v)
    assert p.min() == pytest.approx(126.0, rel=0.01)
    assert v[p.argmin()] == pytest.approx(10.2, abs=0.3)
    # vertical term: P2 per m/s
    assert prop(0.0, 2.0) - prop(0.0) == pytest.approx(2 * 11.46)
    assert prop(0.0, -2.0) == prop(0.0, 2.0)


def test_flight_speeds_and_uav_energy():
    vh, vv = model.flight_speeds(np.array([3.0, 4.0, -1.5]), 1.5)
    assert (vh, vv) == pytest.approx((5.0 / 1.5, 1.0))
    assert model.flight_energy(100.0, 1.5) == 150.0
    assert model.uav_slot_energy(np.array([1.0, 2.0]), np.array([0.5, 0.25]), 10.0) == pytest.approx(13.75)


def test_speed_ok_probability_matches_ncx2_and_edge_cases():
    # sigma^2 = 2 * 2^2 = 8; x = 30^2 / 8 = 112.5; nc = 20^2 / 8 = 50
    assert model.speed_ok_probability(20.0, 30.0, 2.0) == pytest.approx(stats.ncx2.cdf(112.5, 3, 50.0), rel=1e-10)
    # hovering: central chi-square with 3 dof, P(chi2_3 <= 112.5) ~ 1
    assert model.speed_ok_probability(0.0, 30.0, 2.0) == pytest.approx(stats.chi2.cdf(112.5, 3))
    assert model.speed_ok_probability(np.array([29.9, 30.0, 30.1]), 30.0, 0.0).tolist() == [1.0, 1.0, 0.0]


def test_max_safe_displacement_by_hand():
    r = model.max_safe_displacement(30.0, 2.0, 0.1)
    # The displacement is N(d, 8 I): the norm is about ||d|| + N(0, 8) along d, so r ~ 30 - 1.2816 * sqrt(8)
    assert r == pytest.approx(30 - 1.2816 * math.sqrt(8), abs=0.5)
    assert model.speed_ok_probability(r, 30.0, 2.0) >= 0.9
    assert model.speed_ok_probability(r + 1e-6, 30.0, 2.0) < 0.9 + 1e-6
    assert model.max_safe_displacement(30.0, 0.0, 0.1) == 30.0
    assert model.max_safe_displacement(1.0, 5.0, 0.1) == 0.0  # even hovering misses the target


def test_safe_separation_by_hand_and_by_sampling():
    """Two UAVs planned d apart with independent N(0, 2^2 I) jitters are actually ||d + N(0, 8 I)|| apart: about
    d + N(0, 8) along their axis, so P(closer than 50 m) = 5% near d = 50 + 1.645 sqrt(8) = 54.65 m (a little less:
    the sideways jitter only adds distance)."""
    d = model.safe_separation(50.0, 2.0, 0.05)
    assert 50.0 + 1.645 * math.sqrt(8) - 0.5 <= d <= 50.0 + 1.645 * math.sqrt(8) + 1e-9
    closer = lambda at: stats.ncx2.cdf(50.0**2 / 8, 3, at * at / 8)  # noqa: E731
    assert closer(d) <= 0.05 + 1e-12 and closer(d - 1e-6) > 0.05 - 1e-6
    rng = np.random.default_rng(0)
    offset = np.array([d, 0.0, 0.0]) + 2.0 * (rng.standard_normal((200_000, 3)) - rng.standard_normal((200_000, 3)))
    assert np.mean(np.linalg.norm(offset, axis=1) < 50.0) == pytest.approx(0.05, abs=0.003)
    assert model.safe_separation(50.0, 0.0, 0.05) == 50.0


def test_penalty_and_reward_by_hand():
    assert model.penalty(0.5, 1.0, 1.0) == 1.0
    assert model.penalty(2.0, 1.0, 1.0) == pytest.approx(2 - math.exp(-1))
    assert model.penalty(np.inf, 1.0, 1.0) == 2.0
    assert model.jitter_penalty(0.7, 0.1) == pytest.approx(2 - math.exp(-2))  # (0.3 - 0.1) / 0.1 = 2
    assert model.energy_penalty(30000.0, 20000.0) == pytest.approx(2 - math.exp(-0.5))
    assert model.delay_penalty(np.array([1.0, 3.0]), 1.5) == pytest.approx((1 + 2 - math.exp(-1)) / 2)
    assert model.reward(0.2, 1.5, 1.0, 1.2, 10.0) == pytest.approx(-0.2 * 1.5 * 1.2 * 10)


def test_draw_jitter_statistics():
    x = model.draw_jitter(np.random.default_rng(0), 2.0, (100000, 3))
    assert x.std() == pytest.approx(2.0, rel=0.01)
    assert abs(x.mean()) < 0.02


def test_rician_power_unit_mean():
    z = np.random.default_rng(1).standard_normal((200000, 2))
    for k in (0.0, 1.0, 15.0):
        assert model.rician_power(k, z).mean() == pytest.approx(1.0, abs=0.01)
    assert model.rician_k_factor(1.0, 0.0, 10.0) == pytest.approx(10.0)
    assert model.rician_k_factor(0.0, 0.0, 10.0) == pytest.approx(1.0)


def test_batch_broadcasting():
    gamma = np.full((4, 15), 0.7)
    bits = np.full((4, 15), 2e6)
    c = model.task_costs(
        task_bits=bits,
        task_density=bits * 0 + 800,
        gamma=gamma,
        alpha=gamma * 0 + 0.3,
        uav_cpu_hz=bits * 0 + 2e9,
        rate_up=bits * 0 + 1e7,
        rate_relay=bits * 0 + 2e7,
        eps=2.5,
        user_cpu_hz=1.5e9,
        bs_cpu_hz=15e9,
        kappa_user=1e-29,
        kappa_uav=1e-29,
        user_tx_power_w=0.1,
        uav_tx_power_w=0.5,
    )
    assert c.delay.shape == (4, 15) and np.all(np.isfinite(c.delay))
