"""The array types the package's signatures share, in one place (what SB3's ``type_aliases`` is to SB3)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TypeAlias

import numpy as np
from numpy.typing import NDArray

Array: TypeAlias = NDArray[np.float64]
"""The model's and the core's float64 arrays, leading batch dimensions first, e.g. (B, K)."""
Array32: TypeAlias = NDArray[np.float32]
"""What the views hand out and take (observations and actions are float32, as the spaces say)."""
Operand: TypeAlias = NDArray[np.floating] | float
"""What the cost model's functions broadcast over: a float array of any shape, or a scalar."""
Samples: TypeAlias = Sequence[float] | NDArray[np.floating]
"""One number per seed (or per episode): what the statistics take."""
