"""Non-square maps keep their aspect (docs/conventions.md, The patch).

A W x H map lies on a patch of square texels: ``patch_size`` S is its long side, the other
side is S times the aspect. The maps here are small smooth reliefs saved as NPY (43 x 37 and
25 x 37 texels, neither side a power of two). Each test says why its expected value is right.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import pom_gl
from pom_gl import accel
from pom_gl import reference as ref
from pom_gl.patch import patch_extent, patch_scale, to_method
from study.core import heightfield as hfm
from study.core import metrics
from study.core.camera import Camera, direction_from_angles

pytestmark = pytest.mark.usefixtures("gl_ctx")

DS = 0.08
S = 2.0  # the patch's long side, world units
SHAPES = [(37, 43), (37, 25)]  # (H, W): wide and tall


def smooth_map(h: int, w: int) -> np.ndarray:
    """A smooth relief over the whole map: a ridge along a diagonal plus a bump, in [0, 1]."""
    v, u = np.meshgrid((np.arange(h) + 0.5) / h, (np.arange(w) + 0.5) / w, indexing="ij")
    d = 0.5 + 0.3 * np.sin(2 * math.pi * (1.3 * u + 0.7 * v)) - 0.4 * np.exp(
        -((u - 0.6) ** 2 + (v - 0.4) ** 2) / 0.02)
    return np.clip(d, 0.0, 1.0).astype(np.float32)


@pytest.fixture(scope="module")
def renderer(gl_context):
    return pom_gl.Renderer(gl_context)


@pytest.fixture(scope="module", params=SHAPES, ids=["43x37", "25x37"])
def depth(request, tmp_path_factory) -> np.ndarray:
    # through the loader, as a user's file reaches the study: an NPY keeps its shape
    path = tmp_path_factory.mktemp("maps") / "relief.npy"
    np.save(path, smooth_map(*request.param))
    d = hfm.make_heightfield(file=path, resolution=None)
    assert d.shape == request.param
    return d


def camera(elevation: float, azimuth: float = 30.0, size: int = 64) -> Camera:
    return Camera.from_orbit(elevation, azimuth, 2.0, 40.0, size, size, patch_size=S)


def gl_render(renderer, d, cam: Camera, **options):
    view, proj = cam.patch_matrices(DS, S)
    return renderer.render(renderer.heightfield(d), view, proj, np.asarray(cam.eye), cam.width,
                           cam.height, depth_scale=DS, patch_size=S, **options)


def truth_of(d, cam: Camera, refine: int = 4):
    """The truth's geometry buffers; its mesh refined 4 x (a mesh floor under 0.002 texel
    of UV at 15 degrees on these maps; unrefined it is 0.013 to 0.024, square or not)."""
    from study.core import truth

    return truth.render_truth(d, cam, None, truth.TruthOptions(
        DS, patch_size=S, radiance=False, spp=1, refine=refine)).buffers


def projected_box(cam: Camera, extent) -> tuple[float, float, float, float]:
    """(col_min, col_max, row_min, row_max) in pixels of the patch rectangle's corners."""
    view, proj = cam.patch_matrices(DS, S)
    hx, hy = 0.5 * extent[0], 0.5 * extent[1]
    corners = np.array([[x, y, 0.0, 1.0] for x in (-hx, hx) for y in (-hy, hy)])
    clip = corners @ (proj @ view).T
    ndc = clip[:, :2] / clip[:, 3:4]
    cols = (ndc[:, 0] + 1) / 2 * cam.width
    rows = (1 - ndc[:, 1]) / 2 * cam.height
    return cols.min(), cols.max(), rows.min(), rows.max()


def covered_box(coverage: np.ndarray) -> tuple[int, int, int, int]:
    rows, cols = np.nonzero(coverage)
    return cols.min(), cols.max() + 1, rows.min(), rows.max() + 1


# -- the shape ------------------------------------------------------------------------------


