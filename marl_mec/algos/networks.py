"""Networks held as stacked weights: a critic ensemble (P members of X critics each), stacked tanh-squashed
Gaussian actors, and the helpers that stack P solo modules into one and take member p back out.

Every parameter of a stacked module has a leading axis of P x (members per population member), so stacking is
a concatenation and a member's slice is a view; Adam and the polyak step are elementwise, so members stay
independent through them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import torch
from torch import Tensor, nn
from torch.nn import functional as F

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0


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
    """Bytes of hidden activations per block of a gradient-free actor forward: an eighth of the last-level cache
    (a layer's input and output blocks live together, beside the weights and the other cores' share), within 1 to
    8 MiB; 8 MiB where the cache is unknown. Timed for the multi-agent targets' draw at P = 1 ... 8: 4-8 MiB
    (2^21-2^22 bfloat16 values) best on an Intel Xeon with AMX, 1-2 MiB (2^18-2^19 float32 values) on an AMD EPYC
    with a 16 MiB L3, where 16 MiB blocks streamed through memory (134 against 85 ms at P = 1)."""
    return 8 * 2**20 if cache is None else min(8 * 2**20, max(2**20, cache // 8))


# Set by hand to override (the benchmark's one-pass draw, the tests' small blocks).
CHUNK_BYTES = block_bytes(last_level_cache_bytes())


def _bf16_relu_values_(x: Tensor) -> Tensor:
    """max(x, 0) in place on a bfloat16 tensor: its int16 view clamped at 0 (the sign bits agree)."""
    x.view(torch.int16).clamp_min_(0)
    return x


class _Bf16Relu(torch.autograd.Function):
    """ReLU in place on a bfloat16 tensor through its int16 view, exactly ``F.relu_``'s values and gradients.

    A bfloat16's sign is its int16's sign, so clamping the int16 view at 0 is the ReLU, and the backward's mask
    is the output's int16 clamped to {0, 1}, multiplied into the gradient's int16. On CPU, torch's bfloat16
    elementwise kernels run at about 1 GB/s here, and the ReLUs and their backward were about 15% of a bfloat16
    critic update; the int16 kernels are several times faster. (One difference: a NaN with its sign bit set
    becomes 0, where torch's ReLU keeps it.)
    """

    @staticmethod
    def forward(ctx: torch.autograd.function.FunctionCtx, x: Tensor) -> Tensor:  # type: ignore[override]
        _bf16_relu_values_(x)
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
    ``_Bf16Relu`` for bfloat16 CPU tensors."""
    if x.dtype == torch.bfloat16 and x.device.type == "cpu" and not torch.compiler.is_compiling():
        if not (x.requires_grad and torch.is_grad_enabled()):  # no graph to record: skip autograd's overhead
            return _bf16_relu_values_(x)
        return _Bf16Relu.apply(x)  # type: ignore[no-any-return]
    return F.relu_(x)


def mlp(in_dim: int, out_dim: int, hidden: int, layers: int) -> nn.Sequential:
    """``layers`` hidden ReLU layers of ``hidden`` units, then a linear output."""
    mods: list[nn.Module] = []
    d = in_dim
    for _ in range(layers):
        mods += [nn.Linear(d, hidden), nn.ReLU()]
        d = hidden
    mods.append(nn.Linear(d, out_dim))
    return nn.Sequential(*mods)


class EnsembleLinear(nn.Module):
    """X linear layers held as one weight tensor [X, in, out] and one bias [X, 1, out].

    Initialised member by member like ``nn.Linear`` (Kaiming-uniform weights, uniform bias in +-1/sqrt(in)).

    :param members: X, the ensemble size.
    :param in_features: input width.
    :param out_features: output width.
    """

    def __init__(self, members: int, in_features: int, out_features: int) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.empty(members, in_features, out_features))
        self.bias = nn.Parameter(torch.empty(members, 1, out_features))
        bound = 1.0 / math.sqrt(in_features)
        for i in range(members):
            w = torch.empty(out_features, in_features)
            nn.init.kaiming_uniform_(w, a=math.sqrt(5))
            self.weight.data[i] = w.t()
        nn.init.uniform_(self.bias, -bound, bound)

    def forward(self, x: Tensor, idx: Tensor | None = None) -> Tensor:
        """``x``: [X or len(idx), batch, in] (or [batch, in], shared by all members) -> [., batch, out]."""
        w, b = (self.weight, self.bias) if idx is None else (self.weight[idx], self.bias[idx])
        if x.dim() == 2:
            x = x.unsqueeze(0).expand(w.shape[0], -1, -1)
        return affine(x, w, b)


NARROW = 16
"""Output widths below this take another route in eager float32 on a CPU (``affine``): on an AMD EPYC with AVX2 (torch
2.13) the batched product with 2 to 8 output columns ran 3 to 4 times slower than the same product with the weights'
columns contiguous (the two were even from 16 columns on), and with one column at about 1 GFLOP/s."""


