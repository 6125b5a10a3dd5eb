"""A reproduction's data model: a point (a method in a scenario: K users, jitter eps0, task sizes), the batch of
runs of its points and seeds in ``--out`` with their results, and the points of a figure file."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from marl_mec.evaluation.significance import seed_count
from marl_mec.studies import files
from marl_mec.studies.files import Figure, ReproduceProfile
from marl_mec.studies.jobs import Job
from marl_mec.studies.tables import energy_curve, finished_evaluations, over_seeds, summaries

DEFAULT_JITTER = 2.0


def task_label(task: tuple[float, float] | None) -> str:
    """A task-size range as the tables and the task-size axis write it, in Mbit: ``[1.5, 1.75]``, or ``default``."""
    return "default" if task is None else f"[{task[0] / 1e6:g}, {task[1] / 1e6:g}]"


@dataclass(frozen=True)
class Point:
    """One method in one scenario; ``task`` None is the scenario's default task sizes."""

    method: str
    users: int
    jitter: float = DEFAULT_JITTER
    task: tuple[float, float] | None = None

    @property
    def name(self) -> str:
        d = "default" if self.task is None else f"{self.task[0] / 1e6:g}-{self.task[1] / 1e6:g}"
        return f"{self.method}_K{self.users}_eps{self.jitter:g}_D{d}"

    def reference(self) -> Point:
        """The optimisation reference in this point's scenario, on the paper's (robust) problem."""
        return Point("reference", self.users, self.jitter, self.task)

    def scheme_reference(self) -> Point:
        """The optimisation reference in this point's scenario under its method's scheme (the robust one for the
        learners of the paper's problem): the floor of that scheme, e.g. the optimiser flying random moves."""
        return Point(files.reference_of(files.methods()[self.method].scheme), self.users, self.jitter, self.task)

    def overrides(self, p: ReproduceProfile, seed: int, tuned: dict[str, list[str]]) -> list[str]:
        method = files.methods()[self.method]
        algo, scheme = method.algo, method.scheme
        task = [] if self.task is None else [f"scenario.task_bits_range=[{self.task[0]!r}, {self.task[1]!r}]"]
        return [
            f"scenario.num_users={self.users}",
            f"scenario.jitter_std_m={self.jitter!r}",
            *task,
            f"scenario.scheme={scheme}",
            *p.common,
            *p.learners.get(algo, ()),
            *tuned.get(algo, []),
            f"run.algo={algo}",
            f"run.seed={seed}",
        ]


class Batch:
    """The runs of a reproduction in ``out``: jobs by point and seed, and their results."""

    def __init__(self, profile: str | Path, seeds: int | None, out: Path, tuned: dict[str, list[str]]) -> None:
        self.profile, self.out, self.tuned = Path(profile).stem, out, tuned
        self.p: ReproduceProfile = files.section(files.profile(profile), "reproduce", profile)
        self.seeds = seeds or self.p.seeds
        # Seeds given on the command line hold at every point; the profile's headline seeds only where it names them.
        self.headline_seeds = self.seeds if seeds else max(self.seeds, self.p.headline_seeds)

    def n_seeds(self, point: Point) -> int:
        if files.methods()[point.method].algo == "reference":
            return 1  # the reference does not learn: one run
        return self.headline_seeds if point == Point(point.method, self.p.default_users) else self.seeds

    def run_dir(self, point: Point, seed: int) -> Path:
        return self.out / "runs" / f"{point.name}_seed{seed}"

    def jobs(self, points: Sequence[Point]) -> list[Job]:
        seen: dict[str, Job] = {}
        for pt in points:
            for s in range(self.n_seeds(pt)):
                job = Job(str(self.run_dir(pt, s)), tuple(pt.overrides(self.p, s, self.tuned)))
                seen.setdefault(job.run_dir, job)
        return list(seen.values())

    def row(self, point: Point) -> dict[str, Any]:
        """The point's final evaluation over its seeds, with its ratio to the reference of its scenario (the
        paper's robust problem) and to the reference of its scheme."""
        r = over_seeds(summaries([self.run_dir(point, s) for s in range(self.n_seeds(point))]), self.n_seeds(point))
        ref = over_seeds(summaries([self.run_dir(point.reference(), 0)]))
        mine = point.scheme_reference()
        own = ref if mine == point.reference() else over_seeds(summaries([self.run_dir(mine, 0)]))
        return (
            {
                "method": point.method,
                "users": point.users,
                "jitter_m": point.jitter,
                "task_Mbit": task_label(point.task),
            }
            | r
            | {
                "reference_energy_J": ref["energy_J_mean"],
                "ratio_to_reference": r["energy_J_mean"] / ref["energy_J_mean"],
                "scheme_reference_energy_J": own["energy_J_mean"],
                "ratio_to_scheme_reference": r["energy_J_mean"] / own["energy_J_mean"],
            }
        )

    def curves(self, point: Point) -> list[dict[str, Any]]:
        """Evaluation energy against environment steps, mean and 95% bootstrap interval over the seeds."""
        runs = finished_evaluations([self.run_dir(point, s) for s in range(self.n_seeds(point))])
        return [{"method": point.method} | r | {"step": int(r["step"])} for r in energy_curve(runs)]


# ---------------------------------------------------------------------------------------------- points
def figure_points(fig: Figure, p: ReproduceProfile) -> list[Point]:
    """The figure's points: its methods at every value of its axis in the profile's grid (``none``: the default
    scenario), the reference added by ``with_references``."""
    k0 = p.default_users
    if fig.x == "users":
        return [Point(m, k) for k in p.users for m in fig.methods]
    if fig.x == "jitter":
        return [Point(m, k0, eps) for eps in p.jitters for m in fig.methods]
    if fig.x == "task":
        return [Point(m, k0, DEFAULT_JITTER, d) for d in p.tasks for m in fig.methods]
    return [Point(m, k0) for m in fig.methods]


def x_of(fig: Figure) -> Any:
    """A point's value on the figure's axis."""
    return {"users": lambda pt: pt.users, "jitter": lambda pt: pt.jitter, "task": lambda pt: pt.task}[fig.x]


def with_references(points: Sequence[Point]) -> list[Point]:
    """The points and, after them, the optimisation reference of each one's scenario and of its scheme."""
    refs = {pt.reference() for pt in points} | {pt.scheme_reference() for pt in points}
    return [*points, *sorted(refs, key=lambda p: p.name)]


def method_name(method: str) -> str:
    return files.methods()[method].label


def method_label(method: str, seeds: int | Sequence[int]) -> str:
    """The method's name in a legend with its training seeds: one count, or the range over the points that have
    finished runs where they differ (5 at the headline point, 3 elsewhere; fewer while a campaign runs)."""
    if files.methods()[method].algo == "reference":
        return method_name(method)
    counts = sorted({int(n) for n in ([seeds] if isinstance(seeds, int) else seeds) if n})
    if len(counts) > 1:
        return f"{method_name(method)} ({counts[0]}–{counts[-1]} seeds)"
    return f"{method_name(method)} ({seed_count(counts[0] if counts else 0)})"