def test_patch_extent_keeps_square_texels_and_the_square_case_exact():
    # (H, W) = (37, 43): the long side is W, so Sx = S and Sy = S * 37/43; a texel is
    # S/43 wide and Sy/37 = S/43 high. A square map gives (S, S) and factors exactly 1.
    sx, sy = patch_extent(S, (37, 43))
    assert sx == S and math.isclose(sy, S * 37 / 43)
    assert math.isclose(sx / 43, sy / 37)
    assert patch_extent(S, (37, 25)) == (pytest.approx(S * 25 / 37), S)
    assert patch_extent(S, (64, 64)) == (S, S)
    assert patch_scale((64, 64)) == (1.0, 1.0)
    assert patch_scale((37, 43)) == (1.0, 43 / 37)
    w = np.array([0.3, -0.2, 0.9])
    assert to_method(w, (64, 64)) is not None and np.array_equal(to_method(w, (64, 64)), w)


def test_truth_mesh_spans_the_rectangle(depth):
    # The mesh's vertices sit on texel centers plus the border, so its x, y range is the
    # whole patch: [-Sx/2, Sx/2] x [-Sy/2, Sy/2]; u = x/Sx + 1/2 at every vertex, and the
    # depth -z/(ds S) is the map's (the floor of an unrefined grid is the triangles' own
    # deviation from the bilinear cells, small on a smooth map).
    from study.core import mesh as mesh_mod

    m = mesh_mod.build_mesh(depth, DS, S, refine=1)
    sx, sy = patch_extent(S, depth.shape)
    v = m.vertices.astype(np.float64)
    np.testing.assert_allclose([v[:, 0].min(), v[:, 0].max()], [-sx / 2, sx / 2], atol=1e-6)
    np.testing.assert_allclose([v[:, 1].min(), v[:, 1].max()], [-sy / 2, sy / 2], atol=1e-6)
    np.testing.assert_allclose(m.uv[:, 0], v[:, 0] / sx + 0.5, atol=1e-6)
    np.testing.assert_allclose(m.uv[:, 1], v[:, 1] / sy + 0.5, atol=1e-6)
    assert m.stats["floor_max"] < 0.01


# -- GL and the truth -----------------------------------------------------------------------


def test_gl_and_truth_cover_the_projected_rectangle(renderer, depth):
    # Straight down, a relief whose rim is no deeper than its inside... is seen within the
    # patch's outline: the covered pixels of both renderers span the projected rectangle
    # Sx x Sy to within a pixel. A map stretched to the square would miss it by
    # S (1 - 37/43) / 2, about 5 px here.
    cam = camera(90.0, 0.0)
    box = projected_box(cam, patch_extent(S, depth.shape))
    gl, _ = gl_render(renderer, depth, cam, method="quadtree", volume=True)
    gt = truth_of(depth, cam)
    for cov in (gl["coverage"], gt["coverage"]):
        assert np.allclose(covered_box(cov), box, atol=1.0), (covered_box(cov), box)
    assert int((gl["coverage"] != gt["coverage"]).sum()) <= 4


@pytest.mark.parametrize("elevation", [45.0, 15.0])
def test_quadtree_at_its_defaults_matches_the_truth(renderer, depth, elevation):
    # quadtree meets the bilinear surface exactly; so does the truth, whose points the
    # exact stage puts on it (Mitsuba, on the mesh refined 4 x, decides coverage), so
    # their UVs agree to
    # p95 0.01 texel (per axis in texels, |(du W, dv H)|) as they do on square maps, and in
    # volume mode the silhouettes agree to a handful of pixels.
    cam = camera(elevation, 30.0, 96)
    gl, _ = gl_render(renderer, depth, cam, method="quadtree", volume=True)
    gt = truth_of(depth, cam)
    row = metrics.compute(gt, gl, depth.shape, DS, S)
    print(depth.shape, elevation, {k: row[k] for k in ("uv_err_p95", "sil_false_px",
                                                       "sil_hole_px")})
    assert row["uv_err_p95"] <= 0.01, row["uv_err_p95"]
    assert row["sil_false_px"] + row["sil_hole_px"] <= 8
    assert gt["coverage"].sum() > 600


