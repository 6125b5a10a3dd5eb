"""Batches that resume and never delete: kill -9 the batch, or one worker, and the rerun equals the uninterrupted
batch bit for bit; a changed setting leaves every byte of the old runs (refused, or moved aside on request);
runs that cannot resume restart and say so; failures are named and exit non-zero."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from marl_mec.studies.jobs import BatchConflict, Job, finished, run_jobs
from marl_mec.training.recorder import read_eval_csv

ROOT = Path(__file__).resolve().parents[1]
TINY = (
    "scenario.num_users=3",
    "scenario.num_slots=10",
    "run.total_steps=2000",
    "run.eval_every=500",
    "run.eval_episodes=2",
    "run.checkpoint_every=200",
    "run.log_every=100",
    "redq.random_steps=100",
    "redq.utd_ratio=1",
    "redq.batch_size=32",
    "redq.hidden_sizes=32",
    "redq.num_critics=3",
    "redq.buffer_size=1000",
    "redq.precision=float32",
)


def jobs_in(root: Path, seeds=(0, 1, 2), extra: tuple[str, ...] = ()) -> list[Job]:
    return [Job(str(root / f"r{s}"), (*TINY, *extra, f"run.seed={s}")) for s in seeds]


def batch_script(root: Path) -> list[str]:
    """The batch as its own process (what a user's `marl-mec compare` is): 3 REDQ jobs on 2 workers, so one
    population of 2 and one solo run."""
    code = (
        f"import sys\nfrom marl_mec.studies.jobs import Job, run_jobs\n"
        f"jobs = [Job(*j) for j in {[tuple(j) for j in jobs_in(root)]!r}]\n"
        "sys.exit(len(run_jobs(jobs, workers=2)))\n"
    )
    return [sys.executable, "-c", code]


def env() -> dict[str, str]:
    return dict(os.environ, PYTHONPATH=str(ROOT))


def results(root: Path) -> list[tuple[str, list[dict[str, float]]]]:
    out = []
    for s in (0, 1, 2):
        summary = json.loads((root / f"r{s}" / "summary.json").read_text())
        rows = read_eval_csv(root / f"r{s}" / "eval.csv", clocks=False)
        out.append((summary["actor_checksum"], rows))
    return out


def checkpoint_steps(root: Path) -> list[int]:
    from marl_mec.training.checkpoint import CheckpointError, load_checkpoint

    steps = []
    for path in [*root.glob("populations/*/checkpoints/latest.pt"), *root.glob("r*/checkpoints/latest.pt")]:
        try:
            steps.append(load_checkpoint(path)["loop"]["step"])
        except (CheckpointError, KeyError, OSError):
            pass
    return steps


def steps_this_session(root: Path) -> list[int]:
    """The environment steps each run trained in the process that finished it: fewer than its budget only when
    that process resumed it from a checkpoint (a restart from step 0 also equals the uninterrupted batch)."""
    return [json.loads((root / f"r{s}" / "summary.json").read_text())["steps_this_session"] for s in (0, 1, 2)]


def wait_until(cond, proc: subprocess.Popen | None = None, timeout: float = 180.0) -> None:
    """Poll ``cond`` (an event on disk, never a fixed sleep) until it holds; fail if ``proc`` ends first."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"the batch ended (status {proc.returncode}) before the condition held")
        time.sleep(0.05)
    raise AssertionError("timed out")


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory) -> list:
    root = tmp_path_factory.mktemp("full")
    subprocess.run(batch_script(root), check=True, env=env(), capture_output=True)
    assert (next(root.glob("populations/*/population.json"))).is_file()  # the batch made a population
    return results(root)


