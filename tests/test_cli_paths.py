"""The command-line paths a user takes beyond the first run: compare's --no-train, --population, conflicts and
--supersede; evaluate's --jitter, --set and --out; train --seeds for the learners that run one after another."""

from __future__ import annotations

import json

import pytest

from marl_mec.cli import main

SMOKE = ["scenario.num_users=3", "scenario.num_slots=10", "run.total_steps=200", "run.eval_every=100",
         "run.eval_episodes=2", "run.progress=false", "redq.random_steps=60", "redq.batch_size=32",
         "redq.hidden_sizes=32", "redq.num_critics=3", "redq.buffer_size=500", "ppo.batch_size=32", "ppo.n_steps=16",
         "a2c.n_steps=5", "ippo.n_steps=16", "ippo.batch_size=32", "ippo.copies=2", "reference.gamma_points=21",
         "reference.cpu_units=12", "reference.move_points=3"]  # fmt: skip


def sets(items):
    return [x for kv in items for x in ("--set", kv)]


def test_compare_no_train_writes_the_tables_with_every_run_missing(tmp_path, capsys):
    out = tmp_path / "utd"
    assert main(["compare", "utd", "--profile", "smoke", "--out", str(out), "--no-train"]) == 0
    table = (out / "table.md").read_text()
    assert table.count("(**2 missing**)") == 3  # three variants, two seeds each, none trained
    assert {p.name for p in out.iterdir()} >= {"table.md", "table.csv", "curves.png", "curves.pdf"}
    assert not any(out.glob("*_seed*"))  # nothing trained


@pytest.mark.slow  # minutes of training: `pytest -m slow`
def test_compare_with_population_1_then_a_conflict_then_supersede(tmp_path, capsys):
    out = tmp_path / "alg"
    args = ["compare", "algorithms", "--profile", "smoke", "--out", str(out), "--workers", "1"]  # (default: P = 2)
    assert main([*args, "--population", "1"]) == 0
    assert not (out / "populations").exists()  # --population 1: every run alone
    for m in ("redq", "ppo", "a2c"):
        for s in (0, 1):
            assert (out / f"{m}_seed{s}" / "summary.json").is_file()
    before = json.loads((out / "redq_seed0" / "summary.json").read_text())["actor_checksum"]
    other = tmp_path / "base.yaml"
    other.write_text("scenario:\n  jitter_std_m: 3.0\n")  # every run's settings change
    capsys.readouterr()
    assert main([*args, "--config", str(other)]) == 2  # refused, nothing changed
    err = capsys.readouterr().err
    assert "made with other settings" in err and "scenario.jitter_std_m" in err and "--supersede" in err
    assert json.loads((out / "redq_seed0" / "summary.json").read_text())["actor_checksum"] == before
    assert main([*args, "--config", str(other), "--supersede", "--population", "1"]) == 0
    (moved,) = (out / "superseded").iterdir()
    assert json.loads((moved / "redq_seed0" / "summary.json").read_text())["actor_checksum"] == before  # kept
    assert "jitter_std_m: 3.0" in (out / "redq_seed0" / "config.yaml").read_text()


def test_evaluate_jitter_set_and_out(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["train", "--algo", "redq", *sets(SMOKE), "--run-dir", str(run), "--no-baselines"]) == 0
    capsys.readouterr()
    assert (
        main(
            ["evaluate", str(run), "--jitter", "4.5", "--set", "run.eval_seed=777", "--episodes", "2", "--out", "mine"]
        )
        == 0
    )
    printed = json.loads(capsys.readouterr().out)
    saved = json.loads((run / "mine.json").read_text())
    assert saved["summary"] == printed and printed["jitter_std_m"] == 4.5
    assert len(saved["episodes"]) == 2 and (run / "mine.csv").is_file()
    # --set reached the evaluation: other seeds, other numbers than the default seeds'
    assert main(["evaluate", str(run), "--jitter", "4.5", "--episodes", "2", "--out", "default_seeds"]) == 0
    assert json.loads((run / "default_seeds.json").read_text())["summary"]["energy_J_mean"] != printed["energy_J_mean"]
    assert main(["evaluate", str(run), "--jitter", "-1"]) == 2  # out of range: named, exit 2
    assert "jitter_std_m" in capsys.readouterr().err


@pytest.mark.parametrize("algo", ["ppo", "a2c", "ippo", "reference"])
def test_train_seeds_for_the_learners_that_run_one_after_another(tmp_path, algo):
    out = tmp_path / algo
    assert (
        main(["train", "--algo", algo, *sets(SMOKE), "--seeds", "3", "4", "--run-dir", str(out), "--no-baselines"]) == 0
    )
    for s in (3, 4):
        summary = json.loads((out / f"seed_{s}" / "summary.json").read_text())
        assert summary["seed"] == s and summary["algo"] == algo and (out / f"seed_{s}" / "actor.pt").is_file()
    assert not (out / "population").exists()  # not a population: one run after another
