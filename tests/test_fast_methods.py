"""The accelerated methods (quadtree, relaxed_cone), their auxiliary maps and the early exits.

Each expected value says in a comment why it is right. Images are small (64 to 96 px);
the GL error state is checked clean before and after every test (gl_ctx).
"""

from __future__ import annotations

import numpy as np
import pytest
from patch_views import entry, patch_view

import pom_gl
from pom_gl import accel
from pom_gl import reference as ref
from study.core.buffers import validate
from study.core.camera import direction_from_angles
from study.core.heightfield import make_heightfield

pytestmark = pytest.mark.usefixtures("gl_ctx")

FAST = ["quadtree", "relaxed_cone"]
DS = 0.08


@pytest.fixture(scope="module")
def renderer(gl_context):
    return pom_gl.Renderer(gl_context)


def view_args(elevation: float, azimuth: float = 30.0, size: int = 64, distance: float = 2.0,
              fov: float = 40.0) -> dict:
    return patch_view(elevation, azimuth, size, distance, fov, depth_scale=DS)


def uv_err_texels(uv_a, uv_b, shape) -> np.ndarray:
    return np.hypot(*((uv_a - uv_b) * np.array(shape[::-1], np.float64)).T)


@pytest.fixture(scope="module")
def maps() -> dict[str, np.ndarray]:
    return {"bricks": make_heightfield(generator="bricks", resolution=64, seed=1),
            "spikes": make_heightfield(generator="spikes", resolution=64, seed=3)}


# -- the auxiliary maps (numpy) -----------------------------------------------------------


def test_min_pyramid_bounds_the_bilinear_surface():
    # Level 0 holds, per cell between texel centers, the minimum of its 4 clamped corners;
    # a bilinear patch lies between its corner values, so that is the exact shallowest
    # depth over the cell: every dense sample of D(u, v) in the cell is >= it, and a corner
    # attains it. Each level above is the minimum of its 2 x 2 children, and the top level
    # is the map's minimum.
    d = np.random.default_rng(5).random((7, 10)).astype(np.float32)
    levels = accel.min_pyramid(d)
    assert [lv.shape[0] for lv in levels] == [16, 8, 4, 2, 1]  # 16 >= max(7, 10) + 1
    h, w = d.shape
    s, t = np.meshgrid(np.linspace(0.5, w + 0.5, 401), np.linspace(0.5, h + 0.5, 281))
    uv = np.stack([(s - 0.5) / w, (t - 0.5) / h], axis=-1)
    samples = ref.sample_depth(d, uv)
    ci = np.minimum(t.astype(int), h)
    cj = np.minimum(s.astype(int), w)
    assert np.all(samples >= levels[0][ci, cj] - 1e-6)
    pad = np.pad(d, 1, mode="edge")
    for i in range(h + 1):
        for j in range(w + 1):
            assert levels[0][i, j] == pad[i:i + 2, j:j + 2].min()
    assert np.all(levels[0][h + 1:, :] == 1) and np.all(levels[0][:, w + 1:] == 1)
    for lo, hi in zip(levels, levels[1:], strict=False):
        assert np.array_equal(hi, lo.reshape(hi.shape[0], 2, hi.shape[1], 2).min(axis=(1, 3)))
    assert levels[-1][0, 0] == d.min()


def test_relaxed_cone_map_of_a_single_ridge():
    # A 1-D profile along x: depth 1 everywhere except a one-texel ridge at depth 0 in
    # column 20 of a 64-wide map. Seen from the top of any texel's column, the ray that
    # grazes the ridge's top leaves the solid at the ridge (the surface falls away behind
    # it), so the ridge top limits every deep texel's relaxed cone: ratio = horizontal UV
    # distance / depth difference = |j - 20| / 64 / (1 - 0). Nothing limits the ridge's own
    # texel (nothing is shallower): it keeps the cap.
    d = np.ones((4, 64), np.float32)
    d[:, 20] = 0.0
    cone = accel.relaxed_cone_map(d, max_ratio=1.0)
    want = np.abs(np.arange(64) - 20) / 64.0
    np.testing.assert_allclose(cone[1, :20], want[:20], rtol=1e-6)
    np.testing.assert_allclose(cone[1, 21:], want[21:], rtol=1e-6)
    assert cone[1, 20] == 1.0
    flat = accel.relaxed_cone_map(np.full((8, 8), 0.4, np.float32))
    assert np.all(flat == 1.0)  # a plane: no exit point anywhere


# -- frame fetch functions -----------------------------------------------------------------


