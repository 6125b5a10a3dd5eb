"""The CLI verbs of runs and batches: ``train``, ``evaluate``, ``plot``, ``compare`` and ``reproduce`` (``scenario`` is in
``main``, ``bench`` in ``bench``)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from marl_mec.config import ConfigError, load_config


def int_at_least(name: str, lo: int):  # type: ignore[no-untyped-def]
    """An argparse type: an integer >= ``lo``, with an error naming the flag and the range."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}: expected an integer >= {lo}, got {text!r}") from None
        if value < lo:
            raise argparse.ArgumentTypeError(f"{name}: {value} is out of range; allowed [{lo}, inf)")
        return value

    return parse


def add_config_args(p: argparse.ArgumentParser, required: bool = False) -> None:
    """CONFIG, given either positionally or as ``--config CONFIG``, and the repeatable ``--set KEY=VALUE``."""
    what = "YAML config file (scenario and run settings)" + ("" if required else "; default: the paper's values")
    p.add_argument("config", nargs="?", default=None, help=what)
    p.add_argument("--config", dest="config_opt", default=None, metavar="CONFIG", help="the same, as an option")
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a setting, e.g. --set scenario.num_users=9 (repeatable)",
    )
    p.set_defaults(config_required=required)


def resolve_config_arg(args: argparse.Namespace) -> None:
    """Fold ``--config`` into ``args.config``; a usage error when it is given twice or is required and missing."""
    if not hasattr(args, "config_opt"):
        return
    if args.config_opt is not None:
        if args.config is not None:
            raise ConfigError("give the config once: either CONFIG or --config CONFIG")
        args.config = args.config_opt
    if args.config is None and args.config_required:
        raise ConfigError("CONFIG: a YAML config file is required (positionally or as --config CONFIG)")


def ensure_dir(path: Path, flag: str) -> Path:
    """``path`` created (with its parents), or a one-line ``ConfigError`` naming ``flag`` (exit 2)."""
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(
            f"{flag}: cannot create {str(path)!r} ({exc.strerror or exc}); choose a writable directory"
        ) from None
    return path


def holds_run(run_dir: Path) -> bool:
    """Whether a directory holds a run of any learner (every learner writes ``config.yaml`` first)."""
    return (run_dir / "config.yaml").is_file() or (run_dir / "checkpoints").is_dir()


def cmd_train(args: argparse.Namespace) -> int:
    from marl_mec.algos.base import TrainingInterrupted
    from marl_mec.algos.registry import algo_spec
    from marl_mec.training.checkpoint import CheckpointError
    from marl_mec.training.recorder import read_run_config
    from marl_mec.training.run import POPULATION_FILE, train, train_population

    overrides = list(args.overrides)
    for flag, key in (
        (args.total_steps, "run.total_steps"),
        (args.seed, "run.seed"),
        (args.device, "run.device"),
        (args.threads, "run.threads"),
    ):
        if flag is not None:
            overrides.append(f"{key}={flag}")
    if args.algo is not None:
        overrides.append(f"run.algo={args.algo}")
    if args.no_progress:
        overrides.append("run.progress=false")
    if args.seeds and args.seed is not None:
        raise ConfigError("--seeds: give either --seed S (one run) or --seeds S1 S2 ... (a population), not both")
    resume = Path(args.resume) if args.resume else None
    population = None  # (configs, run dirs, population dir) of a population
    if resume is not None:
        if args.config is not None:
            print("marl-mec: note: --resume uses the run's own config.yaml; CONFIG is ignored", file=sys.stderr)
        if (resume / "population" / POPULATION_FILE).is_file() or (resume / POPULATION_FILE).is_file():
            pop_dir = resume / "population" if (resume / "population").is_dir() else resume
            members = json.loads((pop_dir / POPULATION_FILE).read_text())["run_dirs"]
            cfgs = [read_run_config(d).with_overrides(overrides) if overrides else read_run_config(d) for d in members]
            population = (cfgs, [Path(d) for d in members], pop_dir)
            run_dir = resume
        else:
            run_dir = resume if resume.is_dir() else resume.parent.parent
            base = read_run_config(run_dir)
            cfg = base.with_overrides(overrides) if overrides else base
    else:
        cfg = load_config(args.config, overrides)
        default = f"{cfg.run.algo}_{cfg.scenario.scheme}_K{cfg.scenario.num_users}_seed{cfg.run.seed}"
        if args.seeds:
            default = (
                f"{cfg.run.algo}_{cfg.scenario.scheme}_K{cfg.scenario.num_users}_seeds{'-'.join(map(str, args.seeds))}"
            )
        run_dir = Path(args.run_dir) if args.run_dir else Path("runs") / default
        if holds_run(run_dir) or (run_dir / "population").is_dir():
            raise ConfigError(
                f"--run-dir: {run_dir} already holds a run; continue it with --resume {run_dir} or pick another --run-dir"
            )
        ensure_dir(run_dir, "--run-dir")
        if args.seeds:
            cfgs = [cfg.with_overrides([f"run.seed={s}"]) for s in args.seeds]
            if algo_spec(cfg.run.algo).kind == "off_policy":
                population = (cfgs, [run_dir / f"seed_{s}" for s in args.seeds], run_dir / "population")
    try:
        if population is not None:
            cfgs, dirs, pop_dir = population
            summaries = train_population(cfgs, dirs, pop_dir, resume=resume is not None)
        elif args.seeds and resume is None:  # learners with their own loop: one run after another
            summaries = [train(c, run_dir / f"seed_{c.run.seed}") for c in cfgs]
        else:
            summaries = [train(cfg, run_dir, resume=resume)]
    except CheckpointError as exc:
        raise ConfigError(f"--resume: {exc}") from None
    except TrainingInterrupted as exc:
        print(f"marl-mec: {exc}", file=sys.stderr)
        return 128 + exc.signum
    print(json.dumps(summaries[0] if len(summaries) == 1 else summaries, indent=2))
    if len(summaries) == 1 and args.baselines and "energy_J_mean" in summaries[0]:
        print_baselines(cfg, summaries[0], run_dir)
    print(f"run written to {run_dir} (tensorboard --logdir {run_dir})", file=sys.stderr)
    return 0


