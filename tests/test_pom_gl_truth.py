"""The GL displacement reference against Mitsuba's truth: the proof that cameras and
conventions match (issue 3, item 8).

The same displaced mesh (study.core.mesh) is drawn as GL geometry (pom_gl.Renderer.render_mesh)
and ray traced by Mitsuba through pixel centers (study.core.truth). Rasterization covers a pixel
when its center lies inside a triangle's projection, which is where the pixel-center ray
hits it, so the two coverage masks may differ only where a center falls within rounding
of a triangle edge on the silhouette: a measured handful of pixels.
"""

from __future__ import annotations

import numpy as np
import pytest

import pom_gl
from study.core.camera import Camera

pytestmark = pytest.mark.usefixtures("gl_ctx")


@pytest.mark.parametrize("elevation,azimuth", [(35.0, 30.0), (12.0, 200.0), (90.0, 0.0)])
def test_gl_mesh_matches_mitsuba_truth(gl_context, elevation, azimuth):
    from study.core import mesh as mesh_mod
    from study.core import truth

    rng = np.random.default_rng(5)
    depth = rng.random((16, 16)).astype(np.float32)
    ds = 0.1
    m = mesh_mod.build_mesh(depth, ds, 1.0, refine=1)
    cam = Camera.from_orbit(elevation, azimuth, 2.0, 40.0, 64, 64)
    near, far = cam.near_far((0.0, 0.0, -0.5 * ds), 1.0)
    gl, _ = pom_gl.Renderer(gl_context).render_mesh(
        m.vertices, m.faces, m.uv, m.normals, cam.view_matrix(),
        cam.projection_matrix(near, far), np.asarray(cam.eye), cam.width, cam.height)
    # the mesh as Mitsuba hits it (exact=False): the same triangles GL draws
    t = truth.render_truth(depth, cam, None, truth.TruthOptions(
        ds, mesh=m, radiance=False, spp=1, exact=False))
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


@pytest.mark.parametrize("patch_size", [1e-3, 1e4])
@pytest.mark.parametrize("elevation,distance,fov", [
    (45.0, 1e-5, 40.0), (10.0, 1e-5, 40.0), (45.0, 2.0, 1e-5), (45.0, 1e-5, 1e-5)])
def test_pom_and_truth_agree_at_the_closest_and_narrowest_allowed_views(
        gl_context, patch_size, elevation, distance, fov):
    # The scene loader's floors (study/scene.py: distance 1e-5 patch sizes, fov 1e-5 deg).
    # Seen that close or that narrow, the pixels look at a sliver of the step's ramp around
    # the patch center, where POM with 64 steps finds the surface to a fraction of a texel
    # (not t: an eye 1e-5 away is closer than POM's depth steps are fine); at elevation 10
    # the upper pixels look over the horizon and see nothing. So both renderers must cover
    # the same pixels. Before the near plane came from the volume's box, GL clipped most of
    # a close view away; before the quad was clipped to the view, a narrow one lost one of
    # its two triangles.
    from study.core import truth
    from tests.patch_views import patch_view

    depth = np.zeros((32, 32), np.float32)
    depth[:, 16:] = 1.0  # a step at u = 1/2, the patch center
    ds = 0.1
    view = patch_view(elevation, 30.0, 32, distance, fov, depth_scale=ds,
                      patch_size=patch_size)
    r = pom_gl.Renderer(gl_context)
    gl, _ = r.render(r.heightfield(depth), method="pom", params={"steps": 64},
                     depth_scale=ds, patch_size=patch_size, **view)
    cam = Camera.from_orbit(elevation, 30.0, distance, fov, 32, 32, patch_size=patch_size)
    gt = truth.render_truth(depth, cam, None, truth.TruthOptions(
        ds, patch_size=patch_size, radiance=False)).buffers
    # at elevation 10 a ray through image height y (in [-1, 1]) points down iff
    # y < tan 10 / tan 20 = 0.48: rows 8 to 31 of 32, whose hits lie within 1e-3 patch
    # sizes of the eye's foot, inside the patch
    expected = 1.0 if elevation > 20 else 24 / 32
    assert gt["coverage"].mean() == expected
    mismatch = int((gl["coverage"] != gt["coverage"]).sum())
    assert mismatch == 0, mismatch
    both = gl["coverage"] & gt["coverage"]
    uv_err = np.abs(gl["uv"][both] - gt["uv"][both]).max(axis=-1) * 32  # texels
    assert np.median(uv_err) < 0.05, np.median(uv_err)
