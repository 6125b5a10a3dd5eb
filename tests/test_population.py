"""Populations: P same-shaped runs in one process. Per-row scenario values in the core; member independence
(with a deliberately coupled control); a member's first critic update against a solo learner's; members inside
the spread of solo runs (and a learning-off control outside it); the solo run directory per member; kill -9 and
resume bit for bit."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from interrupt import sigterm_when

from marl_mec.algos import REDQ, ReplayBuffer
from marl_mec.algos.buffer import Batch
from marl_mec.algos.precision import compile_blocker
from marl_mec.config import ConfigError, RedqConfig, ScenarioConfig, load_config
from marl_mec.envs import MecCore
from marl_mec.training.loop import Trainer
from marl_mec.training.recorder import read_eval_csv
from marl_mec.training.run import train, train_population

TINY = [
    "scenario.num_users=3",
    "scenario.num_slots=10",
    "run.total_steps=300",
    "run.eval_every=150",
    "run.eval_episodes=2",
    "run.checkpoint_every=100000",
    "run.log_every=50",
    "run.progress=false",
    "redq.random_steps=100",
    "redq.utd_ratio=1",
    "redq.batch_size=32",
    "redq.hidden_sizes=32",
    "redq.num_critics=3",
    "redq.buffer_size=1000",
    "redq.precision=float32",
]


def tiny(*extra: str):
    return load_config(None, [*TINY, *extra])


def checksums(summaries):
    return [s["actor_checksum"] for s in summaries]


# ------------------------------------------------------------------------------------------- the core
def test_core_rows_each_equal_a_solo_core_of_their_scenario():
    """One batch whose rows differ in scheme, jitter, task ranges and layout steps every row exactly as a solo
    core of that row's scenario, step for step."""
    base = ScenarioConfig(num_users=4, num_slots=6)
    rows = [
        base,
        ScenarioConfig(num_users=4, num_slots=6, scheme="untreated", jitter_std_m=4.0),
        ScenarioConfig(num_users=4, num_slots=6, scheme="random_move", task_bits_range=(1.5e6, 1.75e6)),
        ScenarioConfig(num_users=4, num_slots=6, scheme="projection", layout_seed=7),
        ScenarioConfig(num_users=4, num_slots=6, scheme="no_compression", task_density_range=(800.0, 900.0)),
        ScenarioConfig(num_users=4, num_slots=6, scheme="conventional"),
    ]
    batch = MecCore(base, len(rows), rows=rows)
    solos = [MecCore(r, 1) for r in rows]
    batch.reset([np.random.default_rng(10 + b) for b in range(len(rows))])
    for b, core in enumerate(solos):
        core.reset([np.random.default_rng(10 + b)])
    rng = np.random.default_rng(0)
    for _ in range(6):
        flat = rng.random((len(rows), batch.action_dim))
        got = batch.step(batch.split_flat_actions(flat))
        for b, core in enumerate(solos):
            want = core.step(core.split_flat_actions(flat[b : b + 1]))
            for name, value in want._asdict().items():
                assert np.array_equal(getattr(got, name)[b], value[0]), (b, name)
        assert np.array_equal(batch.observe("agents")[3], solos[3].observe("agents")[0])


def test_core_rows_may_differ_only_in_values_that_keep_the_shapes():
    with pytest.raises(ValueError, match="row 1 differs in deadline_s"):
        MecCore(ScenarioConfig(), 2, rows=[ScenarioConfig(), ScenarioConfig(deadline_s=1.0)])


def test_population_members_must_share_their_shape():
    with pytest.raises(ConfigError, match=r"member 1 differs from member 0 in scenario.num_users"):
        Trainer([tiny(), tiny("scenario.num_users=4")], ["a", "b"])
    with pytest.raises(ConfigError, match=r"redq.batch_size"):
        Trainer([tiny(), tiny("redq.batch_size=16")], ["a", "b"])


