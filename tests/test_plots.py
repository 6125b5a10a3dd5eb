"""Figures stay readable when a comparison holds many variants: distinct series styles and a legend that hides no
curve."""

from __future__ import annotations

import matplotlib
import pytest

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.image import imread  # noqa: E402

from marl_mec.studies.plots import LEGEND_INSIDE_MAX, finish_figure, legend_below, save_figure, series_style  # noqa: E402


def test_no_two_of_thirty_series_share_a_colour_and_line_style():
    styles = {tuple(sorted(series_style(i).items())) for i in range(30)}
    assert len(styles) == 30
    assert series_style(0) == {"color": "C0", "linestyle": "-"}  # the first ten are matplotlib's own cycle


def _figure(n_series: int, stem):
    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=50)
    for i in range(n_series):
        ax.plot([0, 1], [i, i + 1], **series_style(i), label=f"variant {i}")
    legend_box, axes_box = {}, {}

    def keep(event):  # the legend's and the axes' boxes as drawn, in display pixels
        legend_box["x0"] = ax.get_legend().get_window_extent().x0
        axes_box["x1"] = ax.get_window_extent().x1

    fig.canvas.mpl_connect("draw_event", keep)
    paths = finish_figure(fig, ax, stem)
    return paths, legend_box["x0"], axes_box["x1"]


def test_a_long_legend_moves_beside_the_axes_and_a_short_one_stays_inside(tmp_path):
    (png_long, _), legend_x0, axes_x1 = _figure(LEGEND_INSIDE_MAX + 3, tmp_path / "long")
    assert legend_x0 > axes_x1  # beside the axes: it covers no curve
    (png_short, _), legend_x0, axes_x1 = _figure(3, tmp_path / "short")
    assert legend_x0 < axes_x1
    assert imread(png_long).shape[1] > imread(png_short).shape[1]  # the figure widened for it, the axes did not shrink


def test_a_legend_gives_the_range_of_seeds_over_a_methods_points_not_the_fewest():
    from marl_mec.studies.points import method_label, method_name

    name = method_name("redq")
    assert method_label("redq", [5, 3, 3, 0]) == f"{name} (3–5 seeds)"  # 5 at the headline point, one not yet run
    assert method_label("redq", [3, 3]) == method_label("redq", 3) == f"{name} (3 seeds)"
    assert method_label("redq", [0, 0]) == f"{name} (0 seeds)"
    assert method_label("reference", [1, 1]) == method_name("reference")  # it does not learn: no seeds


def test_a_figure_redrawn_from_the_same_data_is_the_same_file(tmp_path):
    """A replot of a study whose data did not move leaves its committed figures byte for byte (the PDF carries no
    creation date), so that a diff of reports/ shows only the figures that changed."""
    import time

    first = [p.read_bytes() for p in _figure(3, tmp_path / "a")[0]]
    time.sleep(1.1)  # past the PDF date's one-second resolution
    second = [p.read_bytes() for p in _figure(3, tmp_path / "b")[0]]
    assert first == second


def test_series_at_the_same_x_are_drawn_apart_centred_on_it():
    """Two learners at one jitter (or five at one K) would hide one another's intervals: each is shifted by the same
    gap, in its order, and their middle stays on the true x."""
    from marl_mec.studies.plots import DODGE_SHARE, dodged

    xs = [0.5, 1.0, 2.0]
    two = [dodged(xs, i, 2, span=4.5) for i in range(2)]
    gap = DODGE_SHARE * 4.5
    assert two[0] == pytest.approx([x - gap / 2 for x in xs]) and two[1] == pytest.approx([x + gap / 2 for x in xs])
    five = [dodged([9.0], i, 5, span=8.0)[0] for i in range(5)]
    assert five == pytest.approx([9.0 + (i - 2) * DODGE_SHARE * 8.0 for i in range(5)])
    assert dodged(xs, 0, 1, span=4.5) == xs  # a single series keeps its x


def test_a_legend_below_the_axes_covers_neither_the_data_nor_the_x_label_and_is_saved_whole(tmp_path):
    """Intervals at every height (the jitter figure) leave no spot inside the axes: the legend goes under them, below
    the tick labels and the x label, however tall the figure, and the saved image holds all of it."""
    heights = {}
    for figsize in [(6.0, 2.5), (7.0, 4.5)]:  # short axes: a fixed fraction below them would reach the label
        fig, ax = plt.subplots(figsize=figsize, dpi=50)
        for i in range(6):
            ax.errorbar([0, 1, 2], [i, i + 1, i], yerr=[3, 3, 3], label=f"a method with a long name {i}")
        ax.set_xlabel("jitter std eps0 (m)")
        legend = legend_below(ax)
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        box = legend.get_window_extent(renderer)
        assert box.y1 < ax.xaxis.label.get_window_extent(renderer).y0  # under the x label, so under the axes too
        assert box.y1 < ax.get_window_extent(renderer).y0
        paths = save_figure(fig, tmp_path / f"below{figsize[0]}", bbox_inches="tight", bbox_extra_artists=[legend])
        heights[figsize] = imread(paths[0]).shape[0]
    # the saved image is taller than the axes' figure alone: the legend under them was kept, not cut off
    assert heights[(6.0, 2.5)] > 2.5 * 50
