"""Typed, frozen, validated configuration: the scenario (docs/model.md) and the run settings.

One YAML file holds both, under the top-level keys ``scenario`` and ``run``. Every field carries its unit, its
allowed range and a one-line description in its metadata, so that validation, ``marl-mec scenario show`` and the
error messages are all read off one declaration.
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Any, TypeVar, get_type_hints

import yaml

__all__ = [
    "ConfigError",
    "ScenarioConfig",
    "RedqConfig",
    "MaRedqConfig",
    "A2cConfig",
    "IppoConfig",
    "PpoConfig",
    "ReferenceConfig",
    "RunConfig",
    "ALGOS",
    "Config",
    "load_config",
    "parse_overrides",
    "describe_fields",
    "config_to_dict",
    "config_from_dict",
    "dump_config",
    "SCHEMES",
]

SCHEMES = ("robust", "untreated", "conventional", "random_move", "no_compression", "projection")


class ConfigError(ValueError):
    """A configuration value is invalid; the message names the field, the value and what is allowed."""


# --------------------------------------------------------------------------------------------------- YAML
class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads ``1e6`` and ``-3e-21`` as floats (YAML 1.1 wants ``1.0e+6``)."""


_FLOAT_RE = re.compile(
    r"^[-+]?(?:[0-9][0-9_]*\.[0-9_]*(?:[eE][-+]?[0-9]+)?|\.[0-9_]+(?:[eE][-+]?[0-9]+)?"
    r"|[0-9][0-9_]*[eE][-+]?[0-9]+|\.inf|\.Inf|\.INF|\.nan|\.NaN|\.NAN|[-+]\.inf|[-+]\.Inf|[-+]\.INF)$"
)
_Loader.yaml_implicit_resolvers = {k: list(v) for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()}
for _ch in list("-+0123456789."):
    _Loader.yaml_implicit_resolvers[_ch] = [
        (tag, rx) for tag, rx in _Loader.yaml_implicit_resolvers.get(_ch, []) if tag != "tag:yaml.org,2002:float"
    ]
_Loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT_RE, list("-+0123456789."))


def yaml_load(text: str) -> Any:
    return yaml.load(text, Loader=_Loader)  # noqa: S506 - a SafeLoader subclass


# ------------------------------------------------------------------------------------------------- fields
def param(
    default: Any,
    *,
    unit: str = "",
    doc: str = "",
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = False,
    choices: Sequence[Any] | None = None,
    source: str = "",
) -> Any:
    """A dataclass field with its unit, range and description attached."""
    meta = dict(unit=unit, doc=doc, lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open, choices=choices, source=source)
    if isinstance(default, list | dict):
        raise TypeError("use tuples for sequence defaults")
    return field(default=default, metadata=meta)


def _range_text(meta: Mapping[str, Any]) -> str:
    if meta.get("choices"):
        return "one of " + ", ".join(repr(c) for c in meta["choices"])
    lo, hi = meta.get("lo"), meta.get("hi")
    left = "(" if meta.get("lo_open") else "["
    right = ")" if meta.get("hi_open") else "]"
    lo_t = "-inf" if lo is None else f"{lo:g}"
    hi_t = "inf" if hi is None else f"{hi:g}"
    if lo is None:
        left = "("
    if hi is None:
        right = ")"
    return f"{left}{lo_t}, {hi_t}{right}"


def _check_number(name: str, value: Any, kind: type, meta: Mapping[str, Any]) -> float | int:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{name}: expected a {kind.__name__}, got {value!r} ({type(value).__name__})")
    if kind is int and not isinstance(value, int):
        if not float(value).is_integer():
            raise ConfigError(f"{name}: expected an integer, got {value!r}")
        value = int(value)
    if kind is float:
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"{name}: must be finite, got {value!r}")
    lo, hi = meta.get("lo"), meta.get("hi")
    bad = (lo is not None and (value < lo or (meta.get("lo_open") and value == lo))) or (
        hi is not None and (value > hi or (meta.get("hi_open") and value == hi))
    )
    if bad:
        raise ConfigError(f"{name}: {value!r} is out of range; allowed {_range_text(meta)}")
    return value


