"""The ground truth (study.core.truth): physics with known answers, the numpy bilinear
intersection, determinism, caching, files, and the scalar variant."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from bilinear_cells import exact_bilinear_hits

from study.core import buffers as buffers_mod
from study.core.cache import Cache
from study.core.camera import Camera
from study.core.scene import Light, View
from study.core.truth import TruthOptions, cone_directions, render_truth, write_truth

REPO = Path(__file__).resolve().parent.parent


def top_down(width: int = 64, distance: float = 2.0, fov: float = 40.0) -> Camera:
    return View("top", elevation=90.0, azimuth=0.0, distance=distance, fov=fov,
                width=width, height=width).camera(1.0)


def hits_on_plane(camera: Camera, z0: float) -> tuple[np.ndarray, np.ndarray]:
    """Analytic ray/plane z = z0: distance t (H, W) and hit points (H, W, 3)."""
    o, d = camera.primary_rays()
    t = (z0 - o[..., 2]) / d[..., 2]
    return t, o + t[..., None] * d


# -- flat map ------------------------------------------------------------------------------


def test_flat_map_t_is_the_plane_distance_and_every_light_above_the_horizon_is_visible():
    # D = c everywhere: the surface is the plane z0 = -depth_scale * S * c, so a ray from
    # the eye hits it at t = (z0 - eye_z) / d_z wherever the hit is inside the patch, and
    # nothing above a plane can shadow it.
    c, depth_scale = 0.5, 0.1
    depth = np.full((16, 16), c, np.float32)
    cam = View("v", elevation=50.0, azimuth=30.0, distance=2.0, fov=45.0,
               width=80, height=64).camera()
    z0 = -depth_scale * c
    t_plane, p = hits_on_plane(cam, z0)
    inside = (np.abs(p[..., 0]) < 0.5 - 1e-4) & (np.abs(p[..., 1]) < 0.5 - 1e-4)
    edge = (np.abs(p[..., 0]) < 0.5 + 1e-4) & (np.abs(p[..., 1]) < 0.5 + 1e-4) & ~inside
    lights = [Light("low", 2.0, 10.0), Light("mid", 30.0, 135.0), Light("high", 89.5, 250.0),
              Light("soft", 10.0, 300.0, angular_radius=5.0)]
    for light in lights:
        tr = render_truth(depth, cam, light, TruthOptions(
            depth_scale, radiance=False, shadow_rays=32))
        b = tr.buffers
        cov = b["coverage"]
        assert (cov[inside]).all() and not cov[~inside & ~edge].any()
        np.testing.assert_allclose(b["t"][inside], t_plane[inside], rtol=2e-6, atol=2e-6)
        np.testing.assert_allclose(b["uv"][inside], p[inside][:, :2] + 0.5, atol=2e-6)
        np.testing.assert_allclose(b["normal"][cov], np.tile([0, 0, 1.0], (cov.sum(), 1)),
                                   atol=1e-6)
        assert (b["visibility"][cov] == 1.0).all(), light
        assert (b["visibility"][~cov] == 0.0).all() and (b["t"][~cov] == 0.0).all()


def test_flat_map_radiance_is_albedo_over_pi_times_e_cos():
    # Lambert: L = albedo / pi * E * max(0, n.l) * V, n = +z, V = 1, so n.l = sin(elevation).
    depth = np.zeros((16, 16), np.float32)
    cam = View("v", elevation=70.0, azimuth=0.0, distance=2.2, fov=40.0,
               width=64, height=64).camera()
    light = Light("sun", elevation=30.0, azimuth=45.0, irradiance=3.0)
    albedo = (0.8, 0.5, 0.2)
    tr = render_truth(depth, cam, light, TruthOptions(0.08, albedo=albedo, spp=8))
    cov = tr.buffers["coverage"]
    # fully covered pixels (all 8 neighbours covered): the box filter sees only the plane
    inner = _interior(cov)
    expected = np.array(albedo) / math.pi * 3.0 * math.sin(math.radians(30.0))
    np.testing.assert_allclose(tr.buffers["radiance"][inner], np.tile(expected, (inner.sum(), 1)),
                               rtol=1e-5)
    assert inner.sum() > 1000


def _neighbour_spread(values: np.ndarray) -> np.ndarray:
    """max - min of ``values`` (H, W) over each pixel's 3 x 3 neighbourhood."""
    shifted = [np.roll(np.roll(values, dy, 0), dx, 1) for dy in (-1, 0, 1) for dx in (-1, 0, 1)]
    return np.max(shifted, axis=0) - np.min(shifted, axis=0)


def _interior(mask: np.ndarray) -> np.ndarray:
    """Pixels of ``mask`` whose 8 neighbours are in it too (not on the image border)."""
    out = mask.copy()
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            out &= np.roll(np.roll(mask, dy, 0), dx, 1)
    out[[0, -1], :] = out[:, [0, -1]] = False
    return out


