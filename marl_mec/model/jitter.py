"""UAV jitter and the speed chance constraint.

The jitter is i.i.d. per slot, Delta q ~ N(0, eps0^2 I3), so the actual displacement is N(d^, 2 eps0^2 I3)
and the probability that it stays within v_max delta is a non-central chi-square CDF, computed exactly with
``scipy.special.chndtr`` (the same CDF as ``scipy.stats.ncx2.cdf`` at a fraction of its per-call cost).
"""

from __future__ import annotations

import numpy as np
from scipy import special

from marl_mec.type_aliases import Array, Operand


def draw_jitter(rng: np.random.Generator, std_m: float, shape: tuple[int, ...]) -> Array:
    """Delta q ~ N(0, std^2) per axis, shape (..., 3)."""
    return std_m * rng.standard_normal(shape)


def speed_ok_probability(displacement_norm_m: Operand, max_step_m: float, jitter_std_m: float) -> Array:
    """P_ok(d^) = F_ncx2((v_max delta)^2 / sigma^2; 3, ||d^||^2 / sigma^2), sigma^2 = 2 eps0^2.

    With no jitter it is the indicator of ||d^|| <= v_max delta (to a relative 1e-9, so that a displacement
    scaled onto the ball's surface counts as inside).
    """
    r = np.asarray(displacement_norm_m, dtype=float)
    if jitter_std_m == 0.0:
        return (r <= max_step_m * (1.0 + 1e-9)).astype(float)
    var = 2.0 * jitter_std_m**2
    return special.chndtr(max_step_m**2 / var, 3.0, r * r / var)


def max_safe_displacement(max_step_m: float, jitter_std_m: float, rho: float) -> float:
    """Largest ||d^|| with P_ok(d^) >= 1 - rho (0 when even hovering misses it): the inverse of P_ok."""
    if jitter_std_m == 0.0:
        return float(max_step_m)
    var = 2.0 * jitter_std_m**2
    x = max_step_m**2 / var
    if special.chndtr(x, 3.0, 0.0) < 1.0 - rho:
        return 0.0
    nc = float(special.chndtrinc(x, 3.0, 1.0 - rho))
    radius = float(np.sqrt(max(nc, 0.0) * var))
    # chndtrinc solves to a tolerance; step inwards until the constraint provably holds.
    while radius > 0.0 and speed_ok_probability(radius, max_step_m, jitter_std_m) < 1.0 - rho:
        radius = np.nextafter(radius * (1.0 - 1e-12), 0.0)
    return min(radius, float(max_step_m))


def safe_separation(min_separation_m: float, jitter_std_m: float, rho: float) -> float:
    """Smallest planned distance between two UAVs at which their actual distance stays at least ``min_separation_m``
    with probability 1 - rho: their jitters are independent, so the actual offset is N(planned offset, 2 eps0^2 I3)
    and P(closer than d_min) = F_ncx2(d_min^2 / sigma^2; 3, d^2 / sigma^2), sigma^2 = 2 eps0^2, falling in d.
    ``min_separation_m`` itself with no jitter."""
    if jitter_std_m == 0.0:
        return float(min_separation_m)
    var = 2.0 * jitter_std_m**2
    x = min_separation_m**2 / var
    nc = float(special.chndtrinc(x, 3.0, rho))
    distance = float(np.sqrt(max(nc, 0.0) * var))
    # chndtrinc solves to a tolerance; step outwards until the chance provably holds.
    while special.chndtr(x, 3.0, distance * distance / var) > rho:
        distance = np.nextafter(distance * (1.0 + 1e-12), np.inf)
    return max(distance, float(min_separation_m))
