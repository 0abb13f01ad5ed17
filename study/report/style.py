"""The report's figure style, one home for every figure of pom-study (the report's sections
and the bench's figures): method colors, zeros on a log axis, saving a figure atomically, a
legend only where there are curves."""

from __future__ import annotations

import functools
import hashlib
import inspect
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from study.core.cache import CODE_SOURCES, BadEntry, Cache, atomic_path, write_bytes_atomic

# Errors below this count as equal on the Pareto frontier (study.report.document): a
# thousandth of a texel is below what the references resolve (the reference floor section).
# Figures draw every value as it is (see zeros_on_log_axis).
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


def use_agg() -> None:
    """Draw with matplotlib's Agg backend (files, no display), without importing matplotlib
    where nothing has yet: a report whose figures all come from the cache never does."""
    import os
    import sys

    if "matplotlib" in sys.modules:
        sys.modules["matplotlib"].use("Agg")
    else:
        os.environ["MPLBACKEND"] = "Agg"


def savefig(fig, path: Path) -> None:
    """Write ``fig`` as PNG at ``path`` (atomically) and close it."""
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    for ax in fig.axes:
        zeros_on_log_axis(ax)
        no_empty_log_axis(ax)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
    plt.close(fig)


def _log_axis_data(ax) -> tuple[list, list]:
    """The lines and scatter collections of ``ax`` (what its y data is made of)."""
    return list(ax.get_lines()), [c for c in ax.collections if hasattr(c, "get_offsets")]


def _y_values(ax) -> np.ndarray:
    """Every finite y value drawn on ``ax`` (lines and scatter points)."""
    lines, collections = _log_axis_data(ax)
    ys = [np.asarray(line.get_ydata(), dtype=float).ravel() for line in lines]
    ys += [np.asarray(c.get_offsets(), dtype=float).reshape(-1, 2)[:, 1] for c in collections]
    data = np.concatenate(ys) if ys else np.zeros(0)
    return data[np.isfinite(data)]


def log_y(ax) -> None:
    """Make ``ax``'s y axis logarithmic once its curves are drawn, where that can show them:
    a panel with no positive value stays linear (its zeros are drawn at 0), one whose values
    are all equal gets a decade around them (matplotlib would warn and guess)."""
    values = _y_values(ax)
    positive = values[values > 0]
    if not positive.size:
        return
    ax.set_yscale("log")
    if positive.min() == positive.max() and not np.any(values == 0):
        ax.set_ylim(positive.min() / 3.0, positive.max() * 3.0)


def zeros_on_log_axis(ax) -> None:
    """On a log y axis, draw an exact zero where a reader can see it: a decade below the
    smallest positive value of the panel, on a dotted line labelled "0". Every positive
    value is drawn as it is, so the axis spans what is plotted (no clipping floor); a panel
    without a zero is left alone."""
    if ax.get_yscale() != "log":
        return
    lines, collections = _log_axis_data(ax)
    finite = _y_values(ax)
    positive = finite[finite > 0]
    if not positive.size or not np.any(finite == 0):
        return
    zero = 10.0 ** (np.floor(np.log10(positive.min())) - 1)
    for line in lines:
        y = np.asarray(line.get_ydata(), dtype=float)
        if np.any(y == 0):
            line.set_ydata(np.where(y == 0, zero, y))
    for c in collections:
        offsets = np.asarray(c.get_offsets(), dtype=float).reshape(-1, 2)
        if np.any(offsets[:, 1] == 0):
            offsets[:, 1] = np.where(offsets[:, 1] == 0, zero, offsets[:, 1])
            c.set_offsets(offsets)
    for text in ax.texts:
        xy = getattr(text, "xy", None)
        if xy is not None and xy[1] == 0:
            text.xy = (xy[0], zero)
    ax.axhline(zero, color="0.5", ls=":", lw=0.8, zorder=0)
    ax.annotate("0", (1, zero), xycoords=("axes fraction", "data"), xytext=(-2, 1),
                textcoords="offset points", ha="right", va="bottom", fontsize=7, color="0.3")
    ax.relim()
    ax.autoscale_view(scalex=False)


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



def elevation_axes(ax, ylabel: str) -> None:
    """An error-against-elevation panel's axes: log error, the view elevation from
    straight down (90, left) to grazing (right), a grid."""
    log_y(ax)
    ax.set_xlabel("view elevation (deg; 90 = straight down)")
    ax.set_ylabel(ylabel)
    ax.invert_xaxis()
    ax.grid(alpha=0.3, which="both")