def test_radiance_follows_the_lambert_convention_on_a_curved_map():
    # On a smooth map, away from shadow edges and the outline, Mitsuba's pixel average of
    # albedo / pi * E * max(0, n.l) equals the formula evaluated with the buffers' normal
    # at the pixel center (the facet's geometric normal, which Mitsuba shades with), up to
    # the normal's variation across one pixel: the facets are about a pixel wide, so the
    # bound is 1% plus the spread of n.l over the pixel's 8 neighbours' centers (the
    # facets a pixel's samples can land on); inside a shadow it is black.
    i, j = np.meshgrid(np.arange(32), np.arange(32), indexing="ij")
    depth = (0.5 + 0.5 * np.sin(2 * np.pi * j / 32) * np.cos(2 * np.pi * i / 32)).astype(
        np.float32)
    cam = View("v", elevation=55.0, azimuth=20.0, distance=2.0, fov=40.0,
               width=96, height=96).camera()
    high = Light("high", elevation=40.0, azimuth=250.0, irradiance=2.5)
    low = Light("low", elevation=8.0, azimuth=250.0, irradiance=2.5)  # casts shadows
    for light in (high, low):
        b = render_truth(depth, cam, light, TruthOptions(
            0.06, albedo=(0.7, 0.7, 0.7), spp=16, refine=2)).buffers
        lit = _interior(b["coverage"] & (b["visibility"] == 1.0))
        cos = np.maximum(0.0, b["normal"] @ light.direction())
        expected = 0.7 / math.pi * 2.5 * cos
        bound = 0.01 * expected + 0.7 / math.pi * 2.5 * _neighbour_spread(cos)
        err = np.abs(b["radiance"][..., 0] - expected)
        if light is high:
            assert lit.sum() > 3000
            assert np.all(err[lit] <= bound[lit] + 1e-3)
        else:
            core = _interior(b["coverage"] & (b["visibility"] == 0.0))
            assert core.sum() > 50 and lit.sum() > 1000
            assert (b["radiance"][core] == 0.0).all()
            assert np.all(err[lit] <= bound[lit] + 4e-3)


def test_albedo_bitmap_is_bilinear_clamped_with_row_zero_at_v_zero():
    # albedo 2 x 2 texels: red in row 0 / col 0 ... sampled like GL's LINEAR + CLAMP_TO_EDGE:
    # for u, v < 1/4 (inside the first texel's center) the value is texel [0, 0] exactly.
    albedo = np.zeros((2, 2, 3), np.float32)
    albedo[0, 0] = [1.0, 0.0, 0.0]
    albedo[0, 1] = [0.0, 1.0, 0.0]
    albedo[1, 0] = [0.0, 0.0, 1.0]
    albedo[1, 1] = [1.0, 1.0, 1.0]
    cam = top_down(64)
    light = Light("sun", elevation=90.0, irradiance=math.pi)  # L = albedo exactly
    tr = render_truth(np.zeros((8, 8), np.float32), cam, light, TruthOptions(
        0.05, albedo=albedo, spp=16))
    b = tr.buffers
    u, v = b["uv"][..., 0], b["uv"][..., 1]
    rad = b["radiance"]
    cov = b["coverage"]
    for (lo_u, lo_v), (i, j) in [((True, True), (0, 0)), ((False, True), (0, 1)),
                                 ((True, False), (1, 0)), ((False, False), (1, 1))]:
        # (away from the patch outline, where the box filter sees part background)
        band_u = (u > 0.03) & (u < 0.2) if lo_u else (u > 0.8) & (u < 0.97)
        band_v = (v > 0.03) & (v < 0.2) if lo_v else (v > 0.8) & (v < 0.97)
        sel = cov & band_u & band_v
        assert sel.sum() > 20
        np.testing.assert_allclose(rad[sel], np.tile(albedo[i, j], (sel.sum(), 1)), atol=1e-5)
    # between the texel centers (u = 1/4 and 3/4) the value is linear in u; the box filter's
    # average of a linear function over a pixel is its center value (up to sampling noise)
    sel = cov & (u > 0.3) & (u < 0.7) & (v > 0.03) & (v < 0.2)
    assert sel.sum() > 50
    wgt = (u[sel] - 0.25) / 0.5
    np.testing.assert_allclose(rad[sel][:, 0], 1.0 - wgt, atol=0.01)
    np.testing.assert_allclose(rad[sel][:, 1], wgt, atol=0.01)
    assert np.abs(rad[sel][:, 2]).max() < 1e-6


# -- coverage ------------------------------------------------------------------------------


