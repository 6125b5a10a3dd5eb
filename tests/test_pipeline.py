"""The training pipeline as a user runs it: CLI, TensorBoard, eval.csv, checkpoints, resume, determinism."""

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from interrupt import sigterm_when

from marl_mec.cli import main
from marl_mec.config import load_config
from marl_mec.training.checkpoint import CheckpointError, load_checkpoint
from marl_mec.training.recorder import read_eval_csv
from marl_mec.training.run import train

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "configs" / "smoke.yaml"

TINY = [
    "scenario.num_users=3",
    "scenario.num_slots=10",
    "run.eval_episodes=2",
    "run.log_every=20",
    "run.progress=false",
    "redq.random_steps=60",
    "redq.utd_ratio=2",
    "redq.batch_size=32",
    "redq.hidden_sizes=32",
    "redq.buffer_size=1000",
    "redq.num_critics=4",
]


def eval_rows(run_dir):
    return read_eval_csv(run_dir / "eval.csv", clocks=False)


def tiny(steps, **kw):
    return load_config(None, TINY + [f"run.total_steps={steps}"] + [f"{k}={v}" for k, v in kw.items()])


def test_smoke_config_via_cli_writes_everything(tmp_path, capsys):
    run = tmp_path / "smoke"
    assert main(["train", str(SMOKE), "--run-dir", str(run), "--no-progress"]) == 0
    summary = json.loads((run / "summary.json").read_text())
    assert summary["steps"] == 400 and summary["critic_updates"] > 0 and summary["energy_J_mean"] > 0
    assert summary["train_episodes"] == 8 and summary["eval_episodes"] == 2
    assert {"energy_J_ci95", "deadline_violation_rate_mean", "outage_rate_mean", "wall_s"} <= summary.keys()
    # what its core-seconds were worth: the machine and its speed per CPU-second
    assert summary["machine"]["cpu"] and summary["machine"]["cores"] >= 1
    assert all(math.isfinite(v) and v > 0 for v in summary["machine"]["speed"].values())
    rows = read_eval_csv(run / "eval.csv")
    assert [r["step"] for r in rows] == [200, 400]
    cfg_text = (run / "config.yaml").read_text()
    assert "version:" in cfg_text and "git_revision" in cfg_text and "num_users: 15" in cfg_text
    assert (run / "checkpoints" / "latest.pt").is_file() and (run / "actor.pt").is_file()

    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(run))
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    need = {
        "charts/episodic_energy_J",
        "charts/episodic_return",
        "charts/outage_rate",
        "charts/deadline_violation_rate",
        "charts/SPS",
        "eval/energy_J",
        "losses/critic",
        "losses/actor",
        "losses/alpha",
        "charts/alpha",
    }
    assert need <= tags, need - tags
    assert [e.step for e in acc.Scalars("eval/energy_J")] == [200, 400]
    assert "hyperparameters/text_summary" in acc.Tags()["tensors"]

    # the run dir is refused a second time; evaluate re-runs the actor under another scheme
    assert main(["train", str(SMOKE), "--run-dir", str(run), "--no-progress"]) == 2
    assert "already holds a run" in capsys.readouterr().err
    assert main(["evaluate", str(run), "--episodes", "2", "--scheme", "no_compression"]) == 0
    out = json.loads((run / "evaluate_no_compression_eps2.json").read_text())
    assert out["summary"]["scheme"] == "no_compression" and len(out["episodes"]) == 2
    assert (run / "evaluate_no_compression_eps2.csv").is_file()
    assert out["summary"]["energy_J_mean"] > 0
    assert main(["evaluate", str(run), "--episodes", "2", "--policy", "random"]) == 0
    rnd = json.loads((run / "evaluate_random_robust_eps2.json").read_text())
    assert rnd["summary"]["policy"] == "random"
    assert main(["plot", str(run)]) == 0
    assert (run / "eval_curve.png").stat().st_size > 5000 and (run / "eval_curve.pdf").stat().st_size > 1000
    # the curve's lines: train's baselines on the same seeds (not the run itself), then every evaluate_*.json
    from marl_mec.studies.plots import reference_lines

    baselines = json.loads((run / "baselines.json").read_text())
    lines = dict(reference_lines(run))
    assert [name for name in lines][:2] == ["uniform random", "reference (optimisation)"] and "redq" not in lines
    assert lines["uniform random"] == baselines["uniform random"]["energy_J_mean"] and len(lines) == 4
    assert rnd["summary"]["energy_J_mean"] in [
        v for k, v in lines.items() if k.startswith("random policy, scheme robust")
    ]


