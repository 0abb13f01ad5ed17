"""Exact hard shadows: the numpy shadow ray (reference.exact_shadow) on analytic cases, and
the pyramid walk toward the light (shadow_exact.glsl, quadtree's hard shadow) against it.

Each expected value says in a comment why it is right. The GL error state is checked
clean before and after every GL test (gl_ctx).
"""

from __future__ import annotations

import numpy as np
import pytest
from patch_views import patch_view

import pom_gl
from pom_gl import reference as ref
from study.core.camera import direction_from_angles
from study.core.heightfield import make_heightfield

DS = 0.08


def light(elevation: float, azimuth: float) -> np.ndarray:
    return np.asarray(direction_from_angles(elevation, azimuth), np.float64)


def row(xs: np.ndarray, v: float = 0.5) -> np.ndarray:
    return np.stack([xs, np.full_like(xs, v)], axis=-1)


# -- the numpy exact shadow ray -------------------------------------------------------------


@pytest.mark.parametrize("elevation", [60, 30, 10])
def test_step_edge_shadow_band_follows_trigonometry(elevation):
    # Texels 0..31 at depth 0 (the top), 32..63 at depth 1, the light from -x. The bilinear
    # wall runs from the last top texel center x_a = 31.5 / 64 down to the next one. The top
    # edge at x_a (depth 0) shadows every point whose light ray passes under it: a point at
    # depth d and u reaches depth 0 at u - ds * d / tan(el), so the floor (d = 1) is dark
    # from the wall to x_a + ds / tan(el), and the wall itself (steeper than the light at
    # these elevations: 1 depth unit over one texel is ds * 64 = 5.1 = 79 deg) faces away:
    # dark. So the shadowed points are exactly (x_a, x_a + ds / tan(el)), and the flat top
    # right next to the edge is lit.
    d = np.zeros((8, 64), np.float32)
    d[:, 32:] = 1.0
    xs = (np.arange(4000) + 0.5) / 4000
    dark = ref.exact_shadow(d, row(xs), light(elevation, 180), DS)
    x_a = 31.5 / 64
    x_b = x_a + DS / np.tan(np.radians(elevation))
    assert x_b < 1.0
    inside = (xs > x_a + 1e-6) & (xs < x_b - 1e-6)
    outside = (xs < x_a - 1e-6) | (xs > x_b + 1e-6)
    assert dark[inside].all() and not dark[outside].any()
    # the light from +x: the wall (normal (5.1, 0, 1)) faces it and the floor's light rays
    # run away from the wall: everything is lit
    assert not ref.exact_shadow(d, row(xs), light(elevation, 0), DS).any()


def test_flat_map_is_always_lit():
    # A plane D = c: the light ray from a point on it rises away from it at any elevation.
    rng = np.random.default_rng(1)
    uv = rng.random((2000, 2))
    for el in (80, 30, 3):
        for c in (0.0, 0.4, 1.0):
            plane = np.full((16, 16), c, np.float32)
            assert not ref.exact_shadow(plane, uv, light(el, 123), DS).any()


@pytest.mark.parametrize("elevation,lit", [(60, True), (40, False)])
def test_constant_slope_is_lit_by_the_sign_of_n_dot_l(elevation, lit):
    # D rises by 1 over 4 texels (a 64-wide map): the surface z = -ds * D falls toward +x
    # with slope ds * 64 / 4 = 1.28, i.e. 52 deg, normal (1.28, 0, 1) / |.|. Light from -x
    # at elevation el: n.l = -1.28 cos(el) + sin(el) > 0 iff tan(el) > 1.28 (el > 52 deg).
    # On the ramp's interior (bilinear = linear there) every point is then lit, or dark.
    d = np.clip((np.arange(64) - 20.0) / 4.0, 0.0, 1.0).astype(np.float32)
    d = np.tile(d, (8, 1))
    xs = np.linspace(21.0 / 64, 24.0 / 64, 200)  # texel centers 20.5 .. 24.5: the ramp
    dark = ref.exact_shadow(d, row(xs), light(elevation, 180), DS)
    assert np.all(dark != lit)


