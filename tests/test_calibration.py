"""The calibration's numbers against hand-computed values, and its rule on rows made to pass or fail each part."""

from __future__ import annotations

import math

import pytest

from marl_mec.studies.calibration import judge, last_mean, tail_slope


def rows_of(energies):
    return [{"step": 2000 * (i + 1), "energy_J_mean": e} for i, e in enumerate(energies)]


def test_last_mean_and_tail_slope_by_hand():
    rows = rows_of([14.0, 12.0, 11.0, 10.5, 10.0, 9.9, 9.8, 9.6, 9.5, 9.2])  # steps 2k ... 20k
    assert last_mean(rows) == pytest.approx((9.6 + 9.5 + 9.2) / 3)
    # last quarter of 20k: steps 15k..20k -> 16k, 18k, 20k at 9.6, 9.5, 9.2: slope of the fit through
    # x = 16, 18, 20 (thousands): sum((x - 18)(y - mean)) / sum((x - 18)^2) = (-2 * 0.1667 + 2 * -0.2333) / 8
    assert tail_slope(rows, 20_000) == pytest.approx((-2 * (9.6 - 29.3 / 3) + 2 * (9.2 - 29.3 / 3)) / 8)
    assert tail_slope(rows, 20_000) == pytest.approx(-0.1)
    assert math.isnan(tail_slope(rows[:1], 20_000))
    assert tail_slope(rows_of([10.0] * 6), 12_000) == pytest.approx(0.0)  # 10k, 12k


def row(variant, final, last3, deadline, updates):
    return {
        "variant": variant,
        "label": variant,
        "seeds": len(final),
        "missing": 0,
        "critic_updates": updates,
        "final_mean": sum(final) / len(final),
        "final_per_seed": " ".join(map(str, final)),
        "last3_mean": sum(last3) / len(last3),
        "last3_per_seed": " ".join(map(str, last3)),
        "deadline_mean": sum(deadline) / len(deadline),
        "deadline_ci_lo": min(deadline),
        "deadline_ci_hi": max(deadline),
    }


REF = [10.0, 10.1, 9.9, 10.05, 9.95]


def test_the_cheapest_qualifying_recipe_is_chosen():
    rows = [
        row("ref", REF, REF, [0.002, 0.003, 0.004, 0.003, 0.003], 300_000),
        row("close_cheap", [x + 0.05 for x in REF], [x + 0.05 for x in REF], [0.003] * 5, 30_000),
        row("close_dear", [x + 0.01 for x in REF], [x + 0.01 for x in REF], [0.003] * 5, 75_000),
    ]
    out = judge(rows, "ref", 0.02)
    assert out == {"choice": "close_cheap", "qualified": True, "complete": True}
    assert rows[1]["final_diff"] == pytest.approx(0.05) and rows[1]["final_diff_hi"] <= 0.2


def test_a_recipe_that_misses_deadlines_or_whose_bound_is_too_high_does_not_qualify():
    # 5% of ~10 J is 0.5 J, beyond the 2% limit (0.2 J) by the bound and by the mean
    far = [x + 0.5 for x in REF]
    # by the mean within 2% (+0.1 J) but with a spread whose upper bound passes 0.2 J
    wide = [9.5, 10.7, 9.6, 10.8, 10.15]
    rows = [
        row("ref", REF, REF, [0.002, 0.003, 0.004, 0.003, 0.003], 300_000),
        row("misses", REF, REF, [0.05] * 5, 10_000),  # as good, but 5% deadline violations
        row("far", far, far, [0.003] * 5, 20_000),
        row("wide", wide, wide, [0.003] * 5, 40_000),
    ]
    out = judge(rows, "ref", 0.02)
    assert rows[1]["qualifies"] is False and rows[1]["deadlines_ok"] is False
    assert rows[2]["qualifies"] is False and rows[2]["within_by_mean"] is False
    assert rows[3]["qualifies"] is False and rows[3]["within_by_mean"] is True and rows[3]["final_diff_hi"] > 0.2
    # none qualified: the cheapest within 2% by its means, whatever its deadlines (the report says them)
    assert out == {"choice": "misses", "qualified": False, "complete": True}
    rows.pop(1)
    assert judge(rows, "ref", 0.02) == {"choice": "wide", "qualified": False, "complete": True}


def test_the_last_three_evaluations_are_judged_too():
    late_miss = [x + 0.5 for x in REF]  # final fine, but the runs' last three evaluations are 5% worse
    rows = [row("ref", REF, REF, [0.003] * 5, 300_000), row("unstable", REF, late_miss, [0.003] * 5, 30_000)]
    assert judge(rows, "ref", 0.02)["choice"] is None and rows[1]["qualifies"] is False


def test_the_figures_profile_runs_the_recipe_the_committed_calibration_chose():
    """The ``figures`` profile's REDQ recipe (G and budget; the precision the candidates ran at), for the figures and
    for ``reproduce uavs``, is the one the committed calibration's own runs choose by the rule above (none chosen:
    the recipe calibrated against): edit one without the other and this fails."""
    from pathlib import Path

    from marl_mec.studies import files
    from marl_mec.studies.calibration import variant_row
    from marl_mec.training.recorder import read_run_config

    reports = Path(__file__).resolve().parents[1] / "reports" / "calibration"
    spec = files.comparison("calibration")
    seeds = files.profile("converged").compare.seeds
    dirs = {m: [reports / f"{m}_seed{s}" for s in range(seeds)] for m in spec.variants}
    rows = [variant_row(m, v.label, dirs[m]) for m, v in spec.variants.items()]
    result = judge(rows, spec.calibrate.against, spec.calibrate.tolerance)
    assert result["complete"]
    chosen = read_run_config(dirs[result["choice"] or spec.calibrate.against][0])
    candidate = read_run_config(dirs[next(m for m in spec.variants if m != spec.calibrate.against)][0])
    prof = files.profile("figures")
    figures = dict(s.split("=", 1) for s in [*prof.reproduce.common, *prof.reproduce.learners["redq"]])
    uavs = dict(s.split("=", 1) for s in prof.uavs.learner)
    assert int(figures["run.total_steps"]) == chosen.run.total_steps
    assert int(figures["redq.utd_ratio"]) == chosen.run.redq.utd_ratio == int(uavs["utd_ratio"])
    assert figures["redq.precision"] == candidate.run.redq.precision == uavs["precision"]
    assert dict(s.split("=", 1) for s in prof.uavs.common)["run.total_steps"] == figures["run.total_steps"]
