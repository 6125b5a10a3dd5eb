"""Where one step's time goes, part by part, REDQ beside MA-REDQ."""

from __future__ import annotations

import contextlib
import statistics
from collections.abc import Callable, Sequence
from typing import Any
from unittest import mock

from marl_mec.bench.learners import calls_per_s, paper_learner, split_mode
from marl_mec.training.machine import machine

PARTS = ("gather", "draw", "critics", "actor", "step")


def _one_pass_draws() -> contextlib.AbstractContextManager[object]:
    """Gradient-free actor forwards in one pass instead of cache-sized blocks (the draw before 0.4.3)."""
    from marl_mec.algos import kernels

    return mock.patch.object(kernels, "CHUNK_BYTES", 2**62)


def _plain_products() -> contextlib.AbstractContextManager[object]:
    """Every layer's product through ``baddbmm``, the narrow ones too (the products before 0.4.6)."""
    from marl_mec.algos import kernels

    return mock.patch.object(kernels, "NARROW", 0)


def bench_parts(
    repeats: int = 3,
    calls: int = 3,
    threads: Sequence[int] = (1,),
    populations: Sequence[int] = (1, 8),
    device: str = "cpu",
    num_users: int = 15,
    modes: Sequence[str] | None = None,
) -> dict[str, Any]:
    """Where one step's time goes, REDQ beside MA-REDQ, at the paper's sizes: milliseconds per step of a population
    of P, medians of interleaved repeats of ``calls`` calls each, in one process. The parts are the learner's own
    methods, in the order ``REDQ.update`` calls them:
    - ``gather``: the G minibatches drawn from the buffer (``sample_draws``);
    - ``draw``: the targets' next actions at the G x batch next states (``next_action``; for MA-REDQ the shared
      user actor over K x G x batch rows); ``draw_one_pass`` (eager CPU modes): the same in one pass instead of
      cache-sized blocks of rows;
    - ``critics``: the G critic updates given those (``critic_updates``); ``actor``: the actor and entropy step
      (``actor_alpha_update``); ``step``: the whole ``update``, timed on its own; ``step_plain_products`` (eager
      CPU modes): the same with the narrow layers' products through ``baddbmm`` too (``kernels.NARROW``).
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
    learners = {
        (kind, mode, P): paper_learner(kind, P, mode, num_users, device)
        for kind in ("redq", "ma-redq")
        for mode in modes
        for P in populations
    }

    def parts(learner: Any, buffer: Any, mode: str) -> dict[str, Callable[[], object]]:
        draws = learner.sample_draws(buffer)
        nxt = learner.draw_next_action(draws.next_obs)
        last = learner.critic_updates(draws, nxt)[1]
        fns: dict[str, Callable[[], object]] = {
            "gather": lambda: learner.sample_draws(buffer),
            "draw": lambda: learner.draw_next_action(draws.next_obs),
            "critics": lambda: learner.critic_updates(draws, nxt),
            "actor": lambda: learner.actor_alpha_update(last),
            "step": lambda: learner.update(buffer),
        }
        if device == "cpu" and not split_mode(mode)[1]:

            def one_pass() -> object:
                with _one_pass_draws():
                    return learner.draw_next_action(draws.next_obs)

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
                    raw.setdefault((kind, mode, th, P, part), []).append(1000.0 / calls_per_s(fn, calls, device))
    if flush:
        torch.set_flush_denormal(False)
    ms = {
        kind: {
            mode: {
                str(th): {
                    str(P): {
                        part: float(statistics.median(raw[kind, mode, th, P, part])) for part in timed[kind, mode, P]
                    }
                    for P in populations
                }
                for th in threads
            }
            for mode in modes
        }
        for kind in ("redq", "ma-redq")
    }
    extra = {
        mode: {
            th: {
                P: {part: v - ms["redq"][mode][th][P][part] for part, v in row.items() if part in PARTS}
                for P, row in rows.items()
            }
            for th, rows in ms["ma-redq"][mode].items()
        }
        for mode in modes
    }
    ratio = {
        mode: {
            th: {P: row["step"] / ms["redq"][mode][th][P]["step"] for P, row in rows.items()}
            for th, rows in ms["ma-redq"][mode].items()
        }
        for mode in modes
    }
    # the narrow layers' route (``kernels.affine``) against every product through ``baddbmm``, in the same process
    plain = {
        kind: {
            mode: {
                th: {
                    P: row["step_plain_products"] / row["step"]
                    for P, row in rows.items()
                    if "step_plain_products" in row
                }
                for th, rows in by_mode.items()
            }
            for mode, by_mode in by_kind.items()
        }
        for kind, by_kind in ms.items()
    }
    ma_plain = {
        mode: {
            th: {
                P: row["step_plain_products"] / ms["redq"][mode][th][P]["step_plain_products"]
                for P, row in rows.items()
                if "step_plain_products" in row
            }
            for th, rows in ms["ma-redq"][mode].items()
        }
        for mode in modes
    }
    solo = learners[("redq", modes[0], populations[0])][0]
    ma = learners[("ma-redq", modes[0], populations[0])][0]
    return {
        "machine": machine(),
        "device": device,
        "repeats": repeats,
        "calls": calls,
        "threads": list(threads),
        "populations": list(populations),
        "sizes": {
            "utd": solo.cfg.utd_ratio,
            "batch": solo.cfg.batch_size,
            "critics": solo.cfg.num_critics,
            "hidden": [solo.cfg.hidden_sizes] * solo.cfg.num_hidden_layers,
            "num_users": num_users,
            "redq_obs": solo.obs_dim,
            "ma_redq_obs": ma.obs_dim,
            "act": solo.act_dim,
        },
        "parts_ms": ms,
        "ma_extra_ms": extra,
        "ma_cost_ratio": ratio,
        "plain_products_over_step": plain,
        "ma_cost_ratio_plain_products": ma_plain,
    }
