"""How the networks' arithmetic runs on a CPU: the products of stacked layers, the bfloat16 ReLU, the sum over a
short axis under ``torch.compile``, and the blocks of rows a gradient-free forward is cut into. Each gives the
same values as the plain torch operation it replaces (tested); why each exists, with its measurements, is on the
documentation's performance page.
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import Tensor
from torch.nn import functional as F

NARROW = 16
"""Output widths below this take another route than the batched product in eager float32 on a CPU (``affine``):
the BLAS kernels reached for a few output columns are far below the machine's product rate."""


# ---------------------------------------------------------------------------------------------- blocks
def last_level_cache_bytes(root: str = "/sys/devices/system/cpu/cpu0/cache") -> int | None:
    """The size of CPU 0's last-level cache as Linux's sysfs describes it (``index*/level``, ``index*/size``,
    e.g. ``16384K``); None where it says nothing (another OS, a container without sysfs)."""
    best: tuple[int, int] | None = None
    for index in Path(root).glob("index*"):
        try:
            level, size = int((index / "level").read_text()), (index / "size").read_text().strip()
            value = int(size[:-1]) * {"K": 2**10, "M": 2**20, "G": 2**30}[size[-1]] if size[-1] in "KMG" else int(size)
        except (OSError, ValueError, IndexError):
            continue
        best = max(best or (level, value), (level, value))
    return None if best is None else best[1]


def block_bytes(cache: int | None) -> int:
    """Bytes of hidden activations per block of a gradient-free forward: an eighth of the last-level cache (a
    layer's input and output blocks live together, beside the weights and the other cores' share), within 1 to
    8 MiB; 8 MiB where the cache is unknown."""
    return 8 * 2**20 if cache is None else min(8 * 2**20, max(2**20, cache // 8))


# Set by hand to override (the benchmark's one-pass draw, the tests' small blocks).
CHUNK_BYTES = block_bytes(last_level_cache_bytes())


def block_rows(members: int, width: int, agents: int, total: int | None = None, itemsize: int = 4) -> int:
    """Rows per block of a gradient-free forward of ``members`` stacked layers ``width`` units wide:
    ``CHUNK_BYTES`` of activations (of ``itemsize`` bytes) over the members, a whole number of agents' rows;
    with ``total`` rows to cover, blocks of equal size (none left small)."""
    unit = max(agents, 1)
    rows = max(1, CHUNK_BYTES // (itemsize * members * width * unit)) * unit
    if total is None or rows >= total:
        return rows
    count = -(-total // rows)
    return -(-total // (count * unit)) * unit  # ceil(total / count), rounded up to whole agents


# ---------------------------------------------------------------------------------------------- products
def affine(x: Tensor, w: Tensor, b: Tensor) -> Tensor:
    """x @ w + b over stacked members, [m, rows, in] x [m, in, out] + [m, 1, out] -> [m, rows, out].

    Eager: one ``baddbmm``, except for narrow outputs in float32 on a CPU (below ``NARROW``): a single column as
    products and a sum, a few columns with the weights' columns made contiguous first. Under ``torch.compile``:
    the product alone, with the bias added in the pointwise kernel inductor fuses after it (with the ReLU and the
    next cast), one pass over the activations fewer than ``baddbmm``'s copy of the bias.
    """
    if torch.compiler.is_compiling():
        out = torch.bmm(x, w)
        return out + b.to(out.dtype)  # in the product's precision (bfloat16 under autocast), as baddbmm's
    width = w.shape[-1]
    if width < NARROW and x.device.type == "cpu" and x.dtype == torch.float32 and not torch.is_autocast_enabled("cpu"):
        if width == 1:  # a critic's output
            return (x * w.transpose(-1, -2)).sum(-1, keepdim=True) + b
        w = w.transpose(-1, -2).contiguous().transpose(-1, -2)  # an actor's heads: a copy of out x in values
    return torch.baddbmm(b, x, w)


def sum_last(x: Tensor) -> Tensor:
    """``x.sum(-1)`` in float32 as a product with a column of ones, for compiled code: inductor fuses a sum over
    a short last axis into its producer as a scalar loop over rows, where the product keeps the producer a
    vectorised pointwise kernel."""
    with torch.autocast(x.device.type, enabled=False):
        return (x.float() @ torch.ones(x.shape[-1], 1, device=x.device)).squeeze(-1)


# ---------------------------------------------------------------------------------------------- ReLU
def bf16_relu_values_(x: Tensor) -> Tensor:
    """max(x, 0) in place on a bfloat16 tensor: its int16 view clamped at 0 (the sign bits agree)."""
    x.view(torch.int16).clamp_min_(0)
    return x


class Bf16Relu(torch.autograd.Function):
    """ReLU in place on a bfloat16 tensor through its int16 view, exactly ``F.relu_``'s values and gradients.

    A bfloat16's sign is its int16's sign, so clamping the int16 view at 0 is the ReLU, and the backward's mask
    is the output's int16 clamped to {0, 1}, multiplied into the gradient's int16: torch's int16 elementwise
    kernels are several times faster on a CPU than its bfloat16 ones. (One difference: a NaN with its sign bit
    set becomes 0, where torch's ReLU keeps it.)
    """

    @staticmethod
    def forward(ctx: torch.autograd.function.FunctionCtx, x: Tensor) -> Tensor:  # type: ignore[override]
        bf16_relu_values_(x)
        ctx.mark_dirty(x)
        ctx.save_for_backward(x)
        return x

    @staticmethod
    def backward(ctx: torch.autograd.function.FunctionCtx, grad: Tensor) -> Tensor:  # type: ignore[override]
        (out,) = ctx.saved_tensors  # type: ignore[attr-defined]
        mask = out.view(torch.int16).clamp_max(1)  # 0 where out = 0, 1 where out > 0
        return mask.mul_(grad.contiguous().view(torch.int16)).view(torch.bfloat16)  # the gradient's bits, or +0


def relu_(x: Tensor) -> Tensor:
    """``F.relu_`` (in place: the product it follows is not needed for the backward, its output is), through
    ``Bf16Relu`` for bfloat16 CPU tensors."""
    if x.dtype == torch.bfloat16 and x.device.type == "cpu" and not torch.compiler.is_compiling():
        if not (x.requires_grad and torch.is_grad_enabled()):  # no graph to record: skip autograd's overhead
            return bf16_relu_values_(x)
        return Bf16Relu.apply(x)  # type: ignore[no-any-return]
    return F.relu_(x)
