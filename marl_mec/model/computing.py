"""Compression, offloading, relaying and computing: the per-user delay and energy terms of docs/model.md.

Every function broadcasts over leading batch dimensions, e.g. (B, K). A zero UAV CPU share with work left to do
gives an infinite time (never NaN); no work at all takes zero time whatever the share. Rates, the user CPU and
the BS CPU are positive by construction (the config validates them).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from marl_mec.type_aliases import Array, Operand


def _time(work: Operand, speed: Operand) -> Array:
    """work / speed with 0/0 = 0 and x/0 = inf for x > 0 (no warning)."""
    if speed.all() if isinstance(speed, np.ndarray) else speed != 0:
        return work / speed  # type: ignore[return-value]  # an array wherever an input is one
    w = np.asarray(work, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        return np.where(w == 0.0, 0.0, w / speed)


def compression_density(gamma: Operand, eps: float) -> Array:
    """J(gamma) = exp(eps/gamma) - exp(eps): CPU cycles per raw bit to compress to ratio gamma; J(1) = 0."""
    return np.exp(eps / np.asarray(gamma, dtype=float)) - np.exp(eps)


def local_compression(task_bits: Operand, density: Operand, cpu_hz: Operand, kappa: float) -> tuple[Array, Array]:
    """(t_lr, e_lr) = (D J / F_k, D J F_k^2 kappa)."""
    cycles = np.multiply(task_bits, density)
    return cycles / cpu_hz, cycles * (np.square(cpu_hz) * kappa)


def offload(gamma: Operand, task_bits: Operand, rate_bps: Operand, tx_power_w: Operand) -> tuple[Array, Array]:
    """(t_off, e_off) = (gamma D / r_k,u, t_off p_k): uploading the compressed task to the UAV."""
    t = np.multiply(gamma, task_bits) / rate_bps
    return t, t * tx_power_w


def relay(
    alpha: Operand, gamma: Operand, task_bits: Operand, rate_bps: Operand, tx_power_w: Operand
) -> tuple[Array, Array]:
    """(t_relay, e_relay) = (alpha gamma D / r_u,BS, t_relay p_u): the UAV forwarding the share alpha."""
    t = np.multiply(alpha, gamma) * task_bits / rate_bps
    return t, t * tx_power_w


def uav_computing(
    alpha: Operand, task_density: Operand, task_bits: Operand, cpu_hz: Operand, kappa: float
) -> tuple[Array, Array]:
    """(t_uav, e_uav) = ((1-alpha) C D / F_u,k, (1-alpha) C D kappa F_u,k^2)."""
    cycles = np.subtract(1.0, alpha) * task_density * task_bits
    return _time(cycles, cpu_hz), cycles * (np.square(cpu_hz) * kappa)


def bs_computing(alpha: Operand, task_density: Operand, task_bits: Operand, cpu_hz: float) -> Array:
    """t_bs = alpha C D / F_BS (the BS's energy is not part of the model)."""
    return np.multiply(alpha, task_density) * task_bits / cpu_hz


def task_delay(t_lr: Operand, t_off: Operand, t_uav: Operand, t_relay: Operand, t_bs: Operand) -> Array:
    """t_k = t_lr + t_off + max(t_uav, t_relay + t_bs): UAV and BS parts run in parallel."""
    return np.add(t_lr, t_off) + np.maximum(t_uav, np.add(t_relay, t_bs))


def user_energy(e_lr: Operand, e_off: Operand) -> Array:
    """e_k = e_lr + e_off, the objective's term for one user."""
    return np.add(e_lr, e_off)


class TaskCosts(NamedTuple):
    """Every per-user term of one slot, shape (..., K)."""

    density: Array
    t_lr: Array
    e_lr: Array
    t_off: Array
    e_off: Array
    t_relay: Array
    e_relay: Array
    t_uav: Array
    e_uav: Array
    t_bs: Array
    delay: Array
    user_energy: Array


def task_costs(
    *,
    task_bits: Operand,
    task_density: Operand,
    gamma: Operand,
    alpha: Operand,
    uav_cpu_hz: Operand,
    rate_up: Operand,
    rate_relay: Operand,
    eps: float,
    user_cpu_hz: float,
    bs_cpu_hz: float,
    kappa_user: float,
    kappa_uav: float,
    user_tx_power_w: float,
    uav_tx_power_w: float,
) -> TaskCosts:
    """All of the model's (docs/model.md) per-user delay and energy terms, composed from the functions above."""
    j = compression_density(gamma, eps)
    t_lr, e_lr = local_compression(task_bits, j, user_cpu_hz, kappa_user)
    t_off, e_off = offload(gamma, task_bits, rate_up, user_tx_power_w)
    t_relay, e_relay = relay(alpha, gamma, task_bits, rate_relay, uav_tx_power_w)
    t_uav, e_uav = uav_computing(alpha, task_density, task_bits, uav_cpu_hz, kappa_uav)
    t_bs = bs_computing(alpha, task_density, task_bits, bs_cpu_hz)
    delay = task_delay(t_lr, t_off, t_uav, t_relay, t_bs)
    return TaskCosts(j, t_lr, e_lr, t_off, e_off, t_relay, e_relay, t_uav, e_uav, t_bs, delay, user_energy(e_lr, e_off))
