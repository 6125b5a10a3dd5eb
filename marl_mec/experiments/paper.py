"""``marl-mec reproduce {convergence | users | jitter | task-size | trajectory | all}``: the paper's figures
as PNG and PDF, each with its CSV (mean and 95% bootstrap interval over training seeds), and ``headline.md``:
the paper's headline percentages beside ours, and every learner's energy as a ratio to the optimisation reference.

Every figure is a set of points (a method in a scenario: K users, jitter eps0, task sizes), each trained for S
seeds; points that several figures share (REDQ at the paper's defaults) are trained once. Before them, a small
sweep picks PPO's and A2C's learning rate and rollout length per profile on validation seeds (``sweep.csv``), so
that the baselines are tuned, not strawmen. Runs already finished in ``--out`` are reused; the batch runs on a
local process pool or as Ray Tune trials (``marl_mec.experiments.jobs``).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from marl_mec.config import load_config
from marl_mec.experiments import significance
from marl_mec.experiments.jobs import (
    Job,
    error_bars,
    over_seeds,
    per_seed,
    reference_row,
    run_jobs,
    summaries,
    write_csv,
)

FIGURES = ("convergence", "users", "jitter", "task-size", "trajectory")

# Each method is a learner trained on a scheme (docs/model.md#schemes): the paper's comparisons are schemes, not code.
METHODS: dict[str, tuple[str, str, str]] = {  # name: (algo, scheme, label)
    "redq": ("redq", "robust", "REDQ (proposed)"),
    "ppo": ("ppo", "robust", "PPO"),
    "a2c": ("a2c", "robust", "A2C"),
    "random_move": ("redq", "random_move", "random move"),
    "no_compression": ("redq", "no_compression", "without compression"),
    "untreated": ("redq", "untreated", "untreated jitter"),
    "conventional": ("redq", "conventional", "conventional (no jitter)"),
    "reference": ("reference", "robust", "optimisation reference"),
}
SB3 = ("ppo", "a2c")

# The validation seeds of the sweep: never the evaluation seeds (10,000 + i) of the figures.
SWEEP_EVAL_SEED = 20_000
SWEEP_SEED_OFFSET = 100
SWEEP_GRID: dict[str, dict[str, tuple[float | int, ...]]] = {
    "ppo": {"learning_rate": (3e-4, 1e-3, 3e-3), "n_steps": (16, 64, 256)},
    "a2c": {"learning_rate": (3e-4, 7e-4, 3e-3), "n_steps": (5, 20, 80)},
}

_FAST = ["run.checkpoint_every=100000", "run.log_every=50"]
PROFILES: dict[str, dict[str, Any]] = {
    "smoke": {  # CI: the plumbing in a few minutes, tiny budgets on a small scenario
        "seeds": 2, "default_users": 3, "users": (3, 4), "jitters": (0.5, 5.0),
        "tasks": ((1.0e6, 1.25e6), (1.5e6, 1.75e6)), "sweep_seeds": 1,
        "sweep_grid": {"ppo": {"learning_rate": (3e-4, 3e-3), "n_steps": (16,)},
                       "a2c": {"learning_rate": (7e-4,), "n_steps": (5, 20)}},
        "common": ["scenario.num_slots=8", "run.total_steps=160", "run.eval_every=80", "run.eval_episodes=2", *_FAST],
        "redq": ["redq.random_steps=60", "redq.utd_ratio=1", "redq.batch_size=32", "redq.hidden_sizes=32",
                 "redq.num_critics=3", "redq.buffer_size=500"],
        "ppo": ["ppo.batch_size=32", "ppo.n_epochs=2", "ppo.hidden_sizes=32", "ppo.copies=2"],
        "a2c": ["a2c.hidden_sizes=32", "a2c.copies=2"],
        "reference": ["reference.gamma_points=21", "reference.cpu_units=12", "reference.move_points=3"],
    },
    "quick": {  # the paper's grids on a 2-core machine in about an hour: 3 seeds, 4,000 steps, REDQ at G = 2
        "seeds": 3, "default_users": 15, "users": (9, 11, 13, 15, 17), "jitters": (0.5, 1.0, 2.0, 3.0, 4.0, 5.0),
        "tasks": ((1.0e6, 1.25e6), (1.25e6, 1.5e6), (1.5e6, 1.75e6), (1.75e6, 2.0e6), (2.0e6, 2.25e6)),
        "sweep_seeds": 2, "sweep_grid": SWEEP_GRID,
        "common": ["run.total_steps=4000", "run.eval_every=1000", "run.eval_episodes=5", "run.checkpoint_every=2000",
                   "run.log_every=500"],
        "redq": ["redq.random_steps=1000", "redq.utd_ratio=2"],
        "ppo": [], "a2c": [], "reference": [],
    },
    "converged": {  # every learner 20,000 steps (REDQ's curve is flat from about 16k), G = 20, 5 seeds: the paper's grids
        "seeds": 5, "default_users": 15, "users": (9, 11, 13, 15, 17), "jitters": (0.5, 1.0, 2.0, 3.0, 4.0, 5.0),
        "tasks": ((1.0e6, 1.25e6), (1.25e6, 1.5e6), (1.5e6, 1.75e6), (1.75e6, 2.0e6), (2.0e6, 2.25e6)),
        "sweep_seeds": 2, "sweep_grid": SWEEP_GRID,
        "common": ["run.total_steps=20000", "run.eval_every=2000", "run.eval_episodes=10", "run.checkpoint_every=2000",
                   "run.log_every=500"],
        "redq": [], "ppo": [], "a2c": [], "reference": [],
    },
    "paper": {  # the paper's budgets (40,000 steps, G = 20, 5 seeds): a cluster (--backend ray) or a GPU
        "seeds": 5, "default_users": 15, "users": (9, 11, 13, 15, 17), "jitters": (0.5, 1.0, 2.0, 3.0, 4.0, 5.0),
        "tasks": ((1.0e6, 1.25e6), (1.25e6, 1.5e6), (1.5e6, 1.75e6), (1.75e6, 2.0e6), (2.0e6, 2.25e6)),
        "sweep_seeds": 2, "sweep_grid": SWEEP_GRID,
        "common": ["run.total_steps=40000", "run.eval_every=2000", "run.eval_episodes=10"],
        "redq": [], "ppo": [], "a2c": [], "reference": [],
    },
}  # fmt: skip
DEFAULT_JITTER = 2.0


@dataclass(frozen=True)
class Point:
    """One method in one scenario; ``task`` None is the scenario's default task sizes."""

    method: str
    users: int
    jitter: float = DEFAULT_JITTER
    task: tuple[float, float] | None = None

    @property
    def name(self) -> str:
        d = "default" if self.task is None else f"{self.task[0] / 1e6:g}-{self.task[1] / 1e6:g}"
        return f"{self.method}_K{self.users}_eps{self.jitter:g}_D{d}"

    def reference(self) -> Point:
        """The optimisation reference in this point's scenario, on the paper's (robust) problem."""
        return Point("reference", self.users, self.jitter, self.task)

    def overrides(self, profile: str, seed: int, tuned: dict[str, list[str]]) -> list[str]:
        p = PROFILES[profile]
        algo, scheme, _ = METHODS[self.method]
        task = [] if self.task is None else [f"scenario.task_bits_range=[{self.task[0]!r}, {self.task[1]!r}]"]
        return [f"scenario.num_users={self.users}", f"scenario.jitter_std_m={self.jitter!r}", *task,
                f"scenario.scheme={scheme}", *p["common"], *p[algo], *tuned.get(algo, []), f"run.algo={algo}",
                f"run.seed={seed}"]  # fmt: skip