# ------------------------------------------------------------------------------------ independence
class CoupledTrainer(Trainer):
    """A deliberately broken population: member p learns from member (p + 1)'s replay rows (one shared buffer)."""

    def _new_buffer(self) -> ReplayBuffer:
        buf = super()._new_buffer()
        sample = buf.sample

        def shared(n, generators):
            b = sample(n, generators)
            return Batch(*(f.roll(-1, dims=0) for f in b))

        buf.sample = shared  # type: ignore[method-assign]
        return buf


def _population(tmp_path: Path, name: str, cfgs, trainer=Trainer):
    dirs = [tmp_path / name / f"m{p}" for p in range(len(cfgs))]
    return trainer(cfgs, dirs, tmp_path / name / "population").run()


def test_a_members_numbers_depend_on_its_own_seed_and_settings_alone(tmp_path):
    base = _population(tmp_path, "base", [tiny("run.seed=0"), tiny("run.seed=1"), tiny("run.seed=2")])
    seed_changed = _population(tmp_path, "seed", [tiny("run.seed=0"), tiny("run.seed=9"), tiny("run.seed=2")])
    jitter_changed = _population(
        tmp_path, "jitter", [tiny("run.seed=0"), tiny("run.seed=1"), tiny("run.seed=2", "scenario.jitter_std_m=4.0")]
    )
    a, b, c = checksums(base), checksums(seed_changed), checksums(jitter_changed)
    assert b[0] == a[0] and b[2] == a[2] and b[1] != a[1]
    assert c[:2] == a[:2] and c[2] != a[2]
    # (Across P or positions a member is equal in distribution, not bit for bit: CPU kernels round a tensor's
    # vectorised body and its tail differently; one update agrees to float tolerance, the next test.)
    # The negative control: members that share one buffer are coupled, and the same check catches it.
    coupled = checksums(
        _population(tmp_path, "coupled", [tiny("run.seed=0"), tiny("run.seed=1"), tiny("run.seed=2")], CoupledTrainer)
    )
    coupled_seed = checksums(
        _population(
            tmp_path, "coupled_seed", [tiny("run.seed=0"), tiny("run.seed=9"), tiny("run.seed=2")], CoupledTrainer
        )
    )
    assert coupled_seed[0] != coupled[0]  # member 0 moved although only member 1's seed changed


def _learners(kind):
    """A population of three (seeds 3, 7, 11) and a solo learner of seed 7, REDQ or MA-REDQ, on a small scenario."""
    from marl_mec.algos.registry import ma_actor_spec
    from marl_mec.config import MaRedqConfig, ScenarioConfig
    from marl_mec.envs import MecCore

    if kind == "redq":
        cfg = RedqConfig(num_critics=4, num_target_min=2, hidden_sizes=32, batch_size=16, precision="float32")
        return REDQ(5, 2, cfg, seed=[3, 7, 11]), REDQ(5, 2, cfg, seed=7), 5, 2
    cfg = MaRedqConfig(num_critics=4, num_target_min=2, hidden_sizes=32, batch_size=16, precision="float32")
    layout = MecCore(ScenarioConfig(num_users=3)).agent_layout()
    spec = ma_actor_spec(layout, cfg.hidden_sizes, cfg.num_hidden_layers, cfg.share_user_actor)
    obs, act = spec["obs_dim"], spec["act_dim"]
    make = lambda seed: REDQ(obs, act, cfg, seed=seed, actor_spec=spec, critic_obs_dim=layout["state_dim"])  # noqa: E731
    return make([3, 7, 11]), make(7), obs, act


