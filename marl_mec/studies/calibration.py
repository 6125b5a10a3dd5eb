"""A calibration: cheaper recipes of one learner judged against an expensive one (a comparison file's
``calibrate`` section), written beside the comparison's table as ``calibration.csv`` and ``calibration.md``.

Per variant, over its training seeds (95% percentile-bootstrap intervals, ``marl_mec.evaluation.significance``):

- the final evaluation's energy, and the mean of each run's last three evaluations (one evaluation of an
  off-policy learner moves by up to about 0.5 J from one checkpoint to the next);
- each against the reference variant: the difference of means with its interval and P(A < B);
- the deadline-violation and outage rates with their intervals;
- the slope of the evaluation energy over the last quarter of the budget (least squares per seed, in J per 1,000
  steps), with its interval: "flat" when the interval holds 0;
- the cost per run: critic updates (steps past the warm-up x G, the same on every machine) and the training
  process's seconds (each run's share where a population trained several; those depend on what else ran).

The rule: a recipe qualifies when the upper bounds of both differences (final and last three) are at most
``tolerance`` x the reference's mean, and its deadline-violation rate is not above the upper bound of the
reference's interval; the chosen recipe is the cheapest that qualifies (by critic updates). If none does, the
cheapest whose two means are within the tolerance (whatever its deadlines: the report says that no recipe qualified,
and that recipe's deadline-violation rate beside the reference's interval).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from marl_mec.studies.tables import core_seconds, summaries, write_csv

LAST = 3  # evaluations averaged at the end of each run
QUARTER = 0.25  # the share of the budget over which flatness is judged


def _eval_rows(run_dir: Path) -> list[dict[str, float]]:
    from marl_mec.training.recorder import read_eval_csv

    return read_eval_csv(run_dir / "eval.csv")


def last_mean(rows: Sequence[dict[str, float]], last: int = LAST) -> float:
    """The mean energy of a run's last ``last`` evaluations."""
    return float(np.mean([r["energy_J_mean"] for r in rows[-last:]]))


def tail_slope(rows: Sequence[dict[str, float]], total_steps: int, share: float = QUARTER) -> float:
    """The least-squares slope of the evaluation energy over the evaluations in the last ``share`` of the budget
    (steps >= (1 - share) x ``total_steps``), in J per 1,000 steps; NaN with fewer than two such evaluations."""
    tail = [r for r in rows if r["step"] >= (1.0 - share) * total_steps]
    if len(tail) < 2:
        return math.nan
    x = np.array([r["step"] for r in tail], dtype=float) / 1000.0
    y = np.array([r["energy_J_mean"] for r in tail], dtype=float)
    return float(np.polyfit(x, y, 1)[0])


def variant_row(name: str, label: str, run_dirs: Sequence[Path | None]) -> dict[str, Any]:
    """One variant's columns (see the module's description) from its finished runs (``None``: a seed not finished)."""
    from marl_mec.evaluation.significance import point

    done = [d for d in run_dirs if d is not None and (d / "summary.json").is_file()]
    runs = summaries(done)
    evals = [_eval_rows(d) for d in done]
    final = [s["energy_J_mean"] for s in runs]
    last3 = [last_mean(r) for r in evals]
    slopes = [tail_slope(r, s["steps"]) for r, s in zip(evals, runs, strict=True)]
    row: dict[str, Any] = {
        "variant": name,
        "label": label,
        "seeds": len(runs),
        "missing": len(run_dirs) - len(runs),
        "steps": runs[0]["steps"] if runs else 0,
    }
    for key, values in (
        ("final", final),
        ("last3", last3),
        ("slope", slopes),
        ("deadline", [s["deadline_violation_rate_mean"] for s in runs]),
        ("outage", [s["outage_rate_mean"] for s in runs]),
    ):
        st = point(values)
        row |= {
            f"{key}_mean": st["mean"],
            f"{key}_ci_lo": st["ci_lo"],
            f"{key}_ci_hi": st["ci_hi"],
            f"{key}_per_seed": " ".join(f"{v:.4f}" for v in values),
        }
    row["flat"] = bool(row["slope_ci_lo"] <= 0.0 <= row["slope_ci_hi"]) if runs else None
    row["critic_updates"] = float(np.mean([s.get("critic_updates", math.nan) for s in runs])) if runs else math.nan
    row["core_s"] = float(np.mean([core_seconds(s) for s in runs])) if runs else math.nan
    return row


