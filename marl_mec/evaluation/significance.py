"""Statistics over training seeds that a reviewer accepts (after Agarwal et al. 2021, "Deep RL at the edge of
the statistical precipice", as rliable computes them), built on scipy rather than by hand:

- per point: the mean, a 95% percentile-bootstrap interval of the mean over training seeds
  (``scipy.stats.bootstrap``), and the interquartile mean (``scipy.stats.trim_mean`` at 25%) where there are at
  least ``IQM_MIN_SEEDS`` seeds;
- per claimed ordering "A uses less energy than B": the difference of means with its bootstrap interval
  (the seeds of A and of B resampled independently), and the probability of improvement P(A < B), the
  Mann-Whitney U statistic over all pairs of seeds (ties count one half; ``scipy.stats.mannwhitneyu``), with
  its bootstrap interval. The ordering is "significant" only where the interval of the difference excludes 0
  (and each side has at least ``SIGNIFICANCE_MIN_SEEDS`` seeds).

Every evaluation uses the same seeds (common random numbers), so the spread is over training seeds alone.
With 3 to 5 seeds a percentile bootstrap is narrow (it cannot see beyond the values drawn); the tables print
the number of seeds beside every figure so that the reader can weigh that.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy import stats

from marl_mec.type_aliases import Samples

CONFIDENCE = 0.95
RESAMPLES = 10_000
IQM_MIN_SEEDS = 5
SIGNIFICANCE_MIN_SEEDS = 3  # with 2 seeds a side the bootstrap interval is only the range of the possible means
SEED = 0  # the bootstrap's own generator: tables are reproducible


def _clean(values: Samples) -> np.ndarray:
    x = np.asarray(values, dtype=float)
    return x[np.isfinite(x)]


def bootstrap_ci(values: Samples, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """The percentile-bootstrap interval of the mean; ``(x, x)`` for one value, NaNs for none."""
    x = _clean(values)
    if x.size == 0:
        return math.nan, math.nan
    if x.size == 1 or np.all(x == x[0]):
        return float(x[0]), float(x[0])
    res = stats.bootstrap(
        (x,),
        np.mean,
        confidence_level=confidence,
        n_resamples=RESAMPLES,
        method="percentile",
        random_state=np.random.default_rng(SEED),
        vectorized=True,
    )
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def iqm(values: Samples) -> float:
    """The interquartile mean: the mean of the middle 50% (25% trimmed from each end), NaN below
    ``IQM_MIN_SEEDS`` values."""
    x = _clean(values)
    return float(stats.trim_mean(x, 0.25)) if x.size >= IQM_MIN_SEEDS else math.nan


def point(values: Samples) -> dict[str, float | int]:
    """Mean, bootstrap interval, IQM and the number of seeds of one method at one point."""
    x = _clean(values)
    lo, hi = bootstrap_ci(x)
    return {
        "seeds": int(x.size),
        "mean": float(x.mean()) if x.size else math.nan,
        "ci_lo": lo,
        "ci_hi": hi,
        "iqm": iqm(x),
    }


def probability_of_improvement(a: Samples, b: Samples) -> float:
    """P(A < B): the chance that a seed of A uses less energy than a seed of B, over all pairs (ties count 1/2)."""
    x, y = _clean(a), _clean(b)
    if x.size == 0 or y.size == 0:
        return math.nan
    return float(_improvement(x, y))


def _improvement(u: np.ndarray, v: np.ndarray, axis: int = -1) -> np.ndarray:
    """P(U < V) along ``axis``, for every resample at once: the Mann-Whitney U of (v, u), which counts the pairs
    with v_j > u_i plus one half per tie, over the number of pairs."""
    return stats.mannwhitneyu(v, u, axis=axis, alternative="two-sided").statistic / (u.shape[axis] * v.shape[axis])


def _mean_difference(u: np.ndarray, v: np.ndarray, axis: int = -1) -> np.ndarray:
    return np.mean(u, axis=axis) - np.mean(v, axis=axis)


def _beside(fixed: np.ndarray, resampled: np.ndarray, axis: int) -> np.ndarray:
    """The held sample as a batch like ``resampled``'s: its values along ``axis``, the other axes broadcast."""
    shape = list(np.moveaxis(resampled, axis, -1).shape[:-1]) + [fixed.size]
    return np.moveaxis(np.broadcast_to(fixed, shape), -1, axis)


