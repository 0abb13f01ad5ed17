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
    if floor is not None and len(floor) and "truth_hit_uv_p99" in floor:
        _write_residuals(doc, floor)


def _pct(v) -> str:
    return "n/a" if v is None or v != v else fmt(100.0 * v) + "%"


def _write_residuals(doc: Doc, floor) -> None:
    """The truth against the exact reference of the bilinear surface (floor.csv's
    ``truth_hit_*``, and ``mesh_hit_*`` before the visible points were made exact)."""
    doc.h(3, "The truth against the exact surface")
    doc.p("Every pixel's ray walked exactly through the cells of the bilinear surface, and "
          "the exact shadow ray from its hit: the truth's own error, per view. After its "
          "visible points are made exact the truth's UV error is at most "
          f"{fmt(floor['truth_hit_uv_max'].max())} texels (p99 at most "
          f"{fmt(floor['truth_hit_uv_p99'].max())}; Mitsuba's mesh hits before: p99 up to "
          f"{fmt(floor['mesh_hit_uv_p99'].max())}, max {fmt(floor['mesh_hit_uv_max'].max())}); "
          "it disagrees on coverage with the exact walk on at most "
          f"{int(floor['truth_hit_coverage_mismatch'].max())} pixels of a view. Rays the walk "
          "finds tangent to a cell (ill-conditioned) are counted, not compared.")
    doc.table(["scene", "view", "light", "UV p50", "UV p99", "UV max", "coverage px",
               "ill px", "shadow", "before: UV p99", "UV max", "coverage px", "shadow"],
              [[r["scene"], r["view"], r["light"], r["truth_hit_uv_p50"],
                r["truth_hit_uv_p99"], r["truth_hit_uv_max"],
                int(r["truth_hit_coverage_mismatch"]), int(r["truth_hit_ill_px"]),
                _pct(r["truth_hit_shadow_disagree"]), r["mesh_hit_uv_p99"],
                r["mesh_hit_uv_max"], int(r["mesh_hit_coverage_mismatch"]),
                _pct(r["mesh_hit_shadow_disagree"])]
               for _, r in floor.iterrows()])
