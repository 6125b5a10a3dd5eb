"""What the training loop asks of a learner; the aliases the learners and the loop share."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol

from torch import Tensor, nn

from marl_mec.algos.buffer import ReplayBuffer

Stats = Mapping[str, "Tensor | float"]
"""Named statistics of one update, e.g. ``{"losses/critic": ..., "charts/alpha": ...}``: logged as they come."""


class Learner(Protocol):
    """An off-policy learner on the shared loop (``marl_mec.experiments.train``): the loop collects, stores,
    evaluates, logs and checkpoints; the learner only updates.

    ``actor`` maps a batch of observations to actions in [-1, 1] (``actor(obs, deterministic, with_log_prob)``);
    ``export()`` is the acting policy as weights-only data (what ``actor.pt`` holds).
    """

    actor: nn.Module
    updates: int

    def update(self, buffer: ReplayBuffer) -> Stats: ...

    def state_dict(self) -> dict[str, Any]: ...

    def load_state_dict(self, state: dict[str, Any]) -> None: ...

    def export(self) -> dict[str, Any]: ...
