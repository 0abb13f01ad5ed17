"""pom_gl on curved surfaces (Renderer.render_surface): the methods in the surface's
tangent space, checked against plain texturing, the Mitsuba truth and a known depth."""

from __future__ import annotations

import numpy as np
import pytest

import pom_gl
from study.core.buffers import validate
from study.core.camera import Camera, direction_from_angles
from study.core.surfaces import displace_surface, make_surface

pytestmark = pytest.mark.usefixtures("gl_ctx")

ALL_METHODS = [*pom_gl.list_methods(), pom_gl.curved_method_path()]  # + the curved variant
DS = 0.05


@pytest.fixture(scope="module")
def renderer(gl_context):
    return pom_gl.Renderer(gl_context)


def camera_args(cam: Camera) -> dict:
    near, far = cam.near_far((0.0, 0.0, 0.0), 2.5)
    return {"view": cam.view_matrix(), "proj": cam.projection_matrix(near, far),
            "eye": np.asarray(cam.eye), "width": cam.width, "height": cam.height}


def geometry(s) -> tuple:
    return (s.vertices, s.faces, s.uv, s.normals, s.tangents, s.texel_scale)


# the seam (phi = 0, +x) faces away from an eye on -x
SIDE_HIGH = Camera(eye=(-4.0, 0.0, 1.0), target=(0.0, 0.0, 0.0), up=(0.0, 0.0, 1.0),
                   fov_y_deg=40.0, width=64, height=64)
SIDE = Camera(eye=(-4.0, 0.0, 0.0), target=(0.0, 0.0, 0.0), up=(0.0, 0.0, 1.0),
              fov_y_deg=40.0, width=64, height=64)


def test_cylinder_with_a_flat_map_every_method_equals_plain_texturing(renderer):
    # D = 0: the surface is the base cylinder itself. Every search hits at its entry
    # sample, the point is (uv0, 0), the normal the base frame's N (zero gradient), and no
    # light march starts at depth 0, whatever the curvature: all buffers but fetches_view
    # equal the flat method's.
    rng = np.random.default_rng(0)
    s = make_surface("cylinder", radius=1.0, segments=(48, 4), height=2.0)
    hf = renderer.heightfield(np.zeros((16, 16), np.float32),
                              rng.random((16, 16, 3)).astype(np.float32))
    args = camera_args(SIDE_HIGH)
    light = dict(light_dir=direction_from_angles(35, 200), irradiance=3.0)
    base, _ = renderer.render_surface(hf, *geometry(s), **args, depth_scale=DS,
                                      depth_unit=s.depth_unit, method="flat", **light,
                                      shadows="hard")
    assert base["coverage"].sum() > 1500
    assert (base["radiance"].sum(axis=-1) > 0).sum() > 500  # part of it is lit
    for m in ALL_METHODS:
        for shadows in ("hard", "soft"):
            buf, stats = renderer.render_surface(
                hf, *geometry(s), **args, depth_scale=DS, depth_unit=s.depth_unit, method=m,
                **light, shadows=shadows, light_angular_radius=2.0, curvature=s.curvature)
            validate(buf)
            assert stats["loop_budget_px"] == 0
            # quadtree's stratified soft shadow counts the cone's directions below the
            # horizon as blocked, as the truth does: near the terminator, where the light
            # sits within its 2 deg radius of the tangent plane, it is below 1; elsewhere
            # it equals the flat method's
            whole_cone_up = buf["normal"] @ np.asarray(light["light_dir"]) > np.sin(
                np.radians(2.0))
            stratified = m == "quadtree" and shadows == "soft"
            for name in ("coverage", "uv", "t", "normal", "visibility", "radiance"):
                keep = whole_cone_up if stratified and name in ("visibility", "radiance") \
                    else np.ones(whole_cone_up.shape, bool)
                np.testing.assert_allclose(buf[name][keep], base[name][keep], atol=1e-6,
                                           err_msg=f"{m} {shadows} {name}")
            assert not buf["fetches_light"].any()


