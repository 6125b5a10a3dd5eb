"""``headline.md``: the paper's headline claims beside ours, each ordering with whether it holds (and
significantly), checked where the figures that carry them are in the batch; and every learner's energy as a ratio
to the optimisation reference at every point of the figures."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np

from marl_mec.config import load_config
from marl_mec.evaluation import significance
from marl_mec.studies.files import Figure, ReproduceProfile
from marl_mec.studies.points import DEFAULT_JITTER, Batch, Point, figure_points, method_name, task_label
from marl_mec.studies.tables import per_seed, summaries

# The task sizes (bits) of the paper's task-size percentages.
MID_TASK = (1.5e6, 1.75e6)


class Claim(Protocol):
    """A claim's row: the claim, the paper's words, ours, whether it holds (None when a point is missing) and, for
    a claim judged over training seeds, whether it holds significantly (None: judged by the value alone)."""

    def __call__(
        self, text: str, paper: str, ours: str, holds: bool | None, significant: bool | None = None
    ) -> None: ...


# A point's row of ``Batch.row`` by (method, users[, jitter[, task]]).
At = Callable[..., dict[str, Any]]


# -------------------------------------------------------------------------------------------- headline
def _less(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any]:
    """The ordering "a uses less energy than b" over the training seeds of two rows of ``Batch.row``."""
    return significance.ordering(per_seed(a), per_seed(b))


def _slope(xs: Sequence[float], ys: Sequence[float]) -> float:
    """The least-squares slope of ys on xs over their finite points (NaN with fewer than two: a run failed)."""
    x, y = np.asarray(xs, float), np.asarray(ys, float)
    ok = np.isfinite(x) & np.isfinite(y)
    return float(significance.least_squares_slope(x[ok], y[ok])) if ok.sum() >= 2 else float("nan")


def _num(x: float, spec: str, unit: str = "") -> str:
    """``x`` in ``spec`` with its unit, or "not finished" where its point is missing (NaN)."""
    return f"{x:{spec}}{unit}" if not math.isnan(x) else "not finished"


def _complete(*rows: dict[str, Any]) -> bool:
    """Whether each row's point has every seed asked for (a point with none yet, or only some, is not)."""
    return all(not math.isnan(r["energy_J_mean"]) and not r.get("missing", 0) for r in rows)


def _at_point(x: float, spec: str, unit: str, *rows: dict[str, Any]) -> str:
    """A claim's number at one point, from ``rows``: "not finished" while it has no seed, and how many seeds it
    has so far while it has only some ("1.79 J (2 of 3 seeds)"; each partial row's, in the order of ``rows``, where
    more than one is: "(2 of 3 and 1 of 3 seeds)")."""
    partial = [
        f"{r['seeds']} of {r['seeds'] + r['missing']}" for r in rows if r.get("missing", 0) and r.get("seeds", 0)
    ]
    some = f" ({' and '.join(partial)} seeds)" if partial else ""
    return _num(x, spec, unit) + ("" if math.isnan(x) else some)


def _once_complete(rows: Sequence[dict[str, Any]], holds: bool) -> bool | None:
    """A claim over several points judged only once each has all its seeds (None until then: not a "no")."""
    return holds if _complete(*rows) else None


def _claims_into(lines: list[str]) -> Claim:
    """A claim's table row appended to ``lines``: "n/a" where a point is missing (``holds`` None, or a number that
    reads nan); a claim that holds says whether significantly where it was judged over training seeds."""

    def claim(text: str, paper: str, ours: str, holds: bool | None, significant: bool | None = None) -> None:
        verdict = "n/a" if "nan" in ours or holds is None else ("yes" if holds else "**no**")
        if verdict == "yes" and significant is not None:
            verdict = "yes, significant" if significant else "yes (not significant)"
        lines.append(f"| {text} | {paper} | {ours} | {verdict} |")

    return claim


