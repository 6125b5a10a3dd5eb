"""Rotary-wing propulsion power (Zeng, Xu, Zhang 2019) with a vertical term, and the UAV's slot energy."""

from __future__ import annotations

import numpy as np

from marl_mec.type_aliases import Array, Operand


def propulsion_power(
    horizontal_speed_mps: Operand,
    vertical_speed_mps: Operand,
    *,
    blade_power_w: float,
    induced_power_w: float,
    rotor_tip_speed_mps: float,
    hover_induced_velocity_mps: float,
    fuselage_drag_ratio: float,
    air_density_kg_m3: float,
    rotor_solidity: float,
    rotor_disc_area_m2: float,
    climb_power_w_per_mps: float,
) -> Array:
    """P_fly = P0 (1 + 3 v^2/U_tip^2) + 1/2 d0 rho s G v^3 + P1 (sqrt(1 + v^4/(4 v0^4)) - v^2/(2 v0^2))^1/2 + P2 |v_v|.

    The induced term is evaluated as (1 / (sqrt(1 + a^2) + a))^1/2 with a = v^2 / (2 v0^2), the same number
    without the cancellation of two large terms at high speed.
    """
    v2 = np.square(horizontal_speed_mps)
    a = v2 * (0.5 / hover_induced_velocity_mps**2)
    blade = blade_power_w + v2 * (3.0 * blade_power_w / rotor_tip_speed_mps**2)
    parasite = (
        v2
        * np.abs(horizontal_speed_mps)
        * (0.5 * fuselage_drag_ratio * air_density_kg_m3 * rotor_solidity * rotor_disc_area_m2)
    )
    induced = induced_power_w / np.sqrt(np.sqrt(a * a + 1.0) + a)
    return blade + parasite + induced + np.abs(vertical_speed_mps) * climb_power_w_per_mps


def flight_speeds(displacement_m: Operand, slot_s: float) -> tuple[Array, Array]:
    """(v_h, v_v) = (||d_xy|| / delta, |d_z| / delta) of a commanded displacement (..., 3)."""
    d = np.asarray(displacement_m, dtype=float)
    return np.sqrt(np.square(d[..., 0]) + np.square(d[..., 1])) / slot_s, np.abs(d[..., 2]) / slot_s


def flight_energy(power_w: Operand, slot_s: float) -> Array:
    """e_fly = delta P_fly."""
    return np.multiply(power_w, slot_s)


def uav_slot_energy(e_relay: Operand, e_uav: Operand, e_fly: Operand) -> Array:
    """E_u,sum = sum_k (e_relay + e_uav) + e_fly; users on the last axis of the first two arguments."""
    return np.add.reduce(np.add(e_relay, e_uav), axis=-1) + e_fly