class Batch:
    """The runs of a reproduction in ``out``: jobs by point and seed, and their results."""

    def __init__(self, profile: str, seeds: int | None, out: Path, tuned: dict[str, list[str]]) -> None:
        self.profile, self.out, self.tuned = profile, out, tuned
        self.seeds = seeds or PROFILES[profile]["seeds"]

    def n_seeds(self, point: Point) -> int:
        return 1 if point.method == "reference" else self.seeds  # the reference does not learn: one run

    def run_dir(self, point: Point, seed: int) -> Path:
        return self.out / "runs" / f"{point.name}_seed{seed}"

    def jobs(self, points: Sequence[Point]) -> list[Job]:
        seen: dict[str, Job] = {}
        for pt in points:
            for s in range(self.n_seeds(pt)):
                job = Job(str(self.run_dir(pt, s)), tuple(pt.overrides(self.profile, s, self.tuned)))
                seen.setdefault(job.run_dir, job)
        return list(seen.values())

    def row(self, point: Point) -> dict[str, Any]:
        """The point's final evaluation over its seeds, with its ratio to the reference of its scenario."""
        r = over_seeds(summaries([self.run_dir(point, s) for s in range(self.n_seeds(point))]), self.n_seeds(point))
        ref = over_seeds(summaries([self.run_dir(point.reference(), 0)]))
        task = "default" if point.task is None else f"[{point.task[0] / 1e6:g}, {point.task[1] / 1e6:g}]"
        return {"method": point.method, "users": point.users, "jitter_m": point.jitter, "task_Mbit": task} | r | {
            "reference_energy_J": ref["energy_J_mean"], "ratio_to_reference": r["energy_J_mean"] / ref["energy_J_mean"]}

    def curves(self, point: Point) -> list[dict[str, Any]]:
        """Evaluation energy against environment steps, mean and 95% bootstrap interval over the seeds."""
        from marl_mec.experiments.train import read_eval_csv

        runs = [read_eval_csv(self.run_dir(point, s) / "eval.csv") for s in range(self.n_seeds(point))
                if (self.run_dir(point, s) / "summary.json").is_file()]  # fmt: skip
        if not runs:
            return []
        rows = []
        for j, first in enumerate(runs[0]):
            st = significance.point([run[j]["energy_J_mean"] for run in runs if j < len(run)])
            rows.append({"method": point.method, "step": int(first["step"]), "energy_J_mean": st["mean"],
                         "energy_J_ci_lo": st["ci_lo"], "energy_J_ci_hi": st["ci_hi"], "seeds": len(runs)})  # fmt: skip
        return rows