def test_bench_redq_json(capsys, tmp_path):
    out_file = tmp_path / "bench.json"
    # float32 alone (--modes): bfloat16 is emulated, many times slower, on a CPU without it
    assert (
        main(
            [
                "bench",
                "redq",
                "--repeats",
                "1",
                "--updates",
                "20",
                "--threads",
                "1",
                "--num-users",
                "2",
                "--json",
                "--population",
                "1",
                "2",
                "--no-splits",
                "--modes",
                "float32",
                "--out",
                str(out_file),
            ]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert json.loads(out_file.read_text()) == out
    for table in ("redq_run_steps_per_s", "critic_run_updates_per_s", "ma_redq_run_steps_per_s"):
        assert set(out[table]) == {"float32"} and set(out[table]["float32"]["1"]) == {"1", "2"}
        assert all(v > 0 for rows in out[table].values() for row in rows.values() for v in row.values())
    assert out["reference_critic_updates_per_s"]["1"] > 0 and out["speedup"]["float32"]["1"]["2"] > 0
    assert all(
        v > 0
        for rows in out["critic_products_run_updates_per_s"].values()
        for row in rows.values()
        for v in row.values()
    )
    assert out["sizes"]["obs"] == 8 and out["sizes"]["utd"] == 20
    assert out["machine"]["cores"] >= 1 and out["machine"]["torch"] and out["best"]["population"] in (1, 2)
    # the limit: the machine's product peak and the update's share of it (FLOPs x rate / peak)
    peak = out["matmul_peak_gflops"]["float32"]["1"]
    assert peak > 0 and out["critic_fraction_of_peak"]["float32"]["1"]["2"] == pytest.approx(
        out["critic_run_updates_per_s"]["float32"]["1"]["2"] * out["critic_update_gflop"] / peak
    )


def test_critic_update_flop_at_the_paper_sizes():
    from marl_mec.bench.learners import paper_learner
    from marl_mec.bench.redq import critic_update_flop

    learner, _ = paper_learner("redq", 1, "float32", 15, "cpu")
    # by hand: 256 rows; critic layers 82x128, 128x128, 128x1 (obs 34 + action 48); X = 10 online forward + weight
    # and input gradients (not the first layer's input), Y = 2 target forward; the actor 34x128, 128x128, 128x96
    critic = 2 * 256 * (82 * 128 * (12 + 10) + 128 * 128 * (12 + 10 + 10) + 128 * 1 * (12 + 10 + 10))
    actor = 2 * 256 * (34 * 128 + 128 * 128 + 128 * 96)
    assert critic_update_flop(learner) == critic + actor == 405_667_840


def test_bench_parts_json(capsys, tmp_path):
    out_file = tmp_path / "parts.json"
    assert (
        main(
            [
                "bench",
                "parts",
                "--repeats",
                "1",
                "--calls",
                "1",
                "--num-users",
                "2",
                "--population",
                "1",
                "--modes",
                "float32",
                "--json",
                "--out",
                str(out_file),
            ]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert json.loads(out_file.read_text()) == out
    redq, ma = out["parts_ms"]["redq"]["float32"]["1"]["1"], out["parts_ms"]["ma-redq"]["float32"]["1"]["1"]
    assert (
        set(redq) == set(ma) == {"gather", "draw", "draw_one_pass", "critics", "actor", "step", "step_plain_products"}
    )
    assert all(v > 0 for v in (*redq.values(), *ma.values()))
    extra = out["ma_extra_ms"]["float32"]["1"]["1"]
    assert (
        extra == pytest.approx({k: ma[k] - redq[k] for k in extra})
        and "draw_one_pass" not in extra
        and "step_plain_products" not in extra
    )
    assert out["ma_cost_ratio"]["float32"]["1"]["1"] == pytest.approx(ma["step"] / redq["step"])
    assert out["sizes"]["redq_obs"] == 8 and out["sizes"]["ma_redq_obs"] > out["sizes"]["redq_obs"]


def test_same_seed_same_numbers(tmp_path):
    a = train(tiny(1000, **{"run.eval_every": 500}), tmp_path / "a")
    b = train(tiny(1000, **{"run.eval_every": 500}), tmp_path / "b")
    assert a["actor_checksum"] == b["actor_checksum"]
    assert eval_rows(tmp_path / "a") == eval_rows(tmp_path / "b")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    def losses(d):
        acc = EventAccumulator(str(d))
        acc.Reload()
        return [(e.step, e.value) for e in acc.Scalars("losses/critic")]

    assert losses(tmp_path / "a") == losses(tmp_path / "b") and len(losses(tmp_path / "a")) > 10
    c = train(tiny(1000, **{"run.eval_every": 500, "run.seed": 1}), tmp_path / "c")
    assert c["actor_checksum"] != a["actor_checksum"]


def test_resume_equals_uninterrupted(tmp_path):
    full = train(tiny(300, **{"run.eval_every": 100, "run.checkpoint_every": 150}), tmp_path / "full")
    part = tiny(150, **{"run.eval_every": 100, "run.checkpoint_every": 150})
    train(part, tmp_path / "part")
    resumed = train(
        tiny(300, **{"run.eval_every": 100, "run.checkpoint_every": 150}), tmp_path / "part", resume=tmp_path / "part"
    )
    assert resumed["steps"] == 300 and resumed["actor_checksum"] == full["actor_checksum"]
    # the interrupted run also evaluated at its own last step, 150
    assert [r for r in eval_rows(tmp_path / "part") if r["step"] != 150] == eval_rows(tmp_path / "full")


def test_sigkill_then_resume_finishes(tmp_path):
    run = tmp_path / "killed"
    total = 1000  # the kill lands near step 200 (the second checkpoint), so most of the run is the resumed part
    args = [
        sys.executable,
        "-m",
        "marl_mec.cli",
        "train",
        str(SMOKE),
        "--run-dir",
        str(run),
        "--no-progress",
        "--total-steps",
        str(total),
        "--set",
        "run.checkpoint_every=100",
        "--set",
        "run.eval_every=1000",
    ]
    env = dict(os.environ, OMP_WAIT_POLICY="PASSIVE")
    p = subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ck = run / "checkpoints" / "latest.pt"
    deadline = time.time() + 120
    while time.time() < deadline and not (run / "checkpoints" / "previous.pt").exists():
        time.sleep(0.2)
    p.send_signal(signal.SIGKILL)
    p.wait()
    assert ck.exists()
    step_at_kill = load_checkpoint(run)["loop"]["step"]
    assert 0 < step_at_kill < total
    r = subprocess.run(
        [sys.executable, "-m", "marl_mec.cli", "train", "--resume", str(run), "--no-progress"],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    assert json.loads((run / "summary.json").read_text())["steps"] == total


def test_sigterm_writes_checkpoint_and_exits_clearly(tmp_path):
    run = tmp_path / "term"
    args = [
        sys.executable,
        "-m",
        "marl_mec.cli",
        "train",
        str(SMOKE),
        "--run-dir",
        str(run),
        "--no-progress",
        "--total-steps",
        "100000",
        "--set",
        "run.checkpoint_every=200",
        "--set",
        "run.eval_every=100000",
    ]
    rc, err = sigterm_when(args, run / "checkpoints" / "latest.pt")  # the first checkpoint: training is under way
    assert rc == 128 + signal.SIGTERM, err
    assert "interrupted by signal" in err and "--resume" in err and "Traceback" not in err
    step = load_checkpoint(run)["loop"]["step"]
    assert step > 0


def test_corrupt_and_mismatched_checkpoints_refused(tmp_path, capsys):
    cfg = tiny(100, **{"run.eval_every": 100, "run.checkpoint_every": 100})
    train(cfg, tmp_path / "r")
    latest = tmp_path / "r" / "checkpoints" / "latest.pt"
    data = latest.read_bytes()
    latest.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="corrupt or truncated"):
        load_checkpoint(tmp_path / "r")
    assert main(["train", "--resume", str(tmp_path / "r"), "--no-progress"]) == 2
    assert "corrupt" in capsys.readouterr().err
    latest.write_bytes(data)
    other = tiny(200, **{"scenario.num_users": 4})
    with pytest.raises(CheckpointError, match="another configuration"):
        train(other, tmp_path / "r", resume=tmp_path / "r")


def test_cli_flag_errors(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["train", "--total-steps", "0"])
    assert exc.value.code == 2
    assert "--total-steps: 0 is out of range" in capsys.readouterr().err
    assert main(["train", "--set", "run.device=gpu", "--no-progress"]) == 2
    assert "run.device" in capsys.readouterr().err


def test_resume_equals_uninterrupted_on_a_gymnasium_env(tmp_path):
    """A foreign env (no state_dict) is checkpointed as its episode's start and actions, and replayed."""
    sets = {"run.env": "Pendulum-v1", "run.eval_every": 130, "run.checkpoint_every": 130}
    full = train(tiny(260, **sets), tmp_path / "full")
    train(tiny(130, **sets), tmp_path / "part")  # 130 steps: mid-episode (Pendulum truncates at 200)
    assert load_checkpoint(tmp_path / "part")["env"]["kind"] == "replay"
    resumed = train(tiny(260, **sets), tmp_path / "part", resume=tmp_path / "part")
    assert resumed["actor_checksum"] == full["actor_checksum"] and resumed["return_mean"] == full["return_mean"]


@pytest.mark.parametrize("algo", ["redq", "ppo"])
def test_the_cpu_clock_charges_a_run_for_its_cpu_seconds_and_the_wall_clock_for_its_wall_seconds(
    tmp_path, monkeypatch, algo
):
    """``run.time_clock``: on ``cpu`` the budget counts the process's CPU time, on ``wall`` the wall-clock time, and
    every run records both. The process's CPU clock is made to run 20x fast (as if the run computed on 20 cores), so
    a CPU-clocked run spends its budget in a twentieth of the wall-clock seconds and a wall-clocked one does not."""
    real = time.process_time
    start = real()
    monkeypatch.setattr(time, "process_time", lambda: start + 20 * (real() - start))
    settings = [*TINY, f"run.algo={algo}", "run.total_steps=1000000", "run.eval_every=100000", "run.time_budget_s=2"]
    cpu = train(load_config(None, [*settings, "run.time_clock=cpu"]), tmp_path / "cpu")
    assert cpu["out_of_time"] and cpu["time_clock"] == "cpu"
    assert cpu["cpu_s"] >= 2 and cpu["wall_s"] < 1, cpu
    wall = train(load_config(None, settings), tmp_path / "wall")
    assert wall["out_of_time"] and wall["time_clock"] == "wall"
    assert wall["wall_s"] >= 2 and wall["cpu_s"] > 10, wall  # the fast CPU clock, 20x its ~1 core
    rows = read_eval_csv(tmp_path / "cpu" / "eval.csv")
    assert rows[-1]["cpu_s"] >= 2 > rows[-1]["wall_s"] * 2  # the evaluation where it ended has both clocks


def test_a_resumed_run_carries_both_clocks_and_its_budget_over_from_the_checkpoint(tmp_path):
    """A run under a time budget that is interrupted and resumed is charged for the seconds before the
    interruption: its evaluation rows' wall and CPU seconds run on across the resume (never start again from 0), and
    it ends once the seconds of both sessions together reach the budget."""
    # 300 tiny steps take 2-3 CPU-seconds alone, more on a loaded machine: the first run must end on its steps
    budget = 8
    sets = {"run.eval_every": 100, "run.checkpoint_every": 100, "run.time_budget_s": budget, "run.time_clock": "cpu"}
    first = train(tiny(300, **sets), tmp_path / "run")  # ends on its steps, inside its budget
    assert not first["out_of_time"] and 0 < first["cpu_s"] < budget
    resumed = train(tiny(10_000_000, **sets), tmp_path / "run", resume=tmp_path / "run")
    assert resumed["out_of_time"] and resumed["steps"] > 300 and resumed["steps_this_session"] < resumed["steps"]
    rows = read_eval_csv(tmp_path / "run" / "eval.csv")
    for clock in ("wall_s", "cpu_s"):
        values = [r[clock] for r in rows]
        assert values == sorted(values), (clock, values)
    assert budget <= resumed["cpu_s"] < budget + first["cpu_s"]  # the session spent what the first left of the budget


@pytest.mark.parametrize("algo", ["redq", "ppo"])
def test_a_time_budget_ends_the_run_on_a_whole_step_evaluated_and_finished(tmp_path, algo):
    """``run.time_budget_s``: the run ends on the step it is on once the budget is spent, evaluates there, says so in
    its summary, and a batch takes it for finished (it is not resumed towards run.total_steps)."""
    from marl_mec.studies.units import Job, finished

    total = 30_000  # far more than 1.5 s of either learner here, and few enough that a run that ignored the budget ends
    settings = [*TINY, f"run.algo={algo}", f"run.total_steps={total}", "run.eval_every=100", "run.time_budget_s=1.5"]
    summary = train(load_config(None, settings), tmp_path / "run")
    assert summary["out_of_time"] is True and summary["time_budget_s"] == 1.5
    assert 0 < summary["steps"] < total and summary["wall_s"] >= 1.5
    assert eval_rows(tmp_path / "run")[-1]["step"] == summary["steps"]  # evaluated where it ended
    assert finished(Job(str(tmp_path / "run"), tuple(settings), None))


def test_the_machines_speed_counts_cpu_seconds_of_a_fixed_work(monkeypatch):
    """Per CPU-second (what a budget on the CPU clock charges), of a fixed amount of work: a fake CPU clock that
    advances 1 ms a reading gives exactly 200 env steps and 100 products of 256 x 256 a millisecond."""
    import marl_mec.training.machine as machine

    ticks = iter(range(10**6))
    monkeypatch.setattr(machine.time, "process_time", lambda: next(ticks) * 1e-3)
    speed = machine.speed.__wrapped__(repeats=2)
    assert speed["env_steps_per_cpu_s"] == pytest.approx(200 / 1e-3)
    assert speed["matmul_float32_gflop_per_cpu_s"] == pytest.approx(100 * 2 * 256**3 / 1e-3 / 1e9)
