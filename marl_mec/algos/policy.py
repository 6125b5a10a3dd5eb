"""Policies (acting), kept apart from learners (updating): one ``act(observation) -> action`` shape."""

from __future__ import annotations

from typing import Protocol

import numpy as np
import torch
from gymnasium import spaces
from torch import nn


class Policy(Protocol):
    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray: ...


def as_box(space: spaces.Space, field: str = "action_space") -> spaces.Box:
    """``space`` itself where it is a ``Box`` (what every learner here acts in), else a TypeError naming ``field``."""
    if not isinstance(space, spaces.Box):
        raise TypeError(f"{field}: a gymnasium Box is needed (continuous actions in [low, high]), got {space!r}")
    return space


class BoxScaling:
    """The affine map between the actors' [-1, 1] and a ``Box`` space's [low, high]: the identity, exactly, on a
    [-1, 1] box (this package's envs), so that actions pass unchanged to the env's own map onto its decisions."""

    def __init__(self, action_space: spaces.Space) -> None:
        action_space = as_box(action_space)
        self.low = action_space.low.astype(np.float64)
        self.scale = (action_space.high - action_space.low).astype(np.float64) / 2.0
        self.identity = bool(np.all(action_space.low == -1.0) and np.all(action_space.high == 1.0))

    def to_env(self, a: np.ndarray) -> np.ndarray:
        return a if self.identity else self.low + (a + 1.0) * self.scale

    def from_env(self, a: np.ndarray) -> np.ndarray:
        return a if self.identity else (a - self.low) / self.scale - 1.0


class ActorPolicy(BoxScaling):
    """A squashed-Gaussian actor of one member acting in a ``Box`` space: [-1, 1] mapped affinely onto [low, high].

    :param actor: module returning (action in [-1, 1], log-prob) for observations [1, batch, obs_dim] (a
        ``JointActor`` of one member).
    :param action_space: the environment's Box.
    :param device: where the actor lives.
    """

    def __init__(self, actor: nn.Module, action_space: spaces.Space, device: torch.device | str = "cpu") -> None:
        super().__init__(action_space)
        self.actor, self.device = actor, torch.device(device)

    @torch.no_grad()
    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        x = torch.as_tensor(np.asarray(obs), dtype=torch.float32, device=self.device)
        squeeze = x.dim() == 1
        a = self.actor((x.unsqueeze(0) if squeeze else x)[None], deterministic=deterministic, with_log_prob=False)[0][0]
        out = a.cpu().numpy().astype(np.float64)
        return self.to_env(out[0] if squeeze else out)


class RandomPolicy:
    """Uniform random actions from the space, with its own generator."""

    def __init__(self, action_space: spaces.Space, seed: int = 0) -> None:
        self.space, self.rng = as_box(action_space), np.random.default_rng(seed)

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        return self.rng.uniform(self.space.low, self.space.high)