# ---------------------------------------------------------------------------------------------- points
def figure_points(figure: str, profile: str) -> list[Point]:
    p = PROFILES[profile]
    k0 = p["default_users"]
    if figure == "convergence":
        return [Point(m, k0) for m in ("redq", "ppo", "a2c")]
    if figure == "users":
        return [Point(m, k) for k in p["users"] for m in ("redq", "ppo", "a2c", "random_move", "no_compression")]
    if figure == "jitter":
        return [Point(m, k0, eps) for eps in p["jitters"] for m in ("redq", "untreated")]
    if figure == "task-size":
        return [Point(m, k0, DEFAULT_JITTER, d) for d in p["tasks"]
                for m in ("redq", "ppo", "a2c", "random_move", "conventional")]  # fmt: skip
    if figure == "trajectory":
        return [Point(m, k0) for m in ("redq", "conventional")]
    raise ValueError(f"figure: {figure!r} is not one of {', '.join(FIGURES)}")


def with_references(points: Sequence[Point]) -> list[Point]:
    refs = {pt.reference() for pt in points}
    return [*points, *sorted(refs, key=lambda p: p.name)]


# ----------------------------------------------------------------------------------------------- sweep
def sweep(profile: str, out: Path, workers: int | None, backend: str, ray_address: str | None,
          supersede: bool = False) -> dict[str, list[str]]:  # fmt: skip
    """PPO's and A2C's learning rate x rollout length at the profile's budget and default scenario, on
    validation seeds; writes ``sweep.csv`` and returns each learner's winning settings (highest mean return)."""
    p = PROFILES[profile]
    batch = Batch(profile, p["sweep_seeds"], out / "sweep", {})
    trials: list[tuple[str, dict[str, Any], Point, list[str]]] = []
    for algo in SB3:
        grid = p["sweep_grid"][algo]
        for lr in grid["learning_rate"]:
            for n in grid["n_steps"]:
                settings = [f"{algo}.learning_rate={lr!r}", f"{algo}.n_steps={n}"]
                trials.append((algo, {"learning_rate": lr, "n_steps": n}, Point(algo, p["default_users"]), settings))
    def run_dir(algo: str, hp: dict[str, Any], s: int) -> Path:
        return out / "sweep" / f"{algo}_lr{hp['learning_rate']:g}_n{hp['n_steps']}_seed{s}"

    jobs = []
    for algo, hp, pt, settings in trials:
        for s in range(batch.seeds):
            over = [*pt.overrides(profile, SWEEP_SEED_OFFSET + s, {algo: settings}), f"run.eval_seed={SWEEP_EVAL_SEED}"]
            jobs.append(Job(str(run_dir(algo, hp, s)), tuple(over)))
    run_jobs(jobs, workers, desc=f"sweep ({profile})", backend=backend, ray_address=ray_address, supersede=supersede,
             root=out)  # fmt: skip
    rows, best = [], {}
    for algo, hp, _, settings in trials:
        dirs = [run_dir(algo, hp, s) for s in range(batch.seeds)]
        r = {"algo": algo} | hp | over_seeds(summaries(dirs), len(dirs))
        rows.append(r)
        # Ranked by the return, the penalised objective every learner maximises: energy bought with missed
        # deadlines or speed outages does not win the sweep.
        if algo not in best or r["return_mean"] > best[algo][0]["return_mean"]:
            best[algo] = (r, settings)
    for r in rows:
        r["chosen"] = r is best[r["algo"]][0]
    write_csv(out / "sweep.csv", rows)
    return {algo: settings for algo, (_, settings) in best.items()}


