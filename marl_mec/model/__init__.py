"""The cost model of docs/model.md: pure, vectorised numpy functions, one place for each equation."""

from marl_mec.model.channel import elevation_sine, link_rate, logistic_fading, rician_k_factor, rician_power
from marl_mec.model.computing import (
    TaskCosts,
    bs_computing,
    compression_density,
    local_compression,
    offload,
    relay,
    task_costs,
    task_delay,
    uav_computing,
    user_energy,
)
from marl_mec.model.jitter import draw_jitter, max_safe_displacement, safe_separation, speed_ok_probability
from marl_mec.model.propulsion import flight_energy, flight_speeds, propulsion_power, uav_slot_energy
from marl_mec.model.reward import delay_penalty, energy_penalty, jitter_penalty, penalty, reward, separation_penalty

__all__ = [
    "TaskCosts",
    "bs_computing",
    "compression_density",
    "delay_penalty",
    "draw_jitter",
    "elevation_sine",
    "energy_penalty",
    "flight_energy",
    "flight_speeds",
    "jitter_penalty",
    "link_rate",
    "local_compression",
    "logistic_fading",
    "max_safe_displacement",
    "safe_separation",
    "offload",
    "penalty",
    "propulsion_power",
    "relay",
    "reward",
    "separation_penalty",
    "rician_k_factor",
    "rician_power",
    "speed_ok_probability",
    "task_costs",
    "task_delay",
    "uav_computing",
    "uav_slot_energy",
    "user_energy",
]
