"""study.core.curved: metrics of a curved-surface render against its truth, by view angle."""

from __future__ import annotations

import math

import numpy as np
import pytest

import pom_gl
from study.core import curved
from study.core.camera import Camera
from study.core.surfaces import displace_surface, frame_at, make_surface
from study.core.truth import TruthOptions, render_truth

pytestmark = pytest.mark.usefixtures("gl_ctx")

DS = 0.02
CAM = Camera(eye=(-4.0, 0.0, 0.0), target=(0.0, 0.0, 0.0), up=(0.0, 0.0, 1.0),
             fov_y_deg=40.0, width=64, height=64)


@pytest.fixture(scope="module")
def renderer(gl_context):
    return pom_gl.Renderer(gl_context)


def pom_and_truth(renderer, surface, depth, method="pom"):
    """(POM buffers, truth buffers) of CAM; ``method`` a name or a path, 64 steps."""
    near, far = CAM.near_far((0.0, 0.0, 0.0), 2.0)
    hf = renderer.heightfield(depth)
    buf, _ = renderer.render_surface(
        hf, surface.vertices, surface.faces, surface.uv, surface.normals, surface.tangents,
        surface.texel_scale, view=CAM.view_matrix(), proj=CAM.projection_matrix(near, far),
        eye=np.asarray(CAM.eye), width=CAM.width, height=CAM.height, depth_scale=DS,
        depth_unit=surface.depth_unit, method=method, curvature=surface.curvature,
        params=None if method == "flat" else {"steps": 64})
    truth = render_truth(depth, CAM, None, TruthOptions(
        DS, mesh=displace_surface(surface, depth, DS), radiance=False)).buffers
    return buf, truth


def test_frame_at_matches_the_vertex_frame():
    s = make_surface("sphere", radius=2.0, segments=(16, 8), tiling=(2.0, 3.0))
    normal, scale = frame_at(s, s.uv)
    assert np.allclose(normal, s.normals, atol=1e-12)
    assert np.allclose(scale, s.texel_scale, atol=1e-12)


def test_flat_map_no_error_and_the_angle_bins_hold_every_covered_pixel(renderer):
    # D = 0: POM draws the truth's own mesh (see test_surfaces_gl), so every error is 0 up
    # to float32. The view angle runs from near 0 at the image center to near 90 deg at
    # the outline: a ray at angle a off the eye-center axis meets the sphere at angle
    # asin(L sin(a) / R) from the normal there (the law of sines in the triangle eye,
    # center, hit); the 4 center pixels are off axis by a = atan(sqrt(2) / 64 * tan(20 deg))
    s = make_surface("sphere", radius=1.0, segments=(128, 64))
    pom, truth = pom_and_truth(renderer, s, np.zeros((32, 32), np.float32))
    out = curved.compute(truth, pom, s, CAM, (32, 32), DS)
    assert out["sil_false_px"] == 0 and out["sil_hole_px"] == 0
    assert out["uv_err_max"] < 1e-3 and out["uv_err_world_mean"] < 1e-5
    rows = curved.by_view_angle(truth, pom, s, CAM, (32, 32))
    assert sum(r["pixels"] for r in rows) == truth["coverage"].sum()
    assert all(r["pixels"] > 0 for r in rows)
    angle = curved.pixel_geometry(truth, s, CAM)["view_angle_deg"]
    a = math.atan(math.sqrt(2.0) / 64.0 * math.tan(math.radians(20.0)))
    expect = math.degrees(math.asin(4.0 * math.sin(a) / 1.0))  # 1.84 deg
    np.testing.assert_allclose(angle[31:33, 31:33], expect, atol=0.01)
    assert np.nanmax(angle) > 80.0


def test_constant_map_on_a_sphere_pom_errs_by_the_flat_tangent_plane_assumption(renderer):
    # D = c: on the flat patch POM's hit is exact for a constant map (a linear profile:
    # test_pom_gl's test_constant_depth_hit_is_exact), so here all of its error is the
    # curvature it ignores. The truth is the sphere of radius r = 1 - DS * pi * c; POM
    # covers the base sphere's whole disc (its tangent plane never lets a ray out), so the
    # false-surface pixels are the annulus between the two outlines,
    # pi (R_px(1)^2 - R_px(r)^2) with R_px(r) = tan(asin(r / 4)) / tan(20 deg) * 32: 107 px,
    # and there are no holes. The UV error grows with the view angle: the ray runs longer
    # below the tangent plane, which falls away from the sphere as the square of the
    # distance along it.
    c = 0.5
    s = make_surface("sphere", radius=1.0, segments=(128, 64))
    pom, truth = pom_and_truth(renderer, s, np.full((32, 32), c, np.float32))

    def r_px(r: float) -> float:
        return math.tan(math.asin(r / 4.0)) / math.tan(math.radians(20.0)) * 32.0

    annulus = math.pi * (r_px(1.0) ** 2 - r_px(1.0 - DS * math.pi * c) ** 2)
    out = curved.compute(truth, pom, s, CAM, (32, 32), DS)
    assert out["sil_false_px"] == pytest.approx(annulus, rel=0.1)
    assert out["sil_hole_px"] == 0
    rows = curved.by_view_angle(truth, pom, s, CAM, (32, 32))
    errs = [r["uv_err_mean"] for r in rows]
    assert all(a < b for a, b in zip(errs[:-1], errs[1:], strict=True)), errs
    assert errs[0] < 0.01 and errs[-1] > 0.1  # texels: head-on vs near the outline