# --------------------------------------------------------------------------------------------- figures
def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, stem: Path) -> list[Path]:
    fig.tight_layout()
    paths = [stem.with_suffix(".png"), stem.with_suffix(".pdf")]
    for path in paths:
        fig.savefig(path)
    _plt().close(fig)
    return paths


def _label(method: str, seeds: int) -> str:
    return f"{METHODS[method][2]}" + ("" if method == "reference" else f" ({seeds} seeds)")


def plot_convergence(batch: Batch) -> list[dict[str, Any]]:
    plt = _plt()
    k0 = PROFILES[batch.profile]["default_users"]
    rows: list[dict[str, Any]] = []
    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=120)
    for i, m in enumerate(("redq", "ppo", "a2c")):
        c = batch.curves(Point(m, k0))
        rows += c
        if c:
            steps = [r["step"] for r in c]
            mean = np.array([r["energy_J_mean"] for r in c])
            ax.plot(steps, mean, "o-", ms=3, color=f"C{i}", label=_label(m, c[0]["seeds"]))
            ax.fill_between(steps, [r["energy_J_ci_lo"] for r in c], [r["energy_J_ci_hi"] for r in c], color=f"C{i}", alpha=0.2)
    from marl_mec.experiments.evaluate import random_reference

    ref = batch.row(Point("reference", k0))
    random = random_reference(load_config(None, Point("redq", k0).overrides(batch.profile, 0, {})))
    ax.axhline(ref["energy_J_mean"], ls="--", color="k", lw=1, label=METHODS["reference"][2])
    ax.axhline(random["energy_J_mean"], ls=":", color="grey", lw=1, label="uniform random actions")
    flat = [{"method": "reference"} | ref, {"method": "random"} | reference_row(random)]
    write_csv(batch.out / "convergence.csv", rows + [{"method": r["method"], "step": 0, "energy_J_mean": r["energy_J_mean"],
                                                      "energy_J_ci_lo": r["energy_J_ci_lo"], "energy_J_ci_hi": r["energy_J_ci_hi"],
                                                      "seeds": 1} for r in flat])  # fmt: skip
    ax.set(xlabel="environment steps", ylabel="total user energy per episode (J)")
    ax.set_title(f"convergence, K = {k0} (mean, 95% bootstrap band over seeds; profile {batch.profile})", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, batch.out / "convergence")
    return rows


