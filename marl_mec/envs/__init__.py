"""Environment views of the one batched simulator: PettingZoo parallel, Gymnasium single-agent and vector."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from marl_mec.config import Config, ScenarioConfig
from marl_mec.envs.core import Decisions, EpisodeStats, MecCore, SlotResult
from marl_mec.envs.parallel import MecParallelEnv
from marl_mec.envs.single import MecEnv
from marl_mec.envs.vector import MecVectorEnv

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


_registered = False


def register_envs() -> None:
    """Register ``marl_mec/UavMec-v0`` (and the learning check ``marl_mec/TargetBandit-v0``) with Gymnasium, and
    ``marl_mec/UavMec-v0`` with PettingZoo's registries."""
    global _registered
    if _registered:
        return
    _registered = True
    import gymnasium

    if "marl_mec/UavMec-v0" not in gymnasium.registry:
        gymnasium.register(
            id="marl_mec/UavMec-v0",
            entry_point="marl_mec.envs.single:MecEnv",
            vector_entry_point="marl_mec.envs.vector:MecVectorEnv",
            disable_env_checker=False,
        )
    if "marl_mec/TargetBandit-v0" not in gymnasium.registry:
        gymnasium.register(id="marl_mec/TargetBandit-v0", entry_point="marl_mec.envs.toy:TargetBandit")
    try:
        import pettingzoo

        register = getattr(pettingzoo, "register", None)
        if register is not None:
            registry = getattr(pettingzoo, "parallel_registry", {})
            if "marl_mec/UavMec-v0" not in registry:
                register("parallel", "marl_mec/UavMec-v0", "marl_mec.envs:parallel_env")
                register("aec", "marl_mec/UavMec-v0", "marl_mec.envs:env")
    except ImportError:  # pragma: no cover - pettingzoo is a dependency
        pass


register_envs()
