"""The learners by ``--algo`` name: their config section, the env view they learn from, how each trains (built
for the shared off-policy loop, or running its own loop into the run directory), and how its exported policy
(``actor.pt``) is rebuilt.

``run.algo``'s choices, each learner's config section (``run.<section>``), the resume checks, the policy files
``evaluate`` reads and how they are rebuilt all come from here; no other module names a learner.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import torch

from marl_mec.algos.base import Checkpoints, Learner, Reporter
from marl_mec.algos.policy import ActorPolicy, Policy
from marl_mec.algos.redq import REDQ
from marl_mec.config import ConfigError, ReferenceConfig


@dataclass(frozen=True)
class AlgoSpec:
    """One learner.

    :param name: the ``--algo`` value.
    :param section: its hyperparameters live in ``run.<section>``.
    :param observation: the env view it learns from: ``"state"`` (the paper's MDP) or ``"agents"`` (the joint
        observation of every agent, for decentralised actors with a centralised critic).
    :param kind: ``"off_policy"``: built by ``build`` and run on the shared loop (resumable, populations);
        ``"sb3"``: an SB3 algorithm with its own rollout loop (``marl_mec.algos.sb3``); ``"benchmarl"``: a
        BenchMARL algorithm with its own loop (``marl_mec.algos.benchmarl``, the extra); ``"planner"``: a
        non-learning policy, evaluated into the same run directory (``marl_mec.algos.reference``).
    :param build: ``(obs_dim, act_dim, hyperparameters, device, seeds, layout) -> Learner`` for off-policy learners,
        one member per seed (a population; a solo run is one seed); ``layout`` is the env's ``agent_layout()``
        (or ``None``).
    :param run: ``(config, open_reporter, make_env, checkpoints) -> summary`` for a learner with its own loop: it
        checks its settings, opens the run directory (``open_reporter() -> Reporter``), trains (or plans) and
        reports into it, evaluating on ``make_env()``, and closes it; a ``resumable`` one checkpoints through
        ``checkpoints`` (``Checkpoints``) and resumes from ``checkpoints.resumed``.
    :param doc: one line for ``--help``.
    :param resumable: a learner with its own loop that checkpoints and resumes bit for bit (the shared loop's
        learners always do).
    :param solves_slots: the learner acts the UAVs' displacements alone and the reference's slot solver makes the
        rest of each slot's decisions, in training (the collector) and in acting (``HybridPolicy``).
    """

    name: str
    section: str
    observation: str
    kind: str
    build: Callable[[int, int, Any, torch.device, list[int], dict[str, Any] | None], Learner] | None
    run: Callable[[Any, Callable[[], Reporter], Callable[[], gym.Env], Checkpoints], dict[str, Any]] | None
    doc: str
    solves_slots: bool = False
    resumable: bool = False


def _build_redq(obs_dim: int, act_dim: int, cfg: Any, device: torch.device, seeds: list[int], layout: Any) -> Learner:
    return REDQ(obs_dim, act_dim, cfg, device, seed=seeds)


def ma_actor_spec(layout: dict[str, Any], hidden: int, layers: int, share_user_actor: bool) -> dict[str, Any]:
    """The UAV and user actor groups over the env's agent layout (users shared with an index, or independent)."""
    groups = {name: dict(g, shared=True if name == "uav" else share_user_actor) for name, g in layout["groups"].items()}
    act_dim = sum(g["n_agents"] * g["act_dim"] for g in groups.values())
    obs_dim = max(g["obs_offset"] + g["n_agents"] * g["obs_dim"] for g in groups.values())
    return {"groups": groups, "obs_dim": obs_dim, "act_dim": act_dim, "hidden": hidden, "layers": layers}


def _build_ma_redq(
    obs_dim: int, act_dim: int, cfg: Any, device: torch.device, seeds: list[int], layout: Any
) -> Learner:
    if layout is None:
        raise ConfigError(
            "run.env: ma-redq needs the marl_mec env (allowed: marl_mec); it learns from every agent's own observation"
        )
    spec = ma_actor_spec(layout, cfg.hidden_sizes, cfg.num_hidden_layers, cfg.share_user_actor)
    return REDQ(obs_dim, act_dim, cfg, device, seed=seeds, actor_spec=spec, critic_obs_dim=layout["state_dim"])


def _run_sb3(
    cfg: Any, rec: Callable[[], Reporter], make_env: Callable[[], gym.Env], checkpoints: Checkpoints
) -> dict[str, Any]:
    from marl_mec.algos.sb3 import train_sb3  # SB3 is imported only by the runs that use it

    return train_sb3(cfg, rec, make_env, checkpoints)


