"""The "Limitations" section: what the study does not resolve or cover, with the numbers
that bound it taken from this run's tables."""

from __future__ import annotations

from study.report.document import Doc, Report, fmt


def write(doc: Doc, report: Report) -> None:
    """One bullet per limit; a limit whose table this run did not make says so."""
    doc.h(2, "Limitations")
    items = []
    floor = report.floor
    if floor is not None and len(floor) and "truth_hit_uv_max" in floor \
            and floor["truth_hit_uv_max"].notna().any():
        items.append(
            "What the truth does not make exact: its visible points, normals and hard shadows "
            "are the bilinear surface's (UV within "
            f"{fmt(floor['truth_hit_uv_max'].max())} texels of an exact reference), but its "
            "image (the radiance FLIP and PSNR compare) is Mitsuba's render of the mesh, and a "
            "soft light's shadow rays, started at the exact point, meet the mesh's facets; "
            "errors below these are not resolved.")
    elif floor is not None and len(floor):
        items.append(
            "The truth's floor: errors smaller than the truth's own distance from the surface "
            f"function are not resolved (its mesh is up to {fmt(floor['mesh_floor_max'].max())} "
            "depth units from the bilinear surface; GL drawing the same mesh differs from "
            f"Mitsuba by up to {fmt(floor['gl_mesh_uv_p95'].max())} texels p95"
            + (f"; its hard shadows differ from an exact shadow ray on up to "
               f"{100 * floor['shadow_floor_disagree'].max():.2f}% of a view's pixels"
               if "shadow_floor_disagree" in floor and floor["shadow_floor_disagree"].notna().any()
               else "")
            + "). A method whose error is at the floor is as exact as this study can tell.")
    else:
        items.append("No floor table with these results: the truth's own error is not "
                     "measured, so no error here is known to be resolved.")
    items.append("The volume mode (the height volume's sides drawn) covers the flat patch "
                 "only: curved base surfaces keep the outline errors of their base mesh, and "
                 "an eye inside the volume's box is not covered.")
    renderer = str(report.run.get("gl_renderer") or (
        report.df["gl_renderer"].iloc[0] if report.df is not None and len(report.df) else ""))
    if "llvmpipe" in renderer.lower() or "softpipe" in renderer.lower():
        items.append(f"Frame times come from a software rasterizer (`{renderer}`): they are "
                     "CPU times, meaningful only as ratios between methods; the fetch counts "
                     "are the deterministic cost.")
    items.append("Shading is Lambertian with one directional light and no ambient term in "
                 "both renderers; global illumination, which no parallax method models, is not "
                 "compared.")
    doc.bullets(items)
