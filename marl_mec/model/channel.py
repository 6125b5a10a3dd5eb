"""Air-to-ground channel: logistic elevation fading, optional Rician draw, and the OFDMA link rate."""

from __future__ import annotations

import numpy as np

from marl_mec.type_aliases import Array, Operand

_LN2 = np.log(2.0)


def elevation_sine(altitude_m: Operand, distance_m: Operand) -> Array:
    """u = H / d, the sine of the elevation angle seen from the ground node."""
    return np.divide(altitude_m, distance_m)


def logistic_fading(elev_sine: Operand, b1: float, b2: float, c1: float, c2: float) -> Array:
    """v(u) = C1 + C2 / (1 + exp(-(B1 + B2 u))): mean channel power versus elevation (You & Zhang 2019)."""
    return c1 + c2 / (1.0 + np.exp(np.multiply(elev_sine, -b2) - b1))


def rician_k_factor(elev_sine: Operand, k_min_db: float, k_max_db: float) -> Array:
    """K(theta) = K_min (K_max/K_min)^(2 theta / pi): K-factor rising exponentially with the elevation angle."""
    theta = np.arcsin(np.clip(np.asarray(elev_sine, dtype=float), 0.0, 1.0))
    k_db = k_min_db + (k_max_db - k_min_db) * (2.0 * theta / np.pi)
    return 10.0 ** (k_db / 10.0)


def rician_power(k_factor: Operand, normals: Operand) -> Array:
    """|g|^2 of a unit-mean Rician coefficient; ``normals[..., 0:2]`` are two standard normal draws."""
    k = np.asarray(k_factor, dtype=float)
    z = np.asarray(normals, dtype=float)
    los = np.sqrt(k / (k + 1.0))
    scatter = np.sqrt(1.0 / (2.0 * (k + 1.0)))
    re = los + scatter * z[..., 0]
    im = scatter * z[..., 1]
    return re * re + im * im


def link_rate(
    bandwidth_hz: Operand,
    tx_power_w: Operand,
    channel_power: Operand,
    distance_m: Operand,
    gain_ref: float,
    noise_psd_w_per_hz: float,
    path_loss_exponent: float,
) -> Array:
    """r = B log2(1 + beta0 p v / (B N0 d^alpha)) in bit/s; N0 is a density, so the noise power is B N0."""
    path = np.square(distance_m) if path_loss_exponent == 2.0 else np.power(distance_m, path_loss_exponent)
    snr = (
        np.multiply(channel_power, gain_ref * np.divide(tx_power_w, np.multiply(bandwidth_hz, noise_psd_w_per_hz)))
        / path
    )
    return np.log1p(snr) * np.divide(bandwidth_hz, _LN2)
