"""``marl-mec reproduce``: every figure of the paper from one command (smoke profile), resumable, with its CSVs
and headline; a failed run reported and retried once; the Ray Tune backend (when the extra is installed)."""

from __future__ import annotations

import csv
import importlib.util
import json
from pathlib import Path

import pytest

from marl_mec.cli import main
from marl_mec.config import yaml_load
from marl_mec.studies.jobs import Job, finished, run_jobs

FILES = ["convergence", "users", "energy_vs_jitter", "outage_vs_jitter", "task_size", "trajectory"]


def test_reproduce_all_smoke_writes_every_figure_and_resumes(tmp_path, capsys):
    out = tmp_path / "rep"
    assert main(["reproduce", "all", "--profile", "smoke", "--out", str(out), "--workers", "2"]) == 0
    text = capsys.readouterr().out
    for name in FILES:
        for suffix in (".png", ".pdf"):
            assert (out / f"{name}{suffix}").stat().st_size > 3000, name
        assert (out / f"{name}.csv").is_file()
    head = (out / "headline.md").read_text()
    assert head == text.strip() + "\n" or head.strip() in text
    for claim in (
        "REDQ uses less energy than PPO, K = 3 (paper: K = 15)",
        "than A2C, K = 4 (paper: K = 17)",
        "REDQ < PPO < A2C at every K",
        "random move is the worst",
        "compression saves more",
        "than random move, D in [1.5, 1.75] Mbit",
        "proposed outage < 10%",
        "untreated outage rises",
        "conventional (no jitter) slightly below",
    ):
        assert claim in head, claim
    assert "ratio to reference" in head and "| users | PPO |" in head
    users = list(csv.DictReader((out / "users.csv").open()))
    assert {r["method"] for r in users} == {
        *("redq", "ppo", "a2c", "random_move", "no_compression", "reference"),
        *("reference_random_move", "reference_no_compression"),  # each scheme's optimiser, drawn dotted
    }
    assert all(float(r["ratio_to_reference"]) > 0 for r in users)
    assert all(int(r["seeds"]) == 2 for r in users if not r["method"].startswith("reference"))
    for r in users:  # the statistics columns: bootstrap interval over seeds around the mean, per-seed values
        lo, mean, hi = float(r["energy_J_ci_lo"]), float(r["energy_J_mean"]), float(r["energy_J_ci_hi"])
        assert lo <= mean <= hi and len(r["energy_J_per_seed"].split()) == int(r["seeds"])
    assert "P(A<B)" in head and "bootstrap" in head
    # The optimiser runs under every scheme at every point (one run), and each row is divided by its own scheme's.
    for scheme in ("random_move", "no_compression", "untreated", "conventional"):
        refs = sorted((out / "runs").glob(f"reference_{scheme}_K*_seed0"))
        assert refs, scheme
        for d in refs:
            cfg = yaml_load((d / "config.yaml").read_text())
            assert cfg["scenario"]["scheme"] == scheme and cfg["run"]["algo"] == "reference"
    for r in users:
        scheme = r["method"].removeprefix("reference_")  # a scheme's optimiser is its own scheme's reference
        if scheme not in ("random_move", "no_compression"):  # the paper's problem: its own reference is the robust one
            assert r["scheme_reference_energy_J"] == r["reference_energy_J"]
            continue
        run = out / "runs" / f"reference_{scheme}_K{r['users']}_eps2_Ddefault_seed0"
        own = json.loads((run / "summary.json").read_text())["energy_J_mean"]
        assert float(r["scheme_reference_energy_J"]) == pytest.approx(own)
        assert float(r["ratio_to_scheme_reference"]) == pytest.approx(float(r["energy_J_mean"]) / own)
    assert "claims by the optimiser" in head and "random move costs more than a planned flight at every K" in head
    assert "to its scheme's reference" in head
    sweep = list(csv.DictReader((out / "sweep.csv").open()))
    assert {r["algo"] for r in sweep} == {"ppo", "a2c"} and sum(r["chosen"] == "True" for r in sweep) == 2
    tuned = json.loads((out / "tuned.json").read_text())
    assert set(tuned) == {"ppo", "a2c"}
    # Every run directory has the common layout; evaluation seeds are the shared ones, not the sweep's.
    runs = sorted((out / "runs").iterdir())
    assert all((r / "summary.json").is_file() and (r / "eval.csv").is_file() for r in runs)
    # Resumable: a second call trains nothing (summaries untouched) and writes the same tables.
    stamps = {r: (r / "summary.json").stat().st_mtime_ns for r in runs}
    before = (out / "users.csv").read_text()
    assert main(["reproduce", "users", "--profile", "smoke", "--out", str(out)]) == 0
    assert {r: (r / "summary.json").stat().st_mtime_ns for r in runs} == stamps
    assert (out / "users.csv").read_text() == before