def _lines(batch: Batch, points: list[Point], x_of: Any, name: str, xlabel: str, title: str,
           y: str = "energy_J", ylabel: str = "total user energy per episode (J)",
           reference: bool = True) -> list[dict[str, Any]]:  # fmt: skip
    """One line per method over the points' x, with 95% intervals over seeds (the reference dashed)."""
    plt = _plt()
    rows = [batch.row(pt) for pt in points]
    methods = list(dict.fromkeys(pt.method for pt in points))
    refs = {pt.reference() for pt in points}
    ref_rows = [batch.row(r) for r in sorted(refs, key=lambda p: x_of(p))] if reference else []
    write_csv(batch.out / f"{name}.csv", rows + ref_rows)
    fig, ax = plt.subplots(figsize=(6.0, 4.0), dpi=120)
    for i, m in enumerate(methods):
        pts = [(x_of(pt), r) for pt, r in zip(points, rows, strict=True) if pt.method == m]
        seeds = min(r["seeds"] for _, r in pts)
        ax.errorbar([x for x, _ in pts], [r[f"{y}_mean" if y == "energy_J" else y] for _, r in pts],
                    yerr=error_bars([r for _, r in pts], y), fmt="o-", capsize=3, color=f"C{i}",
                    label=_label(m, seeds))  # fmt: skip
    if ref_rows:
        refs_sorted = sorted(refs, key=lambda p: x_of(p))
        ax.plot([x_of(p) for p in refs_sorted], [r[f"{y}_mean" if y == "energy_J" else y] for r in ref_rows], "k--",
                lw=1, label=METHODS["reference"][2])  # fmt: skip
    ax.set(xlabel=xlabel, ylabel=ylabel)
    ax.set_title(f"{title} (mean, 95% bootstrap interval over seeds; profile {batch.profile})", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, batch.out / name)
    return rows + ref_rows


def plot_users(batch: Batch) -> list[dict[str, Any]]:
    return _lines(batch, figure_points("users", batch.profile), lambda p: p.users, "users", "number of users K",
                  "energy vs users")


def plot_jitter(batch: Batch) -> list[dict[str, Any]]:
    points = figure_points("jitter", batch.profile)
    rows = _lines(batch, points, lambda p: p.jitter, "energy_vs_jitter", "jitter std eps0 (m)", "energy vs jitter")
    _lines(batch, points, lambda p: p.jitter, "outage_vs_jitter", "jitter std eps0 (m)", "outage vs jitter",
           y="outage_rate", ylabel="outage probability (fraction of slots)", reference=False)
    return rows


def plot_task_size(batch: Batch) -> list[dict[str, Any]]:
    plt = _plt()
    points = figure_points("task-size", batch.profile)
    rows = [batch.row(pt) for pt in points]
    tasks = list(dict.fromkeys(pt.task for pt in points))
    methods = list(dict.fromkeys(pt.method for pt in points))
    refs = [batch.row(Point("reference", points[0].users, DEFAULT_JITTER, d)) for d in tasks]
    write_csv(batch.out / "task_size.csv", rows + refs)
    fig, ax = plt.subplots(figsize=(7.2, 4.2), dpi=120)
    width = 0.8 / len(methods)
    x = np.arange(len(tasks))
    for i, m in enumerate(methods):
        r = [row for pt, row in zip(points, rows, strict=True) if pt.method == m]
        ax.bar(x + (i - (len(methods) - 1) / 2) * width, [v["energy_J_mean"] for v in r], width,
               yerr=error_bars(r), capsize=2, color=f"C{i}", label=_label(m, min(v["seeds"] for v in r)))  # fmt: skip
    ax.plot(x, [r["energy_J_mean"] for r in refs], "k_", ms=30, mew=2, label=METHODS["reference"][2])
    ax.set_xticks(x, [f"[{d[0] / 1e6:g}, {d[1] / 1e6:g}]" for d in tasks])
    ax.set(xlabel="task size D (Mbit)", ylabel="total user energy per episode (J)")
    ax.set_title(f"energy vs task size (mean, 95% bootstrap interval over seeds; profile {batch.profile})", fontsize=9)
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=7, ncol=2)
    _save(fig, batch.out / "task_size")
    return rows + refs


