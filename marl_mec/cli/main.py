"""The ``marl-mec`` parser and entry point: the ``scenario`` verbs here, the rest from ``verbs`` and ``bench``."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

from marl_mec import __version__
from marl_mec.cli.bench import add_bench_verbs
from marl_mec.cli.ecosystem import add_ecosystem_verbs
from marl_mec.cli.verbs import add_config_args, add_verbs, resolve_config_arg
from marl_mec.config import ConfigError, describe_fields, load_config
from marl_mec.training.memory import hold_memory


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
    print(
        f"{args.config}: ok (K = {cfg.scenario.num_users}, N = {cfg.scenario.num_slots}, scheme {cfg.scenario.scheme})"
    )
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

    add_bench_verbs(verbs)
    add_verbs(verbs)
    add_ecosystem_verbs(verbs)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    hold_memory()  # before any learner allocates: torch reads its huge-page setting at its first large tensor
    try:
        args = build_parser().parse_args(argv)  # the help texts read the study files: a broken one is an error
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