def _per_seed(row: dict[str, Any], key: str) -> list[float]:
    return [float(v) for v in str(row[f"{key}_per_seed"]).split()]


def judge(rows: Sequence[dict[str, Any]], against: str, tolerance: float) -> dict[str, Any]:
    """Each row against the reference variant (differences, P(A < B), qualifies), and the choice (the rule of the
    module's description). Rows are changed in place."""
    from marl_mec.evaluation.significance import ordering

    ref = next(r for r in rows if r["variant"] == against)
    for r in rows:
        for key in ("final", "last3"):
            o = ordering(_per_seed(r, key), _per_seed(ref, key))
            r |= {
                f"{key}_diff": o["diff"],
                f"{key}_diff_lo": o["diff_lo"],
                f"{key}_diff_hi": o["diff_hi"],
                f"{key}_poi": o["poi"],
                f"{key}_poi_lo": o["poi_lo"],
                f"{key}_poi_hi": o["poi_hi"],
            }
        if r is ref or r["seeds"] == 0:
            r["qualifies"] = None
            continue
        r["bounds_ok"] = bounds = all(r[f"{k}_diff_hi"] <= tolerance * ref[f"{k}_mean"] for k in ("final", "last3"))
        r["within_by_mean"] = all(r[f"{k}_diff"] <= tolerance * ref[f"{k}_mean"] for k in ("final", "last3"))
        r["deadlines_ok"] = bool(r["deadline_mean"] <= ref["deadline_ci_hi"])
        r["qualifies"] = bool(bounds and r["deadlines_ok"])
    candidates = sorted((r for r in rows if r is not ref and r["seeds"] > 0), key=lambda r: r["critic_updates"])
    qualified = [r for r in candidates if r["qualifies"]]
    by_mean = [r for r in candidates if r["within_by_mean"]]
    complete = all(r["missing"] == 0 for r in rows)
    if qualified:
        return {"choice": qualified[0]["variant"], "qualified": True, "complete": complete}
    if by_mean:
        return {"choice": by_mean[0]["variant"], "qualified": False, "complete": complete}
    return {"choice": None, "qualified": False, "complete": complete}


def calibration_report(spec: Any, dirs: dict[tuple[str, int], Path], n_seeds: int, where: Path) -> dict[str, Any]:
    """``calibration.csv`` and ``calibration.md`` in ``where`` for the comparison ``spec`` (its ``calibrate``
    section); returns the rows and the choice."""
    cal = spec.calibrate
    rows = [variant_row(m, v.label, [dirs.get((m, s)) for s in range(n_seeds)]) for m, v in spec.variants.items()]
    result = judge(rows, cal.against, cal.tolerance)
    write_csv(where / "calibration.csv", rows)
    (where / "calibration.md").write_text(_markdown(rows, result, cal, n_seeds))
    return {"rows": rows} | result


def _ci(r: dict[str, Any], key: str, fmt: str = ".2f", scale: float = 1.0) -> str:
    if r["seeds"] == 0:
        return "—"
    return f"{scale * r[f'{key}_mean']:{fmt}} [{scale * r[f'{key}_ci_lo']:{fmt}}, {scale * r[f'{key}_ci_hi']:{fmt}}]"


def _diff(r: dict[str, Any], key: str) -> str:
    if r["seeds"] == 0 or math.isnan(r[f"{key}_diff"]):
        return "—"
    return (
        f"{r[f'{key}_diff']:+.2f} [{r[f'{key}_diff_lo']:+.2f}, {r[f'{key}_diff_hi']:+.2f}], "
        f"P(A<B) {r[f'{key}_poi']:.2f} [{r[f'{key}_poi_lo']:.2f}, {r[f'{key}_poi_hi']:.2f}]"
    )