def _coerce(name: str, value: Any, hint: Any, meta: Mapping[str, Any]) -> Any:
    """Check ``value`` against the field's type and range; returns it in canonical form (tuples)."""
    choices = meta.get("choices")
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{name}: expected true or false, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{name}: expected a string, got {value!r}")
        if choices and value not in choices:
            close = difflib.get_close_matches(value, [str(c) for c in choices], n=3)
            hint_t = f" (did you mean {', '.join(close)}?)" if close else ""
            raise ConfigError(f"{name}: {value!r} is not allowed; allowed {_range_text(meta)}{hint_t}")
        return value
    if hint in (int, float):
        return _check_number(name, value, hint, meta)
    text = str(hint)
    if text.startswith("tuple[float, float]") or text == "tuple[float, float]":
        return _check_pair(name, value, meta)
    if "tuple[tuple[float, float, float]" in text:
        if not isinstance(value, list | tuple) or len(value) == 0:
            raise ConfigError(f"{name}: expected a non-empty list of [x, y, z] positions, got {value!r}")
        return tuple(_check_vec3(f"{name}[{i}]", v, meta) for i, v in enumerate(value))
    if text.startswith("tuple[float, float, float]"):
        return _check_vec3(name, value, meta)
    raise TypeError(f"no validator for field {name} of type {hint}")  # pragma: no cover - programming error


def _check_pair(name: str, value: Any, meta: Mapping[str, Any]) -> tuple[float, float]:
    if not isinstance(value, list | tuple) or len(value) != 2:
        raise ConfigError(f"{name}: expected a range [low, high], got {value!r}")
    lo = _check_number(f"{name}[0]", value[0], float, meta)
    hi = _check_number(f"{name}[1]", value[1], float, meta)
    if not lo < hi:
        raise ConfigError(f"{name}: range {[lo, hi]} is empty or reversed; need low < high")
    return (float(lo), float(hi))


def _check_vec3(name: str, value: Any, meta: Mapping[str, Any]) -> tuple[float, float, float]:
    if not isinstance(value, list | tuple) or len(value) != 3:
        raise ConfigError(f"{name}: expected a position [x, y, z] in metres, got {value!r}")
    return tuple(float(_check_number(f"{name}[{i}]", v, float, meta)) for i, v in enumerate(value))  # type: ignore[return-value]


T = TypeVar("T")


def _build(cls: type[T], data: Mapping[str, Any] | None, prefix: str) -> T:
    data = dict(data or {})
    hints = get_type_hints(cls)
    names = {f.name: f for f in fields(cls)}  # type: ignore[arg-type]
    unknown = [k for k in data if k not in names]
    if unknown:
        key = unknown[0]
        close = difflib.get_close_matches(str(key), list(names), n=3, cutoff=0.5)
        hint = f"; did you mean {', '.join(prefix + c for c in close)}?" if close else ""
        raise ConfigError(f"{prefix}{key}: unknown key{hint} (valid keys: {', '.join(names)})")
    kwargs: dict[str, Any] = {}
    for fname, f in names.items():
        if fname not in data:
            continue
        hint = hints[fname]
        if is_dataclass(hint):
            sub = data[fname]
            if sub is not None and not isinstance(sub, Mapping):
                raise ConfigError(f"{prefix}{fname}: expected a mapping of settings, got {sub!r}")
            kwargs[fname] = _build(hint, sub, f"{prefix}{fname}.")  # type: ignore[arg-type]
        else:
            kwargs[fname] = _coerce(prefix + fname, data[fname], hint, f.metadata)
    obj = cls(**kwargs)
    validate = getattr(obj, "_validate", None)
    if validate is not None:
        validate(prefix)
    return obj


# ----------------------------------------------------------------------------------------------- scenario
_PROPULSION_FIELDS = (
    "blade_power_w", "induced_power_w", "rotor_tip_speed_mps", "hover_induced_velocity_mps", "fuselage_drag_ratio",
    "air_density_kg_m3", "rotor_solidity", "rotor_disc_area_m2", "climb_power_w_per_mps",
)  # fmt: skip

_DEFAULT_START = ((0.0, 0.0, 150.0),)


