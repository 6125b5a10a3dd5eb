"""REDQ and MA-REDQ populations timed per P, precision and thread count, beside the public REDQ code's structure
(the in-process reference) and the critic update's bare matrix products."""

from __future__ import annotations

import functools
import statistics
from collections.abc import Callable, Sequence
from typing import Any

from marl_mec.bench.learners import EAGER_MODES, MODES, calls_per_s, paper_learner, split_mode
from marl_mec.training.machine import machine, matmul_gflops


class _ReferenceEnsemble:
    """The public REDQ implementation's structure: X separate ``nn.Module`` critics, X Adam optimisers, and
    per-module polyak loops; the same target (min over a random Y-subset) and the same losses."""

    def __init__(self, obs_dim: int, act_dim: int, cfg: Any, actor: Any, device: Any) -> None:
        import torch

        from marl_mec.algos.networks import mlp

        self.cfg, self.actor, self.device = cfg, actor, device
        self.qs = [
            mlp(obs_dim + act_dim, 1, cfg.hidden_sizes, cfg.num_hidden_layers).to(device)
            for _ in range(cfg.num_critics)
        ]
        self.targets = [
            mlp(obs_dim + act_dim, 1, cfg.hidden_sizes, cfg.num_hidden_layers).to(device)
            for _ in range(cfg.num_critics)
        ]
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


def _critic_layers(learner: Any) -> list[tuple[int, int]]:
    """(inputs, outputs) of each layer of one critic."""
    cfg = learner.cfg
    dims = [learner.critic_obs_dim + learner.act_dim] + [cfg.hidden_sizes] * cfg.num_hidden_layers + [1]
    return list(zip(dims[:-1], dims[1:], strict=True))


def critic_update_flop(learner: Any) -> float:
    """Floating-point operations of the matrix products of one member's critic update (what ``_bare_products``
    runs, plus the actor's forward that draws the next actions): 2 x rows x inputs x outputs per product."""
    cfg = learner.cfg
    n, X, Y = cfg.batch_size, cfg.num_critics, cfg.num_target_min
    critic = sum(2 * n * i * o * ((X + Y) + X + (X if k else 0)) for k, (i, o) in enumerate(_critic_layers(learner)))
    dims = [learner.obs_dim] + [cfg.hidden_sizes] * cfg.num_hidden_layers + [2 * learner.act_dim]
    actor = sum(2 * n * i * o for i, o in zip(dims[:-1], dims[1:], strict=True))
    return float(critic + actor)


def matmul_peak_gflops(dtype_name: str, threads: int, size: int = 2048, repeats: int = 5) -> float:
    """The machine's large-product rate on ``threads`` threads: GFLOP/s of a ``size`` x ``size`` matrix product in
    ``dtype_name`` (float32 or bfloat16), median of ``repeats``: the ceiling the update's products are held to."""
    return matmul_gflops(size, dtype_name, threads, repeats=repeats)


def _bare_products(learner: Any) -> Callable[[], None]:
    """The matrix products of one critic update of ``learner``'s shapes and nothing else, in its precision: the
    forward of its X online and Y target critics per member, the weight gradients of every layer and the input
    gradients of all but the first (what autograd computes). Random operands, drawn once; the bound the rest of
    the update's work (casts, ReLUs, the loss, Adam, the polyak step, the minibatch) is measured against."""
    import torch

    cfg, P = learner.cfg, learner.population
    dtype = torch.bfloat16 if learner.precision == "bfloat16" else torch.float32
    layers, n, dev = _critic_layers(learner), cfg.batch_size, learner.device

    def operands(rows: int) -> list[tuple[Any, Any, Any, Any]]:  # (input, weight, bias, output gradient) per layer
        return [
            (
                torch.randn(rows, n, i, dtype=dtype, device=dev),
                torch.randn(rows, i, o, dtype=dtype, device=dev),
                torch.randn(rows, 1, o, dtype=dtype, device=dev),
                torch.randn(rows, n, o, dtype=dtype, device=dev),
            )
            for i, o in layers
        ]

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
    learner, buffer = paper_learner("redq", population, mode, num_users, "cpu")
    learner.update(buffer)
    rates = []
    for _ in range(repeats):
        barrier.wait()
        rates.append(population * calls_per_s(lambda: learner.update(buffer), steps, "cpu"))
    return rates


