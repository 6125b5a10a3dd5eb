"""The scenario: the system model's parameters (docs/model.md), SI units, the paper's values as defaults."""

from __future__ import annotations

from dataclasses import dataclass

from marl_mec.config.schema import ConfigError, param

SCHEMES = ("robust", "untreated", "conventional", "random_move", "no_compression", "projection")

_PROPULSION_FIELDS = (
    "blade_power_w",
    "induced_power_w",
    "rotor_tip_speed_mps",
    "hover_induced_velocity_mps",
    "fuselage_drag_ratio",
    "air_density_kg_m3",
    "rotor_solidity",
    "rotor_disc_area_m2",
    "climb_power_w_per_mps",
)

_DEFAULT_START = ((0.0, 0.0, 150.0),)


@dataclass(frozen=True)
class ScenarioConfig:
    """The system model's parameters (docs/model.md), SI units, the paper's values as defaults."""

    num_users: int = param(15, unit="", lo=1, hi=1000, doc="K, ground users", source="paper")
    num_uavs: int = param(
        1,
        unit="",
        lo=1,
        hi=8,
        doc="M, UAVs (M > 1: the multi-UAV extension, docs/formulations.md#several-uavs)",
        source="paper",
    )
    num_slots: int = param(50, unit="", lo=1, hi=100000, doc="N, slots per episode", source="paper")
    slot_s: float = param(1.5, unit="s", lo=0, lo_open=True, doc="delta, slot length", source="paper")
    region_x_m: tuple[float, float] = param((0.0, 500.0), unit="m", doc="x range of the region", source="paper")
    region_y_m: tuple[float, float] = param((0.0, 500.0), unit="m", doc="y range of the region", source="paper")
    altitude_m: tuple[float, float] = param(
        (100.0, 200.0), unit="m", lo=0, doc="[H_min, H_max], UAV altitude box", source="paper"
    )
    uav_start_m: tuple[tuple[float, float, float], ...] = param(
        ((0.0, 0.0, 150.0),),
        unit="m",
        source="paper; M > 1 [decision]",
        doc="planned start q^[0], one [x, y, z] per UAV (left at the default with M > 1: spread evenly along the "
        "x = x_min edge at 150 m, the first at the paper's [0, 0, 150])",
    )
    bs_position_m: tuple[float, float, float] = param(
        (500.0, 500.0, 0.0), unit="m", doc="w_BS, base station", source="paper"
    )
    max_speed_mps: float = param(20.0, unit="m/s", lo=0, lo_open=True, doc="v_max", source="paper")
    task_bits_range: tuple[float, float] = param(
        (1.0e6, 2.5e6), unit="bit", lo=0, lo_open=True, doc="D_k ~ U[low, high]", source="paper"
    )
    task_density_range: tuple[float, float] = param(
        (700.0, 1000.0), unit="cycles/bit", lo=0, lo_open=True, doc="C_k ~ U[low, high]", source="paper"
    )
    deadline_s: float = param(1.5, unit="s", lo=0, lo_open=True, doc="t_k^max", source="paper")
    user_cpu_hz: float = param(1.5e9, unit="Hz", lo=0, lo_open=True, doc="F_k, user CPU", source="paper")
    uav_cpu_hz: float = param(30e9, unit="Hz", lo=0, lo_open=True, doc="F_u,max, UAV CPU", source="paper")
    bs_cpu_hz: float = param(15e9, unit="Hz", lo=0, lo_open=True, doc="F_BS, BS CPU per user", source="paper")
    bandwidth_hz: float = param(
        30e6,
        unit="Hz",
        lo=0,
        lo_open=True,
        doc="B_total, split equally over users",
        source="paper ('30 GHz') [decision]",
    )
    gamma_min: float = param(0.5, unit="", lo=0, hi=1, lo_open=True, doc="smallest compression ratio", source="paper")
    kappa_user: float = param(1e-29, unit="", lo=0, doc="user capacitance coefficient", source="paper")
    kappa_uav: float = param(1e-29, unit="", lo=0, doc="UAV capacitance coefficient", source="paper")
    rho_trj: float = param(
        0.1, unit="", lo=0, hi=1, lo_open=True, hi_open=True, doc="speed outage target", source="paper"
    )
    noise_psd_dbm_per_hz: float = param(-174.0, unit="dBm/Hz", lo=-300, hi=0, doc="N0", source="paper")
    uav_battery_j: float = param(20000.0, unit="J", lo=0, lo_open=True, doc="E_u,max", source="paper")
    channel_gain_ref_db: float = param(
        -60.0, unit="dB", lo=-200, hi=0, doc="beta0 at 1 m", source="You & Zhang 2019 [decision]"
    )
    path_loss_exponent: float = param(2.0, unit="", lo=1, hi=6, doc="alpha_pl", source="You & Zhang 2019")
    user_tx_power_w: float = param(0.1, unit="W", lo=0, lo_open=True, doc="p_k", source="You & Zhang 2019")
    uav_tx_power_w: float = param(0.5, unit="W", lo=0, lo_open=True, doc="p_u, UAV to BS", source="[decision]")
    fading_b1: float = param(-4.3221, unit="", doc="B1 of the logistic fading fit", source="You & Zhang 2019")
    fading_b2: float = param(6.0750, unit="", doc="B2 of the logistic fading fit", source="You & Zhang 2019")
    fading_c1: float = param(0.0, unit="", lo=0, doc="C1 of the logistic fading fit", source="You & Zhang 2019")
    fading_c2: float = param(
        1.0, unit="", lo=0, lo_open=True, doc="C2 of the logistic fading fit", source="You & Zhang 2019"
    )
    fading: str = param("logistic", choices=("logistic", "sampled"), doc="channel power: deterministic or Rician draw")
    rician_k_min_db: float = param(
        0.0, unit="dB", lo=-30, hi=40, doc="Rician K-factor at 0 deg elevation (sampled)", source="[decision]"
    )
    rician_k_max_db: float = param(
        11.76, unit="dB", lo=-30, hi=40, doc="Rician K-factor at 90 deg elevation (sampled)", source="[decision]"
    )
    compression_eps: float = param(
        2.5, unit="", lo=0, lo_open=True, doc="eps of J = exp(eps/gamma) - exp(eps)", source="[decision]"
    )
    blade_power_w: float = param(79.86, unit="W", lo=0, doc="P0, blade profile power", source="Zeng, Xu, Zhang 2019")
    induced_power_w: float = param(
        88.63, unit="W", lo=0, doc="P1, induced power in hover", source="Zeng, Xu, Zhang 2019"
    )
    rotor_tip_speed_mps: float = param(
        120.0, unit="m/s", lo=0, lo_open=True, doc="U_tip", source="Zeng, Xu, Zhang 2019"
    )
    hover_induced_velocity_mps: float = param(
        4.03, unit="m/s", lo=0, lo_open=True, doc="v0", source="Zeng, Xu, Zhang 2019"
    )
    fuselage_drag_ratio: float = param(0.6, unit="", lo=0, doc="d0", source="Zeng, Xu, Zhang 2019")
    air_density_kg_m3: float = param(1.225, unit="kg/m^3", lo=0, doc="rho", source="Zeng, Xu, Zhang 2019")
    rotor_solidity: float = param(0.05, unit="", lo=0, doc="s", source="Zeng, Xu, Zhang 2019")
    rotor_disc_area_m2: float = param(0.503, unit="m^2", lo=0, doc="G, rotor disc area", source="Zeng, Xu, Zhang 2019")
    climb_power_w_per_mps: float = param(
        11.46, unit="W/(m/s)", lo=0, doc="P2, vertical power", source="after Lin et al. 2023 [decision]"
    )
    jitter_std_m: float = param(2.0, unit="m", lo=0, hi=100, doc="eps0, jitter std per axis", source="[decision]")
    scheme: str = param("robust", choices=SCHEMES, doc="comparison scheme (docs/model.md#schemes)")
    layout_seed: int = param(0, lo=0, hi=2**63 - 1, doc="seed of the fixed user layout")
    randomize_layout: bool = param(False, doc="redraw the user layout at every reset (observed)")
    reward_scale: float = param(
        10.0, unit="1/J", lo=0, lo_open=True, doc="reward = -E_sum * penalties * scale", source="[decision]"
    )
    min_separation_m: float = param(
        50.0,
        unit="m",
        lo=0,
        lo_open=True,
        doc="d_min, UAV separation below which P_sep > 1 (M > 1)",
        source="after the AB-MAPPO environment's collision distance [decision]",
    )

    def __post_init__(self) -> None:
        if self.num_uavs > 1 and self.uav_start_m == _DEFAULT_START:
            # The default start stands for "spread evenly along the x = x_min edge" with several UAVs.
            ys = [
                self.region_y_m[0] + (self.region_y_m[1] - self.region_y_m[0]) * m / (self.num_uavs - 1)
                for m in range(self.num_uavs)
            ]
            object.__setattr__(self, "uav_start_m", tuple((self.region_x_m[0], y, 150.0) for y in ys))

    def _validate(self, prefix: str = "") -> None:
        p = prefix
        h_lo, h_hi = self.altitude_m
        if len(self.uav_start_m) != self.num_uavs:
            raise ConfigError(
                f"{p}uav_start_m: {len(self.uav_start_m)} start positions given for num_uavs = {self.num_uavs}; "
                "give one [x, y, z] per UAV"
            )
        boxes = (self.region_x_m, self.region_y_m, self.altitude_m)
        for m, start in enumerate(self.uav_start_m):
            for axis, (v, (lo, hi)) in enumerate(zip(start, boxes, strict=True)):
                if not lo <= v <= hi:
                    raise ConfigError(
                        f"{p}uav_start_m[{m}][{axis}]: {v:g} m is outside the region; allowed [{lo:g}, {hi:g}]"
                    )
        if h_lo <= 0:
            raise ConfigError(f"{p}altitude_m: H_min = {h_lo:g} m must be > 0 (allowed (0, H_max))")
        if self.rician_k_min_db > self.rician_k_max_db:
            raise ConfigError(f"{p}rician_k_min_db: {self.rician_k_min_db:g} must be <= rician_k_max_db")

    # Derived quantities, in SI units, kept here so that every consumer derives them the same way.
    def propulsion_params(self) -> dict[str, float]:
        """The keyword arguments of ``marl_mec.model.propulsion_power``."""
        return {name: getattr(self, name) for name in _PROPULSION_FIELDS}

    @property
    def noise_psd_w_per_hz(self) -> float:
        return 10.0 ** (self.noise_psd_dbm_per_hz / 10.0) * 1e-3

    @property
    def channel_gain_ref(self) -> float:
        return 10.0 ** (self.channel_gain_ref_db / 10.0)

    @property
    def user_bandwidth_hz(self) -> float:
        return self.bandwidth_hz / self.num_users

    @property
    def max_step_m(self) -> float:
        return self.max_speed_mps * self.slot_s

    @property
    def world_jitter_std_m(self) -> float:
        """Jitter the UAV actually suffers (zero for the conventional scheme)."""
        return 0.0 if self.scheme == "conventional" else self.jitter_std_m

    @property
    def modelled_jitter_std_m(self) -> float:
        """Jitter the penalty P_dq believes in (zero for untreated and conventional)."""
        return 0.0 if self.scheme in ("untreated", "conventional") else self.jitter_std_m
