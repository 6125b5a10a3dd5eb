"""The training env's state in a checkpoint, as data: no env object is ever pickled.

Our envs (``MecEnv``, ``MecVectorEnv``) give ``state_dict()``: their tapes, positions and generator states.
Any other Gymnasium env (``run.env: Pendulum-v1``) is saved as how its episode began (the reset seed, or the
generator state before the reset) and the actions taken since, and restored by replaying them, which gives
the same state for any env whose randomness comes from its ``np_random``; the restored observation is checked
against the saved one.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from marl_mec.rng import generator_from_state
from marl_mec.training.checkpoint import CheckpointError, to_arrays, to_tensors


class EpisodeLog:
    """How the current episode of an env began, and the actions taken in it since."""

    def __init__(self) -> None:
        self.start: dict[str, Any] = {}
        self.actions: list[np.ndarray] = []

    def reset(self, env: gym.Env, seed: int | None = None) -> tuple[Any, dict[str, Any]]:
        """``env.reset(seed=seed)``, remembering how it began."""
        if seed is not None:
            self.start = {"seed": int(seed)}
        else:
            self.start = {"rng": env.unwrapped.np_random.bit_generator.state}
        self.actions = []
        return env.reset(seed=seed)

    def step(self, env: gym.Env, action: np.ndarray) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        """``env.step(action)``, remembering the action."""
        self.actions.append(np.array(action, copy=True))
        return env.step(action)


def env_state(env: gym.Env, log: EpisodeLog) -> dict[str, Any]:
    """The env's state as tensors and plain data (``state_dict()`` where it has one, else its episode log)."""
    inner: Any = env.unwrapped  # duck-typed: any env, with or without state_dict()
    if callable(getattr(inner, "state_dict", None)):
        return {"kind": "state_dict", "state": to_tensors(inner.state_dict())}
    return {"kind": "replay", "start": log.start, "actions": to_tensors(list(log.actions))}


def restore_env(make_env: Callable[[], gym.Env], state: dict[str, Any], obs: Any, log: EpisodeLog) -> gym.Env:
    """A new env from ``make_env`` brought to the saved ``state``; ``log`` is refilled for the next checkpoint.

    :raises CheckpointError: when the state does not fit the env, or the replay does not reach ``obs``.
    """
    env = make_env()
    inner: Any = env.unwrapped  # duck-typed, as in env_state
    try:
        if state["kind"] == "state_dict":
            if not callable(getattr(inner, "load_state_dict", None)):
                raise CheckpointError(f"the checkpoint holds a state_dict, but {type(inner).__name__} cannot load one")
            inner.load_state_dict(to_arrays(state["state"]))
            return env
        start, actions = state["start"], to_arrays(state["actions"])
        if "seed" in start:
            last = log.reset(env, start["seed"])[0]
        else:
            env.reset(seed=0)  # sets up the wrappers; the generator is then put back where the episode began
            inner.np_random = generator_from_state(start["rng"])
            last = log.reset(env)[0]
        for a in actions:
            last = log.step(env, a)[0]
        if not np.array_equal(np.asarray(last), np.asarray(obs)):
            raise CheckpointError(
                f"replaying {len(actions)} actions in {type(inner).__name__} did not reach the saved "
                "observation: the env is not reproducible from its seed"
            )
        return env
    except (KeyError, TypeError, ValueError) as exc:
        env.close()
        raise CheckpointError(f"the env state does not fit this env: {exc}") from None
