"""The GL displacement reference against Mitsuba's truth: the proof that cameras and
conventions match (issue 3, item 8).

The same displaced mesh (study.mesh) is drawn as GL geometry (pom_gl.Renderer.render_mesh)
and ray traced by Mitsuba through pixel centers (study.truth). Rasterization covers a pixel
when its center lies inside a triangle's projection, which is where the pixel-center ray
hits it, so the two coverage masks may differ only where a center falls within rounding
of a triangle edge on the silhouette: a measured handful of pixels.
"""

from __future__ import annotations

import numpy as np
import pytest

import pom_gl
from study.camera import Camera

pytestmark = pytest.mark.usefixtures("gl_ctx")


@pytest.mark.parametrize("elevation,azimuth", [(35.0, 30.0), (12.0, 200.0), (90.0, 0.0)])
def test_gl_mesh_matches_mitsuba_truth(gl_context, elevation, azimuth):
    from study import mesh as mesh_mod
    from study import truth

    rng = np.random.default_rng(5)
    depth = rng.random((16, 16)).astype(np.float32)
    ds = 0.1
    m = mesh_mod.build_mesh(depth, ds, 1.0, refine=1)
    cam = Camera.from_orbit(elevation, azimuth, 2.0, 40.0, 64, 64)
    near, far = cam.near_far((0.0, 0.0, -0.5 * ds), 1.0)
    gl, _ = pom_gl.Renderer(gl_context).render_mesh(
        m.vertices, m.faces, m.uv, m.normals, cam.view_matrix(),
        cam.projection_matrix(near, far), np.asarray(cam.eye), cam.width, cam.height)
    t = truth.render_truth(depth, ds, cam, None, mesh=m, radiance=False, spp=1)
    gt = t.buffers
    mismatch = int((gl["coverage"] != gt["coverage"]).sum())
    assert gt["coverage"].sum() > 300
    print(f"coverage mismatch {mismatch} of {int(gt['coverage'].sum())} covered px")
    assert mismatch <= 6, mismatch
    both = gl["coverage"] & gt["coverage"]
    uv_err = np.abs(gl["uv"][both] - gt["uv"][both]).max(axis=-1) * 16  # texels
    # occlusion boundaries can swap the visible triangle at a handful of pixels
    assert np.percentile(uv_err, 99) < 1e-3, np.percentile(uv_err, 99)
    np.testing.assert_allclose(np.median(np.abs(gl["t"][both] - gt["t"][both])), 0, atol=1e-5)