@dataclass(frozen=True)
class ScenarioConfig:
    """The system model's parameters (docs/model.md), SI units, the paper's values as defaults."""

    num_users: int = param(15, unit="", lo=1, hi=1000, doc="K, ground users", source="paper")
    num_uavs: int = param(1, unit="", lo=1, hi=8, doc="M, UAVs (M > 1: the multi-UAV extension, docs/formulations.md#several-uavs)", source="paper")
    num_slots: int = param(50, unit="", lo=1, hi=100000, doc="N, slots per episode", source="paper")
    slot_s: float = param(1.5, unit="s", lo=0, lo_open=True, doc="delta, slot length", source="paper")
    region_x_m: tuple[float, float] = param((0.0, 500.0), unit="m", doc="x range of the region", source="paper")
    region_y_m: tuple[float, float] = param((0.0, 500.0), unit="m", doc="y range of the region", source="paper")
    altitude_m: tuple[float, float] = param(
        (100.0, 200.0), unit="m", lo=0, doc="[H_min, H_max], UAV altitude box", source="paper"
    )
    uav_start_m: tuple[tuple[float, float, float], ...] = param(
        ((0.0, 0.0, 150.0),), unit="m", source="paper; M > 1 [decision]",
        doc="planned start q^[0], one [x, y, z] per UAV (left at the default with M > 1: spread evenly along the "
            "x = x_min edge at 150 m, the first at the paper's [0, 0, 150])",
    )  # fmt: skip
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
        30e6, unit="Hz", lo=0, lo_open=True, doc="B_total, split equally over users", source="paper ('30 GHz') [decision]"
    )
    gamma_min: float = param(0.5, unit="", lo=0, hi=1, lo_open=True, doc="smallest compression ratio", source="paper")
    kappa_user: float = param(1e-29, unit="", lo=0, doc="user capacitance coefficient", source="paper")
    kappa_uav: float = param(1e-29, unit="", lo=0, doc="UAV capacitance coefficient", source="paper")
    rho_trj: float = param(0.1, unit="", lo=0, hi=1, lo_open=True, hi_open=True, doc="speed outage target", source="paper")
    noise_psd_dbm_per_hz: float = param(-174.0, unit="dBm/Hz", lo=-300, hi=0, doc="N0", source="paper")
    uav_battery_j: float = param(20000.0, unit="J", lo=0, lo_open=True, doc="E_u,max", source="paper")
    channel_gain_ref_db: float = param(-60.0, unit="dB", lo=-200, hi=0, doc="beta0 at 1 m", source="You & Zhang 2019 [decision]")
    path_loss_exponent: float = param(2.0, unit="", lo=1, hi=6, doc="alpha_pl", source="You & Zhang 2019")
    user_tx_power_w: float = param(0.1, unit="W", lo=0, lo_open=True, doc="p_k", source="You & Zhang 2019")
    uav_tx_power_w: float = param(0.5, unit="W", lo=0, lo_open=True, doc="p_u, UAV to BS", source="[decision]")
    fading_b1: float = param(-4.3221, unit="", doc="B1 of the logistic fading fit", source="You & Zhang 2019")
    fading_b2: float = param(6.0750, unit="", doc="B2 of the logistic fading fit", source="You & Zhang 2019")
    fading_c1: float = param(0.0, unit="", lo=0, doc="C1 of the logistic fading fit", source="You & Zhang 2019")
    fading_c2: float = param(1.0, unit="", lo=0, lo_open=True, doc="C2 of the logistic fading fit", source="You & Zhang 2019")
    fading: str = param("logistic", choices=("logistic", "sampled"), doc="channel power: deterministic or Rician draw")
    rician_k_min_db: float = param(0.0, unit="dB", lo=-30, hi=40, doc="Rician K-factor at 0 deg elevation (sampled)", source="[decision]")
    rician_k_max_db: float = param(11.76, unit="dB", lo=-30, hi=40, doc="Rician K-factor at 90 deg elevation (sampled)", source="[decision]")
    compression_eps: float = param(2.5, unit="", lo=0, lo_open=True, doc="eps of J = exp(eps/gamma) - exp(eps)", source="[decision]")
    blade_power_w: float = param(79.86, unit="W", lo=0, doc="P0, blade profile power", source="Zeng, Xu, Zhang 2019")
    induced_power_w: float = param(88.63, unit="W", lo=0, doc="P1, induced power in hover", source="Zeng, Xu, Zhang 2019")
    rotor_tip_speed_mps: float = param(120.0, unit="m/s", lo=0, lo_open=True, doc="U_tip", source="Zeng, Xu, Zhang 2019")
    hover_induced_velocity_mps: float = param(4.03, unit="m/s", lo=0, lo_open=True, doc="v0", source="Zeng, Xu, Zhang 2019")
    fuselage_drag_ratio: float = param(0.6, unit="", lo=0, doc="d0", source="Zeng, Xu, Zhang 2019")
    air_density_kg_m3: float = param(1.225, unit="kg/m^3", lo=0, doc="rho", source="Zeng, Xu, Zhang 2019")
    rotor_solidity: float = param(0.05, unit="", lo=0, doc="s", source="Zeng, Xu, Zhang 2019")
    rotor_disc_area_m2: float = param(0.503, unit="m^2", lo=0, doc="G, rotor disc area", source="Zeng, Xu, Zhang 2019")
    climb_power_w_per_mps: float = param(11.46, unit="W/(m/s)", lo=0, doc="P2, vertical power", source="after Lin et al. 2023 [decision]")
    jitter_std_m: float = param(2.0, unit="m", lo=0, hi=100, doc="eps0, jitter std per axis", source="[decision]")
    scheme: str = param("robust", choices=SCHEMES, doc="comparison scheme (docs/model.md#schemes)")
    layout_seed: int = param(0, lo=0, hi=2**63 - 1, doc="seed of the fixed user layout")
    randomize_layout: bool = param(False, doc="redraw the user layout at every reset (observed)")
    reward_scale: float = param(10.0, unit="1/J", lo=0, lo_open=True, doc="reward = -E_sum * penalties * scale", source="[decision]")
    min_separation_m: float = param(50.0, unit="m", lo=0, lo_open=True, doc="d_min, UAV separation below which P_sep > 1 (M > 1)",
                                    source="after the AB-MAPPO environment's collision distance [decision]")  # fmt: skip

    def __post_init__(self) -> None:
        if self.num_uavs > 1 and self.uav_start_m == _DEFAULT_START:
            # The default start stands for "spread evenly along the x = x_min edge" with several UAVs.
            ys = [self.region_y_m[0] + (self.region_y_m[1] - self.region_y_m[0]) * m / (self.num_uavs - 1)
                  for m in range(self.num_uavs)]  # fmt: skip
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