def test_a_thin_blocker_is_found():
    # A one-texel spike (depth 0) in a plane at depth 1, a point on the plane whose light
    # ray passes exactly over the spike's peak at depth 1e-3 below it: a sampled march of
    # 16 steps misses it, the exact ray does not. Points just beside the spike's footprint
    # are lit.
    d = np.ones((64, 64), np.float32)
    d[32, 32] = 0.0
    el = 20.0
    run = DS / np.tan(np.radians(el))  # UV travelled per unit depth climbed
    peak = np.array([32.5 / 64, 32.5 / 64])
    # from depth 1 it reaches the spike's column at depth 1e-3 (just below the peak)
    start = peak - np.array([run * (1 - 1e-3), 0.0])
    assert ref.exact_shadow(d, start[None], light(el, 0), DS)[0]
    beside = start + np.array([0.0, 1.01 / 64])  # the ray passes a texel to the side
    assert not ref.exact_shadow(d, beside[None], light(el, 0), DS)[0]


def test_point_depth_above_the_surface_and_below():
    # A point given in the air above a plateau that a tall wall does not reach: lit; the
    # same uv given below the surface is lifted onto it (same answer as None).
    d = np.zeros((8, 64), np.float32)
    d[:, 32:] = 1.0
    uv = row(np.array([0.55]))
    on = ref.exact_shadow(d, uv, light(30, 180), DS)
    assert on[0]  # in the band (0.492, 0.631)
    assert not ref.exact_shadow(d, uv, light(30, 180), DS, point_depth=np.array([0.0]))[0]
    np.testing.assert_array_equal(
        ref.exact_shadow(d, uv, light(30, 180), DS, point_depth=np.array([1.5])), on)


# -- the pyramid walk toward the light (GL) against the numpy ray ---------------------------


@pytest.fixture(scope="module")
def renderer(gl_context):
    return pom_gl.Renderer(gl_context)


def smooth_map(size: int = 64, seed: int = 4) -> np.ndarray:
    rng = np.random.default_rng(seed)
    noise = rng.random((size + 4, size + 4))
    k = sum(noise[i:i + size, j:j + size] for i in range(5) for j in range(5))
    return ((k - k.min()) / (k.max() - k.min())).astype(np.float32)


MAPS = {
    "step_edge": lambda: make_heightfield(generator="step_edge", resolution=64),
    "bricks": lambda: make_heightfield(generator="bricks", resolution=64, seed=1),
    "smooth": smooth_map,
}


@pytest.mark.usefixtures("gl_ctx")
@pytest.mark.parametrize("name", list(MAPS))
@pytest.mark.parametrize("elevation", [60, 30, 10])
def test_quadtree_shadow_is_the_exact_shadow_ray(renderer, name, elevation):
    # quadtree's hard shadow (shadow_exact.glsl) from the visible points it found (its own
    # uv and ray depth buffers) against reference.exact_shadow from the same points, with
    # the same blocking tolerance (shadow_tolerance, 1e-4 depth units): the same answer at
    # every pixel the frame marched (it faces the light by the frame's normal), to 3 px: a
    # light ray that grazes the surface to within float32 rounding (the GL walk's cell
    # coordinates are float32, about 1e-5 cell at 64 cells) may go either way. (Seen here:
    # 0 px on all nine cases.)
    d = MAPS[name]()
    args = patch_view(45, 30, 96, 2.0, 40.0, depth_scale=DS)
    ldir = light(elevation, 200)
    buf, stats = renderer.render(renderer.heightfield(d), **args, depth_scale=DS,
                                 method="quadtree", light_dir=ldir, irradiance=1.0,
                                 shadows="hard")
    marched = buf["coverage"] & (buf["normal"] @ ldir > 0)
    assert marched.sum() > 1000 and stats["loop_budget_px"] == 0
    dark = ref.exact_shadow(d, buf["uv"][marched], ldir, DS,
                            point_depth=stats["ray_depth"][marched], tolerance=1e-4)
    gl_dark = buf["visibility"][marched] < 0.5
    assert set(np.unique(buf["visibility"][marched])) <= {0.0, 1.0}
    # a shadow to get right: at least 20 dark pixels (bricks at 60 deg has about 25 now that
    # the exact normal no longer darkens the brick tops beside the grooves)
    assert dark.sum() >= 20 or name == "smooth"
    assert (dark != gl_dark).sum() <= 3, (
        (dark & ~gl_dark).sum(), (~dark & gl_dark).sum())


