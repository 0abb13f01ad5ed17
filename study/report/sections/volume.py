"""The "Silhouettes with volume entry" section: the flat quad against the volume mode (the
height volume's sides drawn too; docs/methods.md, Side entry), from the rows with
``entry = "volume"`` (a preset's ``volume_methods``) and their flat-quad twins."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from study.report.document import Doc, Report, fmt
from study.report.style import cached_figure, elevation_axes, legend_if_any, savefig
from study.report.style import colors as method_colors

KEYS = ["scene", "view", "light", "method", "params"]
SILHOUETTE = {"sil_1miou": "silhouette 1 - IoU", "sil_hole_px": "hole px per view",
              "sil_false_px": "false-surface px per view"}
COST = ("fetches_mean", "wall_ms")
STRIP_ELEVATION = 15.0  # the image strips' view: the grid's elevation nearest this


def pairs(df, df_volume):
    """The volume rows joined with their flat-quad twins (same scene, view, light, method
    and parameters): one row each, metric columns suffixed ``_quad`` and ``_volume``, with a
    ``label`` (``pom 256``, ``quadtree default``)."""
    import pandas as pd

    cols = KEYS + ["elevation", "steps", *SILHOUETTE, *COST]
    quad = df[[c for c in cols if c in df]]
    vol = df_volume[[c for c in cols if c in df_volume]]
    both = vol.merge(quad.drop(columns=["elevation", "steps"]), on=KEYS,
                     suffixes=("_volume", "_quad"))
    both["label"] = [f"{m} default" if pd.isna(s) else f"{m} {int(s)}"
                     for m, s in zip(both["method"], both["steps"], strict=True)]
    return both


def shown_labels(both) -> list[str]:
    """The method labels the section shows: each method at its largest swept step count,
    and its default where that was swept (quadtree's search to the hit, POM's adaptive)."""
    out = []
    for m, g in both.groupby("method", sort=True):
        swept = g["steps"].dropna()
        if len(swept):
            out.append(f"{m} {int(swept.max())}")
        if g["steps"].isna().any():
            out.append(f"{m} default")
    return out


def needs(report: Report) -> list:
    """The error strips the section shows (:func:`strip_rows`, flat quad and volume mode),
    as :class:`study.experiments.products.Strip` requests; none without volume rows."""
    from study.experiments.products import Strip

    df, dv = report.df, report.df_volume
    if dv is None or not len(dv) or df is None or not len(df):
        return []
    both = pairs(df, dv)
    shown = both[both["label"].isin(shown_labels(both))]
    return [Strip(row["scene"], row["view"], _light(row), _label(row, entry))
            for _, row in strip_rows(shown).iterrows() for entry in ("quad", "volume")]


def write(doc: Doc, report: Report) -> None:
    """The heading, then the table against elevation, the figure, the image strips and the
    cost of the extra faces; a note where the run swept no volume mode."""
    doc.h(3, "Silhouettes with volume entry")
    df, dv = report.df, report.df_volume
    if dv is None or not len(dv) or df is None or not len(df):
        doc.p("Not run with these results: the preset names no `volume_methods`, the methods "
              "swept again with the height volume's sides drawn (docs/methods.md, Side entry).")
        return
    both = pairs(df, dv)
    labels = shown_labels(both)
    shown = both[both["label"].isin(labels)]
    doc.p("The flat quad covers only the rays that cross the reference plane inside the "
          "patch; at grazing views most of the silhouette error is holes, rays that enter the "
          "height volume through a side of the patch and meet the relief from above. The "
          "volume mode draws the volume's box (the patch quad as its top, four sides down to "
          "the map's deepest point) and starts each side ray's search at its entry depth; "
          "rays through the top are the flat quad's exactly. "
          f"{len(both)} renders in both modes ({', '.join(labels)} shown), mean per view:")
    header = ["elevation", "method", *[f"{name} ({e})" for name in
                                       ("1 - IoU", "holes", "false px") for e in ("quad", "volume")]]
    rows = []
    for (el, label), g in shown.groupby(["elevation", "label"], sort=False):
        rows.append([f"{el:g}", label, *[fmt(g[f"{k}_{e}"].mean(), 3) for k in SILHOUETTE
                                          for e in ("quad", "volume")]])
    rows.sort(key=lambda r: (-float(r[0]), r[1]))
    doc.table(header, rows)
    doc.figure(report.rel(cached_figure(report.cache, fig_volume_silhouettes, shown, labels,
                                        report.figures)),
               "Silhouette error against elevation, flat quad (dashed) and volume mode "
               "(solid); mean over scenes, azimuths and lights.", report.command)
    panels = strip_panels(shown, report.results_dir)
    # the strips read the sweep's error images: their bytes are part of the figure's key
    if panels:
        strips = cached_figure(report.cache, fig_volume_strips, panels, report.figures,
                               extra=[_digest(p) for panel in panels for p in panel["images"]])
        doc.figure(report.rel(strips), f"Views at {STRIP_ELEVATION:g} deg (the grid's nearest "
                   "elevation): truth | method | UV error | silhouette (blue: hole, red: false "
                   "surface), the flat quad above the volume mode.", report.command)
    else:
        doc.p("(No image strips: the run that writes the table makes them; `pom-study report` "
              "makes them too, for a preset's own scenes.)")
    cost = [f"{label}: {fmt(g['fetches_mean_quad'].mean())} -> "
            f"{fmt(g['fetches_mean_volume'].mean())} fetches, "
            f"{fmt(g['wall_ms_quad'].mean())} -> {fmt(g['wall_ms_volume'].mean())} ms a frame"
            for label, g in shown.groupby("label", sort=True)]
    doc.p("The cost of the extra faces, flat quad -> volume mode (mean over the same "
          "renders; height fetches of the view and light rays per covered pixel, so the mean "
          "falls where the new pixels are cheap, and wall frame time on llvmpipe, noisy): "
          + "; ".join(cost) + ".")
    doc.p("What the volume mode does not cover: curved base surfaces (docs/curved.md). Their "
          "outline errors are of another kind: the base mesh's own silhouette cuts the relief "
          "(rays that graze the base surface leave the tangent-plane volume the methods "
          "march in, and a relief point hidden behind the curve's bulge is seen, or the "
          "reverse), false surfaces and holes along the base's outline that no box on the "
          "patch's edges reaches; there the tessellation would need its own shell (fins along "
          "the outline, or a prism per triangle). An eye inside the box, and views so extreme "
          "that the quad is clipped on the CPU, are not covered either.")


def fig_volume_silhouettes(shown, labels: list[str], out: Path) -> Path:
    """1 - IoU, holes and false-surface pixels per view against elevation, one color per
    method label, dashed: flat quad, solid: volume mode."""
    import matplotlib.pyplot as plt

    colors = method_colors(labels)
    fig, axes = plt.subplots(1, len(SILHOUETTE), figsize=(4.2 * len(SILHOUETTE), 3.6),
                             squeeze=False)
    for ax, (metric, name) in zip(axes[0], SILHOUETTE.items(), strict=True):
        for label in labels:
            g = shown[shown["label"] == label].groupby("elevation")
            for entry, ls in (("quad", "--"), ("volume", "-")):
                v = g[f"{metric}_{entry}"].mean()
                if v.notna().any():
                    ax.plot(v.index, v.values.astype(float), ls, marker="o",
                            ms=3, color=colors[label], label=f"{label} ({entry})")
        elevation_axes(ax, name)
    legend_if_any(axes[0][0])
    fig.tight_layout()
    path = out / "volume_silhouettes.png"
    savefig(fig, path)
    return path


def _light(row) -> str | None:
    return row["light"] if isinstance(row["light"], str) else None


def _label(row, entry: str) -> str:
    """The sweep's job label of a row of :func:`pairs` in ``entry``."""
    return row["label"] + (" volume" if entry == "volume" else "")