def print_baselines(cfg: Any, summary: dict[str, Any], run_dir: Path) -> None:
    """The trained policy's energy beside uniform random and the optimisation reference on the same evaluation
    seeds (what the number means); also written to ``baselines.json``."""
    from marl_mec.evaluation.evaluate import optimisation_reference, random_reference

    rows = {cfg.run.algo: summary, "uniform random": random_reference(cfg)}
    if not cfg.scenario.randomize_layout and cfg.run.algo != "reference":
        rows["reference (optimisation)"] = optimisation_reference(cfg)
    ref = rows.get("reference (optimisation)", summary if cfg.run.algo == "reference" else None)
    table = {}
    print(f"\nenergy per episode on the {cfg.run.eval_episodes} evaluation seeds (mean ± 95% interval over episodes):")
    for name, s in rows.items():
        ratio = s["energy_J_mean"] / ref["energy_J_mean"] if ref else float("nan")
        table[name] = {
            "energy_J_mean": s["energy_J_mean"],
            "energy_J_ci95": s["energy_J_ci95"],
            "deadline_violation_rate": s["deadline_violation_rate_mean"],
            "outage_rate": s["outage_rate_mean"],
            "ratio_to_reference": ratio,
        }
        print(
            f"  {name:<26} {s['energy_J_mean']:7.2f} ± {s['energy_J_ci95']:.2f} J   {ratio:5.2f}x reference   "
            f"deadline misses {100 * s['deadline_violation_rate_mean']:.1f}%"
        )
    (run_dir / "baselines.json").write_text(json.dumps(table, indent=2) + "\n")


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from marl_mec.algos.policy import RandomPolicy
    from marl_mec.evaluation.evaluate import evaluate_policy, policy_from_file, summarise
    from marl_mec.training.checkpoint import CheckpointError, load_policy_file
    from marl_mec.training.recorder import read_run_config
    from marl_mec.training.run import make_env

    run_dir = Path(args.run_dir)
    cfg = read_run_config(run_dir)
    overrides = list(args.overrides)
    if args.scheme:
        overrides.append(f"scenario.scheme={args.scheme}")
    if args.jitter is not None:
        overrides.append(f"scenario.jitter_std_m={args.jitter}")
    cfg = cfg.with_overrides(overrides) if overrides else cfg
    actor_path = run_dir / "actor.pt"
    env = make_env(cfg)
    try:
        saved = load_policy_file(actor_path)
        trained = policy_from_file(saved, env)
    except CheckpointError as exc:
        raise ConfigError(str(exc)) from None
    except (RuntimeError, KeyError, TypeError, ValueError) as exc:  # weights or spec of other shapes than described
        raise ConfigError(f"{str(actor_path)!r} does not fit the run's config: {str(exc).splitlines()[0]}") from None
    policy = trained if args.policy == "actor" else RandomPolicy(env.action_space, seed=0)
    episodes = args.episodes or cfg.run.eval_episodes
    seeds = [cfg.run.eval_seed + i for i in range(episodes)]
    rows = evaluate_policy(lambda: make_env(cfg), policy, seeds)
    summary = {  # (no path: the file sits in the run directory it describes)
        "policy": args.policy,
        "scheme": cfg.scenario.scheme,
        "jitter_std_m": cfg.scenario.jitter_std_m,
    } | summarise(rows)
    prefix = "evaluate" if args.policy == "actor" else "evaluate_random"
    name = args.out or f"{prefix}_{cfg.scenario.scheme}_eps{cfg.scenario.jitter_std_m:g}"
    (run_dir / f"{name}.json").write_text(json.dumps({"summary": summary, "episodes": rows}, indent=2) + "\n")
    keys = sorted({k for r in rows for k in r})
    lines = [",".join(keys)] + [",".join(str(r.get(k, "")) for k in keys) for r in rows]
    (run_dir / f"{name}.csv").write_text("\n".join(lines) + "\n")
    print(json.dumps(summary, indent=2))
    return 0


