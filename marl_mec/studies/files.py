"""Studies as data: the paper's methods, its figures, the comparisons and the profiles (budgets, grids, each
learner's settings) are YAML files under ``configs/studies/``, validated by the schema engine that validates the
scenario (unknown keys and out-of-range values are errors naming the field, exit 2).

``configs/studies/methods.yaml``           the methods: a learner trained on a scheme, and its label
``configs/studies/figures/<name>.yaml``    a figure of ``reproduce``: its plot, axis, methods and panels
``configs/studies/comparisons/<name>.yaml``  a comparison of ``compare``: variants, title, claimed orderings
``configs/studies/profiles/<name>.yaml``   a profile: ``reproduce``, ``compare`` and ``uavs`` sections

A figure or a profile is named (a file of that name in the directory) or given as a path to a YAML file; a new
figure or profile is a new file. The directory is ``configs/studies`` of this checkout (``studies_dir``), or
``$MARL_MEC_STUDIES``.
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from marl_mec.config import ALGOS, SCHEMES, ConfigError, configs_dir, param, yaml_load
from marl_mec.config.schema import build_dataclass

PLOTS = ("convergence", "lines", "bars", "trajectory")
AXES = ("none", "users", "jitter", "task")
METRICS = ("energy_J", "outage_rate", "deadline_violation_rate", "battery_violation")


def studies_dir() -> Path:
    """Where the named study files live: ``$MARL_MEC_STUDIES``, else this checkout's ``configs/studies`` (the
    package installed from a checkout), else ``configs/studies`` of the working directory (an installed wheel
    run from a clone)."""
    env = os.environ.get("MARL_MEC_STUDIES")
    if env:
        return Path(env)
    return configs_dir("studies")


# ------------------------------------------------------------------------------------------------ schema
@dataclass(frozen=True)
class Method:
    """A learner trained on a scheme."""

    algo: str = param("redq", choices=ALGOS, doc="the learner (--algo)")
    scheme: str = param("robust", choices=SCHEMES, doc="the scheme it is trained and evaluated on")
    label: str = param("", doc="its name in figures and tables")


@dataclass(frozen=True)
class Panel:
    """One output of a figure: a PNG, a PDF and a CSV named ``name``."""

    name: str = param("", doc="file stem")
    title: str = param("", doc="the plot's title")
    y: str = param("energy_J", choices=METRICS, doc="the metric plotted")
    ylabel: str = param("total user energy per episode (J)", doc="the y-axis label")
    reference: bool = param(True, doc="draw the optimisation reference")

    def _validate(self, prefix: str) -> None:
        if not self.name:
            raise ConfigError(f"{prefix}name: a panel needs a file name")


@dataclass(frozen=True)
class Figure:
    """A figure of ``reproduce``: points are its methods over the profile's grid of ``x`` (``none``: the default
    scenario only)."""

    description: str = param("", doc="one line for --help")
    order: int = param(
        100, lo=0, hi=10_000, doc="its place in `all` (and in headline.md's tables): ascending, then by name"
    )
    plot: str = param("lines", choices=PLOTS, doc="convergence curves, lines over x, grouped bars over x, trajectories")
    x: str = param("none", choices=AXES, doc="the swept axis: the profile's users, jitters or tasks grid")
    methods: tuple[str, ...] = param((), doc="methods of methods.yaml")
    title: str = param("", doc="title (convergence, trajectory)")
    xlabel: str = param("", doc="x-axis label (lines, bars)")
    panels: tuple[Panel, ...] = param((), doc="outputs (lines, bars)")

    def _validate(self, prefix: str) -> None:
        if not self.methods:
            raise ConfigError(f"{prefix}methods: a figure needs at least one method")
        swept = self.plot in ("lines", "bars")
        if swept != (self.x != "none"):
            need = "one of users, jitter, task" if swept else "none"
            raise ConfigError(f"{prefix}x: {self.x!r} for plot {self.plot!r}; allowed {need}")
        if swept and not self.panels:
            raise ConfigError(f"{prefix}panels: plot {self.plot!r} needs at least one panel")


@dataclass(frozen=True)
class SweepGrid:
    learning_rate: tuple[float, ...] = param((3e-4,), lo=0.0, lo_open=True, doc="learning rates tried")
    n_steps: tuple[int, ...] = param((16,), lo=1, doc="rollout lengths tried")


@dataclass(frozen=True)
class ReproduceProfile:
    """Budgets and grids of the paper's figures."""

    seeds: int = param(2, lo=1, hi=100, doc="training seeds per point")
    headline_seeds: int = param(
        0,
        lo=0,
        hi=100,
        doc="training seeds at the headline point (K = default_users, default jitter and tasks); 0: seeds",
    )
    default_users: int = param(15, lo=1, hi=1000, doc="K of the figures that do not sweep K")
    users: tuple[int, ...] = param((15,), lo=1, hi=1000, doc="the K grid")
    jitters: tuple[float, ...] = param((2.0,), lo=0.0, doc="the jitter grid", unit="m")
    tasks: tuple[tuple[float, float], ...] = param(((1.5e6, 1.75e6),), lo=1.0, doc="the task-size grid", unit="bit")
    sweep_seeds: int = param(1, lo=1, hi=100, doc="validation seeds of the PPO/A2C sweep")
    sweep_grid: dict[str, SweepGrid] = param({}, keys=ALGOS, doc="each swept learner's grid")
    common: tuple[str, ...] = param((), doc="--set overrides of every run")
    learners: dict[str, tuple[str, ...]] = param({}, keys=ALGOS, doc="each learner's own --set overrides")


