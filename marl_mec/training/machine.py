"""What a run or a benchmark ran on, recorded beside its figures."""

from __future__ import annotations

from typing import Any

import numpy as np


def machine() -> dict[str, Any]:
    """What a benchmark ran on: CPU model and the flags that decide the kernels, cores, the last-level cache (which
    sizes the actors' gradient-free blocks), torch and numpy."""
    import os
    import platform

    import torch

    from marl_mec.algos.kernels import last_level_cache_bytes
    from marl_mec.algos.precision import cpu_flags

    model = platform.processor() or platform.machine()
    try:
        for line in open("/proc/cpuinfo").read().splitlines():  # noqa: SIM115 - a short read
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    wanted = ("avx2", "avx512f", "avx512_bf16", "amx_bf16", "amx_tile", "avx512_vnni")
    return {
        "cpu": model,
        "flags": [f for f in wanted if f in cpu_flags()],
        "cores": os.cpu_count(),
        "torch": torch.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
        "OMP_WAIT_POLICY": os.environ.get("OMP_WAIT_POLICY"),
        "last_level_cache_bytes": last_level_cache_bytes(),
        "cuda": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None,
    }
