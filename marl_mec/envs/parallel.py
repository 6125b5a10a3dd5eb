"""PettingZoo parallel view of the simulator (docs/formulations.md): every user and every UAV is an agent."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from numpy.typing import NDArray
from pettingzoo import ParallelEnv

from marl_mec.config import Config, ScenarioConfig, scenario_from
from marl_mec.envs.actions import (
    action_box,
    as_observation,
    checked_action,
    clip_to_box,
    observation_box,
    to_decisions,
)
from marl_mec.envs.core import SLOT_KEYS, EpisodeStats, MecCore, SlotResult
from marl_mec.rng import generator_from_state
from marl_mec.type_aliases import Array32

Positions = NDArray[np.float64]


def slot_info(result: SlotResult, b: int) -> dict[str, np.ndarray]:
    """docs/info.md's ``info["slot"]`` for batch element ``b`` (the reward is the step's own return value)."""
    return {k: v[b] for k, v in zip(SLOT_KEYS, result, strict=False)}


def episode_info(stats: EpisodeStats, b: int) -> dict[str, float]:
    """``info["episode_totals"]`` at truncation for batch element ``b``, as plain Python numbers."""
    return {k: v[b].item() for k, v in stats.as_info().items()}


class MecParallelEnv(ParallelEnv):  # type: ignore[misc]
    """Users ``user_k`` act (gamma_k, alpha_k); UAVs ``uav_m`` act (3 trajectory, K CPU weights); shared reward.

    Every action is in [-1, 1] and every observation in [0, 1], float32 (``envs.actions``).

    :param config: scenario config object, a full ``Config``, a YAML path, or ``None`` for the paper defaults.
    :param render_mode: ``"rgb_array"``, ``"human"`` or ``None``.
    :param overrides: scenario fields to override, e.g. ``num_users=9``.
    """

    metadata: dict[str, Any] = {
        "name": "marl_mec_v0",
        "render_modes": ["rgb_array", "human"],
        "is_parallelizable": True,
        "render_fps": 4,
    }

    def __init__(
        self,
        config: ScenarioConfig | Config | str | Path | None = None,
        render_mode: str | None = None,
        **overrides: Any,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode: {render_mode!r} is not one of {self.metadata['render_modes']}")
        self.scenario = scenario_from(config, **overrides)
        self.render_mode = render_mode
        self.core = MecCore(self.scenario, batch_size=1)
        K, M = self.core.K, self.core.M
        self.uav_agents = [f"uav_{m}" for m in range(M)]
        self.user_agents = [f"user_{k}" for k in range(K)]
        self.possible_agents = self.uav_agents + self.user_agents
        self.agents: list[str] = []
        self.state_space = observation_box(self.core.state_dim + 1)
        self.user_obs_dim = self.core.user_obs_dim
        user_obs, uav_obs = observation_box(self.user_obs_dim), observation_box(self.core.uav_obs_dim)
        self.observation_spaces = {a: uav_obs for a in self.uav_agents} | {a: user_obs for a in self.user_agents}
        uav_act, user_act = action_box((3 + K,)), action_box((2,))
        self.action_spaces = {a: uav_act for a in self.uav_agents} | {a: user_act for a in self.user_agents}
        self._shape_uav, self._shape_user = uav_act.shape, user_act.shape
        self.np_random: np.random.Generator | None = None
        self.np_random_seed: int | None = None
        self._history_planned: list[Positions] = []
        self._history_actual: list[Positions] = []
        self._fig: Any = None
        self._association: NDArray[np.int64] | None = None  # the last slot's, for rendering
        self.clipped_actions = 0

    # ------------------------------------------------------------------------------------------ spaces
    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self.action_spaces[agent]

    # ----------------------------------------------------------------------------------------- observe
    def state(self) -> Array32:
        """Global state: the single-agent state plus n/N."""
        return as_observation(self.core.observe_state(with_slot=True)[0])

    def _observations(self) -> dict[str, Array32]:
        uavs, users = self.core.observe_groups()
        obs: dict[str, Array32] = dict(zip(self.uav_agents, as_observation(uavs[0]), strict=True))
        obs.update(zip(self.user_agents, as_observation(users[0]), strict=True))
        return obs

    # --------------------------------------------------------------------------------------- lifecycle
    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Array32], dict[str, dict]]:
        if seed is not None or self.np_random is None:
            self.np_random, self.np_random_seed = seeding.np_random(seed)
        self.core.reset([self.np_random])
        self.agents = list(self.possible_agents)
        self.clipped_actions = 0
        self._association = None
        self._history_planned = [self.core.planned[0].copy()]
        self._history_actual = []
        return self._observations(), {a: {} for a in self.agents}

    def joint_action(self, actions: dict[str, Any]) -> tuple[NDArray[np.float64], int]:
        """Check every agent's action and flatten them in the flat order of docs/formulations.md: (the flat joint
        action ``MecEnv`` takes, clipped to [-1, 1]; components clipped)."""
        if not self.agents:
            raise RuntimeError("the episode is over (or reset() was never called); call reset() first")
        if actions.keys() != set(self.agents):
            missing = [a for a in self.agents if a not in actions]
            unknown = [a for a in actions if a not in self.agents]
            parts = []
            if missing:
                parts.append(f"missing actions for agents {missing}")
            if unknown:
                parts.append(f"unknown agents {unknown} (agents are {self.agents[0]} ... {self.agents[-1]})")
            raise ValueError("; ".join(parts))
        checked_uavs = [checked_action(agent, actions[agent], self._shape_uav) for agent in self.uav_agents]
        uavs = np.stack([a for a, _ in checked_uavs])
        clipped = sum(c for _, c in checked_uavs)
        users = self._stacked_user_actions(actions)
        if users is None:  # some action is malformed: check one by one, so that the error names the agent
            checked = [checked_action(a, actions[a], self._shape_user) for a in self.user_agents]
            users = np.stack([a for a, _ in checked])
            clipped += sum(c for _, c in checked)
        else:
            users, outside = clip_to_box(users)
            clipped += int(outside)
        return self.core.joint_from_groups(uavs[None], users[None])[0], clipped

    def _stacked_user_actions(self, actions: dict[str, Any]) -> NDArray[np.float64] | None:
        """All users' actions as one (K, 2) array when every one is well formed (one check instead of K)."""
        try:
            users = np.array([actions[a] for a in self.user_agents], dtype=np.float64)
        except (TypeError, ValueError):
            return None
        if users.shape != (self.core.K, *self._shape_user) or not (
            math.isfinite(users.min()) and math.isfinite(users.max())
        ):
            return None
        return users

    def step_joint(self, flat: NDArray[np.float64], clipped: int = 0) -> tuple[SlotResult, dict[str, Any]]:
        """Advance one slot with a checked flat joint action (in [-1, 1]); returns the slot and the shared info dict."""
        if not self.agents:
            raise RuntimeError("the episode is over (or reset() was never called); call reset() first")
        core = self.core
        result = core.step(core.split_flat_actions(to_decisions(flat[None])))
        self.clipped_actions += clipped
        info: dict[str, Any] = {"slot": slot_info(result, 0), "clipped_actions": clipped}
        self._history_actual.append(result.uav_actual[0])
        self._association = result.association[0]
        self._history_planned.append(result.uav_next_planned[0])
        if core.truncated:
            info["episode_totals"] = episode_info(core.episode_stats(), 0) | {"clipped_actions": self.clipped_actions}
            self.agents = []
        return result, info

    def step(
        self, actions: dict[str, Any]
    ) -> tuple[dict[str, Array32], dict[str, float], dict[str, bool], dict[str, bool], dict[str, dict]]:
        agents = self.agents
        flat, clipped = self.joint_action(actions)
        result, info = self.step_joint(flat, clipped)
        r = float(result.reward[0])
        truncated = not self.agents
        obs = self._observations()
        if self.render_mode == "human":
            self.render()
        return (
            obs,
            dict.fromkeys(agents, r),
            dict.fromkeys(agents, False),
            dict.fromkeys(agents, truncated),
            dict.fromkeys(agents, info),
        )

    # ------------------------------------------------------------------------------------------- state
    def state_dict(self) -> dict[str, Any]:
        """The env mid-episode as plain data (arrays, numbers, the generator's state dict): see ``MecCore``."""
        M = self.core.M
        return {
            "core": self.core.state_dict(),
            "np_random": None if self.np_random is None else self.np_random.bit_generator.state,
            "np_random_seed": self.np_random_seed,
            "agents": list(self.agents),
            "clipped_actions": self.clipped_actions,
            "history_planned": np.stack(self._history_planned) if self._history_planned else np.zeros((0, M, 3)),
            "history_actual": np.stack(self._history_actual) if self._history_actual else np.zeros((0, M, 3)),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore ``state_dict()``'s output; ``ValueError`` (nothing changed) when it does not fit this env."""
        agents = list(state["agents"])
        if agents and agents != self.possible_agents:
            raise ValueError(
                f"env state: {len(agents)} agents ({agents[0]} ... {agents[-1]}); this env has "
                f"{len(self.possible_agents)} ({self.possible_agents[0]} ... {self.possible_agents[-1]})"
            )
        rng = None if state["np_random"] is None else generator_from_state(state["np_random"])
        self.core.load_state_dict(state["core"])
        self.np_random, self.np_random_seed = rng, state["np_random_seed"]
        self.agents, self.clipped_actions = agents, int(state["clipped_actions"])
        self._history_planned = list(np.asarray(state["history_planned"], dtype=np.float64))
        self._history_actual = list(np.asarray(state["history_actual"], dtype=np.float64))

    # ------------------------------------------------------------------------------------------ render
    def render(self) -> NDArray[np.uint8] | None:
        if self.render_mode is None:
            return None
        import matplotlib

        if self.render_mode == "rgb_array":
            matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        from marl_mec.envs.render import draw_trajectory, figure_to_rgb

        if self._fig is None:
            self._fig = plt.figure(figsize=(10, 4.5), dpi=80)
        core = self.core
        draw_trajectory(
            self._fig,
            self._history_planned or [core.planned[0]],
            self._history_actual,
            core.users[0],
            core.bs,
            core.box_lo,
            core.box_hi,
            title=f"slot {core.n}/{core.N}  scheme {self.scenario.scheme}",
            association=self._association,
        )
        if self.render_mode == "human":
            plt.pause(0.001)
            return None
        return figure_to_rgb(self._fig)

    def close(self) -> None:
        if self._fig is not None:
            import matplotlib.pyplot as plt

            plt.close(self._fig)
            self._fig = None