def test_cell_corners_are_the_clamped_texels(renderer, tmp_path):
    # fetchCellCorners(cell) returns (c00, c10, c01, c11) of the bilinear patch of cell
    # [ci, cj]: texels [ci - 1 + y, cj - 1 + x], clamped. A probe method returns them (one
    # per channel choice) for the cell under each entry point; numpy indexes the same texels.
    d = np.random.default_rng(2).random((5, 7)).astype(np.float32)
    hf = renderer.heightfield(d)
    args = view_args(80, size=48)
    uv0, _, inside = entry(args, d.shape)  # the 7 x 5 map's patch is 1 x 5/7
    s = uv0 * np.array([7, 5]) + 0.5
    cj, ci = np.floor(s[..., 0]).astype(int), np.floor(s[..., 1]).astype(int)
    safe = inside & (np.abs(s - np.round(s)) > 1e-3).all(axis=-1)  # clear of cell edges
    pad = np.pad(d, 1, mode="edge")
    for k, (y, x) in enumerate([(0, 0), (0, 1), (1, 0), (1, 1)]):
        path = tmp_path / f"corner{k}.glsl"
        path.write_text(
            "vec3 parallax(vec2 uv, vec3 v, float s) {\n"
            f"    vec4 c = fetchCellCorners(ivec2(floor(cellCoord(uv))));\n"
            f"    return vec3(uv, c[{k}]);\n}}\n"
            "float shadow(vec2 uv, float d, vec3 l, float s) { return 1.0; }\n")
        buf, stats = renderer.render(hf, **args, depth_scale=DS, method_file=path)
        want = pad[ci + y, cj + x]
        np.testing.assert_array_equal(stats["ray_depth"][safe], want[safe])
        assert np.all(buf["fetches_view"][buf["coverage"]] == 1)  # one gather, one fetch


# -- the methods against the exact hit ---------------------------------------------------


@pytest.mark.parametrize("method", FAST)
def test_constant_depth_hit_is_exact(renderer, method):
    # D = c everywhere: the surface is the plane at depth c, hit at uv0 - delta * c exactly.
    # Both methods answer a constant map analytically (0 fetches). With one texel at depth
    # 1 in a corner the map is no longer constant and both run their search; away from
    # that texel's footprint the hit is still uv0 - delta * c: the quadtree solves the
    # (here linear) cell equation exactly, relaxed cones step onto the plane (cone ratio
    # capped, so the step reaches D - d in one go straight down, and the secant of the
    # final bracket is exact on a straight profile).
    c = 0.4
    args = view_args(45, size=64)
    uv0, vts, inside = entry(args)
    delta = vts[..., :2] / vts[..., 2:3] * DS
    expect = uv0 - delta * c
    ok = inside & np.all((expect > 0.02) & (expect < 0.98), axis=-1)
    plane = np.full((32, 32), c, np.float32)
    buf, _ = renderer.render(renderer.heightfield(plane), **args, depth_scale=DS, method=method)
    assert buf["coverage"][ok].all()
    np.testing.assert_allclose(buf["uv"][ok], expect[ok], atol=3e-6)
    assert not buf["fetches_view"].any()
    corner = plane.copy()
    corner[0, 0] = 1.0
    buf, stats = renderer.render(renderer.heightfield(corner), **args, depth_scale=DS,
                                 method=method, params={"steps": 64})
    away = ok & ((expect[..., 0] > 0.1) | (expect[..., 1] > 0.1))
    assert buf["coverage"][away].all() and buf["fetches_view"][away].min() > 0
    np.testing.assert_allclose(buf["uv"][away], expect[away], atol=2e-5)
    assert stats["loop_budget_px"] == 0


@pytest.mark.parametrize("name", ["bricks", "spikes"])
@pytest.mark.parametrize("elevation", [50, 20])
def test_quadtree_finds_the_exact_first_hit(renderer, maps, name, elevation):
    # The quadtree never skips a node the ray could meet the surface in (the pyramid bounds
    # the bilinear surface, see above) and solves each cell exactly, so it finds the first
    # intersection that reference.exact_hit solves exactly per cell in float64: UV within
    # 0.01 texel at 99.5% of the pixels (the rest: rays grazing a corner, where the
    # shader's float32 rounding decides), coverage to a few pixels.
    d = maps[name]
    args = view_args(elevation, size=96)
    uv0, vts, inside = entry(args)
    exact = ref.exact_hit(d, uv0, vts, DS)
    buf, stats = renderer.render(renderer.heightfield(d), **args, depth_scale=DS,
                                 method="quadtree")
    validate(buf)
    want = exact["covered"] & inside
    assert (buf["coverage"] != want).sum() <= 3
    both = buf["coverage"] & want
    err = uv_err_texels(buf["uv"][both], exact["uv"][both], d.shape)
    assert (err < 0.01).mean() > 0.995, np.sort(err)[-10:]
    assert stats["loop_budget_px"] == 0


