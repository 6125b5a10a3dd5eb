"""The README's Python code blocks run as written: one after another in one session, from the repository's root,
as a reader pasting them into an interpreter would run them."""

from __future__ import annotations

import json
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BLOCKS = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), flags=re.S)


def test_the_readme_blocks_run_as_written(monkeypatch):
    assert len(BLOCKS) >= 2
    monkeypatch.chdir(ROOT)
    session: dict[str, object] = {"__name__": "__readme__"}
    for i, code in enumerate(BLOCKS):
        exec(compile(code, f"README.md, python block {i}", "exec"), session)  # noqa: S102 - the README's own code
    assert "vec" in session and "env" in session


# ------------------------------------------------------------------------------- speed figures
# No speed figure is typed by hand: the performance page's tables are generated from the benchmark files, each naming
# its key. A hand-written page or the README that quotes a speed (a number before a unit of speed or time per step)
# fails here.
SPEED = re.compile(
    r"\d[\d,.]*\s*(?:×\s*)?(?:run-steps/s|steps/s|updates/s|run-updates/s|GFLOP/s|ms\b|ms a step|ms per step)"
)
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def test_no_hand_typed_speed_figure_in_the_readme_or_the_docs():
    for page in PAGES:
        assert SPEED.findall(page.read_text()) == [], page.name
    # the check can fail
    assert SPEED.findall("one run, 2 threads: 16.91 run-steps/s; the step took 235.8 ms") == [
        "16.91 run-steps/s",
        "235.8 ms",
    ]


def _at(data, key: str):
    for part in key.split("."):
        data = data[part]
    return data


def test_every_generated_figure_is_the_files_number_at_the_key_its_table_names():
    from marl_mec.bench.report import bench_files, bench_markdown

    files = bench_files(ROOT / "reports" / "bench")
    assert files
    checked = 0
    for f in files:
        data, text = json.loads(f.read_text()), bench_markdown(f)
        # every table: a line `key` (...), a header with P = ..., rows | precision | threads | values
        for block in re.findall(r"`([\w.\-]+)` \([^)]*\)\n\n(\|[^\n]*\|\n\|[-|]*\|\n(?:\|[^\n]*\|\n)+)", text + "\n"):
            key, table = block
            header, _, *rows = table.strip().splitlines()
            cols = [c.strip() for c in header.strip("|").split("|")]
            for row in rows:
                cells = [c.strip() for c in row.strip("|").split("|")]
                if cols[0] == "precision":
                    for col, cell in zip(cols[2:], cells[2:], strict=True):
                        if cell != "—":
                            value = _at(data[key], f"{cells[0]}")[cells[1]][col.removeprefix("P = ")]
                            digits = len(cell.partition(".")[2])
                            assert cell == f"{value:.{digits}f}", (f.name, key, cells[:2], col)
                            checked += 1
                elif cols[0] == "P":
                    for col, cell in zip(cols[1:], cells[1:], strict=True):
                        assert cell == f"{_at(data, key)[cells[0]][col]:.1f}", (f.name, key, cells[0], col)
                        checked += 1
    assert checked > 300


def test_the_performance_page_is_the_generated_tables():
    import importlib.util

    spec = importlib.util.spec_from_file_location("hooks", ROOT / "docs" / "hooks.py")
    hooks = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hooks)
    page = (ROOT / "docs" / "performance.md").read_text()
    built = hooks.on_page_markdown(page, None, None, None)
    for f in (ROOT / "reports" / "bench").glob("*.json"):
        assert f"### `{f.name}`" in built


def test_no_absolute_path_of_a_machine_in_the_repository():
    """Reports, docs and configs say paths relative to themselves or through a variable ($STUDIES), never the
    folders of the machine that made them (examples under /tmp that a user can run are fine)."""
    import subprocess

    tracked = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True).stdout.split()
    if not tracked:  # not a git checkout (an sdist): nothing to scan
        return
    found = []
    for name in tracked:
        path = ROOT / name
        if name == "tests/test_readme.py" or path.suffix in (".png", ".pdf", ".pt") or not path.is_file():
            continue
        text = path.read_bytes().decode("utf-8", "replace")
        found += [name for marker in ("/work/", "/root/", "/home/") if marker in text]
    assert found == []