# ---------------------------------------------------------------------------------------------------- run
@dataclass(frozen=True)
class RedqConfig:
    """REDQ hyperparameters (docs/learners.md): the paper's values, REDQ's defaults where the paper is silent."""

    num_critics: int = param(10, lo=2, hi=100, doc="X, ensemble size", source="paper")
    num_target_min: int = param(2, lo=1, hi=100, doc="Y, target critics in the min", source="paper")
    utd_ratio: int = param(20, lo=1, hi=1000, doc="G, critic updates per environment step", source="REDQ default [decision]")
    hidden_sizes: int = param(128, lo=1, hi=4096, doc="units per hidden layer", source="paper")
    num_hidden_layers: int = param(2, lo=1, hi=8, doc="hidden layers", source="paper")
    discount: float = param(0.9, lo=0, hi=1, doc="discount factor", source="paper")
    buffer_size: int = param(20000, lo=1, doc="replay capacity (transitions)", source="paper")
    batch_size: int = param(256, lo=1, hi=65536, doc="minibatch size", source="paper")
    actor_lr: float = param(1e-4, lo=0, lo_open=True, doc="actor Adam learning rate", source="paper")
    critic_lr: float = param(1e-3, lo=0, lo_open=True, doc="critic Adam learning rate", source="paper")
    alpha_lr: float = param(1e-3, lo=0, lo_open=True, doc="entropy weight learning rate", source="[decision]")
    polyak: float = param(0.995, lo=0, hi=1, hi_open=True, doc="target averaging coefficient", source="REDQ default [decision]")
    init_alpha: float = param(1.0, lo=0, lo_open=True, doc="initial entropy weight", source="[decision]")
    random_steps: int = param(5000, lo=0, doc="initial uniform-random steps", source="REDQ default [decision]")
    target_entropy_scale: float = param(1.0, lo=0, doc="target entropy = -scale * dim(A)", source="REDQ default")
    precision: str = param(
        "auto", choices=("auto", "float32", "bfloat16"),
        doc="matmul precision of the networks' forward passes (bfloat16: autocast, fp32 weights and optimiser; "
            "auto: bfloat16 where the device has native bf16, AVX512-BF16/AMX or a CUDA GPU of compute "
            "capability 8+, else float32; config.yaml records the resolved one)",
    )  # fmt: skip


