"""Collection for the shared loop: B scenarios a step from the batched core, or one Gymnasium env as a batch of 1.

Both give ``step(actions (B, A)) -> Step``: the transitions to store (with the true last observation of an
episode that just ended) and the observations to act on next (after the reset). All episodes of the core run in
lockstep, so they end and restart together.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np

from marl_mec.algos.policy import as_box
from marl_mec.envs.actions import action_box, as_observation
from marl_mec.envs.vector import MecVectorEnv
from marl_mec.training.env_state import EpisodeLog, env_state, restore_env


class Step(NamedTuple):
    next_obs: np.ndarray  # (B, D): what the buffer stores as s'
    reward: np.ndarray  # (B,)
    terminated: np.ndarray  # (B,) bool
    done: np.ndarray  # (B,) bool: terminated or truncated
    totals: list[dict[str, float]]  # one per episode that ended (info["episode_totals"]), in batch order
    obs: np.ndarray  # (B, D): what to act on next


class CoreCollector:
    """B scenarios of the batched core (``MecVectorEnv``), reset together as soon as their episodes end."""

    def __init__(self, env: MecVectorEnv) -> None:
        self.env, self.log = env, EpisodeLog()  # the log stays empty: the core saves its own state
        self.num_envs = env.num_envs
        self.observation_space, self.action_space = env.single_observation_space, env.single_action_space

    def agent_layout(self) -> dict[str, Any] | None:
        return self.env.agent_layout()

    def reset(self, seed: int | list[int]) -> np.ndarray:
        """Reset every row: ``seed`` + i for row i, or one seed per row."""
        return self.env.reset(seed=seed)[0]

    def step(self, actions: np.ndarray) -> Step:
        next_obs, reward, terminated, truncated, infos = self.env.step(actions)
        done = terminated | truncated
        totals: list[dict[str, float]] = []
        obs = next_obs
        if done.any():  # lockstep: all of them; restart now rather than on the next call (no ignored actions)
            ep = infos["episode_totals"]
            totals = [{k: float(v[b]) for k, v in ep.items()} for b in np.flatnonzero(done)]
            obs = self.env.reset()[0]
        return Step(next_obs, reward, terminated, done, totals, obs)

    def state_dict(self) -> dict[str, Any]:
        return env_state(self.env, self.log)  # type: ignore[arg-type]

    def close(self) -> None:
        self.env.close()


class SlotSolvingCollector(CoreCollector):
    """The hybrid learner's view of the batched core: it acts the UAVs' displacements (3 numbers each in [-1, 1], UAV
    after UAV); each row's slot solver (``ReferencePolicy.slot_actions``, one per row's scenario) makes the rest of
    the slot's decisions on the state the learner saw, and the core steps the whole action.

    :param env: the batched core, observing the paper's state.
    :param solvers: one reference per row (a population's members each with their own scenario values).
    :param residual_scale: one per row: > 0, the learner acts a correction to the greedy flight
        (``run.hybrid.residual_scale``).
    """

    def __init__(self, env: MecVectorEnv, solvers: list[Any], residual_scale: list[float] | None = None) -> None:
        super().__init__(env)
        if len(solvers) != env.num_envs:
            raise ValueError(f"{len(solvers)} slot solvers for {env.num_envs} rows")
        self.solvers = solvers
        self.residual_scale = residual_scale or [0.0] * env.num_envs
        self.action_space = action_box((3 * env.core.M,))

    def step(self, actions: np.ndarray) -> Step:
        state = as_observation(self.env.core.observe("state"))  # what the learner acted on
        whole = [
            solver.hybrid_actions(row, flown, scale)
            for solver, row, flown, scale in zip(self.solvers, state, actions, self.residual_scale, strict=True)
        ]
        return super().step(np.stack(whole))


class GymCollector:
    """Any Gymnasium env (``run.env: Pendulum-v1``) as a batch of one; its state is its episode log."""

    num_envs = 1

    def __init__(self, env: gym.Env) -> None:
        self.env, self.log = env, EpisodeLog()
        self.observation_space, self.action_space = env.observation_space, as_box(env.action_space)

    def agent_layout(self) -> dict[str, Any] | None:
        return None

    def reset(self, seed: int | list[int]) -> np.ndarray:
        seed = seed[0] if isinstance(seed, list) else seed
        return np.asarray(self.log.reset(self.env, seed)[0])[None]

    def step(self, actions: np.ndarray) -> Step:
        next_obs, reward, terminated, truncated, info = self.log.step(self.env, actions[0])
        done = bool(terminated or truncated)
        obs = next_obs
        totals = [dict(info.get("episode_totals", {}))] if done else []
        if done:
            obs, _ = self.log.reset(self.env)
        return Step(
            np.asarray(next_obs)[None],
            np.array([reward], float),
            np.array([terminated], bool),
            np.array([done]),
            totals,
            np.asarray(obs)[None],
        )

    def state_dict(self) -> dict[str, Any]:
        return env_state(self.env, self.log)

    def close(self) -> None:
        self.env.close()


def restore_collector(
    make: Callable[[], CoreCollector | GymCollector], state: dict[str, Any], obs: np.ndarray
) -> CoreCollector | GymCollector:
    """A new collector from ``make`` brought to a checkpoint's ``state``; ``obs`` (B, D) is what it was to act on.

    :raises CheckpointError: when the state does not fit.
    """
    collector = make()
    log = EpisodeLog()
    collector.env = restore_env(lambda: collector.env, state, obs[0], log)  # type: ignore[assignment,arg-type,return-value]
    collector.log = log
    return collector
