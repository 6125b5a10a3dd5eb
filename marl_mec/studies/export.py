"""Run directories in marl-eval's JSON, the format marl-eval's tools and rliable's plots read and BenchMARL writes
(``create_json``): environment -> task -> algorithm -> ``seed_<s>`` -> ``step_<i>`` -> metrics.

- **environment**: ``marl_mec``.
- **task**: the run's scenario by its name in ``configs/benchmarl/`` where it is one of those tasks' scenarios
  (``paper``, ``users_9``, ``uavs_2``), else ``<scheme>_K<K>_M<M>``.
- **algorithm**: the run's ``run.algo`` (``redq``, ``ma-redq``, ``benchmarl-masac``, ...).
- **steps**: one ``step_<i>`` per row of the run's ``eval.csv`` (its i-th evaluation), with ``step_count`` (environment
  steps) and each metric as a list of one value: the evaluation's mean over the shared evaluation seeds
  (``eval.csv`` keeps the means, not the episodes). ``absolute_metrics``: the final evaluation's values.
- **metrics**: ``return`` (higher is better, marl-eval's usual metric), ``energy_J``, ``deadline_violation_rate``,
  ``outage_rate`` (lower is better).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from marl_mec.config import ConfigError, config_to_dict, configs_dir, scenario_from, yaml_load
from marl_mec.training.recorder import read_eval_csv, read_run_config

ENV_NAME = "marl_mec"
METRICS = {
    "return": "return_mean",
    "energy_J": "energy_J_mean",
    "deadline_violation_rate": "deadline_violation_rate_mean",
    "outage_rate": "outage_rate_mean",
}


def _named_tasks() -> dict[str, dict[str, Any]]:
    """The scenario of each named BenchMARL task (``configs/benchmarl/*.yaml``), as plain data."""
    tasks = {}
    for path in sorted(configs_dir("benchmarl").glob("*.yaml")):
        fields = yaml_load(path.read_text()) or {}
        tasks[path.stem] = config_to_dict(scenario_from(None, **fields))
    return tasks


def task_name(scenario: Any, named: dict[str, dict[str, Any]]) -> str:
    """A scenario's task name: the named task whose scenario it is, else ``<scheme>_K<K>_M<M>``."""
    mine = config_to_dict(scenario)
    for name, sc in named.items():
        if sc == mine:
            return name
    return f"{scenario.scheme}_K{scenario.num_users}_M{scenario.num_uavs}"


def marl_eval_data(run_dirs: Sequence[str | Path]) -> dict[str, Any]:
    """The runs' evaluations in marl-eval's nesting.

    :raises ConfigError: for a directory that is no finished run with evaluations, or two runs of one
        (task, algorithm, seed).
    """
    named = _named_tasks()
    data: dict[str, Any] = {ENV_NAME: {}}
    origin: dict[tuple[str, str, str], Path] = {}
    for d in map(Path, run_dirs):
        cfg = read_run_config(d)
        if not (d / "eval.csv").is_file():
            raise ConfigError(f"{d}: no eval.csv; the run has no evaluation yet")
        rows = read_eval_csv(d / "eval.csv")
        if not rows:
            raise ConfigError(f"{d}: eval.csv has no rows; the run has no evaluation yet")
        key = (task_name(cfg.scenario, named), cfg.run.algo, f"seed_{cfg.run.seed}")
        if key in origin:
            raise ConfigError(
                f"{d} and {origin[key]} are both task {key[0]}, algorithm {key[1]}, {key[2]}; export one of them"
            )
        origin[key] = d
        run: dict[str, Any] = {}
        for i, row in enumerate(rows):
            run[f"step_{i}"] = {"step_count": int(row["step"])} | {
                metric: [float(row[column])] for metric, column in METRICS.items()
            }
        run["absolute_metrics"] = {metric: [float(rows[-1][column])] for metric, column in METRICS.items()}
        data[ENV_NAME].setdefault(key[0], {}).setdefault(key[1], {})[key[2]] = run
    return data


def export_marl_eval(run_dirs: Sequence[str | Path], out: str | Path) -> dict[str, Any]:
    """Write ``out`` (JSON) from the runs; returns the data."""
    data = marl_eval_data(run_dirs)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(data, indent=2) + "\n")
    return data