def test_cylinder_plain_texturing_matches_the_truth_of_the_undisplaced_cylinder(renderer):
    # GL rasterizes the same triangles that Mitsuba traces (displace_surface with D = 0
    # returns the base mesh), through the same pixel centers: the same pixels are covered,
    # from the outside only (the open top shows the inside, which neither covers), with the
    # same uv and t up to float32 rounding. The normals differ by the faceting alone: GL's
    # is the interpolated base normal, the truth's the facet's geometric normal (what its
    # light-facing test and shading use), at most half a segment's angle, 360 / 48 / 2 deg,
    # apart, and along the cylinder's axis (z) not at all.
    from study.core.truth import TruthOptions, render_truth

    s = make_surface("cylinder", radius=1.0, segments=(48, 4), height=2.0)
    depth = np.zeros((16, 16), np.float32)
    hf = renderer.heightfield(depth)
    gl, _ = renderer.render_surface(hf, *geometry(s), **camera_args(SIDE_HIGH),
                                    depth_scale=DS, depth_unit=s.depth_unit, method="pom")
    truth = render_truth(depth, SIDE_HIGH, None, TruthOptions(
        DS, mesh=displace_surface(s, depth, DS), radiance=False)).buffers
    assert (gl["coverage"] != truth["coverage"]).sum() <= 2
    both = gl["coverage"] & truth["coverage"]
    assert both.sum() > 1500
    assert np.abs(gl["uv"] - truth["uv"])[both].max() < 1e-5
    assert np.abs(gl["t"] - truth["t"])[both].max() < 1e-5
    cos = np.sum(gl["normal"][both] * truth["normal"][both], axis=-1)
    angle = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    assert angle.max() < 360 / 48 / 2 + 0.01 and angle.max() > 0.5 * 360 / 48 / 2
    assert np.abs(gl["normal"][both][:, 2] - truth["normal"][both][:, 2]).max() < 1e-5


@pytest.mark.parametrize("kind", ["cylinder", "sphere"])
def test_constant_depth_seen_along_the_normal_is_depth_scale_times_depth_unit_deeper(
        renderer, kind):
    # D = c: the eye on -x looks at the point phi = pi, v = 1/2 along -N. The ray enters
    # the volume there and meets depth c after depth_scale * depth_unit * c world (the
    # tangent plane and the surface agree to first order on the axis of view), so t grows by
    # that much over plain texturing; the 4 pixels around the center are off axis by half a
    # pixel (0.3 deg), which changes the length by under 1e-4 of it, and move the hit by a
    # small fraction of a texel.
    c = 0.5
    s = make_surface(kind, radius=1.0, segments=(64, 32), height=2.0)
    hf = renderer.heightfield(np.full((16, 16), c, np.float32))
    args = camera_args(SIDE)
    pom, _ = renderer.render_surface(hf, *geometry(s), **args, depth_scale=DS,
                                     depth_unit=s.depth_unit, method="pom",
                                     params={"steps": 32})
    flat, _ = renderer.render_surface(hf, *geometry(s), **args, depth_scale=DS,
                                      depth_unit=s.depth_unit, method="flat")
    center = (slice(31, 33), slice(31, 33))
    assert pom["coverage"][center].all() and flat["coverage"][center].all()
    deeper = pom["t"][center] - flat["t"][center]
    np.testing.assert_allclose(deeper, DS * s.depth_unit * c, rtol=1e-3)
    texels = np.abs(pom["uv"][center] - flat["uv"][center]) * 16
    assert texels.max() < 0.05


def test_render_surface_refuses_bad_geometry(renderer):
    s = make_surface("cylinder", segments=(8, 2))
    hf = renderer.heightfield(np.zeros((4, 4), np.float32))
    args = camera_args(SIDE)
    with pytest.raises(ValueError):
        renderer.render_surface(hf, s.vertices, s.faces, s.uv, s.normals[:-1], s.tangents,
                                s.texel_scale, **args, depth_scale=DS, depth_unit=1.0)
    with pytest.raises(ValueError):
        renderer.render_surface(hf, *geometry(s), **args, depth_scale=DS, depth_unit=0.0)


# the seam (phi = 0) 45 deg off the view, so rays near it run across it
SEAM_VIEW = Camera(eye=(4.0 * np.cos(np.pi / 4), 4.0 * np.sin(np.pi / 4), 0.6),
                   target=(0.0, 0.0, 0.0), up=(0.0, 0.0, 1.0), fov_y_deg=40.0, width=96,
                   height=96)


