"""Networks: a critic ensemble with stacked weights, and a tanh-squashed Gaussian actor."""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn
from torch.nn import functional as F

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
            return torch.baddbmm(b, x.unsqueeze(0).expand(w.shape[0], -1, -1), w)
        return torch.baddbmm(b, x, w)


class EnsembleCritic(nn.Module):
    """X Q-networks Q_i(s, a) evaluated together by batched matrix products.

    :param obs_dim: observation width.
    :param act_dim: action width.
    :param members: X.
    :param hidden: units per hidden layer.
    :param layers: hidden layers.
    """

    def __init__(self, obs_dim: int, act_dim: int, members: int, hidden: int, layers: int) -> None:
        super().__init__()
        self.members = members
        dims = [obs_dim + act_dim] + [hidden] * layers + [1]
        self.layers = nn.ModuleList(EnsembleLinear(members, i, o) for i, o in zip(dims[:-1], dims[1:], strict=True))

    def forward(self, obs: Tensor, act: Tensor, idx: Tensor | None = None) -> Tensor:
        """Q values [X (or len(idx)), batch] of the members (all, or those in ``idx``)."""
        h = torch.cat([obs, act], dim=-1)
        last = len(self.layers) - 1
        for i, layer in enumerate(self.layers):
            h = layer(h, idx)
            if i < last:
                h = F.relu_(h)  # in place: the layer's product is not needed for its backward, the ReLU's output is
        return h.squeeze(-1)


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
        return squash(self.mu(h), self.log_std, h, deterministic, with_log_prob)


def squash(
    mu: Tensor, log_std_head: nn.Module, h: Tensor, deterministic: bool, with_log_prob: bool
) -> tuple[Tensor, Tensor | None]:
    """tanh(mu) or a tanh-squashed Gaussian sample with its log-density (summed over the last axis)."""
    if deterministic:
        return torch.tanh(mu), None
    log_std = log_std_head(h).clamp(LOG_STD_MIN, LOG_STD_MAX)
    std = log_std.exp()
    u = mu + std * torch.randn_like(mu)
    a = torch.tanh(u)
    if not with_log_prob:
        return a, None
    # log N(u; mu, std) - sum log(1 - tanh(u)^2), the latter in the stable softplus form
    log_prob = (-0.5 * ((u - mu) / std) ** 2 - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)
    log_prob = log_prob - (2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))).sum(-1)
    return a, log_prob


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

    def forward(self, obs: Tensor, deterministic: bool = False, with_log_prob: bool = True) -> tuple[Tensor, Tensor | None]:
        """``obs`` [members, batch, obs_dim] -> (actions [members, batch, act_dim], log-probs [members, batch])."""
        h = obs
        for layer in self.trunk:
            h = F.relu(layer(h))
        return squash(self.mu(h), self.log_std, h, deterministic, with_log_prob)
