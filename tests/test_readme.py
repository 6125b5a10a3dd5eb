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
# The sections whose speed figures must each be a number of a file under reports/bench/ (rounded as shown). A figure
# right after "≈" is arithmetic on figures before it (hours from steps/s), and one followed by "steps" or "rows" a
# count; both are exempt.
SPEED_SECTIONS = ("## Performance", "## Populations: many runs in one process")
FIGURE = re.compile(r"(?<![\w.^≈])(?<!≈ )(\d{1,3}(?:,\d{3})+(?:\.\d+)?|\d+\.\d+)(?![\w.])(?!\s+(?:steps|rows)\b(?!/))")


def section(text: str, heading: str) -> str:
    start = text.index(heading + "\n")
    end = text.find("\n## ", start + len(heading))
    return text[start : end if end >= 0 else len(text)]


def bench_numbers() -> list[float]:
    def walk(x: object) -> list[float]:
        if isinstance(x, dict):
            return [v for y in x.values() for v in walk(y)]
        if isinstance(x, list):
            return [v for y in x for v in walk(y)]
        return [float(x)] if isinstance(x, int | float) and not isinstance(x, bool) else []

    return [v for f in sorted((ROOT / "reports" / "bench").glob("*.json")) for v in walk(json.loads(f.read_text()))]


def unsourced(text: str, numbers: list[float]) -> list[str]:
    """The decimal figures of ``text`` (and those with thousands separators) that no number rounds to."""
    text = re.sub(r"\d+\.\d+\.\d+\S*", " ", text)  # versions: 0.4.3, 2.13.0+cpu
    missing = []
    for figure in FIGURE.findall(text):
        x = float(figure.replace(",", ""))
        decimals = len(figure.partition(".")[2])
        if not any(abs(round(v, decimals) - x) < 1e-9 for v in numbers):
            missing.append(figure)
    return missing


def test_every_speed_figure_in_the_readme_is_a_bench_file_number():
    readme, numbers = (ROOT / "README.md").read_text(), bench_numbers()
    for heading in SPEED_SECTIONS:
        assert unsourced(section(readme, heading), numbers) == [], heading
    # the check can fail: a made-up figure, and a real one shown to more digits than measured
    assert unsourced("one run, 2 threads: 16.913 run-steps/s; 2 processes: 37.51", numbers) == ["16.913", "37.51"]
    assert unsourced("36.44 run-steps/s, 7,256 steps/s; 20,000 steps ≈ 2.7 h", numbers) == []
