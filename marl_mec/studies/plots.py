"""Figures of a run: the evaluation curve (energy in joules and return against environment steps)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from marl_mec.training.recorder import read_eval_csv


def reference_lines(run_dir: Path) -> list[tuple[str, float]]:
    """The horizontal lines of a run's curve, (label, energy in J): the baselines ``train`` evaluated on the same
    seeds (``baselines.json``: uniform random, the optimisation reference), then every ``evaluate_*.json`` beside
    it (e.g. the random policy, or the actor under ``no_compression``)."""
    lines = []
    path = run_dir / "baselines.json"
    if path.is_file():
        algo = _algo(run_dir)
        lines += [
            (name, float(row["energy_J_mean"])) for name, row in json.loads(path.read_text()).items() if name != algo
        ]
    for path in sorted(run_dir.glob("evaluate_*.json")):
        s = json.loads(path.read_text())["summary"]
        lines.append(
            (
                f"{s.get('policy', 'actor')} policy, scheme {s['scheme']}, eps0 {s['jitter_std_m']:g} m",
                s["energy_J_mean"],
            )
        )
    return lines


def plot_run(run_dir: str | Path) -> list[Path]:
    """Write ``eval_curve.png`` and ``eval_curve.pdf`` into the run dir, with ``reference_lines``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run_dir = Path(run_dir)
    rows = read_eval_csv(run_dir / "eval.csv")
    steps = [r["step"] for r in rows]
    energy = [r["energy_J_mean"] for r in rows]
    half = [r["energy_J_ci95"] for r in rows]
    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=120)
    if not any(math.isnan(e) for e in energy):  # energy is NaN for envs other than the scenario
        ax.plot(steps, energy, "o-", label=f"{_algo(run_dir)} (deterministic eval)")
        ax.fill_between(steps, [e - h for e, h in zip(energy, half)], [e + h for e, h in zip(energy, half)], alpha=0.25)
        ax.set_ylabel("total user energy per episode (J)")
        for i, (label, value) in enumerate(reference_lines(run_dir)):
            ax.axhline(value, ls="--", lw=1, label=label, color=f"C{i + 1}")
    else:
        ax.plot(steps, [r["return_mean"] for r in rows], "o-", label="deterministic eval")
        ax.set_ylabel("episode return")
    return finish_figure(fig, ax, run_dir / "eval_curve", legend_size=7)


def _algo(run_dir: Path) -> str:
    """The run's learner, from its ``config.yaml``."""
    from marl_mec.config import yaml_load

    path = run_dir / "config.yaml"
    run = (yaml_load(path.read_text()) or {}).get("run", {}) if path.is_file() else {}
    return str(run.get("algo", "policy"))


def series_style(i: int) -> dict[str, str]:
    """The colour and line style of a figure's ``i``-th series: matplotlib's ten cycle colours, then the same ten
    dashed, then dotted, so that no two of up to 30 series look alike (a comparison holds up to a dozen variants)."""
    return {"color": f"C{i % 10}", "linestyle": ("-", "--", ":")[(i // 10) % 3]}


#: the gap between neighbouring series drawn at the same x, as a share of the axis' span
DODGE_SHARE = 0.015


def dodged(xs: list[float], i: int, n: int, span: float) -> list[float]:
    """The x at which to draw the ``i``-th of ``n`` series with intervals at the same points: shifted apart by
    ``DODGE_SHARE`` of the axis' ``span``, centred on the true x, so that no marker or interval hides another's (the
    CSVs keep the true x)."""
    return [x + (i - (n - 1) / 2) * DODGE_SHARE * span for x in xs]


#: above this many legend entries the legend moves beside the axes, where it hides no curve
LEGEND_INSIDE_MAX = 8


def legend_below(ax: Any, fontsize: int = 8, ncol: int = 2) -> Any:
    """The legend centred under the axes, below their tick labels and x label, for where the data fill the axes
    (bars reaching the top, intervals at every height) and any spot inside would cover some of them. It is laid
    out after the figure and left out of later layouts; save with ``bbox_inches="tight"`` and
    ``bbox_extra_artists=[legend]``, which this returns."""

    fig = ax.figure
    fig.tight_layout()
    below = ax.get_tightbbox(fig.canvas.get_renderer()).y0  # display units: the lowest of ticks and x label
    top = ax.transAxes.inverted().transform((0.0, below))[1] - 0.02
    legend = ax.legend(fontsize=fontsize, ncol=ncol, loc="upper center", bbox_to_anchor=(0.5, top), borderaxespad=0.0)
    legend.set_in_layout(False)
    return legend


def finish_figure(fig: Any, ax: Any, stem: Path, legend_size: int = 8, xlabel: str = "environment steps") -> list[Path]:
    """Grid, legend (beside the axes when it has more than ``LEGEND_INSIDE_MAX`` entries), tight layout; saved as
    ``stem.png`` and ``stem.pdf``, then closed."""

    ax.set_xlabel(xlabel)
    ax.grid(alpha=0.3)
    outside = len(ax.get_legend_handles_labels()[1]) > LEGEND_INSIDE_MAX
    if outside:
        fig.set_figwidth(fig.get_figwidth() + 3.2)  # room for the legend; the axes keep their width
        ax.legend(fontsize=legend_size, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    else:
        ax.legend(fontsize=legend_size)
    fig.tight_layout()
    return save_figure(fig, stem, **({"bbox_inches": "tight"} if outside else {}))


def save_figure(fig: Any, stem: Path, **savefig: Any) -> list[Path]:
    """``stem.png`` and ``stem.pdf``, then the figure closed. The PDF leaves out its creation date, so that a figure
    redrawn from the same data is the same file (a replot changes no committed figure but those whose data moved)."""
    import matplotlib.pyplot as plt

    out = [stem.with_suffix(".png"), stem.with_suffix(".pdf")]
    for p in out:
        fig.savefig(p, metadata={"CreationDate": None} if p.suffix == ".pdf" else None, **savefig)
    plt.close(fig)
    return out
