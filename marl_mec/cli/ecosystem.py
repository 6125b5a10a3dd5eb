"""The CLI verbs that meet other tools: ``benchmarl`` (a BenchMARL learner on a task of the family ``marl_mec``, into
a run directory of this project's shape) and ``export`` (run directories in marl-eval's JSON)."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from marl_mec.cli.verbs import add_run_output_args, cmd_train, int_at_least


def _cmd_benchmarl(args: argparse.Namespace) -> int:
    from marl_mec.algos.benchmarl import require_benchmarl

    require_benchmarl()
    from marl_mec.algos.benchmarl.task import task_config

    task = task_config(args.task)
    train = argparse.Namespace(
        config=args.config,
        # the task's scenario first, then --set: a user's override wins over the task's
        overrides=[f"scenario.{k}={json.dumps(v)}" for k, v in task.items()] + list(args.overrides),
        algo=f"benchmarl-{args.algorithm}",
        total_steps=args.frames,
        seed=args.seed,
        device=None,
        threads=args.threads,
        no_progress=args.no_progress,
        seeds=None,
        resume=None,
        run_dir=args.run_dir,
        baselines=args.baselines,
    )
    return cmd_train(train)


def _cmd_export(args: argparse.Namespace) -> int:
    from marl_mec.studies.export import export_marl_eval

    data = export_marl_eval(args.run_dirs, args.out)
    runs = sum(len(seeds) for tasks in data.values() for algos in tasks.values() for seeds in algos.values())
    print(
        f"{runs} run(s) written to {args.out} (marl-eval's JSON: environment/task/algorithm/seed/step)", file=sys.stderr
    )
    return 0


def add_ecosystem_verbs(verbs: Any) -> None:
    from marl_mec.algos.registry import BENCHMARL

    bm = verbs.add_parser(
        "benchmarl",
        help="train a BenchMARL learner on a task of the family marl_mec (pip install -e '.[benchmarl]'); writes a "
        "run directory evaluated on the shared seeds, like train",
    )
    bm.add_argument(
        "--algorithm", required=True, choices=list(BENCHMARL), help="; ".join(f"{k}: {v}" for k, v in BENCHMARL.items())
    )
    bm.add_argument(
        "--task",
        default="paper",
        help="a task of configs/benchmarl/ (paper, users_9, uavs_2) or a YAML file of scenario fields (default paper)",
    )
    bm.add_argument(
        "--frames",
        type=int_at_least("--frames", 1),
        default=None,
        help="environment steps (run.total_steps; a whole number of run.benchmarl.frames_per_batch = 4000 batches)",
    )
    bm.add_argument("--seed", type=int_at_least("--seed", 0), default=None)
    bm.add_argument("--run-dir", default=None, help="default runs/benchmarl-{algorithm}_{scheme}_K{K}_seed{seed}")
    bm.add_argument("--config", default=None, help="YAML config of the run settings (default: the paper's)")
    bm.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a setting, e.g. --set run.benchmarl.lr=0.0003 (repeatable)",
    )
    bm.add_argument("--threads", type=int_at_least("--threads", 0), default=None)
    add_run_output_args(bm)
    bm.set_defaults(func=_cmd_benchmarl)

    ex = verbs.add_parser("export", help="run directories in another tool's format")
    formats = ex.add_subparsers(dest="format", metavar="FORMAT")
    formats.required = True
    me = formats.add_parser(
        "marl-eval",
        help="marl-eval's JSON (environment/task/algorithm/seed/step/metrics), as BenchMARL writes it, from runs",
    )
    me.add_argument("run_dirs", nargs="+", metavar="RUN_DIR", help="run directories with an eval.csv")
    me.add_argument("--out", required=True, metavar="FILE.json")
    me.set_defaults(func=_cmd_export)
