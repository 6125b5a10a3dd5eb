"""A configuration file: a scenario and a run under the keys ``scenario`` and ``run``; loading with ``--set``
overrides, dumping, and scenarios from objects, paths or keywords."""

from __future__ import annotations

import difflib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Any, get_type_hints

import yaml

from marl_mec.config.run import RunConfig
from marl_mec.config.scenario import ScenarioConfig
from marl_mec.config.schema import ConfigError, build_dataclass, config_to_dict, yaml_load


@dataclass(frozen=True)
class Config:
    """A scenario and a run, as one YAML file holds them."""

    scenario: ScenarioConfig = field(default_factory=ScenarioConfig)
    run: RunConfig = field(default_factory=RunConfig)

    def with_overrides(self, overrides: Sequence[str] | Mapping[str, Any]) -> Config:
        data = config_to_dict(self)
        _apply_overrides(data, overrides)
        return config_from_dict(data)


def config_from_dict(data: Mapping[str, Any] | None) -> Config:
    if data is not None and not isinstance(data, Mapping):
        raise ConfigError(f"config: expected a mapping with keys 'scenario' and 'run', got {type(data).__name__}")
    return build_dataclass(Config, data, "")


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
        raise ConfigError(
            f"{key}: ambiguous, {' and '.join(f'run.{h}.{parts[0]}' for h in holders)} both have it; "
            "give the dotted key"
        )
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


RUN_META = "meta"  # the key of config.yaml's provenance block (dump_config)


def load_config(path: str | Path | None = None, overrides: Sequence[str] | Mapping[str, Any] = ()) -> Config:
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
        # a run's config.yaml trains again as it is: its provenance block is a record, not a setting
        data = {k: v for k, v in loaded.items() if k != RUN_META}
    base = config_to_dict(config_from_dict(data))
    _apply_overrides(base, overrides)
    return config_from_dict(base)


def scenario_from(config: ScenarioConfig | Config | str | Path | None = None, **overrides: Any) -> ScenarioConfig:
    """A scenario from an object, a YAML path or ``None`` (paper defaults), with keyword overrides.

    :raises TypeError: for a keyword that is no scenario field, worded as Python words an unexpected keyword
        argument (tools such as TorchRL's ``GymEnv`` probe constructors for optional keywords this way).
    :raises ConfigError: for a value out of its range.
    """
    names = [f.name for f in fields(ScenarioConfig)]
    unknown = [k for k in overrides if k not in names]
    if unknown:
        hint = difflib.get_close_matches(unknown[0], names, n=1)
        raise TypeError(
            f"got an unexpected keyword argument '{unknown[0]}': not a scenario field"
            + (f" (did you mean '{hint[0]}'?)" if hint else "")
            + f"; valid keys: {', '.join(names)}"
        )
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
    return build_dataclass(ScenarioConfig, data, "scenario.")


def configs_dir(name: str) -> Path:
    """``configs/<name>`` of this checkout (the package installed from a checkout), else of the working directory
    (an installed wheel run from a clone): where named study files and BenchMARL task configs live."""
    here = Path(__file__).resolve().parents[2] / "configs" / name
    return here if here.is_dir() else Path.cwd() / "configs" / name


def dump_config(cfg: Config, meta: Mapping[str, Any] | None = None) -> str:
    """``cfg`` as YAML, with the provenance block ``meta`` (package version, git revision) after it when given; the
    loaders skip that block, so a run's ``config.yaml`` is a config to train from."""
    text = yaml.safe_dump(config_to_dict(cfg), sort_keys=False)
    return text + (yaml.safe_dump({RUN_META: dict(meta)}, sort_keys=False) if meta is not None else "")
