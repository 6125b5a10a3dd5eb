"""Preallocated replay buffers of tensors (one per population member, stacked), sampled as typed batches."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
import torch
from torch import Tensor


class Batch(NamedTuple):
    """A minibatch of transitions per member, fields [P, batch, ...]; ``terminated`` is 1.0 only for true
    terminations (not truncations)."""

    obs: Tensor
    act: Tensor
    rew: Tensor
    next_obs: Tensor
    terminated: Tensor


class ReplayBuffer:
    """Ring buffers of ``capacity`` transitions for each of P population members, in preallocated tensors
    [P, capacity, ...] on ``device``; member p's minibatches are drawn by its own generator from its own rows.

    :param obs_dim: observation width.
    :param act_dim: action width.
    :param capacity: transitions kept per member (the oldest are overwritten).
    :param device: where the tensors live.
    :param population: P.
    """

    FIELDS = ("obs", "act", "rew", "next_obs", "terminated")

    def __init__(
        self, obs_dim: int, act_dim: int, capacity: int, device: torch.device | str = "cpu", population: int = 1
    ) -> None:
        self.capacity, self.device, self.population = capacity, torch.device(device), population
        P = population
        self.obs = torch.zeros(P, capacity, obs_dim, device=self.device)
        self.act = torch.zeros(P, capacity, act_dim, device=self.device)
        self.rew = torch.zeros(P, capacity, device=self.device)
        self.next_obs = torch.zeros(P, capacity, obs_dim, device=self.device)
        self.terminated = torch.zeros(P, capacity, device=self.device)
        self._offsets = torch.arange(P, device=self.device)[:, None] * capacity
        self.ptr = 0
        self.size = 0

    def add_batch(
        self, obs: np.ndarray, act: np.ndarray, rew: np.ndarray, next_obs: np.ndarray, terminated: np.ndarray
    ) -> None:
        """Add B transitions per member (arrays [P, B, ...]) in one copy per field."""
        n = rew.shape[1]
        idx = (self.ptr + torch.arange(n)) % self.capacity
        for name, value in zip(self.FIELDS, (obs, act, rew, next_obs, terminated), strict=True):
            getattr(self, name)[:, idx] = torch.as_tensor(value, dtype=torch.float32).to(self.device)
        self.ptr = (self.ptr + n) % self.capacity
        self.size = min(self.size + n, self.capacity)

    def sample(self, batch_size: int, generators: Sequence[torch.Generator]) -> Batch:
        """``batch_size`` transitions per member, member p's indices from ``generators[p]``: fields [P, batch, ...]."""
        draws = [torch.randint(0, self.size, (batch_size,), generator=g, device=g.device) for g in generators]
        idx = (draws[0][None] if len(draws) == 1 else torch.stack(draws)).to(self.device)
        # One gather of flat rows per field (member p's row i is p * capacity + i): a third of the time of the
        # two-axis advanced index it equals.
        rows = (idx + self._offsets).reshape(-1)
        return Batch(*(self._gather(getattr(self, name), rows, idx.shape) for name in self.FIELDS))

    @staticmethod
    def _gather(field: Tensor, rows: Tensor, shape: torch.Size) -> Tensor:
        return field.view(-1, *field.shape[2:]).index_select(0, rows).view(*shape, *field.shape[2:])

    def state_dict(self) -> dict[str, Any]:
        n = self.size
        return {"capacity": self.capacity, "ptr": self.ptr, "size": n, "population": self.population} | {
            name: getattr(self, name)[:, :n].cpu().clone() for name in self.FIELDS
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        theirs = (state["capacity"], tuple(state["obs"].shape[::2]), tuple(state["act"].shape[::2]))
        mine = (self.capacity, (self.population, self.obs.shape[2]), (self.population, self.act.shape[2]))
        if theirs != mine or state["obs"].dim() != 3:
            raise ValueError(
                f"replay buffer: checkpoint holds capacity, (members, obs), (members, act) {theirs}; "
                f"this run has {mine}"
            )
        n = state["size"]
        for name in self.FIELDS:
            getattr(self, name)[:, :n] = state[name].to(self.device)
        self.ptr, self.size = state["ptr"], n