@dataclass(frozen=True)
class CompareProfile:
    """Budgets of ``compare``."""

    seeds: int = param(2, lo=1, hi=100, doc="training seeds per variant")
    seeds_by_comparison: dict[str, int] = param({}, lo=1, hi=100, doc="seeds of one comparison, where it differs")
    common: tuple[str, ...] = param((), doc="--set overrides of every run")
    learners: dict[str, tuple[str, ...]] = param({}, keys=ALGOS, doc="each learner's own --set overrides")


@dataclass(frozen=True)
class UavsProfile:
    """Budgets of ``reproduce uavs``: REDQ-family learners over the number of UAVs M."""

    seeds: int = param(2, lo=1, hi=100, doc="training seeds per point")
    users: int = param(30, lo=1, hi=1000, doc="K")
    uav_counts: tuple[int, ...] = param((1, 2, 3), lo=1, hi=8, doc="the M grid")
    methods: tuple[str, ...] = param(
        ("ma-redq", "redq"), choices=("ma-redq", "redq", "hybrid"), doc="the REDQ-family learners compared"
    )
    common: tuple[str, ...] = param((), doc="--set overrides of every run")
    learner: tuple[str, ...] = param((), doc="settings of the learner's own section (key=value)")


@dataclass(frozen=True)
class Profile:
    description: str = param("", doc="one line for --help")
    reproduce: ReproduceProfile | None = param(None, doc="the paper's figures")
    compare: CompareProfile | None = param(None, doc="the comparisons")
    uavs: UavsProfile | None = param(None, doc="the several-UAV figure")


@dataclass(frozen=True)
class Variant:
    label: str = param("", doc="its name in tables and figures")
    algo: str = param("redq", choices=ALGOS, doc="the learner")
    settings: tuple[str, ...] = param((), doc="its own --set overrides")


# The non-learning rows every comparison's table carries (one value each on the shared evaluation seeds): a claim
# may name them as the worse side.
FLOORS = ("random", "reference")


@dataclass(frozen=True)
class Claim:
    better: str = param("", doc="the variant claimed to use less energy")
    worse: str = param("", doc="the variant it is compared with, or a floor: random, reference")
    paper: str = param("", doc="the paper's figure, where it gives one")


@dataclass(frozen=True)
class Calibrate:
    """Cheaper recipes judged against one variant (``marl_mec.studies.calibration``)."""

    against: str = param("", doc="the variant the others are judged against (the expensive recipe)")
    tolerance: float = param(0.02, lo=0.0, hi=1.0, doc="the largest admitted excess energy, a share of its mean")


@dataclass(frozen=True)
class Comparison:
    description: str = param("", doc="one line for --help")
    title: str = param("", doc="the figure's title")
    variants: dict[str, Variant] = param({}, doc="the variants by name")
    claims: tuple[Claim, ...] = param((), doc="claimed orderings")
    calibrate: Calibrate | None = param(None, doc="judge the variants as cheaper recipes of one of them")
    curves: tuple[str, ...] = param(
        ("steps",),
        choices=("steps", "seconds"),
        doc="the curves' x axes: environment steps (curves.png, its points in curves.csv), each run's training"
        " core-seconds (curves_seconds.png/.csv)",
    )

    def _validate(self, prefix: str) -> None:
        if not self.variants:
            raise ConfigError(f"{prefix}variants: a comparison needs at least one variant")
        if self.calibrate is not None and self.calibrate.against not in self.variants:
            raise ConfigError(
                f"{prefix}calibrate.against: {self.calibrate.against!r} is not one of its variants "
                f"{list(self.variants)}"
            )
        for i, c in enumerate(self.claims):
            if c.better not in self.variants:
                raise ConfigError(
                    f"{prefix}claims[{i}].better: {c.better!r} is not one of its variants {list(self.variants)}"
                )
            if c.worse not in self.variants and c.worse not in FLOORS:
                raise ConfigError(
                    f"{prefix}claims[{i}].worse: {c.worse!r} is not one of its variants {list(self.variants)} "
                    f"nor a floor {list(FLOORS)}"
                )


