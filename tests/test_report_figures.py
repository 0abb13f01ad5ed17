"""The report's figure style: every plotted value on the axes, zeros shown, legends next to
the plots, and no matplotlib warning (pyproject's filterwarnings turns the report's into
errors for the whole test run)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from study.report.style import figure_legend, log_y, savefig, use_agg, zeros_on_log_axis


@pytest.fixture()
def plt():
    use_agg()
    import matplotlib.pyplot as plt

    yield plt
    plt.close("all")


def test_tiny_values_are_inside_the_axis(plt, tmp_path):
    # an exact method's p95 of 2.5e-5 texel: the old fixed floor of 1e-3 hid it
    fig, ax = plt.subplots()
    ax.plot([1, 2, 4], [1.0, 0.01, 2.5e-5], "o-")
    log_y(ax)
    zeros_on_log_axis(ax)
    assert ax.get_yscale() == "log"
    assert ax.get_ylim()[0] <= 2.5e-5 <= ax.get_ylim()[1]
    savefig(fig, tmp_path / "f.png")


def test_a_zero_is_drawn_a_decade_below_the_smallest_value_and_labelled(plt):
    fig, ax = plt.subplots()
    ax.plot([1, 2, 4], [0.3, 0.002, 0.0], "o-")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        log_y(ax)
        zeros_on_log_axis(ax)
    y = np.asarray(ax.get_lines()[0].get_ydata(), dtype=float)
    # 0.002 is in the decade [1e-3, 1e-2): the zero goes one decade lower, at 1e-4
    assert y[2] == pytest.approx(1e-4)
    assert ax.get_ylim()[0] <= 1e-4
    assert any(t.get_text() == "0" for t in ax.texts)


def test_an_all_zero_panel_stays_linear_and_a_constant_one_gets_a_range(plt):
    fig, (a, b) = plt.subplots(1, 2)
    a.plot([1, 2], [0.0, 0.0])
    b.plot([1, 2], [0.01, 0.01])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # matplotlib warns on both when log is forced
        log_y(a)
        log_y(b)
        fig.canvas.draw()
    assert a.get_yscale() == "linear"
    lo, hi = b.get_ylim()
    assert b.get_yscale() == "log" and lo < 0.01 < hi


def test_the_figure_legend_sits_just_above_a_tall_grid(plt):
    # six rows of panels: the legend placed at a fixed fraction above the figure (the old
    # placement) left about 2 inches of empty figure between it and the first row
    fig, axes = plt.subplots(6, 3, figsize=(9.6, 15.6), squeeze=False)
    for ax in axes.ravel():
        ax.plot([1, 2], [1, 2], label="a")
        ax.set_title("elevation 90 deg")
    figure_legend(fig, axes[0][0], 10)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    legend = fig.legends[0].get_window_extent(renderer)
    top_of_titles = max(ax.title.get_window_extent(renderer).y1 for ax in axes[0])
    gap_in = (legend.y0 - top_of_titles) / fig.dpi
    assert -0.05 <= gap_in <= 0.3