def _cmd_plot(args: argparse.Namespace) -> int:
    from marl_mec.studies.plots import plot_run

    run_dir = Path(args.run_dir)
    if not (run_dir / "eval.csv").is_file():
        raise ConfigError(f"{run_dir}: no eval.csv; is this a run directory?")
    for path in plot_run(run_dir):
        print(path)
    return 0


def add_batch_args(p: argparse.ArgumentParser) -> None:
    """The options of every batch of runs (``compare``, ``reproduce``): populations, superseding and the plan."""
    p.add_argument(
        "--plan",
        action="store_true",
        help="train nothing: print every run the batch would train, reuse or resume, how they would be "
        "packed into populations, and the projected core-hours from a short measurement on this "
        "machine; exit 0",
    )
    p.add_argument(
        "--population",
        type=int_at_least("--population", 1),
        default=None,
        help="same-shaped REDQ-family runs trained together per process (default: enough to keep every "
        "worker busy, at most 8; 1: none)",
    )
    p.add_argument(
        "--supersede",
        action="store_true",
        help="move runs made with other settings aside (OUT/superseded/<time>/) and run them again, "
        "instead of refusing",
    )


def add_run_output_args(p: argparse.ArgumentParser) -> None:
    """``--no-progress`` and ``--no-baselines`` of a verb that trains one run (``train``, ``benchmarl``)."""
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--no-baselines",
        dest="baselines",
        action="store_false",
        help="skip evaluating uniform random and the optimisation reference beside the trained policy",
    )