@pytest.mark.parametrize("kind", ["redq", "ma-redq"])
def test_a_members_first_critic_update_equals_a_solo_learners_on_the_same_batch(kind):
    pop, solo, obs, act = _learners(kind)
    rng = np.random.default_rng(0)
    data = [
        rng.random((3, 40, obs)),
        rng.uniform(-1, 1, (3, 40, act)),
        -rng.random((3, 40)),
        rng.random((3, 40, obs)),
        np.zeros((3, 40)),
    ]
    pbuf, sbuf = ReplayBuffer(obs, act, 100, population=3), ReplayBuffer(obs, act, 100)
    pbuf.add_batch(*data)
    sbuf.add_batch(*(d[1:2] for d in data))  # the solo learner holds member 1's transitions
    batch = pbuf.sample(16, pop.generators)
    sbatch = sbuf.sample(16, solo.generators)
    assert torch.equal(batch.obs[1], sbatch.obs[0])  # the same draws from the same seed
    before = {k: v.clone() for k, v in pop.critic.state_dict().items()}
    pop.critic_update(batch)
    solo.critic_update(sbatch)
    for name, a in pop.critic.state_dict().items():
        b, rows = solo.critic.state_dict()[name], a.shape[0] // 3
        assert torch.allclose(a[rows : 2 * rows], b, atol=1e-6)
        for p in range(3):  # every member's every tensor moved: an update that did nothing would fail here
            assert not torch.equal(a[p * rows : (p + 1) * rows], before[name][p * rows : (p + 1) * rows]), (name, p)


# --------------------------------------------------------------------------------- learning, spread
LEARN = [
    "scenario.num_users=3",
    "scenario.num_slots=10",
    "run.total_steps=2000",
    "run.eval_every=1000",
    "run.eval_episodes=5",
    "run.checkpoint_every=100000",
    "run.log_every=500",
    "run.progress=false",
    "redq.random_steps=300",
    "redq.utd_ratio=1",
    "redq.batch_size=64",
    "redq.hidden_sizes=64",
    "redq.num_critics=4",
    "redq.buffer_size=5000",
    "redq.actor_lr=1e-3",
    "redq.precision=float32",
]


@pytest.mark.slow  # minutes of training: `pytest -m slow`
def test_members_land_inside_the_spread_of_solo_runs_and_a_no_learning_control_does_not(tmp_path):
    seeds = (0, 1, 2)
    solo = [train(load_config(None, [*LEARN, f"run.seed={s}"]), tmp_path / f"solo{s}")["energy_J_mean"] for s in seeds]
    members = [
        s["energy_J_mean"]
        for s in _population(tmp_path, "pop", [load_config(None, [*LEARN, f"run.seed={s}"]) for s in seeds])
    ]
    # The spread of the solo runs, widened by a tenth of its width: a member is not its solo run bit for bit (the
    # batched kernels round differently), only the same learner on the same seed.
    lo, hi = min(solo) - 0.1 * (max(solo) - min(solo)), max(solo) + 0.1 * (max(solo) - min(solo))
    assert all(lo <= e <= hi for e in members), (members, solo)
    off = ["redq.actor_lr=1e-12", "redq.critic_lr=1e-12", "redq.alpha_lr=1e-12"]
    control = [
        s["energy_J_mean"]
        for s in _population(tmp_path, "off", [load_config(None, [*LEARN, *off, f"run.seed={s}"]) for s in seeds])
    ]
    assert all(e > hi for e in control), (control, solo)


# ----------------------------------------------------------------------------- run directories, resume
def test_train_seeds_writes_a_solo_run_directory_per_member(tmp_path):
    from marl_mec.cli import main

    out = tmp_path / "pop"
    sets = [x for kv in TINY for x in ("--set", kv)]
    assert main(["train", *sets, "--seeds", "4", "5", "--run-dir", str(out), "--no-baselines"]) == 0
    for s in (4, 5):
        member = out / f"seed_{s}"
        assert {p.name for p in member.iterdir() if not p.name.startswith("events")} == {
            "config.yaml",
            "eval.csv",
            "summary.json",
            "actor.pt",
        }
        assert any(p.name.startswith("events.out.tfevents") for p in member.iterdir())
        assert json.loads((member / "summary.json").read_text())["seed"] == s
        assert main(["evaluate", str(member), "--episodes", "1"]) == 0  # read as any run is
    assert json.loads((out / "population" / "population.json").read_text())["seeds"] == [4, 5]
    assert main(["train", *sets, "--seeds", "4", "5", "--run-dir", str(out)]) == 2  # holds a run: refused