def bench_redq(
    repeats: int = 3,
    updates: int = 100,
    threads: Sequence[int] = (1, 2),
    populations: Sequence[int] = (1, 2, 4, 8),
    device: str = "cpu",
    num_users: int = 15,
    splits: bool = True,
    compiled: bool = False,
    modes: Sequence[str] | None = None,
) -> dict[str, Any]:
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
    eager = tuple(m for m in precisions if not split_mode(m)[1])
    learners = {
        (kind, prec, P): paper_learner(kind, P, prec, num_users, device)
        for kind in ("redq", "ma-redq")
        for prec in precisions
        for P in populations
    }
    for learner, buffer in learners.values():  # the first update compiles (compile modes) and allocates
        learner.update(buffer)
    products = {(prec, P): _bare_products(learners[("redq", prec, P)][0]) for prec in eager for P in populations}
    solo, solo_buffer = learners[("redq", precisions[0], populations[0])]  # (its actor is called outside autocast)
    ref = _ReferenceEnsemble(
        solo.obs_dim, solo.act_dim, solo.cfg, lambda o: tuple(x[0] for x in solo.actor(o[None])), device
    )
    raw: dict[str, list[float]] = {}

    def reference_step() -> float:
        return ref.critic_update(_first_member(solo_buffer.sample(solo.cfg.batch_size, solo.generators)))

    for _ in range(repeats):
        for th in threads:
            torch.set_num_threads(th)
            for (kind, prec, P), (learner, buffer) in learners.items():
                if kind == "redq":
                    step = lambda lr=learner, b=buffer: lr.critic_update(b.sample(lr.cfg.batch_size, lr.generators))  # noqa: E731
                    raw.setdefault(f"critic|{prec}|{th}|{P}", []).append(P * calls_per_s(step, updates, device))
                    if (prec, P) in products:
                        raw.setdefault(f"products|{prec}|{th}|{P}", []).append(
                            P * calls_per_s(products[prec, P], updates, device)
                        )
                raw.setdefault(f"{kind}|{prec}|{th}|{P}", []).append(
                    P * calls_per_s(functools.partial(learner.update, buffer), steps, device)
                )
            raw.setdefault(f"reference|{th}", []).append(calls_per_s(reference_step, updates, device))
    med = {k: float(statistics.median(v)) for k, v in raw.items()}

    def table(kind: str, which: Sequence[str] = precisions) -> dict[str, dict[str, dict[str, float]]]:
        return {
            prec: {str(th): {str(P): med[f"{kind}|{prec}|{th}|{P}"] for P in populations} for th in threads}
            for prec in which
        }

    out: dict[str, Any] = {
        "machine": machine(),
        "device": device,
        "sizes": {
            "obs": solo.obs_dim,
            "act": solo.act_dim,
            "hidden": [solo.cfg.hidden_sizes] * solo.cfg.num_hidden_layers,
            "critics": solo.cfg.num_critics,
            "target_min": solo.cfg.num_target_min,
            "batch": solo.cfg.batch_size,
            "utd": G,
            "num_users": num_users,
        },
        "repeats": repeats,
        "updates": updates,
        "populations": list(populations),
        "threads": list(threads),
        "critic_run_updates_per_s": table("critic"),
        "critic_products_run_updates_per_s": table("products", eager),
        "redq_run_steps_per_s": table("redq"),
        "ma_redq_run_steps_per_s": table("ma-redq"),
        "reference_critic_updates_per_s": {str(th): med[f"reference|{th}"] for th in threads},
    }
    # The limit: the machine's large-product rate on the same threads, in float32 and (where the hardware has it)
    # bfloat16, and the critic update's rate as a fraction of it.
    from marl_mec.algos.precision import native_bf16

    flop = critic_update_flop(solo)
    peaks = ("float32", "bfloat16") if device == "cpu" and native_bf16(torch.device("cpu")) else ("float32",)
    if device == "cpu":
        out["critic_update_gflop"] = flop / 1e9
        out["matmul_peak_gflops"] = {d: {str(th): matmul_peak_gflops(d, th) for th in threads} for d in peaks}
        out["critic_fraction_of_peak"] = {
            prec: {
                th: {P: v * flop / 1e9 / out["matmul_peak_gflops"][split_mode(prec)[0]][th] for P, v in row.items()}
                for th, row in rows.items()
            }
            for prec, rows in out["critic_run_updates_per_s"].items()
            if split_mode(prec)[0] in peaks
        }
    out["ma_redq_cost_ratio"] = {
        prec: {
            th: {P: out["redq_run_steps_per_s"][prec][th][P] / v for P, v in row.items()} for th, row in rows.items()
        }
        for prec, rows in out["ma_redq_run_steps_per_s"].items()
    }
    out["speedup"] = {
        prec: {
            th: {P: v / out["reference_critic_updates_per_s"][th] for P, v in row.items()} for th, row in rows.items()
        }
        for prec, rows in out["critic_run_updates_per_s"].items()
    }
    candidates = [
        (v, f"1x{th}", prec, P)
        for prec, rows in out["redq_run_steps_per_s"].items()
        for th, row in rows.items()
        for P, v in row.items()
    ]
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
    out["best"] = {
        "run_steps_per_s": best[0],
        "processes_x_threads": best[1],
        "precision": best[2],
        "population": int(best[3]),
    }
    return out


def _first_member(batch: Any) -> Any:
    """Member 0's part of a population batch, without the member axis (what the per-module reference takes)."""
    return type(batch)(*(f[0] for f in batch))
