"""REDQ (Chen et al. 2021; the paper's Algorithm 1): SAC with an ensemble of X critics, a min over a random
subset of Y target critics, G critic updates per environment step, and automatic entropy tuning.

The learner owns only its update (``train``); collection, evaluation, checkpoints and logging live in
``marl_mec.experiments``. Acting is ``SquashedGaussianActor`` wrapped by ``marl_mec.algos.policy.ActorPolicy``.
"""

from __future__ import annotations

import contextlib
from typing import Any, NamedTuple

import torch
from torch import Tensor, nn

from marl_mec.algos.buffer import Batch, ReplayBuffer
from marl_mec.algos.networks import EnsembleCritic, SquashedGaussianActor
from marl_mec.config import RedqConfig


class TrainStats(NamedTuple):
    """What one call of ``REDQ.train`` did: mean critic loss over its G updates, then the actor and alpha."""

    critic_loss: float
    actor_loss: float
    alpha_loss: float
    alpha: float
    q_mean: float
    log_prob: float


def polyak_update(target: list[Tensor], online: list[Tensor], polyak: float) -> None:
    """target <- polyak * target + (1 - polyak) * online, for every tensor at once."""
    torch._foreach_lerp_(target, online, 1.0 - polyak)


class REDQ:
    """The REDQ learner over [-1, 1]-scaled actions.

    :param obs_dim: observation width.
    :param act_dim: action width.
    :param cfg: hyperparameters (SPEC.md §6).
    :param device: torch device of networks and batches.
    :param seed: seeds the learner's own generator (target subsets, minibatches) and the networks' init.
    """

    def __init__(self, obs_dim: int, act_dim: int, cfg: RedqConfig, device: torch.device | str = "cpu", seed: int = 0) -> None:
        if cfg.num_target_min > cfg.num_critics:
            raise ValueError(f"num_target_min: {cfg.num_target_min} must be <= num_critics ({cfg.num_critics})")
        self.cfg, self.device = cfg, torch.device(device)
        self.obs_dim, self.act_dim = obs_dim, act_dim
        torch.manual_seed(seed)
        self.generator = torch.Generator(device=self.device)
        self.generator.manual_seed(seed)
        h, n = cfg.hidden_sizes, cfg.num_hidden_layers
        self.actor = SquashedGaussianActor(obs_dim, act_dim, h, n).to(self.device)
        self.critic = EnsembleCritic(obs_dim, act_dim, cfg.num_critics, h, n).to(self.device)
        self.critic_target = EnsembleCritic(obs_dim, act_dim, cfg.num_critics, h, n).to(self.device)
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic_target.requires_grad_(False)
        self.log_alpha = torch.tensor(float(torch.log(torch.tensor(cfg.init_alpha))), device=self.device, requires_grad=True)
        self.target_entropy = -cfg.target_entropy_scale * act_dim
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=cfg.actor_lr)
        # Fused Adam: one kernel over the stacked tensors (about 1.3x the critic step on CPU and GPU alike).
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=cfg.critic_lr, fused=True)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], lr=cfg.alpha_lr)
        # bfloat16 autocast: matmuls in bf16 with fp32 accumulation, weights and Adam state stay fp32.
        self._autocast = cfg.precision == "bfloat16"
        self._online = list(self.critic.parameters())
        self._target = list(self.critic_target.parameters())
        self.updates = 0

    @property
    def alpha(self) -> Tensor:
        return self.log_alpha.detach().exp()

    # ---------------------------------------------------------------------------------------- update
    def critic_target_value(self, batch: Batch) -> Tensor:
        """y = r + gamma (1 - terminated) (min over a random Y-subset of target critics - alpha log pi)."""
        with torch.no_grad():
            next_a, next_logp = self.actor(batch.next_obs)
            idx = torch.randperm(self.cfg.num_critics, generator=self.generator, device=self.device)[: self.cfg.num_target_min]
            q_next = self.critic_target(batch.next_obs, next_a, idx).min(dim=0).values
            return batch.rew + self.cfg.discount * (1.0 - batch.terminated) * (q_next - self.alpha * next_logp)

    def _precision(self) -> torch.autocast | contextlib.nullcontext[None]:
        if self._autocast:
            return torch.autocast(self.device.type, dtype=torch.bfloat16)
        return contextlib.nullcontext()

    def critic_update(self, batch: Batch) -> float:
        """One gradient step of every critic towards the shared target, then the polyak step."""
        with self._precision():
            y = self.critic_target_value(batch)
            q = self.critic(batch.obs, batch.act)  # [X, batch]
        # Sum over members of each member's MSE: the gradient each critic would get from its own loss.
        loss = ((q.float() - y.float().unsqueeze(0)) ** 2).mean(dim=1).sum()
        self.critic_opt.zero_grad(set_to_none=True)
        loss.backward()
        self.critic_opt.step()
        with torch.no_grad():
            polyak_update(self._target, self._online, self.cfg.polyak)
        self.updates += 1
        return float(loss.detach()) / self.cfg.num_critics

    def actor_alpha_update(self, batch: Batch) -> tuple[float, float, float, float]:
        """The actor against the mean of all X critics (critic gradients blocked), then the entropy weight."""
        with self._precision():
            a, logp = self.actor(batch.obs)
            self.critic.requires_grad_(False)
            q = self.critic(batch.obs, a).mean(dim=0)
            self.critic.requires_grad_(True)
        q, logp = q.float(), logp.float()
        actor_loss = (self.alpha * logp - q).mean()
        self.actor_opt.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_opt.step()
        alpha_loss = -(self.log_alpha * (logp.detach() + self.target_entropy)).mean()
        self.alpha_opt.zero_grad(set_to_none=True)
        alpha_loss.backward()
        self.alpha_opt.step()
        return float(actor_loss.detach()), float(alpha_loss.detach()), float(q.detach().mean()), float(logp.detach().mean())

    def train(self, buffer: ReplayBuffer) -> TrainStats:
        """One environment step's worth of learning: G critic updates, one actor and one alpha update."""
        losses = []
        batch = None
        for _ in range(self.cfg.utd_ratio):
            batch = buffer.sample(self.cfg.batch_size, self.generator)
            losses.append(self.critic_update(batch))
        assert batch is not None
        actor_loss, alpha_loss, q_mean, logp = self.actor_alpha_update(batch)
        return TrainStats(sum(losses) / len(losses), actor_loss, alpha_loss, float(self.alpha), q_mean, logp)

    # ---------------------------------------------------------------------------------------- acting
    @torch.no_grad()
    def act(self, obs: Tensor, deterministic: bool = False) -> Tensor:
        """Actions in [-1, 1] for a batch of observations."""
        return self.actor(obs, deterministic=deterministic, with_log_prob=False)[0]

    # ------------------------------------------------------------------------------------ checkpoint
    def state_dict(self) -> dict[str, Any]:
        return {
            "actor": self.actor.state_dict(), "critic": self.critic.state_dict(),
            "critic_target": self.critic_target.state_dict(), "log_alpha": self.log_alpha.detach().clone(),
            "actor_opt": self.actor_opt.state_dict(), "critic_opt": self.critic_opt.state_dict(),
            "alpha_opt": self.alpha_opt.state_dict(), "generator": self.generator.get_state(), "updates": self.updates,
        }  # fmt: skip

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.critic_target.load_state_dict(state["critic_target"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])
        self.alpha_opt.load_state_dict(state["alpha_opt"])
        self.generator.set_state(state["generator"])
        self.updates = state["updates"]


def actor_from_state(obs_dim: int, act_dim: int, cfg: RedqConfig, state: dict[str, Any]) -> nn.Module:
    """A CPU actor rebuilt from saved weights (``state["actor"]``), in eval mode."""
    actor = SquashedGaussianActor(obs_dim, act_dim, cfg.hidden_sizes, cfg.num_hidden_layers)
    actor.load_state_dict(state["actor"])
    return actor.eval()