# ---------------------------------------------------------------------------------------------- loading
def _read(kind: str, name: str | Path, cls: type[Any]) -> Any:
    """A study file of ``kind`` (``figures``, ``profiles``, ``comparisons``) by name or path, validated."""
    path = Path(name)
    if path.suffix not in (".yaml", ".yml"):
        path = studies_dir() / kind / f"{name}.yaml"
        if not path.is_file():
            raise ConfigError(
                f"{kind[:-1]}: {str(name)!r} is not one of {', '.join(names(kind))} (files in "
                f"{path.parent}), nor a path to a YAML file"
            )
    elif not path.is_file():
        raise ConfigError(f"{kind[:-1]}: {str(path)!r} does not exist")
    try:
        data = yaml_load(path.read_text())
    except Exception as exc:  # noqa: BLE001 - a YAML syntax error, reported as the file's error
        raise ConfigError(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping of settings, got {type(data).__name__}")
    return build_dataclass(cls, data, f"{path.name}: ")


def names(kind: str) -> list[str]:
    """The named study files of ``kind``, sorted."""
    return sorted(p.stem for p in (studies_dir() / kind).glob("*.yaml"))


def methods() -> dict[str, Method]:
    """The methods of the study files in use (``studies_dir``, which ``$MARL_MEC_STUDIES`` may move)."""
    return _methods(studies_dir() / "methods.yaml")


@functools.cache
def _methods(path: Path) -> dict[str, Method]:
    data = yaml_load(path.read_text()) or {}
    return {str(k): build_dataclass(Method, v, f"methods.yaml: {k}.") for k, v in data.items()}


def reference_of(scheme: str, known: dict[str, Method] | None = None) -> str:
    """The method of ``methods.yaml`` that is the optimisation reference on ``scheme`` (``algo: reference``)."""
    known = methods() if known is None else known
    for name, m in known.items():
        if m.algo == "reference" and m.scheme == scheme:
            return name
    raise ConfigError(
        f"methods.yaml: no optimisation reference for scheme {scheme!r}; add one, e.g. "
        f"reference_{scheme}: {{algo: reference, scheme: {scheme}, label: ...}}"
    )


def all_figures() -> list[str]:
    """The named figures in their ``order`` (the paper's, for its own), then by name."""
    return sorted(names("figures"), key=lambda n: (figure(n).order, n))


def figure(name: str | Path) -> Figure:
    fig: Figure = _read("figures", name, Figure)
    known = methods()
    for m in fig.methods:
        if m not in known:
            raise ConfigError(f"figure {name}: method {m!r} is not one of {', '.join(known)} (methods.yaml)")
        reference_of(known[m].scheme, known)  # every point gets the optimiser of its method's scheme
    return fig


def profile(name: str | Path) -> Profile:
    return _read("profiles", name, Profile)  # type: ignore[no-any-return]


def comparison(name: str | Path) -> Comparison:
    return _read("comparisons", name, Comparison)  # type: ignore[no-any-return]


def stem(name: str | Path) -> str:
    """A study file's name (a figure, profile or comparison, named or given as a path): its file's stem."""
    return Path(name).stem


def section(p: Profile, part: str, name: str | Path) -> Any:
    """The profile's ``part`` section; a ``ConfigError`` when the profile has none."""
    got = getattr(p, part)
    if got is None:
        raise ConfigError(
            f"profile {name}: it has no {part!r} section (profiles with one: "
            f"{', '.join(n for n in names('profiles') if getattr(profile(n), part) is not None)})"
        )
    return got


def describe(kind: str) -> str:
    """``name: description`` of every named study file of ``kind``, for --help."""
    # a figure's methods are checked where it is used, so that one broken entry leaves the others runnable
    read = {"figures": lambda n: _read("figures", n, Figure), "profiles": profile, "comparisons": comparison}[kind]
    return "; ".join(f"{n}: {read(n).description}" if read(n).description else n for n in names(kind))
