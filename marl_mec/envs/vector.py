"""B scenarios in one ``gymnasium.vector.VectorEnv``: one call of the batched core per step, no loop over envs."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from marl_mec.config import Config, ScenarioConfig, scenario_from
from marl_mec.envs.actions import action_box, as_observation, clip_to_box, observation_box, to_decisions
from marl_mec.envs.core import MecCore
from marl_mec.rng import generator_from_state
from marl_mec.type_aliases import Array32


class MecVectorEnv(VectorEnv):  # type: ignore[misc]
    """``num_envs`` copies of the single-agent MDP; sub-env ``i`` behaves exactly like ``MecEnv`` seeded alike.

    Spaces as ``MecEnv``'s: float32 observations in [0, 1], actions in [-1, 1] (``envs.actions``).

    Autoreset follows Gymnasium 1.x's default, next-step mode: the step after a truncation resets the envs and
    ignores their actions. All episodes have N slots, so the sub-envs always truncate together.

    :param num_envs: B, the number of scenarios.
    :param config: scenario config object, a full ``Config``, a YAML path, or ``None`` for the paper defaults.
    :param overrides: scenario fields to override.
    :param rows: one scenario per sub-env, differing from the base only in ``MecCore``'s ``ROW_FIELDS`` (a
        population's members: scheme, jitter, task ranges, layout); ``None``: all the base scenario.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}
    single_observation_space: spaces.Box  # narrower than VectorEnv's Space: both are boxes
    single_action_space: spaces.Box

    def __init__(
        self,
        num_envs: int,
        config: ScenarioConfig | Config | str | Path | None = None,
        observation: str = "state",
        rows: Sequence[ScenarioConfig] | None = None,
        **overrides: Any,
    ) -> None:
        self.scenario = scenario_from(config, **overrides)
        self.core = MecCore(self.scenario, batch_size=num_envs, rows=rows)
        self.single_observation_space = observation_box(self.core.observation_dim(observation))
        self.observation = observation
        self.num_envs = num_envs
        self.single_action_space = action_box((self.core.action_dim,))
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.render_mode = None
        self._rngs: list[np.random.Generator] | None = None
        self._needs_reset = True

    def reset(
        self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Array32, dict[str, Any]]:
        B = self.num_envs
        if seed is None:
            seeds: Sequence[int | None] = [None] * B
        elif isinstance(seed, int | np.integer):
            seeds = [int(seed) + i for i in range(B)]
        else:
            seeds = list(seed)
            if len(seeds) != B:
                raise ValueError(f"seed: {len(seeds)} seeds given for num_envs = {B}")
        if self._rngs is None or seed is not None:
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
        self.core.reset(self._rngs)
        self._needs_reset = False
        return self._observe(), {}

    def _observe(self) -> Array32:
        return as_observation(self.core.observe(self.observation))

    def step(
        self, actions: Array32
    ) -> tuple[Array32, NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]]:
        B = self.num_envs
        if self._needs_reset:
            if self._rngs is None:
                raise RuntimeError("call reset() before step()")
            obs, _ = self.reset()
            zeros = np.zeros(B, dtype=bool)
            return obs, np.zeros(B), zeros, zeros.copy(), {}
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"actions: shape {a.shape}, expected {self.action_space.shape}")
        finite = np.isfinite(a)
        if not finite.all():
            bad = np.flatnonzero(~finite.all(axis=1))
            raise ValueError(f"actions: NaN or inf in the actions of sub-envs {bad.tolist()[:8]}")
        a, clipped = clip_to_box(a, axis=1)
        result = self.core.step(self.core.split_flat_actions(to_decisions(a)))
        truncated = np.full(B, self.core.truncated)
        infos: dict[str, Any] = {"slot": result._asdict(), "clipped_actions": clipped}
        if truncated.any():
            infos["episode_totals"] = self.core.episode_stats().as_info()
            infos["_episode_totals"] = truncated
            self._needs_reset = bool(truncated.all())
        return self._observe(), result.reward, np.zeros(B, dtype=bool), truncated, infos

    def agent_layout(self) -> dict[str, Any]:
        """With ``observation="agents"``: where the state and each agent group sit (``MecCore.agent_layout``)."""
        return self.core.agent_layout()

    def state_dict(self) -> dict[str, Any]:
        """The B episodes in flight as plain data: the core's state and each sub-env's generator state."""
        rngs = None if self._rngs is None else [r.bit_generator.state for r in self._rngs]
        return {"core": self.core.state_dict(), "rngs": rngs, "needs_reset": self._needs_reset}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore ``state_dict()``'s output; ``ValueError`` (nothing changed) when it does not fit."""
        rngs = None if state["rngs"] is None else [generator_from_state(s) for s in state["rngs"]]
        if rngs is not None and len(rngs) != self.num_envs:
            raise ValueError(f"env state: {len(rngs)} generators for num_envs = {self.num_envs}")
        self.core.load_state_dict(state["core"])
        self._rngs, self._needs_reset = rngs, bool(state["needs_reset"])
