"""Loading never runs code: checkpoints and exported policies are weights-only data, crafted files are refused
without their payload running, and the env travels as its state (tapes and arrays), not as a pickled object."""

import hashlib
import io
import json
import os
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

from marl_mec.cli import main
from marl_mec.config import load_config
from marl_mec.envs import MecEnv, MecVectorEnv
from marl_mec.training.checkpoint import CheckpointError, load_checkpoint, load_policy_file, to_arrays, to_tensors
from marl_mec.training.env_state import EpisodeLog, env_state, restore_env
from marl_mec.training.run import train

TINY = [
    "scenario.num_users=3",
    "scenario.num_slots=10",
    "run.eval_episodes=1",
    "run.progress=false",
    "redq.random_steps=30",
    "redq.utd_ratio=1",
    "redq.batch_size=16",
    "redq.hidden_sizes=16",
    "redq.buffer_size=200",
    "redq.num_critics=2",
    "run.total_steps=45",
    "run.eval_every=45",
    "run.checkpoint_every=45",
]


class Payload:
    """Unpickling this runs a shell command that creates ``marker``."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return os.system, (f"touch {self.marker}",)


def write_checkpoint(path: Path, payload) -> None:
    """A checkpoint file with a valid checksum trailer, so that loading reaches the unpickling."""
    buf = io.BytesIO()
    torch.save(payload, buf)
    body = buf.getvalue()
    path.write_bytes(body + b"\n#sha256:" + hashlib.sha256(body).hexdigest().encode())


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    run = tmp_path_factory.mktemp("runs") / "tiny"
    train(load_config(None, TINY), run)
    return run


def leaves(tree):
    if isinstance(tree, dict):
        for v in tree.values():
            yield from leaves(v)
    elif isinstance(tree, list | tuple):
        for v in tree:
            yield from leaves(v)
    else:
        yield tree


def test_checkpoint_and_policy_hold_only_tensors_and_plain_data(finished_run):
    for payload in (load_checkpoint(finished_run), load_policy_file(finished_run / "actor.pt")):
        kinds = {type(x) for x in leaves(payload)}
        assert kinds <= {torch.Tensor, int, float, str, bool, type(None)}, kinds  # no bytes: no pickle inside
    assert load_checkpoint(finished_run)["env"]["kind"] == "state_dict"


def test_crafted_policy_file_is_refused_and_its_payload_never_runs(finished_run, tmp_path, capsys):
    marker = tmp_path / "ran"
    actor = finished_run / "actor.pt"
    good = actor.read_bytes()
    try:
        torch.save({"actor": Payload(marker), "obs_dim": 10, "act_dim": 12}, actor)
        with pytest.raises(CheckpointError, match="holds a Python object"):
            load_policy_file(actor)
        assert main(["evaluate", str(finished_run), "--episodes", "1"]) == 2
        err = capsys.readouterr().err
        assert "actor.pt" in err and "refused" in err and "Traceback" not in err
        assert not marker.exists()
        torch.load(actor, weights_only=False)  # the control: the payload is live where anything is unpickled
        assert marker.exists()
    finally:
        actor.write_bytes(good)


def test_crafted_checkpoint_is_refused_and_nothing_changes(finished_run, tmp_path, capsys):
    marker = tmp_path / "ran"
    latest = finished_run / "checkpoints" / "latest.pt"
    good = latest.read_bytes()
    before = {p.name: p.read_bytes() for p in finished_run.iterdir() if p.is_file()}
    try:
        write_checkpoint(latest, {"format": 2, "env": Payload(marker)})
        crafted = latest.read_bytes()
        assert main(["train", "--resume", str(finished_run), "--total-steps", "60", "--no-progress"]) == 2
        err = capsys.readouterr().err
        assert "latest.pt" in err and "refused without running it" in err and "Traceback" not in err
        assert not marker.exists()
        assert latest.read_bytes() == crafted
        assert {p.name: p.read_bytes() for p in finished_run.iterdir() if p.is_file()} == before
    finally:
        latest.write_bytes(good)


def test_old_format_checkpoint_is_refused_with_a_message(tmp_path):
    old = tmp_path / "old.pt"
    write_checkpoint(old, {"format": 1, "obs": np.zeros(10), "env": b"pickled env"})  # what 0.1 wrote
    with pytest.raises(CheckpointError, match="format 1"):
        load_checkpoint(old)
    write_checkpoint(old, {"format": 1, "obs": torch.zeros(10)})
    with pytest.raises(CheckpointError, match="found format 1.*not migrated"):
        load_checkpoint(old)


@pytest.mark.parametrize(
    "content,match",
    [
        (b"not a torch file at all", "cannot be read as torch data"),
        ({"weights": {}}, "not a marl-mec policy file"),
        ({"actor": {"w": torch.zeros(2)}, "obs_dim": 10, "act_dim": 12}, "does not fit the run's config"),
    ],
)
def test_malformed_policy_file_gives_a_clear_error(finished_run, capsys, content, match):
    actor = finished_run / "actor.pt"
    good = actor.read_bytes()
    try:
        if isinstance(content, bytes):
            actor.write_bytes(content)
        else:
            torch.save(content, actor)
        assert main(["evaluate", str(finished_run), "--episodes", "1"]) == 2
        err = capsys.readouterr().err
        assert "actor.pt" in err and match in err and "Traceback" not in err
    finally:
        actor.write_bytes(good)


def roundtrip(state):
    """Through a weights-only file, as a checkpoint carries it."""
    buf = io.BytesIO()
    torch.save(to_tensors(state), buf)
    buf.seek(0)
    return to_arrays(torch.load(buf, weights_only=True))


@pytest.mark.parametrize(
    "cfg", [dict(num_users=3, num_slots=8), dict(num_users=3, num_slots=8, fading="sampled", randomize_layout=True)]
)
def test_env_state_continues_bit_for_bit(cfg):
    a = MecEnv(**cfg)
    a.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(5):
        a.step(rng.random(a.action_space.shape))
    b = MecEnv(**cfg)
    b.load_state_dict(roundtrip(a.state_dict()))
    for _ in range(2):  # to the end of this episode (its totals include the slots before the save), then a new one
        for _ in range(8 if _ else 3):
            act = rng.random(a.action_space.shape)
            oa, ra, _, ta, ia = a.step(act)
            ob, rb, _, tb, ib = b.step(act)
            assert np.array_equal(oa, ob) and ra == rb and ta == tb
            for k in ia["slot"]:
                assert np.array_equal(ia["slot"][k], ib["slot"][k]), k
        assert ia["episode_totals"] == ib["episode_totals"]
        assert np.array_equal(a.reset()[0], b.reset()[0])


def test_env_state_refuses_another_scenario():
    a = MecEnv(num_users=3, num_slots=8)
    a.reset(seed=0)
    b = MecEnv(num_users=4, num_slots=8)
    b.reset(seed=0)
    b.step(b.action_space.sample())
    with pytest.raises(ValueError, match="env state: 4 agents"):
        b.load_state_dict(a.state_dict())
    a.parallel.agents = []  # past the agents check: the core's own
    before = b.state_dict()
    with pytest.raises(ValueError, match=r"\(K, M, N\)"):
        b.load_state_dict(a.state_dict())
    after = b.state_dict()
    assert all(np.array_equal(x, y) for x, y in zip(leaves(before), leaves(after), strict=True))


def test_vector_env_state_continues_through_autoreset():
    a, b = MecVectorEnv(3, num_users=2, num_slots=4), MecVectorEnv(3, num_users=2, num_slots=4)
    a.reset(seed=1)
    rng = np.random.default_rng(0)
    for _ in range(3):
        a.step(rng.random(a.action_space.shape))
    b.load_state_dict(roundtrip(a.state_dict()))
    for _ in range(7):
        act = rng.random(a.action_space.shape)
        oa, ra, _, ta, _ = a.step(act)
        ob, rb, _, tb, _ = b.step(act)
        assert np.array_equal(oa, ob) and np.array_equal(ra, rb) and np.array_equal(ta, tb)


def test_foreign_env_is_restored_by_replaying_its_episode():
    make = lambda: gym.make("Pendulum-v1")  # noqa: E731
    env, log = make(), EpisodeLog()
    obs, _ = log.reset(env, seed=5)
    rng = np.random.default_rng(0)
    for i in range(260):  # past a truncation at 200: the second episode starts from the generator, not a seed
        obs, _, term, trunc, _ = log.step(env, rng.uniform(-2, 2, 1))
        if term or trunc:
            obs, _ = log.reset(env)
    saved = roundtrip(env_state(env, log))
    assert saved["kind"] == "replay" and "rng" in saved["start"] and len(saved["actions"]) == 60
    log2 = EpisodeLog()
    env2 = restore_env(make, saved, obs, log2)
    for _ in range(200):
        a = rng.uniform(-2, 2, 1)
        o1, r1, *_ = log.step(env, a)
        o2, r2, *_ = log2.step(env2, a)
        assert np.array_equal(o1, o2) and r1 == r2
    with pytest.raises(CheckpointError, match="did not reach the saved observation"):
        restore_env(make, saved, obs + 1.0, EpisodeLog())


def test_config_option_on_every_verb_that_takes_one(tmp_path, capsys):
    smoke = str(Path(__file__).resolve().parents[1] / "configs" / "smoke.yaml")
    assert main(["scenario", "check", "--config", smoke]) == 0
    assert main(["scenario", "show", "--config", smoke, "--json"]) == 0
    assert json.loads(capsys.readouterr().out.split("\n", 1)[1])["run.total_steps"] == 400
    assert main(["scenario", "check"]) == 2 and "CONFIG" in capsys.readouterr().err
    assert main(["scenario", "check", smoke, "--config", smoke]) == 2 and "once" in capsys.readouterr().err
    run = tmp_path / "r"
    assert (
        main(
            [
                "train",
                "--algo",
                "redq",
                "--config",
                smoke,
                "--total-steps",
                "20",
                "--run-dir",
                str(run),
                "--no-progress",
                "--set",
                "run.eval_every=20",
                "--set",
                "run.eval_episodes=1",
            ]
        )
        == 0
    )
    assert json.loads((run / "summary.json").read_text())["steps"] == 20


def test_no_call_in_the_package_can_unpickle():
    """Every torch.load passes weights_only=True; nothing imports pickle, dill, shelve, marshal or joblib."""
    import ast

    root = Path(__file__).resolve().parents[1] / "marl_mec"
    loads = []
    for path in root.rglob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import | ast.ImportFrom):
                names = [a.name for a in node.names] + ([node.module] if isinstance(node, ast.ImportFrom) else [])
                assert not {"pickle", "dill", "shelve", "marshal", "joblib", "cloudpickle"} & set(names), path
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "load":
                owner = ast.unparse(node.func.value)
                if owner == "torch":
                    kw = {k.arg: ast.unparse(k.value) for k in node.keywords}
                    assert kw.get("weights_only") == "True", f"{path}: {ast.unparse(node)}"
                    loads.append(path.name)
                assert owner not in ("np", "numpy", "pickle"), f"{path}: {ast.unparse(node)}"
    assert loads == ["checkpoint.py"]