def plot_trajectory(batch: Batch) -> list[dict[str, Any]]:
    """One evaluation episode (the first evaluation seed, training seed 0) of the proposed and the conventional
    policy, and of the reference: planned positions in 3-D and from above, users and BS marked."""
    from marl_mec.experiments.checkpoint import load_policy_file
    from marl_mec.experiments.evaluate import policy_from_file
    from marl_mec.experiments.train import make_env, read_run_config

    plt = _plt()
    k0 = PROFILES[batch.profile]["default_users"]
    rows: list[dict[str, Any]] = []
    paths: dict[str, np.ndarray] = {}
    users = bs = None
    for m in ("redq", "conventional", "reference"):
        run = batch.run_dir(Point(m, k0), 0)
        if not (run / "actor.pt").is_file():
            continue
        cfg = read_run_config(run)
        bs = np.array(cfg.scenario.bs_position_m)
        env = make_env(cfg)
        policy = policy_from_file(load_policy_file(run / "actor.pt"), env)
        obs, _ = env.reset(seed=cfg.run.eval_seed)
        track = []
        while True:
            obs, _, term, trunc, info = env.step(policy.act(obs))
            slot = info["slot"]
            users = slot["user_positions"]
            track.append(slot["uav_planned"][0])
            if term or trunc:
                track.append(slot["uav_next_planned"][0])
                break
        env.close()
        paths[m] = np.array(track)
        rows += [{"method": m, "n": n, "x_m": q[0], "y_m": q[1], "z_m": q[2]} for n, q in enumerate(paths[m])]
    write_csv(batch.out / "trajectory.csv", rows)
    if users is None or bs is None:
        raise RuntimeError("trajectory: none of its runs finished")
    fig = plt.figure(figsize=(10.0, 4.4), dpi=120)
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    for i, (m, q) in enumerate(paths.items()):
        ls = "--" if m == "reference" else "-"
        ax3.plot(q[:, 0], q[:, 1], q[:, 2], ls, color=f"C{i}", label=METHODS[m][2])
        ax2.plot(q[:, 0], q[:, 1], ls, marker=".", ms=3, color=f"C{i}", label=METHODS[m][2])
    for ax in (ax3, ax2):
        kw = {"zs": 0} if ax is ax3 else {}
        ax.scatter(users[:, 0], users[:, 1], marker="^", color="k", label="users", **kw)
        ax.scatter([bs[0]], [bs[1]], marker="s", s=60, color="r", label="base station", **kw)
    ax3.set(xlabel="x (m)", ylabel="y (m)", zlabel="altitude (m)")
    ax2.set(xlabel="x (m)", ylabel="y (m)", aspect="equal")
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=7)
    fig.suptitle(f"UAV trajectories, K = {k0}, one evaluation episode (profile {batch.profile})", fontsize=9)
    _save(fig, batch.out / "trajectory")
    return rows


PLOTS = {"convergence": plot_convergence, "users": plot_users, "jitter": plot_jitter, "task-size": plot_task_size,
         "trajectory": plot_trajectory}  # fmt: skip


# -------------------------------------------------------------------------------------------- headline
def _less(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any]:
    """The ordering "a uses less energy than b" over the training seeds of two rows of ``Batch.row``."""
    return significance.ordering(per_seed(a), per_seed(b))


def _slope(xs: Sequence[float], ys: Sequence[float]) -> float:
    """The least-squares slope of ys on xs over their finite points (NaN with fewer than two: a run failed)."""
    x, y = np.asarray(xs, float), np.asarray(ys, float)
    ok = np.isfinite(x) & np.isfinite(y)
    return float(np.polyfit(x[ok], y[ok], 1)[0]) if ok.sum() >= 2 else float("nan")


def _fmt(r: dict[str, Any]) -> str:
    return f"{r['energy_J_mean']:.2f} J [{r['energy_J_ci_lo']:.2f}, {r['energy_J_ci_hi']:.2f}], {r['seeds']} seeds"


