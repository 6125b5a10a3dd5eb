"""The agents' action box and its one map onto the model's decisions.

Every view (parallel, single, vector) takes actions in the symmetric box [-1, 1] as float32 spaces, the
convention of SB3, CleanRL and TorchRL (a Gaussian policy starts at mean 0, centred in the box). The model's
decisions (trajectory, CPU weights, alpha, gamma) live in [0, 1]; ``to_decisions`` is the one affine map between
them, u = (a + 1) / 2, applied by the views and nowhere else. Finite components outside the box are clipped and
counted (``info["clipped_actions"]``); shapes and non-finite values are errors.
"""

from __future__ import annotations

import math

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from marl_mec.type_aliases import Array32

ACTION_LOW, ACTION_HIGH = -1.0, 1.0
SPACE_DTYPE = np.float32  # every view's spaces, actions and observations


def as_observation(x: NDArray[np.float64]) -> Array32:
    """The core's float64 observation values as the views hand them out (``SPACE_DTYPE``)."""
    return x.astype(SPACE_DTYPE)


def action_box(shape: tuple[int, ...]) -> spaces.Box:
    """The agents' action space: [-1, 1]^shape, float32."""
    return spaces.Box(ACTION_LOW, ACTION_HIGH, shape, SPACE_DTYPE)


def observation_box(dim: int) -> spaces.Box:
    """An observation space: [0, 1]^dim, float32 (every observation is scaled into [0, 1])."""
    return spaces.Box(0.0, 1.0, (dim,), SPACE_DTYPE)


def to_decisions(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """Actions in [-1, 1] -> the model's decisions in [0, 1]."""
    return (a + 1.0) * 0.5


def to_actions(u: NDArray[np.float64]) -> NDArray[np.float64]:
    """The model's decisions in [0, 1] -> actions in [-1, 1] (``to_decisions``' inverse)."""
    return 2.0 * u - 1.0


def clip_to_box(a: NDArray[np.float64], axis: int | None = None) -> tuple[NDArray[np.float64], NDArray[np.int64] | int]:
    """(a clipped to [-1, 1], how many components were outside: in total, or per row along ``axis``)."""
    outside = (a < ACTION_LOW) | (a > ACTION_HIGH)
    count = outside.sum(axis=axis) if axis is not None else int(np.count_nonzero(outside))
    return (np.clip(a, ACTION_LOW, ACTION_HIGH) if outside.any() else a), count


def checked_action(name: str, value: object, shape: tuple[int, ...]) -> tuple[NDArray[np.float64], int]:
    """The action as float64 clipped to [-1, 1], and how many components needed clipping.

    :raises ValueError: naming ``name`` when the shape is wrong or a component is NaN or infinite.
    """
    try:
        a = np.array(value, dtype=np.float64)  # a copy: infos must not alias the caller's array
    except (TypeError, ValueError):
        raise ValueError(f"{name}: action {value!r} is not numeric; expected an array of shape {shape}") from None
    if a.shape != shape:
        raise ValueError(f"{name}: action has shape {a.shape}, expected {shape}")
    # min and max find NaN/inf (they propagate) in two reductions, with no overflow.
    if not (math.isfinite(float(a.min())) and math.isfinite(float(a.max()))):
        bad = np.flatnonzero(~np.isfinite(a).ravel())
        raise ValueError(
            f"{name}: action has NaN or inf at index {bad.tolist()[:8]}; every component must be finite, in [-1, 1]"
        )
    a, outside = clip_to_box(a)
    return a, int(outside)
