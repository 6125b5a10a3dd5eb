"""Learners: REDQ (single- and multi-agent) with a stacked critic ensemble; policies for acting."""

from marl_mec.algos.actors import ActorGroup, JointActor
from marl_mec.algos.buffer import Batch, ReplayBuffer
from marl_mec.algos.networks import EnsembleCritic, EnsembleLinear, SquashedGaussianActor
from marl_mec.algos.policy import ActorPolicy, Policy, RandomPolicy
from marl_mec.algos.redq import REDQ

__all__ = [
    "REDQ",
    "ActorGroup",
    "ActorPolicy",
    "JointActor",
    "Batch",
    "EnsembleCritic",
    "EnsembleLinear",
    "Policy",
    "RandomPolicy",
    "ReplayBuffer",
    "SquashedGaussianActor",
]