@dataclass(frozen=True)
class MaRedqConfig(RedqConfig):
    """Multi-agent REDQ (docs/learners.md): REDQ's hyperparameters with decentralised actors and one centralised critic
    ensemble on the state and the joint action."""

    share_user_actor: bool = param(True, doc="one user actor shared by all users, with a one-hot user index "
                                             "(false: K independent user actors, held as one stacked ensemble)")  # fmt: skip


@dataclass(frozen=True)
class OnPolicyConfig:
    """What SB3's on-policy learners share: Gaussian ``MlpPolicy`` of the paper's sizes over ``copies`` scenarios
    stepped together. Budgets are environment steps."""

    learning_rate: float = param(3e-4, lo=0, lo_open=True, doc="optimiser learning rate", source="SB3 default")
    n_steps: int = param(64, lo=1, doc="rollout length per scenario copy", source="[decision]")
    discount: float = param(0.9, lo=0, hi=1, doc="discount factor", source="paper")
    gae_lambda: float = param(0.95, lo=0, hi=1, doc="GAE lambda", source="SB3 default")
    ent_coef: float = param(0.0, lo=0, doc="entropy bonus coefficient", source="SB3 default")
    hidden_sizes: int = param(128, lo=1, hi=4096, doc="units per hidden layer (policy and value)", source="paper")
    num_hidden_layers: int = param(2, lo=1, hi=8, doc="hidden layers", source="paper")
    copies: int = param(8, lo=1, hi=1024, doc="scenarios stepped together (one SB3 VecEnv over the batched core)")


@dataclass(frozen=True)
class A2cConfig(OnPolicyConfig):
    """SB3 A2C on the single-agent MDP. Learning rate and rollout length: the quick profile's sweep
    (``reports/reproduce_quick/sweep.csv``); the rest SB3's defaults."""

    learning_rate: float = param(3e-4, lo=0, lo_open=True, doc="RMSprop learning rate", source="quick sweep [decision]")
    n_steps: int = param(5, lo=1, doc="rollout length per scenario copy", source="quick sweep [decision]")
    gae_lambda: float = param(1.0, lo=0, hi=1, doc="GAE lambda", source="SB3 default")


@dataclass(frozen=True)
class PpoConfig(OnPolicyConfig):
    """SB3 PPO on the single-agent MDP. Learning rate and rollout length: the quick profile's sweep
    (``reports/reproduce_quick/sweep.csv``)."""

    learning_rate: float = param(1e-3, lo=0, lo_open=True, doc="Adam learning rate", source="quick sweep [decision]")
    n_steps: int = param(16, lo=1, doc="rollout length per scenario copy", source="quick sweep [decision]")
    batch_size: int = param(128, lo=2, doc="minibatch size", source="[decision]")
    n_epochs: int = param(10, lo=1, hi=100, doc="epochs per rollout", source="SB3 default")
    clip_range: float = param(0.2, lo=0, lo_open=True, doc="PPO clip range", source="SB3 default")


@dataclass(frozen=True)
class IppoConfig(PpoConfig):
    """Shared-policy PPO (SB3) over every agent through SuperSuit: padded observations and actions, an agent
    indicator. ``n_steps`` and ``batch_size`` count agent-steps, as SB3 sees them; budgets are environment steps."""

    learning_rate: float = param(3e-4, lo=0, lo_open=True, doc="Adam learning rate", source="SB3 default")
    n_steps: int = param(128, lo=1, doc="rollout length per agent and env copy (agent-steps)", source="[decision]")
    batch_size: int = param(256, lo=2, doc="minibatch size (agent-steps)", source="[decision]")
    copies: int = param(4, lo=1, hi=1024, doc="copies of the parallel env (SuperSuit concat_vec_envs)")


