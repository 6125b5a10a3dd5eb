"""Scenario configuration: defaults, loading, overrides and every kind of invalid value, through the CLI."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

from marl_mec.cli import main
from marl_mec.config import Config, ConfigError, ScenarioConfig, load_config

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "configs" / "paper.yaml"


def test_paper_yaml_spells_out_every_default():
    assert load_config(PAPER) == Config()
    text = PAPER.read_text()
    from dataclasses import fields

    for f in fields(ScenarioConfig):
        assert f"\n  {f.name}:" in text, f.name


def test_defaults_are_the_papers():
    s = ScenarioConfig()
    assert s.num_users == 15 and s.num_slots == 50 and s.slot_s == 1.5 and s.max_speed_mps == 20
    assert s.task_bits_range == (1e6, 2.5e6) and s.task_density_range == (700, 1000)
    assert s.bandwidth_hz == 30e6 and s.uav_battery_j == 20000 and s.rho_trj == 0.1
    assert s.uav_start_m == ((0, 0, 150),) and s.bs_position_m == (500, 500, 0)


def test_overrides_dotted_and_shorthand():
    cfg = load_config(
        PAPER, ["scenario.num_users=9", "jitter_std_m=3", "run.redq.utd_ratio=5", "task_bits_range=[1e6, 1.25e6]"]
    )
    assert cfg.scenario.num_users == 9 and cfg.scenario.jitter_std_m == 3.0
    assert cfg.run.redq.utd_ratio == 5 and cfg.scenario.task_bits_range == (1e6, 1.25e6)
    assert cfg.with_overrides({"scenario.scheme": "untreated"}).scenario.scheme == "untreated"


def test_config_is_frozen():
    with pytest.raises(AttributeError):
        ScenarioConfig().num_users = 3  # type: ignore[misc]


INVALID = [
    ("scenario:\n  num_user: 15\n", ["scenario.num_user", "unknown key", "scenario.num_users"]),
    ("scenario:\n  num_users: -3\n", ["scenario.num_users", "-3", "[1, 1000]"]),
    ("scenario:\n  num_users: 2.5\n", ["scenario.num_users", "integer"]),
    ("scenario:\n  gamma_min: 0\n", ["scenario.gamma_min", "(0, 1]"]),
    ("scenario:\n  gamma_min: 1.5\n", ["scenario.gamma_min", "1.5", "(0, 1]"]),
    ("scenario:\n  task_bits_range: [2.5e6, 1e6]\n", ["scenario.task_bits_range", "reversed"]),
    ("scenario:\n  task_density_range: [700, 700]\n", ["scenario.task_density_range", "empty"]),
    ("scenario:\n  altitude_m: [200, 100]\n", ["scenario.altitude_m", "reversed"]),
    ("scenario:\n  altitude_m: [150, 150]\n", ["scenario.altitude_m", "low < high"]),
    ("scenario:\n  uav_start_m: [[600, 0, 150]]\n", ["scenario.uav_start_m[0][0]", "600", "[0, 500]"]),
    ("scenario:\n  uav_start_m: [[0, 0, 50]]\n", ["scenario.uav_start_m[0][2]", "[100, 200]"]),
    ("scenario:\n  rho_trj: 1.0\n", ["scenario.rho_trj", "(0, 1)"]),
    ("scenario:\n  rho_trj: 0\n", ["scenario.rho_trj", "(0, 1)"]),
    ("scenario:\n  scheme: robst\n", ["scenario.scheme", "robst", "robust"]),
    ("scenario:\n  slot_s: -1.5\n", ["scenario.slot_s", "(0, inf)"]),
    ("scenario:\n  num_slots: 0\n", ["scenario.num_slots", "[1, "]),
    ("scenario:\n  randomize_layout: 1\n", ["scenario.randomize_layout", "true or false"]),
    ("scenario:\n  bandwidth_hz: fast\n", ["scenario.bandwidth_hz", "'fast'"]),
    ("scenario:\n  bs_position_m: [500, 500]\n", ["scenario.bs_position_m", "[x, y, z]"]),
    ("scenario:\n  jitter_std_m: .nan\n", ["scenario.jitter_std_m", "finite"]),
    ("scenari:\n  num_users: 3\n", ["scenari", "unknown key", "scenario"]),
    ("run:\n  redq:\n    discount: 1.5\n", ["run.redq.discount", "[0, 1]"]),
    ("- 1\n- 2\n", ["expected a mapping"]),
    ("scenario: [1, 2\n", ["not valid YAML"]),
]


@pytest.mark.parametrize("text,needles", INVALID)
def test_invalid_config_rejected_by_cli(tmp_path, capsys, text, needles):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    assert main(["scenario", "check", str(path)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in err, (needle, err)


@pytest.mark.parametrize(
    "override,needle",
    [
        ("scenario.num_users=0", "scenario.num_users: 0 is out of range"),
        ("scenario.bogus=1", "scenario.bogus: unknown key"),
        ("scenari.num_users=3", "scenari: unknown section"),
        ("num_users", "expected key=value"),
    ],
)
def test_invalid_override_rejected(capsys, override, needle):
    assert main(["scenario", "show", str(PAPER), "--set", override]) == 2
    assert needle in capsys.readouterr().err


def test_missing_file_is_a_user_error(capsys):
    assert main(["scenario", "check", "nope.yaml"]) == 2
    assert "no such file" in capsys.readouterr().err


def test_cli_subprocess_exit_codes(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("scenario:\n  gamma_min: 2\n")
    p = subprocess.run(
        [sys.executable, "-m", "marl_mec.cli", "scenario", "check", str(bad)], capture_output=True, text=True
    )
    assert p.returncode == 2 and "scenario.gamma_min" in p.stderr and "Traceback" not in p.stderr
    ok = subprocess.run(
        [sys.executable, "-m", "marl_mec.cli", "scenario", "check", str(PAPER)], capture_output=True, text=True
    )
    assert ok.returncode == 0
    v = subprocess.run([sys.executable, "-m", "marl_mec.cli", "--version"], capture_output=True, text=True)
    assert v.returncode == 0 and "marl-mec" in v.stdout


def test_scenario_show_prints_units(capsys):
    assert main(["scenario", "show", "--set", "scenario.num_users=9"]) == 0
    out = capsys.readouterr().out
    assert "scenario.bandwidth_hz" in out and "Hz" in out and re.search(r"^scenario\.num_users +9 ", out, re.M)


def test_configerror_is_a_valueerror():
    assert issubclass(ConfigError, ValueError)


def test_a_run_config_yaml_trains_again_as_it_is(tmp_path):
    """A run directory's config.yaml (the resolved settings, then its provenance block) is a config file: the loader
    reads it to the run's settings, with overrides on top, as ``marl-mec train RUN/config.yaml --seed 3`` needs."""
    from marl_mec.config import dump_config
    from marl_mec.training.recorder import read_run_config

    run = Path(__file__).resolve().parents[1] / "reports" / "figures" / "runs" / "a2c_K17_eps2_Ddefault_seed1"
    committed = load_config(run / "config.yaml")
    assert committed == read_run_config(run) and committed.scenario.num_users == 17 and committed.run.algo == "a2c"
    assert load_config(run / "config.yaml", ["run.seed=3"]).run.seed == 3
    cfg = load_config(None, ["scenario.num_users=9"])
    path = tmp_path / "config.yaml"
    path.write_text(dump_config(cfg, {"version": "0.0.0", "git_revision": "abc"}))
    assert "meta:" in path.read_text() and load_config(path) == cfg
    path.write_text(dump_config(cfg) + "metadata: {}\n")  # only the provenance block is skipped
    with pytest.raises(ConfigError, match="metadata"):
        load_config(path)