@pytest.mark.parametrize("name", ["bricks", "spikes"])
def test_relaxed_cones_converge_to_the_exact_hit(renderer, maps, name):
    # Relaxed cones are built on texel samples and steps shrink geometrically far from a
    # wall, so the method converges rather than being exact: with 64 cone steps its UVs
    # match the exact first hit to 0.05 texel at 97% of the pixels, and the mean error
    # is under 0.1 texel and smaller than with 8 steps.
    d = maps[name]
    args = view_args(35, size=96)
    uv0, vts, inside = entry(args)
    exact = ref.exact_hit(d, uv0, vts, DS)
    hf = renderer.heightfield(d)
    errs = {}
    for n in (8, 64):
        buf, stats = renderer.render(hf, **args, depth_scale=DS, method="relaxed_cone",
                                     params={"steps": n})
        want = exact["covered"] & inside
        assert (buf["coverage"] != want).sum() <= (6 if n == 64 else 20)
        both = buf["coverage"] & want
        errs[n] = uv_err_texels(buf["uv"][both], exact["uv"][both], d.shape)
        assert stats["loop_budget_px"] == 0
    assert (errs[64] < 0.05).mean() > 0.97 and errs[64].mean() < 0.1
    assert errs[64].mean() < errs[8].mean()


def test_fetch_counts_are_bounded(renderer, maps):
    # relaxed_cone: at most steps cone fetches plus refine_steps halvings. quadtree with a
    # node budget fetches at most `steps` (one fetch per node visited), and with steps = 0
    # (until the hit) its mean cost at 20 deg over spikes stays far under a linear
    # search's: the pyramid skips the empty space between spikes.
    d = maps["spikes"]
    hf = renderer.heightfield(d)
    args = view_args(20, size=64)
    buf, _ = renderer.render(hf, **args, depth_scale=DS, method="relaxed_cone",
                             params={"steps": 12, "refine_steps": 5})
    cov = buf["coverage"]
    assert buf["fetches_view"][cov].max() <= 12 + 5
    for budget in (4, 16):
        buf, stats = renderer.render(hf, **args, depth_scale=DS, method="quadtree",
                                     params={"steps": budget})
        cov = buf["coverage"]
        assert buf["fetches_view"][cov].max() <= budget and stats["loop_budget_px"] == 0
    buf, _ = renderer.render(hf, **args, depth_scale=DS, method="quadtree")
    pom, _ = renderer.render(hf, **args, depth_scale=DS, method="pom", params={"steps": 128})
    cov = buf["coverage"]
    assert buf["fetches_view"][cov].mean() < 0.5 * pom["fetches_view"][pom["coverage"]].mean()


@pytest.mark.parametrize("method", FAST)
def test_flat_map_equals_flat_texturing(renderer, method):
    # D = 0: the surface is the reference plane, so the visible point is the entry point,
    # the normal +z, and the light ray from depth 0 is lit with no fetch.
    hf = renderer.heightfield(np.zeros((16, 16), np.float32))
    args = view_args(40, size=64)
    light = dict(light_dir=direction_from_angles(35, 200), irradiance=3.0, shadows="hard")
    base, _ = renderer.render(hf, **args, depth_scale=DS, method="flat", **light)
    buf, _ = renderer.render(hf, **args, depth_scale=DS, method=method, **light)
    for name in ("coverage", "uv", "t", "normal", "visibility", "radiance"):
        np.testing.assert_allclose(buf[name], base[name], atol=1e-6, err_msg=name)
    assert not buf["fetches_view"].any() and not buf["fetches_light"].any()


def test_precomputed_aux_maps_are_used(renderer, maps):
    # set_aux hands the renderer a cached map: the render reads exactly that (a cone map of
    # zeros stalls the cone steps at the start depth: every ray stops at depth 0 = the
    # entry point, with `steps` fetches), and aux_kinds names what a method binds.
    assert renderer.aux_kinds("quadtree") == ["min_pyramid"]
    assert renderer.aux_kinds("relaxed_cone") == ["cone_map"]
    assert renderer.aux_kinds("pom") == []
    d = maps["bricks"].copy()
    d[0, 0] = 0.0  # min depth 0: the march starts at the entry point
    hf = renderer.heightfield(d)
    renderer.set_aux(hf, "cone_map", np.zeros_like(d))
    args = view_args(50, size=48)
    buf, _ = renderer.render(hf, **args, depth_scale=DS, method="relaxed_cone",
                             params={"steps": 5})
    uv0, _, inside = entry(args)
    cov = buf["coverage"]
    deep = cov & (ref.sample_depth(d, uv0) > 0)
    assert deep.sum() > 100
    np.testing.assert_allclose(buf["uv"][deep], uv0[deep], atol=2e-6)
    assert np.all(buf["fetches_view"][deep] == 5)


