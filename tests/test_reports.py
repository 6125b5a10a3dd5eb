"""The committed studies are what their documented commands reuse: every run under ``reports/`` is a finished run
of the job its study's command makes for it, on a machine with native bfloat16 and on one without (a setting left
to ``auto`` resolves differently on each, and a run of another precision is not the same run: it would be trained
anew, and the tables made from the committed runs would not be the ones the command writes)."""

from __future__ import annotations

import csv
import math
import shutil
from pathlib import Path

import pytest

import marl_mec.algos.precision as precision
from marl_mec.cli import main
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
# the report folders whose runs a comparison reuses, as its README copies them into the study folder
SOURCES = {
    "hybrid": ["converged"],
    "compute": ["converged"],
    "benchmarl": ["converged"],
    "hybrid_residual": ["hybrid", "converged"],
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


def _tables(folder: Path) -> dict[Path, int]:
    """A report folder's tables (CSV, Markdown) and their modification times, less its README and its runs' files."""
    return {
        p.relative_to(folder): p.stat().st_mtime_ns
        for p in folder.rglob("*")
        if p.suffix in {".csv", ".md"} and p.name != "README.md" and not (p.parent / "config.yaml").is_file()
    }


def _stale(committed: Path, staged: Path, command: list[str]) -> list[str]:
    """Run ``command`` (``--no-train``) on ``staged``, a copy of ``committed`` with the runs it reuses, and name the
    committed tables that differ from what it writes."""
    before = _tables(staged)
    assert main(command) == 0
    written = [rel for rel, mtime in _tables(staged).items() if before.get(rel) != mtime]
    assert any(rel.name in {"table.md", "headline.md"} for rel in written), written
    return [str(rel) for rel in written if rel in before and not _same_table(committed / rel, staged / rel)]


def _same_table(a: Path, b: Path) -> bool:
    """The same table: a Markdown one character for character; a CSV one cell for cell, its numbers to 1e-12
    relative. The floors (random actions, the optimisation reference) are computed again whenever a table is
    written, and numpy's sums take another order on another SIMD width (AVX2, AVX-512), so a recomputed value may
    differ from the committed one in its last bits; a value from an older version of the code differs by far more."""
    if a.suffix != ".csv":
        return a.read_text() == b.read_text()
    rows_a, rows_b = (list(csv.reader(p.read_text().splitlines())) for p in (a, b))
    if [len(r) for r in rows_a] != [len(r) for r in rows_b]:
        return False
    return all(_same_cell(x, y) for ra, rb in zip(rows_a, rows_b, strict=True) for x, y in zip(ra, rb, strict=True))


def _same_cell(x: str, y: str) -> bool:
    if x == y:
        return True
    try:
        fx, fy = float(x), float(y)
    except ValueError:
        return False
    return math.isclose(fx, fy, rel_tol=1e-12, abs_tol=1e-12)


@pytest.mark.parametrize("report", sorted(COMPARISONS))
def test_every_committed_table_of_a_comparison_is_what_its_command_writes(report, tmp_path):
    """The tables under ``reports/`` are those the README's ``--no-train`` command writes from the committed runs
    (and the runs it reuses from other reports), not ones left from an older version of the code."""
    names, profile = COMPARISONS[report]
    staged = tmp_path / report
    shutil.copytree(REPORTS / report, staged)
    jobs, _ = compare_jobs(names, profile, None, staged, None)
    for run in (Path(j.run_dir) for j in jobs.values()):
        source = next(
            (
                REPORTS / s / run.name
                for s in SOURCES.get(report, [])
                if (REPORTS / s / run.name / "summary.json").is_file()
            ),
            None,
        )
        if source is not None and not (run / "summary.json").is_file():
            shutil.copytree(source, run, dirs_exist_ok=True)
    command = ["compare", *names, "--profile", profile, "--out", str(staged), "--no-train"]
    assert _stale(REPORTS / report, staged, command) == []


def test_every_committed_table_of_the_figures_is_what_their_command_writes(tmp_path):
    staged = tmp_path / "figures"
    shutil.copytree(REPORTS / "figures", staged)
    command = ["reproduce", "all", "--profile", "figures", "--out", str(staged), "--no-train"]
    assert _stale(REPORTS / "figures", staged, command) == []