@pytest.mark.usefixtures("gl_ctx")
def test_exact_shadow_costs_far_less_than_a_long_march(renderer):
    # The walk skips the pyramid's nodes the ray passes over: on bricks at 10 deg (the
    # longest light rays) it fetches under a quarter of what pom's 256-step shadow march
    # (shadow.glsl, with its early exits) does from pom's 256-step visible points.
    d = make_heightfield(generator="bricks", resolution=128, seed=1)
    hf = renderer.heightfield(d)
    args = patch_view(45, 30, 96, 2.0, 40.0, depth_scale=DS)
    kw = dict(light_dir=light(10, 200), irradiance=1.0, shadows="hard")
    exact, _ = renderer.render(hf, **args, depth_scale=DS, method="quadtree", **kw)
    march, _ = renderer.render(hf, **args, depth_scale=DS, method="pom",
                               params={"steps": 256, "shadow_steps": 256}, **kw)
    cov = exact["coverage"] & march["coverage"]
    assert exact["fetches_light"][cov].mean() < 0.25 * march["fetches_light"][cov].mean()


# -- the measured shadow floor (study.core.drive) ------------------------------------------------


@pytest.mark.usefixtures("gl_ctx")
def test_shadow_floor_of_the_step_edge_truth(tmp_path):
    # The truth (Mitsuba, hard light, mesh refine 2) against the exact shadow ray from its
    # own visible points: they are the same surface up to the mesh's residual, so they
    # disagree only at the shadow's boundary (under 1% of the covered pixels; measured
    # 0.0% here). A truth whose every pixel were lit would disagree wherever the exact ray
    # is blocked: the band and the wall, over 5% of the view (measured 24%). A soft light
    # has no floor.
    from dataclasses import replace

    from study.core import drive
    from study.core.cache import Cache
    from study.core.scene import Light, load_scene

    scene = load_scene("step_edge")
    scene = replace(scene, views=tuple(replace(v, width=64, height=64) for v in scene.views))
    cache = Cache(tmp_path / "cache")
    # the light from -x, over the top toward the floor (the map falls toward +x)
    setting = drive.Setting(scene, scene.views[0], Light("sun", 30.0, 180.0), truth_spp=4,
                            shadow_rays=4, mesh_refine=2)
    floor = drive.reference_floor(setting, cache)
    assert floor["shadow_floor_disagree"] is not None
    assert floor["shadow_floor_disagree"] < 0.01, floor
    # against the exact walk and the exact shadow ray from its exact points: the truth made
    # exact is the exact hit (float32 uv) and its hard shadow is that ray's; the truth
    # before (Mitsuba's mesh hits) is measured beside it
    assert floor["truth_hit_uv_max"] < 1e-3 and floor["truth_hit_coverage_mismatch"] <= 1
    assert floor["truth_hit_shadow_disagree"] <= 0.002, floor
    assert floor["mesh_hit_uv_max"] is not None and floor["mesh_hit_shadow_disagree"] is not None
    truth = drive.truth_of(setting, cache).buffers
    depth = drive.depth_map(scene, cache)
    all_lit = dict(truth, visibility=np.ones_like(truth["visibility"]))
    lit_floor = drive.shadow_floor_disagree(depth, scene.depth_scale,
                                            setting.light.direction(), all_lit)
    assert lit_floor > 0.05, lit_floor
    soft = replace(setting, light=Light("wide", 30.0, 0.0, angular_radius=3.0))
    assert drive.reference_floor(soft, cache)["shadow_floor_disagree"] is None


EXACT_POM = """\
// POM's view march with the exact hard shadow: shadow_exact.glsl is a building block
#include "march.glsl"
#include "shadow_exact.glsl"
vec3 parallax(vec2 uv, vec3 viewTS, float depthScale) {
    vec2 delta = rayDelta(viewTS, depthScale);
    RayBracket r = linearSearch(uv, delta, 64);
    return rayPoint(uv, delta, segmentIntersection(r));
}
float shadow(vec2 uv, float depth, vec3 lightTS, float depthScale) {
    return shadowExact(uv, depth, lightTS, depthScale);
}
"""


@pytest.mark.usefixtures("gl_ctx")
def test_any_method_can_include_the_exact_shadow(renderer, tmp_path):
    # A user's file (POM's march, 64 steps, whose visible point lies a little off the
    # surface) with shadowExact: the renderer binds the pyramid for it, and its shadows
    # are the exact ray's from its own visible points (lifted onto the surface where they
    # lie below it), to the same 3 px as quadtree's.
    path = tmp_path / "exact_pom.glsl"
    path.write_text(EXACT_POM)
    assert renderer.aux_kinds(path) == ["min_pyramid"]
    d = MAPS["bricks"]()
    args = patch_view(45, 30, 96, 2.0, 40.0, depth_scale=DS)
    ldir = light(30, 200)
    buf, stats = renderer.render(renderer.heightfield(d), **args, depth_scale=DS,
                                 method_file=path, light_dir=ldir, irradiance=1.0,
                                 shadows="hard")
    marched = buf["coverage"] & (buf["normal"] @ ldir > 0)
    dark = ref.exact_shadow(d, buf["uv"][marched], ldir, DS,
                            point_depth=stats["ray_depth"][marched], tolerance=1e-4)
    assert 0.02 < dark.mean() and (dark != (buf["visibility"][marched] < 0.5)).sum() <= 3