def _run_reference(
    cfg: Any, rec: Callable[[], Reporter], make_env: Callable[[], gym.Env], checkpoints: Checkpoints
) -> dict[str, Any]:
    from marl_mec.algos.reference import run_reference

    return run_reference(cfg, rec, make_env)


def _run_benchmarl(
    cfg: Any, rec: Callable[[], Reporter], make_env: Callable[[], gym.Env], checkpoints: Checkpoints
) -> dict[str, Any]:
    from marl_mec.algos.benchmarl import require_benchmarl

    require_benchmarl()
    from marl_mec.algos.benchmarl.learner import train_benchmarl  # the benchmarl extra, imported only here

    return train_benchmarl(cfg, rec, make_env)


# BenchMARL's continuous-action algorithms (the benchmarl extra), each on the parallel env's groups uav and user
BENCHMARL = {
    "mappo": "BenchMARL MAPPO: PPO actors per group, a centralised critic on the state",
    "ippo": "BenchMARL IPPO: PPO actors and critics per group, on the agents' own observations",
    "masac": "BenchMARL MASAC: SAC actors per group, centralised Q critics on the state and joint action",
    "isac": "BenchMARL ISAC: SAC per group on the agents' own observations",
    "maddpg": "BenchMARL MADDPG: deterministic actors per group, centralised critics",
    "iddpg": "BenchMARL IDDPG: DDPG per group on the agents' own observations",
}

ALGOS: dict[str, AlgoSpec] = {
    a.name: a
    for a in (
        AlgoSpec("redq", "redq", "state", "off_policy", _build_redq, None, "REDQ on the paper's single-agent MDP"),
        AlgoSpec(
            "ma-redq",
            "ma_redq",
            "agents",
            "off_policy",
            _build_ma_redq,
            None,
            "multi-agent REDQ: UAV and user actors, one centralised critic ensemble on (state, joint action)",
        ),
        AlgoSpec(
            "ippo",
            "ippo",
            "agents",
            "sb3",
            None,
            _run_sb3,
            "SB3 PPO, one policy shared by every agent (SuperSuit)",
            resumable=True,
        ),
        AlgoSpec(
            "ppo",
            "ppo",
            "state",
            "sb3",
            None,
            _run_sb3,
            "SB3 PPO on the paper's single-agent MDP (batched-core VecEnv)",
            resumable=True,
        ),
        AlgoSpec(
            "a2c",
            "a2c",
            "state",
            "sb3",
            None,
            _run_sb3,
            "SB3 A2C on the paper's single-agent MDP (batched-core VecEnv)",
            resumable=True,
        ),
        AlgoSpec(
            "reference",
            "reference",
            "state",
            "planner",
            None,
            _run_reference,
            "no learning: per-slot optimisation of compression, relay and CPU split, greedy robust flight",
        ),
        AlgoSpec(
            "hybrid",
            "hybrid",
            "state",
            "off_policy",
            _build_redq,
            None,
            "REDQ learning the UAVs' flight, every slot's users' decisions and CPU splits by the reference's solver",
            solves_slots=True,
        ),
        *(
            AlgoSpec(f"benchmarl-{name}", "benchmarl", "agents", "benchmarl", None, _run_benchmarl, doc)
            for name, doc in BENCHMARL.items()
        ),
    )
}


# ------------------------------------------------------------------------------------------ policy files
@dataclass(frozen=True)
class PolicyFile:
    """One kind of ``actor.pt`` (its ``kind`` key; ``None``: an off-policy learner's stacked actor).

    :param sizes: its keys that must be positive ints.
    :param holds: ``"actor"`` (a state dict of tensors) or ``"reference"`` (a dict of ints: grid sizes).
    :param rebuild: ``(saved, env) -> Policy``, the acting policy for ``env`` (``ValueError`` when it does not fit).
    """

    sizes: tuple[str, ...]
    holds: str
    rebuild: Callable[[dict[str, Any], gym.Env], Policy]


def _rebuild_actor(saved: dict[str, Any], env: gym.Env) -> Policy:
    from marl_mec.algos.actors import actor_from_export

    if env.observation_space.shape != (saved["obs_dim"],) or env.action_space.shape != (saved["act_dim"],):
        raise ValueError(
            f"the env's spaces are {env.observation_space.shape}/{env.action_space.shape}; the actor was "
            f"trained on ({saved['obs_dim']},)/({saved['act_dim']},)"
        )
    return ActorPolicy(actor_from_export(saved), env.action_space)