# -- the numpy twin -------------------------------------------------------------------------


@pytest.mark.parametrize("volume", [False, True], ids=["top", "volume"])
def test_numpy_twin_agrees_with_gl(renderer, depth, volume):
    # The twin's entry points and method-space directions (pom_gl.patch.to_method) with its
    # exact first hit are what quadtree computes in float32: the same coverage but for a
    # pixel or two on the rim, and UVs within 1e-3 texel.
    cam = camera(30.0, 50.0)
    view, proj = cam.patch_matrices(DS, S)
    eye = np.asarray(cam.eye)
    if volume:
        uv0, vts, d0, inside = ref.volume_entry_points(view, proj, eye, 64, 64, DS,
                                                       float(depth.max()), S, depth.shape)
    else:
        uv0, vts, inside = ref.entry_points(view, proj, eye, 64, 64, S, depth.shape)
    exact = ref.exact_hit(depth, uv0, vts, DS)
    want = exact["covered"] & inside
    if volume:
        want &= exact["depth"] > d0
    gl, _ = gl_render(renderer, depth, cam, method="quadtree", volume=volume)
    assert int((gl["coverage"] != want).sum()) <= 3
    both = gl["coverage"] & want
    err = metrics.uv_error_texels(gl["uv"][both], exact["uv"][both], depth.shape)
    assert np.percentile(err, 99) < 1e-3, np.percentile(err, 99)


def test_numpy_twin_shadows_agree_with_gl(renderer, depth):
    # The light in the method's tangent space (to_method) makes the exact hard-shadow test
    # of the twin agree with quadtree's exact shadow at every point (measured: all of them;
    # given the world light instead, the twin disagrees at 1% and 9% of the points).
    cam = camera(40.0, 120.0)
    light = direction_from_angles(8.0, 200.0)
    view, proj = cam.patch_matrices(DS, S)
    uv0, vts, inside = ref.entry_points(view, proj, np.asarray(cam.eye), 64, 64, S, depth.shape)
    gl, _ = gl_render(renderer, depth, cam, method="quadtree", light_dir=light, irradiance=3.0,
                      shadows="hard")
    cov = gl["coverage"]
    lit_side = np.einsum("ijk,k->ij", gl["normal"], light) > 0
    pts = cov & lit_side
    blocked = ref.exact_shadow(depth, gl["uv"][pts].astype(np.float64),
                               to_method(light, depth.shape), DS)
    agree = (gl["visibility"][pts] > 0.5) == ~blocked
    assert pts.sum() > 500 and blocked.sum() > 20
    assert agree.mean() > 0.997, agree.mean()


def test_gl_normal_is_the_world_normal_of_the_rectangle(renderer, depth):
    # The frame's normal at a hit is the world normal of z = -ds S D(x/Sx + 1/2, y/Sy + 1/2),
    # which metrics.surface_normal computes in float64 (per unit of the long side's UV).
    cam = camera(60.0, 10.0)
    gl, _ = gl_render(renderer, depth, cam, method="quadtree")
    cov = gl["coverage"]
    exact = metrics.surface_normal(depth, gl["uv"][cov], DS)
    cos = np.sum(exact * gl["normal"][cov], axis=-1)
    assert np.percentile(np.degrees(np.arccos(np.clip(cos, -1, 1))), 99) < 0.05


# -- the accelerators -----------------------------------------------------------------------


