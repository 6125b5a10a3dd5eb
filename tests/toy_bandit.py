"""A one-step bandit with a known optimum: the learning check that fails when learning is broken."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

BANDIT_ID = "marl_mec/TargetBandit-v0"  # registered by the tests' conftest


class TargetBandit(gym.Env[np.ndarray, np.ndarray]):
    """Observation: a random context c in [0, 1]^2; action a in [0, 1]^2; reward -||a - target(c)||^2 with
    target(c) = (0.2 + 0.6 c_0, 0.8 - 0.6 c_1); each episode is one step (terminated). Optimal return 0."""

    def __init__(self) -> None:
        self.observation_space = gym.spaces.Box(0.0, 1.0, (2,), np.float64)
        self.action_space = gym.spaces.Box(0.0, 1.0, (2,), np.float64)
        self._c = np.zeros(2)

    @staticmethod
    def target(c: np.ndarray) -> np.ndarray:
        return np.array([0.2 + 0.6 * c[0], 0.8 - 0.6 * c[1]])

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self._c = self.np_random.random(2)
        return self._c.copy(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        err = np.asarray(action, dtype=float) - self.target(self._c)
        return self._c.copy(), -float(err @ err), True, False, {}
