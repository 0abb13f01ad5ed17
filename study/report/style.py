"""The report's figure style, one home for every figure of pom-study (the report's sections
and the bench's figures): method colors, the error floor a log axis draws at, saving a
figure atomically, a legend only where there are curves."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from study.core.cache import atomic_path

# Errors below this are drawn at it and count as equal on the Pareto frontier: a thousandth
# of a texel is below what the references resolve (see the reference floor section).
EPS = 1e-3


def colors(methods: list[str]) -> dict[str, Any]:
    """One color per method, in order (tab10; tab20 dark then light past 10)."""
    import matplotlib

    if len(methods) <= 10:
        cmap = matplotlib.colormaps["tab10"]
        return {m: cmap(i) for i, m in enumerate(methods)}
    cmap = matplotlib.colormaps["tab20"]  # dark shades first, then the light ones
    order = [2 * i for i in range(10)] + [2 * i + 1 for i in range(10)]
    return {m: cmap(order[i % 20]) for i, m in enumerate(methods)}


def savefig(fig, path: Path) -> None:
    """Write ``fig`` as PNG at ``path`` (atomically) and close it."""
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    for ax in fig.axes:
        no_empty_log_axis(ax)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
    plt.close(fig)


def no_empty_log_axis(ax) -> None:
    """A log axis without one positive value (a view that sees nothing: every error is
    empty) cannot be drawn; make it linear and say so on the plot."""
    xs, ys = [], []
    for line in ax.get_lines():
        xs.append(np.asarray(line.get_xdata(), dtype=float).ravel())
        ys.append(np.asarray(line.get_ydata(), dtype=float).ravel())
    for coll in ax.collections:
        offsets = np.asarray(coll.get_offsets(), dtype=float).reshape(-1, 2)
        xs.append(offsets[:, 0])
        ys.append(offsets[:, 1])
    empty = False
    for scale, values, setter in ((ax.get_xscale(), xs, ax.set_xscale),
                                  (ax.get_yscale(), ys, ax.set_yscale)):
        data = np.concatenate(values) if values else np.zeros(0)
        if scale == "log" and not np.any(np.isfinite(data) & (data > 0)):
            setter("linear")
            empty = True
    if empty:
        ax.text(0.5, 0.5, "no data to draw", transform=ax.transAxes, ha="center",
                va="center", fontsize=8, color="0.4")



def legend_if_any(ax) -> None:
    """A small legend on ``ax``, if it has labelled curves (a table with none: no legend)."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7)


def figure_legend(fig, ax, max_columns: int, top: float) -> None:
    """One legend for a grid of plots, centered above it (at ``top`` in figure units), from
    the curves of ``ax``, at most ``max_columns`` entries a row."""
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper center", ncol=min(len(labels), max_columns),
               bbox_to_anchor=(0.5, top))
