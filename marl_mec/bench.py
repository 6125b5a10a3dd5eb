"""Benchmarks that print their figures: medians of interleaved repeats, measured in one process (the
processes x threads splits of ``bench_redq`` excepted, which time processes side by side on purpose)."""

from __future__ import annotations

import contextlib
import statistics
import time
from collections.abc import Callable, Iterator, Sequence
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


def machine() -> dict[str, Any]:
    """What a benchmark ran on: CPU model and the flags that decide the kernels, cores, the last-level cache (which
    sizes the actors' gradient-free blocks), torch and numpy."""
    import os
    import platform

    import torch

    from marl_mec.algos.networks import last_level_cache_bytes
    from marl_mec.algos.precision import cpu_flags

    model = platform.processor() or platform.machine()
    try:
        for line in open("/proc/cpuinfo").read().splitlines():  # noqa: SIM115 - a short read
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    wanted = ("avx2", "avx512f", "avx512_bf16", "amx_bf16", "amx_tile", "avx512_vnni")
    return {"cpu": model, "flags": [f for f in wanted if f in cpu_flags()], "cores": os.cpu_count(),
            "torch": torch.__version__, "numpy": np.__version__, "python": platform.python_version(),
            "OMP_WAIT_POLICY": os.environ.get("OMP_WAIT_POLICY"), "last_level_cache_bytes": last_level_cache_bytes(),
            "cuda": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None}  # fmt: skip


EAGER_MODES = ("float32", "bfloat16")  # the precisions a run can ask for by name
MODES = EAGER_MODES + tuple(f"{p}+compile" for p in EAGER_MODES)  # each also with the critic loss compiled


def _mode(name: str) -> tuple[str, bool]:
    """A benchmark mode's precision and whether the critic loss is compiled: ``bfloat16`` or ``bfloat16+compile``."""
    precision, _, compiled = name.partition("+")
    return precision, compiled == "compile"


def _learner(kind: str, population: int, mode: str, num_users: int, device: str) -> tuple[Any, Any]:
    """A REDQ or MA-REDQ learner of ``population`` members (seeds 0 ... P-1) at the paper's sizes in ``mode``
    (``_mode``), and its buffer holding 5,000 random transitions per member."""
    import torch

    from marl_mec.algos.buffer import ReplayBuffer
    from marl_mec.algos.redq import REDQ
    from marl_mec.algos.registry import ma_actor_spec
    from marl_mec.config import MaRedqConfig, RedqConfig, ScenarioConfig
    from marl_mec.envs import MecCore

    core = MecCore(ScenarioConfig(num_users=num_users))
    act_dim, seeds, dev = core.action_dim, list(range(population)), torch.device(device)
    precision, compiled = _mode(mode)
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
    buffer.add_batch(rng.random((population, n, obs_dim)), rng.uniform(-1, 1, (population, n, act_dim)),
                     -rng.random((population, n)), rng.random((population, n, obs_dim)), np.zeros((population, n)))  # fmt: skip
    return learner, buffer


def _rate(fn: Callable[[], object], n: int, device: str) -> float:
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


