"""Steps/s of the single-agent, parallel and vector envs."""

from __future__ import annotations

import statistics
import time

import numpy as np

from marl_mec.envs import MecEnv, MecParallelEnv, MecVectorEnv


def bench_env(
    num_users: int = 15, batch: int = 1024, repeats: int = 5, steps: int = 5000, num_uavs: int = 1
) -> dict[str, float | int]:
    """Steps/s of the single-agent, parallel and vector envs under uniform random actions (actions drawn
    beforehand, so that only the environment is timed); the three are interleaved within each repeat."""
    rng = np.random.default_rng(0)
    single = MecEnv(num_users=num_users, num_uavs=num_uavs)
    par = MecParallelEnv(num_users=num_users, num_uavs=num_uavs)
    vec = MecVectorEnv(batch, num_users=num_users, num_uavs=num_uavs)
    flat = rng.random((steps, single.parallel.core.action_dim))
    agents = par.possible_agents
    par_actions = [{a: rng.random(par.action_space(a).shape) for a in agents} for _ in range(min(steps, 500))]
    vec_steps = max(20, steps // 50)
    vec_actions = rng.random((4, batch, single.parallel.core.action_dim))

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


def bench_torchrl(num_users: int = 15, envs: int = 10, repeats: int = 5, steps: int = 200) -> dict[str, float | int]:
    """Environment steps/s of the two TorchRL views of the parallel env, interleaved within each repeat:
    ``MecTorchEnv`` (``envs`` scenarios of the batched core in one TorchRL env, what the BenchMARL tasks collect
    from) and TorchRL's ``SerialEnv`` of ``envs`` ``PettingZooWrapper``\\ s (what a TorchRL user builds by hand),
    under TorchRL's random policy. Needs TorchRL (the dev or benchmarl extra)."""
    from torchrl.envs import SerialEnv

    from marl_mec.algos.benchmarl.torchrl_env import MecTorchEnv, make_torchrl_env
    from marl_mec.config import scenario_from

    sc = scenario_from(None, num_users=num_users)
    batched = MecTorchEnv(sc, envs, seed=0)
    serial = SerialEnv(envs, lambda: make_torchrl_env(sc))
    serial.set_seed(0)

    def rate(env: object) -> float:
        t0 = time.perf_counter()
        env.rollout(steps, break_when_any_done=False)  # type: ignore[attr-defined]
        return steps * envs / (time.perf_counter() - t0)

    rates: dict[str, list[float]] = {"batched": [], "serial": []}
    for _ in range(repeats):
        rates["batched"].append(rate(batched))
        rates["serial"].append(rate(serial))
    serial.close()
    b, s = statistics.median(rates["batched"]), statistics.median(rates["serial"])
    return {
        "torchrl_batched_steps_per_s": float(b),
        "torchrl_serial_wrappers_steps_per_s": float(s),
        "torchrl_batched_speedup": float(b / s),
        "torchrl_envs": envs,
    }
