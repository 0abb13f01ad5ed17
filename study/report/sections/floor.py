"""The "The reference floor" section: how well the truth mesh, the surface function and GL
agree, from floor.csv."""

from __future__ import annotations

from study.report.document import Doc, Report, fmt


def write(doc: Doc, report: Report) -> None:
    """The heading, then the floor's sentence and its table per setting (only the heading
    without a floor table)."""
    floor = report.floor
    doc.h(3, "The reference floor")
    if floor is not None and len(floor):
        doc.p("How well the references agree with the surface function and with each other: "
              f"the truth mesh deviates from the bilinear surface by at most "
              f"{fmt(floor['mesh_floor_max'].max())} depth units (mean "
              f"{fmt(floor['mesh_floor_mean'].mean())}); the same mesh drawn as GL geometry "
              f"disagrees with Mitsuba's coverage on at most "
              f"{int(floor['gl_mesh_coverage_mismatch'].max())} pixels of a view "
              f"(p95 UV difference at most {fmt(floor['gl_mesh_uv_p95'].max())} texels). "
              "Errors below these are not resolved by this study.")
        doc.table(["scene", "view", "light", "faces", "mesh floor max", "mesh floor mean",
                   "truth px", "GL mesh mismatch px", "GL mesh UV p95"],
                  [[r["scene"], r["view"], r["light"], int(r["mesh_faces"]),
                    r["mesh_floor_max"], r["mesh_floor_mean"], int(r["truth_covered_px"]),
                    int(r["gl_mesh_coverage_mismatch"]), r["gl_mesh_uv_p95"]]
                   for _, r in floor.iterrows()])