# -- the curvature-aware variant (pom_gl/shaders/curved/pom_curved.glsl) -------------------


def test_curved_pom_on_the_flat_patch_is_pom(renderer):
    # surfaceCurvature() is 0 on the patch: beta = 0, the samples are POM's (s_i = i / n),
    # the bracket and the segment intersection the same arithmetic, and the shadow march
    # starts from the same depth. So every buffer equals POM's at the same step count.
    from study.core.camera import direction_from_angles

    r = renderer
    rng = np.random.default_rng(3)
    hf = r.heightfield(rng.random((16, 16)).astype(np.float32))
    cam = Camera.from_orbit(35.0, 30.0, 2.0, 40.0, 64, 64)
    near, far = cam.near_far((0.0, 0.0, -0.05), 1.0)
    args = dict(view=cam.view_matrix(), proj=cam.projection_matrix(near, far),
                eye=np.asarray(cam.eye), width=64, height=64, depth_scale=0.1,
                light_dir=direction_from_angles(40, 200), irradiance=2.0, shadows="hard")
    ref, _ = r.render(hf, **args, method="pom", params={"steps": 24})
    got, _ = r.render(hf, **args, method=pom_gl.curved_method_path(), params={"steps": 24})
    assert ref["coverage"].sum() > 1000
    for name in ("coverage", "uv", "t", "normal", "visibility", "radiance"):
        np.testing.assert_allclose(got[name], ref[name], atol=1e-5, err_msg=name)


def test_curved_pom_bends_the_outline_and_the_grazing_error_toward_the_truth(renderer):
    # The same constant map on the sphere as above: bending the ray with the sphere's
    # curvature lets rays that pass the truth's smaller sphere leave the volume (discarded),
    # so most of POM's false-surface annulus disappears, and near the outline the ray no
    # longer runs on below a plane that the surface has left. Measured here: false pixels
    # 108 -> 12, mean UV error at 75-90 deg 0.26 -> 0.084 texels; head-on both are equal.
    s = make_surface("sphere", radius=1.0, segments=(128, 64))
    depth = np.full((32, 32), 0.5, np.float32)
    flat_tp, truth = pom_and_truth(renderer, s, depth, "pom")
    bent, _ = pom_and_truth(renderer, s, depth, pom_gl.curved_method_path())
    a = curved.compute(truth, flat_tp, s, CAM, (32, 32), DS)
    b = curved.compute(truth, bent, s, CAM, (32, 32), DS)
    assert b["sil_false_px"] < 0.25 * a["sil_false_px"]
    assert b["sil_hole_px"] <= 2
    rows_a = curved.by_view_angle(truth, flat_tp, s, CAM, (32, 32))
    rows_b = curved.by_view_angle(truth, bent, s, CAM, (32, 32))
    assert rows_b[-1]["uv_err_mean"] < 0.5 * rows_a[-1]["uv_err_mean"]
    assert rows_b[0]["uv_err_mean"] == pytest.approx(rows_a[0]["uv_err_mean"], abs=1e-3)


def test_flat_patch_reference_is_exact_for_a_constant_map_and_grows_with_angle_on_noise(
        renderer):
    # The reference for "how much is the tangent plane": on the flat patch POM's hit on a
    # constant map is exact (a linear profile), so any error a curved surface shows for
    # that map is the curvature's; on a noise map the patch's own error grows with the
    # view angle (longer rays between samples). Patch size 2 pi = the depth unit of the
    # unit cylinder with square texels, so the volume is as many texels deep.
    angles = (7.5, 37.5, 67.5, 82.5)
    const = curved.flat_patch_by_view_angle(renderer, np.full((32, 32), 0.5, np.float32),
                                            DS, angles, patch_size=2 * math.pi,
                                            params={"steps": 64})
    assert all(r["both"] > 500 and r["uv_err_mean"] < 1e-3 for r in const), const
    noise = np.random.default_rng(1).random((32, 32)).astype(np.float32)
    rows = curved.flat_patch_by_view_angle(renderer, noise, DS, angles,
                                           patch_size=2 * math.pi, params={"steps": 64})
    errs = [r["uv_err_mean"] for r in rows]
    assert all(a < b for a, b in zip(errs[:-1], errs[1:], strict=True)), errs
