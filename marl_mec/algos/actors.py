"""Decentralised actors: agent groups, each agent acting on its own observation, composed into one joint actor
whose actions land in the flat joint action's order (the env's index map), with one log-probability per group.

The single-agent learner is the case of one group ("agent") of one agent that sees the whole observation and
acts the whole flat action; the multi-agent one has a ``uav`` and a ``user`` group. Specs are plain data, so an
exported actor is rebuilt from its file without running code.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from marl_mec.algos.networks import EnsembleSquashedGaussianActor, legacy_actor_state
from marl_mec.envs.core import group_action_positions, group_observations


class ActorGroup(nn.Module):
    """The actor(s) of ``n_agents`` agents of one kind, for each of P population members.

    :param n_agents: agents in the group.
    :param obs_dim: one agent's observation width.
    :param act_dim: one agent's action width.
    :param hidden: units per hidden layer.
    :param layers: hidden layers.
    :param shared: one actor for all agents (with a one-hot agent index when ``n_agents > 1``), else one each;
        either way held as stacked weights (P actors, or P x n_agents), no Python loop over agents or members.
    :param indexed: the agents' observations carry their index already (the env's UAV observations, M > 1).
    :param population: P.
    """

    def __init__(
        self,
        n_agents: int,
        obs_dim: int,
        act_dim: int,
        hidden: int,
        layers: int,
        shared: bool = True,
        indexed: bool = False,
        population: int = 1,
    ) -> None:
        super().__init__()
        self.n, self.obs_dim, self.act_dim, self.shared, self.population = (
            n_agents,
            obs_dim,
            act_dim,
            shared,
            population,
        )
        self.with_index = shared and n_agents > 1 and not indexed
        width = obs_dim + (n_agents if self.with_index else 0)
        self.net = EnsembleSquashedGaussianActor(
            population * (1 if shared else n_agents), width, act_dim, hidden, layers
        )

    def forward(
        self,
        obs: Tensor,
        deterministic: bool = False,
        with_log_prob: bool = True,
        generators: Sequence[torch.Generator] | None = None,
    ) -> tuple[Tensor, Tensor | None]:
        """``obs`` [P, batch, n, obs_dim] -> (actions [P, batch, n, act_dim] in [-1, 1], group log-prob [P, batch])."""
        P, B, n = obs.shape[0], obs.shape[1], self.n
        if self.shared:  # the one-hot agent index enters the first layer as its weight rows (no concatenation)
            a, logp = self.net(
                obs.reshape(P, B * n, -1), deterministic, with_log_prob, generators, n if self.with_index else 0
            )
            return a.reshape(P, B, n, self.act_dim), None if logp is None else logp.reshape(P, B, n).sum(-1)
        x = obs.transpose(1, 2).reshape(P * n, B, self.obs_dim)  # member p's agents are rows p*n ... p*n + n - 1
        a, logp = self.net(x, deterministic, with_log_prob, generators)
        a = a.reshape(P, n, B, self.act_dim).transpose(1, 2)
        return a, None if logp is None else logp.reshape(P, n, B).sum(1)


class JointActor(nn.Module):
    """Every group's actor on its slice of the joint observation; actions scattered into the flat joint order;
    P population members' actors stacked (member p acts on ``obs[p]``).

    :param spec: plain data: ``groups`` {name: {n_agents, obs_dim, act_dim, shared, obs_offset, act_index}},
        ``obs_dim``, ``act_dim``, ``hidden``, ``layers``. ``act_index`` (``n_agents`` lists of ``act_dim`` ints) are the flat positions
        of each agent's action components; together they must cover the flat action exactly once.
    :param population: P.
    """

    gather: Tensor  # a buffer: the flat joint order from the groups' concatenated actions

    def __init__(self, spec: dict[str, Any], population: int = 1) -> None:
        super().__init__()
        self.spec, self.population = spec, population
        self.groups = nn.ModuleDict(
            {
                name: ActorGroup(
                    g["n_agents"],
                    g["obs_dim"],
                    g["act_dim"],
                    spec["hidden"],
                    spec["layers"],
                    g["shared"],
                    g.get("indexed", False),
                    population,
                )
                for name, g in spec["groups"].items()
            }
        )
        order = np.concatenate([group_action_positions(g) for g in spec["groups"].values()])
        if sorted(order.tolist()) != list(range(spec["act_dim"])):
            raise ValueError(f"actor spec: the groups' action indices do not cover 0..{spec['act_dim'] - 1} once each")
        self.register_buffer("gather", torch.as_tensor(np.argsort(order)), persistent=False)
        self._in_order = bool(np.array_equal(order, np.arange(spec["act_dim"])))  # then no gather on the hot path
        self.names = list(spec["groups"])
        self.act_dim = spec["act_dim"]

    def forward(
        self,
        obs: Tensor,
        deterministic: bool = False,
        with_log_prob: bool = True,
        generators: Sequence[torch.Generator] | None = None,
    ) -> tuple[Tensor, Tensor | None]:
        """``obs`` [P, batch, obs_dim] -> (flat joint action [P, batch, act_dim] in [-1, 1], log-probs
        [P, batch, groups]); sampling noise of member p from ``generators[p]`` (``None``: the global generator)."""
        P, B = obs.shape[0], obs.shape[1]
        parts, logps = [], []
        for name, group in self.groups.items():
            g = self.spec["groups"][name]
            a, logp = group(group_observations(obs, g), deterministic, with_log_prob, generators)
            parts.append(a.reshape(P, B, -1))
            logps.append(logp)
        flat = torch.cat(parts, dim=-1) if len(parts) > 1 else parts[0]
        if not self._in_order:
            flat = flat[..., self.gather]
        return flat, None if not with_log_prob or deterministic else torch.stack(logps, dim=-1)  # type: ignore[arg-type]

    @torch.no_grad()
    def act_groups(self, obs: dict[str, Tensor], deterministic: bool = True) -> dict[str, Tensor]:
        """Each group on its agents' batched observations, e.g. ``{"uav": (B, M, .), "user": (B, K, .)}`` as
        ``MecCore.observe_groups`` gives them (one member) -> each group's actions in [-1, 1], (B, n, act_dim)."""
        return {name: self.groups[name](o[None], deterministic, with_log_prob=False)[0][0] for name, o in obs.items()}