@dataclass(frozen=True)
class ReferenceConfig:
    """The non-learning optimisation reference (``marl_mec.algos.reference``): grid sizes of its per-slot search."""

    gamma_points: int = param(241, lo=3, hi=100_000, doc="compression ratios searched per user, on [gamma_min, 1]")
    cpu_units: int = param(120, lo=2, hi=10_000, doc="units the UAV CPU is split in (exact allocation by dynamic programming)")
    move_points: int = param(7, lo=2, hi=51, doc="candidate displacements per axis within the robust speed radius")


ALGOS = ("redq", "ma-redq", "ippo", "ppo", "a2c", "reference")  # the learner registry (marl_mec.algos.registry) must list exactly these


@dataclass(frozen=True)
class RunConfig:
    """What a training run does: budget, evaluation, checkpoints, logging, device."""

    algo: str = param("redq", choices=ALGOS, doc="learner (marl_mec.algos.registry)")
    env: str = param("marl_mec", doc="'marl_mec' (the scenario above, single-agent MDP) or a Gymnasium id")
    total_steps: int = param(40000, lo=1, doc="environment steps")
    seed: int = param(0, lo=0, hi=2**31 - 1, doc="run seed")
    eval_every: int = param(5000, lo=1, doc="environment steps between evaluations")
    eval_episodes: int = param(5, lo=1, hi=1000, doc="evaluation episodes")
    eval_seed: int = param(10_000, lo=0, hi=2**31 - 1, doc="first evaluation seed (seeds eval_seed + i)")
    checkpoint_every: int = param(10000, lo=1, doc="environment steps between checkpoints")
    log_every: int = param(1000, lo=1, doc="environment steps between loss logs")
    device: str = param("cpu", choices=("cpu", "cuda", "auto"), doc="torch device")
    threads: int = param(1, lo=0, hi=256, doc="torch threads (0 keeps torch's default)")
    progress: bool = param(True, doc="show a tqdm progress bar")
    num_envs: int = param(1, lo=1, hi=65536, doc="B, scenarios collected together from the batched core per step")
    redq: RedqConfig = field(default_factory=RedqConfig)
    ma_redq: MaRedqConfig = field(default_factory=MaRedqConfig)
    ippo: IppoConfig = field(default_factory=IppoConfig)
    ppo: PpoConfig = field(default_factory=PpoConfig)
    a2c: A2cConfig = field(default_factory=A2cConfig)
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)


@dataclass(frozen=True)
class Config:
    """A scenario and a run, as one YAML file holds them."""

    scenario: ScenarioConfig = field(default_factory=ScenarioConfig)
    run: RunConfig = field(default_factory=RunConfig)

    def with_overrides(self, overrides: Sequence[str] | Mapping[str, Any]) -> Config:
        data = config_to_dict(self)
        _apply_overrides(data, overrides)
        return config_from_dict(data)


# -------------------------------------------------------------------------------------------- load / dump
def _plain(value: Any) -> Any:
    if is_dataclass(value):
        return {f.name: _plain(getattr(value, f.name)) for f in fields(value)}
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


def config_to_dict(cfg: Any) -> dict[str, Any]:
    """Plain dict/list form of a config, as YAML writes it."""
    return _plain(cfg)  # type: ignore[no-any-return]


def config_from_dict(data: Mapping[str, Any] | None) -> Config:
    if data is not None and not isinstance(data, Mapping):
        raise ConfigError(f"config: expected a mapping with keys 'scenario' and 'run', got {type(data).__name__}")
    return _build(Config, data, "")


def parse_overrides(items: Sequence[str]) -> dict[str, Any]:
    """``["scenario.num_users=9", ...]`` -> ``{"scenario.num_users": 9}`` (values read as YAML)."""
    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: expected key=value, e.g. scenario.num_users=9")
        key, _, text = item.partition("=")
        key = key.strip()
        if not key:
            raise ConfigError(f"--set {item!r}: empty key")
        try:
            out[key] = yaml_load(text) if text.strip() else ""
        except yaml.YAMLError as exc:
            raise ConfigError(f"--set {item!r}: value is not valid YAML ({exc})") from None
    return out


_SECTIONS = {"scenario": ScenarioConfig, "run": RunConfig}