def every_k_orderings(r: dict[str, dict[str, Any]]) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any]]:
    """The orderings behind the claims over K at one K, from the rows of its methods: REDQ < PPO, PPO < A2C, and
    the next worst (the method other than random move with the most energy, among those finished) < random move."""
    others = [m for m in r if m != "random_move" and not math.isnan(r[m]["energy_J_mean"])]
    next_worst = max(others, key=lambda m: r[m]["energy_J_mean"]) if others else "redq"
    return _less(r["redq"], r["ppo"]), _less(r["ppo"], r["a2c"]), _less(r[next_worst], r["random_move"])


def _unfinished(at_k: dict[int, dict[str, dict[str, Any]]], methods: Sequence[str]) -> list[str]:
    return [f"{m} at K = {k}" for k, r in at_k.items() for m in methods if not _complete(r[m])]


def _not_finished(at_k: dict[int, dict[str, dict[str, Any]]], methods: Sequence[str]) -> str:
    """The claim's points not finished, said in its row ("" when every one is in)."""
    missing = _unfinished(at_k, methods)
    return f" ({significance.counted(len(missing), 'point')} not finished, e.g. {missing[0]})" if missing else ""


def _count(at_k: dict[int, dict[str, dict[str, Any]]], methods: Sequence[str], held: dict[int, bool]) -> str:
    """ "n of m K": at how many of the K where every point the claim needs is in it holds (and of how many K in all,
    while some are not)."""
    done = [k for k in at_k if not _unfinished({k: at_k[k]}, methods)]
    return f"{sum(held[k] for k in done)} of {len(done)} K" + (
        f" finished (of {len(at_k)})" if len(done) < len(at_k) else ""
    )


def _judged(at_k: dict[int, dict[str, dict[str, Any]]], methods: Sequence[str], held: dict[int, bool]) -> bool | None:
    """A claim over every K, judged only once every point it needs is in (a missing point is not a "no")."""
    return _once_complete([r[m] for r in at_k.values() for m in methods], all(held.values()))


def below_random(
    at_k: dict[int, dict[str, dict[str, Any]]], floors: dict[int, float], methods: Sequence[str]
) -> tuple[str, bool | None]:
    """ "Every learner beats uniform random actions at every K", by the mean, from the rows of ``methods`` at each K
    and uniform random's energy there (``floors``): at how many finished points it holds, the closest one, and every
    seed that ends at or above random (a baseline there is a bug to look for, or a weakness to say)."""
    done = [(k, m) for k in at_k for m in methods if _complete(at_k[k][m])]
    if not done:
        return "no point finished" + _not_finished(at_k, methods), None
    saving = {(k, m): 100 * (1 - at_k[k][m]["energy_J_mean"] / floors[k]) for k, m in done}
    k, m = min(saving, key=lambda km: saving[km])
    seeds = [
        f"{method_name(b)} at K = {j} ({e:.2f} J)" for j, b in done for e in per_seed(at_k[j][b]) if e >= floors[j]
    ]
    text = (
        f"below random at {sum(s > 0 for s in saving.values())} of {len(done)} points by the mean; closest: "
        f"{method_name(m)} at K = {k}, {at_k[k][m]['energy_J_mean']:.2f} J against random's {floors[k]:.2f} J "
        f"({abs(saving[k, m]):.1f}% {'below' if saving[k, m] > 0 else 'above'}); seeds at or above random: "
        + (", ".join(seeds) if seeds else "none")
        + _not_finished(at_k, methods)
    )
    held = {j: all(at_k[j][b]["energy_J_mean"] < floors[j] for b in methods) for j in at_k}
    return text, _judged(at_k, methods, held)


def _fmt(r: dict[str, Any]) -> str:
    return f"{r['energy_J_mean']:.2f} J [{r['energy_J_ci_lo']:.2f}, {r['energy_J_ci_hi']:.2f}], {significance.seed_count(r['seeds'])}"


