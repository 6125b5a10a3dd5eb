"""A preallocated replay buffer of tensors, sampled as typed batches."""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import torch
from torch import Tensor


class Batch(NamedTuple):
    """A minibatch of transitions; ``terminated`` is 1.0 only for true terminations (not truncations)."""

    obs: Tensor
    act: Tensor
    rew: Tensor
    next_obs: Tensor
    terminated: Tensor


class ReplayBuffer:
    """Ring buffer of ``capacity`` transitions held in preallocated tensors on ``device``.

    :param obs_dim: observation width.
    :param act_dim: action width.
    :param capacity: transitions kept (the oldest are overwritten).
    :param device: where the tensors live.
    """

    def __init__(self, obs_dim: int, act_dim: int, capacity: int, device: torch.device | str = "cpu") -> None:
        self.capacity, self.device = capacity, torch.device(device)
        self.obs = torch.zeros(capacity, obs_dim, device=self.device)
        self.act = torch.zeros(capacity, act_dim, device=self.device)
        self.rew = torch.zeros(capacity, device=self.device)
        self.next_obs = torch.zeros(capacity, obs_dim, device=self.device)
        self.terminated = torch.zeros(capacity, device=self.device)
        self.ptr = 0
        self.size = 0

    def add(self, obs: np.ndarray, act: np.ndarray, rew: float, next_obs: np.ndarray, terminated: bool) -> None:
        i = self.ptr
        self.obs[i] = torch.as_tensor(obs, dtype=torch.float32)
        self.act[i] = torch.as_tensor(act, dtype=torch.float32)
        self.rew[i] = float(rew)
        self.next_obs[i] = torch.as_tensor(next_obs, dtype=torch.float32)
        self.terminated[i] = float(terminated)
        self.ptr = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def add_batch(self, obs: np.ndarray, act: np.ndarray, rew: np.ndarray, next_obs: np.ndarray,
                  terminated: np.ndarray) -> None:  # fmt: skip
        """Add B transitions (arrays with a leading axis B) in one copy per field."""
        n = len(rew)
        idx = (self.ptr + torch.arange(n)) % self.capacity
        self.obs[idx] = torch.as_tensor(obs, dtype=torch.float32).to(self.device)
        self.act[idx] = torch.as_tensor(act, dtype=torch.float32).to(self.device)
        self.rew[idx] = torch.as_tensor(rew, dtype=torch.float32).to(self.device)
        self.next_obs[idx] = torch.as_tensor(next_obs, dtype=torch.float32).to(self.device)
        self.terminated[idx] = torch.as_tensor(terminated, dtype=torch.float32).to(self.device)
        self.ptr = (self.ptr + n) % self.capacity
        self.size = min(self.size + n, self.capacity)

    def sample(self, batch_size: int, generator: torch.Generator) -> Batch:
        idx = torch.randint(0, self.size, (batch_size,), generator=generator, device=generator.device)
        idx = idx.to(self.device)
        return Batch(self.obs[idx], self.act[idx], self.rew[idx], self.next_obs[idx], self.terminated[idx])

    def state_dict(self) -> dict[str, Any]:
        n = self.size
        return {
            "capacity": self.capacity, "ptr": self.ptr, "size": n,
            "obs": self.obs[:n].cpu().clone(), "act": self.act[:n].cpu().clone(), "rew": self.rew[:n].cpu().clone(),
            "next_obs": self.next_obs[:n].cpu().clone(), "terminated": self.terminated[:n].cpu().clone(),
        }  # fmt: skip

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state["capacity"] != self.capacity or state["obs"].shape[1:] != self.obs.shape[1:] or state["act"].shape[1:] != self.act.shape[1:]:
            raise ValueError(
                f"replay buffer: checkpoint holds capacity {state['capacity']}, obs {tuple(state['obs'].shape[1:])}, "
                f"act {tuple(state['act'].shape[1:])}; this run has {self.capacity}, {tuple(self.obs.shape[1:])}, "
                f"{tuple(self.act.shape[1:])}"
            )
        n = state["size"]
        for name in ("obs", "act", "rew", "next_obs", "terminated"):
            getattr(self, name)[:n] = state[name].to(self.device)
        self.ptr, self.size = state["ptr"], n