def strip_rows(shown, scenes: int = 2):
    """The rows of :func:`pairs` the image strips show: up to ``scenes`` scenes at the
    elevation nearest :data:`STRIP_ELEVATION`, the first shown label."""
    if not len(shown):
        return shown
    els = np.array(sorted(shown["elevation"].unique()), dtype=float)
    el = float(els[np.argmin(np.abs(els - STRIP_ELEVATION))])
    sub = shown[shown["elevation"] == el]
    label = sorted(sub["label"].unique())[0]
    return sub[sub["label"] == label].drop_duplicates("scene").head(scenes)


def strip_panels(shown, results_dir: Path, scenes: int = 2) -> list[dict]:
    """What the image strips show (:func:`strip_rows`), each with its title fields and its
    two error images (flat quad, volume mode); empty where those images are missing."""
    from study.experiments.products import strip_path

    panels = []
    for _, row in strip_rows(shown, scenes).iterrows():
        paths = [strip_path(results_dir, row["scene"], row["view"], _light(row),
                            _label(row, e)) for e in ("quad", "volume")]
        if all(p.is_file() for p in paths):
            holes = [float(row[f"sil_hole_px_{e}"]) for e in ("quad", "volume")]
            panels.append({"title": f"{row['scene']} {row['view']} {row['label']}",
                           "holes": holes, "images": [str(p) for p in paths]})
    return panels


def _digest(path: str) -> str:
    import hashlib

    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def fig_volume_strips(panels: list[dict], out: Path) -> Path:
    """The error strips of :func:`strip_panels`, flat quad above volume mode."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2 * len(panels), 1, figsize=(10, 2.8 * len(panels)),
                             squeeze=False)
    for k, panel in enumerate(panels):
        for j, entry in enumerate(("quad", "volume")):
            ax = axes[2 * k + j][0]
            ax.imshow(plt.imread(panel["images"][j]))
            ax.set_axis_off()
            hole = panel["holes"][j]
            ax.set_title(f"{panel['title']}, {entry}: "
                         f"{'n/a' if math.isnan(hole) else int(hole)} hole px", fontsize=8)
    path = out / "volume_strips.png"
    savefig(fig, path)
    return path