def test_top_down_coverage_is_the_patch_footprint():
    # Straight down from height 2 with fov 40 at W = H = 64: a pixel center at normalized
    # image coordinate x_n = (2c + 1 - W) / W sees world offset x_n * tan(20 deg) * (2 - z0)
    # on the plane z0 = -depth_scale * c. It is covered iff |offset| <= 1/2 in both axes,
    # so the count is (#columns with |x_n| <= 1/2 / ((2 - z0) tan 20deg))^2.
    w, depth_scale, c = 64, 0.1, 0.5
    z0 = -depth_scale * c
    limit = 0.5 / ((2.0 - z0) * math.tan(math.radians(20.0)))
    xn = (2 * np.arange(w) + 1 - w) / w
    assert np.min(np.abs(np.abs(xn) - limit)) > 1e-3  # no pixel center on the edge
    per_axis = int(np.sum(np.abs(xn) <= limit))
    flat = np.full((16, 16), c, np.float32)
    tr = render_truth(flat, top_down(w), None, TruthOptions(depth_scale))
    assert int(tr.buffers["coverage"].sum()) == per_axis**2
    assert "visibility" not in tr.buffers and "radiance" not in tr.buffers

    # any map: the footprint lies between those of the top (z = 0) and bottom (z = -K) planes
    depth = np.random.default_rng(5).random((16, 16)).astype(np.float32)
    tr = render_truth(depth, top_down(w), None, TruthOptions(depth_scale))
    got = int(tr.buffers["coverage"].sum())
    bounds = []
    for zb in (0.0, -depth_scale):
        lim = 0.5 / ((2.0 - zb) * math.tan(math.radians(20.0)))
        bounds.append(int(np.sum(np.abs(xn) <= lim)) ** 2)
    assert bounds[1] <= got <= bounds[0]


def test_rays_that_meet_the_underside_are_not_coverage():
    # Seen from below (elevation -30 deg) every ray that meets the patch meets its
    # underside: the surface is open, so nothing is covered.
    depth = np.random.default_rng(2).random((8, 8)).astype(np.float32)
    cam = View("below", elevation=-30.0, azimuth=0.0, distance=2.0, fov=40.0,
               width=48, height=48).camera()
    _, p = hits_on_plane(cam, -0.05)
    assert ((np.abs(p[..., 0]) < 0.4) & (np.abs(p[..., 1]) < 0.4)).sum() > 200
    tr = render_truth(depth, cam, Light("l", 45.0), TruthOptions(0.1, spp=4))
    assert not tr.buffers["coverage"].any()
    assert not tr.buffers["radiance"].any() and not tr.buffers["visibility"].any()


# -- shadows -------------------------------------------------------------------------------

STEP_W = 32
STEP_SCALE = 0.1