def test_a_failing_run_is_reported_retried_once_and_the_others_go_on(tmp_path, capsys):
    ok = Job(
        str(tmp_path / "ok"),
        ("scenario.num_users=2", "scenario.num_slots=4", "run.algo=reference", "run.eval_episodes=1"),
    )
    bad = Job(str(tmp_path / "bad"), ("scenario.num_users=0",))
    failed = run_jobs([bad, ok], workers=2)
    assert failed == [bad] and finished(ok) and not Path(bad.run_dir).exists()
    captured = capsys.readouterr()
    err = captured.out + captured.err  # tqdm.write prints beside the bar
    assert err.count("bad: failed") == 2 and "retrying" in err and "giving up" in err and "num_users" in err


def test_bad_figure_and_address_without_ray_are_usage_errors(tmp_path, capsys):
    assert main(["reproduce", "fig9", "--out", str(tmp_path / "out")]) == 2
    assert "'fig9' is not one of convergence" in capsys.readouterr().err and not (tmp_path / "out").exists()
    assert main(["reproduce", "users", "--ray-address", "auto", "--out", str(tmp_path)]) == 2
    assert "--ray-address" in capsys.readouterr().err


@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="the ray[tune] extra is not installed")
def test_ray_backend_gives_the_local_results(tmp_path):
    """The same runs as Ray Tune trials write the same run directories with the same numbers."""
    overrides = (
        "scenario.num_users=2",
        "scenario.num_slots=6",
        "run.total_steps=60",
        "run.eval_every=60",
        "run.eval_episodes=2",
        "redq.random_steps=20",
        "redq.utd_ratio=1",
        "redq.batch_size=16",
        "redq.hidden_sizes=16",
        "redq.num_critics=2",
        "redq.buffer_size=100",
    )
    local = [Job(str(tmp_path / "local" / f"s{s}"), (*overrides, f"run.seed={s}")) for s in range(2)]
    ray = [Job(str(tmp_path / "ray" / f"s{s}"), (*overrides, f"run.seed={s}")) for s in range(2)]
    bad = Job(str(tmp_path / "ray" / "bad"), ("scenario.num_users=0",))
    assert run_jobs(local, workers=1, population=1) == []
    assert run_jobs([*ray, bad], backend="ray", population=1) == [bad]
    # A population is one Ray trial, with the numbers of the same population run locally.
    pop_local = [j._replace(run_dir=j.run_dir.replace("local", "pop_local")) for j in local]
    pop_ray = [j._replace(run_dir=j.run_dir.replace("local", "pop_ray")) for j in local]
    assert run_jobs(pop_local, workers=1, population=2) == [] and run_jobs(pop_ray, backend="ray", population=2) == []
    assert (tmp_path / "pop_ray" / "populations").is_dir()
    for a, b in zip(pop_local, pop_ray, strict=True):
        sa, sb = (json.loads((Path(j.run_dir) / "summary.json").read_text()) for j in (a, b))
        assert sa["population"] == 2 and sa["actor_checksum"] == sb["actor_checksum"]
    for a, b in zip(local, ray, strict=True):
        sa, sb = (json.loads((Path(j.run_dir) / "summary.json").read_text()) for j in (a, b))
        assert sa["energy_J_mean"] == sb["energy_J_mean"] and sa["actor_checksum"] == sb["actor_checksum"]
        assert sorted(p.name for p in Path(a.run_dir).iterdir() if not p.name.startswith("events")) == sorted(
            p.name for p in Path(b.run_dir).iterdir() if not p.name.startswith("events")
        )


