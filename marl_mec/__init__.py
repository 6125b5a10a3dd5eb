"""marl-mec: UAV-assisted mobile edge computing with data compression and UAV jitter, as RL environments.

``import marl_mec.envs`` registers ``marl_mec/UavMec-v0`` with Gymnasium and PettingZoo.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
