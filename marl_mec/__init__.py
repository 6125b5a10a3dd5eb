"""marl-mec: UAV-assisted mobile edge computing with data compression and UAV jitter, as RL environments.

``import marl_mec`` registers ``marl_mec/UavMec-v0`` with Gymnasium (``gymnasium.make``) and PettingZoo.
"""

__version__ = "0.6.0"

__all__ = ["__version__"]

from marl_mec.registration import register_envs as _register_envs

_register_envs()
