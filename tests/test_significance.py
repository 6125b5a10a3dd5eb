"""Statistics over training seeds against cases computed by hand: bootstrap intervals, IQM, probability of
improvement, differences and their verdicts; the per-point rows of a batch; the headline's helpers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from marl_mec.evaluation import significance as sig
from marl_mec.studies.tables import error_bars, over_seeds, per_seed


def test_bootstrap_interval_of_two_values_is_the_range_of_the_possible_means():
    # Resamples of [0, 1] have means 0, 1/2, 1 with probabilities 1/4, 1/2, 1/4: the 2.5% and 97.5% points are 0, 1.
    assert sig.bootstrap_ci([0.0, 1.0]) == (0.0, 1.0)
    assert sig.bootstrap_ci([5.0, 5.0, 5.0]) == (5.0, 5.0)
    assert sig.bootstrap_ci([3.0]) == (3.0, 3.0)
    assert all(math.isnan(v) for v in sig.bootstrap_ci([]))


def test_bootstrap_interval_of_many_values_is_near_the_normal_one():
    x = np.random.default_rng(0).normal(10.0, 2.0, 400)
    lo, hi = sig.bootstrap_ci(x)
    half = 1.96 * x.std(ddof=1) / math.sqrt(x.size)
    assert lo == pytest.approx(x.mean() - half, abs=0.05) and hi == pytest.approx(x.mean() + half, abs=0.05)


def test_iqm_is_the_mean_of_the_middle_half():
    assert sig.iqm([1, 2, 3, 4, 5, 6, 7, 8]) == pytest.approx(4.5)  # (3 + 4 + 5 + 6) / 4
    assert sig.iqm([1, 2, 3, 4, 100]) == pytest.approx(3.0)  # trimmed: 1 from each end of 5 -> (2 + 3 + 4) / 3
    assert math.isnan(sig.iqm([1, 2, 3, 4]))  # fewer than 5 seeds: not reported


def test_probability_of_improvement_counts_pairs_and_half_ties():
    # pairs (a < b): (1, 1.5) yes, (1, 3) yes, (2, 1.5) no, (2, 3) yes -> 3 of 4
    assert sig.probability_of_improvement([1.0, 2.0], [1.5, 3.0]) == pytest.approx(0.75)
    assert sig.probability_of_improvement([1.0], [1.0]) == pytest.approx(0.5)
    assert sig.probability_of_improvement([1.0, 1.0], [2.0, 2.0]) == 1.0
    assert sig.probability_of_improvement([3.0, 4.0], [1.0, 2.0]) == 0.0


def test_ordering_difference_interval_and_significance():
    o = sig.ordering([1.0, 1.0, 1.0], [2.0, 2.0, 2.0])
    assert (o["diff"], o["diff_lo"], o["diff_hi"]) == (-1.0, -1.0, -1.0)
    assert o["saving_pct"] == pytest.approx(50.0) and o["poi"] == 1.0 and o["significant"]
    assert sig.verdict(o) == "yes, significant"
    # Overlapping seeds: the resampled differences run from -2.5 to +1.5, so the interval holds 0.
    o = sig.ordering([1.0, 2.0, 3.0], [1.5, 2.5, 3.5])
    assert o["diff"] == pytest.approx(-0.5) and o["diff_lo"] < -0.5 < 0 < o["diff_hi"]
    assert o["holds"] and not o["significant"] and sig.verdict(o) == "yes (not significant)"
    o = sig.ordering([2.0, 2.0, 2.0], [1.0, 1.0, 1.0])
    assert not o["holds"] and sig.verdict(o) == "**no**" and "100.0% more" in sig.describe(o)
    assert sig.verdict(sig.ordering([], [1.0])) == "n/a"


def test_a_side_with_one_seed_is_held_fixed():
    o = sig.ordering([1.0], [0.0, 1.0])  # B's resampled means are 0, 0.5, 1: the difference runs from 0 to 1
    assert o["diff"] == pytest.approx(0.5) and (o["diff_lo"], o["diff_hi"]) == (0.0, 1.0) and not o["significant"]
    assert sig.ordering([0.0, 1.0], [1.0])["diff_lo"] == -1.0


def test_two_seeds_a_side_are_never_significant():
    o = sig.ordering([1.0, 1.1], [2.0, 2.1])
    assert o["diff_hi"] < 0 and not o["significant"]


def test_against_a_floor_only_the_learning_side_needs_the_seeds():
    # The reference does not learn: one value on the shared evaluation seeds, held fixed.
    o = sig.ordering([1.0, 1.1, 1.2], [2.0], fixed_b=True)
    assert o["diff_hi"] < 0 and o["significant"]
    assert not sig.ordering([1.0, 1.1, 1.2], [2.0])["significant"]  # a learner's single seed is not a floor
    assert not sig.ordering([1.0, 1.1], [2.0], fixed_b=True)["significant"]  # two seeds of A are still too few
    assert not sig.ordering([1.0, 2.5, 3.0], [2.0], fixed_b=True)["significant"]  # its interval holds 0


def test_a_claim_counts_its_seeds_in_words_and_a_floor_as_no_seed():
    assert sig.describe(sig.ordering([1.0, 1.1, 1.2], [2.0], fixed_b=True)).endswith("; 3 seeds vs a fixed value")
    assert sig.describe(sig.ordering([1.0, 1.1, 1.2], [2.0])).endswith("; 3 seeds vs 1 seed")
    assert sig.describe(sig.ordering([], [2.0, 2.1])) == "n/a (0 seeds vs 2 seeds)"


def test_over_seeds_rows_carry_the_statistics_and_the_missing_seeds():
    runs = [
        {
            "energy_J_mean": e,
            "outage_rate_mean": 0.01,
            "deadline_violation_rate_mean": 0.0,
            "return_mean": -e,
            "wall_s": 10.0,
            "steps": 100,
            "critic_updates": 50,
        }
        for e in (1.0, 2.0, 3.0, 4.0, 5.0)
    ]
    row = over_seeds(runs, expected=6)
    assert row["seeds"] == 5 and row["missing"] == 1 and row["energy_J_mean"] == 3.0
    assert row["energy_J_ci_lo"] < 3.0 < row["energy_J_ci_hi"] and row["energy_J_iqm"] == pytest.approx(3.0)
    assert per_seed(row) == [1.0, 2.0, 3.0, 4.0, 5.0] and per_seed(row, "outage_rate") == [0.01] * 5
    (below,), (above,) = error_bars([row])
    assert below == pytest.approx(3.0 - row["energy_J_ci_lo"]) and above == pytest.approx(row["energy_J_ci_hi"] - 3.0)
    empty = over_seeds([], expected=3)
    assert empty["seeds"] == 0 and empty["missing"] == 3 and math.isnan(empty["energy_J_mean"])
    # a population's members share its process's wall time: (30 / 3 + 10 / 1) / 2 = 10 s a member
    packed = over_seeds([runs[0] | {"wall_s": 30.0, "population": 3}, runs[1]])
    assert packed["wall_s_mean"] == 20.0 and packed["wall_s_per_member"] == 10.0


def test_headline_helpers():
    from marl_mec.studies.headline import _less, _slope

    assert _slope([1, 2, 3], [2, 4, 6]) == pytest.approx(2.0)
    assert _slope([1, 2, 3, 4], [2, float("nan"), 6, 8]) == pytest.approx(2.0)  # a missing point is left out
    assert math.isnan(_slope([1, 2], [1, float("nan")]))
    a = {"energy_J_per_seed": "1.0 1.0 1.0"}
    b = {"energy_J_per_seed": "2.0 2.0 2.0"}
    assert sig.verdict(_less(a, b)) == "yes, significant" and sig.verdict(_less(b, a)) == "**no**"


def test_the_claims_over_every_k_are_judged_on_the_points_they_need_and_point_by_point():
    """ "REDQ < PPO < A2C at every K" needs REDQ, PPO and A2C only: judged while the schemes' points are missing, with
    its significance counted per K; "random move is the worst" waits for every method's point, and its per-K ordering
    is against the next worst of the finished methods."""
    from marl_mec.studies.headline import _count, _judged, _not_finished, every_k_orderings

    nan = float("nan")

    def row(*energies):
        mean = float(np.mean(energies)) if energies else nan
        return {"energy_J_mean": mean, "energy_J_per_seed": " ".join(str(e) for e in energies)}

    at_k = {
        k: {
            "redq": row(1.0, 1.1, 1.2),
            "ppo": row(2.0, 2.1, 2.2),
            "a2c": row(3.0 + k, 3.1 + k, 3.2 + k) if k != 11 else row(2.1, 2.2, 2.3),  # holds, not significantly
            "random_move": row(),  # not run yet
            "no_compression": row(4.0, 4.1, 4.2),
        }
        for k in (9, 11, 13)
    }
    trio, every = ("redq", "ppo", "a2c"), tuple(at_k[9])
    orders = {k: every_k_orderings(r) for k, r in at_k.items()}
    held = {
        k: r["redq"]["energy_J_mean"] < r["ppo"]["energy_J_mean"] < r["a2c"]["energy_J_mean"] for k, r in at_k.items()
    }
    assert _judged(at_k, trio, held) is True and _not_finished(at_k, trio) == ""
    assert _count(at_k, trio, {k: o[1]["significant"] for k, o in orders.items()}) == "2 of 3 K"  # K = 11 overlaps
    assert _judged(at_k, every, held) is None and "3 points not finished, e.g. random_move at K = 9" in _not_finished(
        at_k, every
    )
    assert _count(at_k, every, held) == "0 of 0 K finished (of 3)"
    at_k[9]["random_move"] = row(15.0, 15.1, 15.2)
    assert _count(at_k, every, held) == "1 of 1 K finished (of 3)"
    at_k[11]["random_move"] = row(15.0) | {"seeds": 1, "missing": 2}  # one seed of three in: not yet finished
    assert _count(at_k, every, held) == "1 of 1 K finished (of 3)" and "random_move at K = 11" in _not_finished(
        at_k, every
    )
    at_k[13]["random_move"] = row(15.0, 15.1, 15.2)
    assert _not_finished(at_k, every) == " (1 point not finished, e.g. random_move at K = 11)"
    worse = every_k_orderings(at_k[9])[2]  # against the next worst there: A2C (12.1 J), not no compression (4.1 J)
    assert worse["holds"] and worse["significant"] and worse["diff"] == pytest.approx(12.1 - 15.1)


def test_the_schemes_claims_wait_for_every_seed_of_their_points_and_say_what_is_missing():
    """A claim over K or over the jitter with a point not finished says so in words (no "nan" in the table), a
    point with only some of its seeds says how many, and the claim is not judged until every point has all its
    seeds, even where the finished points alone give a slope: a missing point is not a "yes" or a "no"."""
    from types import SimpleNamespace

    from marl_mec.studies.headline import scheme_claims

    nan = float("nan")
    energy = {("redq", 9): 5.0, ("redq", 11): 6.0, ("redq", 13): 7.0, ("no_compression", 9): 6.0}
    energy[("no_compression", 11)] = 7.5
    seeds = {("no_compression", 11): 2}  # of 3: one still to train
    outage = {("redq", 0.5): 0.01, ("untreated", 0.5): 0.02, ("untreated", 1.0): 0.05}

    def at(method, users, jitter=2.0, task=None):
        e = energy.get((method, users), nan) if jitter == 2.0 else (0.0 if (method, jitter) in outage else nan)
        n = 0 if e != e else seeds.get((method, users), 3)
        o = outage.get((method, jitter), nan)
        return {"energy_J_mean": e, "seeds": n, "missing": 3 - n, "outage_rate": o, "outage_rate_ci_hi": o}

    p = SimpleNamespace(users=[9, 11, 13], default_users=9, jitters=[0.5, 1.0], tasks=[])
    rows = {}

    def claim(text, paper, ours, holds, significant=None):
        rows[text] = (ours, holds)

    scheme_claims(p, {"users": None, "jitter": None}, at, "REDQ", claim)
    ours, holds = rows["compression saves more as K grows"]
    assert holds is None and "nan" not in ours
    assert "K=9: 1.00 J, K=11: 1.50 J (2 of 3 seeds), K=13: not finished; slope 0.250 J/user" in ours
    ours, holds = rows["proposed outage < 10% at every eps0"]
    assert holds is None and ours == "0.5 m: 1.0%, 1 m: not finished; the intervals' highest end 1.0% (0.5 m)"
    assert rows["untreated outage rises with eps0"][1] is True  # both points in, every seed: judged
    energy[("no_compression", 13)] = 9.0
    scheme_claims(p, {"users": None}, at, "REDQ", claim)
    assert rows["compression saves more as K grows"][1] is None  # every point has a value, K = 11 not every seed
    seeds[("redq", 11)] = 1  # both rows of the pair partial: each one's count, in the pair's order
    scheme_claims(p, {"users": None}, at, "REDQ", claim)
    assert "K=11: 1.50 J (2 of 3 and 1 of 3 seeds)," in rows["compression saves more as K grows"][0]
    seeds.clear()
    scheme_claims(p, {"users": None}, at, "REDQ", claim)
    assert rows["compression saves more as K grows"] == (
        "saving (no compression - REDQ): K=9: 1.00 J, K=11: 1.50 J, K=13: 2.00 J; slope 0.250 J/user",
        True,
    )


def test_the_schemes_claims_over_seeds_give_the_trends_interval_and_the_bounds_and_orderings_significance():
    """Over training seeds a trend is judged by its slope's interval, the outage bound by every point's interval and
    the conventional scheme's saving by each point's ordering; on the optimiser's rows (one run a point) the same
    claims are judged by the value alone, with no interval printed."""
    from types import SimpleNamespace

    from marl_mec.studies.headline import _claims_into, scheme_claims

    def row(energies, outages=None, hi=0.02):
        outages = outages or [0.0] * len(energies)
        return {
            "energy_J_mean": float(np.mean(energies)),
            "energy_J_per_seed": " ".join(map(str, energies)),
            "seeds": len(energies),
            "missing": 0,
            "outage_rate": float(np.mean(outages)),
            "outage_rate_per_seed": " ".join(map(str, outages)),
            "outage_rate_ci_hi": hi,
        }

    # the saving 1, 3, 5 J at K = 9, 11, 13 (1 J a user), each point's seeds 0.1 J apart: a resampled gap moves
    # by at most 0.2 J, so the slope, (gap at 13 - gap at 9) / 4 over three equally spaced K, by at most 0.1 J/user
    users = {9: row([5.0, 5.1, 5.2]), 11: row([6.0, 6.1, 6.2]), 13: row([7.0, 7.1, 7.2])}
    bare = {k: row([e + (k - 9) + 1.0 for e in per_seed(r)]) for k, r in users.items()}
    # outage 2%, 4%, 6% a point, 1 point of spread: rising significantly; the proposed one's highest end 9.5% (1 m)
    untreated = {0.5: row([1.0] * 3, [0.01, 0.02, 0.03]), 1.0: row([1.0] * 3, [0.03, 0.04, 0.05])}
    untreated[2.0] = row([1.0] * 3, [0.05, 0.06, 0.07])
    proposed = {0.5: row([1.0] * 3, hi=0.02), 1.0: row([1.0] * 3, hi=0.095), 2.0: row([1.0] * 3, hi=0.03)}
    tasks = {(1e6, 1.25e6): (row([4.0, 4.1, 4.2]), row([4.5, 4.6, 4.7])), (1.25e6, 1.5e6): (row([5.0]), row([5.0]))}
    tasks[(1.25e6, 1.5e6)] = (row([5.0, 5.3, 5.6]), row([5.1, 5.4, 5.7]))  # below by the mean, not significantly

    def at(method, users_, jitter=2.0, task=None):
        if task is not None:
            return tasks[task][0 if method == "conventional" else 1]
        if method == "untreated":
            return untreated[jitter]
        if jitter != 2.0 or method == "redq" and users_ == 15:
            return proposed[jitter]
        return bare[users_] if method == "no_compression" else users[users_]

    p = SimpleNamespace(users=[9, 11, 13], default_users=15, jitters=[0.5, 1.0, 2.0], tasks=list(tasks))
    lines: list[str] = []
    scheme_claims(p, {"users": None, "jitter": None, "task-size": None}, at, "REDQ", _claims_into(lines))
    table = {line.split(" | ")[0][2:]: line for line in lines}
    grows = table["compression saves more as K grows"]
    assert "K=9: 1.00 J, K=11: 3.00 J, K=13: 5.00 J; slope 1.000 J/user [" in grows, grows
    lo, hi = (float(v) for v in grows.split("[")[1].split("]")[0].split(", "))
    assert 0.9 <= lo < 1.0 < hi <= 1.1 and grows.endswith("| yes, significant |")
    rises = table["untreated outage rises with eps0"]
    assert "0.5 m: 2.0%, 1 m: 4.0%, 2 m: 6.0%; slope 2.57 %/m [" in rises and rises.endswith("| yes, significant |")
    bound = table["proposed outage < 10% at every eps0"]
    assert "; the intervals' highest end 9.5% (1 m) | yes, significant |" in bound, bound
    proposed[1.0]["outage_rate_ci_hi"] = 0.105  # the mean under 10%, the interval not
    lines.clear()
    scheme_claims(p, {"jitter": None}, at, "REDQ", _claims_into(lines))
    assert lines[0].endswith("highest end 10.5% (1 m) | yes (not significant) |"), lines[0]
    conventional = next(line for line in table.values() if line.startswith("| conventional"))
    assert "; significantly at 1 of 2 finished D | yes (not significant) |" in conventional, conventional

    # the optimiser: one run a point, no interval to print, judged by the value
    one = {k: row([float(np.mean(per_seed(r)))]) for k, r in users.items()}
    one_bare = {k: row([float(np.mean(per_seed(r)))]) for k, r in bare.items()}
    lines.clear()
    scheme_claims(
        p,
        {"users": None},
        lambda m, k, *_: one_bare[k] if m == "no_compression" else one[k],
        "reference",
        _claims_into(lines),
    )
    assert lines[0].endswith("; slope 1.000 J/user | yes |"), lines[0]


def test_a_trends_slope_is_the_least_squares_one_of_the_means_and_of_a_gap():
    t = sig.trend([1.0, 2.0, 4.0], [[1.0, 1.2], [2.0], [3.9, 4.3]])  # means 1.1, 2.0, 4.1 at uneven x
    assert t["slope"] == pytest.approx(np.polyfit([1.0, 2.0, 4.0], [1.1, 2.0, 4.1], 1)[0])
    # a gap: (6.1 - 2.0) - (3.1 - 1.0) over two users = 1.0 J a user
    gap = sig.trend([9, 11], [[3.0, 3.2], [6.0, 6.2]], minus=[[1.0], [2.0]])
    assert gap["slope"] == pytest.approx(1.0)
    missing = sig.trend([1, 2, 3], [[1.0, 1.0], [], [3.0, 3.0]])  # a point not finished is left out
    assert missing["slope"] == pytest.approx(1.0) and missing["points"] == 2 and missing["fixed"]
    assert math.isnan(sig.trend([1, 2], [[1.0], []])["slope"])


def test_a_trend_holds_a_point_of_one_seed_fixed_and_is_significant_only_with_three_seeds_at_every_point():
    # the first point one value (held), the second's resampled means 0, 0.5, 1: the slope runs from -1 to 0
    t = sig.trend([0.0, 1.0], [[1.0], [0.0, 1.0]])
    assert t["slope"] == pytest.approx(-0.5) and (t["lo"], t["hi"]) == (-1.0, 0.0) and not t["significant"]
    rising = [[0.0, 0.1, 0.2], [1.0, 1.1, 1.2], [2.0, 2.1, 2.2]]
    assert sig.trend([0, 1, 2], rising)["significant"]
    assert not sig.trend([0, 1, 2], [*rising[:2], [2.0, 2.1]])["significant"]  # 2 seeds at one point
    assert sig.trend([0, 1, 2], [*rising[:2], [2.0, 2.1]])["lo"] > 0


# ------------------------------------------------------------------------------ pinned by exact distributions
# A resample of n values of which m are 1 and the rest 0 holds Binomial(n, m / n) ones, so the bootstrap
# distribution of its mean is known exactly. For n = 10 and m = 3, the CDF of the count k of ones is
# P(k <= 0) = 0.0282, P(k <= 1) = 0.1493, P(k <= 4) = 0.8497, P(k <= 5) = 0.9527, P(k <= 6) = 0.9894: the 2.5% and
# 97.5% points are k = 0 and 6, the 5% and 95% points k = 1 and 5 (every level lies away from a step of the CDF, so
# 10,000 resamples find the same atoms).
THREE_OF_TEN = [0.0] * 7 + [1.0] * 3


def test_binomial_cdf_of_the_pinned_case():
    from scipy.stats import binom

    cdf = binom(10, 0.3).cdf
    assert [round(cdf(k), 4) for k in (0, 1, 4, 5, 6)] == [0.0282, 0.1493, 0.8497, 0.9527, 0.9894]


def test_the_confidence_level_is_pinned():
    assert sig.bootstrap_ci(THREE_OF_TEN) == (0.0, 0.6)  # 95%: k = 0 ... 6
    assert sig.bootstrap_ci(THREE_OF_TEN, confidence=0.90) == (0.1, 0.5)  # 90%: k = 1 ... 5
    assert sig.CONFIDENCE == 0.95


def test_the_interval_of_p_of_improvement_and_of_the_difference_are_pinned():
    # B is one value (held fixed), 0.5: P(A < B) = the share of A's resampled values that are 0 = 1 - k / 10
    o = sig.ordering(THREE_OF_TEN, [0.5])
    assert o["poi"] == pytest.approx(0.7) and (o["poi_lo"], o["poi_hi"]) == pytest.approx((0.4, 1.0))
    # the difference mean(A) - 0.5 runs over k / 10 - 0.5: -0.5 ... +0.1
    assert o["diff"] == pytest.approx(-0.2) and (o["diff_lo"], o["diff_hi"]) == pytest.approx((-0.5, 0.1))
    o90 = sig.ordering(THREE_OF_TEN, [0.5], confidence=0.90)
    assert (o90["poi_lo"], o90["poi_hi"]) == pytest.approx((0.5, 0.9))


def test_both_sides_resampled_give_the_interval_of_the_convolution():
    # A: 3 ones of 10, B: 7 ones of 10, each resampled: mean(A*) - mean(B*) = (k_A - k_B) / 10 with k_A ~ Bin(10, 0.3)
    # and k_B ~ Bin(10, 0.7) independent; k_A - k_B + 10 ~ Bin(20, 0.3) (k_A + (10 - k_B), a sum of 20 Bernoulli
    # 0.3), whose CDF is 0.0355 at 2 and 0.1071 at 3 (2.5% point 2), 0.9520 at 9 and 0.9829 at 10 (97.5% point 10):
    # the difference runs from (2 - 10) / 10 = -0.8 to (10 - 10) / 10 = 0.0
    from scipy.stats import binom

    assert [round(binom(20, 0.3).cdf(k), 4) for k in (1, 2, 9, 10)] == [0.0076, 0.0355, 0.952, 0.9829]
    o = sig.ordering(THREE_OF_TEN, [0.0] * 3 + [1.0] * 7)
    assert o["diff"] == pytest.approx(-0.4) and (o["diff_lo"], o["diff_hi"]) == pytest.approx((-0.8, 0.0))
    assert not o["significant"]  # the upper end touches 0


def test_a_trends_interval_is_pinned_by_the_convolution_of_its_points():
    # x = 0, 2 with A (3 of 10 ones) and B (7 of 10) resampled apart: slope* = (k_B - k_A) / 20 = (10 - S) / 20 with
    # S = k_A + (10 - k_B) ~ Bin(20, 0.3), whose 2.5% and 97.5% points are 2 and 10 (above): the slope runs from
    # 0.0 to 0.4, its value (0.7 - 0.3) / 2 = 0.2
    t = sig.trend([0.0, 2.0], [THREE_OF_TEN, [0.0] * 3 + [1.0] * 7])
    assert t["slope"] == pytest.approx(0.2) and (t["lo"], t["hi"]) == pytest.approx((0.0, 0.4))
    assert not t["significant"]  # the lower end touches 0


def test_the_iqm_trims_a_quarter_from_each_end():
    squares = [float(k * k) for k in range(1, 21)]  # 20 values, asymmetric
    # 25% of 20 is 5 from each end: the squares of 6 ... 15, (1240 - 55) / 10; a 20% trim would keep 5 ... 16
    # ((1496 - 30) / 12 = 122.17), a 30% trim 7 ... 14 ((1015 - 91) / 8 = 115.5)
    assert sig.iqm(squares) == pytest.approx(118.5)


def test_steps_to_final_is_the_first_evaluation_from_which_the_mean_curve_stays_within_the_tolerance(tmp_path):
    from marl_mec.studies.tables import steps_to_final

    def run(name, energies):
        d = tmp_path / name
        d.mkdir()
        rows = ["step,wall_s,return_mean,return_ci95,energy_J_mean,energy_J_ci95"]
        rows += [f"{1000 * (i + 1)},{i},0,0,{e},0" for i, e in enumerate(energies)]
        (d / "eval.csv").write_text("\n".join(rows) + "\n")
        (d / "summary.json").write_text("{}")
        return d

    # mean curve 20, 10.5, 9.9, 10.3, 10.0: within 2% of 10.0 (9.8 to 10.2) from the third on, but 10.3 leaves it
    a = run("a", [20.0, 10.0, 9.8, 10.4, 10.0])
    b = run("b", [20.0, 11.0, 10.0, 10.2, 10.0])
    assert steps_to_final([a, b]) == 5000.0
    assert steps_to_final([a, b], tolerance=0.05) == 2000.0  # 10.5 is within 5%
    assert steps_to_final([run("c", [3.0])]) == 1000.0
    assert steps_to_final([tmp_path / "none"]) != steps_to_final([tmp_path / "none"])  # NaN: no finished run


def test_beating_uniform_random_is_judged_at_every_k_with_the_closest_point_and_the_seeds_above_it():
    """The floor over K: below random by the mean at each finished point, the smallest saving named, and every seed
    that ends at or above random named with its energy (a baseline there is something to look at); "n/a" until
    every point is in."""
    from marl_mec.studies.headline import below_random

    def row(*energies, missing=0):
        return {
            "energy_J_mean": float(np.mean(energies)) if energies else float("nan"),
            "energy_J_per_seed": " ".join(str(e) for e in energies),
            "seeds": len(energies),
            "missing": missing,
        }

    floors = {9: 10.0, 11: 20.0}
    at_k = {9: {"redq": row(5.0, 5.0), "a2c": row(8.0, 10.5)}, 11: {"redq": row(10.0, 10.0), "a2c": row(19.0, 19.4)}}
    text, holds = below_random(at_k, floors, ["redq", "a2c"])
    assert holds is True
    assert "below random at 4 of 4 points by the mean" in text
    assert "closest: A2C at K = 11, 19.20 J against random's 20.00 J (4.0% below)" in text
    assert text.endswith("seeds at or above random: A2C at K = 9 (10.50 J)")
    at_k[11]["a2c"] = row(21.0, 20.0)  # one seed exactly at random counts as at or above it
    text, holds = below_random(at_k, floors, ["redq", "a2c"])
    assert holds is False and "3 of 4 points" in text and "(2.5% above)" in text
    assert "A2C at K = 11 (21.00 J), A2C at K = 11 (20.00 J)" in text
    at_k[11]["redq"] = row(10.0, missing=1)
    text, holds = below_random(at_k, floors, ["redq", "a2c"])
    assert holds is None and "2 of 3 points" in text and text.endswith("(1 point not finished, e.g. redq at K = 11)")


def test_a_headline_point_counts_its_seeds_in_words():
    from marl_mec.studies.headline import _fmt

    row = {"energy_J_mean": 9.35, "energy_J_ci_lo": 9.31, "energy_J_ci_hi": 9.39}
    assert _fmt(row | {"seeds": 1}) == "9.35 J [9.31, 9.39], 1 seed"
    assert _fmt(row | {"seeds": 5}).endswith("], 5 seeds")