def add_verbs(verbs: Any) -> None:
    tr = verbs.add_parser("train", help="train a learner; writes a run directory (TensorBoard, CSV, checkpoints)")
    add_config_args(tr)
    from marl_mec.algos.registry import ALGOS

    tr.add_argument(
        "--algo", choices=list(ALGOS), default=None, help="; ".join(f"{a.name}: {a.doc}" for a in ALGOS.values())
    )
    tr.add_argument("--total-steps", type=int_at_least("--total-steps", 1), default=None)
    tr.add_argument("--seed", type=int_at_least("--seed", 0), default=None)
    tr.add_argument(
        "--seeds",
        type=int_at_least("--seeds", 0),
        nargs="+",
        default=None,
        metavar="S",
        help="a population: one run per seed in RUN_DIR/seed_S, trained together in one process (redq, "
        "ma-redq; the other learners run one after another), checkpoints in RUN_DIR/population",
    )
    tr.add_argument("--device", choices=["cpu", "cuda", "auto"], default=None)
    tr.add_argument("--threads", type=int_at_least("--threads", 0), default=None)
    tr.add_argument("--run-dir", default=None, help="default runs/{algo}_{scheme}_K{K}_seed{seed}")
    tr.add_argument(
        "--resume",
        default=None,
        metavar="RUN_DIR",
        help="continue a run (or a population's RUN_DIR) from its latest checkpoint",
    )
    add_run_output_args(tr)
    tr.set_defaults(func=cmd_train)

    ev = verbs.add_parser("evaluate", help="re-evaluate a trained run, optionally under another scheme or jitter")
    ev.add_argument("run_dir")
    ev.add_argument("--episodes", type=int_at_least("--episodes", 1), default=None)
    ev.add_argument("--scheme", default=None, help="evaluate under another scheme, e.g. no_compression (gamma = 1)")
    ev.add_argument("--jitter", type=float, default=None, help="scenario.jitter_std_m for the evaluation")
    ev.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    ev.add_argument(
        "--policy",
        choices=["actor", "random"],
        default="actor",
        help="the run's trained actor, or uniform random actions as a reference",
    )
    ev.add_argument("--out", default=None, help="file stem inside the run dir")
    ev.set_defaults(func=_cmd_evaluate)

    from marl_mec.studies import files

    cf = verbs.add_parser("compare", help="compare learners side by side: " + files.describe("comparisons"))
    cf.add_argument(
        "what",
        nargs="+",
        metavar="WHAT",
        help=f"one or more of {', '.join(files.names('comparisons'))} (configs/studies/comparisons/) or "
        "paths to comparison files; several are one batch (shared runs trained once)",
    )
    cf.add_argument(
        "--profile",
        default="smoke",
        help="a profile of configs/studies/profiles/ or a path to one (default smoke): " + files.describe("profiles"),
    )
    cf.add_argument("--seeds", type=int_at_least("--seeds", 2), default=None, help="training seeds per variant")
    cf.add_argument(
        "--out",
        default=None,
        help="default runs/compare_{what}_{profile}; finished runs are reused, interrupted ones resumed",
    )
    cf.add_argument(
        "--workers", type=int_at_least("--workers", 1), default=None, help="parallel processes (default: cores)"
    )
    add_batch_args(cf)
    cf.add_argument(
        "--no-train",
        dest="train",
        action="store_false",
        help="train nothing: the tables and figures of the runs finished so far (the others marked missing)",
    )
    cf.add_argument("--config", default=None, help="base config for the scenario (default: the paper's)")
    cf.add_argument(
        "--only",
        nargs="+",
        default=None,
        metavar="VARIANT",
        help="train these variants alone (a batch in stages); the tables still hold every variant, missing ones marked",
    )
    cf.set_defaults(func=_cmd_compare)

    from marl_mec.studies.jobs import BACKENDS

    rp = verbs.add_parser(
        "reproduce",
        help="the paper's figures with their numbers (PNG, PDF, CSV, headline.md), resumable, on a local pool or Ray",
    )
    rp.add_argument(
        "what",
        metavar="WHAT",
        help=f"a figure of the paper (configs/studies/figures/: {files.describe('figures')}), a path to a "
        "figure file, all (every named figure), or uavs: energy against the number of UAVs (the "
        "extension, not part of all)",
    )
    rp.add_argument(
        "--profile",
        default="smoke",
        help="a profile of configs/studies/profiles/ or a path to one (default smoke): " + files.describe("profiles"),
    )
    rp.add_argument("--seeds", type=int_at_least("--seeds", 2), default=None, help="training seeds per point")
    rp.add_argument("--out", default=None, help="default runs/reproduce_{profile}; finished runs in it are reused")
    rp.add_argument(
        "--workers",
        type=int_at_least("--workers", 1),
        default=None,
        help="local backend: parallel runs (default: cores)",
    )
    rp.add_argument(
        "--backend",
        choices=list(BACKENDS),
        default="local",
        help="local: a process pool, one torch thread a run; ray: Ray Tune trials (pip install 'marl-mec[sweep]')",
    )
    rp.add_argument("--ray-address", default=None, help="backend ray: a cluster's address (default: a local Ray)")
    rp.add_argument(
        "--only",
        nargs="+",
        default=None,
        metavar="METHOD",
        help="train the points of these methods alone (configs/studies/methods.yaml; a campaign in stages, e.g. "
        "ppo a2c reference first); the figures and headline.md hold every point, unfinished ones marked missing",
    )
    add_batch_args(rp)
    rp.add_argument(
        "--no-train",
        dest="train",
        action="store_false",
        help="train nothing: the figures, CSVs and headline.md of the runs finished so far (the others marked missing)",
    )
    rp.set_defaults(func=_cmd_reproduce)

    pl = verbs.add_parser("plot", help="figures of a run (PNG and PDF): the evaluation curve with reference lines")
    pl.add_argument("run_dir")
    pl.set_defaults(func=_cmd_plot)


