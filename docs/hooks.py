"""MkDocs hooks: the configuration reference is generated from the config schema (``describe_fields``: every field
with its default, unit, allowed range and source) and the command-line reference from the parser itself, and the performance page's tables from the benchmark files
under ``reports/bench/``, so none can drift from what it describes."""

from __future__ import annotations

import argparse
import io
from contextlib import redirect_stdout
from typing import Any


def _config_reference() -> str:
    from marl_mec.config import Config, describe_fields

    cfg = Config()
    out = []
    for section, obj in (("scenario", cfg.scenario), ("run", cfg.run)):
        out += [
            f"## `{section}`",
            "",
            "| field | default | unit | allowed | meaning (source) |",
            "|---|---|---|---|---|",
        ]
        for name, value, unit, allowed, doc in describe_fields(obj, f"{section}."):
            cell = str(value).replace("|", "\\|")
            out.append(f"| `{name}` | `{cell}` | {unit} | {allowed.replace('|', '/')} | {doc.replace('|', '/')} |")
        out.append("")
    return "\n".join(out)


def _learner_sections() -> str:
    from marl_mec.algos.registry import ALGOS
    from marl_mec.config import RunConfig, describe_fields

    run = RunConfig()
    out = []
    for spec in ALGOS.values():
        out += [
            f"### `run.{spec.section}` ({spec.name})",
            "",
            "| field | default | allowed | meaning (source) |",
            "|---|---|---|---|",
        ]
        for name, value, _unit, allowed, doc in describe_fields(getattr(run, spec.section), f"run.{spec.section}."):
            out.append(f"| `{name}` | `{value}` | {allowed.replace('|', '/')} | {doc.replace('|', '/')} |")
        out.append("")
    return "\n".join(out)


def _study_files() -> str:
    from marl_mec.config import describe_fields
    from marl_mec.studies import files

    parts = [
        ("`methods.yaml`: each entry", files.Method()),
        ("a figure (`figures/<name>.yaml`)", files.Figure()),
        ("a figure's panel (`panels: [...]`)", files.Panel()),
        ("a profile's `reproduce:` section (`profiles/<name>.yaml`)", files.ReproduceProfile()),
        ("a `sweep_grid` entry", files.SweepGrid()),
        ("a profile's `compare:` section", files.CompareProfile()),
        ("a profile's `uavs:` section", files.UavsProfile()),
        ("a comparison (`comparisons/<name>.yaml`)", files.Comparison()),
        ("a comparison's variant (`variants: {name: ...}`)", files.Variant()),
        ("a comparison's claim (`claims: [...]`)", files.Claim()),
    ]
    out = []
    for title, obj in parts:
        out += [f"### {title}", "", "| field | default | allowed | meaning |", "|---|---|---|---|"]
        for name, value, _unit, allowed, doc in describe_fields(obj):
            cell = str(value).replace("|", "\\|")
            out.append(f"| `{name}` | `{cell}` | {allowed.replace('|', '/')} | {doc.replace('|', '/')} |")
        out.append("")
    return "\n".join(out)


def _cli_reference() -> str:
    from marl_mec.cli.main import build_parser

    parser = build_parser()
    out: list[str] = []

    def walk(p: argparse.ArgumentParser, words: list[str]) -> None:
        buf = io.StringIO()
        with redirect_stdout(buf):
            p.print_help()
        out.extend([f"## `{' '.join(words)}`", "", "```text", buf.getvalue().rstrip(), "```", ""])
        for action in p._actions:  # argparse keeps its sub-parsers here
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    walk(sub, [*words, name])

    walk(parser, ["marl-mec"])
    return "\n".join(out)


def _bench_files() -> str:
    from pathlib import Path

    from marl_mec.bench.report import bench_files, bench_markdown

    root = Path(__file__).resolve().parents[1] / "reports" / "bench"
    return "\n".join(bench_markdown(f) for f in bench_files(root))


REPORTS = (
    "converged",
    "calibration",
    "figures",
    "hybrid",
    "compute",
    "benchmarl",
    "reproduce_quick",
    "compare_formulations_quick",
    "reproduce_uavs_quick",
)


def on_files(files: Any, config: Any) -> Any:
    """The committed reports' figures and tables (``reports/``, outside the docs folder) as files of the site, so that
    the results page shows them."""
    from pathlib import Path

    from mkdocs.structure.files import File

    root = Path(__file__).resolve().parents[1]
    for name in REPORTS:
        for path in sorted((root / "reports" / name).glob("**/*")):
            if path.suffix in (".png", ".md", ".csv") and "_seed" not in str(path.relative_to(root)):
                uri = str(path.relative_to(root))
                if uri.endswith(".md"):  # served as they are, not rendered as pages of their own
                    continue
                files.append(File.generated(config, uri, abs_src_path=str(path)))
    return files


def _include(markdown: str) -> str:
    """``<!-- include: reports/PATH.md -->``: that committed table, in place."""
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    return re.sub(r"<!-- include: (\S+) -->", lambda m: (root / m.group(1)).read_text(), markdown)


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    if "<!-- include: " in markdown:
        markdown = _include(markdown)
    if "<!-- changelog -->" in markdown:
        from pathlib import Path

        text = (Path(__file__).resolve().parents[1] / "CHANGELOG.md").read_text()
        markdown = markdown.replace("<!-- changelog -->", text)
    if "<!-- bench-files -->" in markdown:
        markdown = markdown.replace("<!-- bench-files -->", _bench_files())
    if "<!-- config-reference -->" in markdown:
        markdown = markdown.replace("<!-- config-reference -->", _config_reference())
    if "<!-- learner-sections -->" in markdown:
        markdown = markdown.replace("<!-- learner-sections -->", _learner_sections())
    if "<!-- study-files -->" in markdown:
        markdown = markdown.replace("<!-- study-files -->", _study_files())
    if "<!-- cli-reference -->" in markdown:
        markdown = markdown.replace("<!-- cli-reference -->", _cli_reference())
    return markdown
