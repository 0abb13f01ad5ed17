"""The "Curved surfaces" section (issue 9, docs/curved.md): the curved rows of the results
table and the per-angle table ``angles.parquet``, with its two figures against the view
angle."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from study.report.document import (
    BASELINES,
    STEP_METHOD_ORDER,
    Doc,
    Report,
    fmt,
    ordered,
    read_table,
)
from study.report.style import cached_figure, figure_legend, legend_if_any, log_y, savefig
from study.report.style import colors as method_colors


def write(doc: Doc, report: Report) -> None:
    """The "Curved surfaces" section from the curved rows of the results table and the
    per-angle table ``angles.parquet`` (made by ``pom-study run``); a note otherwise."""
    df_curved, results_dir, report_dir = report.df_curved, report.results_dir, report.report_dir
    command = report.command
    doc.h(2, "Curved surfaces")
    angles = load_angles(results_dir)
    if df_curved is None or not len(df_curved) or angles is None or not len(angles):
        doc.p("No curved scenes in this preset (a scene's `[surface]` table, "
              "`docs/curved.md`).")
        return
    figs = Path(report_dir) / "figures"
    kinds = sorted(df_curved["surface"].unique())
    scenes = sorted(df_curved["scene"].unique())
    doc.p(f"{len(df_curved)} renders of {len(scenes)} curved scenes ({', '.join(scenes)}; "
          f"surfaces: {', '.join(kinds)}) on {df_curved.groupby(['scene', 'view']).ngroups} "
          "views, each against a Mitsuba trace of the surface displaced inward along its "
          "normal by pymeshlab. Pixels are binned by the angle between the direction to the "
          "eye and the base surface's normal at the truth's point (false-surface pixels, "
          "which have none, at POM's own point). The flat patch beside them: the same map, "
          "method and steps on the patch seen at each bin's center angle, with the volume as "
          "many texels deep. Each method at its largest step count here. Tables "
          f"`{Path(results_dir) / 'angles.csv'}` and `results.csv` (rows with `surface` "
          "other than `patch`).")
    doc.bullets(curved_findings(angles))
    doc.figure(str(cached_figure(report.cache, fig_curved_silhouette_vs_angle, angles, figs)
                   .relative_to(report_dir)),
               "Silhouette error along the outline against the view angle: false-surface "
               "pixels (POM covers, the truth does not) and holes, summed over each "
               "surface's views; squares: the curvature-bending POM variant.", command)
    doc.figure(str(cached_figure(report.cache, fig_curved_parallax_vs_angle, angles, figs)
                   .relative_to(report_dir)),
               "Parallax error (mean UV error in texels, pixels both cover) against the view "
               "angle; dashed: the same method on the flat patch at that angle, so the gap "
               "is the flat-tangent-plane assumption's.", command)
    cols = ["scene", "view", "method", "steps", "sil_false_px", "sil_hole_px", "uv_err_mean",
            "uv_err_p95", "uv_err_world_mean", "fetches_mean"]
    best = curved_best(df_curved)
    doc.p("Per view, each method at its largest step count (UV error in texels and in world "
          "units with the local texel size):")
    doc.table(cols, [[None if _is_na(r[c]) else r[c] for c in cols]
                     for _, r in best.sort_values(["scene", "view", "method"]).iterrows()])



def load_angles(results_dir: Path):
    """The per-angle table of the curved renders (``angles.parquet``), or None."""
    import pandas as pd

    pq = Path(results_dir) / "angles.parquet"
    return read_table(pq, pd.read_parquet) if pq.exists() else None


def curved_best(angles):
    """Each method's rows at its largest step count (methods without steps as they are):
    the configuration the curved figures and the finding compare."""
    import pandas as pd

    parts = []
    for _, g in angles.groupby("method"):
        if g["steps"].notna().any():
            g = g[g["steps"] == g["steps"].max()]
        parts.append(g)
    return pd.concat(parts) if parts else angles


def _curved_order(methods) -> list[str]:
    return ordered(methods, (*BASELINES, *STEP_METHOD_ORDER, "relaxed_cone", "quadtree",
                             "pom_curved"))


def _angle_curves(g, value: str):
    """(bin centers, per-bin value): pixel counts summed over views, UV errors averaged over
    views weighted by the pixels both cover."""
    g = g.assign(center=0.5 * (g["angle_lo"] + g["angle_hi"]))
    if value.endswith("_px"):
        v = g.groupby("center")[value].sum()
    else:
        w = (g["pixels"] - g["hole_px"]).where(g[value].notna(), 0)
        v = (g[value].fillna(0) * w).groupby(g["center"]).sum() / w.groupby(g["center"]).sum()
    return v.index.to_numpy(float), v.to_numpy(float)


def fig_curved_silhouette_vs_angle(angles, out: Path) -> Path:
    """False-surface and hole pixels along the outline per view-angle bin, one curve per
    method at its largest step count (``pom_curved`` among them), one column per surface
    kind, summed over its views."""
    import matplotlib.pyplot as plt

    best = curved_best(angles)
    kinds = sorted(best["surface"].unique())
    methods = _curved_order(best["method"].unique())
    colors = method_colors(methods)
    fig, axes = plt.subplots(2, len(kinds), squeeze=False, figsize=(4.6 * len(kinds), 6.0),
                             sharex=True)
    for c, kind in enumerate(kinds):
        for r, (col, label) in enumerate((("false_px", "false-surface pixels"),
                                          ("hole_px", "hole pixels"))):
            ax = axes[r][c]
            for m in methods:
                g = best[(best["surface"] == kind) & (best["method"] == m)]
                if len(g):
                    x, y = _angle_curves(g, col)
                    ax.plot(x, np.maximum(y, 0.5), "o-" if m != "pom_curved" else "s-",
                            ms=3, lw=2.0 if m == "pom_curved" else 1.0, color=colors[m],
                            label=m)
            log_y(ax)
            ax.set_ylabel(label)
            ax.grid(alpha=0.3, which="both")
            if r == 0:
                ax.set_title(kind)
            else:
                ax.set_xlabel("angle between view and surface normal (deg)")
    figure_legend(fig, axes[0][0], 8)
    path = out / "curved_silhouette_vs_angle.png"
    savefig(fig, path)
    return path


def fig_curved_parallax_vs_angle(angles, out: Path) -> Path:
    """Mean UV error (texels) per view-angle bin on each curved surface, one curve per
    method at its largest step count, and dashed the same method on the flat patch at the
    bin's center angle (the same map and volume depth in texels)."""
    import matplotlib.pyplot as plt

    best = curved_best(angles)
    kinds = sorted(best["surface"].unique())
    methods = _curved_order(best["method"].unique())
    colors = method_colors(methods)
    fig, axes = plt.subplots(1, len(kinds), squeeze=False, figsize=(4.6 * len(kinds), 3.8))
    for c, kind in enumerate(kinds):
        ax = axes[0][c]
        for m in methods:
            g = best[(best["surface"] == kind) & (best["method"] == m)]
            if not len(g):
                continue
            x, y = _angle_curves(g, "uv_err_mean")
            ax.plot(x, y, "s-" if m == "pom_curved" else "o-", ms=3,
                    lw=2.0 if m == "pom_curved" else 1.0, color=colors[m], label=m)
            if m != "pom_curved":
                xf, yf = _angle_curves(g, "flat_uv_err_mean")
                ax.plot(xf, yf, "--", lw=0.8, color=colors[m])
        log_y(ax)
        ax.set_title(f"{kind} (dashed: the flat patch)")
        ax.set_xlabel("angle between view and surface normal (deg)")
        ax.set_ylabel("mean UV error (texels)")
        ax.grid(alpha=0.3, which="both")
    legend_if_any(axes[0][0])
    fig.tight_layout()
    path = out / "curved_parallax_vs_angle.png"
    savefig(fig, path)
    return path