def _markdown(rows: Sequence[dict[str, Any]], result: dict[str, Any], cal: Any, n_seeds: int) -> str:
    ref = next(r for r in rows if r["variant"] == cal.against)
    limit = {k: cal.tolerance * ref[f"{k}_mean"] for k in ("final", "last3")}
    lines = [
        f"Each recipe over {n_seeds} training seeds, every policy evaluated on the same seeds; 95% percentile-bootstrap "
        f"intervals over training seeds. Differences are the recipe's energy minus {ref['label']}'s (J); the limit "
        f"is +{100 * cal.tolerance:g}% of its mean: {limit['final']:+.3f} J on the final evaluation, "
        f"{limit['last3']:+.3f} J on the mean of the last {LAST}. Slope: J per 1,000 steps over the last quarter "
        "of the budget; flat when its interval holds 0. Core-seconds: the training process's (each run's share "
        "in a population); they depend on the machine and on what ran beside it, critic updates do not.",
        "",
        "| recipe | seeds | final energy (J) | final − reference | last 3 evaluations (J) | last 3 − reference | "
        "deadline violations (%) | outage (%) | slope, last quarter | flat? | critic updates / run | core-s / run | qualifies? |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        seeds = f"{r['seeds']}" + (f" (**{r['missing']} missing**)" if r["missing"] else "")
        q = (
            "reference"
            if r["variant"] == cal.against
            else ("—" if r.get("qualifies") is None else "yes" if r["qualifies"] else "no")
        )
        flat = "—" if r["flat"] is None or math.isnan(r["slope_mean"]) else "yes" if r["flat"] else "no"
        upd = "—" if r["seeds"] == 0 else f"{r['critic_updates']:,.0f}"
        core = "—" if r["seeds"] == 0 else f"{r['core_s']:,.0f}"
        d = {k: "—" if r["variant"] == cal.against else _diff(r, k) for k in ("final", "last3")}
        lines.append(
            f"| {r['label']} | {seeds} | {_ci(r, 'final')} | {d['final']} | {_ci(r, 'last3')} | "
            f"{d['last3']} | {_ci(r, 'deadline', '.2f', 100)} | {_ci(r, 'outage', '.2f', 100)} | "
            f"{_ci(r, 'slope', '+.3f')} | {flat} | {upd} | {core} | {q} |"
        )
    lines.append("")
    label = {r["variant"]: r["label"] for r in rows}
    state = "" if result["complete"] else " (provisional: some runs have not finished)"
    if result["choice"] is None:
        lines.append(
            f"**Choice{state}: none.** No recipe is within +{100 * cal.tolerance:g}% of the reference, even by its mean."
        )
    elif result["qualified"]:
        lines.append(
            f"**Choice{state}: {label[result['choice']]}**, the cheapest recipe whose differences' upper bounds are "
            f"within +{100 * cal.tolerance:g}% of the reference's mean and whose deadline-violation rate is not "
            "above the reference's interval."
        )
    else:
        r = next(r for r in rows if r["variant"] == result["choice"])
        keeps = "within" if r["deadlines_ok"] else "**above**"
        lines.append(
            f"**Choice{state}: {label[result['choice']]}. No recipe qualified**: this is the cheapest whose means "
            f"are within +{100 * cal.tolerance:g}% of the reference's. The upper bounds of its differences are "
            f"{'within' if r['bounds_ok'] else '**over**'} the limit; its deadline-violation rate, "
            f"{100 * r['deadline_mean']:.2f}%, is {keeps} the reference's interval "
            f"[{100 * ref['deadline_ci_lo']:.2f}, {100 * ref['deadline_ci_hi']:.2f}]%."
        )
    return "\n".join(lines) + "\n"
