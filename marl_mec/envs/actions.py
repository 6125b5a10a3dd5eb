"""Checking agents' actions: shape and finiteness are errors, finite values outside [0, 1] are clipped."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray


def checked_action(name: str, value: object, shape: tuple[int, ...]) -> tuple[NDArray[np.float64], int]:
    """The action as float64 clipped to [0, 1], and how many components needed clipping.

    :raises ValueError: naming ``name`` when the shape is wrong or a component is NaN or infinite.
    """
    try:
        a = np.array(value, dtype=np.float64)  # a copy: infos must not alias the caller's array
    except (TypeError, ValueError):
        raise ValueError(f"{name}: action {value!r} is not numeric; expected an array of shape {shape}") from None
    if a.shape != shape:
        raise ValueError(f"{name}: action has shape {a.shape}, expected {shape}")
    # min and max find NaN/inf (they propagate) and out-of-box values in two reductions, with no overflow.
    lo, hi = float(a.min()), float(a.max())
    if not (math.isfinite(lo) and math.isfinite(hi)):
        bad = np.flatnonzero(~np.isfinite(a).ravel())
        raise ValueError(
            f"{name}: action has NaN or inf at index {bad.tolist()[:8]}; every component must be finite, in [0, 1]"
        )
    outside = 0
    if lo < 0.0 or hi > 1.0:
        outside = int(np.count_nonzero((a < 0.0) | (a > 1.0)))
        a = np.clip(a, 0.0, 1.0)
    return a, outside
