"""The README's Python code blocks run as written: one after another in one session, from the repository's root,
as a reader pasting them into an interpreter would run them."""

from __future__ import annotations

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
