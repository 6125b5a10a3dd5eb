"""A benchmark file as Markdown: its machine, then its figures as tables, every cell the file's number at the key its
row and column name (``redq_run_steps_per_s.float32.1.8``: precision, threads, population). The documentation's
performance page is these tables, generated when it is built, so no figure is typed by hand."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any


def machine_line(m: dict[str, Any]) -> str:
    """A benchmark's machine in a few words: CPU, its kernel-deciding flags, cores, last-level cache, torch."""
    cache = m.get("last_level_cache_bytes")
    return (
        f"{m['cpu']} ({', '.join(m['flags'])}), {m['cores']} cores"
        + (f", {cache / 2**20:g} MiB last-level cache" if cache else "")
        + f", torch {m['torch']}"
    )


def _table(title: str, key: str, rows: dict[str, dict[str, dict[str, float]]], digits: int) -> list[str]:
    """A precision x threads x population table of ``key``."""
    pops = sorted({p for th in rows.values() for row in th.values() for p in row}, key=int)
    out = [f"`{key}` ({title})", "", "| precision | threads | " + " | ".join(f"P = {p}" for p in pops) + " |",
           "|---|---|" + "---|" * len(pops)]  # fmt: skip
    for prec, by_threads in rows.items():
        for th, row in by_threads.items():
            cells = [f"{row[p]:.{digits}f}" if p in row else "—" for p in pops]
            out.append(f"| {prec} | {th} | " + " | ".join(cells) + " |")
    return [*out, ""]


REDQ_TABLES = (
    ("redq_run_steps_per_s", "REDQ environment steps per second, P runs together, G = 20", 2),
    ("ma_redq_run_steps_per_s", "MA-REDQ environment steps per second", 2),
    ("ma_redq_cost_ratio", "MA-REDQ's time per step over REDQ's", 2),
    ("critic_run_updates_per_s", "critic updates per second, P runs together", 1),
    ("critic_products_run_updates_per_s", "the critic update's bare matrix products alone", 1),
    ("critic_fraction_of_peak", "the critic update's products as a share of the machine's product peak", 2),
)


def bench_markdown(path: str | Path) -> str:
    """The benchmark file at ``path`` as Markdown (see the module's description)."""
    path = Path(path)
    data = json.loads(path.read_text())
    lines = [f"### `{path.name}`", "", machine_line(data["machine"]) + ".", ""]
    if "redq_run_steps_per_s" in data:
        for key, title, digits in REDQ_TABLES:
            if key in data:
                lines += _table(title, key, data[key], digits)
        ref = ", ".join(f"{th} thread(s): {v:.1f}" for th, v in data["reference_critic_updates_per_s"].items())
        lines += [f"`reference_critic_updates_per_s` (the public REDQ code's structure, float32, one run): {ref}.", ""]
        if "matmul_peak_gflops" in data:
            peaks = "; ".join(f"{d} on {th} thread(s): {v:.1f}" for d, row in data["matmul_peak_gflops"].items()
                              for th, v in row.items())  # fmt: skip
            lines += [f"`matmul_peak_gflops`: {peaks}; `critic_update_gflop`: {data['critic_update_gflop']:.3f}.", ""]
        if "best" in data:
            b = data["best"]
            lines += [f"`best`: {b['run_steps_per_s']:.2f} REDQ run-steps/s ({b['processes_x_threads']} processes x "
                      f"threads, {b['precision']}, P = {b['population']}).", ""]  # fmt: skip
    elif "parts_ms" in data:
        for kind, by_mode in data["parts_ms"].items():
            for mode, by_threads in by_mode.items():
                for th, by_pop in by_threads.items():
                    parts = list(next(iter(by_pop.values())))
                    lines += [f"`parts_ms.{kind}.{mode}.{th}` (milliseconds per step, {th} thread(s))", "",
                              "| P | " + " | ".join(parts) + " |", "|---|" + "---|" * len(parts)]  # fmt: skip
                    for P, row in by_pop.items():
                        lines.append(f"| {P} | " + " | ".join(f"{row[p]:.1f}" for p in parts) + " |")
                    lines.append("")
        lines += _table("MA-REDQ's time per step over REDQ's", "ma_cost_ratio", data["ma_cost_ratio"], 2)
    elif "single_steps_per_s" in data:
        lines += ["| view | steps/s |", "|---|---|"]
        for key in ("single_steps_per_s", "parallel_steps_per_s", "vector_env_steps_per_s"):
            lines.append(f"| `{key}` | {data[key]:,.0f} |")
        lines += ["", f"K = {data['num_users']}, vector env batch {data['batch']}.", ""]
    return "\n".join(lines)


def bench_files(root: str | Path) -> list[Path]:
    """The benchmark files under ``root`` (``reports/bench``), newest first (by name: ``KIND_DATE[-tag].json``)."""
    return sorted(Path(root).glob("*.json"), key=lambda p: (p.stem.split("_", 1)[-1], p.stem), reverse=True)
