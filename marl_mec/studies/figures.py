"""The figures of ``reproduce``, one function per plot kind of a figure file (``convergence``, ``lines``,
``bars``, ``trajectory``): PNG and PDF, each with its CSV (mean and 95% bootstrap interval over training seeds)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from marl_mec.config import load_config
from marl_mec.studies.files import Figure
from marl_mec.studies.plots import dodged, legend_below, save_figure
from marl_mec.studies.points import (
    DEFAULT_JITTER,
    Batch,
    Point,
    figure_points,
    method_label,
    method_name,
    task_label,
    x_of,
)
from marl_mec.studies.tables import error_bars, reference_row, write_csv


# --------------------------------------------------------------------------------------------- figures
def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, stem: Path, **savefig: Any) -> list[Path]:
    fig.tight_layout()
    return save_figure(fig, stem, **savefig)


def plot_convergence(batch: Batch, spec: Figure, name: str) -> list[dict[str, Any]]:
    plt = _plt()
    k0 = batch.p.default_users
    rows: list[dict[str, Any]] = []
    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=120)
    for i, m in enumerate(spec.methods):
        c = batch.curves(Point(m, k0))
        rows += c
        if c:
            steps = [r["step"] for r in c]
            mean = np.array([r["energy_J_mean"] for r in c])
            ax.plot(steps, mean, "o-", ms=3, color=f"C{i}", label=method_label(m, c[0]["seeds"]))
            ax.fill_between(
                steps, [r["energy_J_ci_lo"] for r in c], [r["energy_J_ci_hi"] for r in c], color=f"C{i}", alpha=0.2
            )
    from marl_mec.evaluation.evaluate import random_reference

    ref = batch.row(Point("reference", k0))
    random = random_reference(load_config(None, Point(spec.methods[0], k0).overrides(batch.p, 0, {})))
    ax.axhline(ref["energy_J_mean"], ls="--", color="k", lw=1, label=method_name("reference"))
    ax.axhline(random["energy_J_mean"], ls=":", color="grey", lw=1, label="uniform random actions")
    flat = [{"method": "reference"} | ref, {"method": "random"} | reference_row(random)]
    write_csv(
        batch.out / f"{name}.csv",
        rows
        + [
            {
                "method": r["method"],
                "step": 0,
                "energy_J_mean": r["energy_J_mean"],
                "energy_J_ci_lo": r["energy_J_ci_lo"],
                "energy_J_ci_hi": r["energy_J_ci_hi"],
                "seeds": 1,
            }
            for r in flat
        ],
    )
    ax.set(xlabel="environment steps", ylabel="total user energy per episode (J)")
    ax.set_title(
        f"{spec.title or name}, K = {k0} (mean, 95% bootstrap band over seeds; profile {batch.profile})", fontsize=9
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, batch.out / name)
    return rows


def _lines(
    batch: Batch,
    points: list[Point],
    x_of: Any,
    name: str,
    xlabel: str,
    title: str,
    y: str = "energy_J",
    ylabel: str = "total user energy per episode (J)",
    reference: bool = True,
) -> list[dict[str, Any]]:
    """One line per method over the points' x, with 95% intervals over seeds, the methods drawn a little apart
    (``dodged``) where they share an x (the reference dashed, the optimiser of each other scheme dotted in its
    method's colour, at the true x)."""
    plt = _plt()
    column = f"{y}_mean" if y == "energy_J" else y  # the metric's column in a row
    rows = [batch.row(pt) for pt in points]
    methods = list(dict.fromkeys(pt.method for pt in points))
    # each optimiser's points sorted by x once: their rows and their line's x come from the same list
    refs = sorted({pt.reference() for pt in points}, key=x_of) if reference else []
    ref_rows = [batch.row(r) for r in refs]
    own = {m: sorted(pts, key=x_of) for m, pts in scheme_references(points).items()} if reference else {}
    own_rows = {m: [batch.row(r) for r in pts] for m, pts in own.items()}
    write_csv(batch.out / f"{name}.csv", rows + ref_rows + [r for rs in own_rows.values() for r in rs])
    fig, ax = plt.subplots(figsize=(6.0, 4.0), dpi=120)
    span = max(map(x_of, points)) - min(map(x_of, points))
    for i, m in enumerate(methods):
        pts = [(x_of(pt), r) for pt, r in zip(points, rows, strict=True) if pt.method == m]
        ax.errorbar(
            dodged([x for x, _ in pts], i, len(methods), span),
            [r[column] for _, r in pts],
            yerr=error_bars([r for _, r in pts], y),
            fmt="o-",
            capsize=3,
            color=f"C{i}",
            label=method_label(m, [r["seeds"] for _, r in pts]),
        )
    if ref_rows:
        ax.plot(
            [x_of(p) for p in refs],
            [r[column] for r in ref_rows],
            "k--",
            lw=1,
            label=method_name("reference"),
        )
    for m, scheme_pts in own.items():
        ax.plot(
            [x_of(p) for p in scheme_pts],
            [r[column] for r in own_rows[m]],
            ":",
            lw=1.2,
            color=f"C{methods.index(m)}",
            label=method_name(scheme_pts[0].method),
        )
    ticks = sorted({x_of(pt) for pt in points})
    ax.set_xticks(ticks, [f"{t:g}" for t in ticks])  # a tick at each point: the dodged markers sit around it
    ax.set(xlabel=xlabel, ylabel=ylabel)
    ax.set_title(f"{title} (mean, 95% bootstrap interval over seeds; profile {batch.profile})", fontsize=9)
    ax.grid(alpha=0.3)
    legend = legend_below(ax)  # intervals reach every height: inside, the legend covered the 1 m jitter point's
    _save(fig, batch.out / name, bbox_inches="tight", bbox_extra_artists=[legend])
    return rows + ref_rows


def scheme_references(points: list[Point]) -> dict[str, list[Point]]:
    """For each method of the points whose scheme is not the paper's problem, the optimiser of its scheme at each of
    its points (in the points' order)."""
    own: dict[str, list[Point]] = {}
    for pt in points:
        if (mine := pt.scheme_reference()) != pt.reference():
            own.setdefault(pt.method, []).append(mine)
    return own


def plot_lines(batch: Batch, spec: Figure, name: str) -> list[dict[str, Any]]:
    """One line per method over the figure's axis, a PNG/PDF/CSV per panel; the first panel's rows are returned."""
    points = figure_points(spec, batch.p)
    out: list[dict[str, Any]] = []
    for i, panel in enumerate(spec.panels):
        rows = _lines(
            batch,
            points,
            x_of(spec),
            panel.name,
            spec.xlabel,
            panel.title,
            y=panel.y,
            ylabel=panel.ylabel,
            reference=panel.reference,
        )
        out = rows if i == 0 else out
    return out


def plot_bars(batch: Batch, spec: Figure, name: str) -> list[dict[str, Any]]:
    """Grouped bars of the first panel's metric over the figure's axis (task sizes), the reference marked."""
    plt = _plt()
    from matplotlib import patheffects

    panel = spec.panels[0]
    points = figure_points(spec, batch.p)
    rows = [batch.row(pt) for pt in points]
    tasks = list(dict.fromkeys(pt.task for pt in points))
    methods = list(dict.fromkeys(pt.method for pt in points))
    refs = [batch.row(Point("reference", points[0].users, DEFAULT_JITTER, d)) for d in tasks]
    own = scheme_references(points) if panel.reference else {}
    own_rows = {m: [batch.row(r) for r in pts] for m, pts in own.items()}  # in the points' order: by task size
    write_csv(batch.out / f"{panel.name}.csv", rows + refs + [r for rs in own_rows.values() for r in rs])
    fig, ax = plt.subplots(figsize=(7.2, 4.2), dpi=120)
    width = 0.8 / len(methods)
    x = np.arange(len(tasks))
    for i, m in enumerate(methods):
        r = [row for pt, row in zip(points, rows, strict=True) if pt.method == m]
        ax.bar(
            x + (i - (len(methods) - 1) / 2) * width,
            [v["energy_J_mean"] for v in r],
            width,
            yerr=error_bars(r),
            capsize=2,
            color=f"C{i}",
            label=method_label(m, [v["seeds"] for v in r]),
        )
    if panel.reference:
        ax.plot(x, [r["energy_J_mean"] for r in refs], "k_", ms=30, mew=2)
        # its legend entry a line as long as the handle: the 30-point mark would run into the label's text
        ax.plot([], [], "k-", lw=2, label=method_name("reference"))
    for m, pts in own.items():  # a scheme's optimum marked on its method's bar
        i = methods.index(m)
        ax.plot(
            x + (i - (len(methods) - 1) / 2) * width,
            [r["energy_J_mean"] for r in own_rows[m]],
            "_",
            ms=10,
            mew=2,
            color="k",
            markeredgecolor=f"C{i}",
            path_effects=[patheffects.withStroke(linewidth=4, foreground="k")],  # seen on its own bar's colour too
            label=method_name(pts[0].method),
        )
    ax.set_xticks(x, [task_label(d) for d in tasks])
    ax.set(xlabel=spec.xlabel, ylabel=panel.ylabel)
    ax.set_title(f"{panel.title} (mean, 95% bootstrap interval over seeds; profile {batch.profile})", fontsize=9)
    ax.grid(alpha=0.3, axis="y")
    legend = legend_below(ax, fontsize=7, ncol=3)  # the tallest bars reach the top
    _save(fig, batch.out / panel.name, bbox_inches="tight", bbox_extra_artists=[legend])
    return rows + refs


def plot_trajectory(batch: Batch, spec: Figure, name: str) -> list[dict[str, Any]]:
    """One evaluation episode (the first evaluation seed, training seed 0) of the proposed and the conventional
    policy, and of the reference: planned positions in 3-D and from above, users and BS marked."""
    from marl_mec.evaluation.evaluate import policy_from_file
    from marl_mec.training.checkpoint import load_policy_file
    from marl_mec.training.recorder import read_run_config
    from marl_mec.training.run import make_env

    plt = _plt()
    k0 = batch.p.default_users
    rows: list[dict[str, Any]] = []
    paths: dict[str, np.ndarray] = {}
    users = bs = None
    for m in (*spec.methods, "reference"):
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
    write_csv(batch.out / f"{name}.csv", rows)
    if users is None or bs is None:
        raise RuntimeError(f"{name}: none of its runs finished")
    fig = plt.figure(figsize=(10.0, 4.4), dpi=120)
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    for i, (m, q) in enumerate(paths.items()):
        ls = "--" if m == "reference" else "-"
        ax3.plot(q[:, 0], q[:, 1], q[:, 2], ls, color=f"C{i}", label=method_name(m))
        ax2.plot(q[:, 0], q[:, 1], ls, marker=".", ms=3, color=f"C{i}", label=method_name(m))
    for ax in (ax3, ax2):
        kw = {"zs": 0} if ax is ax3 else {}
        ax.scatter(users[:, 0], users[:, 1], marker="^", color="k", label="users", **kw)
        ax.scatter([bs[0]], [bs[1]], marker="s", s=60, color="r", label="base station", **kw)
    ax3.set(xlabel="x (m)", ylabel="y (m)", zlabel="altitude (m)")
    ax2.set(xlabel="x (m)", ylabel="y (m)", aspect="equal")
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=7)
    fig.suptitle(f"{spec.title or name}, K = {k0}, one evaluation episode (profile {batch.profile})", fontsize=9)
    _save(fig, batch.out / name)
    return rows


PLOTS = {"convergence": plot_convergence, "lines": plot_lines, "bars": plot_bars, "trajectory": plot_trajectory}