def _bare_products(learner: Any) -> Callable[[], None]:
    """The matrix products of one critic update of ``learner``'s shapes and nothing else, in its precision: the
    forward of its X online and Y target critics per member, the weight gradients of every layer and the input
    gradients of all but the first (what autograd computes). Random operands, drawn once; the bound the rest of
    the update's work (casts, ReLUs, the loss, Adam, the polyak step, the minibatch) is measured against."""
    import torch

    cfg, P = learner.cfg, learner.population
    dtype = torch.bfloat16 if learner.precision == "bfloat16" else torch.float32
    dims = [learner.critic_obs_dim + learner.act_dim] + [cfg.hidden_sizes] * cfg.num_hidden_layers + [1]
    layers, n, dev = list(zip(dims[:-1], dims[1:], strict=True)), cfg.batch_size, learner.device

    def operands(rows: int) -> list[tuple[Any, Any, Any, Any]]:  # (input, weight, bias, output gradient) per layer
        return [(torch.randn(rows, n, i, dtype=dtype, device=dev), torch.randn(rows, i, o, dtype=dtype, device=dev),
                 torch.randn(rows, 1, o, dtype=dtype, device=dev), torch.randn(rows, n, o, dtype=dtype, device=dev))
                for i, o in layers]  # fmt: skip

    online, target = operands(P * cfg.num_critics), operands(P * cfg.num_target_min)

    def run() -> None:
        for x, w, b, _ in online + target:
            torch.baddbmm(b, x, w)
        for i, (x, w, _, g) in enumerate(online):
            torch.bmm(x.transpose(1, 2), g)
            if i:
                torch.bmm(g, w.transpose(1, 2))

    return run


def _split_worker(args: tuple[int, str, int, int, int, int, Any]) -> list[float]:
    """One process of a processes x threads split: REDQ run-steps/s of a population, timed together with the
    other processes (they start each repeat at a barrier)."""
    import torch

    population, mode, threads, steps, repeats, num_users, barrier = args
    torch.set_num_threads(threads)
    torch.set_flush_denormal(True)  # its own process: as the training loop runs
    learner, buffer = _learner("redq", population, mode, num_users, "cpu")
    learner.update(buffer)
    rates = []
    for _ in range(repeats):
        barrier.wait()
        rates.append(population * _rate(lambda: learner.update(buffer), steps, "cpu"))
    return rates