# -- early exits in the shared blocks ------------------------------------------------------


def test_linear_search_starts_at_min_depth(renderer):
    # A map at D = 0.3 with one deep texel (D = 1) in a corner: its minimum depth is 0.3,
    # so with n = 8 the samples at d = 0 and 1/8 are certainly above the surface and the
    # search starts at i0 = floor(0.3 * 8) - 1 = 1: it fetches d = 1/8 (the bracket's upper
    # end), 2/8 and 3/8, where 0.3 <= d: i_hit - i0 + 1 = 3 fetches instead of 4, the same
    # point (away from the deep texel's footprint).
    d = np.full((32, 32), 0.3, np.float32)
    d[0, 0] = 1.0
    hf = renderer.heightfield(d)
    args = view_args(60, size=48)
    buf, _ = renderer.render(hf, **args, depth_scale=DS, method="pom", params={"steps": 8})
    uv = buf["uv"]
    away = buf["coverage"] & ((uv[..., 0] > 0.1) | (uv[..., 1] > 0.1))
    assert away.sum() > 300 and np.all(buf["fetches_view"][away] == 3)


@pytest.mark.parametrize("method,refine,params", [
    ("pom", 0, {}), ("relief", 4, {"binary_steps": 4}), ("secant", 3, {"secant_steps": 3})])
def test_min_depth_start_gives_the_full_search_result(renderer, method, refine, params):
    # A bumpy map squeezed into depth [0.35, 1]: the numpy twin with and without the early
    # start brackets the same crossing with the same samples (identical floats), and the GL
    # march agrees with the twin pixel for pixel, with fewer fetches than the full search.
    rng = np.random.default_rng(3)
    noise = rng.random((26, 26))
    bumpy = sum(noise[i:i + 24, j:j + 24] for i in range(3) for j in range(3))
    bumpy = (bumpy - bumpy.min()) / (bumpy.max() - bumpy.min())
    d = (0.35 + 0.65 * bumpy).astype(np.float32)
    args = view_args(38, azimuth=25, size=64)
    uv0, vts, inside = entry(args)
    uv0f, delta = ref._as_f32(uv0, vts, DS)
    fast = ref.linear_search(d, uv0f, delta, 16)
    full = ref.linear_search(d, uv0f, delta, 16, start_at_min=False)
    for k in ("d_above", "h_above", "d_below", "h_below"):
        np.testing.assert_array_equal(fast[k], full[k])
    assert np.all(fast["fetches"] <= full["fetches"] - 4)  # i0 = floor(0.35 * 16) - 1 = 4
    buf, _ = renderer.render(renderer.heightfield(d), **args, depth_scale=DS, method=method,
                             params={"steps": 16, **params})
    r = ref.march(d, uv0, vts, DS, method, 16, refine)
    both = r["covered"] & inside & buf["coverage"]
    err = np.abs(buf["uv"] - r["uv"]).max(axis=-1)[both]
    assert (err > 1e-5).mean() < 0.01
    assert (buf["fetches_view"][both] != r["fetches"][both]).mean() < 0.01


FULL_SHADOW = """\
// shadow.glsl's march without the early exit above the map's minimum depth (the old one;
// from the surface at uv, to the patch's edge, as shadowMarch)
#include "march.glsl"
#include "shadow.glsl"
uniform int steps = 16;
vec3 parallax(vec2 uv, vec3 viewTS, float depthScale) {
    vec2 delta = rayDelta(viewTS, depthScale);
    RayBracket r = linearSearch(uv, delta, clampSteps(steps));
    return rayPoint(uv, delta, segmentIntersection(r));
}
float shadow(vec2 uv, float depth, vec3 lightTS, float depthScale) {
    if (depth <= 0.0) return 1.0;
    depth = fetchDepth(uv);  // from the surface, as shadowMarch
    if (depth <= 0.0) return 1.0;
    int n = clampSteps(lodSteps(shadow_steps));
    vec2 delta = lightTS.xy / lightTS.z * depthScale;
    float tEnd = min(depth, shadowPatchExit(uv, delta));
    float rho = lightAngularRadius();
    bool soft = shadowMode() == 2 && rho > 0.0;
    float cosEl = sqrt(max(0.0, 1.0 - lightTS.z * lightTS.z));
    float alphaMax = -1e9;
    float bias = shadow_bias / float(n);
    for (int k = 0; k < n; ++k) {
        float t = depth * (float(k) + 0.5) / float(n);
        if (t > tEnd) break;  // out of the patch: nothing blocks
        float h = fetchDepth(uv + delta * t);
        float excess = (depth - t) - h - bias;
        if (!soft) {
            if (excess > 0.0) return 0.0;
        } else {
            float s = depthScale * t / lightTS.z;
            float e = depthScale * excess;
            float alpha = atan(e * cosEl, s + e * lightTS.z);
            alphaMax = max(alphaMax, alpha);
            if (alphaMax >= rho) return 0.0;
        }
    }
    if (!soft) return 1.0;
    float x = clamp(alphaMax / rho, -1.0, 1.0);
    return (acos(x) - x * sqrt(1.0 - x * x)) / POM_PI;
}
"""


