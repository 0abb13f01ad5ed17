"""The "Method" section: what was rendered, the two renderers, the truth, the metrics and
the floors, with links to the project's docs/ where a reader wants the detail."""

from __future__ import annotations

import os
from pathlib import Path

from study.report.document import Doc, Report, step_methods

DOCS = Path(__file__).resolve().parents[3] / "docs"  # the checkout's docs/ (absent in a wheel)


def doc_link(report: Report, name: str, text: str) -> str:
    """A link from the report's folder to ``docs/<name>``, or the plain ``docs/<name>``
    where the package runs from a wheel without its docs."""
    target = DOCS / name
    if not target.is_file():
        return f"{text} (docs/{name})"
    return f"[{text}]({os.path.relpath(target, Path(report.report_dir).resolve())})"


def swept_steps(df) -> str:
    """The step counts a table's searching methods were rendered at, and whether at their
    own defaults too: what a preset's list (``steps``, ``volume_steps``, ``curved_steps``)
    swept, as the table has it."""
    searching = df[df["method"].isin(step_methods(df))]
    counts = sorted({int(s) for s in searching["steps"].dropna()})
    if not counts:
        return "no step counts"
    text = "steps " + ", ".join(map(str, counts))
    return text + (" and the methods' own defaults" if searching["steps"].isna().any() else "")


def write(doc: Doc, report: Report) -> None:
    """The preset's scenes, settings and renders; the renderers; the truth; the metrics."""
    df, name = report.df, report.preset.name
    others = [f"{len(d)} {what} ({swept_steps(d)})" for d, what in (
        (report.df_volume, "with the height volume's sides drawn"),
        (report.df_curved, "of curved scenes")) if d is not None and len(d)]
    doc.h(2, "Method")
    doc.p(f"Preset `{name}`: {df['scene'].nunique()} patch scenes, "
          f"{df.groupby(['scene', 'view', 'light'], dropna=False).ngroups} settings "
          f"(scene x view x light), {len(df)} renders of the flat quad ({swept_steps(df)})"
          + "".join(f", {o}" for o in others) + ", view elevations "
          f"{', '.join(f'{e:g}' for e in sorted(df['elevation'].unique(), reverse=True))} deg. "
          "Every render is compared per pixel with a Mitsuba 3 ray trace of the same "
          "heightfield displaced into a mesh by pymeshlab, from the same camera. "
          f"Made by `pom-study run --preset {name}`; this page by `{report.command}`.")
    doc.p("Each parallax method is one GLSL file composed with a common frame that draws the "
          "patch as one quad (or the height volume's box), counts every height fetch, and "
          "writes the visible point's UV, its distance, normal and light visibility per pixel "
          f"({doc_link(report, 'methods.md', 'methods')}; conventions in "
          f"{doc_link(report, 'conventions.md', 'conventions')}). The truth traces the "
          "displaced mesh with Mitsuba, which decides what each pixel sees; each covered "
          "pixel's ray is then walked exactly through the cells of the bilinear surface, and "
          "the visible point, its normal and the start of its shadow rays come from there (a "
          "hard light's visibility is the exact shadow ray) "
          f"({doc_link(report, 'truth.md', 'the truth')}). The metrics compare the two per "
          "pixel: silhouette (1 - IoU of coverage, holes and false surface), occlusion (UV "
          "error in texels), self-shadow (disagreement on being lit, split into occlusion and "
          "terminator), depth, image (FLIP, PSNR) and cost (fetches, frame time) "
          f"({doc_link(report, 'metrics.md', 'metrics')}). How far the truth is from the "
          "surface function it stands for is measured per view below, never assumed; errors "
          "under that floor are not resolved.")
