"""The constraint penalty and the paper's reward (docs/formulations.md)."""

from __future__ import annotations

import numpy as np

from marl_mec.type_aliases import Array, Operand


def penalty(x: Operand, a: Operand, b: Operand) -> Array:
    """P(x, a, b) = 2 - exp(-max((x - a) / b, 0)): 1 when the constraint x <= a holds, rising to 2."""
    excess = np.subtract(x, a) / b
    return 2.0 - np.exp(-np.maximum(excess, 0.0))


def delay_penalty(delay_s: Operand, deadline_s: float) -> Array:
    """P_T = mean_k P(t_k, t_max, t_max); users on the last axis."""
    p = penalty(delay_s, deadline_s, deadline_s)
    return np.add.reduce(p, axis=-1) / p.shape[-1]


def energy_penalty(cumulative_j: Operand, battery_j: float) -> Array:
    """P_E = P(E_u,cum, E_u,max, E_u,max)."""
    return penalty(cumulative_j, battery_j, battery_j)


def jitter_penalty(speed_ok_probability: Operand, rho: float) -> Array:
    """P_dq = P(1 - P_ok, rho, rho)."""
    return penalty(np.subtract(1.0, speed_ok_probability), rho, rho)


def separation_penalty(min_separation_m: Operand, d_min_m: float) -> Array:
    """P_sep = P(d_min - min_{m != m'} ||q_m - q_m'||, 0, d_min) (docs/formulations.md#several-uavs): 1 at d_min or more apart, rising to
    2 - 1/e when two UAVs meet; 1 for a single UAV (its separation is infinite)."""
    return penalty(np.subtract(d_min_m, min_separation_m), 0.0, d_min_m)


def reward(
    energy_sum_j: Operand,
    p_delay: Operand,
    p_energy: Operand,
    p_jitter: Operand,
    scale: float,
    p_separation: Operand = 1.0,
) -> Array:
    """r = -E_sum P_T P_E P_dq P_sep scale."""
    return np.multiply(energy_sum_j, -scale) * p_delay * p_energy * p_jitter * p_separation
