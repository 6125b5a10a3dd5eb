"""The committed studies are what their documented commands reuse: every run under ``reports/`` is a finished run
of the job its study's command makes for it, on a machine with native bfloat16 and on one without (a setting left
to ``auto`` resolves differently on each, and a run of another precision is not the same run: it would be trained
anew, and the tables made from the committed runs would not be the ones the command writes)."""

from __future__ import annotations

from pathlib import Path

import pytest

import marl_mec.algos.precision as precision
from marl_mec.studies.compare import compare_jobs
from marl_mec.studies.paper import paper_plan_jobs
from marl_mec.studies.units import finished, settings_diff

REPORTS = Path(__file__).resolve().parents[1] / "reports"
# report folder: (the comparisons its README's command names, the profile)
COMPARISONS = {
    "converged": (["algorithms", "formulations", "utd"], "converged"),
    "calibration": (["calibration"], "converged"),
    "hybrid": (["hybrid"], "converged"),
    "compute": (["compute"], "converged"),
    "benchmarl": (["benchmarl"], "converged"),
    "hybrid_uavs": (["hybrid_uavs"], "converged"),
    "hybrid_residual": (["hybrid_residual"], "converged"),
}


@pytest.fixture(params=["no native bf16", "native bf16"])
def machine(request, monkeypatch):
    flags = frozenset() if request.param == "no native bf16" else frozenset({"amx_bf16"})
    monkeypatch.setattr(precision, "cpu_flags", lambda: flags)
    return request.param


def _unreused(jobs):
    """The committed runs (a summary.json there) that the jobs would not reuse, with the settings that differ."""
    committed = [j for j in jobs if (Path(j.run_dir) / "summary.json").is_file()]
    assert committed, "no committed run found: the report's layout moved"
    return [(Path(j.run_dir).name, settings_diff(j)) for j in committed if not finished(j)]


@pytest.mark.parametrize("report", sorted(COMPARISONS))
def test_every_committed_run_of_a_comparison_is_reused_by_its_command(report, machine):
    names, profile = COMPARISONS[report]
    jobs, _ = compare_jobs(names, profile, None, REPORTS / report, None)
    assert _unreused(jobs.values()) == []


def test_every_committed_run_of_the_figures_is_reused_by_their_command(machine):
    jobs = [j for _, batch in paper_plan_jobs("all", "figures", None, REPORTS / "figures") for j in batch]
    assert _unreused(jobs) == []
