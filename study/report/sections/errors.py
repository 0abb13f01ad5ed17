"""The results' error figures by kind: occlusion, silhouettes and self-shadows each against
step count (:func:`kind_section`), then every kind against view elevation, and the cost
(error against fetches and frame time, with the Pareto frontier)."""

from __future__ import annotations

import math
from pathlib import Path

from study.core import metrics as metric_registry
from study.core.metrics import LABELS
from study.report.document import (
    ERROR_METRICS,
    Doc,
    Report,
    adaptive_rows,
    baseline_methods,
    cost_points,
    pareto_front,
    step_methods,
)
from study.report.style import (
    cached_figure,
    elevation_axes,
    figure_legend,
    legend_if_any,
    log_y,
    savefig,
)
from study.report.style import colors as method_colors

# The results by error kind: (metric group of study.core.metrics, heading, caption).
KINDS = (
    ("occlusion", "Occlusion", "UV error (p95, texels) against steps, per elevation; dashed: "
     "methods without a search."),
    ("silhouette", "Silhouettes", "Silhouette error (1 - IoU of coverage) against steps, per "
     "elevation; dashed: methods without a search. The flat quad's holes at grazing views "
     "are the subject of the volume mode below."),
    ("shadow", "Self-shadows", "Shadow error against steps, per elevation: mean |visibility "
     "difference|, the hard shadows' disagreement and its two parts, occlusion (both "
     "renderers face the light; does the light ray escape?) and terminator (they disagree on "
     "facing it); grey band: the measured shadow floor where it is not 0. Shadow error counts "
     "only pixels whose UV is within a texel of the truth's, so for the methods without a "
     "search it covers little more than the top of the relief and is not comparable."),
)


def kind_section(group: str):
    """The section of one error kind: its heading and its error-against-steps figure (a
    ``write(doc, report)`` for :data:`study.report.build.SECTIONS`)."""
    _, title, caption = next(k for k in KINDS if k[0] == group)

    def write(doc: Doc, report: Report) -> None:
        doc.h(3, title)
        doc.figure(report.rel(cached_figure(report.cache, fig_error_vs_steps, report.df,
                                            report.figures, report.floor, group)),
                   caption, report.command)

    write.__name__ = f"write_{group}"
    return write


def write_cost(doc: Doc, report: Report) -> None:
    """The cost: error against fetches and frame time, with the Pareto frontier."""
    doc.h(3, "Error against cost")
    doc.figure(report.rel(cached_figure(report.cache, fig_error_vs_cost, report.df,
                                        report.figures)),
               "p95 UV error against height fetches per pixel (deterministic) and wall frame "
               "time (llvmpipe, noisy), with the Pareto frontier.", report.command)


def write_elevation(doc: Doc, report: Report) -> None:
    """Every error kind against the view's elevation at one step count."""
    doc.h(3, "Error against view elevation")
    doc.figure(report.rel(cached_figure(report.cache, fig_error_vs_elevation, report.df,
                                        report.figures)),
               "Error against elevation at 16 steps, down to grazing.", report.command)


def fig_error_vs_steps(df, out: Path, floor=None, group: str | None = None) -> Path:
    """Error against step count, one curve per method; rows: the plotted metrics of
    ``group`` (a metric group: silhouette, occlusion, shadow; None: all of them, in order);
    columns: view elevation. Mean over scenes, azimuths and lights. The measured shadow floor
    (``floor``: the floor table's ``shadow_floor_disagree``, the truth against the exact
    shadow ray) is a grey band, its range over the column's views, on the total's row.
    Saved as ``error_vs_steps_<group>.png`` (``error_vs_steps.png`` for all)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = step_methods(df)
    base = baseline_methods(df)
    colors = method_colors(methods + base)
    elevations = sorted(df["elevation"].unique(), reverse=True)
    metrics = [m for m in ERROR_METRICS if m in df and df[m].notna().any()
               and (group is None or metric_registry.get(m).group == group)]
    if not metrics:  # a run without that kind: an empty panel of the kind's first metric
        metrics = [next(m for m in ERROR_METRICS
                        if group is None or metric_registry.get(m).group == group)]
    fig, axes = plt.subplots(len(metrics), len(elevations), squeeze=False,
                             figsize=(3.2 * len(elevations), 2.6 * len(metrics)), sharex=True)
    for r, metric in enumerate(metrics):
        for c, el in enumerate(elevations):
            ax = axes[r][c]
            sub = df[df["elevation"] == el]
            for m in methods:
                g = sub[(sub["method"] == m) & sub["steps"].notna()].groupby("steps")[metric].mean()
                if g.notna().any():
                    ax.plot(g.index.astype(float), g.values, "o-", ms=3,
                            color=colors[m], label=m)
            for m in base:
                v = sub[sub["method"] == m][metric].mean()
                if not math.isnan(v):
                    ax.axhline(v, color=colors[m], ls="--", lw=1, label=m)
            band = _floor_band(floor, el) if metric == "shadow_disagree" else None
            if band is not None:
                ax.axhspan(band[0], max(band[1], band[0] * 1.2), color="0.85", zorder=0,
                           label="shadow floor")
            ax.set_xscale("log", base=2)
            log_y(ax)
            if r == 0:
                ax.set_title(f"elevation {el:g} deg")
            if c == 0:
                ax.set_ylabel(ERROR_METRICS[metric])
            if r == len(metrics) - 1:
                ax.set_xlabel("steps")
            ax.grid(alpha=0.3, which="both")
    figure_legend(fig, axes[0][0], 2 * len(elevations))
    path = out / ("error_vs_steps.png" if group is None else f"error_vs_steps_{group}.png")
    savefig(fig, path)
    return path


def _floor_band(floor, elevation: float) -> tuple[float, float] | None:
    """(min, max) of the shadow floor over the floor table's views at ``elevation``."""
    if floor is None or "shadow_floor_disagree" not in floor:
        return None
    v = floor[floor["elevation"] == elevation]["shadow_floor_disagree"].dropna()
    return (float(v.min()), float(v.max())) if len(v) else None


