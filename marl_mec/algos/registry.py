"""The learners by ``--algo`` name: their config section, the env view they learn from, and how to build them.

``run.algo``'s choices, each learner's config section (``run.<section>``) and the resume checks all come from
here; the loops never name a learner.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import torch

from marl_mec.algos.base import Learner
from marl_mec.algos.redq import REDQ
from marl_mec.config import ConfigError


@dataclass(frozen=True)
class AlgoSpec:
    """One learner.

    :param name: the ``--algo`` value.
    :param section: its hyperparameters live in ``run.<section>``.
    :param observation: the env view it learns from: ``"state"`` (the paper's MDP) or ``"agents"`` (the joint
        observation of every agent, for decentralised actors with a centralised critic).
    :param kind: ``"off_policy"``: built by ``build`` and run on the shared loop; ``"sb3"``: an SB3 algorithm with
        its own rollout loop, joined to the shared recorder and evaluator (``marl_mec.experiments.sb3``);
        ``"planner"``: a non-learning policy, evaluated into the same run directory (``marl_mec.algos.reference``).
    :param build: ``(obs_dim, act_dim, hyperparameters, device, seeds, layout) -> Learner`` for off-policy learners,
        one member per seed (a population; a solo run is one seed); ``layout`` is the env's ``agent_layout()``
        (or ``None``).
    :param doc: one line for ``--help``.
    """

    name: str
    section: str
    observation: str
    kind: str
    build: Callable[[int, int, Any, torch.device, list[int], dict[str, Any] | None], Learner] | None
    doc: str


def _build_redq(obs_dim: int, act_dim: int, cfg: Any, device: torch.device, seeds: list[int], layout: Any) -> Learner:
    return REDQ(obs_dim, act_dim, cfg, device, seed=seeds)


def ma_actor_spec(layout: dict[str, Any], hidden: int, layers: int, share_user_actor: bool) -> dict[str, Any]:
    """The UAV and user actor groups over the env's agent layout (users shared with an index, or independent)."""
    groups = {name: dict(g, shared=True if name == "uav" else share_user_actor) for name, g in layout["groups"].items()}
    act_dim = sum(g["n_agents"] * g["act_dim"] for g in groups.values())
    obs_dim = max(g["obs_offset"] + g["n_agents"] * g["obs_dim"] for g in groups.values())
    return {"groups": groups, "obs_dim": obs_dim, "act_dim": act_dim, "hidden": hidden, "layers": layers}


def _build_ma_redq(obs_dim: int, act_dim: int, cfg: Any, device: torch.device, seeds: list[int], layout: Any) -> Learner:
    if layout is None:
        raise ConfigError("run.env: ma-redq needs the marl_mec env (allowed: marl_mec); it learns from every agent's "
                          "own observation")  # fmt: skip
    spec = ma_actor_spec(layout, cfg.hidden_sizes, cfg.num_hidden_layers, cfg.share_user_actor)
    return REDQ(obs_dim, act_dim, cfg, device, seed=seeds, actor_spec=spec, critic_obs_dim=layout["state_dim"])


ALGOS: dict[str, AlgoSpec] = {
    a.name: a
    for a in (
        AlgoSpec("redq", "redq", "state", "off_policy", _build_redq, "REDQ on the paper's single-agent MDP"),
        AlgoSpec("ma-redq", "ma_redq", "agents", "off_policy", _build_ma_redq,
                 "multi-agent REDQ: UAV and user actors, one centralised critic ensemble on (state, joint action)"),
        AlgoSpec("ippo", "ippo", "agents", "sb3", None, "SB3 PPO, one policy shared by every agent (SuperSuit)"),
        AlgoSpec("ppo", "ppo", "state", "sb3", None, "SB3 PPO on the paper's single-agent MDP (batched-core VecEnv)"),
        AlgoSpec("a2c", "a2c", "state", "sb3", None, "SB3 A2C on the paper's single-agent MDP (batched-core VecEnv)"),
        AlgoSpec("reference", "reference", "state", "planner", None,
                 "no learning: per-slot optimisation of compression, relay and CPU split, greedy robust flight"),
    )
}  # fmt: skip


def algo_spec(name: str) -> AlgoSpec:
    try:
        return ALGOS[name]
    except KeyError:
        raise ConfigError(f"run.algo: {name!r} is not one of {sorted(ALGOS)}") from None


def hyperparameters(run_cfg: Any) -> Any:
    """The learner's own section of the run config (``run.redq``, ``run.ma_redq``, ...)."""
    return getattr(run_cfg, algo_spec(run_cfg.algo).section)