def _spread(sample: np.ndarray) -> bool:
    """Whether a sample has anything to resample: two values or more, not all equal."""
    return bool(sample.size >= 2 and np.ptp(sample) > 0)


def _independent_ci(samples: Sequence[np.ndarray], statistic: Any, confidence: float) -> tuple[float, float]:
    """The percentile-bootstrap interval of ``statistic(*samples, axis=-1)``, each sample resampled on its own
    (separate runs: no pairing); a sample of one value (or of no spread) is held fixed, since there is nothing to
    resample in it."""
    free = [i for i, s in enumerate(samples) if _spread(s)]
    if not free:
        v = float(statistic(*samples, axis=-1))
        return v, v

    def resampled(*drawn: np.ndarray, axis: int = -1) -> np.ndarray:
        # vectorized: the drawn samples hold all resamples at once, the held ones are broadcast beside them
        by_index = dict(zip(free, drawn, strict=True))
        full = [by_index[i] if i in by_index else _beside(s, drawn[0], axis) for i, s in enumerate(samples)]
        return statistic(*full, axis=axis)

    res = stats.bootstrap(
        tuple(samples[i] for i in free),
        resampled,
        paired=False,
        confidence_level=confidence,
        n_resamples=RESAMPLES,
        method="percentile",
        random_state=np.random.default_rng(SEED),
        vectorized=True,
    )
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def _two_sample_ci(a: np.ndarray, b: np.ndarray, statistic: Any, confidence: float) -> tuple[float, float]:
    """The percentile-bootstrap interval of ``statistic(a, b)``, the two samples resampled independently."""
    return _independent_ci((a, b), statistic, confidence)


def ordering(a: Samples, b: Samples, confidence: float = CONFIDENCE, fixed_b: bool = False) -> dict[str, Any]:
    """The claim "A < B" (less energy) over training seeds: the difference of means mean(A) - mean(B) with its
    bootstrap interval, the relative saving 1 - mean(A)/mean(B) in %, P(A < B) with its interval, whether it
    holds by the mean, and whether it is significant: the interval of the difference lies below 0, with at least
    ``SIGNIFICANCE_MIN_SEEDS`` seeds a side. ``fixed_b``: B does not learn (the optimisation reference, uniform
    random actions), one value on the shared evaluation seeds with no spread over training seeds to sample, so only
    A needs the seeds."""
    x, y = _clean(a), _clean(b)
    if x.size == 0 or y.size == 0:
        nan = math.nan
        return {
            "diff": nan,
            "diff_lo": nan,
            "diff_hi": nan,
            "saving_pct": nan,
            "poi": nan,
            "poi_lo": nan,
            "poi_hi": nan,
            "holds": None,
            "significant": False,
            "seeds_a": int(x.size),
            "seeds_b": int(y.size),
            "fixed_b": fixed_b,
        }
    diff = float(x.mean() - y.mean())
    lo, hi = _two_sample_ci(x, y, _mean_difference, confidence)
    poi = probability_of_improvement(x, y)
    p_lo, p_hi = _two_sample_ci(x, y, _improvement, confidence)
    return {
        "diff": diff,
        "diff_lo": lo,
        "diff_hi": hi,
        "saving_pct": 100.0 * (1.0 - x.mean() / y.mean()),
        "poi": poi,
        "poi_lo": p_lo,
        "poi_hi": p_hi,
        "holds": bool(diff < 0),
        "significant": bool(
            hi < 0 and min(x.size, SIGNIFICANCE_MIN_SEEDS if fixed_b else y.size) >= SIGNIFICANCE_MIN_SEEDS
        ),
        "seeds_a": int(x.size),
        "seeds_b": int(y.size),
        "fixed_b": fixed_b,
    }