@pytest.mark.parametrize("shape", [(37, 25), (23, 41)])
def test_accelerators_build_on_non_square_non_power_of_two_maps(shape):
    # The min pyramid pads level 0 to a power of two P >= max(H, W) + 1 with 1 and bounds
    # each cell by its corners' minimum; the GL cone map is the numpy reference's, texel for
    # texel, with |o|_uv measured per axis (o_x / W, o_y / H).
    d = hfm.resample(np.random.default_rng(7).random((9, 6)), 64)[: shape[0], : shape[1]]
    d = np.ascontiguousarray(d)
    assert d.shape == shape
    levels = accel.min_pyramid(d)
    assert levels[0].shape[0] == 1 << math.ceil(math.log2(max(shape) + 1))
    pad = np.pad(d, 1, mode="edge")
    cells = np.minimum(np.minimum(pad[:-1, :-1], pad[:-1, 1:]), np.minimum(pad[1:, :-1],
                                                                           pad[1:, 1:]))
    assert np.array_equal(levels[0][: shape[0] + 1, : shape[1] + 1], cells)
    assert levels[-1][0, 0] == d.min()
    gl = accel.relaxed_cone_map(d)
    np.testing.assert_array_equal(gl, accel.relaxed_cone_map_reference(d))


def test_quadtree_and_relaxed_cone_stay_exact(renderer, depth):
    # quadtree is the exact first hit; relaxed_cone converges to it (64 steps: 0.05 texel at
    # 97% of the pixels, as on square maps, tests/test_fast_methods.py).
    cam = camera(35.0, 70.0, 96)
    view, proj = cam.patch_matrices(DS, S)
    uv0, vts, inside = ref.entry_points(view, proj, np.asarray(cam.eye), 96, 96, S, depth.shape)
    exact = ref.exact_hit(depth, uv0, vts, DS)
    want = exact["covered"] & inside
    for method, params, good in (("quadtree", {}, 1e-3), ("relaxed_cone", {"steps": 64}, 0.05)):
        gl, stats = gl_render(renderer, depth, cam, method=method, params=params)
        assert int((gl["coverage"] != want).sum()) <= 6, method
        both = gl["coverage"] & want
        err = metrics.uv_error_texels(gl["uv"][both], exact["uv"][both], depth.shape)
        assert (err < good).mean() > 0.97, (method, np.sort(err)[-5:])
        assert stats["loop_budget_px"] == 0


# -- metrics and resampling -----------------------------------------------------------------


def test_uv_errors_are_texels_per_axis():
    # One texel along u is 1/W of UV, along v 1/H: both are 1 texel, on any aspect.
    shape = (37, 25)
    uv = np.zeros((2, 2))
    off = np.array([[1 / 25, 0.0], [0.0, 1 / 37]])
    np.testing.assert_allclose(metrics.uv_error_texels(off, uv, shape), [1.0, 1.0])
    np.testing.assert_allclose(metrics.uv_error_texels(np.array([3 / 25, 4 / 37]),
                                                       np.zeros(2), shape), 5.0)


def test_surface_normal_is_the_world_slope_on_a_rectangle():
    # D = u on a 37 x 25 map (W = 25, the short side): the world surface is z = -ds S
    # (x/Sx + 1/2), a slope of ds S/Sx = ds * 37/25 along x (interior cells: the clamped
    # border half-texel is flat), so the normal is normalize(ds 37/25, 0, 1).
    h, w = 37, 25
    d = np.tile(((np.arange(w) + 0.5) / w).astype(np.float32), (h, 1))
    n = metrics.surface_normal(d, np.array([[0.5, 0.5]]), DS)[0]
    want = np.array([DS * h / w, 0.0, 1.0])
    np.testing.assert_allclose(n, want / np.linalg.norm(want), atol=1e-6)  # float32 D