def flat_keys(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """A nested config dict as dotted keys (``run.redq.utd_ratio``): what diffs and comparisons of configs use."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, Mapping):
            out |= flat_keys(v, f"{prefix}{k}.")
        else:
            out[prefix + k] = v
    return out


def _resolve_key(key: str) -> list[str]:
    """Dotted path; a bare scenario or run field name is accepted as a shorthand."""
    parts = key.split(".")
    if parts[0] in _SECTIONS:
        return parts
    owners = [s for s, cls in _SECTIONS.items() if parts[0] in {f.name for f in fields(cls)}]
    if len(owners) == 1:
        return [owners[0], *parts]
    sections = {name: hint for name, hint in get_type_hints(RunConfig).items() if is_dataclass(hint)}  # the learners'
    holders = [name for name, hint in sections.items() if parts[0] in {f.name for f in fields(hint)}]
    if len(holders) > 1:
        raise ConfigError(f"{key}: ambiguous, {' and '.join(f'run.{h}.{parts[0]}' for h in holders)} both have it; "
                          "give the dotted key")  # fmt: skip
    if holders:
        return ["run", holders[0], *parts]
    return parts


def _apply_overrides(data: dict[str, Any], overrides: Sequence[str] | Mapping[str, Any]) -> None:
    items = parse_overrides(overrides) if not isinstance(overrides, Mapping) else dict(overrides)
    for key, value in items.items():
        path = _resolve_key(key)
        node: Any = data
        for i, part in enumerate(path[:-1]):
            if part not in node or not isinstance(node[part], dict):
                valid = [k for k, v in node.items() if isinstance(v, dict)] if isinstance(node, dict) else []
                close = difflib.get_close_matches(part, valid, n=3)
                hint = f"; did you mean {', '.join(close)}?" if close else ""
                raise ConfigError(f"{'.'.join(path[: i + 1])}: unknown section{hint} (sections: {', '.join(valid)})")
            node = node[part]
        node[path[-1]] = value  # unknown leaf keys are reported by validation with close matches


def load_config(
    path: str | Path | None = None, overrides: Sequence[str] | Mapping[str, Any] = ()
) -> Config:
    """Read a YAML config (``None``: the paper defaults), apply dotted overrides, validate."""
    data: dict[str, Any] = {}
    if path is not None:
        p = Path(path)
        if not p.is_file():
            raise ConfigError(f"config: no such file {str(p)!r}")
        try:
            loaded = yaml_load(p.read_text())
        except yaml.YAMLError as exc:
            raise ConfigError(f"config {str(p)!r}: not valid YAML ({exc})") from None
        if loaded is None:
            loaded = {}
        if not isinstance(loaded, dict):
            raise ConfigError(f"config {str(p)!r}: expected a mapping with keys 'scenario' and 'run'")
        data = loaded
    base = config_to_dict(config_from_dict(data))
    _apply_overrides(base, overrides)
    return config_from_dict(base)


def scenario_from(config: ScenarioConfig | Config | str | Path | None = None, **overrides: Any) -> ScenarioConfig:
    """A scenario from an object, a YAML path or ``None`` (paper defaults), with keyword overrides."""
    if isinstance(config, Config):
        scenario = config.scenario
    elif isinstance(config, ScenarioConfig):
        scenario = config
    else:
        scenario = load_config(config).scenario
    if not overrides:
        return scenario
    data = config_to_dict(scenario)
    data.update(overrides)
    return _build(ScenarioConfig, data, "scenario.")


def dump_config(cfg: Config) -> str:
    return yaml.safe_dump(config_to_dict(cfg), sort_keys=False)


def describe_fields(obj: Any, prefix: str = "") -> list[tuple[str, Any, str, str, str]]:
    """Rows ``(dotted name, value, unit, allowed range, description [source])`` for display."""
    rows: list[tuple[str, Any, str, str, str]] = []
    for f in fields(obj):
        value = getattr(obj, f.name)
        if is_dataclass(value):
            rows.extend(describe_fields(value, f"{prefix}{f.name}."))
            continue
        meta = f.metadata
        doc = meta.get("doc", "")
        if meta.get("source"):
            doc = f"{doc} [{meta['source']}]" if doc else f"[{meta['source']}]"
        rng = "" if isinstance(value, bool) else _range_text(meta) if (meta.get("choices") or meta.get("lo") is not None or meta.get("hi") is not None) else ""
        rows.append((prefix + f.name, _plain(value), meta.get("unit", ""), rng, doc))
    return rows