def least_squares_slope(xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """The least-squares slope of ``ys`` on ``xs`` along ys's last axis (one slope per leading index)."""
    dx = xs - xs.mean()
    return ((ys - ys.mean(axis=-1, keepdims=True)) * dx).sum(axis=-1) / (dx * dx).sum()


def _slope_of_means(xs: np.ndarray, n_minus: int) -> Any:
    """The statistic of ``trend``: the least-squares slope over ``xs`` of each point's mean (less the mean of its
    second sample where ``n_minus`` points have one), for every resample at once."""

    def statistic(*samples: np.ndarray, axis: int = -1) -> np.ndarray:
        means = [np.mean(s, axis=axis) for s in samples]
        ys = np.stack(means[: xs.size], axis=-1)
        if n_minus:
            ys = ys - np.stack(means[xs.size :], axis=-1)
        return least_squares_slope(xs, ys)

    return statistic


def trend(
    xs: Sequence[float],
    samples: Sequence[Samples],
    minus: Sequence[Samples] | None = None,
    confidence: float = CONFIDENCE,
) -> dict[str, Any]:
    """A claim that something grows over a figure's x: the least-squares slope of the points' means over ``xs``
    (each point's mean less that of ``minus`` at the same point, for a gap between two methods), with its
    percentile-bootstrap interval, every point's seeds resampled on their own (each point is its own runs). It is
    "significant" only where the interval excludes 0 with at least ``SIGNIFICANCE_MIN_SEEDS`` seeds at every point.
    A point with no value (a run not finished) is left out; fewer than two points give NaNs. ``fixed``: no point has
    a spread to resample (the optimisation reference, one run a point), so the interval is the slope itself."""
    gap = minus is not None  # the slope of a difference between two methods, not of one method
    # each point (x, its sample, the one it is less; its own sample again where nothing is subtracted), kept where
    # its x and every sample it needs have values
    pts = [
        (float(x), _clean(a), _clean(b))
        for x, a, b in zip(xs, samples, minus if minus is not None else samples, strict=True)
    ]
    pts = [(x, a, b) for x, a, b in pts if np.isfinite(x) and a.size and b.size]
    groups = [a for _, a, _ in pts] + ([b for _, _, b in pts] if gap else [])
    seeds = min((g.size for g in groups), default=0)
    if len(pts) < 2:
        nan = math.nan
        return {
            "slope": nan,
            "lo": nan,
            "hi": nan,
            "points": len(pts),
            "seeds": seeds,
            "significant": False,
            "fixed": True,
        }
    x = np.array([x for x, _, _ in pts])
    statistic = _slope_of_means(x, len(pts) if gap else 0)
    slope = float(statistic(*groups, axis=-1))
    lo, hi = _independent_ci(groups, statistic, confidence)
    return {
        "slope": slope,
        "lo": lo,
        "hi": hi,
        "points": len(pts),
        "seeds": seeds,
        "significant": bool((lo > 0 or hi < 0) and seeds >= SIGNIFICANCE_MIN_SEEDS),
        "fixed": not any(_spread(g) for g in groups),
    }


def counted(n: int, noun: str) -> str:
    """A count in words: "1 seed", "3 seeds"."""
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def seed_count(n: int) -> str:
    """A count of training seeds in words: "1 seed", "3 seeds"."""
    return counted(n, "seed")


def _sides(o: dict[str, Any]) -> str:
    """Both sides' seeds in words; a side that does not learn is one value on the evaluation seeds, not a seed."""
    b = "a fixed value" if o.get("fixed_b") else seed_count(o["seeds_b"])
    return f"{seed_count(o['seeds_a'])} vs {b}"


def verdict(o: dict[str, Any]) -> str:
    """The "holds?" cell of a claimed ordering: n/a (a side has no runs), **no**, yes (by the mean only), or yes,
    significant."""
    if o["holds"] is None:
        return "n/a"
    if not o["holds"]:
        return "**no**"
    return "yes, significant" if o["significant"] else "yes (not significant)"


def describe(o: dict[str, Any]) -> str:
    """A claimed ordering in words: saving, difference with its interval, P(A < B), seeds."""
    if o["holds"] is None:
        return f"n/a ({_sides(o)})"
    saving = f"{o['saving_pct']:.1f}% less" if o["saving_pct"] >= 0 else f"{-o['saving_pct']:.1f}% more"
    return (
        f"{saving}; difference {o['diff']:+.2f} J [{o['diff_lo']:+.2f}, {o['diff_hi']:+.2f}]; "
        f"P(A<B) = {o['poi']:.2f} [{o['poi_lo']:.2f}, {o['poi_hi']:.2f}]; {_sides(o)}"
    )