def affine(x: Tensor, w: Tensor, b: Tensor) -> Tensor:
    """x @ w + b over stacked members, [m, rows, in] x [m, in, out] + [m, 1, out] -> [m, rows, out].

    Eager: one ``baddbmm``. Under ``torch.compile``: the product alone, and the bias added in the pointwise kernel
    inductor fuses after it (with the ReLU and the next cast), where ``baddbmm`` would first copy the bias over the
    whole output and then accumulate into it: one pass over the activations fewer (1.05x a compiled REDQ step).
    """
    if torch.compiler.is_compiling():
        out = torch.bmm(x, w)
        return out + b.to(out.dtype)  # in the product's precision (bfloat16 under autocast), as baddbmm's
    width = w.shape[-1]
    if width < NARROW and x.device.type == "cpu" and x.dtype == torch.float32 and not torch.is_autocast_enabled("cpu"):
        if width == 1:  # a critic's output: products and sums, where the batched product with one column runs ~1 GFLOP/s
            return (x * w.transpose(-1, -2)).sum(-1, keepdim=True) + b
        # an actor's heads: the weights' columns made contiguous first (a copy of out x in values); with the
        # factor in its own row-major layout the BLAS kernel reached ran 4x slower (0.69 against 0.15 ms for
        # 4,050 rows x 128 -> 2), with no copy of the input in the profile
        w = w.transpose(-1, -2).contiguous().transpose(-1, -2)
    return torch.baddbmm(b, x, w)


class EnsembleCritic(nn.Module):
    """X Q-networks Q_i(s, a) evaluated together by batched matrix products, for each of P population members
    (P x X networks in one weight tensor per layer; member p's critics are rows p*X ... p*X + X - 1).

    :param obs_dim: observation width.
    :param act_dim: action width.
    :param members: X, critics per population member.
    :param hidden: units per hidden layer.
    :param layers: hidden layers.
    :param population: P.
    """

    def __init__(self, obs_dim: int, act_dim: int, members: int, hidden: int, layers: int, population: int = 1) -> None:
        super().__init__()
        self.members, self.population = members, population
        dims = [obs_dim + act_dim] + [hidden] * layers + [1]
        self.layers = nn.ModuleList(EnsembleLinear(population * members, i, o) for i, o in zip(dims[:-1], dims[1:], strict=True))
        self.register_buffer("offsets", torch.arange(population) * members, persistent=False)

    def forward(self, obs: Tensor, act: Tensor, idx: Tensor | None = None) -> Tensor:
        """``obs`` [P, batch, obs_dim], ``act`` [P, batch, act_dim] -> Q values [P, X (or Y), batch] of each member's
        critics (all, or those in ``idx`` [P, Y], each member's own subset)."""
        h = torch.cat([obs, act], dim=-1)
        if torch.is_autocast_enabled(h.device.type):  # cast before the X-fold copy below, not after: the same values
            h = h.to(torch.get_autocast_dtype(h.device.type))
        P, n, width = h.shape
        k = self.members if idx is None else idx.shape[1]
        rows = None if idx is None else (idx + self.offsets[:, None]).reshape(-1)
        h = h.unsqueeze(1).expand(P, k, n, width).reshape(P * k, n, width)
        last = len(self.layers) - 1
        for i, layer in enumerate(self.layers):
            h = layer(h, rows)
            if i < last:
                h = relu_(h)
        return h.reshape(P, k, n)


class SquashedGaussianActor(nn.Module):
    """pi(a|s): a Gaussian squashed by tanh into [-1, 1]^dim; callers map [-1, 1] onto the action box.

    :param obs_dim: observation width.
    :param act_dim: action width.
    :param hidden: units per hidden layer.
    :param layers: hidden layers.
    """

    def __init__(self, obs_dim: int, act_dim: int, hidden: int, layers: int) -> None:
        super().__init__()
        self.trunk = mlp(obs_dim, hidden, hidden, layers - 1) if layers > 1 else nn.Identity()
        trunk_out = hidden if layers > 1 else obs_dim
        self.trunk_act = nn.ReLU() if layers > 1 else nn.Identity()
        self.mu = nn.Linear(trunk_out, act_dim)
        self.log_std = nn.Linear(trunk_out, act_dim)

    def forward(self, obs: Tensor, deterministic: bool = False, with_log_prob: bool = True) -> tuple[Tensor, Tensor | None]:
        """(action in [-1, 1], log pi(action|obs) or None)."""
        h = self.trunk_act(self.trunk(obs))
        return squash(self.mu(h), None if deterministic else self.log_std(h), deterministic, with_log_prob)


