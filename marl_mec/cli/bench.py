"""``marl-mec bench {env | redq | parts}``: the benchmarks, printing their figures and saving them with the machine as
JSON under ``reports/bench/`` (``marl_mec.bench`` measures)."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from marl_mec.bench import MODES
from marl_mec.bench.report import machine_line
from marl_mec.cli.verbs import ensure_dir, int_at_least


def _out(args: argparse.Namespace, what: str) -> Path:
    """Where a benchmark's JSON goes: ``--out``, default ``reports/bench/<what>_<time>.json``; its folder made before
    anything is measured, so that a bad ``--out`` costs no benchmark."""
    out = Path(args.out) if args.out else Path("reports") / "bench" / f"{what}_{time.strftime('%Y%m%d-%H%M%S')}.json"
    ensure_dir(out.parent, "--out")
    return out


def _save(args: argparse.Namespace, out: Path, result: dict[str, Any], table: str) -> int:
    """``result`` written to ``out`` as JSON and printed as ``table`` (or as the JSON, with ``--json``)."""
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result) if args.json else table)
    print(f"written to {out}", file=sys.stderr)
    return 0


def _cmd_bench_env(args: argparse.Namespace) -> int:
    from marl_mec.bench import bench_env, machine

    out = _out(args, "env")
    result: dict[str, Any] = bench_env(
        num_users=args.num_users, batch=args.batch, repeats=args.repeats, steps=args.steps, num_uavs=args.num_uavs
    )
    try:
        import torchrl  # noqa: F401
    except ImportError:
        print("marl-mec: note: TorchRL is not installed; the TorchRL views are not timed", file=sys.stderr)
    else:
        from marl_mec.bench.env import bench_torchrl

        result |= bench_torchrl(num_users=args.num_users, repeats=args.repeats)
    result |= {"machine": machine()}
    table = "\n".join(
        f"{k:<36} {v:,.0f}" if isinstance(v, float) else f"{k:<36} {v}" for k, v in result.items() if k != "machine"
    )
    return _save(args, out, result, table)


def _cmd_bench_redq(args: argparse.Namespace) -> int:
    from marl_mec.bench import bench_redq

    out = _out(args, "redq")
    result = bench_redq(
        repeats=args.repeats,
        updates=args.updates,
        threads=args.threads,
        populations=args.population,
        device=args.device,
        num_users=args.num_users,
        splits=not args.no_splits,
        compiled=args.compile,
        modes=args.modes,
    )
    return _save(args, out, result, bench_redq_table(result))


def _cmd_bench_parts(args: argparse.Namespace) -> int:
    from marl_mec.bench import bench_parts

    out = _out(args, "parts")
    result = bench_parts(
        repeats=args.repeats,
        calls=args.calls,
        threads=args.threads,
        populations=args.population,
        device=args.device,
        num_users=args.num_users,
        modes=args.modes,
    )
    return _save(args, out, result, bench_parts_table(result))


def bench_parts_table(result: dict[str, Any]) -> str:
    """``bench parts``' figures as a text table: ms per step of each part, REDQ beside MA-REDQ."""
    from marl_mec.bench import PARTS

    m, sz = result["machine"], result["sizes"]
    lines = [
        f"{machine_line(m)}; G = {sz['utd']}, "
        f"batch {sz['batch']}, K = {sz['num_users']}; ms per step of the whole population",
        f"{'mode':<16} {'threads':>7} {'P':>3} {'learner':<8} "
        + " ".join(f"{p:>9}" for p in PARTS)
        + f" {'one-pass draw':>14} {'plain-products step':>20}",
    ]
    for kind, modes in result["parts_ms"].items():
        for mode, rows in modes.items():
            for th, row in rows.items():
                for P, parts in row.items():
                    one, plain = parts.get("draw_one_pass"), parts.get("step_plain_products")
                    lines.append(
                        f"{mode:<16} {th:>7} {P:>3} {kind:<8} "
                        + " ".join(f"{parts[p]:9.1f}" for p in PARTS)
                        + (f" {one:14.1f}" if one is not None else "")
                        + (f" {plain:20.1f}" if plain is not None else "")
                    )
    plain_ratio = result.get("ma_cost_ratio_plain_products", {})  # (files of 0.4.5 and before have none)
    for mode, rows in result["ma_extra_ms"].items():
        for th, row in rows.items():
            for P, parts in row.items():
                with_plain = plain_ratio.get(mode, {}).get(th, {}).get(P)
                note = f"{result['ma_cost_ratio'][mode][th][P]:.2f}x REDQ's step" + (
                    f"; {with_plain:.2f}x with plain products" if with_plain else ""
                )
                lines.append(
                    f"{mode:<16} {th:>7} {P:>3} {'MA extra':<8} "
                    + " ".join(f"{parts[p]:9.1f}" for p in PARTS)
                    + f"   ({note})"
                )
    return "\n".join(lines)