def test_a_new_figure_is_a_yaml_file(tmp_path, capsys):
    """A figure written as a file in a temporary directory, reproduced at smoke size from the CLI."""
    fig = tmp_path / "outage-vs-users.yaml"
    fig.write_text(
        "description: outage against K\nplot: lines\nx: users\nmethods: [untreated]\n"
        "xlabel: number of users K\npanels:\n  - {name: outage_users, title: outage vs users, y: outage_rate,"
        " ylabel: outage probability, reference: false}\n"
    )
    out = tmp_path / "rep"
    assert main(["reproduce", str(fig), "--profile", "smoke", "--out", str(out), "--workers", "2"]) == 0
    for suffix in (".png", ".pdf"):
        assert (out / f"outage_users{suffix}").stat().st_size > 3000
    rows = list(csv.DictReader((out / "outage_users.csv").open()))
    assert {(r["method"], r["users"]) for r in rows} == {("untreated", "3"), ("untreated", "4")}
    assert all(0.0 <= float(r["outage_rate"]) <= 1.0 for r in rows)
    assert "| outage-vs-users | untreated jitter | 2 |" in (out / "headline.md").read_text()
    assert not (out / "sweep.csv").exists()  # no swept learner among its methods: no sweep


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("plot: lines\nx: users\nmethods: [redq]\npanels: [{name: a}]\ncolour: red\n", "colour: unknown key"),
        ("plot: lines\nx: users\nmethods: [redq]\npanels: [{name: a, y: energy}]\n", "y: 'energy' is not allowed"),
        ("plot: lines\nx: none\nmethods: [redq]\npanels: [{name: a}]\n", "x: 'none' for plot 'lines'"),
        ("plot: lines\nx: users\nmethods: [redq, sac]\npanels: [{name: a}]\n", "method 'sac' is not one of"),
    ],
)
def test_a_bad_figure_file_is_a_named_error(tmp_path, capsys, text, message):
    fig = tmp_path / "bad.yaml"
    fig.write_text(text)
    assert main(["reproduce", str(fig), "--out", str(tmp_path / "out")]) == 2
    assert message in capsys.readouterr().err and not (tmp_path / "out").exists()


def test_a_profile_file_out_of_range_is_a_named_error(tmp_path, capsys):
    prof = tmp_path / "tiny.yaml"
    prof.write_text("compare:\n  seeds: 0\n")
    assert main(["compare", "formulations", "--profile", str(prof), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "compare.seeds: 0 is out of range; allowed [1, 100]" in err and not (tmp_path / "out").exists()


def test_no_train_draws_the_finished_runs_and_trains_nothing(tmp_path, capsys):
    # A campaign between its stages: the references finished, every learner still to train.
    out = tmp_path / "rep"
    assert main(["reproduce", "users", "--profile", "smoke", "--out", str(out), "--only", "reference"]) == 0
    runs = sorted(p.name for p in (out / "runs").iterdir())
    assert runs and all(r.startswith("reference") for r in runs)
    (out / "users.csv").unlink()
    assert main(["reproduce", "users", "--profile", "smoke", "--out", str(out), "--no-train"]) == 0
    assert sorted(p.name for p in (out / "runs").iterdir()) == runs and not (out / "sweep").exists()
    said = capsys.readouterr().err.splitlines()[-1]  # names only what it wrote: no sweep ran, so no sweep.csv
    assert said.startswith("figures (PNG, PDF), their CSVs and headline.md") and not (out / "sweep.csv").exists()
    rows = {r["method"]: r for r in csv.DictReader((out / "users.csv").open())}
    assert float(rows["reference"]["energy_J_mean"]) > 0
    assert int(rows["redq"]["seeds"]) == 0 and int(rows["ppo"]["seeds"]) == 0  # drawn as missing, not trained
    assert "n/a" in (out / "headline.md").read_text()
    capsys.readouterr()
    assert main(["reproduce", "uavs", "--profile", "smoke", "--out", str(tmp_path / "uavs"), "--no-train"]) == 0
    printed = capsys.readouterr().out
    assert "], 1 seed  " in printed and "1 seeds" not in printed  # the references: one run each
    assert not (tmp_path / "uavs" / "uavs").exists() and (tmp_path / "uavs" / "uavs.csv").is_file()
