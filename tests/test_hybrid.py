"""The hybrid learner (``--algo hybrid``): REDQ flies the UAV, the reference's slot solver makes every other
decision of each slot, in training and in acting; its runs resume bit for bit and evaluate again identically."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from marl_mec.algos.reference import HybridPolicy, ReferencePolicy
from marl_mec.algos.registry import policy_from_file
from marl_mec.cli import main
from marl_mec.config import load_config
from marl_mec.envs import MecEnv, MecVectorEnv
from marl_mec.training.recorder import read_eval_csv
from marl_mec.training.resolve import make_collector
from marl_mec.training.run import train

TINY = [
    "run.algo=hybrid",
    "scenario.num_users=3",
    "scenario.num_slots=10",
    "run.eval_episodes=2",
    "run.log_every=20",
    "run.progress=false",
    "hybrid.random_steps=60",
    "hybrid.utd_ratio=2",
    "hybrid.batch_size=32",
    "hybrid.hidden_sizes=32",
    "hybrid.buffer_size=1000",
    "hybrid.num_critics=4",
    "reference.gamma_points=21",
    "reference.cpu_units=12",
]


def into_ball(solver, flight):
    """Each UAV's move of ``flight`` (3 M actions) shrunk to at most the robust radius, by hand."""
    limit = solver.radius / solver.scenario.max_step_m
    out = []
    for m in np.reshape(flight, (-1, 3)):
        n = np.linalg.norm(m)
        out.append(m * limit / n if n > limit else m)
    return np.concatenate(out)


def tiny(steps, *extra):
    return load_config(None, [*TINY, f"run.total_steps={steps}", *extra])


@pytest.mark.parametrize("uavs,scale", [(1, 0.0), (2, 0.0), (1, 0.5), (2, 0.5)])
def test_the_learner_acts_only_through_the_displacement(uavs, scale):
    """In training the collector steps (the learner's 3 numbers a UAV, the solver's decisions on the state it saw):
    the same transitions as the whole action built from the reference's slot solver by hand, rows of a population
    each with the solver of its own scenario. A residual flight (``scale`` > 0) is the reference's own flight plus
    ``scale`` times the learner's numbers, each UAV's move shrunk into the robust ball."""
    cfg = tiny(100, "run.num_envs=2", f"scenario.num_uavs={uavs}", f"hybrid.residual_scale={scale}")
    members = [cfg, cfg.with_overrides(["scenario.scheme=no_compression", "run.seed=1"])]
    collector = make_collector(cfg, members)
    assert collector.action_space.shape == (3 * uavs,)
    by_hand = MecVectorEnv(4, cfg.scenario, observation="state", rows=[m.scenario for m in members for _ in range(2)])
    solvers = [ReferencePolicy(m.scenario, m.run.reference) for m in members for _ in range(2)]
    obs = collector.reset(seed=7)
    mine, _ = by_hand.reset(seed=7)
    rng = np.random.default_rng(0)
    for _ in range(12):  # across the end of an episode
        np.testing.assert_array_equal(obs, mine)
        move = rng.uniform(-1, 1, (4, 3 * uavs))
        flight = move
        if scale:
            flight = np.stack([into_ball(s, s.act(o)[: 3 * uavs] + scale * m) for s, o, m in zip(solvers, mine, move)])
        whole = np.concatenate([flight, np.stack([s.slot_actions(o) for s, o in zip(solvers, mine)])], axis=1)
        out = collector.step(move)
        nxt, reward, _, truncated, _ = by_hand.step(whole)
        # the same transitions; the ball's shrinking by hand rounds differently in the last bit
        same = np.testing.assert_array_equal if not scale else lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-12)
        same(out.reward, reward)
        same(out.next_obs, nxt)
        obs, mine = out.obs, (by_hand.reset()[0] if truncated.all() else nxt)
    # the solvers differ where the members' scenarios do: member 1 plans without compression
    assert collector.solvers[0] is collector.solvers[1] and collector.solvers[2] is not collector.solvers[0]


def test_the_acting_policy_is_the_actor_s_flight_and_the_solver_s_slot():
    cfg = tiny(100)

    class Flight:
        def act(self, obs, deterministic=True):
            return np.full((*np.shape(obs)[:-1], 3), 0.25)

    solver = ReferencePolicy(cfg.scenario, cfg.run.reference)
    policy = HybridPolicy(Flight(), solver)
    obs = MecVectorEnv(3, cfg.scenario).reset(seed=2)[0]
    acts = policy.act(obs)
    assert acts.shape == (3, 3 * 3 + 3)
    np.testing.assert_array_equal(acts[:, :3], 0.25)
    np.testing.assert_array_equal(acts[:, 3:], solver.slot_actions(obs))
    # the reference is the same solver with its greedy flight
    np.testing.assert_array_equal(solver.act(obs[0])[3:], solver.slot_actions(obs[0]))