def member_noise(shape: torch.Size, generators: Sequence[torch.Generator] | None, like: Tensor) -> Tensor:
    """Standard normal noise of ``shape`` whose leading axis is split evenly over the population members, member
    p's part drawn from ``generators[p]`` alone (so a member's draws never depend on its mates); ``None``: the
    global generator."""
    if generators is None:
        return torch.randn(shape, dtype=like.dtype, device=like.device)
    part = (shape[0] // len(generators), *shape[1:])
    draws = [torch.randn(part, generator=g, dtype=like.dtype, device=like.device) for g in generators]
    return draws[0] if len(draws) == 1 else torch.cat(draws)


def squash(
    mu: Tensor, log_std: Tensor | None, deterministic: bool, with_log_prob: bool,
    generators: Sequence[torch.Generator] | None = None,
) -> tuple[Tensor, Tensor | None]:  # fmt: skip
    """tanh(mu) or a tanh-squashed Gaussian sample with its log-density (summed over the last axis); ``log_std``:
    the log-std head's output before its clamp (unused, and may be None, when ``deterministic``)."""
    if deterministic:
        return torch.tanh(mu), None
    assert log_std is not None, "a stochastic action needs the log-std head's output"
    log_std = log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)
    std = log_std.exp()
    u = mu + std * member_noise(mu.shape, generators, mu)
    a = torch.tanh(u)
    if not with_log_prob:
        return a, None
    # log N(u; mu, std) - sum log(1 - tanh(u)^2), the latter in the stable softplus form
    gauss = -0.5 * ((u - mu) / std) ** 2 - log_std - 0.5 * math.log(2 * math.pi)
    jacobian = 2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))
    if torch.compiler.is_compiling():
        return a, _sum_last(gauss - jacobian)
    return a, gauss.sum(-1) - jacobian.sum(-1)


def _sum_last(x: Tensor) -> Tensor:
    """``x.sum(-1)`` in float32 as a product with a column of ones, for compiled code: inductor fuses a sum over a
    short last axis (the users' 2 action components) into its producer as a scalar loop over rows (about 25 ns a
    row), where the product keeps the producer a vectorised pointwise kernel (the users' log-densities in the
    multi-agent targets' draw at P = 8: 4 ms instead of 31)."""
    with torch.autocast(x.device.type, enabled=False):
        return (x.float() @ torch.ones(x.shape[-1], 1, device=x.device)).squeeze(-1)


