"""``--plan``: every run of a batch classified as the batch would (reuse, resume, train, conflict), packed as the
batch packs it and costed from a measurement on this machine, with nothing trained or written."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

from marl_mec.cli.main import main
from marl_mec.config import configs_dir
from marl_mec.studies.compare import compare_jobs
from marl_mec.studies.plan import plan_batch
from marl_mec.studies.units import job_config, plan
from marl_mec.training.run import train


def _status(result, run_dir: Path) -> str:
    return next(r.status for r in result["jobs"] if Path(r.job.run_dir) == run_dir)


def _comparison(tmp_path: Path, **settings: str) -> Path:
    """A comparison file of REDQ variants, each named with its settings (a YAML list's inside)."""
    spec = tmp_path / "budgets.yaml"
    lines = [f"  {name}: {{label: {name}, algo: redq, settings: [{items}]}}" for name, items in settings.items()]
    spec.write_text("variants:\n" + "\n".join(lines) + "\n")
    return spec


def test_plan_of_compare_smoke_trains_nothing_and_costs_every_run(tmp_path, capsys):
    out = tmp_path / "batch"
    assert (
        main(
            [
                "compare",
                "formulations",
                "algorithms",
                "--profile",
                "smoke",
                "--out",
                str(out),
                "--workers",
                "2",
                "--plan",
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert not out.exists()  # nothing trained, nothing written
    jobs, _ = compare_jobs(["formulations", "algorithms"], "smoke", None, out, None)
    assert len(jobs) == 10  # REDQ is shared by the two comparisons: 5 learners x 2 seeds
    for d in jobs:
        assert str(Path(d).relative_to(out)) in text
    assert "0 reuse, 0 resume, 10 train, 0 conflict" in text
    assert "projected:" in text and "core-hours" in text
    # the two REDQ seeds (and the two MA-REDQ seeds) are packed as the batch would pack them
    units = plan(list(jobs.values()), out, 2, None)
    assert text.count("[population ") == sum(len(u.jobs) for u in units if u.population_dir)


def test_plan_classifies_finished_interrupted_and_conflicting_runs(tmp_path):
    out = tmp_path / "batch"
    jobs, dirs = compare_jobs(["algorithms"], "smoke", None, out, None)
    redq0, redq1, ppo0 = (Path(dirs[k]) for k in (("redq", 0), ("redq", 1), ("ppo", 0)))
    job = jobs[str(redq0)]
    train(job_config(job), redq0)  # finished with the job's settings: reused
    redq1.mkdir(parents=True)  # a run made with other settings (seed 0's config in seed 1's place): a conflict
    shutil.copy(redq0 / "config.yaml", redq1 / "config.yaml")
    result = plan_batch(list(jobs.values()), out, 1, 1)
    assert _status(result, redq0) == "reuse"
    assert _status(result, redq1) == "conflict"
    assert _status(result, ppo0) == "train"
    by_dir = {Path(r.job.run_dir): r for r in result["jobs"]}
    assert by_dir[redq0].cost_s == 0 and by_dir[redq0].steps_left == 0
    assert by_dir[ppo0].cost_s > 0 and by_dir[ppo0].steps_left == job_config(jobs[str(ppo0)]).run.total_steps
    # one worker runs the units one after another: the wall time is the sum of the costs
    assert abs(result["wall_s"] - result["core_s"]) < 1e-9 and result["core_s"] > 0


def test_plan_costs_a_shape_from_its_finished_runs_made_on_a_machine_like_this_one(tmp_path):
    """A finished solo run's own CPU-seconds per updating step cost the runs of its shape still to train, where its
    summary's machine reads like this one; from another machine, the shape is measured on the spot."""
    from marl_mec.studies.plan import StepCosts, format_total

    out = tmp_path / "batch"
    jobs, dirs = compare_jobs(["algorithms"], "smoke", None, out, None)
    redq0, redq1 = Path(dirs["redq", 0]), Path(dirs["redq", 1])
    train(job_config(jobs[str(redq0)]), redq0)
    summary = json.loads((redq0 / "summary.json").read_text())
    planted = 1e6  # far above what the smoke run took: its cost can only come from here
    (redq0 / "summary.json").write_text(json.dumps(summary | {"cpu_s": planted}))
    costs = StepCosts()
    result = plan_batch(list(jobs.values()), out, 1, 1, costs)
    cost = {Path(r.job.run_dir): r.cost_s for r in result["jobs"]}
    assert abs(cost[redq1] - planted) < 1e-6 * planted  # the same budget: the same seconds
    assert sorted(v for v in result["sources"].values() if v != "measured") == [1]
    assert "from the CPU-seconds of 1 finished runs" in format_total([result])
    # another machine's seconds are not this one's
    other = summary | {"cpu_s": planted, "machine": summary["machine"] | {"cpu": "another CPU"}}
    (redq0 / "summary.json").write_text(json.dumps(other))
    result = plan_batch(list(jobs.values()), out, 1, 1)
    cost = {Path(r.job.run_dir): r.cost_s for r in result["jobs"]}
    assert 0 < cost[redq1] < planted / 100
    assert set(result["sources"].values()) == {"measured"}
    assert "finished runs" not in format_total([result])


def test_plan_of_reproduce_smoke_lists_the_sweep_and_the_figures(tmp_path, capsys):
    out = tmp_path / "rep"
    assert main(["reproduce", "users", "--profile", "smoke", "--out", str(out), "--plan"]) == 0
    text = capsys.readouterr().out
    assert not out.exists()
    assert "reproduce users (smoke): sweep" in text and "reproduce users (smoke): figures" in text
    assert "sweep/ppo_lr0.0003_n16_seed0" in text and "runs/reference_K4_eps2_Ddefault_seed0" in text


def test_variants_that_differ_only_in_their_budget_are_different_runs_and_a_shorter_run_is_not_finished(tmp_path):
    from marl_mec.studies.units import finished

    spec = _comparison(tmp_path, short="run.total_steps=200", long="run.total_steps=300")
    out = tmp_path / "b"
    jobs, dirs = compare_jobs([str(spec)], "smoke", None, out, None)
    assert dirs[("short", 0)] != dirs[("long", 0)]  # the same settings but the budget: two runs
    short = jobs[str(dirs[("short", 0)])]
    long = jobs[str(dirs[("long", 0)])]._replace(run_dir=short.run_dir)  # the longer budget, in the shorter's folder
    train(job_config(short), short.run_dir)
    assert finished(short) and not finished(long)  # the shorter run would be extended, not reused
    # and the plan says so: the longer job resumes the shorter run for the 100 steps it lacks
    (row,) = plan_batch([long], out, 1, 1)["jobs"]
    assert (row.status, row.steps_left) == ("resume", 100) and row.cost_s > 0


def test_a_shorter_run_copied_into_the_longer_variant_is_extended_to_the_same_numbers(tmp_path, capsys):
    """The staged calibration: G = 5 at 12k copied to G = 5 at 20k and resumed equals G = 5 at 20k from the start
    (nothing in a run depends on its budget before it ends); ``--only`` trains the short variant alone."""
    import csv
    import json

    spec = _comparison(tmp_path, short="run.total_steps=150", long="run.total_steps=300")
    staged, fresh = tmp_path / "staged", tmp_path / "fresh"
    args = ["compare", str(spec), "--profile", "smoke", "--workers", "1", "--population", "1"]
    assert main([*args, "--out", str(staged), "--only", "short"]) == 0
    assert sorted(p.name for p in staged.glob("*_seed*")) == ["short_seed0", "short_seed1"]
    for s in (0, 1):
        shutil.copytree(staged / f"short_seed{s}", staged / f"long_seed{s}")
    # copied but not yet extended: its summary.json is the short run's, so the tables leave it out
    assert main([*args, "--out", str(staged), "--no-train"]) == 0
    rows = {r["method"]: r for r in csv.DictReader((staged / "table.csv").open())}
    assert (rows["short"]["seeds"], rows["long"]["seeds"], rows["long"]["missing"]) == ("2", "0", "2")
    assert main([*args, "--out", str(staged)]) == 0
    assert main([*args, "--out", str(fresh), "--only", "long"]) == 0
    for s in (0, 1):
        a = json.loads((staged / f"long_seed{s}" / "summary.json").read_text())
        b = json.loads((fresh / f"long_seed{s}" / "summary.json").read_text())
        assert a["steps"] == b["steps"] == 300 and a["actor_checksum"] == b["actor_checksum"]
        assert _evaluations(staged / f"long_seed{s}") == _evaluations(fresh / f"long_seed{s}")
    capsys.readouterr()
    assert main([*args, "--out", str(staged), "--only", "longer"]) == 2
    assert "--only: 'longer' is not a variant" in capsys.readouterr().err


def _evaluations(run_dir: Path) -> list[list[str]]:
    """``eval.csv``'s rows as written, less the clocks' columns."""
    from marl_mec.training.recorder import CLOCK_FIELDS

    header, *rows = (r.split(",") for r in (run_dir / "eval.csv").read_text().splitlines())
    return [[v for k, v in zip(header, r, strict=True) if k not in CLOCK_FIELDS] for r in rows]


def test_headline_seeds_add_seeds_at_the_headline_point_only_and_seeds_given_hold_everywhere(tmp_path, capsys):
    import yaml

    from marl_mec.studies import files
    from marl_mec.studies.paper import paper_plan_jobs

    smoke = yaml.safe_load((files.configs_dir("studies") / "profiles" / "smoke.yaml").read_text())
    smoke["reproduce"]["headline_seeds"] = 3
    prof = tmp_path / "more.yaml"
    prof.write_text(yaml.safe_dump(smoke))
    out = tmp_path / "rep"

    def seeds_by_point(seeds):
        ((_, jobs_),) = [b for b in paper_plan_jobs("users", prof, seeds, out) if b[0] == "figures"]
        counts: dict[str, int] = {}
        for j in jobs_:
            point = Path(j.run_dir).name.rsplit("_seed", 1)[0]
            counts[point] = counts.get(point, 0) + 1
        return counts

    counts = seeds_by_point(None)
    k0 = smoke["reproduce"]["default_users"]
    for m in ("redq", "ppo", "a2c", "random_move", "no_compression"):
        assert counts[f"{m}_K{k0}_eps2_Ddefault"] == 3, m  # the headline point: 3 seeds
        assert counts[f"{m}_K4_eps2_Ddefault"] == 2, m  # elsewhere the profile's 2
    assert counts[f"reference_K{k0}_eps2_Ddefault"] == 1
    assert set(seeds_by_point(1).values()) == {1}  # --seeds 1: one seed everywhere, the headline point included
    # the plan prints them
    assert main(["reproduce", "users", "--profile", str(prof), "--out", str(out), "--plan"]) == 0
    text = capsys.readouterr().out
    assert f"runs/redq_K{k0}_eps2_Ddefault_seed2" in text and "runs/redq_K4_eps2_Ddefault_seed2" not in text
    assert not out.exists()


def test_runs_at_equal_compute_train_alone_and_cost_at_most_their_seconds(tmp_path):
    """A wall-clock budget is a run's own: such runs are never packed into a population (its members would share
    the seconds), and the plan costs them at most their budget, whatever their cap in steps."""
    spec = _comparison(tmp_path, steps="", seconds="run.time_budget_s=3, run.total_steps=10000000")
    out = tmp_path / "batch"
    jobs, dirs = compare_jobs([str(spec)], "smoke", None, out, None)
    result = plan_batch(list(jobs.values()), out, 1, 2)
    unit = {Path(r.job.run_dir).name: r.unit for r in result["jobs"]}
    assert unit["steps_seed0"] == unit["steps_seed1"] != "solo"  # packed, as same-shaped off-policy runs are
    assert unit["seconds_seed0"] == unit["seconds_seed1"] == "solo"
    cost = {Path(r.job.run_dir).name: r.cost_s for r in result["jobs"]}
    assert 0 < cost["seconds_seed0"] <= 3.0 and cost["seconds_seed1"] <= 3.0
    # an interrupted one costs the seconds it has left on its clock: 2.5 CPU-seconds of its 3 spent by its last
    # evaluation (9 on the wall clock)
    run = dirs[("seconds", 0)]
    (run / "checkpoints").mkdir(parents=True)
    (run / "checkpoints" / "latest.pt").write_bytes(b"")
    (run / "eval.csv").write_text("step,wall_s,cpu_s,return_mean\n100,9.0,2.5,-1.0\n")
    for clock, most in (("cpu", 0.5), ("wall", 0.0)):
        spec = _comparison(tmp_path, seconds=f"run.time_budget_s=3, run.time_clock={clock}, run.total_steps=10000000")
        jobs, dirs = compare_jobs([str(spec)], "smoke", None, out, None)
        resumed = [r for r in plan_batch(list(jobs.values()), out, 1, 2)["jobs"] if Path(r.job.run_dir) == run]
        assert resumed[0].status == "resume" and 0 <= resumed[0].cost_s <= most + 1e-9, (clock, resumed[0])


def test_only_trains_the_methods_named_and_sweeps_only_their_learners(tmp_path, capsys):
    from marl_mec.studies.paper import paper_plan_jobs

    out = tmp_path / "rep"
    batches = dict(paper_plan_jobs("users", "smoke", None, out, only=["ppo", "reference"]))
    trained = {Path(j.run_dir).name.split("_K")[0] for j in batches["figures"]}
    assert trained == {"ppo", "reference"}
    assert {Path(j.run_dir).name.split("_")[0] for j in batches["sweep"]} == {"ppo"}  # A2C is not swept
    assert dict(paper_plan_jobs("users", "smoke", None, out, only=["redq"]))["sweep"] == []
    everything = dict(paper_plan_jobs("users", "smoke", None, out))["figures"]
    assert len(everything) > len(batches["figures"]) and set(batches["figures"]) <= set(everything)
    assert main(["reproduce", "users", "--profile", "smoke", "--out", str(out), "--only", "ppo", "sac"]) == 2
    err = capsys.readouterr().err
    assert "--only: 'sac' is not a method of users" in err and "random_move" in err
    assert not out.exists()


def test_a_stage_keeps_the_settings_an_earlier_stage_swept(tmp_path, capsys):
    out = tmp_path / "rep"
    common = ["reproduce", "users", "--profile", "smoke", "--out", str(out), "--workers", "2"]
    assert main([*common, "--only", "reference", "ppo"]) == 0
    tuned = json.loads((out / "tuned.json").read_text())
    assert set(tuned) == {"ppo"}
    assert (out / "runs" / "reference_K4_eps2_Ddefault_seed0" / "summary.json").is_file()
    assert not list((out / "runs").glob("redq_*"))
    rows = list(csv.DictReader((out / "users.csv").open()))
    assert {r["method"] for r in rows if float(r["seeds"] or 0) > 0} == {"ppo", "reference"}
    # claims over every K are not judged while points are missing (not a "no")
    claims = {
        r.split(" | ")[0].lstrip("| "): r for r in (out / "headline.md").read_text().splitlines() if "every K" in r
    }
    for text in ("REDQ < PPO < A2C at every K", "random move is the worst at every K"):
        assert claims[text].endswith("| n/a |") and "points not finished, e.g. redq at K = " in claims[text]
    assert main([*common, "--only", "reference"]) == 0  # nothing swept: PPO's chosen settings stay
    assert json.loads((out / "tuned.json").read_text()) == tuned


def test_a_figure_whose_scheme_has_no_optimiser_is_refused_naming_the_entry_to_add(tmp_path, monkeypatch, capsys):
    studies = tmp_path / "studies"
    shutil.copytree(configs_dir("studies"), studies)
    methods = studies / "methods.yaml"
    methods.write_text(
        "".join(ln for ln in methods.read_text().splitlines(True) if not ln.startswith("reference_untr"))
    )
    monkeypatch.setenv("MARL_MEC_STUDIES", str(studies))
    out = tmp_path / "out"
    assert main(["reproduce", "jitter", "--profile", "smoke", "--out", str(out), "--plan"]) == 2
    err = capsys.readouterr().err
    assert "no optimisation reference for scheme 'untreated'" in err and "reference_untreated:" in err
    assert not out.exists()
    assert main(["reproduce", "task-size", "--profile", "smoke", "--out", str(out), "--plan"]) == 0  # others still run