def test_a_residual_flight_with_no_correction_is_the_reference():
    """At a correction of zero the residual hybrid acts the reference's whole action; a correction moves only the
    flight, by its scale, and never beyond the robust radius (the speed chance constraint: no outage is bought)."""
    cfg = tiny(100)

    class Flight:
        def __init__(self, value):
            self.value = value

        def act(self, obs, deterministic=True):
            return np.full((*np.shape(obs)[:-1], 3), self.value)

    solver = ReferencePolicy(cfg.scenario, cfg.run.reference)
    obs = MecVectorEnv(3, cfg.scenario).reset(seed=4)[0]
    reference = np.stack([solver.act(o) for o in obs])
    np.testing.assert_array_equal(HybridPolicy(Flight(0.0), solver, 0.3).act(obs), reference)
    moved = HybridPolicy(Flight(1.0), solver, 0.3).act(obs)
    by_hand = np.stack([into_ball(solver, r + 0.3) for r in reference[:, :3]])
    np.testing.assert_allclose(moved[:, :3], by_hand, rtol=1e-12)
    assert (moved[:, :3] != reference[:, :3]).any()
    speed = np.linalg.norm(moved[:, :3], axis=1) * cfg.scenario.max_step_m
    assert speed.max() <= solver.radius * (1 + 1e-12) and np.isclose(speed.max(), solver.radius)  # shrunk onto it
    np.testing.assert_array_equal(moved[:, 3:], reference[:, 3:])


def test_a_residual_hybrid_keeps_its_scale_in_its_policy_file(tmp_path, capsys):
    """The residual scale travels in ``actor.pt`` (a plain number): the run evaluates again to the same energy, and
    a file whose scale is out of range is refused by name."""
    run = train(tiny(100, "run.eval_every=100", "hybrid.residual_scale=0.5"), tmp_path / "res")
    saved = torch.load(tmp_path / "res" / "actor.pt", weights_only=True)
    assert saved["residual_scale"] == 0.5
    capsys.readouterr()
    assert main(["evaluate", str(tmp_path / "res"), "--episodes", "2"]) == 0
    assert json.loads(capsys.readouterr().out)["energy_J_mean"] == pytest.approx(run["energy_J_mean"], rel=1e-12)
    with pytest.raises(ValueError, match="residual_scale"):
        policy_from_file(saved | {"residual_scale": 7.0}, MecEnv(tiny(100).scenario))


def test_a_hybrid_run_resumes_bit_for_bit_and_evaluates_again_identically(tmp_path, capsys):
    full = train(tiny(200, "run.eval_every=100", "run.checkpoint_every=100"), tmp_path / "full")
    train(tiny(100, "run.eval_every=100", "run.checkpoint_every=100"), tmp_path / "part")
    resumed = train(
        tiny(200, "run.eval_every=100", "run.checkpoint_every=100"), tmp_path / "part", resume=tmp_path / "part"
    )
    assert resumed["steps"] == 200 and resumed["actor_checksum"] == full["actor_checksum"]
    assert resumed["critic_updates"] == full["critic_updates"] > 0
    rows = lambda d: read_eval_csv(d / "eval.csv", clocks=False)  # noqa: E731
    assert rows(tmp_path / "part") == rows(tmp_path / "full")
    capsys.readouterr()
    assert main(["evaluate", str(tmp_path / "full"), "--episodes", "2"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["energy_J_mean"] == pytest.approx(full["energy_J_mean"], rel=1e-12)


def test_a_hybrid_of_several_uavs_flies_each_and_evaluates_again_identically(tmp_path, capsys):
    """With M = 2 the actor flies 6 numbers; its policy file rebuilds the whole action (the solver's M K weights,
    alpha and gamma) and evaluates again to the same energy; a policy of other UAVs is refused by name."""
    run = train(tiny(100, "scenario.num_uavs=2", "scenario.num_users=4", "run.eval_every=100"), tmp_path / "two")
    capsys.readouterr()
    assert main(["evaluate", str(tmp_path / "two"), "--episodes", "2"]) == 0
    assert json.loads(capsys.readouterr().out)["energy_J_mean"] == pytest.approx(run["energy_J_mean"], rel=1e-12)
    saved = torch.load(tmp_path / "two" / "actor.pt", weights_only=True)
    assert saved["act_dim"] == 6
    one = tiny(100, "scenario.num_users=4")
    with pytest.raises(ValueError, match="flying 6 of the actions"):
        policy_from_file(saved, MecEnv(one.scenario))


@pytest.mark.slow
def test_the_hybrid_learns_a_flight_and_its_control_does_not(tmp_path):
    """On K = 3 users and 10 slots the flight decides much of the energy (the reference's greedy flight: 0.21 J,
    hovering: 0.30 J). In 1,500 steps the hybrid's evaluation falls below the hover it starts from; the negative
    control, the same run with learning rates of 1e-12, stays where it started."""
    base = [
        "scenario.num_users=3",
        "scenario.num_slots=10",
        "run.eval_episodes=5",
        "run.progress=false",
        "run.total_steps=1500",
        "run.eval_every=500",
        "hybrid.random_steps=200",
        "hybrid.utd_ratio=2",
        "hybrid.batch_size=64",
        "hybrid.hidden_sizes=64",
        "hybrid.num_critics=4",
        "reference.gamma_points=41",
        "reference.cpu_units=20",
    ]
    frozen = ["hybrid.actor_lr=1e-12", "hybrid.critic_lr=1e-12", "hybrid.alpha_lr=1e-12"]
    learned = train(load_config(None, ["run.algo=hybrid", *base]), tmp_path / "learned")
    control = train(load_config(None, ["run.algo=hybrid", *base, *frozen]), tmp_path / "control")
    curve = [r["energy_J_mean"] for r in read_eval_csv(tmp_path / "learned" / "eval.csv")]
    flat = [r["energy_J_mean"] for r in read_eval_csv(tmp_path / "control" / "eval.csv")]
    assert learned["energy_J_mean"] < 0.95 * control["energy_J_mean"]
    assert curve[-1] < curve[0] and max(flat) - min(flat) < 1e-6 * flat[0]
