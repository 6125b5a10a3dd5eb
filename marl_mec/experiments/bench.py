"""Benchmarks that print their figures: medians of interleaved repeats, measured in one process."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from marl_mec.envs import MecEnv, MecParallelEnv, MecVectorEnv


def _median_rate(fn: Callable[[], float], repeats: int) -> float:
    return float(statistics.median(fn() for _ in range(repeats)))


def bench_env(num_users: int = 15, batch: int = 1024, repeats: int = 5, steps: int = 5000,
              num_uavs: int = 1) -> dict[str, float | int]:  # fmt: skip
    """Steps/s of the single-agent, parallel and vector envs under uniform random actions (actions drawn
    beforehand, so that only the environment is timed); the three are interleaved within each repeat."""
    rng = np.random.default_rng(0)
    single = MecEnv(num_users=num_users, num_uavs=num_uavs)
    par = MecParallelEnv(num_users=num_users, num_uavs=num_uavs)
    vec = MecVectorEnv(batch, num_users=num_users, num_uavs=num_uavs)
    flat = rng.random((steps, single.action_space.shape[0]))
    agents = par.possible_agents
    par_actions = [{a: rng.random(par.action_space(a).shape) for a in agents} for _ in range(min(steps, 500))]
    vec_steps = max(20, steps // 50)
    vec_actions = rng.random((4, batch, single.action_space.shape[0]))

    def run_single() -> float:
        single.reset(seed=1)
        t0 = time.perf_counter()
        for i in range(steps):
            *_, truncated, _ = single.step(flat[i])
            if truncated:
                single.reset()
        return steps / (time.perf_counter() - t0)

    def run_parallel() -> float:
        par.reset(seed=1)
        n = len(par_actions)
        t0 = time.perf_counter()
        for i in range(steps):
            par.step(par_actions[i % n])
            if not par.agents:
                par.reset()
        return steps / (time.perf_counter() - t0)

    def run_vector() -> float:
        vec.reset(seed=1)
        t0 = time.perf_counter()
        for i in range(vec_steps):
            vec.step(vec_actions[i & 3])
        return vec_steps * batch / (time.perf_counter() - t0)

    rates: dict[str, list[float]] = {"single": [], "parallel": [], "vector": []}
    for _ in range(repeats):
        rates["single"].append(run_single())
        rates["parallel"].append(run_parallel())
        rates["vector"].append(run_vector())
    return {
        "single_steps_per_s": float(statistics.median(rates["single"])),
        "parallel_steps_per_s": float(statistics.median(rates["parallel"])),
        "vector_env_steps_per_s": float(statistics.median(rates["vector"])),
        "num_users": num_users,
        "num_uavs": num_uavs,
        "batch": batch,
        "repeats": repeats,
    }


# ------------------------------------------------------------------------------------------------ REDQ
class _ReferenceEnsemble:
    """The public REDQ implementation's structure: X separate ``nn.Module`` critics, X Adam optimisers, and
    per-module polyak loops; the same target (min over a random Y-subset) and the same losses."""

    def __init__(self, obs_dim: int, act_dim: int, cfg: Any, actor: Any, device: Any) -> None:
        import torch

        from marl_mec.algos.networks import mlp

        self.cfg, self.actor, self.device = cfg, actor, device
        self.qs = [mlp(obs_dim + act_dim, 1, cfg.hidden_sizes, cfg.num_hidden_layers).to(device) for _ in range(cfg.num_critics)]
        self.targets = [mlp(obs_dim + act_dim, 1, cfg.hidden_sizes, cfg.num_hidden_layers).to(device) for _ in range(cfg.num_critics)]
        for q, t in zip(self.qs, self.targets, strict=True):
            t.load_state_dict(q.state_dict())
        self.opts = [torch.optim.Adam(q.parameters(), lr=cfg.critic_lr) for q in self.qs]
        self.alpha = 0.2

    def critic_update(self, batch: Any) -> float:
        import numpy as np
        import torch

        cfg = self.cfg
        with torch.no_grad():
            a2, logp2 = self.actor(batch.next_obs)
            x2 = torch.cat([batch.next_obs, a2], 1)
            idx = np.random.choice(cfg.num_critics, cfg.num_target_min, replace=False)
            q2 = torch.cat([self.targets[i](x2) for i in idx], 1).min(dim=1).values
            y = batch.rew + cfg.discount * (1 - batch.terminated) * (q2 - self.alpha * logp2.sum(-1))
        x = torch.cat([batch.obs, batch.act], 1)
        preds = torch.cat([q(x) for q in self.qs], 1)
        loss = ((preds - y.unsqueeze(1)) ** 2).mean() * cfg.num_critics
        for opt in self.opts:
            opt.zero_grad()
        loss.backward()
        for opt in self.opts:
            opt.step()
        with torch.no_grad():
            for q, t in zip(self.qs, self.targets, strict=True):
                for p, tp in zip(q.parameters(), t.parameters(), strict=True):
                    tp.data.mul_(cfg.polyak)
                    tp.data.add_((1 - cfg.polyak) * p.data)
        return float(loss.detach())


def _compile(learner: Any, mode: str | None) -> None:
    """``torch.compile`` the critic ensemble's and its target's forward passes in place (AOTAutograd compiles
    the backward with them): the update's cost. The actor is left eager: it is called under four grad/autocast
    states, and each is a recompilation."""
    import torch

    for module in (learner.critic, learner.critic_target):
        module.forward = torch.compile(module.forward, mode=mode, dynamic=False)


def bench_redq(
    repeats: int = 5, updates: int = 100, threads: Sequence[int] = (1, 2), device: str = "cpu", num_users: int = 15,
    compile_mode: str | None = "default",
) -> dict[str, Any]:
    """Critic-ensemble updates/s at the paper's sizes, repeats interleaved, in one process:
    - ``ours``: stacked weights, one fused Adam, foreach polyak, G minibatches and next actions drawn at once, in
      float32; ``ours_bf16``: the same under bfloat16 autocast; ``ours_compiled`` / ``ours_bf16_compiled``: with
      ``torch.compile`` (``compile_mode``; None skips them) of the critics' forward passes, warm-up timed apart;
    - ``reference``: X per-member modules and optimisers, float32;
    and full REDQ steps/s (G critic updates + actor + alpha) in both precisions, and multi-agent REDQ's at the same
    X, G and batch. ``speedup*`` compare with the reference; ``ma_redq_cost_ratio`` is MA-REDQ's cost over REDQ's
    (float32 both)."""
    import torch

    from marl_mec.algos.buffer import ReplayBuffer
    from marl_mec.algos.precision import native_bf16
    from marl_mec.algos.redq import REDQ
    from marl_mec.algos.registry import ma_actor_spec
    from marl_mec.config import MaRedqConfig, RedqConfig, ScenarioConfig
    from marl_mec.envs import MecCore

    cfg = RedqConfig(precision="float32")
    bf16 = replace(cfg, precision="bfloat16")
    core = MecCore(ScenarioConfig(num_users=num_users))
    obs_dim, act_dim = core.state_dim, core.action_dim
    dev = torch.device(device)
    rng = np.random.default_rng(0)
    buffer = ReplayBuffer(obs_dim, act_dim, 20000, dev)
    for _ in range(5000):
        buffer.add(rng.random(obs_dim), rng.uniform(-1, 1, act_dim), -rng.random(), rng.random(obs_dim), False)
    learners = {"ours": REDQ(obs_dim, act_dim, cfg, dev, seed=0), "ours_bf16": REDQ(obs_dim, act_dim, bf16, dev, seed=0)}
    warmup_s: dict[str, float] = {}
    if compile_mode is not None:
        for name, c in (("ours_compiled", cfg), ("ours_bf16_compiled", bf16)):
            learner = REDQ(obs_dim, act_dim, c, dev, seed=0)
            _compile(learner, None if compile_mode == "default" else compile_mode)
            t0 = time.perf_counter()
            for _ in range(2):  # traces and generates code for every state the critic is called in
                learner.update(buffer)
            warmup_s[name] = time.perf_counter() - t0
            learners[name] = learner
    # Multi-agent REDQ at the same X, G and batch: the critic sees the state (+ n/N) and the same joint action.
    layout = core.agent_layout()
    ma_cfg = MaRedqConfig(precision="float32")
    ma_obs = layout["groups"]["user"]["obs_offset"] + num_users * layout["groups"]["user"]["obs_dim"]
    ma = REDQ(ma_obs, act_dim, ma_cfg, dev, seed=0, critic_obs_dim=layout["state_dim"],
              actor_spec=ma_actor_spec(layout, ma_cfg.hidden_sizes, ma_cfg.num_hidden_layers, ma_cfg.share_user_actor))
    ma_buffer = ReplayBuffer(ma_obs, act_dim, 20000, dev)
    ma_buffer.add_batch(rng.random((5000, ma_obs)), rng.uniform(-1, 1, (5000, act_dim)), -rng.random(5000),
                        rng.random((5000, ma_obs)), np.zeros(5000, bool))  # fmt: skip
    ref = _ReferenceEnsemble(obs_dim, act_dim, cfg, learners["ours"].actor, dev)
    sync = torch.cuda.synchronize if dev.type == "cuda" else (lambda: None)

    def timed(fn: Callable[[], object], n: int) -> float:
        for _ in range(max(2, n // 10)):
            fn()
        sync()
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        sync()
        return n / (time.perf_counter() - t0)

    def critic_step(learner: Any) -> Callable[[], object]:
        return lambda: learner.critic_update(buffer.sample(cfg.batch_size, learner.generator))

    steps = max(1, updates // cfg.utd_ratio)
    results: dict[str, dict[str, list[float]]] = {}
    for th in threads:
        torch.set_num_threads(th)
        r = results.setdefault(str(th), {})
        for _ in range(repeats):
            for name, learner in learners.items():
                r.setdefault(name, []).append(timed(critic_step(learner), updates))
            r.setdefault("reference", []).append(timed(lambda: ref.critic_update(buffer.sample(cfg.batch_size, learners["ours"].generator)), updates))
            r.setdefault("redq_steps", []).append(timed(lambda: learners["ours"].update(buffer), steps))
            r.setdefault("redq_steps_bf16", []).append(timed(lambda: learners["ours_bf16"].update(buffer), steps))
            r.setdefault("ma_steps", []).append(timed(lambda: ma.update(ma_buffer), steps))
    med = {th: {k: float(statistics.median(v)) for k, v in r.items()} for th, r in results.items()}
    variants = [name for name in learners]
    return {
        "device": str(dev),
        "native_bf16": native_bf16(dev),
        "sizes": {"obs": obs_dim, "act": act_dim, "hidden": [cfg.hidden_sizes] * cfg.num_hidden_layers,
                  "critics": cfg.num_critics, "target_min": cfg.num_target_min, "batch": cfg.batch_size,
                  "utd": cfg.utd_ratio},  # fmt: skip
        "repeats": repeats,
        "compile": {"mode": compile_mode, "warmup_s": warmup_s},
        "updates_per_s": {th: {k: m[k] for k in (*variants, "reference")} for th, m in med.items()},
        "redq_env_steps_per_s": {th: {"float32": m["redq_steps"], "bfloat16": m["redq_steps_bf16"]} for th, m in med.items()},
        "ma_redq_env_steps_per_s": {th: m["ma_steps"] for th, m in med.items()},
        "ma_redq_cost_ratio": {th: m["redq_steps"] / m["ma_steps"] for th, m in med.items()},
        "speedup": {th: {k: m[k] / m["reference"] for k in variants} for th, m in med.items()},
    }