def _cmd_compare(args: argparse.Namespace) -> int:
    from marl_mec.studies import files
    from marl_mec.studies.compare import compare

    what = list(dict.fromkeys(args.what))
    for name in what:  # every study file is checked before anything is written
        files.comparison(name)
    files.section(files.profile(args.profile), "compare", args.profile)
    stems = [files.stem(w) for w in what]
    out = Path(args.out or f"runs/compare_{'_'.join(stems)}_{files.stem(args.profile)}")
    if args.plan:
        from marl_mec.studies.compare import compare_jobs, only_jobs

        jobs, dirs = compare_jobs(what, args.profile, args.seeds, out, args.config)
        return _print_plan(
            [(f"compare {' '.join(stems)} ({files.stem(args.profile)})", only_jobs(what, jobs, dirs, args.only))],
            out,
            args,
        )
    ensure_dir(out, "--out")
    result = compare(
        what,
        args.profile,
        seeds=args.seeds,
        out=out,
        workers=args.workers,
        base=args.config,
        population=args.population,
        supersede=args.supersede,
        train=args.train,
        only=args.only,
    )
    for name in stems:
        print((out if len(what) == 1 else out / name).joinpath("table.md").read_text())
    where = "" if len(what) == 1 else " (one folder per comparison)"
    print(f"figures and tables in {out}{where}: curves.png/.pdf, table.csv, orderings.csv, table.md", file=sys.stderr)
    return _report_failed(result["failed"])


def _print_plan(batches: list[tuple[str, list[Any]]], out: Path, args: argparse.Namespace) -> int:
    """``--plan``: each batch's runs, units and projected cost (``marl_mec.studies.plan``); nothing is trained or
    written."""
    from marl_mec.studies.plan import StepCosts, format_plan, format_total, plan_batch

    costs = StepCosts()
    results = []
    for title, jobs in batches:
        result = plan_batch(jobs, out, args.workers, args.population, costs)
        results.append(result)
        print(format_plan(title, result, out))
    print(format_total(results))
    return 0


def _report_failed(failed: list[str]) -> int:
    """Exit status 1, naming the runs, when any run failed twice (their rows are marked missing); else 0."""
    if not failed:
        return 0
    print(f"marl-mec: {len(failed)} run(s) failed twice and are missing from the tables:", file=sys.stderr)
    for d in failed:
        print(f"  {d}", file=sys.stderr)
    return 1


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from marl_mec.studies import files

    if args.ray_address is not None and args.backend != "ray":
        raise ConfigError("--ray-address: only with --backend ray")
    files.section(files.profile(args.profile), "uavs" if args.what == "uavs" else "reproduce", args.profile)
    if args.what not in ("uavs", "all"):
        files.figure(args.what)  # checked before anything is written
    if args.what == "uavs" and args.only:
        raise ConfigError("--only: not with uavs (its methods are the profile's uavs.methods)")
    out = Path(args.out or f"runs/reproduce_{files.stem(args.profile)}")
    if args.only:
        from marl_mec.studies.paper import paper_batch

        paper_batch(args.what, args.profile, args.seeds, out, args.only)  # the names checked before anything is written
    if args.plan:
        if args.what == "uavs":
            from marl_mec.studies.uavs import uav_jobs

            batches = [("uavs", uav_jobs(args.profile, args.seeds, out))]
        else:
            from marl_mec.studies.paper import paper_plan_jobs

            batches = paper_plan_jobs(args.what, args.profile, args.seeds, out, args.only)
        return _print_plan(
            [(f"reproduce {args.what} ({files.stem(args.profile)}): {name}", jobs) for name, jobs in batches], out, args
        )
    ensure_dir(out, "--out")
    batch = {
        "seeds": args.seeds,
        "out": out,
        "workers": args.workers,
        "backend": args.backend,
        "ray_address": args.ray_address,
        "population": args.population,
        "supersede": args.supersede,
    }
    if args.what == "uavs":
        from marl_mec.evaluation.significance import seed_count
        from marl_mec.studies.uavs import reproduce_uavs

        result = reproduce_uavs(args.profile, train=args.train, **batch)
        for r in result["rows"]:
            print(
                f"{r['method']:<8} M = {r['num_uavs']}  {r['energy_J_mean']:8.3f} J [{r['energy_J_ci_lo']:.3f}, "
                f"{r['energy_J_ci_hi']:.3f}], {seed_count(r['seeds'])}  deadline violations "
                f"{100 * r['deadline_violation_rate']:.1f}%  outage {100 * r['outage_rate']:.1f}%"
            )
        print(f"uavs.csv, uavs.png, uavs.pdf in {out}", file=sys.stderr)
        return _report_failed(result["failed"])
    from marl_mec.studies.paper import reproduce_paper

    result = reproduce_paper(args.what, args.profile, only=args.only, train=args.train, **batch)
    print(result["headline"])
    sweep_csv = ", sweep.csv" if result["swept"] else ""  # the sweep runs only when training
    print(f"figures (PNG, PDF), their CSVs{sweep_csv} and headline.md in {out}", file=sys.stderr)
    return _report_failed(result["failed"])