def bench_redq(repeats: int = 3, updates: int = 100, threads: Sequence[int] = (1, 2), populations: Sequence[int] = (1, 2, 4, 8),
               device: str = "cpu", num_users: int = 15, splits: bool = True, compiled: bool = False,
               modes: Sequence[str] | None = None) -> dict[str, Any]:  # fmt: skip
    """Populations of P REDQ (and MA-REDQ) runs at the paper's sizes (G = 20, X = 10, 2 x 128, batch 256), medians of
    interleaved repeats in one process:
    - ``critic_run_updates_per_s``: P x critic updates/s; ``critic_products_run_updates_per_s``: the same for the
      update's bare matrix products alone (``_bare_products``; eager modes), the bound of what removing the rest
      could give; ``redq_run_steps_per_s``: P x full REDQ steps/s (G critic
      updates, one actor and one alpha update), each in float32 and bfloat16, at each thread count;
    - ``ma_redq_run_steps_per_s`` and ``ma_redq_cost_ratio`` (its cost per step over REDQ's, same P, precision and
      threads);
    - with ``compiled``, each figure also in the modes ``float32+compile`` and ``bfloat16+compile``
      (``run.redq.compile: true``: the critic loss under ``torch.compile``; the warm-up that compiles is untimed);
      ``modes`` names the modes instead (``("float32", "float32+compile")`` on a CPU without native bfloat16, where
      bfloat16 is emulated and many times slower);
    - ``reference_critic_updates_per_s``: the public REDQ code's structure (X modules, X Adams), float32, one run:
      the in-process baseline of ``speedup``;
    - ``splits`` (CPU, ``splits``): the cores split into processes x threads, every process a population timed
      at once, their run-steps/s summed; ``best`` is the fastest configuration of all.
    """
    import multiprocessing
    import os

    import torch

    G = 20
    steps = max(1, updates // G)
    flush = device == "cpu" and torch.set_flush_denormal(True)  # as the training loop runs
    precisions = tuple(modes) if modes else MODES if compiled else EAGER_MODES
    eager = tuple(m for m in precisions if not _mode(m)[1])
    learners = {(kind, prec, P): _learner(kind, P, prec, num_users, device)
                for kind in ("redq", "ma-redq") for prec in precisions for P in populations}  # fmt: skip
    for learner, buffer in learners.values():  # the first update compiles (compile modes) and allocates
        learner.update(buffer)
    products = {(prec, P): _bare_products(learners[("redq", prec, P)][0]) for prec in eager for P in populations}
    solo, solo_buffer = learners[("redq", precisions[0], populations[0])]  # (its actor is called outside autocast)
    ref = _ReferenceEnsemble(solo.obs_dim, solo.act_dim, solo.cfg, lambda o: tuple(x[0] for x in solo.actor(o[None])), device)
    raw: dict[str, list[float]] = {}

    def reference_step() -> float:
        return ref.critic_update(_first_member(solo_buffer.sample(solo.cfg.batch_size, solo.generators)))

    for _ in range(repeats):
        for th in threads:
            torch.set_num_threads(th)
            for (kind, prec, P), (learner, buffer) in learners.items():
                if kind == "redq":
                    step = lambda lr=learner, b=buffer: lr.critic_update(b.sample(lr.cfg.batch_size, lr.generators))  # noqa: E731
                    raw.setdefault(f"critic|{prec}|{th}|{P}", []).append(P * _rate(step, updates, device))
                    if (prec, P) in products:
                        raw.setdefault(f"products|{prec}|{th}|{P}", []).append(P * _rate(products[prec, P], updates, device))
                raw.setdefault(f"{kind}|{prec}|{th}|{P}", []).append(P * _rate(lambda lr=learner, b=buffer: lr.update(b), steps, device))
            raw.setdefault(f"reference|{th}", []).append(_rate(reference_step, updates, device))
    med = {k: float(statistics.median(v)) for k, v in raw.items()}

    def table(kind: str, which: Sequence[str] = precisions) -> dict[str, dict[str, dict[str, float]]]:
        return {prec: {str(th): {str(P): med[f"{kind}|{prec}|{th}|{P}"] for P in populations} for th in threads}
                for prec in which}  # fmt: skip

    out: dict[str, Any] = {
        "machine": machine(), "device": device,
        "sizes": {"obs": solo.obs_dim, "act": solo.act_dim, "hidden": [solo.cfg.hidden_sizes] * solo.cfg.num_hidden_layers,
                  "critics": solo.cfg.num_critics, "target_min": solo.cfg.num_target_min, "batch": solo.cfg.batch_size,
                  "utd": G, "num_users": num_users},  # fmt: skip
        "repeats": repeats, "updates": updates, "populations": list(populations), "threads": list(threads),
        "critic_run_updates_per_s": table("critic"), "critic_products_run_updates_per_s": table("products", eager),
        "redq_run_steps_per_s": table("redq"),
        "ma_redq_run_steps_per_s": table("ma-redq"),
        "reference_critic_updates_per_s": {str(th): med[f"reference|{th}"] for th in threads},
    }
    out["ma_redq_cost_ratio"] = {prec: {th: {P: out["redq_run_steps_per_s"][prec][th][P] / v for P, v in row.items()}
                                        for th, row in rows.items()} for prec, rows in out["ma_redq_run_steps_per_s"].items()}  # fmt: skip
    out["speedup"] = {prec: {th: {P: v / out["reference_critic_updates_per_s"][th] for P, v in row.items()}
                             for th, row in rows.items()} for prec, rows in out["critic_run_updates_per_s"].items()}  # fmt: skip
    candidates = [(v, f"1x{th}", prec, P) for prec, rows in out["redq_run_steps_per_s"].items() for th, row in rows.items()
                  for P, v in row.items()]  # fmt: skip
    cores = os.cpu_count() or 1
    if splits and device == "cpu" and cores > 1:
        out["splits"] = {}
        ctx = multiprocessing.get_context("spawn")
        for procs in (d for d in range(2, cores + 1) if cores % d == 0):
            th, name = cores // procs, f"{procs}x{cores // procs}"
            for prec in precisions:
                for P in populations:
                    with ctx.Manager() as manager, ctx.Pool(procs) as pool:
                        barrier = manager.Barrier(procs)
                        rates = pool.map(_split_worker, [(P, prec, th, steps, repeats, num_users, barrier)] * procs)
                    total = float(sum(statistics.median(r) for r in rates))
                    out["splits"].setdefault(name, {}).setdefault(prec, {})[str(P)] = total
                    candidates.append((total, name, prec, str(P)))
    if flush:
        torch.set_flush_denormal(False)
    best = max(candidates)
    out["best"] = {"run_steps_per_s": best[0], "processes_x_threads": best[1], "precision": best[2], "population": int(best[3])}
    return out


def _first_member(batch: Any) -> Any:
    """Member 0's part of a population batch, without the member axis (what the per-module reference takes)."""
    return type(batch)(*(f[0] for f in batch))


# ------------------------------------------------------------------------------------ parts of a step
PARTS = ("gather", "draw", "critics", "actor", "step")


@contextlib.contextmanager
def _one_pass_draws() -> Iterator[None]:
    """Gradient-free actor forwards in one pass instead of cache-sized blocks (the draw before 0.4.3)."""
    from marl_mec.algos import networks

    blocks = networks.CHUNK_BYTES
    networks.CHUNK_BYTES = 2**62
    try:
        yield
    finally:
        networks.CHUNK_BYTES = blocks


@contextlib.contextmanager
def _plain_products() -> Iterator[None]:
    """Every layer's product through ``baddbmm``, the narrow ones too (the products before 0.4.6)."""
    from marl_mec.algos import networks

    narrow = networks.NARROW
    networks.NARROW = 0
    try:
        yield
    finally:
        networks.NARROW = narrow


def bench_parts(repeats: int = 3, calls: int = 3, threads: Sequence[int] = (1,), populations: Sequence[int] = (1, 8),
                device: str = "cpu", num_users: int = 15, modes: Sequence[str] | None = None) -> dict[str, Any]:  # fmt: skip
    """Where one step's time goes, REDQ beside MA-REDQ, at the paper's sizes: milliseconds per step of a population
    of P, medians of interleaved repeats of ``calls`` calls each, in one process. The parts are the learner's own
    methods, in the order ``REDQ.update`` calls them:
    - ``gather``: the G minibatches drawn from the buffer (``sample_draws``);
    - ``draw``: the targets' next actions at the G x batch next states (``next_action``; for MA-REDQ the shared
      user actor over K x G x batch rows); ``draw_one_pass`` (eager CPU modes): the same in one pass instead of
      cache-sized blocks of rows;
    - ``critics``: the G critic updates given those (``critic_updates``); ``actor``: the actor and entropy step
      (``actor_alpha_update``); ``step``: the whole ``update``, timed on its own; ``step_plain_products`` (eager
      CPU modes): the same with the narrow layers' products through ``baddbmm`` too (``networks.NARROW``).
    ``ma_extra_ms``: MA-REDQ's time minus REDQ's, part by part; ``ma_cost_ratio``: its step over REDQ's;
    ``plain_products_over_step``: the plain-products step over the step, per learner (what the narrow layers' route
    buys); ``ma_cost_ratio_plain_products``: MA-REDQ's cost over REDQ's with plain products.
    ``modes``: precisions, each optionally ``+compile`` (``bfloat16+compile``); default: the precision ``auto``
    resolves to on ``device`` (a training run's default).
    """
    import torch

    from marl_mec.algos.precision import resolve_precision

    flush = device == "cpu" and torch.set_flush_denormal(True)  # as the training loop runs
    modes = tuple(modes or (resolve_precision("auto", torch.device(device)),))
    learners = {(kind, mode, P): _learner(kind, P, mode, num_users, device)
                for kind in ("redq", "ma-redq") for mode in modes for P in populations}  # fmt: skip

    def parts(learner: Any, buffer: Any, mode: str) -> dict[str, Callable[[], object]]:
        draws = learner.sample_draws(buffer)
        nxt = learner._next_action(draws.next_obs)
        last = learner.critic_updates(draws, nxt)[1]
        fns: dict[str, Callable[[], object]] = {
            "gather": lambda: learner.sample_draws(buffer), "draw": lambda: learner._next_action(draws.next_obs),
            "critics": lambda: learner.critic_updates(draws, nxt), "actor": lambda: learner.actor_alpha_update(last),
            "step": lambda: learner.update(buffer)}  # fmt: skip
        if device == "cpu" and not _mode(mode)[1]:
            def one_pass() -> object:
                with _one_pass_draws():
                    return learner._next_action(draws.next_obs)

            def plain_step() -> object:
                with _plain_products():
                    return learner.update(buffer)

            fns["draw_one_pass"], fns["step_plain_products"] = one_pass, plain_step
        return fns

    for learner, buffer in learners.values():  # the first update compiles (compile modes) and allocates
        learner.update(buffer)
    timed = {key: parts(*pair, key[1]) for key, pair in learners.items()}
    raw: dict[tuple[str, str, int, int, str], list[float]] = {}
    for _ in range(repeats):
        for th in threads:
            torch.set_num_threads(th)
            for (kind, mode, P), fns in timed.items():
                for part, fn in fns.items():
                    raw.setdefault((kind, mode, th, P, part), []).append(1000.0 / _rate(fn, calls, device))
    if flush:
        torch.set_flush_denormal(False)
    ms = {kind: {mode: {str(th): {str(P): {part: float(statistics.median(raw[kind, mode, th, P, part]))
                                          for part in timed[kind, mode, P]} for P in populations} for th in threads}
                 for mode in modes} for kind in ("redq", "ma-redq")}  # fmt: skip
    extra = {mode: {th: {P: {part: v - ms["redq"][mode][th][P][part] for part, v in row.items() if part in PARTS}
                         for P, row in rows.items()} for th, rows in ms["ma-redq"][mode].items()} for mode in modes}  # fmt: skip
    ratio = {mode: {th: {P: row["step"] / ms["redq"][mode][th][P]["step"] for P, row in rows.items()}
                    for th, rows in ms["ma-redq"][mode].items()} for mode in modes}  # fmt: skip
    # the narrow layers' route (``networks.affine``) against every product through ``baddbmm``, in the same process
    plain = {kind: {mode: {th: {P: row["step_plain_products"] / row["step"] for P, row in rows.items() if "step_plain_products" in row}
                           for th, rows in by_mode.items()} for mode, by_mode in by_kind.items()} for kind, by_kind in ms.items()}  # fmt: skip
    ma_plain = {mode: {th: {P: row["step_plain_products"] / ms["redq"][mode][th][P]["step_plain_products"]
                            for P, row in rows.items() if "step_plain_products" in row}
                       for th, rows in ms["ma-redq"][mode].items()} for mode in modes}  # fmt: skip
    solo = learners[("redq", modes[0], populations[0])][0]
    ma = learners[("ma-redq", modes[0], populations[0])][0]
    return {"machine": machine(), "device": device, "repeats": repeats, "calls": calls, "threads": list(threads),
            "populations": list(populations),
            "sizes": {"utd": solo.cfg.utd_ratio, "batch": solo.cfg.batch_size, "critics": solo.cfg.num_critics,
                      "hidden": [solo.cfg.hidden_sizes] * solo.cfg.num_hidden_layers, "num_users": num_users,
                      "redq_obs": solo.obs_dim, "ma_redq_obs": ma.obs_dim, "act": solo.act_dim},
            "parts_ms": ms, "ma_extra_ms": extra, "ma_cost_ratio": ratio,
            "plain_products_over_step": plain, "ma_cost_ratio_plain_products": ma_plain}  # fmt: skip
