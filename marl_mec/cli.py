"""The ``marl-mec`` command line: thin verbs that parse, load the config and call the library."""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from marl_mec import __version__
from marl_mec.config import ConfigError, describe_fields, load_config
from marl_mec.experiments.cli_verbs import add_bench_verbs, add_config_args, add_verbs, int_at_least, resolve_config_arg


class UsageError(Exception):
    """A user error: printed as one line, exit status 2, no traceback."""


def _cmd_scenario_show(args: argparse.Namespace) -> int:
    cfg = load_config(args.config, args.overrides)
    rows = describe_fields(cfg.scenario, "scenario.") + describe_fields(cfg.run, "run.")
    if args.json:
        print(json.dumps({name: value for name, value, *_ in rows}, indent=2))
        return 0
    w_name = max(len(r[0]) for r in rows)
    w_val = min(max(len(json.dumps(r[1])) for r in rows), 28)
    w_unit = max(len(r[2]) for r in rows)
    print(f"{'parameter':<{w_name}}  {'value':<{w_val}}  {'unit':<{w_unit}}  allowed / description")
    for name, value, unit, rng, doc in rows:
        text = json.dumps(value)
        extra = "  ".join(x for x in (rng, doc) if x)
        print(f"{name:<{w_name}}  {text:<{w_val}}  {unit:<{w_unit}}  {extra}")
    s = cfg.scenario
    print(
        f"\nderived: B_k = {s.user_bandwidth_hz:.4g} Hz, N0 = {s.noise_psd_w_per_hz:.4g} W/Hz, "
        f"beta0 = {s.channel_gain_ref:.3g}, v_max*delta = {s.max_step_m:g} m, horizon = {s.num_slots * s.slot_s:g} s"
    )
    return 0


def _cmd_scenario_check(args: argparse.Namespace) -> int:
    cfg = load_config(args.config, args.overrides)
    print(f"{args.config}: ok (K = {cfg.scenario.num_users}, N = {cfg.scenario.num_slots}, scheme {cfg.scenario.scheme})")
    return 0


def _cmd_bench_env(args: argparse.Namespace) -> int:
    from marl_mec.experiments.bench import bench_env, machine
    from marl_mec.experiments.cli_verbs import ensure_dir

    out = Path(args.out) if args.out else Path("reports") / "bench" / f"env_{time.strftime('%Y%m%d-%H%M%S')}.json"
    ensure_dir(out.parent, "--out")
    result = bench_env(num_users=args.num_users, batch=args.batch, repeats=args.repeats, steps=args.steps,
                       num_uavs=args.num_uavs)  # fmt: skip
    out.write_text(json.dumps(result | {"machine": machine()}, indent=2) + "\n")
    print(f"written to {out}", file=sys.stderr)
    if args.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k:<28} {v:,.0f}" if isinstance(v, float) else f"{k:<28} {v}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="marl-mec", description="UAV-assisted MEC with compression and jitter")
    parser.add_argument("--version", action="version", version=f"marl-mec {__version__}")
    verbs = parser.add_subparsers(dest="verb", metavar="VERB")
    verbs.required = True

    scen = verbs.add_parser("scenario", help="show or check a scenario config")
    scen_verbs = scen.add_subparsers(dest="action", metavar="ACTION")
    scen_verbs.required = True
    show = scen_verbs.add_parser("show", help="print the resolved parameter table with units")
    add_config_args(show)
    show.add_argument("--json", action="store_true", help="print the resolved values as JSON")
    show.set_defaults(func=_cmd_scenario_show)
    check = scen_verbs.add_parser("check", help="validate a config; exit 0 if valid, 2 with the reason if not")
    add_config_args(check, required=True)
    check.set_defaults(func=_cmd_scenario_check)

    bench = verbs.add_parser("bench", help="benchmarks that print their figures")
    bench_verbs = bench.add_subparsers(dest="what", metavar="WHAT")
    bench_verbs.required = True
    be = bench_verbs.add_parser("env", help="steps/s of the single, parallel and vector envs")
    be.add_argument("--num-users", type=int_at_least("--num-users", 1), default=15)
    be.add_argument("--num-uavs", type=int_at_least("--num-uavs", 1), default=1)
    be.add_argument("--batch", type=int_at_least("--batch", 1), default=1024)
    be.add_argument("--repeats", type=int_at_least("--repeats", 1), default=5)
    be.add_argument("--steps", type=int_at_least("--steps", 1), default=5000, help="single-env steps per repeat")
    be.add_argument("--json", action="store_true")
    be.add_argument("--out", help="the JSON file (default: reports/bench/env_<time>.json)")
    be.set_defaults(func=_cmd_bench_env)
    add_bench_verbs(bench_verbs)
    add_verbs(verbs)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        resolve_config_arg(args)
        return int(args.func(args))
    except (ConfigError, UsageError) as exc:
        print(f"marl-mec: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into `head`
        sys.stderr.close()
        return 0
    except KeyboardInterrupt:
        print("marl-mec: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