def bench_redq_table(result: dict[str, Any]) -> str:
    """``bench redq``'s figures as a text table: run-steps/s and critic run-updates/s per precision, threads, P."""
    lines = [
        f"{machine_line(result['machine'])}; G = {result['sizes']['utd']}, X = {result['sizes']['critics']}, "
        f"batch {result['sizes']['batch']}",
        f"{'mode':<16} {'split':<6} {'P':>3} {'REDQ run-steps/s':>17} {'MA-REDQ':>8} {'MA cost':>8} {'critic run-updates/s':>21} {'bare products':>14}",
        "(MA cost: MA-REDQ's time per step over REDQ's, same P, precision and threads; bare products: the critic "
        "update's matrix products alone, in run-updates/s)",
    ]
    products = result.get("critic_products_run_updates_per_s", {})
    for prec, rows in result["redq_run_steps_per_s"].items():
        for th, row in rows.items():
            for P, v in row.items():
                lines.append(
                    f"{prec:<16} {'1x' + th:<6} {P:>3} {v:17.2f} {result['ma_redq_run_steps_per_s'][prec][th][P]:8.2f} "
                    f"{result['ma_redq_cost_ratio'][prec][th][P]:7.2f}x {result['critic_run_updates_per_s'][prec][th][P]:21.1f}"
                    + (f" {products[prec][th][P]:14.1f}" if prec in products else "")
                )
    for split, precs in result.get("splits", {}).items():
        for prec, row in precs.items():
            for P, v in row.items():
                lines.append(f"{prec:<16} {split:<6} {P:>3} {v:17.2f}")
    if "matmul_peak_gflops" in result:
        gflop = result["critic_update_gflop"]
        lines.append(f"the limit: one critic update's products are {gflop:.3f} GFLOP; the machine's large-product peak")
        for dtype, row in result["matmul_peak_gflops"].items():
            for th, peak in row.items():
                measured = {
                    prec: rows[th] for prec, rows in result["critic_fraction_of_peak"].items() if prec.startswith(dtype)
                }
                shares = "; ".join(
                    f"{prec} P = {P}: {100 * f:.0f}%" for prec, row2 in measured.items() for P, f in row2.items()
                )
                lines.append(
                    f"  {dtype} on {th} thread(s): {peak:.1f} GFLOP/s, a ceiling of {peak / gflop:.0f} critic "
                    f"updates/s; the update reaches {shares}"
                )
    ref = ", ".join(f"{th} thread(s) {v:.1f}" for th, v in result["reference_critic_updates_per_s"].items())
    best = result["best"]
    lines.append(f"per-module reference (float32, one run): {ref} critic updates/s")
    lines.append(
        f"best: {best['run_steps_per_s']:.2f} REDQ run-steps/s ({best['processes_x_threads']} processes x threads, "
        f"{best['precision']}, P = {best['population']})"
    )
    return "\n".join(lines)


def _learner_bench_arguments(
    parser: argparse.ArgumentParser, what: str, threads: list[int], populations: list[int]
) -> None:
    """The arguments ``bench redq`` and ``bench parts`` share."""
    parser.add_argument("--repeats", type=int_at_least("--repeats", 1), default=3)
    parser.add_argument("--threads", type=int_at_least("--threads", 1), nargs="+", default=threads)
    parser.add_argument(
        "--population",
        type=int_at_least("--population", 1),
        nargs="+",
        default=populations,
        help="population sizes P (members trained in one process)",
    )
    parser.add_argument("--device", choices=["cpu", "cuda"], default="cpu")
    parser.add_argument("--num-users", type=int_at_least("--num-users", 1), default=15)
    parser.add_argument("--out", help=f"the JSON file (default: reports/bench/{what}_<time>.json)")
    parser.add_argument("--json", action="store_true", help="print the JSON instead of the table")


def add_bench_verbs(verbs: Any) -> None:
    bench = verbs.add_parser("bench", help="benchmarks that print their figures")
    bench_verbs = bench.add_subparsers(dest="what", metavar="WHAT")
    bench_verbs.required = True
    be = bench_verbs.add_parser(
        "env", help="steps/s of the single, parallel and vector envs, and of the TorchRL views (batched and wrapped)"
    )
    be.add_argument("--num-users", type=int_at_least("--num-users", 1), default=15)
    be.add_argument("--num-uavs", type=int_at_least("--num-uavs", 1), default=1)
    be.add_argument("--batch", type=int_at_least("--batch", 1), default=1024)
    be.add_argument("--repeats", type=int_at_least("--repeats", 1), default=5)
    be.add_argument("--steps", type=int_at_least("--steps", 1), default=5000, help="single-env steps per repeat")
    be.add_argument("--json", action="store_true")
    be.add_argument("--out", help="the JSON file (default: reports/bench/env_<time>.json)")
    be.set_defaults(func=_cmd_bench_env)
    br = bench_verbs.add_parser(
        "redq",
        help="critic run-updates/s and REDQ/MA-REDQ run-steps/s of populations, float32 "
        "and bfloat16, threads and processes x threads, against a per-module reference",
    )
    _learner_bench_arguments(br, "redq", threads=[1, 2], populations=[1, 2, 4, 8])
    br.add_argument("--updates", type=int_at_least("--updates", 1), default=100, help="critic updates per repeat")
    br.add_argument("--no-splits", action="store_true", help="skip the processes x threads splits of the cores")
    br.add_argument(
        "--compile",
        action="store_true",
        help="also time the modes float32+compile and bfloat16+compile (run.redq.compile: true)",
    )
    br.add_argument(
        "--modes",
        nargs="+",
        choices=list(MODES),
        help="the modes to time instead (default: float32 and bfloat16, and their +compile with --compile)",
    )
    br.set_defaults(func=_cmd_bench_redq)
    bp = bench_verbs.add_parser(
        "parts",
        help="where a REDQ and an MA-REDQ step's time goes: ms per step of the "
        "minibatch gather, the targets' next-action draw, the G critic updates and the actor step",
    )
    _learner_bench_arguments(bp, "parts", threads=[1], populations=[1, 8])
    bp.add_argument("--calls", type=int_at_least("--calls", 1), default=3, help="calls of each part per repeat")
    bp.add_argument(
        "--modes",
        nargs="+",
        choices=list(MODES),
        help="precisions, each optionally compiled (default: what run.redq.precision: auto gives here)",
    )
    bp.set_defaults(func=_cmd_bench_parts)