def step_map() -> np.ndarray:
    """Plateau (depth 0) for u < 1/2, floor (depth 1) beyond; the bilinear surface ramps
    between the texel centers 15 and 16, i.e. x_top = -1/64 to x_bot = +1/64."""
    d = np.zeros((STEP_W, STEP_W), np.float32)
    d[:, STEP_W // 2 :] = 1.0
    return d


def test_step_edge_casts_the_shadow_band_trigonometry_predicts():
    # Light from -x at elevation theta. The plateau's edge (x_top, z = 0) shadows the floor
    # (z = -h, h = depth_scale * S) up to x_s = x_top + h / tan(theta): a floor point at x
    # sees the light iff its ray toward the light, rising h over a run of h / tan(theta),
    # clears the edge. The floor begins at x_bot = x_top + S / W, so the band on the floor
    # is h / tan(theta) - S / W wide. The ramp faces away from the light (its slope,
    # atan(h W / S) = 72.6 deg, is steeper than theta), so it is dark too; the plateau is lit.
    theta = 30.0
    h = STEP_SCALE
    x_top, x_bot = (15.5 / STEP_W - 0.5), (16.5 / STEP_W - 0.5)
    x_s = x_top + h / math.tan(math.radians(theta))
    light = Light("sun", elevation=theta, azimuth=180.0)
    tr = render_truth(step_map(), top_down(128), light, TruthOptions(STEP_SCALE, radiance=False))
    b = tr.buffers
    cov = b["coverage"]
    x = b["uv"][..., 0] - 0.5
    vis = b["visibility"]
    floor_px = cov & (x > x_bot + 1e-4)
    pixel = 1.0 / 100  # a pixel's footprint here is about 0.0085 world units
    assert (vis[floor_px & (x < x_s - 1e-3)] == 0).all()
    assert (vis[floor_px & (x > x_s + 1e-3)] == 1).all()
    assert (vis[cov & (x < x_top - 1e-4)] == 1).all()
    assert (vis[cov & (x > x_top + 1e-4) & (x < x_bot - 1e-4)] == 0).all()
    # the measured band: from the floor's start to the first lit floor pixel
    last_dark = x[floor_px & (vis == 0)].max()
    first_lit = x[floor_px & (vis == 1)].min()
    assert last_dark < x_s < first_lit and first_lit - last_dark < 2 * pixel
    band = 0.5 * (last_dark + first_lit) - x_bot
    assert band == pytest.approx(h / math.tan(math.radians(theta)) - 1.0 / STEP_W, abs=pixel)


def test_truth_normal_is_the_exact_normal_and_the_facets_floor_is_measured():
    # The truth's normal buffer is the exact normal of the bilinear surface at its exact
    # point; before that refinement (exact=False) it is the mesh's geometric normal. On the
    # step map every cell
    # is planar (D is linear in u and constant in v within a cell), so the mesh's facets
    # lie in the bilinear surface and their normals are its exact normals: the normal
    # floor is float32 rounding. On a random map the cells are twisted (bilinear, not
    # planar): the facets' normals differ from the exact ones, and a mesh refined to
    # half-texel vertices (refine 2) follows the exact normal more closely than refine 1.
    from study.core.metrics import normal_floor

    light = Light("sun", elevation=40.0, azimuth=200.0)
    cam = View("v", elevation=60.0, azimuth=30.0, distance=2.0, fov=40.0,
               width=64, height=64).camera()
    step = render_truth(step_map(), cam, light, TruthOptions(STEP_SCALE, radiance=False)).buffers
    floor = normal_floor(step, step_map(), STEP_SCALE)
    assert floor["normal_floor_max_deg"] < 0.05
    rng = np.random.default_rng(5)
    rough = rng.random((16, 16)).astype(np.float32)
    coarse, fine = (normal_floor(render_truth(rough, cam, light, TruthOptions(
        0.05, radiance=False, refine=r, exact=False)).buffers, rough, 0.05)
                    for r in (1, 2))
    assert coarse["normal_floor_mean_deg"] > 0.5
    assert fine["normal_floor_mean_deg"] < 0.8 * coarse["normal_floor_mean_deg"]
    # made exact, the truth's normal is the surface's at its point (float32 rounding)
    exact = normal_floor(render_truth(rough, cam, light, TruthOptions(
        0.05, radiance=False, refine=1)).buffers, rough, 0.05)
    assert exact["normal_floor_max_deg"] < 0.01


def test_step_edge_soft_shadow_has_umbra_and_penumbra_where_the_cone_predicts():
    # A cone of radius r about elevation theta: the steepest and flattest rays in the
    # light's plane rise at theta + r and theta - r (rays turned sideways rise in between),
    # so floor points before x_top + h / tan(theta + r) see none of the light (umbra),
    # those beyond x_top + h / tan(theta - r) all of it, and visibility grows across the
    # penumbra between. (Pixels near the patch's y-edges are left out: there sideways rays
    # leave the open patch.)
    theta, r = 30.0, 4.0
    h = STEP_SCALE
    x_top, x_bot = (15.5 / STEP_W - 0.5), (16.5 / STEP_W - 0.5)
    x_umbra = x_top + h / math.tan(math.radians(theta + r))
    x_lit = x_top + h / math.tan(math.radians(theta - r))
    light = Light("sun", elevation=theta, azimuth=180.0, angular_radius=r)
    tr = render_truth(step_map(), top_down(128), light, TruthOptions(
        STEP_SCALE, radiance=False, shadow_rays=64))
    b = tr.buffers
    x, y = b["uv"][..., 0] - 0.5, b["uv"][..., 1] - 0.5
    vis = b["visibility"]
    floor_px = b["coverage"] & (x > x_bot + 1e-4) & (np.abs(y) < 0.35)
    assert (vis[floor_px & (x < x_umbra - 1e-3)] == 0).all()
    assert (vis[floor_px & (x > x_lit + 1e-3)] == 1).all()
    pen = floor_px & (x > x_umbra + 5e-3) & (x < x_lit - 5e-3)
    assert pen.sum() > 50 and ((vis[pen] > 0) & (vis[pen] < 1)).all()
    order = np.argsort(x[floor_px], kind="stable")
    assert (np.diff(vis[floor_px][order]) >= 0).all()
    assert set(np.unique(vis * 64).round(4)) <= set(np.arange(65.0))


def test_cone_directions_lie_in_the_cone_and_spread_evenly():
    d = np.array([0.3, -0.2, 0.9])
    d /= np.linalg.norm(d)
    dirs = cone_directions(d, 5.0, 64)
    cos_r = math.cos(math.radians(5.0))
    cosines = dirs @ d
    assert dirs.shape == (64, 3) and (cosines > cos_r).all()
    np.testing.assert_allclose(np.linalg.norm(dirs, axis=1), 1.0)
    # uniform in solid angle: the mean direction is the axis (up to lattice error)
    assert np.linalg.norm(dirs.mean(axis=0) / np.linalg.norm(dirs.mean(axis=0)) - d) < 2e-3
    assert cone_directions(d, 0.0, 64).shape == (1, 3)


# -- the numpy bilinear intersection --------------------------------------------------------


def test_truth_uv_matches_the_exact_bilinear_intersection_within_the_floor():
    # The mesh's vertical error is at most floor_max (depth units), i.e. delta =
    # floor_max * depth_scale * S in z. Along a ray the gap "ray z - surface z" changes at
    # rate g = |d gap / dt| at the hit, so the hit moves by at most about delta / g in t and
    # by delta / g * |d_xy| / S in uv. The view (45..75 deg rays over slopes < 22 deg) has
    # no grazing rays and no occlusion boundaries, so this linear bound holds everywhere.
    depth = np.random.default_rng(7).random((8, 8)).astype(np.float32)
    depth_scale = 0.05
    cam = View("v", elevation=60.0, azimuth=35.0, distance=2.2, fov=30.0,
               width=64, height=64).camera()
    exact = exact_bilinear_hits(depth, depth_scale, cam)
    worst = {}
    for refine in (1, 4):
        tr = render_truth(depth, cam, None, TruthOptions(depth_scale, refine=refine, exact=False))
        b = tr.buffers
        floor = tr.meta["floor"]["max"]
        assert floor == pytest.approx(tr.meta["mesh"]["floor_max"]) and floor > 0
        both = b["coverage"] & exact["coverage"]
        assert both.sum() > 1500
        assert (b["coverage"] != exact["coverage"]).sum() <= 4  # rays grazing the outline
        delta_t = floor * depth_scale / exact["gap_rate"]
        tol_uv = 1.2 * delta_t * exact["dxy"] + 2e-6
        err_uv = np.linalg.norm(b["uv"] - exact["uv"], axis=-1)
        assert (err_uv[both] <= tol_uv[both]).all()
        err_t = np.abs(b["t"] - exact["t"])
        assert (err_t[both] <= 1.2 * delta_t[both] + 5e-6).all()
        worst[refine] = float(err_uv[both].max())
    # the floor is real: refining 4x shrinks the uv error (about 16x: twist / r^2)
    assert worst[4] < worst[1] / 8
    # made exact on the bilinear surface (the default), the truth is the exact hit at
    # refine 1 already, to float32 rounding
    b = render_truth(depth, cam, None, TruthOptions(depth_scale, refine=1)).buffers
    both = b["coverage"] & exact["coverage"]
    assert np.linalg.norm(b["uv"] - exact["uv"], axis=-1)[both].max() < 1e-6
    assert np.abs(b["t"] - exact["t"])[both].max() < 1e-5



def test_exact_truth_is_the_walk_and_its_hard_shadow_the_exact_shadow_ray():
    # Made exact, the truth's uv and t are the exact walk's (pom_gl.reference.surface_hit)
    # for every pixel both cover, its normal the surface's, and a hard light's visibility
    # is the exact shadow ray from that point (facing by the exact normal): the same
    # functions, so equal to float32 rounding. The sidecar counts what the step did; the
    # truth before it (exact=False) records none.
    from pom_gl import reference as ref
    from study.core.metrics import surface_normal

    depth = np.random.default_rng(11).random((12, 12)).astype(np.float32)
    ds = 0.15
    cam = View("v", elevation=35.0, azimuth=120.0, distance=2.0, fov=40.0,
               width=64, height=64).camera()
    sun = Light("sun", elevation=12.0, azimuth=200.0)
    tr = render_truth(depth, cam, sun, TruthOptions(ds, radiance=False))
    b = tr.buffers
    o, d = cam.primary_rays()
    hit = ref.surface_hit(depth, o, d, ds)
    both = b["coverage"] & hit["covered"]
    assert both.sum() > 1000 and (b["coverage"] != hit["covered"]).sum() <= 2
    assert np.abs(b["uv"] - hit["uv"])[both].max() < 1e-6
    assert np.abs(b["t"] - hit["t"])[both].max() < 1e-5
    n = surface_normal(depth, hit["uv"][both], ds)
    assert np.abs(b["normal"][both] - n).max() < 1e-5
    lit = (n @ sun.direction() > 0) & ~ref.exact_shadow(depth, hit["uv"][both],
                                                         sun.direction(), ds,
                                                         hit["depth"][both])
    assert 0.05 < lit.mean() < 0.95
    assert ((b["visibility"][both] > 0.5) != lit).sum() <= 1
    counts = tr.meta["exact"]
    assert counts["covered_px"] == int(b["coverage"].sum()) and counts["mesh_only_px"] <= 2
    assert counts["mesh_shadow_disagree_px"] >= 0 and counts["ill_px"] >= 0
    assert render_truth(depth, cam, sun, TruthOptions(
        ds, radiance=False, exact=False)).meta["exact"] is None

# -- scale invariance ----------------------------------------------------------------------


def test_truth_does_not_depend_on_the_world_scale():
    # Every length of the scene (patch, volume depth, eye distance) is S times the S = 1
    # scene, and no quantity the truth returns has a unit except t: coverage, uv,
    # visibility, normal and radiance must be the same at every S, and t = S * t(S = 1).
    # The step edge at S = 1e-3 is a volume 1e-4 deep: an absolute ray offset or clip
    # plane of that order shows as lost shadows or an empty image.
    light = Light("sun", elevation=30.0, azimuth=180.0, irradiance=3.0)
    out = {}
    for s in (1e-3, 1.0, 1e4):
        cam = Camera.from_orbit(60.0, 20.0, 2.0, 40.0, 40, 40, patch_size=s)
        out[s] = render_truth(step_map(), cam, light, TruthOptions(
            STEP_SCALE, patch_size=s, spp=4, shadow_rays=1)).buffers
    ref = out[1.0]
    cov = ref["coverage"]
    assert 400 < cov.sum() < cov.size and 0 < ref["visibility"][cov].mean() < 0.95
    for s, b in out.items():
        # the inputs differ only by the rounding of S * x in float64: the same float32 scene
        assert np.array_equal(b["coverage"], cov), s
        assert np.abs(b["uv"] - ref["uv"]).max() * STEP_W < 1e-4, s  # texels
        assert np.array_equal(b["visibility"], ref["visibility"]), s
        np.testing.assert_allclose(b["normal"], ref["normal"], atol=1e-5, err_msg=str(s))
        np.testing.assert_allclose(b["radiance"], ref["radiance"], atol=1e-5, err_msg=str(s))
        np.testing.assert_allclose(b["t"][cov] / s, ref["t"][cov], rtol=1e-6, err_msg=str(s))


# -- determinism, cache, files ---------------------------------------------------------------


def test_two_runs_give_bit_identical_buffers():
    depth = np.random.default_rng(3).random((16, 16)).astype(np.float32)
    cam = View("v", elevation=40.0, azimuth=60.0, distance=2.0, fov=40.0,
               width=64, height=64).camera()
    light = Light("sun", elevation=35.0, azimuth=200.0, angular_radius=3.0)
    albedo = np.random.default_rng(4).random((16, 16, 3)).astype(np.float32)
    opts = dict(spp=8, shadow_rays=16, gi=True)
    a = render_truth(depth, cam, light, TruthOptions(0.1, albedo=albedo, reuse_scene=False, **opts))
    # the kept scene, re-aimed at another light and another view, then back: same bits
    other = View("o", elevation=70.0, distance=2.5, width=32, height=32).camera()
    render_truth(depth, other, Light("l2", 60.0, 10.0), TruthOptions(0.1, albedo=albedo, **opts))
    b = render_truth(depth, cam, light, TruthOptions(0.1, albedo=albedo, **opts))
    assert set(a.buffers) == {"coverage", "uv", "t", "normal", "visibility", "radiance"}
    for name in a.buffers:
        assert np.array_equal(a.buffers[name], b.buffers[name]), name
    assert np.array_equal(a.radiance_gi, b.radiance_gi)
    # GI adds interreflection: never darker than direct light alone (up to sampling noise)
    cov = a.buffers["coverage"]
    assert a.radiance_gi[cov].mean() >= a.buffers["radiance"][cov].mean()


def test_truth_is_cached_by_content_key(tmp_path):
    cache = Cache(tmp_path)
    depth = np.random.default_rng(3).random((8, 8)).astype(np.float32)
    cam = top_down(32)
    light = Light("sun", elevation=45.0)
    first = render_truth(depth, cam, light, TruthOptions(0.1, spp=4), cache=cache)
    again = render_truth(depth, cam, light, TruthOptions(0.1, spp=4), cache=cache)
    assert cache.hits["truth"] == 1 and cache.misses["truth"] == 1
    assert cache.misses["mesh"] == 1
    for name in first.buffers:
        assert np.array_equal(first.buffers[name], again.buffers[name])
    assert again.meta["keys"]["truth"] == first.meta["keys"]["truth"]
    # the exact truth shades its exact points with no samples: spp is not in its key
    render_truth(depth, cam, light, TruthOptions(0.1, spp=8), cache=cache)
    assert cache.hits["truth"] == 2 and cache.misses["truth"] == 1
    # Mitsuba's direct image of the mesh truth is sampled at spp: spp 8 is a new key
    render_truth(depth, cam, light, TruthOptions(0.1, spp=4, exact=False), cache=cache)
    assert cache.misses["truth"] == 2
    render_truth(depth, cam, light, TruthOptions(
        0.1, spp=8, exact=False), cache=cache)  # new key, the mesh is reused
    assert cache.misses["truth"] == 3 and cache.hits["mesh"] == 2
    # a corrupt truth entry is rebuilt
    for path in (tmp_path / "truth").rglob("*.npz"):
        path.write_bytes(b"not an npz")
    render_truth(depth, cam, light, TruthOptions(0.1, spp=4), cache=cache)
    assert cache.misses["truth"] == 4


def test_write_truth_writes_buffers_sidecar_depth_and_preview(tmp_path):
    depth = np.random.default_rng(8).random((8, 8)).astype(np.float32)
    cam = View("v", elevation=50.0, distance=2.0, width=48, height=40).camera()
    light = Light("sun", elevation=40.0, azimuth=90.0)
    paths = write_truth(tmp_path / "out", depth, cam, light, TruthOptions(
        0.08, spp=4, gi=True, scene_hash="abc123", refine=2))
    for key in ("buffers", "sidecar", "depth", "preview", "gi"):
        assert paths[key].exists(), key
    bufs, meta = buffers_mod.load(paths["buffers"])
    assert bufs["coverage"].shape == (40, 48)
    assert set(bufs) == {"coverage", "uv", "t", "normal", "visibility", "radiance"}
    np.testing.assert_array_equal(np.load(paths["depth"]), depth)
    for field in ("eye", "target", "up", "fov_y_deg", "width", "height"):
        assert field in meta["camera"]
    assert meta["light"]["direction"] == pytest.approx(list(light.direction()))
    assert meta["light"]["angular_radius_deg"] == 0.0 and meta["light"]["irradiance"] == 3.0
    assert meta["depth_scale"] == 0.08 and meta["patch_size"] == 1.0
    assert meta["mesh"]["refine"] == 2 and meta["floor"]["max"] == meta["mesh"]["floor_max"]
    assert meta["mitsuba_variant"] and meta["versions"]["mitsuba"]
    assert meta["keys"]["scene"] == "abc123" and meta["keys"]["depth_sha256"]
    json.dumps(meta)
    from PIL import Image

    assert Image.open(paths["preview"]).size == (4 * 48, 40)
    gi_bufs, gi_meta = buffers_mod.load(paths["gi"])
    assert set(gi_bufs) == {"coverage", "radiance"} and gi_meta["gi_integrator"]["type"] == "path"


# -- camera and variants ---------------------------------------------------------------------


def test_hand_built_rays_match_the_mitsuba_sensor():
    # the radiance comes from Mitsuba's sensor, the geometry buffers from Camera.primary_rays:
    # through pixel centers both must be the same rays (the sensor's origin sits on the near
    # plane, on the same line)
    from study.core.variant import mitsuba

    mi = mitsuba()
    if mi.variant().startswith("scalar"):
        pytest.skip("vectorized check")
    import drjit as dr

    cam = View("v", elevation=35.0, azimuth=70.0, distance=2.0, fov=50.0,
               width=40, height=24).camera()
    sensor = mi.load_dict(cam.mitsuba_sensor(mi))
    idx = dr.arange(mi.UInt32, cam.width * cam.height)
    pos = mi.Point2f((mi.Float(idx % cam.width) + 0.5) / cam.width,
                     (mi.Float(idx // cam.width) + 0.5) / cam.height)
    ray, _ = sensor.sample_ray(0.0, 0.5, pos, mi.Point2f(0.5, 0.5))
    o, d = cam.primary_rays()
    d_mi = np.asarray(ray.d).T.reshape(d.shape)
    o_mi = np.asarray(ray.o).T.reshape(o.shape)
    np.testing.assert_allclose(d_mi, d, atol=2e-6)
    off = o_mi - o
    np.testing.assert_allclose(np.cross(off, d), 0.0, atol=1e-6)


_SCALAR_SCRIPT = r"""
import sys, numpy as np
from study.core.scene import Light, View
from study.core.truth import TruthOptions, render_truth
depth = np.random.default_rng(1).random((8, 8)).astype(np.float32)
cam = View("v", elevation=35, azimuth=20, distance=2.0, fov=40, width=32, height=32).camera()
tr = render_truth(depth, cam, Light("l", 30, 100, angular_radius=4),
                  TruthOptions(0.15, spp=2, shadow_rays=16))
assert tr.meta["mitsuba_variant"] == sys.argv[2], tr.meta["mitsuba_variant"]
np.savez(sys.argv[1], **tr.buffers)
"""


def test_scalar_variant_gives_the_same_geometry_buffers(tmp_path):
    outs = {}
    for variant in ("scalar_rgb", "llvm_ad_rgb"):
        env = dict(os.environ, POM_STUDY_VARIANT=variant, POM_STUDY_CACHE=str(tmp_path))
        if variant == "llvm_ad_rgb":
            from study.core.variant import active_variant

            if active_variant().name != "llvm_ad_rgb":
                pytest.skip(f"llvm variant unavailable: {active_variant().reason}")
            env["DRJIT_LIBLLVM_PATH"] = active_variant().llvm_path or ""
        out = tmp_path / f"{variant}.npz"
        proc = subprocess.run([sys.executable, "-c", _SCALAR_SCRIPT, str(out), variant],
                              cwd=REPO, env=env, capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stderr[-2000:]
        with np.load(out) as z:
            outs[variant] = {k: z[k] for k in z.files}
    s, v = outs["scalar_rgb"], outs["llvm_ad_rgb"]
    assert 200 < s["coverage"].sum() < s["coverage"].size
    for name in ("coverage", "uv", "t", "visibility"):
        np.testing.assert_allclose(s[name].astype(float), v[name].astype(float), atol=1e-6,
                                   err_msg=name)
    np.testing.assert_allclose(s["normal"], v["normal"], atol=1e-6)
    # radiance: different random streams, same image up to sampling noise
    assert abs(float(s["radiance"].mean() - v["radiance"].mean())) < 0.02


def test_the_truth_verb_writes_what_the_sweep_computes(tmp_path):
    # one product, one recipe (issue 28, item 3): `pom-study truth` is drive.truth_of's
    # truth, from the same cache entry, written out; it once had its own albedo rule, always
    # passed the light and turned radiance on
    from tiny_scenes import SINE_16

    from study.cli import main as cli_main
    from study.core import drive
    from study.core.scene import load_scene

    (tmp_path / "s.toml").write_text(SINE_16)
    cache = Cache(tmp_path / "cache")
    assert cli_main(["truth", str(tmp_path / "s.toml"), "--out", str(tmp_path / "out"),
                     "--cache-dir", str(cache.root), "--spp", "4"]) == 0
    written, _ = buffers_mod.load(tmp_path / "out" / "truth.exr")
    scene = load_scene(tmp_path / "s.toml")
    setting = drive.Setting(scene, scene.views[0], scene.lights[0] if scene.lights else None,
                            truth_spp=4, mesh_refine=2)
    entries = sorted((cache.root / "truth").rglob("*.npz"))
    assert len(entries) == 1
    truth = drive.truth_of(setting, cache)
    assert sorted((cache.root / "truth").rglob("*.npz")) == entries  # the verb's entry
    assert set(written) == set(truth.buffers)
    for name, arr in truth.buffers.items():
        assert np.array_equal(written[name], arr), name
    depth = np.load(tmp_path / "out" / "depth.npy")
    assert np.array_equal(depth, drive.depth_map(scene, cache))


def test_the_exact_truths_image_is_the_lambertian_shading_of_its_exact_points():
    # A flat map at depth 0.5 with a constant albedo 0.6 under a sun at 40 deg: every
    # covered pixel faces straight up and nothing can shadow it, so the exact point's
    # shading is L = 0.6 / pi * E * sin(40 deg) exactly, with no sampling noise (Mitsuba's
    # render of the mesh is the same up to its pixel filter at the outline). A stair map
    # shadows its lower half: there L is 0 where the exact shadow ray is blocked.
    cam = Camera.from_orbit(60.0, 30.0, 2.0, 35.0, 48, 48)
    sun = Light(name="sun", elevation=40.0, azimuth=200.0, irradiance=3.0)
    flat = np.full((16, 16), 0.5, np.float32)
    t = render_truth(flat, cam, sun, TruthOptions(
        0.05, albedo=(0.6, 0.6, 0.6), spp=4, shadow_rays=1))
    cov = t.buffers["coverage"].astype(bool)
    expected = 0.6 / math.pi * 3.0 * math.sin(math.radians(40.0))
    assert cov.sum() > 500
    np.testing.assert_allclose(t.buffers["radiance"][cov], expected, rtol=1e-5)
    assert np.all(t.buffers["radiance"][~cov] == 0)
    steps = np.where(np.arange(16)[None, :] < 8, 0.0, 1.0).repeat(16, 0).astype(np.float32)
    t = render_truth(steps, cam, Light(name="low", elevation=20.0, azimuth=180.0), TruthOptions(
        0.2, albedo=(0.6, 0.6, 0.6), spp=4, shadow_rays=1))
    cov = t.buffers["coverage"].astype(bool)
    dark = cov & (t.buffers["visibility"] == 0)
    assert dark.any() and np.all(t.buffers["radiance"][dark] == 0)
    lit = cov & (t.buffers["visibility"] == 1)
    assert np.all(t.buffers["radiance"][lit].max(axis=-1) > 0)