@pytest.mark.parametrize("shadows,radius", [("hard", 0.0), ("soft", 3.0)])
def test_shadow_early_exit_keeps_visibility(renderer, tmp_path, maps, shadows, radius):
    # Once the light ray is above the map's minimum depth plus the bias no sample can find
    # a blocker (hard: lit), and for soft shadows no later blocker angle can exceed that of
    # a blocker at the minimum depth, which falls as the ray climbs: the march may stop.
    # So visibility equals the full march's (to rounding) with fewer light fetches.
    path = tmp_path / "full_shadow.glsl"
    path.write_text(FULL_SHADOW)
    d = (0.3 + 0.7 * maps["bricks"]).astype(np.float32)  # minimum depth 0.3: exits happen
    hf = renderer.heightfield(d)
    args = view_args(45, size=64)
    light = dict(light_dir=direction_from_angles(30, 200), irradiance=1.0, shadows=shadows,
                 light_angular_radius=radius)
    # without the crest search between the samples, which the full march has not either
    params = {"steps": 32, "shadow_steps": 32, "shadow_refine_steps": 0}
    full, _ = renderer.render(hf, **args, depth_scale=DS, method_file=path, params=params,
                              **light)
    fast, _ = renderer.render(hf, **args, depth_scale=DS, method="pom", params=params, **light)
    np.testing.assert_array_equal(fast["coverage"], full["coverage"])
    np.testing.assert_allclose(fast["visibility"], full["visibility"], atol=1e-5)
    cov = full["coverage"]
    assert np.all(fast["fetches_light"][cov] <= full["fetches_light"][cov])
    assert fast["fetches_light"][cov].mean() < 0.8 * full["fetches_light"][cov].mean()


@pytest.mark.parametrize("level", [0.1, 0.75])
def test_the_default_light_march_takes_two_samples_per_texel_crossed(renderer, level):
    # shadow.glsl's default count: n = clamp(ceil(2 * texels), 16, 256), texels =
    # |lightTS.xy / lightTS.z * ds * d * (W, H)| the texels the light ray crosses from depth d
    # up to the reference plane (here cot(elevation) * ds * d * 128). On a constant map at
    # depth `level` (one corner texel at 0, away from the light, so the map's range allows
    # no early exit below the top) every point away from that corner starts at d = level
    # (one fetch, the surface at its UV), no sample comes near a crest (no search between
    # the samples), and the march fetches the samples k whose ray depth d (n - k - 0.5) / n
    # is still above the map's minimum (the bias is 0). The points compared are those whose
    # light ray stays on the patch (it climbs 0.104 in UV from 0.75, toward -u, -v).
    res = 128
    d = np.full((res, res), level, np.float32)
    d[-1, -1] = 0.0
    hf = renderer.heightfield(d)
    el = 30.0
    buf, _ = renderer.render(hf, **view_args(90, size=64), depth_scale=DS, method="relief",
                             light_dir=direction_from_angles(el, 200), irradiance=1.0,
                             shadows="hard")
    texels = DS * level * res / np.tan(np.radians(el))
    n = int(np.clip(np.ceil(2.0 * texels), 16, 256))
    k = np.arange(n)
    fetched = 1 + int((level * (n - k - 0.5) / n > 0).sum())
    away = buf["coverage"] & (buf["uv"] < 0.9).all(axis=-1) & (buf["uv"] > 0.15).all(axis=-1)
    assert np.unique(buf["fetches_light"][away]).tolist() == [fetched], (n, fetched)
    assert buf["visibility"][away].min() == 1.0  # a constant map casts no shadow
