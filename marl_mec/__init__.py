"""marl-mec: UAV-assisted mobile edge computing with data compression and UAV jitter, as RL environments."""

__version__ = "0.1.0"

__all__ = ["__version__"]


def _register() -> None:
    # Registering imports the env modules; keep it lazy so `import marl_mec.model` stays light.
    import importlib.util

    if importlib.util.find_spec("gymnasium") is not None:
        from marl_mec.envs import register_envs

        register_envs()
