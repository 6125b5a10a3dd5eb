"""What a run is made of, resolved from its config: the env it evaluates on, the batched core it collects from
(with a population's per-member rows), the settings that depend on the device, and what members of a population
must share."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import fields, is_dataclass, replace
from typing import Any

import gymnasium as gym

from marl_mec.algos.precision import compile_blocker, resolve_device, resolve_precision
from marl_mec.algos.registry import algo_spec
from marl_mec.config import Config, ConfigError, config_to_dict, flat_keys
from marl_mec.training.collect import CoreCollector, GymCollector, SlotSolvingCollector


def make_env(cfg: Config, observation: str | None = None) -> gym.Env:
    """The evaluation env: the scenario's single-agent MDP (observing what ``run.algo`` learns from, or
    ``observation``), or any Gymnasium id."""
    from marl_mec.envs import MecEnv  # also registers the marl_mec/* Gymnasium ids

    if cfg.run.env == "marl_mec":
        return MecEnv(cfg.scenario, observation=observation or algo_spec(cfg.run.algo).observation)
    try:
        return gym.make(cfg.run.env)
    except gym.error.Error as exc:
        raise ConfigError(f"run.env: {cfg.run.env!r} is not 'marl_mec' nor a registered Gymnasium id ({exc})") from None


def make_collector(cfg: Config, members: Sequence[Config] | None = None) -> CoreCollector | GymCollector:
    """The training env: ``run.num_envs`` scenarios of the batched core per member (``members``: a population's
    configs, each member's rows carrying its own scenario values), or a Gymnasium id as a batch of one."""
    from marl_mec.envs import MecVectorEnv

    run = cfg.run
    members = list(members or [cfg])
    if run.env == "marl_mec":
        rows = [m.scenario for m in members for _ in range(run.num_envs)]
        env = MecVectorEnv(len(rows), cfg.scenario, observation=algo_spec(run.algo).observation, rows=rows)
        if algo_spec(run.algo).solves_slots:
            from marl_mec.algos.reference import ReferencePolicy

            solvers: dict[
                str, ReferencePolicy
            ] = {}  # one solver per distinct scenario (a population's members may differ in row values)
            for m in members:
                solvers.setdefault(repr(m.scenario), ReferencePolicy(m.scenario, m.run.reference))
            per_row = [m for m in members for _ in range(run.num_envs)]
            return SlotSolvingCollector(
                env, [solvers[repr(m.scenario)] for m in per_row], [m.run.hybrid.residual_scale for m in per_row]
            )
        return CoreCollector(env)
    if run.num_envs != 1 or len(members) != 1:
        raise ConfigError(
            f"run.env: {run.env!r} is collected one env at a time (run.num_envs {run.num_envs}, "
            f"{len(members)} members); populations and num_envs > 1 need run.env: marl_mec (the batched core)"
        )
    return GymCollector(make_env(cfg))


def population_key(cfg: Config) -> dict[str, Any]:
    """What members of one population share: everything but the run seed and the scenario's per-row values
    (``MecCore``'s ``ROW_FIELDS``: scheme, jitter, task ranges, layout)."""
    from marl_mec.envs.core import ROW_FIELDS

    flat = flat_keys(config_to_dict(cfg))
    return {k: v for k, v in flat.items() if k != "run.seed" and k.removeprefix("scenario.") not in ROW_FIELDS}


def check_population(cfgs: Sequence[Config]) -> None:
    """Members of one population must share ``population_key``; a ``ConfigError`` names the fields that differ."""
    from marl_mec.envs.core import ROW_FIELDS

    first = population_key(cfgs[0])
    for i, c in enumerate(cfgs[1:], start=1):
        diff = sorted(k for k, v in population_key(c).items() if first.get(k) != v)
        if diff:
            raise ConfigError(
                f"population: member {i} differs from member 0 in {', '.join(diff)}; members may differ "
                f"only in run.seed and scenario.{{{', '.join(ROW_FIELDS)}}}"
            )


def resolve_run(cfg: Config) -> Config:
    """The config with its device-dependent choices made: ``precision: auto`` of the learner sections resolved
    for ``run.device`` (``marl_mec.algos.precision``), and ``compile: true`` checked against what the machine has.
    The run's ``config.yaml`` records this one."""
    device = resolve_device(cfg.run.device)
    learner_section = algo_spec(cfg.run.algo).section
    sections: dict[str, Any] = {}
    for f in fields(cfg.run):  # every learner section that has a precision
        section = getattr(cfg.run, f.name)
        if is_dataclass(section) and not isinstance(section, type) and hasattr(section, "precision"):
            sections[f.name] = replace(section, precision=resolve_precision(section.precision, device))
        if f.name == learner_section and getattr(section, "compile", False) and (why := compile_blocker(device)):
            raise ConfigError(f"run.{f.name}.compile: true, but {why}; set it false")
    return replace(cfg, run=replace(cfg.run, **sections))