def headline(batch: Batch, figures: dict[str, Figure]) -> str:
    """The paper's headline results beside ours, each ordering with whether it holds (and significantly), and
    every learner's ratio to the optimisation reference; written to ``headline.md``. The paper's claims are
    checked where the figures that carry them (``users``, ``task-size``, ``jitter``) are in the batch; every
    figure's points enter the ratio table."""
    p = batch.p
    k0 = p.default_users
    row = batch.row
    cfg = load_config(None, Point("redq", k0).overrides(p, 0, {}))
    lines = [
        f"# Reproduction, profile `{batch.profile}`",
        "",
        f"{batch.seeds} training seeds per learner"
        + (f" ({batch.headline_seeds} at K = {k0}, the headline point)" if batch.headline_seeds != batch.seeds else "")
        + f", {cfg.run.total_steps:,} environment steps each; every policy "
        f"evaluated on the same {cfg.run.eval_episodes} evaluation seeds; [lo, hi] is the 95% percentile bootstrap "
        "interval over training seeds. An ordering A < B gives the saving, the difference of means with its "
        'bootstrap interval and the probability of improvement P(A < B); it is "significant" only where the '
        "interval of the difference excludes 0. A trend (grows, rises) gives the least-squares slope of the means "
        "over the x of its figure with the slope's bootstrap interval, every point's seeds resampled on their own; "
        "it is significant where that interval lies above 0. A bound (outage < 10%) is significant where every "
        "point's interval lies under it. Other claims hold or not by the mean. PPO and A2C use the sweep's choice "
        "(`sweep.csv`).",
        "",
        "| claim | paper | ours | holds? |",
        "|---|---|---|---|",
    ]

    claim = _claims_into(lines)

    def ordered(text: str, paper: str, a: dict[str, Any], b: dict[str, Any]) -> None:
        o = _less(a, b)
        lines.append(
            f"| {text} | {paper} | {significance.describe(o)} ({_fmt(a)} vs {_fmt(b)}) | {significance.verdict(o)} |"
        )

    if "users" in figures:
        # The paper's K = 15 and 17; a profile without them compares at its default and its largest K.
        for paper_k, k, paper_pct in (
            (15, 15 if 15 in p.users else k0, (21.9, 35.4)),
            (17, 17 if 17 in p.users else max(p.users), (24.8, 38.8)),
        ):
            redq, ppo, a2c = (row(Point(m, k)) for m in ("redq", "ppo", "a2c"))
            where = f"K = {k}" + ("" if k == paper_k else f" (paper: K = {paper_k})")
            for other, name, ref_pct in ((ppo, "PPO", paper_pct[0]), (a2c, "A2C", paper_pct[1])):
                ordered(f"REDQ uses less energy than {name}, {where}", f"{ref_pct}% less", redq, other)
        ks = list(p.users)
        every = ("redq", "ppo", "a2c", "random_move", "no_compression")  # the methods of the claims over K
        at_k = {k: {m: row(Point(m, k)) for m in every} for k in ks}
        per_k = {k: every_k_orderings(r) for k, r in at_k.items()}
        trio = ("redq", "ppo", "a2c")
        order = {
            k: r["redq"]["energy_J_mean"] < r["ppo"]["energy_J_mean"] < r["a2c"]["energy_J_mean"]
            for k, r in at_k.items()
        }
        worst = {k: max(r, key=lambda m: r[m]["energy_J_mean"]) == "random_move" for k, r in at_k.items()}
        sig = [{k: o[i]["significant"] for k, o in per_k.items()} for i in range(3)]
        claim(
            "REDQ < PPO < A2C at every K",
            "holds",
            f"holds at {_count(at_k, trio, order)} by the mean; significant at {_count(at_k, trio, sig[0])} "
            f"(REDQ < PPO) and {_count(at_k, trio, sig[1])} (PPO < A2C): see the orderings at every K below"
            + _not_finished(at_k, trio),
            _judged(at_k, trio, order),
        )
        claim(
            "random move is the worst at every K",
            "holds",
            f"worst at {_count(at_k, every, worst)} by the mean; above the next worst significantly at "
            f"{_count(at_k, every, sig[2])}" + _not_finished(at_k, every),
            _judged(at_k, every, worst),
        )
    if "task-size" in figures and MID_TASK in p.tasks:
        r = {m: row(Point(m, k0, DEFAULT_JITTER, MID_TASK)) for m in ("redq", "ppo", "a2c", "random_move")}
        for m, ref_pct in (("ppo", 21.5), ("a2c", 33.9), ("random_move", 49.8)):
            ordered(
                f"REDQ uses less than {method_name(m)}, D in [1.5, 1.75] Mbit, K = {k0}",
                f"{ref_pct}% less",
                r["redq"],
                r[m],
            )
    scheme_claims(p, figures, lambda m, *at: row(Point(m, *at)), "REDQ", claim)
    # The floor: no tuned baseline may lose to uniform random actions on the same seeds.
    from marl_mec.evaluation.evaluate import random_reference

    # Uniform random at K = k0 and at every K of the users figure, each computed once.
    def config_at(k: int) -> Any:
        return cfg if k == k0 else load_config(None, Point("redq", k).overrides(p, 0, {}))

    ks_floor = dict.fromkeys([k0, *(p.users if "users" in figures else ())])
    floors = {k: random_reference(config_at(k))["energy_J_mean"] for k in ks_floor}
    random = floors[k0]
    ref0 = row(Point("reference", k0))
    ref_runs = summaries([batch.run_dir(Point("reference", k0), 0)])
    ref_ci = ref_runs[0]["energy_J_ci95"] if ref_runs else float("nan")  # Student-t over evaluation episodes
    learners = [
        m for m in ("redq", "ppo", "a2c") if any(pt.method == m for f in figures.values() for pt in figure_points(f, p))
    ]
    beat = {m: row(Point(m, k0)) for m in learners}
    claim(
        f"every learner beats uniform random actions, K = {k0}",
        "(not stated)",
        f"random {random:.2f} J ({random / ref0['energy_J_mean']:.2f}x reference); "
        + ", ".join(f"{method_name(m)} {_fmt(r)}" for m, r in beat.items()),
        all(r["energy_J_mean"] < random for r in beat.values()) if beat else None,
    )
    if "users" in figures and learners:
        claim(
            "every learner beats uniform random actions at every K",
            "(not stated)",
            *below_random({k: {m: row(Point(m, k)) for m in learners} for k in p.users}, floors, learners),
        )
    if "users" in figures:
        lines += [
            "",
            "## The orderings at every K",
            "",
            "Each of the claims over K, point by point, over the training seeds (the next worst: the method other "
            "than random move with the most energy there).",
            "",
            "| K | REDQ < PPO | PPO < A2C | next worst < random move |",
            "|---|---|---|---|",
        ]
        lines += [
            f"| {k} | " + " | ".join(f"{significance.describe(o)}: {significance.verdict(o)}" for o in per_k[k]) + " |"
            for k in ks
        ]
    lines += optimiser_claims(batch, figures)
    # Every learner's distance from direct optimisation, at every point of the figures.
    lines += [
        "",
        "## Energy as a ratio to the optimisation reference (same scenario, same evaluation seeds)",
        "",
        f"The reference at K = {k0}: {ref0['energy_J_mean']:.2f} J (it does not learn: one run; its 95% interval "
        f"over the evaluation episodes is ± {ref_ci:.2f} J). The last column divides by the reference of the "
        "method's own scheme (the optimiser flying random moves, not compressing, ignoring the jitter, or without "
        "jitter), so a scheme's learner is measured against what its scheme allows.",
        "",
        "| figure | method | points | ratio to reference: mean (min – max) | to its scheme's reference |",
        "|---|---|---|---|---|",
    ]

    def spread(values: list[float]) -> str:
        return f"{np.mean(values):.2f} ({min(values):.2f} – {max(values):.2f})"

    for fig, spec in figures.items():
        if spec.plot == "trajectory":
            continue
        pts = figure_points(spec, p)
        for m in dict.fromkeys(pt.method for pt in pts):
            rows = [row(pt) for pt in pts if pt.method == m]
            rows = [r for r in rows if not math.isnan(r["ratio_to_reference"])]
            if rows:
                lines.append(
                    f"| {fig} | {method_name(m)} | {len(rows)} | {spread([r['ratio_to_reference'] for r in rows])} "
                    f"| {spread([r['ratio_to_scheme_reference'] for r in rows])} |"
                )
    text = "\n".join(lines) + "\n"
    (batch.out / "headline.md").write_text(text)
    return text