# -- the stratified soft shadow (shadowExactSoft, quadtree's soft shadow) --------------------


def stratified_reference(d: np.ndarray, uv: np.ndarray, point_depth: np.ndarray,
                         ldir: np.ndarray, radius_deg: float, k: int) -> np.ndarray:
    """Visibility (N,) of the points: the fraction of the truth's K cone directions
    (study.core.truth.cone_directions) whose exact ray escapes; at or below the horizon:
    blocked."""
    from study.core.truth import cone_directions

    lit = np.zeros(len(uv))
    for w in cone_directions(ldir, radius_deg, k):
        if w[2] > 0:
            lit += ~ref.exact_shadow(d, uv, w, DS, point_depth=point_depth, tolerance=1e-4)
    return lit / k


@pytest.mark.usefixtures("gl_ctx")
@pytest.mark.parametrize("elevation,k", [(30, 16), (3, 8)])
def test_stratified_soft_shadow_is_the_exact_rays_over_the_cone(renderer, elevation, k):
    # A step edge under a disc light of radius 8 deg from -x: quadtree's soft shadow (K
    # exact rays across the disc) against the numpy exact ray over the same K directions
    # from the same visible points. Every pixel within 1/K (one ray grazing the surface to
    # float32 rounding may go either way), and all but 3 px equal to 1e-6. At elevation 3
    # some of the rays lie below the horizon: blocked, so even the open top is not lit.
    # (Tatarchuk's estimate, the old soft shadow, is off by far more: checked below.)
    d = make_heightfield(generator="step_edge", resolution=64)
    args = patch_view(45, 30, 96, 2.0, 40.0, depth_scale=DS)
    ldir = light(elevation, 180)
    kw = dict(light_dir=ldir, light_angular_radius=8.0, irradiance=1.0, shadows="soft")
    hf = renderer.heightfield(d)
    buf, stats = renderer.render(hf, **args, depth_scale=DS, method="quadtree",
                                 params={"soft_rays": k}, **kw)
    marched = buf["coverage"] & (buf["normal"] @ ldir > 0)
    assert marched.sum() > 1000 and stats["loop_budget_px"] == 0
    want = stratified_reference(d, buf["uv"][marched], stats["ray_depth"][marched], ldir,
                                8.0, k)
    got = buf["visibility"][marched]
    # a penumbra to get right: some pixels strictly between lit and dark
    assert ((want > 0) & (want < 1)).sum() > 50
    err = np.abs(got - want)
    assert err.max() <= 1.0 / k + 1e-6 and (err > 1e-6).sum() <= 3, (err.max(),
                                                                      (err > 1e-6).sum())
    if elevation == 3:
        assert want.max() < 1.0  # the rays below the horizon count as blocked
    old, _ = renderer.render(hf, **args, depth_scale=DS, method="quadtree",
                             params={"soft_mode": 0, "shadow_steps": 256}, **kw)
    assert (np.abs(old["visibility"][marched] - want) > 1.0 / k).sum() > 20


@pytest.mark.usefixtures("gl_ctx")
def test_stratified_soft_shadow_of_a_flat_map_is_lit(renderer):
    # A plane under a disc light wholly above the horizon (elevation 30, radius 8): every
    # exact ray rises away from it, so every covered pixel is fully lit.
    d = np.full((32, 32), 0.6, np.float32)
    args = patch_view(45, 30, 64, 2.0, 40.0, depth_scale=DS)
    buf, _ = renderer.render(renderer.heightfield(d), **args, depth_scale=DS,
                             method="quadtree", light_dir=light(30, 200),
                             light_angular_radius=8.0, irradiance=1.0, shadows="soft",
                             params={"soft_rays": 32})
    assert buf["coverage"].sum() > 1000
    np.testing.assert_array_equal(buf["visibility"][buf["coverage"]], 1.0)