def legend_if_any(ax) -> None:
    """A small legend on ``ax``, if it has labelled curves (a table with none: no legend)."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7)


def figure_legend(fig, ax, max_columns: int, gap_in: float = 0.35) -> None:
    """One legend for a grid of plots, centered just above its top row (``gap_in`` inches
    above the axes, room for their titles), from the curves of ``ax``, at most
    ``max_columns`` entries a row. Placed from the axes' own positions, so a tall grid has no
    empty band between the legend and the plots."""
    handles, labels = ax.get_legend_handles_labels()
    if not labels:  # nothing drawn (a kind the run lacks): no legend
        return
    top = max(a.get_position().y1 for a in fig.axes)
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), max_columns),
               bbox_to_anchor=(0.5, top + gap_in / fig.get_figheight()))


# The code a figure's pixels depend on: the report package (the figure functions, this
# style, the document's helpers), the core and the experiments whose helpers they call.
FIGURE_SOURCES = (*CODE_SOURCES, "study/experiments", "study/report")


def frame_digest(df) -> str:
    """sha256 of a pandas table: column names, dtypes, index and every value (numbers by
    their bytes, anything else by its ``repr``: exact for floats, strings, lists, None)."""
    h = hashlib.sha256()
    h.update(json.dumps([[str(c) for c in df.columns], [str(t) for t in df.dtypes],
                         [repr(i) for i in df.index]]).encode())
    for k in range(df.shape[1]):
        values = df.iloc[:, k].to_numpy()
        if values.dtype.kind in "biufcmM":
            h.update(np.ascontiguousarray(values).tobytes())
        else:
            h.update(json.dumps([repr(v) for v in values]).encode())
    return h.hexdigest()


def _figure_input(value: Any) -> Any:
    import pandas as pd

    if isinstance(value, (pd.DataFrame, pd.Series)):
        return {"__frame__": frame_digest(value.to_frame() if isinstance(value, pd.Series)
                                          else value)}
    return value


def check_figure(arrays: dict[str, np.ndarray]) -> None:
    """Schema of a cached figure (raises BadEntry: it is drawn again): ``name`` a plain
    ``*.png`` file name, ``png`` the bytes of a PNG file."""
    name = str(arrays["name"])
    if arrays["name"].ndim != 0 or Path(name).name != name or not name.endswith(".png"):
        raise BadEntry(f"figure: {name!r} is not a PNG file name")
    png = arrays["png"]
    if png.dtype != np.uint8 or png.ndim != 1 or png[:8].tobytes() != b"\x89PNG\r\n\x1a\n":
        raise BadEntry("figure: png does not hold a PNG file")


@functools.cache
def _matplotlib_version() -> str:
    """matplotlib's installed version, read once per process (a figure key holds it)."""
    from importlib.metadata import version

    return version("matplotlib")


def cached_figure(cache: Cache | None, draw: Callable[..., Path], *args: Any,
                  extra: Any = None, **kwargs: Any) -> Path:
    """``draw(*args, **kwargs)`` (a ``fig_*`` function: it saves one PNG under its ``out``
    folder and returns the path), or the same PNG from ``cache`` where a figure of the same
    content key was drawn before. The key: the function's name, every argument but ``out``
    and ``cache`` (tables by :func:`frame_digest`), ``extra`` (what it reads besides its
    arguments: scene files), matplotlib's version and :data:`FIGURE_SOURCES`. So a figure is
    redrawn when the rows it draws or the code that draws it changed, and only then; a
    served figure is byte for byte the one drawing gives. No cache (or ``--no-cache``):
    drawn."""
    if cache is None or not cache.enabled:
        return draw(*args, **kwargs)
    bound = inspect.signature(draw).bind(*args, **kwargs)
    bound.apply_defaults()
    out = Path(bound.arguments["out"])
    inputs = {"figure": f"{draw.__module__}.{draw.__qualname__}",
              "matplotlib": _matplotlib_version(), "extra": extra,
              "args": {k: _figure_input(v) for k, v in bound.arguments.items()
                       if k not in ("out", "cache")}}
    key = cache.key("figure", inputs, FIGURE_SOURCES)
    found = cache.load_arrays("figure", key, required=("png", "name"), validate=check_figure)
    if found is not None:
        cache.hits["figure"] += 1
        path = out / str(found["name"])
        data = found["png"].tobytes()
        if not path.is_file() or path.read_bytes() != data:
            write_bytes_atomic(path, data)
        return path
    cache.misses["figure"] += 1
    path = Path(draw(*args, **kwargs))
    cache.save_arrays("figure", key, {"png": np.frombuffer(path.read_bytes(), np.uint8),
                                      "name": np.array(path.name)})
    return path