def _over_seeds(rows: Sequence[dict[str, Any]]) -> bool:
    """Whether the rows come from several training seeds, so that a claim on them has an interval to be judged by
    (the optimiser's rows are one run a point: judged by the value alone)."""
    return any(r.get("seeds", 0) > 1 for r in rows)


def _trend_text(t: dict[str, Any], slope: float, scale: float, spec: str, unit: str) -> str:
    """A trend's slope (``slope``, of the rows' means) in words, with its bootstrap interval where it has one."""
    if math.isnan(slope) or t["fixed"]:
        return f"slope {_num(scale * slope, spec, unit)}"
    return f"slope {scale * slope:{spec}}{unit} [{scale * t['lo']:{spec}}, {scale * t['hi']:{spec}}]"


def _rises_significantly(t: dict[str, Any]) -> bool | None:
    """A rising trend's significance: its slope's interval above 0 (None where there is no interval: one run a point)."""
    return None if t["fixed"] else t["significant"] and t["lo"] > 0


def scheme_claims(p: ReproduceProfile, figures: dict[str, Figure], at: At, proposed: str, claim: Claim) -> None:
    """The paper's claims about its schemes (compression over K, conventional against proposed, the outage over the
    jitter) on the rows ``at(method, users, jitter, task)`` gives: the learners' or the optimiser's under each
    scheme. ``proposed`` names the robust method in the text. Over training seeds, a trend gives its slope's
    bootstrap interval (``significance.trend``), the conventional scheme's saving each point's ordering, and the
    outage bound whether every point's interval lies under it."""
    k0 = p.default_users
    if "users" in figures:
        ks = list(p.users)
        pairs = [(at("no_compression", k), at("redq", k)) for k in ks]
        gaps = [a["energy_J_mean"] - b["energy_J_mean"] for a, b in pairs]
        slope = _slope(ks, gaps)
        t = significance.trend(ks, [per_seed(a) for a, _ in pairs], [per_seed(b) for _, b in pairs])
        claim(
            "compression saves more as K grows",
            "grows",
            f"saving (no compression - {proposed}): "
            + ", ".join(f"K={k}: {_at_point(g, '.2f', ' J', *ab)}" for k, g, ab in zip(ks, gaps, pairs, strict=True))
            + "; "
            + _trend_text(t, slope, 1.0, ".3f", " J/user"),
            _once_complete([r for ab in pairs for r in ab], slope > 0),
            _rises_significantly(t),
        )
    if "task-size" in figures:
        pairs = [(at("conventional", k0, DEFAULT_JITTER, d), at("redq", k0, DEFAULT_JITTER, d)) for d in p.tasks]
        below = [100.0 * (1.0 - a["energy_J_mean"] / b["energy_J_mean"]) for a, b in pairs]
        seeded = _over_seeds([r for ab in pairs for r in ab])
        orders = [_less(a, b) for a, b in pairs]
        done = [o for o, ab in zip(orders, pairs, strict=True) if _complete(*ab)]
        claim(
            "conventional (no jitter) slightly below proposed in energy",
            "slightly below",
            "conventional below by "
            + ", ".join(
                f"D {task_label(d)} Mbit: {_at_point(b, '.1f', '%', *ab)}"
                for d, b, ab in zip(p.tasks, below, pairs, strict=True)
            )
            + (
                f"; significantly at {sum(o['significant'] for o in done)} of {len(done)} finished D"
                if seeded and done
                else ""
            ),
            _once_complete([r for ab in pairs for r in ab], all(b > 0 for b in below)),
            all(o["significant"] for o in orders) if seeded else None,
        )
    if "jitter" in figures:
        eps = list(p.jitters)
        prop = [at("redq", k0, e) for e in eps]
        untr = [at("untreated", k0, e) for e in eps]
        prop_out, untr_out = [r["outage_rate"] for r in prop], [r["outage_rate"] for r in untr]
        seeded = _over_seeds(prop)
        top = max(((r["outage_rate_ci_hi"], e) for e, r in zip(eps, prop, strict=True) if _complete(r)), default=None)
        claim(
            "proposed outage < 10% at every eps0",
            "< 10%",
            ", ".join(
                f"{e:g} m: {_at_point(100 * r['outage_rate'], '.1f', '%', r)}" for e, r in zip(eps, prop, strict=True)
            )
            + (f"; the intervals' highest end {100 * top[0]:.1f}% ({top[1]:g} m)" if seeded and top else ""),
            _once_complete(prop, all(o < 0.10 for o in prop_out)),
            all(r["outage_rate_ci_hi"] < 0.10 for r in prop) if seeded else None,
        )
        rise = _slope(eps, untr_out)
        t = significance.trend(eps, [per_seed(r, "outage_rate") for r in untr])
        claim(
            "untreated outage rises with eps0",
            "rises",
            ", ".join(
                f"{e:g} m: {_at_point(100 * r['outage_rate'], '.1f', '%', r)}" for e, r in zip(eps, untr, strict=True)
            )
            + "; "
            + _trend_text(t, rise, 100.0, ".2f", " %/m"),
            _once_complete(untr, rise > 0),
            _rises_significantly(t),
        )


