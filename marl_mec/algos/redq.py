"""REDQ (Chen et al. 2021; the paper's Algorithm 1): SAC with an ensemble of X critics, a min over a random
subset of Y target critics, G critic updates per environment step, and automatic entropy tuning; and its
multi-agent form: the same learner with decentralised actor groups injected.

The learner owns only its update (``update``); collection, evaluation, checkpoints and logging live in
``marl_mec.training.loop``. The actor (a ``JointActor`` of agent groups, one entropy weight per group) is built
from a plain-data spec; the single-agent learner is one group that sees the state and acts the whole action.
The critic ensemble sees the first ``critic_obs_dim`` observation values (the state) and the flat joint action.
"""

from __future__ import annotations

import contextlib
import copy
import math
from collections.abc import Sequence
from typing import Any

import torch
from torch import Tensor

from marl_mec.algos.actors import JointActor, single_agent_spec
from marl_mec.algos.buffer import Batch, ReplayBuffer
from marl_mec.algos.networks import EnsembleCritic, member_state, stack_states
from marl_mec.algos.precision import compiled, resolve_precision
from marl_mec.config import RedqConfig


def _as_is(fn: Any) -> Any:
    """The eager counterpart of ``compiled``: ``fn`` itself."""
    return fn


def polyak_update(target: list[Tensor], online: list[Tensor], polyak: float) -> None:
    """target <- polyak * target + (1 - polyak) * online, for every tensor at once."""
    torch._foreach_lerp_(target, online, 1.0 - polyak)


