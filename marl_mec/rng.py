"""numpy generators saved and restored as plain data (their ``bit_generator.state`` dicts), never pickled."""

from __future__ import annotations

from typing import Any

import numpy as np

_BIT_GENERATORS = {
    "PCG64": np.random.PCG64,
    "PCG64DXSM": np.random.PCG64DXSM,
    "MT19937": np.random.MT19937,
    "Philox": np.random.Philox,
    "SFC64": np.random.SFC64,
}


def generator_from_state(state: dict[str, Any]) -> np.random.Generator:
    """A numpy ``Generator`` continuing from ``bit_generator.state`` (a plain dict), for the known bit generators."""
    kind = state.get("bit_generator") if isinstance(state, dict) else None
    if kind not in _BIT_GENERATORS:
        raise ValueError(f"generator state: bit generator {kind!r} is not one of {sorted(_BIT_GENERATORS)}")
    bit_gen = _BIT_GENERATORS[kind]()
    bit_gen.state = state
    return np.random.Generator(bit_gen)
