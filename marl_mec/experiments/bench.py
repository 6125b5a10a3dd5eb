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


def bench_redq(
    repeats: int = 5, updates: int = 100, threads: Sequence[int] = (1, 2), device: str = "cpu", num_users: int = 15
) -> dict[str, Any]:
    """Critic-ensemble updates/s (ours: stacked weights, one fused Adam, foreach polyak, in float32 and with
    bfloat16 autocast; reference: X modules, float32) and full REDQ steps/s (G critic updates + actor + alpha,
    float32), and multi-agent REDQ's full steps at the same X, G and batch, at the paper's sizes, repeats
    interleaved. ``speedup`` compares float32 with float32; ``ma_redq_cost_ratio`` is MA-REDQ's cost over REDQ's."""
    import torch

    from marl_mec.algos.buffer import ReplayBuffer
    from marl_mec.algos.redq import REDQ
    from marl_mec.algos.registry import ma_actor_spec
    from marl_mec.config import MaRedqConfig, RedqConfig, ScenarioConfig
    from marl_mec.envs import MecCore

    cfg = RedqConfig()
    core = MecCore(ScenarioConfig(num_users=num_users))
    obs_dim, act_dim = core.state_dim, core.action_dim
    dev = torch.device(device)
    rng = np.random.default_rng(0)
    buffer = ReplayBuffer(obs_dim, act_dim, 20000, dev)
    for _ in range(5000):
        buffer.add(rng.random(obs_dim), rng.uniform(-1, 1, act_dim), -rng.random(), rng.random(obs_dim), False)
    ours = REDQ(obs_dim, act_dim, cfg, dev, seed=0)
    # Multi-agent REDQ at the same X, G and batch: the critic sees the state (+ n/N) and the same joint action.
    layout = core.agent_layout()
    ma_cfg = MaRedqConfig()
    ma_obs = layout["groups"]["user"]["obs_offset"] + num_users * layout["groups"]["user"]["obs_dim"]
    ma = REDQ(ma_obs, act_dim, ma_cfg, dev, seed=0, critic_obs_dim=layout["state_dim"],
              actor_spec=ma_actor_spec(layout, ma_cfg.hidden_sizes, ma_cfg.num_hidden_layers, ma_cfg.share_user_actor))
    ma_buffer = ReplayBuffer(ma_obs, act_dim, 20000, dev)
    ma_buffer.add_batch(rng.random((5000, ma_obs)), rng.uniform(-1, 1, (5000, act_dim)), -rng.random(5000),
                        rng.random((5000, ma_obs)), np.zeros(5000, bool))  # fmt: skip
    ours_bf16 = REDQ(obs_dim, act_dim, replace(cfg, precision="bfloat16"), dev, seed=0)
    ref = _ReferenceEnsemble(obs_dim, act_dim, cfg, ours.actor, dev)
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

    def ours_update() -> None:
        ours.critic_update(buffer.sample(cfg.batch_size, ours.generator))

    def bf16_update() -> None:
        ours_bf16.critic_update(buffer.sample(cfg.batch_size, ours_bf16.generator))

    def ref_update() -> None:
        ref.critic_update(buffer.sample(cfg.batch_size, ours.generator))

    steps = max(1, updates // cfg.utd_ratio)
    results: dict[str, dict[str, list[float]]] = {}
    for th in threads:
        torch.set_num_threads(th)
        r = results.setdefault(str(th), {"ours": [], "ours_bf16": [], "reference": [], "redq_steps": [], "ma_steps": []})
        for _ in range(repeats):
            r["ours"].append(timed(ours_update, updates))
            r["ours_bf16"].append(timed(bf16_update, updates))
            r["reference"].append(timed(ref_update, updates))
            r["redq_steps"].append(timed(lambda: ours.update(buffer), steps))
            r["ma_steps"].append(timed(lambda: ma.update(ma_buffer), steps))
    med = {th: {k: float(statistics.median(v)) for k, v in r.items()} for th, r in results.items()}
    return {
        "device": str(dev),
        "sizes": {"obs": obs_dim, "act": act_dim, "hidden": [cfg.hidden_sizes] * cfg.num_hidden_layers,
                  "critics": cfg.num_critics, "target_min": cfg.num_target_min, "batch": cfg.batch_size,
                  "utd": cfg.utd_ratio},  # fmt: skip
        "repeats": repeats,
        "updates_per_s": {th: {"ours": m["ours"], "ours_bf16": m["ours_bf16"], "reference": m["reference"]}
                          for th, m in med.items()},  # fmt: skip
        "redq_env_steps_per_s": {th: m["redq_steps"] for th, m in med.items()},
        "ma_redq_env_steps_per_s": {th: m["ma_steps"] for th, m in med.items()},
        "ma_redq_cost_ratio": {th: m["redq_steps"] / m["ma_steps"] for th, m in med.items()},
        "speedup": {th: m["ours"] / m["reference"] for th, m in med.items()},
        "speedup_bf16": {th: m["ours_bf16"] / m["reference"] for th, m in med.items()},
    }
