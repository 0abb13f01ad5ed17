"""The bench's figures, drawn from its tables (``bench.csv``, the fetch ratios of
``bench.json``): used by ``pom-study bench`` for its own output folder and by the report's
performance section for the report's. The bench itself writes tables only."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from study.experiments import bench
from study.report.style import colors as method_colors
from study.report.style import log_y, savefig


def draw(df, ratios: list[dict[str, Any]], out: Path) -> list[Path]:
    """Every bench figure into ``out``: error against frame time and against fetches, and
    the fetch ratio where there are ratios."""
    paths = [fig_bench_error_vs_cost(df, out, "wall_ms"),
             fig_bench_error_vs_cost(df, out, "fetches_view_mean")]
    if ratios:
        paths.append(fig_fetch_ratio(ratios, out))
    return paths




def _curves(df, cost: str) -> dict[str, tuple[list[float], list[float], list[Any]]]:
    """Per method: mean cost and mean p95 UV error over settings, by step count."""
    out: dict[str, tuple[list[float], list[float], list[Any]]] = {}
    for m, steps in bench.configs(df):
        rows = bench.rows_of(df, m, steps)
        x, y = rows[cost].mean(), rows["uv_err_p95"].mean()
        if not (np.isfinite(x) and np.isfinite(y)):
            continue
        xs, ys, ss = out.setdefault(m, ([], [], []))
        xs.append(float(x))
        ys.append(float(y))
        ss.append(steps)
    return out


def fig_bench_error_vs_cost(df, out: Path, cost: str = "wall_ms") -> Path:
    """p95 UV error (mean over settings) against ``cost`` (``wall_ms`` or
    ``fetches_view_mean``), one curve per method over its step counts; a method's own
    default (POM adaptive, quadtree until the hit) and methods without steps are markers."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curves = _curves(df, cost)
    colors = method_colors(list(curves))
    fig, ax = plt.subplots(figsize=(7.5, 5.0))
    for i, (m, (xs, ys, ss)) in enumerate(curves.items()):
        stepped = [(x, y, s) for x, y, s in zip(xs, ys, ss, strict=True) if s is not None]
        stepped.sort(key=lambda p: p[2])
        if stepped:  # tab10 repeats after 10 methods: dash the second round
            ax.plot([p[0] for p in stepped], [p[1] for p in stepped],
                    "o-" if i < 10 else "o--", ms=3, color=colors[m], label=m)
        for x, y, s in zip(xs, ys, ss, strict=True):
            if s is None:
                ax.plot([x], [y], "*" if stepped else "s", ms=9 if stepped else 6,
                        color=colors[m], label=None if stepped else m)
    ax.set_xscale("log")
    log_y(ax)
    ax.axhline(0.5, color="0.6", lw=0.8, ls="--")
    ax.set_xlabel({"wall_ms": "frame time, ms (median, render + finish)",
                   "fetches_view_mean": "view-ray fetches per covered pixel"}.get(cost, cost))
    ax.set_ylabel("p95 UV error, texels (mean over settings)")
    size = int(df["size"].iloc[0]) if len(df) else 0
    ax.set_title(f"error against {'frame time' if cost == 'wall_ms' else 'fetches'} "
                 f"({df['scene'].nunique()} scenes, {len(df.groupby(['scene', 'view', 'light'], dropna=False))} "
                 f"settings, {size} px); star: the method's default")
    ax.legend(fontsize=7, ncol=2)
    name = "bench_error_vs_time.png" if cost == "wall_ms" else "bench_error_vs_fetches.png"
    path = Path(out) / name
    savefig(fig, path)
    return path


# -- the verb -----------------------------------------------------------------------------


def fig_fetch_ratio(ratios: list[dict[str, Any]], out: Path) -> Path:
    """Fetch ratio to POM against elevation, one line per (method, heightfield
    resolution); hollow markers: an upper bound (POM passes in no step count); the goal's
    region (ratio <= 1/4 at <= 30 deg) shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 4.5))
    keys = sorted({(r["method"], r["resolution"] or 0) for r in ratios})
    resolutions = sorted({k[1] for k in keys})
    for method, res in keys:
        pts = []  # (elevation, ratio or its bound, is a bound)
        for r in ratios:
            if r["method"] == method and (r["resolution"] or 0) == res:
                y = r["fetch_ratio"] if r["fetch_ratio"] is not None else r["fetch_ratio_bound"]
                if y is not None:
                    pts.append((r["elevation"], y, r["fetch_ratio"] is None))
        pts.sort()
        if not pts:
            continue
        color = plt.cm.viridis(resolutions.index(res) / max(1, len(resolutions) - 1) * 0.85)
        ls = "-" if method == "quadtree" else ":"
        label = f"{method}, {res}^2" if res else method
        ax.plot([p[0] for p in pts], [p[1] for p in pts], ls, color=color, label=label)
        for el, y, bound in pts:
            ax.plot([el], [y], "o", ms=6, color=color, mfc="none" if bound else color)
    ax.fill_between([0.0, bench.GOAL_ELEVATION], 1e-3, bench.GOAL_RATIO, color="0.9", zorder=0)
    ax.axhline(bench.GOAL_RATIO, color="0.5", lw=0.8, ls="--")
    ax.axvline(bench.GOAL_ELEVATION, color="0.5", lw=0.8, ls="--")
    ax.axhline(1.0, color="0.7", lw=0.6)
    log_y(ax)
    ax.set_ylim(0.05, 4.0)
    ax.set_xlabel("view elevation, degrees (90 = straight down)")
    ax.set_ylabel("mean view fetches / POM's, at equal accuracy")
    ax.set_title("fetch ratio to POM at p95 UV error <= threshold (hollow: upper bound, "
                 "POM never passes)", fontsize=9)
    ax.legend(fontsize=7, ncol=2)
    path = Path(out) / "bench_fetch_ratio.png"
    savefig(fig, path)
    return path