def headline(batch: Batch, figures: Sequence[str]) -> str:
    """The paper's headline results beside ours, each ordering with whether it holds (and significantly), and
    every learner's ratio to the optimisation reference; written to ``headline.md``."""
    p = PROFILES[batch.profile]
    k0 = p["default_users"]
    row = batch.row
    cfg = load_config(None, Point("redq", k0).overrides(batch.profile, 0, {}))
    lines = [f"# Reproduction, profile `{batch.profile}`", "",
             f"{batch.seeds} training seeds per learner, {cfg.run.total_steps:,} environment steps each; every policy "
             f"evaluated on the same {cfg.run.eval_episodes} evaluation seeds; [lo, hi] is the 95% percentile bootstrap "
             "interval over training seeds. An ordering A < B gives the saving, the difference of means with its "
             "bootstrap interval and the probability of improvement P(A < B); it is \"significant\" only where the "
             "interval of the difference excludes 0. Other claims hold or not by the mean. PPO and A2C use the sweep's "
             "choice (`sweep.csv`).", "", "| claim | paper | ours | holds? |", "|---|---|---|---|"]  # fmt: skip

    def claim(text: str, paper: str, ours: str, holds: bool | None) -> None:
        if "nan" in ours:  # a run failed twice: its point is missing
            holds = None
        verdict = "n/a" if holds is None else ("yes" if holds else "**no**")
        lines.append(f"| {text} | {paper} | {ours} | {verdict} |")

    def ordered(text: str, paper: str, a: dict[str, Any], b: dict[str, Any]) -> None:
        o = _less(a, b)
        lines.append(f"| {text} | {paper} | {significance.describe(o)} ({_fmt(a)} vs {_fmt(b)}) | {significance.verdict(o)} |")

    if "users" in figures:
        # The paper's K = 15 and 17; a profile without them compares at its default and its largest K.
        for paper_k, k, paper_pct in ((15, 15 if 15 in p["users"] else k0, (21.9, 35.4)),
                                      (17, 17 if 17 in p["users"] else max(p["users"]), (24.8, 38.8))):  # fmt: skip
            redq, ppo, a2c = (row(Point(m, k)) for m in ("redq", "ppo", "a2c"))
            where = f"K = {k}" + ("" if k == paper_k else f" (paper: K = {paper_k})")
            for other, name, ref_pct in ((ppo, "PPO", paper_pct[0]), (a2c, "A2C", paper_pct[1])):
                ordered(f"REDQ uses less energy than {name}, {where}", f"{ref_pct}% less", redq, other)
        order, worst, gaps = [], [], []
        for k in p["users"]:
            r = {m: row(Point(m, k)) for m in ("redq", "ppo", "a2c", "random_move", "no_compression")}
            order.append(r["redq"]["energy_J_mean"] < r["ppo"]["energy_J_mean"] < r["a2c"]["energy_J_mean"])
            worst.append(max(r, key=lambda m: r[m]["energy_J_mean"]) == "random_move")
            gaps.append(r["no_compression"]["energy_J_mean"] - r["redq"]["energy_J_mean"])
        ks = list(p["users"])
        claim("REDQ < PPO < A2C at every K", "holds", f"holds at {sum(order)} of {len(ks)} K", all(order))
        claim("random move is the worst at every K", "holds", f"worst at {sum(worst)} of {len(ks)} K", all(worst))
        slope = _slope(ks, gaps)
        claim("compression saves more as K grows", "grows",
              "saving (no compression - REDQ): " + ", ".join(f"K={k}: {g:.2f} J" for k, g in zip(ks, gaps, strict=True))
              + f"; slope {slope:.3f} J/user", slope > 0)  # fmt: skip
    if "task-size" in figures:
        mid = (1.5e6, 1.75e6)
        if mid in p["tasks"]:
            r = {m: row(Point(m, k0, DEFAULT_JITTER, mid)) for m in ("redq", "ppo", "a2c", "random_move")}
            for m, ref_pct in (("ppo", 21.5), ("a2c", 33.9), ("random_move", 49.8)):
                ordered(f"REDQ uses less than {METHODS[m][2]}, D in [1.5, 1.75] Mbit, K = {k0}", f"{ref_pct}% less",
                        r["redq"], r[m])
        below = []
        for d in p["tasks"]:
            conv, prop = row(Point("conventional", k0, DEFAULT_JITTER, d)), row(Point("redq", k0, DEFAULT_JITTER, d))
            below.append(100.0 * (1.0 - conv["energy_J_mean"] / prop["energy_J_mean"]))
        claim("conventional (no jitter) slightly below proposed in energy", "slightly below",
              "conventional below by " + ", ".join(f"{b:.1f}%" for b in below), all(b > 0 for b in below))
    if "jitter" in figures:
        prop = [row(Point("redq", k0, e)) for e in p["jitters"]]
        untr = [row(Point("untreated", k0, e)) for e in p["jitters"]]
        eps = list(p["jitters"])
        claim("proposed outage < 10% at every eps0", "< 10%",
              ", ".join(f"{e:g} m: {100 * r['outage_rate']:.1f}%" for e, r in zip(eps, prop, strict=True)),
              all(r["outage_rate"] < 0.10 for r in prop))  # fmt: skip
        rise = _slope(eps, [r["outage_rate"] for r in untr])
        claim("untreated outage rises with eps0", "rises",
              ", ".join(f"{e:g} m: {100 * r['outage_rate']:.1f}%" for e, r in zip(eps, untr, strict=True))
              + f"; slope {100 * rise:.2f} %/m", rise > 0)  # fmt: skip
    # The floor: no tuned baseline may lose to uniform random actions on the same seeds.
    from marl_mec.experiments.evaluate import random_reference

    random = random_reference(cfg)
    ref0 = row(Point("reference", k0))
    ref_runs = summaries([batch.run_dir(Point("reference", k0), 0)])
    ref_ci = ref_runs[0]["energy_J_ci95"] if ref_runs else float("nan")  # Student-t over evaluation episodes
    learners = [m for m in ("redq", "ppo", "a2c") if any(pt.method == m for f in figures for pt in figure_points(f, batch.profile))]
    beat = {m: row(Point(m, k0)) for m in learners}
    claim(f"every learner beats uniform random actions, K = {k0}", "(not stated)",
          f"random {random['energy_J_mean']:.2f} J ({random['energy_J_mean'] / ref0['energy_J_mean']:.2f}x reference); "
          + ", ".join(f"{METHODS[m][2]} {_fmt(r)}" for m, r in beat.items()),
          all(r["energy_J_mean"] < random["energy_J_mean"] for r in beat.values()) if beat else None)  # fmt: skip
    # Every learner's distance from direct optimisation, at every point of the figures.
    lines += ["", "## Energy as a ratio to the optimisation reference (same scenario, same evaluation seeds)", "",
              f"The reference at K = {k0}: {ref0['energy_J_mean']:.2f} J (it does not learn: one run; its 95% interval "
              f"over the evaluation episodes is ± {ref_ci:.2f} J).", "",
              "| figure | method | points | ratio to reference: mean (min – max) |", "|---|---|---|---|"]  # fmt: skip
    for fig in figures:
        if fig in ("trajectory",):
            continue
        pts = figure_points(fig, batch.profile)
        for m in dict.fromkeys(pt.method for pt in pts):
            ratios = [row(pt)["ratio_to_reference"] for pt in pts if pt.method == m]
            ratios = [x for x in ratios if x == x]
            if ratios:
                lines.append(f"| {fig} | {METHODS[m][2]} | {len(ratios)} | {np.mean(ratios):.2f} "
                             f"({min(ratios):.2f} – {max(ratios):.2f}) |")  # fmt: skip
    text = "\n".join(lines) + "\n"
    (batch.out / "headline.md").write_text(text)
    return text


