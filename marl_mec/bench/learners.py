"""The learners the benchmarks time: REDQ and MA-REDQ populations at the paper's sizes, with a buffer of random
transitions, in a named mode (precision, optionally compiled)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

EAGER_MODES = ("float32", "bfloat16")  # the precisions a run can ask for by name
MODES = EAGER_MODES + tuple(f"{p}+compile" for p in EAGER_MODES)  # each also with the critic loss compiled


def split_mode(name: str) -> tuple[str, bool]:
    """A benchmark mode's precision and whether the critic loss is compiled: ``bfloat16`` or ``bfloat16+compile``."""
    precision, _, compiled = name.partition("+")
    return precision, compiled == "compile"


def paper_learner(kind: str, population: int, mode: str, num_users: int, device: str) -> tuple[Any, Any]:
    """A REDQ or MA-REDQ learner of ``population`` members (seeds 0 ... P-1) at the paper's sizes in ``mode``
    (``split_mode``), and its buffer holding 5,000 random transitions per member."""
    import torch

    from marl_mec.algos.buffer import ReplayBuffer
    from marl_mec.algos.redq import REDQ
    from marl_mec.algos.registry import ma_actor_spec
    from marl_mec.config import MaRedqConfig, RedqConfig, ScenarioConfig
    from marl_mec.envs import MecCore

    core = MecCore(ScenarioConfig(num_users=num_users))
    act_dim, seeds, dev = core.action_dim, list(range(population)), torch.device(device)
    precision, compiled = split_mode(mode)
    if kind == "redq":
        cfg: Any = RedqConfig(precision=precision, compile=compiled)
        obs_dim = core.state_dim
        learner = REDQ(obs_dim, act_dim, cfg, dev, seed=seeds)
    else:
        cfg = MaRedqConfig(precision=precision, compile=compiled)
        layout = core.agent_layout()
        obs_dim = core.observation_dim("agents")
        spec = ma_actor_spec(layout, cfg.hidden_sizes, cfg.num_hidden_layers, cfg.share_user_actor)
        learner = REDQ(obs_dim, act_dim, cfg, dev, seed=seeds, actor_spec=spec, critic_obs_dim=layout["state_dim"])
    rng, n = np.random.default_rng(0), 5000
    buffer = ReplayBuffer(obs_dim, act_dim, cfg.buffer_size, dev, population=population)
    buffer.add_batch(
        rng.random((population, n, obs_dim)),
        rng.uniform(-1, 1, (population, n, act_dim)),
        -rng.random((population, n)),
        rng.random((population, n, obs_dim)),
        np.zeros((population, n)),
    )
    return learner, buffer


def calls_per_s(fn: Callable[[], object], n: int, device: str) -> float:
    """Calls of ``fn`` per second over ``n`` calls, after a warm-up."""
    import torch

    sync = torch.cuda.synchronize if device == "cuda" else (lambda: None)
    for _ in range(max(1, n // 10)):
        fn()
    sync()
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    sync()
    return n / (time.perf_counter() - t0)