def seam_case(renderer, method: str):
    """A cylinder tiled (3, 2) with a periodic map (crossed sines, 2 cycles a tile), POM
    and truth seen from SEAM_VIEW; returns (surface, pom, truth, map shape)."""
    from study.core.heightfield import make_heightfield
    from study.core.truth import TruthOptions, render_truth

    depth = make_heightfield(generator="sine", resolution=32,
                             params={"frequency": 2.0, "crossed": True})
    s = make_surface("cylinder", radius=1.0, segments=(192, 128), tiling=(3.0, 2.0))
    hf = renderer.heightfield(depth)
    near, far = SEAM_VIEW.near_far((0.0, 0.0, 0.0), 3.0)
    pom, _ = renderer.render_surface(
        hf, *geometry(s), view=SEAM_VIEW.view_matrix(), proj=SEAM_VIEW.projection_matrix(
            near, far), eye=np.asarray(SEAM_VIEW.eye), width=96, height=96, depth_scale=DS,
        depth_unit=s.depth_unit, uv_max=s.tiling, curvature=s.curvature, method=method,
        params={"steps": 64})
    truth = render_truth(depth, SEAM_VIEW, None, TruthOptions(
        DS, mesh=displace_surface(s, depth, DS), radiance=False)).buffers
    return s, pom, truth, depth.shape


@pytest.mark.parametrize("method", ["pom", "relief", "relaxed_cone", "quadtree"])
def test_a_tiled_cylinder_has_no_band_of_wrong_pixels_along_the_seam_or_tile_edges(
        renderer, method):
    # The seam (u = 0 = 3) and the tile edges (u = 1, 2; v = 1) of a periodic map: the
    # surface function is continuous across all of them up to one texel's step, so POM's
    # error must not jump there. Before the frame wrapped u and sampled the tile-local UV,
    # a ray crossing the seam was discarded (a band of holes as wide as the ray's run,
    # about 1.5 texels here: depth_scale * Sd = 0.1 world at 45 deg) and a ray crossing a
    # tile edge sampled the clamped border (errors of several texels). The band: the
    # truth's pixels within 2 texels of a tile edge, seen within 60 deg of the normal (the
    # outline's own silhouette error stays out). Tolerances: no hole at all in the band, and
    # its mean UV error within 0.05 texel of the mean elsewhere plus half of it (the one
    # texel step of the tile-local clamp, D[:, -1] to D[:, 0], is a real crease the march
    # must cross, and 64 steps resolve it to a fraction of a texel). Measured (pom, relief,
    # relaxed_cone alike): 982 band pixels, 0 holes; mean error 0.034 texels in the band,
    # 0.051 at the seam (which lies where the view is 30-60 deg off the normal), 0.025
    # elsewhere. quadtree walks one tile's cells at a time: at a tile edge it stops, moves
    # into the next tile and walks on (tileOf, surfaceContinues).
    from study.core import curved

    s, pom, truth, shape = seam_case(renderer, method)
    geo = curved.pixel_geometry(truth, s, SEAM_VIEW)
    uv = truth["uv"].astype(np.float64)
    near_edge = (np.abs(uv - np.round(uv)) * np.array(shape[::-1]) < 2.0).any(axis=-1)
    cov = truth["coverage"]
    band = cov & near_edge & (geo["view_angle_deg"] < 60.0)
    rest = cov & ~near_edge & (geo["view_angle_deg"] < 60.0)
    seam = band & ((uv[..., 0] < 0.1) | (uv[..., 0] > 2.9))
    assert seam.sum() > 100 and band.sum() > 500  # the seam and the edges are in view
    assert not (band & ~pom["coverage"]).any(), f"{(band & ~pom['coverage']).sum()} holes"
    aligned = curved.align_u(truth, pom, s)
    err = np.hypot(*((aligned["uv"] - truth["uv"]) * np.array(shape[::-1])).transpose(2, 0, 1))
    both = pom["coverage"]
    e_band, e_seam, e_rest = err[band & both].mean(), err[seam & both].mean(), err[rest & both].mean()
    assert e_band < 1.5 * e_rest + 0.05, (e_band, e_rest)
    assert e_seam < 1.5 * e_rest + 0.05, (e_seam, e_rest)
