"""Typed, frozen, validated configuration: the scenario (docs/model.md) and the run settings.

One YAML file holds both, under the top-level keys ``scenario`` and ``run``. Every field carries its unit, its
allowed range and a one-line description in its metadata, so that validation, ``marl-mec scenario show`` and the
error messages are all read off one declaration.

The package by concern: ``schema`` (the engine and the YAML reader), ``scenario``, ``learners`` (each learner's
section), ``run`` (the run settings), ``loader`` (files, overrides, dumping). Everything public is here.
"""

from marl_mec.config.learners import (
    A2cConfig,
    BenchmarlConfig,
    HybridConfig,
    IppoConfig,
    MaRedqConfig,
    PpoConfig,
    RedqConfig,
    ReferenceConfig,
)
from marl_mec.config.loader import (
    RUN_META,
    Config,
    config_from_dict,
    configs_dir,
    dump_config,
    flat_keys,
    load_config,
    parse_overrides,
    scenario_from,
)
from marl_mec.config.run import ALGOS, RunConfig
from marl_mec.config.scenario import SCHEMES, ScenarioConfig
from marl_mec.config.schema import ConfigError, config_to_dict, describe_fields, param, yaml_load

__all__ = [
    "ConfigError",
    "RUN_META",
    "ScenarioConfig",
    "RedqConfig",
    "MaRedqConfig",
    "A2cConfig",
    "IppoConfig",
    "PpoConfig",
    "ReferenceConfig",
    "BenchmarlConfig",
    "HybridConfig",
    "RunConfig",
    "ALGOS",
    "Config",
    "load_config",
    "parse_overrides",
    "describe_fields",
    "config_to_dict",
    "config_from_dict",
    "configs_dir",
    "dump_config",
    "SCHEMES",
    "scenario_from",
    "flat_keys",
    "yaml_load",
    "param",
]