class REDQ:
    """The REDQ learner over [-1, 1]-scaled actions, for P population members at once (``seed`` a list of P
    seeds; a solo run is P = 1).

    Every tensor carries a leading member axis: critics [P x X, ...] (each member's target subset drawn from its
    own generator), actors [P, ...], entropy weights [P, groups]; batches come from the buffer as [P, batch, ...].
    Losses are sums of the members' own losses, and Adam and the polyak step are elementwise, so a member's
    gradients and steps are exactly its own: nothing couples members (no shared normalisation, no global
    gradient norm). Member p draws everything random (minibatches, target subsets, actor noise) from its own
    generator, seeded by its own seed, and its networks are initialised as a solo learner of that seed's.

    :param obs_dim: observation width (what the buffer stores and the actor reads).
    :param act_dim: flat joint action width.
    :param cfg: hyperparameters (the learners page of the docs).
    :param device: torch device of networks and batches.
    :param seed: a seed, or one per member: seeds each member's generator and its networks' initialisation.
    :param actor_spec: the actor groups (``marl_mec.algos.actors``); default: one agent acting on everything.
    :param critic_obs_dim: the critic sees ``obs[..., :critic_obs_dim]`` (the state); default: all of it.
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        cfg: RedqConfig,
        device: torch.device | str = "cpu",
        seed: int | Sequence[int] = 0,
        actor_spec: dict[str, Any] | None = None,
        critic_obs_dim: int | None = None,
    ) -> None:
        if cfg.num_target_min > cfg.num_critics:
            raise ValueError(f"num_target_min: {cfg.num_target_min} must be <= num_critics ({cfg.num_critics})")
        self.cfg, self.device = cfg, torch.device(device)
        self.obs_dim, self.act_dim = obs_dim, act_dim
        self.critic_obs_dim = critic_obs_dim or obs_dim
        seeds = [int(seed)] if isinstance(seed, int) else [int(s) for s in seed]
        self.seeds, P = seeds, len(seeds)
        self.population = P
        h, n, X = cfg.hidden_sizes, cfg.num_hidden_layers, cfg.num_critics
        self.actor_spec = actor_spec or single_agent_spec(obs_dim, act_dim, h, n)
        # Each member initialised as a solo learner of its seed would be, then stacked.
        actors, critics = [], []
        for s in seeds:
            torch.manual_seed(s)
            actors.append(JointActor(self.actor_spec).state_dict())
            critics.append(EnsembleCritic(self.critic_obs_dim, act_dim, X, h, n).state_dict())
        self.actor = JointActor(self.actor_spec, population=P).to(self.device)
        self.actor.load_state_dict(stack_states(actors))
        self.critic = EnsembleCritic(self.critic_obs_dim, act_dim, X, h, n, population=P).to(self.device)
        self.critic.load_state_dict(stack_states(critics))
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.generators = [torch.Generator(device=self.device) for _ in seeds]
        for g, s in zip(self.generators, seeds, strict=True):
            g.manual_seed(s)
        groups = self.actor_spec["groups"]
        self.group_names = list(groups)
        # One entropy weight per member and group, each tuned towards -(the group's joint action dimension).
        self.log_alpha = torch.full((P, len(groups)), math.log(cfg.init_alpha), device=self.device, requires_grad=True)
        dims = [g["n_agents"] * g["act_dim"] for g in groups.values()]
        self.target_entropy = -cfg.target_entropy_scale * torch.tensor(dims, dtype=torch.float32, device=self.device)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=cfg.actor_lr)
        # Fused Adam: one kernel over the stacked tensors (about 1.3x the critic step on CPU and GPU alike).
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=cfg.critic_lr, fused=True)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], lr=cfg.alpha_lr)
        # bfloat16 autocast: matmuls in bf16 with fp32 accumulation, weights and Adam state stay fp32.
        self.precision = resolve_precision(cfg.precision, self.device)
        self._autocast = self.precision == "bfloat16"
        self._online: list[Tensor] = list(self.critic.parameters())
        self._target: list[Tensor] = list(self.critic_target.parameters())
        fast = compiled if cfg.compile else _as_is
        self._critic_losses = fast(self.critic_losses)
        self.draw_next_action = fast(self.next_action)  # what an update calls (compiled with compile: true)
        self.updates = 0

    @property
    def alpha(self) -> Tensor:
        """The entropy weights, [P, groups]."""
        return self.log_alpha.detach().exp()

    def critic_obs(self, obs: Tensor) -> Tensor:
        """The critic's view of a batch of observations: the state."""
        return obs if self.critic_obs_dim == self.obs_dim else obs[..., : self.critic_obs_dim]

    # ---------------------------------------------------------------------------------------- update
    def target_subsets(self) -> Tensor:
        """Each member's Y target critics, [P, Y], drawn from its own generator."""
        X, Y = self.cfg.num_critics, self.cfg.num_target_min
        return torch.stack([torch.randperm(X, generator=g, device=self.device)[:Y] for g in self.generators])

    def critic_target_value(
        self, batch: Batch, next_action: tuple[Tensor, Tensor] | None = None, subsets: Tensor | None = None
    ) -> Tensor:
        """y = r + gamma (1 - terminated) (min over a random Y-subset of target critics - sum_g alpha_g log pi_g),
        [P, batch], with the next actions (and their log-probabilities per group) drawn from every group's current
        actor at s', or given as ``next_action`` when drawn already, and each member's subset drawn here or given
        as ``subsets`` [P, Y]."""
        with torch.no_grad():
            next_a, next_logp = (
                next_action if next_action is not None else self.actor(batch.next_obs, generators=self.generators)
            )
            subsets = self.target_subsets() if subsets is None else subsets
            q_next = self.critic_target(self.critic_obs(batch.next_obs), next_a, subsets).min(dim=1).values
            entropy = (self.alpha[:, None, :] * next_logp).sum(-1)
            return batch.rew + self.cfg.discount * (1.0 - batch.terminated) * (q_next - entropy)

    def _precision(self) -> torch.autocast | contextlib.nullcontext[None]:
        if self._autocast:
            return torch.autocast(self.device.type, dtype=torch.bfloat16)
        return contextlib.nullcontext()

    def critic_losses(self, batch: Batch, next_action: tuple[Tensor, Tensor], subsets: Tensor) -> Tensor:
        """Each critic's mean squared error against its member's target, [P, X]: a pure function of its inputs and
        the weights, so that ``compile: true`` can hand it to ``torch.compile`` whole (casts, products, ReLUs, the
        target's min and the loss in one graph, its backward with it)."""
        with self._precision():
            y = self.critic_target_value(batch, next_action, subsets)
            q = self.critic(self.critic_obs(batch.obs), batch.act)  # [P, X, batch]
        return ((q.float() - y.float().unsqueeze(1)) ** 2).mean(dim=2)

    def next_action(self, obs: Tensor) -> tuple[Tensor, Tensor]:
        """Every group's actions at ``obs`` (each member's noise from its own generator) and their log-probabilities
        per group, for the targets: no gradient. Compiled with ``compile: true`` (the noise draws, host generators,
        are graph breaks; the heads, the squash and its log-density are fused around them)."""
        with torch.no_grad(), self._precision():
            return self.actor(obs, generators=self.generators)

    def critic_update(self, batch: Batch, next_action: tuple[Tensor, Tensor] | None = None) -> Tensor:
        """One gradient step of every critic towards its member's target, then the polyak step; each member's mean
        critic loss, [P] (no host synchronisation here)."""
        if next_action is None:
            next_action = self.draw_next_action(batch.next_obs)
        # The random draws stay outside the (possibly compiled) loss: generators are host objects.
        per_critic = self._critic_losses(batch, next_action, self.target_subsets())
        # Summed over members and critics: the gradient each critic would get from its own loss.
        self.critic_opt.zero_grad(set_to_none=True)
        per_critic.sum().backward()
        self.critic_opt.step()
        with torch.no_grad():
            polyak_update(self._target, self._online, self.cfg.polyak)
        self.updates += 1
        return per_critic.detach().mean(dim=1)

    def actor_alpha_update(self, batch: Batch) -> dict[str, Tensor]:
        """Every group's actions resampled together; the actor against the mean of its member's X critics
        (critic gradients blocked), then the entropy weights. Statistics as [P] tensors, read when logged."""
        with self._precision():
            a, logp = self.actor(batch.obs, generators=self.generators)
            self.critic.requires_grad_(False)
            q = self.critic(self.critic_obs(batch.obs), a).mean(dim=1)  # [P, batch]
            self.critic.requires_grad_(True)
        q, logp = q.float(), logp.float()  # logp: [P, batch, groups]
        weighted = self.alpha[:, None, :] * logp
        actor_loss = (weighted.sum(-1) - q).mean(dim=1)  # [P]
        self.actor_opt.zero_grad(set_to_none=True)
        actor_loss.sum().backward()
        self.actor_opt.step()
        lp = logp.detach()
        alpha_losses = -(self.log_alpha[:, None, :] * (lp + self.target_entropy)).mean(1)  # [P, groups]
        self.alpha_opt.zero_grad(set_to_none=True)
        alpha_losses.sum().backward()
        self.alpha_opt.step()
        stats = {"losses/actor": actor_loss.detach(), "losses/q_mean": q.detach().mean(dim=1)}
        one = len(self.group_names) == 1
        for i, g in enumerate(self.group_names):
            tag = "" if one else f"_{g}"
            if not one:  # the part of the loss group g's actor minimises: its gradient is the group's
                stats[f"losses/actor{tag}"] = (weighted[..., i].detach() - q.detach()).mean(dim=1)
            stats[f"losses/alpha{tag}"] = alpha_losses[:, i].detach()
            stats[f"charts/alpha{tag}"] = self.alpha[:, i]
            stats[f"losses/log_prob{tag}"] = lp[..., i].mean(dim=1)
        return stats

    def sample_draws(self, buffer: ReplayBuffer) -> Batch:
        """The G minibatches of one step, drawn at once: [P, G x batch, ...] (member p's from its own generator)."""
        return buffer.sample(self.cfg.utd_ratio * self.cfg.batch_size, self.generators)

    def critic_updates(self, draws: Batch, next_action: tuple[Tensor, Tensor]) -> tuple[Tensor, Batch]:
        """The G critic updates of one step on ``draws`` (``sample_draws``) with their next actions drawn already;
        each member's mean critic loss over the G, [P], and the last minibatch (the actor's)."""
        g, n = self.cfg.utd_ratio, self.cfg.batch_size
        next_a, next_logp = next_action
        total = None
        for i in range(g):
            rows = slice(i * n, (i + 1) * n)
            batch = Batch(*(field[:, rows] for field in draws))
            loss = self.critic_update(batch, (next_a[:, rows], next_logp[:, rows]))
            total = loss if total is None else total + loss
        assert total is not None
        return total / g, batch

    def update(self, buffer: ReplayBuffer) -> dict[str, Tensor]:
        """One environment step's worth of learning for every member: G critic updates, one actor and one alpha
        update.

        Returns named statistics (``losses/...``, ``charts/...``) as [P] tensors, one value per member; the loop
        logs them as they come and reads them only when it logs.
        """
        # The actor and alpha stay fixed through the G critic updates, so the G minibatches and their next
        # actions are drawn at once: one index and one actor pass over G x batch rows instead of G of each.
        draws = self.sample_draws(buffer)
        critic_loss, batch = self.critic_updates(draws, self.draw_next_action(draws.next_obs))
        return {"losses/critic": critic_loss} | self.actor_alpha_update(batch)

    # ---------------------------------------------------------------------------------------- acting
    @torch.no_grad()
    def act(self, obs: Tensor, deterministic: bool = False) -> Tensor:
        """Actions in [-1, 1] for a batch of observations per member, [P, batch, obs_dim] -> [P, batch, act_dim]."""
        return self.actor(obs, deterministic=deterministic, with_log_prob=False, generators=self.generators)[0]

    def export(self, member: int = 0) -> dict[str, Any]:
        """Member ``member``'s acting policy as weights-only data: the actor spec and its weights, a solo actor's
        (``actor_from_export`` reads it)."""
        state = member_state(self.actor.state_dict(), member, self.population)
        return {"spec": self.actor_spec, "actor": state, "obs_dim": self.obs_dim, "act_dim": self.act_dim}

    # ------------------------------------------------------------------------------------ checkpoint
    def state_dict(self) -> dict[str, Any]:
        return {
            "seeds": list(self.seeds),
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "log_alpha": self.log_alpha.detach().clone(),
            "actor_opt": self.actor_opt.state_dict(),
            "critic_opt": self.critic_opt.state_dict(),
            "alpha_opt": self.alpha_opt.state_dict(),
            "generators": [g.get_state() for g in self.generators],
            "updates": self.updates,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if list(state["seeds"]) != self.seeds:
            raise ValueError(f"learner: the checkpoint's members have seeds {list(state['seeds'])}, these {self.seeds}")
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.critic_target.load_state_dict(state["critic_target"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])
        self.alpha_opt.load_state_dict(state["alpha_opt"])
        for g, s in zip(self.generators, state["generators"], strict=True):
            g.set_state(s)
        self.updates = state["updates"]
