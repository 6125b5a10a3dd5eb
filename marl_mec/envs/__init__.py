"""Environment views of the one batched simulator: PettingZoo parallel, Gymnasium single-agent and vector."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from marl_mec.config import Config, ScenarioConfig
from marl_mec.envs.core import Decisions, EpisodeStats, MecCore, SlotResult
from marl_mec.envs.parallel import MecParallelEnv
from marl_mec.envs.single import MecEnv
from marl_mec.envs.vector import MecVectorEnv
from marl_mec.registration import register_envs

ConfigLike = ScenarioConfig | Config | str | Path | None

__all__ = [
    "Decisions",
    "EpisodeStats",
    "MecCore",
    "MecEnv",
    "MecParallelEnv",
    "MecVectorEnv",
    "SlotResult",
    "env",
    "parallel_env",
    "register_envs",
    "single_env",
    "vector_env",
]


def parallel_env(config: ConfigLike = None, **kwargs: Any) -> MecParallelEnv:
    """PettingZoo parallel env; ``kwargs`` are ``render_mode`` and scenario overrides (``num_users=9``)."""
    return MecParallelEnv(config, **kwargs)


def env(config: ConfigLike = None, **kwargs: Any) -> Any:
    """PettingZoo AEC env (``parallel_to_aec`` of the parallel one)."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(parallel_env(config, **kwargs))


def single_env(config: ConfigLike = None, **kwargs: Any) -> MecEnv:
    """Gymnasium single-agent env (the paper's MDP)."""
    return MecEnv(config, **kwargs)


def vector_env(num_envs: int, config: ConfigLike = None, **kwargs: Any) -> MecVectorEnv:
    """Gymnasium vector env of ``num_envs`` batched scenarios."""
    return MecVectorEnv(num_envs, config, **kwargs)


register_envs()
