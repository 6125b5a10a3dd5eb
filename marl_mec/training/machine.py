"""What a run or a benchmark ran on, recorded beside its figures."""

from __future__ import annotations

import functools
import statistics
import time
from collections.abc import Callable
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


@functools.cache
def speed(repeats: int = 3) -> dict[str, float]:
    """How fast this machine does the two kinds of work a learner spends its core-seconds on, per CPU-second on one
    thread: steps of the single-agent env at the paper's K = 15 under fixed random actions (Python and numpy on small
    arrays, where PPO, A2C and IPPO spend theirs) and float32 products of 256 x 256 matrices (the critics' update,
    where REDQ and the hybrid spend theirs); medians of ``repeats``, measured once per process (about 0.3 s).

    Every run's ``summary.json`` records it beside :func:`machine`: virtual machines that report the same CPU model
    differ by up to 1.7x in a learner's steps a core-second, so a budget in core-seconds is the same budget only
    where these read alike."""
    from marl_mec.envs import MecEnv

    env = MecEnv(num_users=15)
    actions = np.random.default_rng(0).random((200, env.parallel.core.action_dim))
    env_rates = []
    for _ in range(repeats):
        env.reset(seed=0)
        t0 = time.process_time()
        for act in actions:
            *_, terminated, truncated, _ = env.step(act)
            if terminated or truncated:
                env.reset()
        env_rates.append(len(actions) / (time.process_time() - t0))
    return {
        "env_steps_per_cpu_s": float(statistics.median(env_rates)),
        "matmul_float32_gflop_per_cpu_s": matmul_gflops(256, calls=100, repeats=repeats, clock=time.process_time),
    }


def matmul_gflops(
    size: int,
    dtype_name: str = "float32",
    threads: int = 1,
    calls: int = 1,
    repeats: int = 5,
    clock: Callable[[], float] = time.perf_counter,
) -> float:
    """GFLOP a second of ``calls`` products of two ``size`` x ``size`` matrices in ``dtype_name`` (float32 or
    bfloat16) on ``threads`` threads, after one product to warm up: the median of ``repeats`` on ``clock``
    (``time.perf_counter``: wall-clock seconds; ``time.process_time``: CPU seconds)."""
    import torch

    dtype = torch.bfloat16 if dtype_name == "bfloat16" else torch.float32
    old = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        gen = torch.Generator().manual_seed(0)
        a, b = (torch.randn(size, size, generator=gen).to(dtype) for _ in range(2))
        torch.mm(a, b)
        times = []
        for _ in range(repeats):
            t0 = clock()
            for _ in range(calls):
                torch.mm(a, b)
            times.append(clock() - t0)
    finally:
        torch.set_num_threads(old)
    return float(calls * 2 * size**3 / statistics.median(times) / 1e9)