def test_a_batch_killed_with_sigkill_resumes_and_equals_the_uninterrupted_one(tmp_path, uninterrupted):
    proc = subprocess.Popen(batch_script(tmp_path), env=env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wait_until(lambda: len(steps := checkpoint_steps(tmp_path)) == 2 and min(steps) >= 600, proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    # Its workers were told (SIGTERM on the parent's death): they checkpoint and stop, no orphan trains on.
    wait_until(lambda: len(list((tmp_path / ".batch").glob("*.err"))) == 2)
    assert not any(finished(j) for j in jobs_in(tmp_path))
    # A population's checkpoints under another name (another version's naming) are found by their members.
    (pop,) = tmp_path.glob("populations/*")
    pop.rename(pop.with_name("pop-from-an-older-version"))
    done = subprocess.run(batch_script(tmp_path), env=env(), capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "resuming" in done.stdout + done.stderr and "moved to" in done.stdout + done.stderr
    assert results(tmp_path) == uninterrupted
    assert all(n <= 2000 - 600 for n in steps_this_session(tmp_path))  # every run resumed at step 600 or later
    assert not (tmp_path / "superseded").exists()  # nothing had to be moved aside


def test_a_killed_worker_is_retried_from_its_checkpoint(tmp_path, uninterrupted):
    proc = subprocess.Popen(
        batch_script(tmp_path), env=env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    wait_until(lambda: len(steps := checkpoint_steps(tmp_path)) == 2 and min(steps) >= 600, proc)
    workers = worker_pids(proc.pid)
    assert len(workers) == 2
    os.kill(workers[0], signal.SIGKILL)
    err, _ = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert "status -9" in err and "retrying (resuming from its checkpoint)" in err
    assert results(tmp_path) == uninterrupted
    trained = steps_this_session(tmp_path)  # the killed worker's runs resumed; the other unit ran through
    assert min(trained) <= 2000 - 600 and max(trained) == 2000


def worker_pids(batch: int) -> list[int]:
    """The batch's worker processes: the children of its fork server (or its own spawned children)."""

    def children(pid: int) -> list[int]:
        found = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout.split()
        return [int(c) for c in found]

    def cmdline(pid: int) -> str:
        return Path(f"/proc/{pid}/cmdline").read_text()

    servers = [c for c in children(batch) if "forkserver" in cmdline(c)]
    return [w for s in servers for w in children(s)] or [c for c in children(batch) if "spawn_main" in cmdline(c)]


def tree_bytes(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def test_a_changed_setting_leaves_every_byte_of_the_old_runs(tmp_path):
    short = ("run.total_steps=300", "run.eval_every=300")
    assert run_jobs(jobs_in(tmp_path, (0, 1), short), workers=1) == []
    before = tree_bytes(tmp_path)
    changed = jobs_in(tmp_path, (0, 1), (*short, "redq.batch_size=16"))
    with pytest.raises(BatchConflict, match=r"r0: .*redq.batch_size") as exc:
        run_jobs(changed, workers=1)
    assert "--supersede" in str(exc.value) and "r1" in str(exc.value)
    assert tree_bytes(tmp_path) == before  # refused before any work: every byte as it was
    assert run_jobs(changed, workers=1, supersede=True) == []
    assert all(finished(j) for j in changed)
    (aside,) = (tmp_path / "superseded").iterdir()
    for name, digest in before.items():  # the old runs, moved aside whole
        if name.startswith("r"):
            assert tree_bytes(aside)[name] == digest


def test_the_cli_refuses_a_conflict_with_exit_2_and_names_the_runs(tmp_path, capsys):
    from marl_mec.cli import main

    out = tmp_path / "cmp"
    assert main(["compare", "precision", "--profile", "smoke", "--out", str(out), "--workers", "1"]) == 0
    before = tree_bytes(out)
    capsys.readouterr()
    base = tmp_path / "tighter.yaml"
    base.write_text("scenario:\n  deadline_s: 1.2\n")
    assert (
        main(["compare", "precision", "--profile", "smoke", "--out", str(out), "--workers", "1", "--config", str(base)])
        == 2
    )
    err = capsys.readouterr().err
    assert "made with other settings" in err and "float32_seed0: scenario.deadline_s" in err and "--supersede" in err
    assert tree_bytes(out) == before


def test_a_run_that_cannot_resume_restarts_and_says_so(tmp_path, capsys):
    job = Job(
        str(tmp_path / "ref"),
        ("scenario.num_users=2", "scenario.num_slots=4", "run.algo=reference", "run.eval_episodes=1"),
    )
    assert run_jobs([job], workers=1) == []
    (Path(job.run_dir) / "summary.json").unlink()  # as if interrupted before its end
    capsys.readouterr()
    assert run_jobs([job], workers=1) == [] and finished(job)
    captured = capsys.readouterr()
    assert "cannot resume" in captured.out + captured.err
    assert len(list((tmp_path / "superseded").glob("*/ref/config.yaml"))) == 1  # the partial run kept, aside


def test_an_interrupted_sb3_run_in_a_batch_resumes_from_its_checkpoint(tmp_path, capsys):
    settings = ("scenario.num_users=3", "scenario.num_slots=10", "run.algo=a2c", "run.total_steps=1200")
    settings += ("run.eval_every=400", "run.eval_episodes=2", "run.checkpoint_every=400")
    full, part = Job(str(tmp_path / "full"), settings), Job(str(tmp_path / "part"), settings)
    assert run_jobs([full], workers=1) == [] and run_jobs([part], workers=1) == []
    for name in ("summary.json", "actor.pt"):  # as if killed after its last checkpoint
        (Path(part.run_dir) / name).unlink()
    capsys.readouterr()
    assert run_jobs([part], workers=1) == [] and finished(part)
    captured = capsys.readouterr()
    assert "resuming from its checkpoint" in captured.out + captured.err
    assert not (tmp_path / "superseded").exists()  # resumed, not moved aside and restarted
    a, b = (json.loads((Path(j.run_dir) / "summary.json").read_text()) for j in (full, part))
    assert a["actor_checksum"] == b["actor_checksum"] and b["cpu_s"] >= a["cpu_s"] * 0.5


def test_train_refuses_a_directory_holding_a_run_of_any_learner(tmp_path, capsys):
    from marl_mec.cli import main

    args = [
        "train",
        "--algo",
        "reference",
        "--set",
        "scenario.num_users=2",
        "--set",
        "scenario.num_slots=4",
        "--set",
        "run.eval_episodes=1",
        "--run-dir",
        str(tmp_path / "run"),
        "--no-baselines",
    ]
    assert main(args) == 0
    before = tree_bytes(tmp_path)
    assert main(args) == 2
    assert "already holds a run" in capsys.readouterr().err
    assert tree_bytes(tmp_path) == before


def test_failed_runs_are_named_marked_missing_and_exit_non_zero(tmp_path, monkeypatch, capsys):
    from marl_mec.cli import main
    from marl_mec.studies import compare as cmp

    real = cmp.run_jobs

    def ippo_fails(jobs, *args, **kwargs):  # the batch runs, then reports its IPPO runs as failed twice
        done = real([j for j in jobs if "ippo" not in j.run_dir], *args, **kwargs)
        return done + [j for j in jobs if "ippo" in j.run_dir]

    monkeypatch.setattr(cmp, "run_jobs", ippo_fails)
    out = tmp_path / "cmp"
    assert main(["compare", "formulations", "--profile", "smoke", "--out", str(out), "--workers", "2"]) == 1
    captured = capsys.readouterr()
    assert "2 run(s) failed twice" in captured.err and "ippo_seed0" in captured.err
    assert "IPPO (shared PPO) | 0 (**2 missing**)" in (out / "table.md").read_text()
    assert "n/a" in (out / "table.md").read_text()
    assert (out / "curves.png").is_file()


def test_an_out_that_cannot_be_created_is_a_one_line_error(tmp_path, capsys):
    from marl_mec.cli import main

    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    for argv in (
        ["compare", "formulations", "--out", str(blocker / "out")],
        ["reproduce", "users", "--out", str(blocker / "o")],
        ["train", "--run-dir", str(blocker / "run")],
    ):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("marl-mec: error: --") and "cannot create" in err and len(err.splitlines()) == 1


def test_a_claim_against_the_reference_is_judged_with_the_reference_held_fixed(tmp_path, capsys):
    """A learner against a floor: the reference is one value on the evaluation seeds, so the claim's interval is
    over the learner's training seeds alone, and a name that is neither a variant nor a floor is a usage error;
    ``curves: [steps, seconds]`` draws the curves against both."""
    import csv

    from marl_mec.cli.main import main

    spec = tmp_path / "against_reference.yaml"
    spec.write_text(
        "curves: [steps, seconds]\n"
        "variants:\n"
        "  redq: {label: REDQ, algo: redq, settings: []}\n"
        "claims:\n"
        "- {better: redq, worse: reference}\n"
        "- {better: redq, worse: random}\n"
    )
    out = tmp_path / "out"
    assert main(["compare", str(spec), "--profile", "smoke", "--out", str(out), "--workers", "1"]) == 0
    rows = {r["b"]: r for r in csv.DictReader((out / "orderings.csv").open())}
    table = {r["method"]: r for r in csv.DictReader((out / "table.csv").open())}
    redq = [float(v) for v in table["redq"]["energy_J_per_seed"].split()]
    for floor in ("reference", "random"):
        diffs = [e - float(table[floor]["energy_J_mean"]) for e in redq]
        # with the floor held fixed the bootstrap interval lies within the seeds' own differences (the floor's
        # value enters as written, to 4 decimals)
        lo, hi = float(rows[floor]["diff_lo"]), float(rows[floor]["diff_hi"])
        assert min(diffs) - 1e-4 <= lo <= hi <= max(diffs) + 1e-4
        assert float(rows[floor]["diff"]) == pytest.approx(sum(diffs) / len(diffs), abs=1e-4)
    assert "REDQ < optimisation reference" in (out / "table.md").read_text()
    for stem in ("curves", "curves_seconds"):  # the curves against steps and against training seconds
        assert (out / f"{stem}.png").stat().st_size > 3000 and (out / f"{stem}.pdf").is_file()
    spec.write_text(spec.read_text().replace("worse: random", "worse: nobody"))
    capsys.readouterr()
    assert main(["compare", str(spec), "--profile", "smoke", "--out", str(out), "--no-train"]) == 2
    assert "claims[1].worse: 'nobody' is not one of its variants ['redq'] nor a floor" in capsys.readouterr().err


def test_the_seconds_curves_draw_each_member_of_a_population_at_its_share_of_the_process(tmp_path):
    """A population's evaluation rows carry its process's seconds (three members, three times each one's work):
    the curves against core-seconds place each member at its share, as the table's core-seconds column does, and
    a run's CPU seconds win over its wall-clock ones; runs are compared at the same seconds, so a run with fewer
    evaluations (a slower machine, the same budget) never draws the curve back in time. The points are written
    beside the figure."""
    import csv

    from marl_mec.studies.compare import curves

    def run(name, population, rows):
        d = tmp_path / name
        d.mkdir()
        (d / "summary.json").write_text(json.dumps({"population": population, "energy_J_mean": rows[-1][-1]}))
        lines = ["step,wall_s,cpu_s,energy_J_mean"] + [",".join(map(str, r)) for r in rows]
        (d / "eval.csv").write_text("\n".join(lines) + "\n")
        return d

    nan = float("nan")
    dirs = {
        # REDQ trained in a population of 3 on one thread, before the CPU clock: wall seconds, no CPU seconds
        ("redq", 0): run("redq0", 3, [(1000, 300.0, nan, 12.0), (2000, 600.0, nan, 10.0)]),
        ("redq", 1): run("redq1", 3, [(1000, 330.0, nan, 11.0), (2000, 660.0, nan, 9.0)]),
        # PPO alone, time-sharing a core: its CPU seconds are half its wall seconds
        ("ppo", 0): run("ppo0", 1, [(5000, 40.0, 20.0, 11.0), (10000, 80.0, 40.0, 10.5)]),
        # PPO on a slower machine: one evaluation in the same budget, later than the other's last
        ("ppo", 1): run("ppo1", 1, [(5000, 80.0, 80.0, 12.0)]),
    }
    curves(dirs, 2, "compute", tmp_path, x="seconds")
    rows = list(csv.DictReader((tmp_path / "curves_seconds.csv").open()))
    got = {
        m: [(float(r["seconds"]), float(r["energy_J_mean"]), int(r["seeds"])) for r in rows if r["method"] == m]
        for m in ("redq", "ppo")
    }
    # at each second a run was evaluated: every run evaluated by then, at its latest evaluation (the last kept)
    assert got["redq"] == [(100.0, 12.0, 1), (110.0, 11.5, 2), (200.0, 10.5, 2), (220.0, 9.5, 2)]
    assert got["ppo"] == [(20.0, 11.0, 1), (40.0, 10.5, 1), (80.0, 11.25, 2)]  # never back in time
    assert (tmp_path / "curves_seconds.png").stat().st_size > 3000
    curves(dirs, 2, "compute", tmp_path, x="steps")
    steps = [float(r["steps"]) for r in csv.DictReader((tmp_path / "curves.csv").open())]
    assert steps == [1000, 2000, 5000, 10000]


def test_the_table_says_each_variants_budget_where_they_differ(tmp_path):
    """The table's first line states the runs' budget: the steps where every variant has the same; each variant's
    where they differ (a calibration's candidates), a budget of seconds with its clock (the compute comparison)."""
    from marl_mec.studies.compare import table

    spec = tmp_path / "budgets.yaml"
    spec.write_text(
        "variants:\n"
        "  a: {label: A, algo: redq, settings: []}\n"
        "  b: {label: B, algo: redq, settings: [run.total_steps=300]}\n"
        "  c: {label: C, algo: ppo, settings: [run.time_budget_s=30, run.time_clock=cpu, run.total_steps=9000]}\n"
    )
    table({}, 1, "smoke", comparison=spec, where=tmp_path)
    first = (tmp_path / "table.md").read_text().splitlines()[0]
    steps = f"{profile_steps('smoke'):,}"
    assert first.startswith(
        f"Profile `smoke`: per run A: {steps} environment steps; B: 300 environment steps; "
        "C: 30 CPU-seconds (as many steps as fit, at most 9,000), 1 training seeds"
    )
    spec.write_text("variants:\n  a: {label: A, algo: redq, settings: []}\n  b: {label: B, algo: ppo, settings: []}\n")
    table({}, 1, "smoke", comparison=spec, where=tmp_path)
    assert (tmp_path / "table.md").read_text().startswith(f"Profile `smoke`: {steps} environment steps per run, 1 ")


def profile_steps(profile):
    """The profile's environment steps per run."""
    from marl_mec.studies.compare import run_config

    return run_config(profile, "redq", 0, None, "formulations").run.total_steps


def test_the_table_names_each_runs_machine_where_runs_recorded_one(tmp_path):
    """Core-seconds are one budget only on machines alike: the table lists each run's machine and speed (from its
    summary), says "not recorded" for a run that predates the record, and holds no such section where none has one."""
    from marl_mec.studies.compare import _machines

    fast = {
        "cpu": "CPU X",
        "flags": ["avx2", "amx_bf16"],
        "speed": {"env_steps_per_cpu_s": 2000.0, "matmul_float32_gflop_per_cpu_s": 60.0},
    }
    dirs = {}
    for (m, s), mach in {("a", 0): fast, ("a", 1): None, ("b", 0): fast | {"flags": []}, ("b", 5): fast}.items():
        d = dirs[(m, s)] = tmp_path / f"{m}{s}"
        d.mkdir()
        (d / "summary.json").write_text(json.dumps({"steps": 1} | ({"machine": mach} if mach else {})))
    lines = _machines(dirs, 2, {"a": "A", "b": "B"})
    rows = [line for line in lines if line.startswith("| A") or line.startswith("| B")]
    assert rows == [
        "| A, seed 0 | CPU X (avx2, amx_bf16) | 2,000 | 60.0 |",
        "| A, seed 1 | not recorded (trained before runs recorded it) | — | — |",
        "| B, seed 0 | CPU X (none of those listed) | 2,000 | 60.0 |",
    ]  # seed 5 is not one of the table's 2 seeds
    assert _machines({k: v for k, v in dirs.items() if k == ("a", 1)}, 2, {"a": "A"}) == []