def single_agent_spec(obs_dim: int, act_dim: int, hidden: int, layers: int) -> dict[str, Any]:
    """One agent seeing the whole observation and acting the whole flat action (the paper's MDP)."""
    group = {
        "n_agents": 1,
        "obs_dim": obs_dim,
        "act_dim": act_dim,
        "shared": True,
        "obs_offset": 0,
        "act_index": [list(range(act_dim))],
    }
    return {"groups": {"agent": group}, "obs_dim": obs_dim, "act_dim": act_dim, "hidden": hidden, "layers": layers}


def actor_from_export(saved: dict[str, Any]) -> JointActor:
    """A CPU actor (one member) in eval mode from an exported policy file's content (``{"spec", "actor"}``).

    Older files are read too: those written before actor specs existed hold a single-agent actor's weights with
    ``obs_dim``/``act_dim``; those of marl-mec <= 0.2 hold shared actors as ``nn.Linear`` layers (2-D weights).
    """
    spec = saved.get("spec")
    state = saved["actor"]
    if spec is None:
        hidden = int(state["mu.weight"].shape[1])  # [act, in] (nn.Linear) or [1, in, act] (stacked)
        layers = max(1, sum(1 for k in state if k.startswith("trunk.") and k.endswith(".weight")))
        spec = single_agent_spec(saved["obs_dim"], saved["act_dim"], hidden, layers)
        state = {f"groups.agent.net.{k}": v for k, v in state.items()}
    for name in spec["groups"]:  # a shared group's nn.Linear layers (<= 0.2) as the stacked actor's
        prefix = f"groups.{name}.net."
        mine = {k[len(prefix) :]: v for k, v in state.items() if k.startswith(prefix)}
        if mine.get("mu.weight") is not None and mine["mu.weight"].dim() == 2:
            state = {k: v for k, v in state.items() if not k.startswith(prefix)}
            state |= {prefix + k: v for k, v in legacy_actor_state(mine).items()}
    actor = JointActor(spec)
    actor.load_state_dict(state)
    return actor.eval()
