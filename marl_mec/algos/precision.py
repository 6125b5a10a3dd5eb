"""How a learner's update runs: its matmul precision and whether its critic loss is compiled.

Precision: ``run.<learner>.precision: auto`` becomes bfloat16 where the hardware computes it natively and float32
elsewhere, resolved once, before the run's ``config.yaml`` is written.

bfloat16 autocast at the paper's 40k-step scale (``reports/paper_redq_40k``) ends no worse than float32, and
each update is cheaper only where bf16 matrix products run natively: AVX512-BF16 or AMX on x86 CPUs, compute
capability 8.0+ on NVIDIA GPUs. Without them autocast emulates bf16 and is slower than float32.

Compilation (``run.<learner>.compile: true``): ``torch.compile`` of the critic loss whole (autocast's casts, the
products, the ReLUs, the target's min and the loss, with AOTAutograd's backward), opt-in because its kernels round
differently from eager ones, so a compiled run's numbers are its own (the same seed gives the same numbers within
either mode), and the first update of each shape waits for compilation.
"""

from __future__ import annotations

import functools
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import torch

PRECISIONS = ("auto", "float32", "bfloat16")
BF16_CPU_FLAGS = frozenset({"avx512_bf16", "amx_bf16"})
F = TypeVar("F", bound=Callable[..., object])


@functools.cache
def cpu_flags() -> frozenset[str]:
    """The CPU's feature flags as Linux reports them (empty where /proc/cpuinfo is absent)."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return frozenset()
    for line in text.splitlines():
        if line.startswith("flags"):
            return frozenset(line.split(":", 1)[1].split())
    return frozenset()


def native_bf16(device: torch.device) -> bool:
    """Whether ``device`` multiplies bfloat16 matrices natively."""
    if device.type == "cuda":
        return torch.cuda.is_available() and torch.cuda.get_device_capability(device)[0] >= 8
    if device.type == "cpu":
        return bool(cpu_flags() & BF16_CPU_FLAGS)
    return False


def resolve_precision(precision: str, device: torch.device) -> str:
    """``auto`` -> ``bfloat16`` where ``device`` has native bf16, else ``float32``; the others unchanged."""
    if precision not in PRECISIONS:
        raise ValueError(f"precision: {precision!r} is not one of {', '.join(PRECISIONS)}")
    if precision != "auto":
        return precision
    return "bfloat16" if native_bf16(device) else "float32"


def resolve_device(name: str) -> torch.device:
    """``run.device`` as a torch device (``auto``: CUDA where torch sees one)."""
    from marl_mec.config import ConfigError

    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise ConfigError("run.device: 'cuda' was asked for but torch sees no CUDA device; use cpu or auto")
    return torch.device(name)


def compile_blocker(device: torch.device) -> str | None:
    """Why ``torch.compile`` cannot run on ``device`` here (inductor needs a C++ compiler on CPU and Triton on
    CUDA), or None where it can."""
    if device.type == "cuda":
        from torch.utils._triton import has_triton

        return None if has_triton() else "torch.compile on CUDA needs Triton, which is not installed"
    try:
        from torch._inductor.cpp_builder import get_cpp_compiler

        cxx = get_cpp_compiler()
    except Exception as exc:  # noqa: BLE001 - whatever inductor's probe raises, the answer is "no compiler"
        return f"torch.compile on CPU needs a C++ compiler ({exc})"
    return None if shutil.which(cxx) else f"torch.compile on CPU needs a C++ compiler ({cxx!r} not found)"


def compiled(fn: F) -> F:
    """``fn`` under ``torch.compile`` with static shapes (a run's shapes never change)."""
    import torch._dynamo

    # Every learner's method shares one code object, whose compiled variants dynamo caps at 8 by default; a process
    # holding more learners (``bench redq --compile``: 2 kinds x 2 precisions x 4 population sizes) would fall
    # back to eager without a word.
    torch._dynamo.config.recompile_limit = max(torch._dynamo.config.recompile_limit, 64)
    # No FX graph cache: its key pickles the graph's globals, and pickle's module search stops at SuperSuit, whose
    # module __getattr__ raises ImportError where Python expects AttributeError; with SuperSuit imported (the
    # IPPO path, a user's script) the first compiled update crashed. Each process compiles afresh instead.
    return torch.compile(fn, dynamic=False, options={"fx_graph_cache": False})  # type: ignore[return-value]
