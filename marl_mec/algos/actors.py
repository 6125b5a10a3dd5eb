"""Decentralised actors: agent groups, each agent acting on its own observation, composed into one joint actor
whose actions land in the flat joint action's order (the env's index map), with one log-probability per group.

The single-agent learner is the case of one group ("agent") of one agent that sees the whole observation and
acts the whole flat action; the multi-agent one has a ``uav`` and a ``user`` group. Specs are plain data, so an
exported actor is rebuilt from its file without running code.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from marl_mec.algos.networks import EnsembleSquashedGaussianActor, SquashedGaussianActor


class ActorGroup(nn.Module):
    """The actor(s) of ``n_agents`` agents of one kind.

    :param n_agents: agents in the group.
    :param obs_dim: one agent's observation width.
    :param act_dim: one agent's action width.
    :param hidden: units per hidden layer.
    :param layers: hidden layers.
    :param shared: one actor for all agents (with a one-hot agent index when ``n_agents > 1``), else one each,
        held as a stacked ensemble (no Python loop over agents).
    :param indexed: the agents' observations carry their index already (the env's UAV observations, M > 1).
    """

    def __init__(self, n_agents: int, obs_dim: int, act_dim: int, hidden: int, layers: int, shared: bool = True,
                 indexed: bool = False) -> None:  # fmt: skip
        super().__init__()
        self.n, self.obs_dim, self.act_dim, self.shared = n_agents, obs_dim, act_dim, shared
        self.with_index = shared and n_agents > 1 and not indexed
        if shared:
            self.net: nn.Module = SquashedGaussianActor(obs_dim + (n_agents if self.with_index else 0), act_dim, hidden, layers)
        else:
            self.net = EnsembleSquashedGaussianActor(n_agents, obs_dim, act_dim, hidden, layers)
        self.register_buffer("index", torch.eye(n_agents), persistent=False)

    def forward(self, obs: Tensor, deterministic: bool = False, with_log_prob: bool = True) -> tuple[Tensor, Tensor | None]:
        """``obs`` [batch, n, obs_dim] -> (actions [batch, n, act_dim] in [-1, 1], group log-prob [batch] or None)."""
        B, n = obs.shape[0], self.n
        if self.shared:
            x = torch.cat([obs, self.index.expand(B, n, n)], dim=-1) if self.with_index else obs
            a, logp = self.net(x.reshape(B * n, -1), deterministic, with_log_prob)
            a = a.reshape(B, n, self.act_dim)
            return a, None if logp is None else logp.reshape(B, n).sum(-1)
        a, logp = self.net(obs.transpose(0, 1), deterministic, with_log_prob)
        return a.transpose(0, 1), None if logp is None else logp.sum(0)


class JointActor(nn.Module):
    """Every group's actor on its slice of the joint observation; actions scattered into the flat joint order.

    :param spec: plain data: ``groups`` {name: {n_agents, obs_dim, act_dim, shared, obs_offset, act_index}},
        ``obs_dim``, ``act_dim``, ``hidden``, ``layers``. ``act_index`` [n_agents][act_dim] are the flat positions
        of each agent's action components; together they must cover the flat action exactly once.
    """

    def __init__(self, spec: dict[str, Any]) -> None:
        super().__init__()
        self.spec = spec
        self.groups = nn.ModuleDict({
            name: ActorGroup(g["n_agents"], g["obs_dim"], g["act_dim"], spec["hidden"], spec["layers"], g["shared"],
                             g.get("indexed", False))
            for name, g in spec["groups"].items()
        })  # fmt: skip
        order = np.concatenate([np.asarray(g["act_index"], dtype=np.int64).ravel() for g in spec["groups"].values()])
        if sorted(order.tolist()) != list(range(spec["act_dim"])):
            raise ValueError(f"actor spec: the groups' action indices do not cover 0..{spec['act_dim'] - 1} once each")
        self.register_buffer("gather", torch.as_tensor(np.argsort(order)), persistent=False)
        self._in_order = bool(np.array_equal(order, np.arange(spec["act_dim"])))  # then no gather on the hot path
        self.names = list(spec["groups"])
        self.act_dim = spec["act_dim"]

    def forward(self, obs: Tensor, deterministic: bool = False, with_log_prob: bool = True) -> tuple[Tensor, Tensor | None]:
        """``obs`` [batch, obs_dim] -> (flat joint action [batch, act_dim] in [-1, 1], log-probs [batch, groups])."""
        B = obs.shape[0]
        parts, logps = [], []
        for name, group in self.groups.items():
            g = self.spec["groups"][name]
            o = obs[:, g["obs_offset"] : g["obs_offset"] + g["n_agents"] * g["obs_dim"]].reshape(B, g["n_agents"], g["obs_dim"])
            a, logp = group(o, deterministic, with_log_prob)
            parts.append(a.reshape(B, -1))
            logps.append(logp)
        flat = torch.cat(parts, dim=-1) if len(parts) > 1 else parts[0]
        if not self._in_order:
            flat = flat[:, self.gather]
        return flat, None if not with_log_prob or deterministic else torch.stack(logps, dim=-1)  # type: ignore[arg-type]

    @torch.no_grad()
    def act_groups(self, obs: dict[str, Tensor], deterministic: bool = True) -> dict[str, Tensor]:
        """Each group on its agents' batched observations, e.g. ``{"uav": (B, M, .), "user": (B, K, .)}`` as
        ``MecCore.observe_groups`` gives them -> each group's actions in [-1, 1], (B, n, act_dim)."""
        return {name: self.groups[name](o, deterministic, with_log_prob=False)[0] for name, o in obs.items()}


def single_agent_spec(obs_dim: int, act_dim: int, hidden: int, layers: int) -> dict[str, Any]:
    """One agent seeing the whole observation and acting the whole flat action (the paper's MDP)."""
    group = {"n_agents": 1, "obs_dim": obs_dim, "act_dim": act_dim, "shared": True, "obs_offset": 0,
             "act_index": [list(range(act_dim))]}  # fmt: skip
    return {"groups": {"agent": group}, "obs_dim": obs_dim, "act_dim": act_dim, "hidden": hidden, "layers": layers}


def actor_from_export(saved: dict[str, Any]) -> JointActor:
    """A CPU actor in eval mode from an exported policy file's content (``{"spec", "actor"}``).

    Files written before actor specs existed hold a single-agent actor's weights with ``obs_dim``/``act_dim``.
    """
    spec = saved.get("spec")
    state = saved["actor"]
    if spec is None:
        hidden = int(state["mu.weight"].shape[1])
        layers = max(1, sum(1 for k in state if k.startswith("trunk.") and k.endswith(".weight")))
        spec = single_agent_spec(saved["obs_dim"], saved["act_dim"], hidden, layers)
        state = {f"groups.agent.net.{k}": v for k, v in state.items()}
    actor = JointActor(spec)
    actor.load_state_dict(state)
    return actor.eval()
