"""What the training loop asks of a learner; the aliases the learners and the loop share."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol

from torch import Tensor, nn

from marl_mec.algos.buffer import ReplayBuffer

Stats = Mapping[str, Tensor]
"""Named statistics of one update, one value per population member (tensors [P]), e.g.
``{"losses/critic": ..., "charts/alpha": ...}``: logged as they come."""


class Learner(Protocol):
    """An off-policy learner on the shared loop (``marl_mec.experiments.train``): the loop collects, stores,
    evaluates, logs and checkpoints; the learner only updates.

    A learner holds ``population`` members (P; a solo run is 1): ``act`` maps observations [P, batch, obs_dim] to
    actions [P, batch, act_dim] in [-1, 1]; ``update`` returns statistics with one value per member ([P]);
    ``export(p)`` is member p's acting policy as weights-only data (what its ``actor.pt`` holds).
    """

    actor: nn.Module
    updates: int
    population: int

    def update(self, buffer: ReplayBuffer) -> Stats: ...

    def act(self, obs: Tensor, deterministic: bool = False) -> Tensor: ...

    def state_dict(self) -> dict[str, Any]: ...

    def load_state_dict(self, state: dict[str, Any]) -> None: ...

    def export(self, member: int = 0) -> dict[str, Any]: ...