def curved_findings(angles) -> list[str]:
    """One sentence per method: how much of its mean UV error on the curved surfaces (all
    their views, pixels both cover, at its largest step count) the flat patch does not
    have at the same angles, i.e. comes from the flat-tangent-plane assumption."""
    best = curved_best(angles)
    out = []
    pom_err = None
    for m in _curved_order(best["method"].unique()):
        g = best[(best["method"] == m) & best["uv_err_mean"].notna()
                 & best["flat_uv_err_mean"].notna()]
        w = g["pixels"] - g["hole_px"]
        if not len(g) or w.sum() == 0:
            continue
        curved_err = float((g["uv_err_mean"] * w).sum() / w.sum())
        flat_err = float((g["flat_uv_err_mean"] * w).sum() / w.sum())
        steps = g["steps"].dropna()
        label = f"{m} {int(steps.max())}" if len(steps) else m
        share = max(0.0, 1.0 - flat_err / curved_err) if curved_err > 0 else 0.0
        outline = (f"; along the outlines {int(best.loc[best['method'] == m, 'false_px'].sum())}"
                   f" false-surface and {int(best.loc[best['method'] == m, 'hole_px'].sum())} "
                   "hole pixels")
        if m == "pom":
            pom_err = curved_err
        if m == "pom_curved":
            vs_pom = ("" if not pom_err else f", {100 * (1 - curved_err / pom_err):.0f}% "
                      "less than `pom`'s")
            out.append(f"`{label}` (bends the ray with the curvature): mean UV error "
                       f"{fmt(curved_err)} texels on the curved surfaces{vs_pom}; the flat "
                       f"patch's {fmt(flat_err)} at the same angles is what is left to gain"
                       f"{outline}.")
        else:
            out.append(f"`{label}`: mean UV error {fmt(curved_err)} texels on the curved "
                       f"surfaces, {fmt(flat_err)} on the flat patch at the same angles: "
                       f"**{100 * share:.0f}%** of its error comes from the flat-tangent-plane "
                       f"assumption{outline}.")
    return out


def _is_na(v: Any) -> bool:
    import pandas as pd

    return not isinstance(v, str) and bool(pd.isna(v))