class EnsembleSquashedGaussianActor(nn.Module):
    """``members`` independent squashed-Gaussian actors held as stacked weights, like ``EnsembleCritic``: member
    i acts on ``obs[i]``. The independent-actors option of a group of agents (one member per agent).

    :param members: number of actors.
    :param obs_dim: observation width.
    :param act_dim: action width.
    :param hidden: units per hidden layer.
    :param layers: hidden layers.
    """

    def __init__(self, members: int, obs_dim: int, act_dim: int, hidden: int, layers: int) -> None:
        super().__init__()
        dims = [obs_dim] + [hidden] * (layers if layers > 1 else 0)  # the trunk of SquashedGaussianActor, stacked
        self.trunk = nn.ModuleList(EnsembleLinear(members, i, o) for i, o in zip(dims[:-1], dims[1:], strict=True))
        trunk_out = dims[-1]
        self.mu = EnsembleLinear(members, trunk_out, act_dim)
        self.log_std = EnsembleLinear(members, trunk_out, act_dim)

    def forward(self, obs: Tensor, deterministic: bool = False, with_log_prob: bool = True,
                generators: Sequence[torch.Generator] | None = None, agents: int = 0) -> tuple[Tensor, Tensor | None]:  # fmt: skip
        """``obs`` [members, batch, obs_dim] -> (actions [members, batch, act_dim], log-probs [members, batch]);
        ``generators``: one per population member, each drawing the noise of its ``members / P`` actors.

        ``agents`` = n > 0: the input's last n features are a one-hot agent index, left out of ``obs``
        ([members, batch * n, obs_dim - n], agent index fastest): the first layer adds the index's weight rows
        instead of multiplying the one-hots, the same function at a fraction of the cost (no concatenated copy of
        the batch, n fewer input columns).

        On the CPU, without a gradient to record, a large batch goes through the layers in blocks of rows
        (``chunk_rows``): the same products row for row, so the same values (bit for bit at the paper's sizes
        here; a BLAS may pick another kernel for a block's shape), but each block's activations stay in the cache
        between one layer and the next instead of streaming through memory (the multi-agent targets' draw runs the
        shared user actor on K x G x batch rows: 1.5x faster in blocks at P = 4 and 8).
        """
        total = obs.shape[1]
        cpu_bf16 = torch.is_autocast_enabled("cpu") and torch.get_autocast_dtype("cpu") == torch.bfloat16
        rows = self.chunk_rows(obs.shape[0], agents, total, 2 if cpu_bf16 else obs.element_size())
        # compiled: both heads in one product, one read of the last hidden layer instead of two, their weights
        # joined once for all blocks (eager keeps two: oneDNN may pick another kernel for the wider product, and
        # eager runs stay bit-exact across versions)
        joined = None
        if not deterministic and torch.compiler.is_compiling():
            joined = (torch.cat([self.mu.weight, self.log_std.weight], -1), torch.cat([self.mu.bias, self.log_std.bias], -1))
        if torch.is_grad_enabled() or rows >= total or obs.device.type != "cpu":  # (the blocks are for a CPU's caches)
            mu, log_std = self._heads(obs, deterministic, agents, joined)
        else:
            blocks = [self._heads(obs[:, s : s + rows], deterministic, agents, joined) for s in range(0, total, rows)]
            mu = torch.cat([m for m, _ in blocks], dim=1)
            log_std = None if deterministic else torch.cat([ls for _, ls in blocks], dim=1)  # type: ignore[misc]
        return squash(mu, log_std, deterministic, with_log_prob, generators)

    def chunk_rows(self, members: int, agents: int, total: int | None = None, itemsize: int = 4) -> int:
        """Rows per block of a gradient-free forward: ``CHUNK_BYTES`` of hidden activations (of ``itemsize`` bytes)
        over the members, a whole number of agents' rows; with ``total`` rows to cover, blocks of equal size (none
        left small)."""
        unit = max(agents, 1)
        rows = max(1, CHUNK_BYTES // (itemsize * members * self.mu.weight.shape[1] * unit)) * unit
        if total is None or rows >= total:
            return rows
        count = -(-total // rows)
        return -(-total // (count * unit)) * unit  # ceil(total / count), rounded up to whole agents

    def _heads(self, obs: Tensor, deterministic: bool, agents: int,
               joined: tuple[Tensor, Tensor] | None) -> tuple[Tensor, Tensor | None]:  # fmt: skip
        """The trunk and the mean and log-std heads (the latter None when ``deterministic``); ``joined``: both
        heads' weights and biases side by side, for one product (compiled)."""
        h = obs
        layers = [*self.trunk]
        first = layers[0] if layers else None
        for i, layer in enumerate(layers):
            if i == 0 and agents:
                h = _indexed_linear(layer, h, agents)
            else:
                h = layer(h)
            h = relu_(h)
        if first is None and agents:  # no hidden layer: the heads read the index
            mu = _indexed_linear(self.mu, h, agents)
            return mu, None if deterministic else _indexed_linear(self.log_std, h, agents)
        if joined is None:
            return self.mu(h), None if deterministic else self.log_std(h)
        width = self.mu.weight.shape[-1]
        both = affine(h, *joined)
        return both[..., :width], both[..., width:]


def _indexed_linear(layer: EnsembleLinear, x: Tensor, agents: int) -> Tensor:
    """``layer`` on ``[x, one_hot(agent)]`` without building it: x [members, batch * n, in - n] (agent fastest)."""
    width = x.shape[-1]
    out = affine(x, layer.weight[:, :width], layer.bias)
    m, rows, o = out.shape
    # in place (the product is not needed for the backward), in the product's precision (bf16 under autocast)
    out.view(m, rows // agents, agents, o).add_(layer.weight[:, width:].unsqueeze(1).to(out.dtype))
    return out


def stack_states(states: Sequence[dict[str, Tensor]]) -> dict[str, Tensor]:
    """The state dict of a stacked module from its P members' (solo modules of the same class): every tensor
    concatenated along its leading (member) axis."""
    return {k: torch.cat([s[k] for s in states]) for k in states[0]}


def member_state(state: dict[str, Tensor], member: int, population: int) -> dict[str, Tensor]:
    """Member ``member``'s solo state dict out of a stacked module's (the inverse of ``stack_states``)."""
    out = {}
    for k, v in state.items():
        rows = v.shape[0] // population
        out[k] = v[member * rows : (member + 1) * rows].clone()
    return out


def legacy_actor_state(state: dict[str, Tensor]) -> dict[str, Tensor]:
    """A ``SquashedGaussianActor`` state dict (``nn.Linear`` layers, marl-mec <= 0.2 exports) as the stacked
    actor's of one member: weights [out, in] -> [1, in, out], biases [out] -> [1, 1, out], ``trunk.{2i}`` ->
    ``trunk.{i}``."""
    out = {}
    for k, v in state.items():
        head, _, name = k.rpartition(".")
        parts = head.split(".")
        if parts[0] == "trunk":
            parts[1] = str(int(parts[1]) // 2)
        out[".".join([*parts, name])] = v.t().unsqueeze(0).contiguous() if name == "weight" else v[None, None, :].clone()
    return out