def test_resample_keeps_the_aspect(tmp_path):
    # A 344 x 403 map (W x H) at resolution 128: the long side (H) becomes 128 and the short
    # one round(344 * 128 / 403) = 109; a square map stays R x R; a generator stays square.
    d = hfm.resample(np.random.default_rng(1).random((403, 344)).astype(np.float32), 128)
    assert d.shape == (128, 109) and d.dtype == np.float32
    assert hfm.resample(np.zeros((186, 125), np.float32), 64).shape == (64, 43)
    assert hfm.resample(np.zeros((10, 1000), np.float32), 20).shape == (1, 20)  # at least 1
    assert hfm.resample(np.zeros((50, 50), np.float32), 20).shape == (20, 20)
    path = tmp_path / "m.npy"
    np.save(path, smooth_map(186, 125))
    assert hfm.make_heightfield(file=path, resolution=93).shape == (93, 62)
    assert hfm.make_heightfield(file=path, resolution=None).shape == (186, 125)
    assert hfm.make_heightfield(generator="fbm", resolution=40).shape == (40, 40)


# -- a scene file through the study -----------------------------------------------------------


def test_a_scene_with_a_non_square_file_renders_with_its_aspect(tmp_path):
    # What `render`, `truth` and the sweep compose (study.core.drive): a 25 x 37 NPY at
    # resolution 37 (its long side: the native size) gives a 37 x 25 depth map, quadtree's
    # render and the truth agree (silhouettes and UVs, texels per axis), and both cover the
    # projected rectangle, S * 25/37 wide, seen straight down.
    from study.core import drive
    from study.core.cache import Cache
    from study.core.scene import load_scene

    np.save(tmp_path / "tall.npy", smooth_map(37, 25))
    (tmp_path / "tall.toml").write_text(
        f'depth_scale = {DS}\npatch_size = {S}\n[heightfield]\nfile = "tall.npy"\n'
        'resolution = 37\n[exercises]\nshadows = false\n[[views]]\nname = "top"\nelevation = 90\nazimuth = 0\n'
        'width = 64\nheight = 64\n[[views]]\nname = "low"\nelevation = 20\nazimuth = 30\n'
        'width = 64\nheight = 64\n')
    scene = load_scene(str(tmp_path / "tall.toml"))
    cache = Cache(tmp_path / "cache")
    assert drive.depth_map(scene, cache).shape == (37, 25)
    for setting in drive.settings_of(scene, truth_spp=1, shadow_rays=1, mesh_refine=4):
        bufs, _ = drive.render_pom(setting, "quadtree", {}, cache, volume=True)
        t = drive.truth_of(setting, cache)
        row = drive.score(setting, t, bufs, cache)
        assert row["sil_false_px"] + row["sil_hole_px"] <= 2, setting.label()
        assert row["uv_err_p95"] <= 0.01, (setting.label(), row["uv_err_p95"])
        if setting.view.name == "top":
            box = projected_box(setting.camera, patch_extent(S, (37, 25)))
            for cov in (bufs["coverage"], t.buffers["coverage"]):
                assert np.allclose(covered_box(cov), box, atol=1.0), (covered_box(cov), box)



def test_the_exact_truth_is_exact_on_a_non_square_map(depth):
    # the truth's visible points are walked exactly on the W x H patch (Sx != Sy) and its
    # hard shadows are the exact shadow ray in the UV tangent space: against the exact
    # reference of the same view, coverage and UV agree and no lit state differs (a
    # square-patch extent or a world light direction in the shadow ray fails all three)
    from study.core import drive, truth
    from study.core.scene import Light

    cam = camera(30.0, 35.0, 72)
    light = Light(name="sun", elevation=35.0, azimuth=200.0)
    bufs = truth.render_truth(depth, cam, light, truth.TruthOptions(
        DS, patch_size=S, radiance=False, spp=1, refine=1)).buffers
    res = drive.truth_residual(depth, DS, cam, light.direction(), bufs, S)
    assert res["truth_exact_coverage_mismatch"] <= 1
    assert res["truth_exact_uv_max"] < 1e-3
    assert res["truth_exact_shadow_disagree"] == 0.0