def _rebuild_sb3(saved: dict[str, Any], env: gym.Env) -> Policy:
    from marl_mec.algos.sb3 import sb3_policy_from_export

    return sb3_policy_from_export(saved, env)


def _rebuild_shared(saved: dict[str, Any], env: gym.Env) -> Policy:
    from marl_mec.algos.sb3 import ippo_policy_from_export

    inner: Any = env.unwrapped  # one of this package's envs: it has agent_layout()
    return ippo_policy_from_export(saved, inner.agent_layout())


def _rebuild_reference(saved: dict[str, Any], env: gym.Env) -> Policy:
    from marl_mec.algos.reference import reference_from_export

    return reference_from_export(saved, env)


def _rebuild_benchmarl(saved: dict[str, Any], env: gym.Env) -> Policy:
    from marl_mec.algos.benchmarl import require_benchmarl

    require_benchmarl()
    from marl_mec.algos.benchmarl.learner import benchmarl_policy_from_export

    if env.observation_space.shape != (saved["obs_dim"],) or env.action_space.shape != (saved["act_dim"],):
        raise ValueError(
            f"the env's spaces are {env.observation_space.shape}/{env.action_space.shape}; the policy was "
            f"trained on ({saved['obs_dim']},)/({saved['act_dim']},)"
        )
    return benchmarl_policy_from_export(saved, env)


def _rebuild_hybrid(saved: dict[str, Any], env: gym.Env) -> Policy:
    from marl_mec.algos.actors import actor_from_export
    from marl_mec.algos.reference import HybridPolicy, ReferencePolicy
    from marl_mec.envs.actions import action_box

    inner: Any = env.unwrapped  # one of this package's envs: it has its scenario
    scenario = inner.scenario
    flown = 3 * scenario.num_uavs
    if (
        env.observation_space.shape != (saved["obs_dim"],)
        or saved["act_dim"] != flown
        or env.action_space.shape != (flown + (scenario.num_uavs + 2) * scenario.num_users,)
    ):
        raise ValueError(
            f"the env's spaces are {env.observation_space.shape}/{env.action_space.shape}; the policy was "
            f"trained on ({saved['obs_dim']},) observations, flying {saved['act_dim']} of the actions"
        )
    scale = saved.get("residual_scale", 0.0)  # files written before the residual flight fly alone
    if not isinstance(scale, float | int) or not 0.0 <= scale <= 2.0:
        raise ValueError(f"residual_scale: {scale!r}; a hybrid policy file holds a number in [0, 2]")
    flight = ActorPolicy(actor_from_export(saved), action_box((saved["act_dim"],)))
    return HybridPolicy(flight, ReferencePolicy(scenario, ReferenceConfig(**saved["reference"])), float(scale))


POLICY_FILES: dict[str | None, PolicyFile] = {
    None: PolicyFile(("obs_dim", "act_dim"), "actor", _rebuild_actor),
    "sb3_single_agent": PolicyFile(("obs_dim", "act_dim", "hidden", "layers"), "actor", _rebuild_sb3),
    "sb3_shared_agents": PolicyFile(("obs_width", "act_width", "hidden", "layers"), "actor", _rebuild_shared),
    "reference": PolicyFile(("obs_dim", "act_dim"), "reference", _rebuild_reference),
    "benchmarl": PolicyFile(("obs_dim", "act_dim"), "actor", _rebuild_benchmarl),
    "hybrid": PolicyFile(("obs_dim", "act_dim"), "actor", _rebuild_hybrid),
}


def policy_from_file(saved: dict[str, Any], env: gym.Env) -> Policy:
    """The acting policy of an exported ``actor.pt`` (already loaded weights-only, its shape checked) for ``env``.

    :raises ValueError: when the file's sizes do not fit the env's spaces.
    """
    return POLICY_FILES[saved.get("kind")].rebuild(saved, env)


def algo_spec(name: str) -> AlgoSpec:
    try:
        return ALGOS[name]
    except KeyError:
        raise ConfigError(f"run.algo: {name!r} is not one of {sorted(ALGOS)}") from None


def hyperparameters(run_cfg: Any) -> Any:
    """The learner's own section of the run config (``run.redq``, ``run.ma_redq``, ...)."""
    return getattr(run_cfg, algo_spec(run_cfg.algo).section)