def _wait_for(path: Path, step: int, proc: subprocess.Popen, timeout: float = 120.0) -> None:
    from marl_mec.training.checkpoint import CheckpointError, load_checkpoint

    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if proc.poll() is not None:
            raise AssertionError(f"the run ended (status {proc.returncode}) before its checkpoint at step {step}")
        try:
            if load_checkpoint(path)["loop"]["step"] >= step:
                return
        except (CheckpointError, KeyError, OSError):
            pass
        time.sleep(0.05)
    raise AssertionError(f"no checkpoint at step {step} within {timeout} s")


@pytest.mark.parametrize("compiled", [False, pytest.param(True, marks=pytest.mark.slow, id="compiled")])
def test_a_population_killed_with_sigkill_resumes_bit_for_bit(tmp_path, compiled):
    """Also with ``redq.compile: true`` (slow: each process compiles): the resumed process compiles the same kernels."""
    if compiled and (why := compile_blocker(torch.device("cpu"))):
        pytest.skip(why)
    extra = ["redq.compile=true"] if compiled else []
    sets = [
        x
        for kv in [*TINY, "run.total_steps=600", "run.checkpoint_every=100", "run.eval_every=200", *extra]
        for x in ("--set", kv)
    ]
    cli = [sys.executable, "-m", "marl_mec.cli", "train", *sets, "--seeds", "0", "1", "--no-baselines", "--run-dir"]
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    subprocess.run([*cli, str(tmp_path / "full")], check=True, capture_output=True, env=env)
    proc = subprocess.Popen(
        [*cli, str(tmp_path / "killed")], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env
    )
    _wait_for(tmp_path / "killed" / "population" / "checkpoints" / "latest.pt", 300, proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not (tmp_path / "killed" / "seed_0" / "summary.json").exists()
    done = subprocess.run(
        [sys.executable, "-m", "marl_mec.cli", "train", "--resume", str(tmp_path / "killed"), "--no-baselines"],
        capture_output=True,
        env=env,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    for s in (0, 1):
        full, killed = (
            json.loads((tmp_path / d / f"seed_{s}" / "summary.json").read_text()) for d in ("full", "killed")
        )
        assert full["actor_checksum"] == killed["actor_checksum"] and killed["steps_this_session"] < 600
        rows = [read_eval_csv(tmp_path / d / f"seed_{s}" / "eval.csv", clocks=False) for d in ("full", "killed")]
        assert rows[0] == rows[1]


def test_population_resume_refuses_another_configuration(tmp_path):
    from marl_mec.training.checkpoint import CheckpointError

    cfgs = [tiny("run.seed=0"), tiny("run.seed=1")]
    train_population(cfgs, [tmp_path / "a", tmp_path / "b"], tmp_path / "pop")
    other = [tiny("run.seed=0"), tiny("run.seed=2")]
    with pytest.raises(CheckpointError, match="member 1"):
        train_population(other, [tmp_path / "a", tmp_path / "b"], tmp_path / "pop", resume=True)


# ------------------------------------------------------------------- MA-REDQ populations, SIGTERM, M = 2
MA_TINY = [x.replace("redq.", "ma_redq.") if x.startswith("redq.") else x for x in TINY] + ["run.algo=ma-redq"]


def ma_tiny(*extra: str):
    return load_config(None, [*MA_TINY, *extra])


def test_ma_redq_members_depend_on_their_own_seed_alone(tmp_path):
    base = _population(tmp_path, "base", [ma_tiny("run.seed=0"), ma_tiny("run.seed=1"), ma_tiny("run.seed=2")])
    changed = _population(tmp_path, "seed", [ma_tiny("run.seed=0"), ma_tiny("run.seed=9"), ma_tiny("run.seed=2")])
    a, b = checksums(base), checksums(changed)
    assert b[0] == a[0] and b[2] == a[2] and b[1] != a[1]
    # the negative control: members sharing one buffer are coupled, and the same check catches it
    coupled = [ma_tiny("run.seed=0"), ma_tiny("run.seed=1"), ma_tiny("run.seed=2")]
    coupled_seed = [ma_tiny("run.seed=0"), ma_tiny("run.seed=9"), ma_tiny("run.seed=2")]
    c, d = (
        checksums(_population(tmp_path, n, cfgs, CoupledTrainer)) for n, cfgs in (("c", coupled), ("d", coupled_seed))
    )
    assert d[0] != c[0]


def test_an_ma_redq_population_stopped_by_sigterm_checkpoints_and_resumes_bit_for_bit(tmp_path):
    sets = [x for kv in [*MA_TINY, "run.total_steps=600", "run.checkpoint_every=100000"] for x in ("--set", kv)]
    cli = [sys.executable, "-m", "marl_mec.cli", "train", *sets, "--seeds", "0", "1", "--no-baselines", "--run-dir"]
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    subprocess.run([*cli, str(tmp_path / "full")], check=True, capture_output=True, env=env)
    # training has begun: its first evaluation
    rc, err = sigterm_when([*cli, str(tmp_path / "stopped")], tmp_path / "stopped" / "seed_0" / "eval.csv", env=env)
    assert rc == 128 + signal.SIGTERM, err  # checkpointed and stopped, said so
    assert (tmp_path / "stopped" / "population" / "checkpoints" / "latest.pt").is_file()
    assert not (tmp_path / "stopped" / "seed_0" / "summary.json").exists()
    resume = [sys.executable, "-m", "marl_mec.cli", "train", "--resume", str(tmp_path / "stopped"), "--no-baselines"]
    done = subprocess.run(resume, capture_output=True, env=env, text=True)
    assert done.returncode == 0, done.stderr
    for s in (0, 1):
        full, stopped = (
            json.loads((tmp_path / d / f"seed_{s}" / "summary.json").read_text()) for d in ("full", "stopped")
        )
        assert full["actor_checksum"] == stopped["actor_checksum"] and stopped["steps_this_session"] < 600


def test_a_run_with_two_uavs_resumes_bit_for_bit(tmp_path):
    two = ["scenario.num_uavs=2", "scenario.num_users=4", "run.checkpoint_every=150"]
    full = train(tiny(*two), tmp_path / "full")
    train(tiny(*two, "run.total_steps=150"), tmp_path / "part")  # stopped at 150 with its checkpoint
    resumed = train(tiny(*two), tmp_path / "part", resume=tmp_path / "part")
    assert resumed["steps_this_session"] == 150 and resumed["actor_checksum"] == full["actor_checksum"]
    rows = [read_eval_csv(tmp_path / d / "eval.csv", clocks=False) for d in ("full", "part")]
    assert rows[0] == rows[1]


def test_a_batch_resumes_from_previous_pt_when_latest_is_corrupt(tmp_path, capsys):
    from marl_mec.studies.units import Job, Unit, run_unit

    over = (*TINY, "run.checkpoint_every=100", "run.seed=3")
    full = train(load_config(None, list(over)), tmp_path / "full")
    run = tmp_path / "run"
    train(load_config(None, [*over, "run.total_steps=250"]), run)  # checkpoints at 100, 200 (previous), 250 (latest)
    (run / "summary.json").unlink()  # as if it had stopped there
    latest = run / "checkpoints" / "latest.pt"
    latest.write_bytes(latest.read_bytes()[:-100])  # a crash while writing
    run_unit(Unit((Job(str(run), over),)))
    err = capsys.readouterr().err
    assert "corrupt" in err and err.rstrip().endswith(f"resuming from {run / 'checkpoints' / 'previous.pt'}")
    summary = json.loads((run / "summary.json").read_text())
    # from previous.pt at step 200: 100 steps to go (from the latest, at 250, it would have been 50)
    assert summary["actor_checksum"] == full["actor_checksum"] and summary["steps_this_session"] == 100
