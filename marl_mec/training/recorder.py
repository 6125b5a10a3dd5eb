"""The run directory's files, for every learner and loop: ``config.yaml`` (resolved config, package version, git
revision), TensorBoard events, ``eval.csv``, ``summary.json``, ``actor.pt``, and evaluation on the shared seeds."""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from marl_mec import __version__
from marl_mec.algos.base import Stats, Times
from marl_mec.config import Config, ConfigError, config_from_dict, config_to_dict, dump_config
from marl_mec.evaluation.evaluate import eval_seeds, evaluate_policy, summarise
from marl_mec.training.machine import machine, speed

EVAL_FIELDS = (
    "step",
    "wall_s",
    "cpu_s",
    "return_mean",
    "return_ci95",
    "energy_J_mean",
    "energy_J_ci95",
    "deadline_violation_rate_mean",
    "outage_rate_mean",
    "battery_violation_mean",
)


def git_revision() -> str | None:
    """The checkout's commit when the package runs from one (an editable install), else None."""
    git = shutil.which("git")
    if git is None:
        return None
    try:
        out = subprocess.run(  # noqa: S603 - git itself, a fixed argument list
            [git, "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5, cwd=Path(__file__).resolve().parent
        )
        return (out.stdout.strip() or None) if out.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


def hyperparameter_table(cfg: Config) -> str:
    from marl_mec.config import describe_fields

    rows = describe_fields(cfg.run, "run.") + describe_fields(cfg.scenario, "scenario.")
    return "|parameter|value|\n|-|-|\n" + "\n".join(f"|{name}|{json.dumps(value)}|" for name, value, *_ in rows)


class Recorder:
    """The run directory's files, for every learner and loop: ``config.yaml``, TensorBoard, ``eval.csv``,
    ``summary.json``, and evaluation on the shared seeds.

    :param cfg: the resolved configuration.
    :param run_dir: the run directory.
    :param purge_step: on resume, TensorBoard events after this step are dropped (they are written again).
    """

    def __init__(self, cfg: Config, run_dir: Path, purge_step: int | None = None) -> None:
        from torch.utils.tensorboard import SummaryWriter

        self.cfg, self.run_dir = cfg, run_dir
        run_dir.mkdir(parents=True, exist_ok=True)
        meta = {"version": __version__, "git_revision": git_revision()}
        atomic_write(run_dir / "config.yaml", dump_config(cfg, meta))
        self.writer = SummaryWriter(str(run_dir), purge_step=purge_step)
        if purge_step is None:
            self.writer.add_text("hyperparameters", hyperparameter_table(cfg))

    def stats(self, stats: Stats, step: int) -> None:
        """Log a learner's named statistics as they come (``losses/...``, ``charts/...``)."""
        for name, value in stats.items():
            self.writer.add_scalar(name, float(value), step)

    def episodes(self, returns: list[float], totals: list[dict[str, float]], step: int) -> None:
        """Training episodes that ended at ``step`` (their mean when several ended together)."""
        if not returns:
            return
        self.writer.add_scalar("charts/episodic_return", float(np.mean(returns)), step)
        for key, tag in (
            ("energy_J", "episodic_energy_J"),
            ("outage_rate", "outage_rate"),
            ("deadline_violation_rate", "deadline_violation_rate"),
        ):
            vals = [t[key] for t in totals if key in t]
            if vals:
                self.writer.add_scalar(f"charts/{tag}", float(np.mean(vals)), step)

    def evaluate(
        self, policy: Any, make_env: Callable[[], gym.Env], rows: list[dict[str, float]], step: int, times: Times
    ) -> dict[str, float]:
        """Evaluate ``policy`` deterministically on seeds ``eval_seed + i``; append the row, write ``eval.csv``."""
        summ = summarise(evaluate_policy(make_env, policy, eval_seeds(self.cfg)))
        rows.append({"step": step} | dict(times) | summ)
        self.writer.add_scalar("eval/return", summ["return_mean"], step)
        if "energy_J_mean" in summ:
            self.writer.add_scalar("eval/energy_J", summ["energy_J_mean"], step)
            self.writer.add_scalar("eval/outage_rate", summ["outage_rate_mean"], step)
            self.writer.add_scalar("eval/deadline_violation_rate", summ["deadline_violation_rate_mean"], step)
        lines = [",".join(EVAL_FIELDS)] + [",".join(_fmt(r.get(k, float("nan"))) for k in EVAL_FIELDS) for r in rows]
        atomic_write(self.run_dir / "eval.csv", "\n".join(lines) + "\n")
        return summ

    def export(self, policy_file: dict[str, Any]) -> None:
        """The trained policy as weights-only data (``actor.pt``)."""
        torch.save(policy_file | {"config": config_to_dict(self.cfg)}, self.run_dir / "actor.pt")

    def summary(self, fields: dict[str, Any], rows: list[dict[str, float]]) -> dict[str, Any]:
        """``summary.json``: the run's facts and its final evaluation."""
        cfg = self.cfg
        final = rows[-1] if rows else {}
        summary = {
            "algo": cfg.run.algo,
            "env": cfg.run.env,
            "scheme": cfg.scenario.scheme,
            "num_users": cfg.scenario.num_users,
            "seed": cfg.run.seed,
            "num_envs": cfg.run.num_envs,
            "eval_episodes": cfg.run.eval_episodes,
        } | fields
        summary |= {k: v for k, v in final.items() if k not in ("step", "wall_s", "cpu_s", "episodes")}
        # what its core-seconds were worth: machines of one CPU model name differ (machine.speed)
        summary["machine"] = machine() | {"speed": speed()}
        atomic_write(self.run_dir / "summary.json", json.dumps(summary, indent=2) + "\n")
        return summary

    def close(self) -> None:
        self.writer.flush()
        self.writer.close()


def _fmt(x: Any) -> str:
    return f"{x:.10g}" if isinstance(x, float) else str(x)


def atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def read_run_config(run_dir: str | Path) -> Config:
    """A run directory's configuration, from its ``config.yaml``.

    :raises ConfigError: when there is none or it does not validate.
    """
    from marl_mec.config import RUN_META, yaml_load

    path = Path(run_dir) / "config.yaml"
    if not path.is_file():
        raise ConfigError(f"{run_dir}: no config.yaml; is this a run directory?")
    data = yaml_load(path.read_text())
    data.pop(RUN_META, None)
    return config_from_dict(data)


CLOCK_FIELDS = ("wall_s", "cpu_s")  # the seconds an evaluation row records: equal runs differ in nothing else


def read_eval_csv(path: str | Path, clocks: bool = True) -> list[dict[str, float]]:
    """``eval.csv``'s rows as numbers; with ``clocks=False`` less their seconds (``CLOCK_FIELDS``), to compare
    runs that should be equal."""
    with open(path, newline="") as f:
        rows = [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]
    return rows if clocks else [{k: v for k, v in r.items() if k not in CLOCK_FIELDS} for r in rows]
