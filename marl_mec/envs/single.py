"""The paper's single-agent MDP (docs/formulations.md): the parallel environment with its joint action flattened."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from marl_mec.config import Config, ScenarioConfig
from marl_mec.envs.actions import action_box, as_observation, checked_action, observation_box
from marl_mec.envs.parallel import MecParallelEnv
from marl_mec.type_aliases import Array32


class MecEnv(gym.Env[Array32, Array32]):
    """Observation: 2K+4 values in [0, 1] (plus 2K user positions with ``randomize_layout``); action: 3K+3 in
    [-1, 1] ordered [trajectory (3), CPU weights (K), alpha (K), gamma (K)], mapped onto the model's [0, 1]
    decisions by ``envs.actions.to_decisions``. Spaces and observations are float32.

    ``observation="agents"`` observes instead the joint observation of centralised training (the state, then
    every agent's own observation; ``agent_layout()`` says where), for learners with decentralised actors.

    :param config: scenario config object, a full ``Config``, a YAML path, or ``None`` for the paper defaults.
    :param render_mode: ``"rgb_array"``, ``"human"`` or ``None``.
    :param overrides: scenario fields to override, e.g. ``num_users=9``.
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 4}

    def __init__(
        self,
        config: ScenarioConfig | Config | str | Path | None = None,
        render_mode: str | None = None,
        observation: str = "state",
        **overrides: Any,
    ) -> None:
        self.parallel = MecParallelEnv(config, render_mode=render_mode, **overrides)
        self.scenario = self.parallel.scenario
        self.render_mode = render_mode
        core = self.parallel.core
        self.observation_space = observation_box(core.observation_dim(observation))  # type: ignore[assignment]  # gymnasium types a Box over every dtype
        self.observation = observation
        self.action_space = action_box((core.action_dim,))  # type: ignore[assignment]  # gymnasium types a Box over every dtype
        self._shape = self.action_space.shape

    def _obs(self) -> Array32:
        return as_observation(self.parallel.core.observe(self.observation)[0])

    def agent_layout(self) -> dict[str, Any]:
        """With ``observation="agents"``: where the state and each agent group sit (``MecCore.agent_layout``)."""
        return self.parallel.core.agent_layout()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Array32, dict[str, Any]]:
        super().reset(seed=seed)
        # One generator for both views: seeding here seeds the parallel env's np_random identically.
        self.parallel.np_random = self.np_random
        self.parallel.reset(seed=None, options=options)
        return self._obs(), {}

    def step(self, action: Array32) -> tuple[Array32, float, bool, bool, dict[str, Any]]:
        flat, clipped = checked_action("agent", action, self._shape)  # type: ignore[arg-type]
        result, info = self.parallel.step_joint(flat, clipped)
        truncated = not self.parallel.agents
        if self.render_mode == "human":
            self.parallel.render()
        return self._obs(), float(result.reward[0]), False, truncated, info

    def state_dict(self) -> dict[str, Any]:
        """The env mid-episode as plain data (arrays, numbers): the parallel env's state (one generator for both)."""
        return self.parallel.state_dict()

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.parallel.load_state_dict(state)
        self._np_random, self._np_random_seed = self.parallel.np_random, self.parallel.np_random_seed

    def render(self) -> NDArray[np.uint8] | None:
        return self.parallel.render()

    def close(self) -> None:
        self.parallel.close()