def optimiser_claims(batch: Batch, figures: dict[str, Figure]) -> list[str]:
    """The paper's claims about its schemes judged on the optimisation reference under each method's scheme (one
    run a point, nothing learned): what the model allows each scheme, apart from how well a learner finds it."""
    p, k0 = batch.p, batch.p.default_users
    lines = [
        "",
        "## The schemes' claims by the optimiser (no learning)",
        "",
        "The same claims, judged on the optimisation reference run under each method's scheme at every point of the "
        "figures (one run a point, evaluated on the same seeds; by the mean): what the model itself allows each "
        "scheme, apart from how well a learner finds it.",
        "",
        "| claim | paper | the optimiser under each scheme | holds? |",
        "|---|---|---|---|",
    ]

    def at(method: str, *where: Any) -> dict[str, Any]:  # the reference of the method's scheme at that point
        return batch.row(Point(method, *where).scheme_reference())

    claim = _claims_into(lines)

    def more(a: dict[str, Any], b: dict[str, Any]) -> float:
        """How much more energy ``a`` uses than ``b``, in percent of ``b``."""
        return 100.0 * (a["energy_J_mean"] / b["energy_J_mean"] - 1.0)

    if "users" in figures:
        ks = list(p.users)
        rand = [more(at("random_move", k), at("redq", k)) for k in ks]
        claim(
            "random move costs more than a planned flight at every K",
            "holds",
            "random move above the reference by "
            + ", ".join(f"K={k}: {x:+.1f}%" for k, x in zip(ks, rand, strict=True)),
            all(x > 0 for x in rand),
        )
    if "task-size" in figures and MID_TASK in p.tasks:
        a, b = at("redq", k0, DEFAULT_JITTER, MID_TASK), at("random_move", k0, DEFAULT_JITTER, MID_TASK)
        claim(
            f"a planned flight uses less than random move, D in [1.5, 1.75] Mbit, K = {k0}",
            "49.8% less (REDQ)",
            f"{-more(a, b):.1f}% less ({a['energy_J_mean']:.2f} J vs {b['energy_J_mean']:.2f} J)",
            a["energy_J_mean"] < b["energy_J_mean"],
        )
    scheme_claims(p, figures, at, "reference", claim)
    return lines