# ------------------------------------------------------------------------------------------------ entry
def reproduce_paper(figure: str, profile: str = "smoke", seeds: int | None = None, out: str | Path = "runs/reproduce",
                    workers: int | None = None, backend: str = "local", ray_address: str | None = None,
                    population: int | None = None, supersede: bool = False) -> dict[str, Any]:  # fmt: skip
    """Sweep the SB3 baselines, train (or reuse) every run of ``figure`` (or ``all``), then write the figures,
    their CSVs and ``headline.md`` into ``out``."""
    if profile not in PROFILES:
        raise ValueError(f"profile: {profile!r} is not one of {', '.join(PROFILES)}")
    figures = list(FIGURES) if figure == "all" else [figure]
    for f in figures:
        figure_points(f, profile)  # validates the name
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    points = [pt for f in figures for pt in figure_points(f, profile)]
    tuned = sweep(profile, out, workers, backend, ray_address, supersede) if any(pt.method in SB3 for pt in points) else {}
    batch = Batch(profile, seeds, out, tuned)
    jobs = batch.jobs(with_references(points))
    failed = run_jobs(jobs, workers, desc=f"reproduce {figure} ({profile})", backend=backend, ray_address=ray_address,
                      population=population, supersede=supersede, root=out)  # fmt: skip
    results = {f: PLOTS[f](batch) for f in figures}
    text = headline(batch, figures)
    (out / "tuned.json").write_text(json.dumps(tuned, indent=2) + "\n")
    return {"figures": figures, "runs": len(jobs), "failed": [j.run_dir for j in failed], "headline": text,
            "rows": {f: len(r) for f, r in results.items()}}  # fmt: skip
