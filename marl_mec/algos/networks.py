"""Networks held as stacked weights: a critic ensemble (P members of X critics each), stacked tanh-squashed
Gaussian actors, and the helpers that stack P solo modules into one and take member p back out.

Every parameter of a stacked module has a leading axis of P x (members per population member), so stacking is
a concatenation and a member's slice is a view; Adam and the polyak step are elementwise, so members stay
independent through them. How the products, ReLUs and blocks of rows run on a CPU is ``marl_mec.algos.kernels``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor, nn
from torch.nn import functional as F

from marl_mec.algos.kernels import affine, block_rows, relu_, sum_last

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0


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

    offsets: Tensor  # a buffer: the first critic row of each member

    def __init__(self, obs_dim: int, act_dim: int, members: int, hidden: int, layers: int, population: int = 1) -> None:
        super().__init__()
        self.members, self.population = members, population
        dims = [obs_dim + act_dim] + [hidden] * layers + [1]
        self.layers = nn.ModuleList(
            EnsembleLinear(population * members, i, o) for i, o in zip(dims[:-1], dims[1:], strict=True)
        )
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

    def forward(
        self, obs: Tensor, deterministic: bool = False, with_log_prob: bool = True
    ) -> tuple[Tensor, Tensor | None]:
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
    mu: Tensor,
    log_std: Tensor | None,
    deterministic: bool,
    with_log_prob: bool,
    generators: Sequence[torch.Generator] | None = None,
) -> tuple[Tensor, Tensor | None]:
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
        return a, sum_last(gauss - jacobian)
    return a, gauss.sum(-1) - jacobian.sum(-1)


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

    def forward(
        self,
        obs: Tensor,
        deterministic: bool = False,
        with_log_prob: bool = True,
        generators: Sequence[torch.Generator] | None = None,
        agents: int = 0,
    ) -> tuple[Tensor, Tensor | None]:
        """``obs`` [members, batch, obs_dim] -> (actions [members, batch, act_dim], log-probs [members, batch]);
        ``generators``: one per population member, each drawing the noise of its ``members / P`` actors.

        ``agents`` = n > 0: the input's last n features are a one-hot agent index, left out of ``obs``
        ([members, batch * n, obs_dim - n], agent index fastest): the first layer adds the index's weight rows
        instead of multiplying the one-hots, the same function at a fraction of the cost (no concatenated copy of
        the batch, n fewer input columns).

        On the CPU, without a gradient to record, a large batch goes through the layers in blocks of rows
        (``chunk_rows``): the same products row for row, so the same values (a BLAS may pick another kernel for a
        block's shape), with each block's activations kept in the cache from one layer to the next.
        """
        total = obs.shape[1]
        cpu_bf16 = torch.is_autocast_enabled("cpu") and torch.get_autocast_dtype("cpu") == torch.bfloat16
        rows = self.chunk_rows(obs.shape[0], agents, total, 2 if cpu_bf16 else obs.element_size())
        # compiled: both heads in one product, one read of the last hidden layer instead of two, their weights
        # joined once for all blocks (eager keeps two: oneDNN may pick another kernel for the wider product, and
        # eager runs stay bit-exact across versions)
        joined = None
        if not deterministic and torch.compiler.is_compiling():
            joined = (
                torch.cat([self.mu.weight, self.log_std.weight], -1),
                torch.cat([self.mu.bias, self.log_std.bias], -1),
            )
        if torch.is_grad_enabled() or rows >= total or obs.device.type != "cpu":  # (the blocks are for a CPU's caches)
            mu, log_std = self._heads(obs, deterministic, agents, joined)
        else:
            blocks = [self._heads(obs[:, s : s + rows], deterministic, agents, joined) for s in range(0, total, rows)]
            mu = torch.cat([m for m, _ in blocks], dim=1)
            log_std = None if deterministic else torch.cat([ls for _, ls in blocks], dim=1)  # type: ignore[misc]
        return squash(mu, log_std, deterministic, with_log_prob, generators)

    def chunk_rows(self, members: int, agents: int, total: int | None = None, itemsize: int = 4) -> int:
        """Rows per block of a gradient-free forward of these actors (``kernels.block_rows`` at their width)."""
        return block_rows(members, self.mu.weight.shape[1], agents, total, itemsize)

    def _heads(
        self, obs: Tensor, deterministic: bool, agents: int, joined: tuple[Tensor, Tensor] | None
    ) -> tuple[Tensor, Tensor | None]:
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
        out[".".join([*parts, name])] = (
            v.t().unsqueeze(0).contiguous() if name == "weight" else v[None, None, :].clone()
        )
    return out
