"""Learners: REDQ with a stacked critic ensemble; policies for acting."""

from marl_mec.algos.buffer import Batch, ReplayBuffer
from marl_mec.algos.networks import EnsembleCritic, EnsembleLinear, SquashedGaussianActor
from marl_mec.algos.policy import ActorPolicy, Policy, RandomPolicy
from marl_mec.algos.redq import REDQ, TrainStats

__all__ = [
    "REDQ",
    "ActorPolicy",
    "Batch",
    "EnsembleCritic",
    "EnsembleLinear",
    "Policy",
    "RandomPolicy",
    "ReplayBuffer",
    "SquashedGaussianActor",
    "TrainStats",
]