def fig_error_vs_cost(df, out: Path) -> Path:
    """UV error p95 against fetches per pixel and against frame time, every method and step
    count (mean over all settings), with the Pareto frontier (on the left, the findings'
    :func:`~study.report.document.fetch_front`)."""
    import matplotlib.pyplot as plt

    methods = step_methods(df) + baseline_methods(df)
    colors = method_colors(methods)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, cost, xlabel in ((axes[0], "fetches_mean", LABELS["fetches_mean"]),
                             (axes[1], "wall_ms", LABELS["wall_ms"] + " (llvmpipe)")):
        pts = cost_points(df, cost)
        for m in methods:
            mp = [p for p in pts if p[2].split(" ")[0] == m]
            if mp:
                ax.scatter([max(p[0], 0.5 if cost == "fetches_mean" else 1e-3) for p in mp],
                           [p[1] for p in mp], s=18, color=colors[m], label=m)
        front = pareto_front([p for p in pts if p[0] > 0] if cost == "fetches_mean" else pts)
        ax.step([p[0] for p in front], [p[1] for p in front], where="post",
                color="k", lw=1.2, label="Pareto frontier")
        for p in front:
            ax.annotate(p[2], (p[0], p[1]), fontsize=6, xytext=(3, 3),
                        textcoords="offset points")
        ax.set_xscale("log")
        log_y(ax)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ERROR_METRICS["uv_err_p95"])
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=7, loc="lower left")
    path = out / "error_vs_cost.png"
    savefig(fig, path)
    return path


def fig_error_vs_elevation(df, out: Path, steps: int = 16) -> Path:
    """Error against view elevation at a fixed step count (and POM's adaptive default),
    mean over scenes, azimuths and lights."""
    import matplotlib.pyplot as plt

    methods = step_methods(df)
    base = baseline_methods(df)
    colors = method_colors(methods + base)
    metrics = [m for m in ERROR_METRICS if m in df and df[m].notna().any()]
    fig, axes = plt.subplots(1, len(metrics), figsize=(4.2 * len(metrics), 3.6), squeeze=False)
    for ax, metric in zip(axes[0], metrics, strict=True):
        for m in methods:
            g = df[(df["method"] == m) & (df["steps"] == steps)].groupby("elevation")[metric].mean()
            if g.notna().any():
                ax.plot(g.index, g.values, "o-", ms=3, color=colors[m],
                        label=f"{m} {steps}")
        for m in base:
            g = df[df["method"] == m].groupby("elevation")[metric].mean()
            if g.notna().any():
                ax.plot(g.index, g.values, "--", color=colors[m], label=m)
        ad = adaptive_rows(df)
        for m in sorted(ad["method"].unique()):
            g = ad[ad["method"] == m].groupby("elevation")[metric].mean()
            ax.plot(g.index, g.values, "s:", ms=4, color=colors[m],
                    label=f"{m} default")
        elevation_axes(ax, ERROR_METRICS[metric])
    legend_if_any(axes[0][0])
    fig.tight_layout()
    path = out / "error_vs_elevation.png"
    savefig(fig, path)
    return path

