"""Environment ids, registered by ``import marl_mec`` with string entry points (nothing heavy is imported)."""

from __future__ import annotations

ENV_ID = "marl_mec/UavMec-v0"


def register_envs() -> None:
    """Register ``marl_mec/UavMec-v0`` with Gymnasium, and with PettingZoo's registries where the installed
    PettingZoo has them."""
    try:
        import gymnasium
    except ImportError:  # pragma: no cover - a dependency
        return
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(
            id=ENV_ID, entry_point="marl_mec.envs.single:MecEnv", vector_entry_point="marl_mec.envs.vector:MecVectorEnv"
        )
    try:
        import pettingzoo
    except ImportError:  # pragma: no cover - a dependency
        return
    register = getattr(pettingzoo, "register", None)
    registry = getattr(pettingzoo, "parallel_registry", None)
    if register is not None and registry is not None and ENV_ID not in registry:
        register("parallel", ENV_ID, "marl_mec.envs:parallel_env")
        register("aec", ENV_ID, "marl_mec.envs:env")
