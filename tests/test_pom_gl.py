"""pom_gl: the moderngl POM renderer, checked against physics and its numpy twin.

Each expected value says in a comment why it is right. Images are small (48 to 96 px);
every test runs with the GL error state checked clean before and after (gl_ctx).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from patch_views import TWIN_SEARCHES, entry, patch_view

import pom_gl
from pom_gl import reference as ref
from study.core.buffers import validate
from study.core.camera import direction_from_angles

pytestmark = pytest.mark.usefixtures("gl_ctx")

# the registry is the folder: a new method is one .glsl file there, nothing else to list
METHODS_DIR = Path(pom_gl.__file__).parent / "shaders" / "methods"
ALL_METHODS = sorted(p.stem for p in METHODS_DIR.glob("*.glsl"))
SHIPPED = {"bump", "contact", "flat", "normal_map", "offset_limiting", "parallax", "pom",
           "quadtree", "relaxed_cone", "relief", "secant", "steep"}  # none may go missing
SEARCHING = ["steep", "pom", "relief", "secant", "contact"]
DS = 0.1  # depth_scale used throughout


@pytest.fixture(scope="module")
def renderer(gl_context):
    return pom_gl.Renderer(gl_context)


def view_args(elevation: float, azimuth: float = 30.0, size: int = 64, distance: float = 2.0,
              fov: float = 40.0) -> dict:
    return patch_view(elevation, azimuth, size, distance, fov, depth_scale=DS)


def bumpy_map(n: int = 24, seed: int = 3) -> np.ndarray:
    """A smooth-ish random depth map in [0, 1]: random texels, then a 3x3 box blur."""
    rng = np.random.default_rng(seed)
    d = rng.random((n, n))
    pad = np.pad(d, 1, mode="edge")
    d = sum(pad[i:i + n, j:j + n] for i in range(3) for j in range(3)) / 9.0
    d = (d - d.min()) / (d.max() - d.min())
    return d.astype(np.float32)


# -- registry and parameters ------------------------------------------------------------


def test_every_built_in_parameter_has_a_range():
    # a value is checked where it is given (pom_gl.check_params) only against a range the
    # header declares (or a step count's default); a parameter without one escapes the check
    for name in ALL_METHODS:
        info = pom_gl.method_info(name)
        for p, default in info.params.items():
            if not isinstance(default, bool):
                assert info.range_of(p) is not None, (name, p)
                lo, hi = info.range_of(p)
                assert lo <= default <= hi, (name, p, default, (lo, hi))


def test_methods_listed_with_documented_params():
    assert pom_gl.list_methods() == ALL_METHODS and SHIPPED <= set(ALL_METHODS)
    for name in ALL_METHODS:
        info = pom_gl.method_info(name)
        # the header names its source and every parameter the file declares
        assert "Source:" in info.doc, name
        for p in info.own_params:
            assert p in info.doc, (name, p)
    # POM's adaptive step count: 8 to 50 by the view angle (seeds, Tatarchuk 2006)
    assert pom_gl.method_params("pom") == {"steps": 0, "min_steps": 8, "max_steps": 50,
                                           "shadow_steps": 0, "shadow_per_texel": 2.0,
                                           "shadow_min_steps": 16, "shadow_max_steps": 256,
                                           "shadow_bias": 0.0, "shadow_refine_steps": 6}
    assert pom_gl.method_info("pom").main_param == "steps"
    assert pom_gl.method_info("flat").main_param is None


def test_unknown_method_and_param_are_errors(renderer):
    hf = renderer.heightfield(np.zeros((4, 4), np.float32))
    with pytest.raises(pom_gl.ShaderError, match="unknown method"):
        renderer.render(hf, **view_args(60), depth_scale=DS, method="nope")
    with pytest.raises(pom_gl.ShaderError, match="no parameter 'stepz'"):
        renderer.render(hf, **view_args(60), depth_scale=DS, method="pom",
                        params={"stepz": 3})


def test_fetch_is_the_bilinear_surface_function(renderer, tmp_path):
    # A method that returns (uv, fetchDepth(uv)) exposes D(uv) at every entry point. On a
    # non-square 5 x 7 map (its patch 1 x 5/7: square texels) it must equal
    # reference.sample_depth: bilinear on texel centers ((j + .5)/W, (i + .5)/H), row 0 at
    # v = 0, clamped at the edges.
    path = tmp_path / "probe.glsl"
    path.write_text("vec3 parallax(vec2 uv, vec3 v, float s) { return vec3(uv, fetchDepth(uv)); }\n"
                    "float shadow(vec2 uv, float d, vec3 l, float s) { return 1.0; }\n")
    d = np.random.default_rng(7).random((5, 7)).astype(np.float32)
    args = view_args(70, size=64)
    _, stats = renderer.render(renderer.heightfield(d), **args, depth_scale=DS,
                               method_file=path)
    uv0, _, inside = entry(args, d.shape)
    want = ref.sample_depth(d, uv0)
    np.testing.assert_allclose(stats["ray_depth"][inside], want[inside], atol=2e-6)


def test_param_types_are_checked(renderer):
    hf = renderer.heightfield(np.zeros((4, 4), np.float32))
    with pytest.raises(pom_gl.ShaderError, match="8.5: expected an integer"):
        renderer.render(hf, **view_args(60, size=16), depth_scale=DS, method="steep",
                        params={"steps": 8.5})
    _, stats = renderer.render(hf, **view_args(60, size=16), depth_scale=DS, method="steep",
                               params={"steps": 8.0, "shadow_bias": 0})
    assert stats["params"]["steps"] == 8 and isinstance(stats["params"]["shadow_bias"], float)


def test_textures_uploaded_once(renderer):
    d = bumpy_map(8, seed=11)
    hf = renderer.heightfield(d)
    args = view_args(50, size=48)
    renderer.render(hf, **args, depth_scale=DS, method="pom")
    before = renderer.uploads
    # same content -> same handle; the same textures serve every further render
    assert renderer.heightfield(d.copy()) is hf
    for m in ("pom", "steep", "relief"):
        renderer.render(hf, **args, depth_scale=DS, method=m)
    assert renderer.uploads == before


# -- conventions ------------------------------------------------------------------------


def test_buffers_follow_design_and_row0_is_top(renderer):
    # Flat texturing shows the entry point: its uv is where the pixel-center ray meets
    # z = 0, computed in numpy from the same matrices with row 0 at the top of the image.
    args = view_args(35, azimuth=70, size=80)
    hf = renderer.heightfield(np.zeros((8, 8), np.float32))
    buf, stats = renderer.render(hf, **args, depth_scale=DS, method="flat")
    assert validate(buf) == (80, 80)
    assert buf["coverage"].dtype == bool and buf["uv"].dtype == np.float32
    uv0, _, inside = entry(args)
    assert np.array_equal(buf["coverage"], inside)
    np.testing.assert_allclose(buf["uv"][inside], uv0[inside], atol=2e-6)
    assert not buf["uv"][~inside].any() and not buf["t"][~inside].any()
    # t = |P - eye| for P on z = 0
    p = np.concatenate([(uv0 - 0.5), np.zeros(uv0.shape[:2] + (1,))], axis=-1)
    t = np.linalg.norm(p - args["eye"], axis=-1)
    np.testing.assert_allclose(buf["t"][inside], t[inside], rtol=2e-6)
    assert stats["wall_ms"] > 0 and stats["gl_renderer"]


def test_flat_map_every_method_equals_flat_texturing(renderer):
    # D = 0 everywhere: the surface is the reference plane. Every search hits at the entry
    # sample (D(uv0) = 0 <= d = 0), the point returned is (uv0, 0), the normal is +z
    # (zero gradient), and the light march answers lit with no fetch (the map is a plane).
    # So every buffer except fetches_view equals plain texturing.
    rng = np.random.default_rng(0)
    hf = renderer.heightfield(np.zeros((16, 16), np.float32),
                              rng.random((16, 16, 3)).astype(np.float32))
    args = view_args(40, size=64)
    light = dict(light_dir=direction_from_angles(35, 200), irradiance=3.0)
    base, _ = renderer.render(hf, **args, depth_scale=DS, method="flat", **light,
                              shadows="hard")
    assert base["coverage"].any()
    for m in ALL_METHODS:
        for shadows in ("hard", "soft"):
            buf, _ = renderer.render(hf, **args, depth_scale=DS, method=m, **light,
                                     shadows=shadows, light_angular_radius=2.0)
            validate(buf)
            for name in ("coverage", "uv", "t", "normal", "visibility", "radiance"):
                np.testing.assert_allclose(buf[name], base[name], atol=1e-6,
                                           err_msg=f"{m} {shadows} {name}")
            assert not buf["fetches_light"].any()


def test_constant_depth_hit_is_exact(renderer):
    # D = c everywhere: the surface is the plane at depth c, so the ray from uv0 hits it at
    # ray depth c exactly, at uv0 - viewTS.xy / viewTS.z * depth_scale * c. POM's segment
    # intersection is exact for a straight profile (f(d) = c - d is linear), so are
    # parallax mapping (its flat-surface assumption holds) and the secant and contact
    # refinements; relief stops within half its final bracket; steep returns the first
    # layer at or below c, d = ceil(c n) / n; offset limiting drops the 1 / viewTS.z.
    c = 0.4
    hf = renderer.heightfield(np.full((8, 8), c, np.float32))
    args = view_args(45, size=64)
    uv0, vts, inside = entry(args)
    delta = vts[..., :2] / vts[..., 2:3] * DS
    expect = uv0 - delta * c
    ok = inside & np.all((expect > 0.01) & (expect < 0.99), axis=-1)  # clear of the silhouette
    assert ok.sum() > 500
    n, k = 16, 6
    cases = {
        "pom": ({"steps": n}, expect, 3e-6),
        "parallax": ({}, expect, 3e-6),
        "secant": ({"steps": n, "secant_steps": 2}, expect, 3e-6),
        "contact": ({"steps": n, "refine_steps": 4}, expect, 3e-6),
        "relief": ({"steps": n, "binary_steps": k}, expect, None),
        "steep": ({"steps": n}, uv0 - delta * (math.ceil(c * n) / n), 3e-6),
        "offset_limiting": ({}, uv0 - vts[..., :2] * DS * c, 3e-6),
    }
    for m, (params, want, tol) in cases.items():
        buf, stats = renderer.render(hf, **args, depth_scale=DS, method=m, params=params)
        assert buf["coverage"][ok].all(), m
        if tol is None:  # relief: |d - c| <= (1/n) / 2^(k+1), times |delta| in uv
            tol = float(np.abs(delta[ok]).max()) * (1.0 / n) / 2 ** (k + 1) + 3e-6
        np.testing.assert_allclose(buf["uv"][ok], want[ok], atol=tol, err_msg=m)
    # the depth of the point: t is the eye distance to (x, y, -ds * S * c) on the ray
    buf, stats = renderer.render(hf, **args, depth_scale=DS, method="pom", params={"steps": n})
    np.testing.assert_allclose(stats["ray_depth"][ok], c, atol=1e-6)
    s = (args["eye"][2] + DS * c) / vts[..., 2]  # ray length from the eye to z = -ds*c
    np.testing.assert_allclose(buf["t"][ok], s[ok], rtol=3e-6)
    # gl_FragDepth is the window depth of that point, not of the quad at z = 0
    p = np.concatenate([expect - 0.5, np.full(expect.shape[:2] + (1,), -DS * c),
                        np.ones(expect.shape[:2] + (1,))], axis=-1)
    clip = p @ (args["proj"] @ args["view"]).T
    want_depth = 0.5 * clip[..., 2] / clip[..., 3] + 0.5
    fbo = renderer._fbos[(args["width"], args["height"])]
    depth = np.frombuffer(fbo.read(attachment=-1, components=1, dtype="f4"), np.float32)
    depth = depth.reshape(args["height"], args["width"])[::-1]
    np.testing.assert_allclose(depth[ok], want_depth[ok], atol=2e-6)


# -- the numpy twin and convergence -----------------------------------------------------


@pytest.mark.parametrize("method,params,refine", TWIN_SEARCHES)
def test_gl_march_matches_numpy_reference(renderer, method, params, refine):
    # reference.march repeats march.glsl's float32 arithmetic on the same entry points:
    # UVs agree to rounding and fetch counts exactly, except where rounding flips a
    # comparison (a handful of pixels at most).
    d = bumpy_map(24)
    hf = renderer.heightfield(d)
    args = view_args(38, azimuth=25, size=64)
    buf, _ = renderer.render(hf, **args, depth_scale=DS, method=method, params=params)
    uv0, vts, inside = entry(args)
    r = ref.march(d, uv0, vts, DS, method, params["steps"], refine)
    want_cov = r["covered"] & inside
    assert (want_cov != buf["coverage"]).sum() <= 3
    both = want_cov & buf["coverage"]
    err = np.abs(buf["uv"] - r["uv"]).max(axis=-1)[both]
    assert (err > 1e-5).mean() < 0.01, err.max()
    assert (buf["fetches_view"][both] != r["fetches"][both]).mean() < 0.01


def test_searches_converge_to_exact_hit(renderer):
    # exact_hit is the first crossing of the ray with the surface function (float64). As
    # the step count grows the linear search brackets the same crossing and each method's
    # error shrinks: steep's like 1/n, POM's and relief's faster.
    d = bumpy_map(24)
    hf = renderer.heightfield(d)
    args = view_args(40, azimuth=25, size=64)
    uv0, vts, inside = entry(args)
    exact = ref.exact_hit(d, uv0, vts, DS)
    texels = np.array(d.shape[::-1], dtype=np.float64)
    for m in ("steep", "pom", "relief"):
        errs = []
        for n in (8, 32, 128):
            buf, _ = renderer.render(hf, **args, depth_scale=DS, method=m, params={"steps": n})
            both = buf["coverage"] & exact["covered"] & inside
            errs.append(float((np.abs(buf["uv"] - exact["uv"]) * texels).max(-1)[both].mean()))
        assert errs[0] > errs[1] > errs[2], (m, errs)
        assert errs[2] < 0.02, (m, errs)  # mean error under 1/50 texel at 128 steps


# -- cost -------------------------------------------------------------------------------


def test_fetch_counts_on_constant_depth(renderer):
    # D = 0.3 everywhere, n = 8 steps. The map is constant (min = max = 0.3), so the linear
    # search fetches nothing (march.glsl's early exit): the first sample with 0.3 <= i/8 is
    # i = ceil(0.3 * 8) = 3 and the bracket is [2/8, 3/8] with D = 0.3 at both ends, what the
    # full search would find. Steep and POM stop there (0 fetches); relief adds its
    # binary_steps, secant its secant_steps. Contact's second pass runs from d = 2/8 in steps
    # of 1/32: the first j with 0.3 <= 0.25 + j/32 is j = 2 (2 fetches). The quadtree and
    # relaxed cones answer a plane analytically (0). Parallax mapping fetches once, the
    # baselines never. Hard shadows with shadow_steps = 5 and shadow_bias = 0.05 (a bias of
    # 0.05 / 5 = 0.01 depth units): the map is a plane (its min and max depths agree), and
    # no light ray from a plane's surface is blocked, so the march and the quadtree's exact
    # shadow answer lit without a fetch, whatever depth the method returned (steep's point
    # 3/8 and relief's 0.3047 included: the ray would start on the surface, at 0.3).
    hf = renderer.heightfield(np.full((8, 8), 0.3, np.float32))
    args = view_args(60, size=48)
    light = dict(light_dir=direction_from_angles(45, 10), irradiance=1.0, shadows="hard")
    expected = {
        "pom": ({"steps": 8}, 0), "steep": ({"steps": 8}, 0),
        "relief": ({"steps": 8, "binary_steps": 3}, 3),
        "secant": ({"steps": 8, "secant_steps": 2}, 2),
        "contact": ({"steps": 8, "refine_steps": 4}, 2),
        "quadtree": ({}, 0), "relaxed_cone": ({}, 0),
        "parallax": ({}, 1), "offset_limiting": ({}, 1),
        "flat": ({}, 0), "bump": ({}, 0), "normal_map": ({}, 0),
    }
    for m, (params, n_view) in expected.items():
        has_shadow = "shadow_steps" in pom_gl.method_params(m)
        if has_shadow:
            params = {**params, "shadow_steps": 5, "shadow_bias": 0.05}
        buf, _ = renderer.render(hf, **args, depth_scale=DS, method=m, params=params, **light)
        cov = buf["coverage"]
        assert cov.sum() > 300
        assert np.all(buf["fetches_view"][cov] == n_view), m
        assert not buf["fetches_light"][cov].any(), m
        assert not buf["fetches_view"][~cov].any()


def test_pom_adaptive_steps_follow_view_angle(renderer):
    # steps = 0: n = int(mix(50, 8, viewTS.z)) per pixel; on D = 0.3 the full linear search
    # fetches ceil(0.3 n) + 1 (samples 0 .. ceil(0.3 n)). One texel at D = 0 in a corner of
    # a 64 x 64 map keeps the map's minimum depth at 0, so no early exit shortens the search
    # (tests/test_fast_methods.py covers that); its footprint, under 1% of the
    # pixels, is inside the 2% allowed. viewTS.z comes from the same pixel-center rays.
    depth = np.full((64, 64), 0.3, np.float32)
    depth[0, 0] = 0.0
    hf = renderer.heightfield(depth)
    args = view_args(30, size=48)
    buf, _ = renderer.render(hf, **args, depth_scale=DS, method="pom")
    _, vts, inside = entry(args)
    n = (50 + (8 - 50) * vts[..., 2]).astype(int)
    want = np.ceil(0.3 * n - 1e-9) + 1
    cov = buf["coverage"] & inside
    assert (buf["fetches_view"][cov] == want[cov]).mean() > 0.98
    assert 8 < buf["fetches_view"][cov].mean() < 17


def test_lod_reduces_steps_with_distance(renderer):
    # lod_distance = 1: beyond eye distance 1 the step count is ceil(n * 1 / distance).
    # The eye is about 2 away, so n = 32 becomes about 16: fewer fetches, never more.
    d = bumpy_map(16)
    hf = renderer.heightfield(d)
    args = view_args(50, size=48)
    full, _ = renderer.render(hf, **args, depth_scale=DS, method="steep", params={"steps": 32})
    lod, _ = renderer.render(hf, **args, depth_scale=DS, method="steep", params={"steps": 32},
                             lod_distance=1.0)
    cov = full["coverage"] & lod["coverage"]
    assert np.all(lod["fetches_view"][cov] <= full["fetches_view"][cov])
    assert lod["fetches_view"][cov].mean() < 0.7 * full["fetches_view"][cov].mean()


# -- shadows ----------------------------------------------------------------------------


def step_edge(n: int = 256, low: float = 0.5) -> np.ndarray:
    """D = 0 for u < 1/2 (a plateau on the reference plane), D = low for u > 1/2."""
    d = np.zeros((n, n), np.float32)  # square: the patch is the unit square
    d[:, n // 2:] = low
    return d


def test_occluded_band_behind_a_step(renderer):
    # Plateau D = 0 for u > 1/2, floor D = 0.5 for u < 1/2, seen from +x at 30 deg through
    # a narrow lens (rays nearly parallel). A ray grazing the plateau's edge at u = 1/2
    # reaches the floor's depth 0.5 a further 0.5 * ds / tan(30) = 0.0866 toward -u, so
    # the floor band u in (0.5 - 0.0866, 0.5) is hidden behind the step: no pixel shows it,
    # while the floor beyond it and the plateau are seen.
    d = np.zeros((256, 256), np.float32)
    d[:, :128] = 0.5
    hf = renderer.heightfield(d)
    args = view_args(30, azimuth=0, size=96, distance=8.0, fov=8.0)
    _, vts, inside = entry(args)
    bands = 0.5 * DS * np.abs(vts[..., 0] / vts[..., 2])[inside]
    band_lo, band_hi = bands.min(), bands.max()  # the band's width over the film
    assert band_lo < 0.0866 < band_hi and band_hi - band_lo < 0.015
    for m in ("pom", "relief", "secant", "contact"):
        buf, _ = renderer.render(hf, **args, depth_scale=DS, method=m, params={"steps": 64})
        u = buf["uv"][..., 0][buf["coverage"]]
        hidden = (u > 0.5 - band_lo + 0.004) & (u < 0.5 - 1.5 / 256)
        assert not hidden.any(), (m, np.sort(u[hidden])[:5])
        assert ((u > 0.5 - band_hi - 0.03) & (u < 0.5 - band_hi)).sum() > 20, m
        assert (u > 0.5 + 1.5 / 256).sum() > 100, m


def test_hard_shadow_band_behind_a_step(renderer):
    # Light from -x at elevation 30 deg over a step from D = 0 (u < 1/2) down to D = 0.5.
    # The light ray moves ds / tan(30) in u per unit of depth it climbs, so from a point on
    # the low side at distance x from the wall it crosses u = 1/2 after climbing
    # t = x * tan(30) / ds; the point is shadowed while that is still below the plateau,
    # t < 0.5: the shadow band is x < 0.5 * ds / tan(30) = 0.0866 in u. Viewed from straight above, POM finds D = 0.5 exactly there.
    hf = renderer.heightfield(step_edge())
    args = view_args(90, azimuth=0, size=96, distance=1.6)
    light = dict(light_dir=direction_from_angles(30, 180), irradiance=1.0)
    band = 0.5 * DS / math.tan(math.radians(30))
    buf, _ = renderer.render(hf, **args, depth_scale=DS, method="pom", params={"steps": 32,
                             "shadow_steps": 64}, shadows="hard", **light)
    u = buf["uv"][..., 0]
    cov = buf["coverage"]
    ramp = 1.5 / 256  # bilinear ramp of the step, plus a texel of margin
    inside_band = cov & (u > 0.5 + ramp) & (u < 0.5 + band - 0.01)
    beyond = cov & (u > 0.5 + band + 0.01)
    plateau = cov & (u < 0.5 - ramp)
    assert inside_band.sum() > 100 and beyond.sum() > 100
    assert np.all(buf["visibility"][inside_band] == 0.0)
    assert np.all(buf["visibility"][beyond] == 1.0)
    assert np.all(buf["visibility"][plateau] == 1.0)  # depth 0: nothing above it
    # ... found by the one fetch of D(uv) where the ray starts (the method's depth is not
    # read: a point returned at depth 0 with D(uv) > 0 is marched from D(uv))
    assert np.all(buf["fetches_light"][plateau] == 1.0)


def coarse_step_lit(renderer, method: str = "pom", n: int = 32):
    """A step from D = 0 (texels j < n/2) down to D = 0.5, lit from -x (over the plateau)
    at 30 deg, seen from straight above: (u, visibility) of the covered pixels. The
    bilinear ramp between the texel centers (n/2 - 1/2)/n and (n/2 + 1/2)/n is the wall."""
    d = np.zeros((n, n), np.float32)
    d[:, n // 2:] = 0.5
    hf = renderer.heightfield(d)
    args = view_args(90, azimuth=0, size=96, distance=1.6)
    buf, _ = renderer.render(hf, **args, depth_scale=DS, method=method, params={
        "steps": 64, "shadow_steps": 256}, shadows="hard",
        light_dir=direction_from_angles(30, 180), irradiance=1.0)
    cov = buf["coverage"]
    return buf["uv"][..., 0][cov], buf["visibility"][cov], buf["normal"][cov]


@pytest.mark.parametrize("method", ["pom", "relief"])
def test_flat_top_next_to_a_step_is_lit(renderer, method):
    # The cell of the plateau right next to the wall, u in [(n/2 - 3/2)/n, (n/2 - 1/2)/n],
    # is flat (both its texel columns hold D = 0): its exact normal is +z, it faces the
    # light and nothing lies above depth 0, so it is lit. A one-texel central difference
    # there reaches into the wall and tilts the normal away from the light (dark).
    n = 32
    u, vis, normal = coarse_step_lit(renderer, method, n)
    top = (u > (n / 2 - 1.5) / n + 1e-3) & (u < (n / 2 - 0.5) / n - 1e-3)
    assert top.sum() > 100
    np.testing.assert_allclose(normal[top], np.tile([0.0, 0.0, 1.0], (top.sum(), 1)),
                               atol=1e-6)
    assert np.all(vis[top] == 1.0)


def test_hard_shadow_band_of_a_step_with_the_exact_normal(renderer):
    # The same step: the lit plateau ends where the wall (the ramp cell) begins, at
    # u0 = (n/2 - 1/2)/n; the wall faces away from the light (slope ds * 0.5 * n = 1.6,
    # steeper than tan 30 toward the light's side) and is dark; the floor beyond it is
    # shadowed while the light ray from it, climbing ds / tan 30 in u per unit depth,
    # passes below the wall's top edge (u0, D = 0): up to u0 + 0.5 * ds / tan 30. So the
    # dark band is [u0, u0 + 0.0866], its width set by trigonometry alone.
    n = 32
    u0 = (n / 2 - 0.5) / n
    end = u0 + 0.5 * DS / math.tan(math.radians(30))
    u, vis, _ = coarse_step_lit(renderer, "pom", n)
    dark = vis < 0.5
    assert np.all(~dark[u < u0 - 1e-3])
    assert np.all(dark[(u > u0 + 1e-3) & (u < end - 0.005)])
    assert np.all(~dark[u > end + 0.005])
    lo, hi = u[dark].min(), u[dark].max()
    pixel = 1.16 / 96  # u across one pixel at distance 1.6 and fov 40
    assert abs(lo - u0) < pixel and abs(hi - end) < pixel
    assert abs((hi - lo) - 0.5 * DS / math.tan(math.radians(30))) < 2 * pixel


def test_frame_normal_is_the_exact_bilinear_normal(renderer):
    # bump shows the entry point itself, so each pixel's normal is the frame's normal at
    # its own uv. On a rough random map it must equal the numpy exact normal (the gradient
    # of the cell's bilinear patch; 0 along an axis in the border half-texel; on this
    # 16 x 12 map's 1 x 0.75 patch the world normal of the rectangle) to float32
    # rounding, 2e-5 per component. Points within 1e-3 texel of a cell boundary, where the
    # gradient jumps and float32 and float64 may pick different cells, are left out.
    from study.core.metrics import surface_normal

    rng = np.random.default_rng(7)
    d = rng.random((12, 16)).astype(np.float32)
    hf = renderer.heightfield(d)
    args = view_args(55, azimuth=20, size=96, distance=1.8)
    buf, _ = renderer.render(hf, **args, depth_scale=DS, method="bump")
    cov = buf["coverage"]
    uv = buf["uv"][cov].astype(np.float64)
    s = uv * (16, 12) - 0.5
    frac = s - np.floor(s)
    clear = np.all((frac > 1e-3) & (frac < 1 - 1e-3), axis=1)
    assert clear.sum() > 3000
    exact = surface_normal(d, uv[clear], DS)
    np.testing.assert_allclose(buf["normal"][cov][clear], exact, atol=2e-5)
    border = clear & (uv[:, 0] < 0.5 / 16)
    assert border.sum() > 20  # clamp to edge: no slope along u there
    assert np.abs(buf["normal"][cov][border][:, 0]).max() < 1e-6
    assert not buf["fetches_view"][cov].any()  # the normal's taps are not counted


def test_soft_shadow_penumbra_behind_a_step(renderer):
    # The same step with a light of angular radius 3 deg: deep in the band the plateau edge
    # is far above the light disc (V = 0), far beyond it far below (V = 1); at the band's
    # edge the edge sits on the light's center and half the disc shows (V = 1/2), and V
    # rises monotonically across the penumbra.
    hf = renderer.heightfield(step_edge())
    args = view_args(90, azimuth=0, size=96, distance=1.6)
    light = dict(light_dir=direction_from_angles(30, 180), irradiance=1.0,
                 light_angular_radius=3.0)
    band = 0.5 * DS / math.tan(math.radians(30))
    buf, _ = renderer.render(hf, **args, depth_scale=DS, method="pom", params={
        "steps": 32, "shadow_steps": 64, "shadow_bias": 0.0}, shadows="soft", **light)
    u = buf["uv"][..., 0]
    v = buf["visibility"]
    cov = buf["coverage"]
    assert np.all(v[cov & (u > 0.51) & (u < 0.5 + 0.5 * band)] < 0.05)
    assert np.all(v[cov & (u > 0.5 + 1.6 * band)] > 0.95)
    edge = cov & (np.abs(u - (0.5 + band)) < 0.007)  # one image row (u runs down the image)
    assert edge.sum() > 10
    assert abs(float(v[edge].mean()) - 0.5) < 0.15
    col = cov[:, 48] & (u[:, 48] > 0.52)
    order = np.argsort(u[:, 48][col])
    assert np.all(np.diff(v[:, 48][col][order]) >= -1e-4)  # monotonic across the penumbra


def test_no_march_where_surface_faces_away(renderer):
    # A light below the horizon, or at 5 deg elevation behind slopes that face away from
    # it: n.l <= 0, so visibility is 0 and no light fetch is spent there.
    d = bumpy_map(16)
    hf = renderer.heightfield(d)
    args = view_args(50, size=48)
    buf, _ = renderer.render(hf, **args, depth_scale=0.3, method="pom",
                             light_dir=direction_from_angles(-10, 0), irradiance=1.0,
                             shadows="hard")
    cov = buf["coverage"]
    assert not buf["visibility"][cov].any() and not buf["fetches_light"].any()
    # shadow_bias 0.16: 0.01 depth units at the 16 default shadow steps, under every facing
    # point's depth, so each of them marches at least once (the last asserts below)
    L = direction_from_angles(5, 0)
    buf, _ = renderer.render(hf, **args, depth_scale=0.3, method="pom", light_dir=L,
                             irradiance=1.0, shadows="hard", params={"shadow_bias": 0.16})
    cov = buf["coverage"]
    away = cov & (buf["normal"] @ L <= 0)
    assert away.sum() > 20
    assert not buf["visibility"][away].any() and not buf["fetches_light"][away].any()
    assert buf["fetches_light"][cov & ~away].min() > 0
    assert not buf["radiance"][away].any()


# -- robustness -------------------------------------------------------------------------


def test_no_nan_or_inf_at_grazing_views(renderer):
    # Down to 1 degree above the plane: viewTS.z ~ 0.017, UV offsets of several patch
    # widths; every buffer stays finite (validate() checks), uncovered pixels stay 0.
    d = bumpy_map(16)
    hf = renderer.heightfield(d)
    light = dict(light_dir=direction_from_angles(3, 90), irradiance=2.0,
                 light_angular_radius=1.0)
    for elevation in (1.0, 4.0):
        args = view_args(elevation, size=48, distance=2.5)
        for m in ALL_METHODS:
            buf, _ = renderer.render(hf, **args, depth_scale=DS, method=m, shadows="soft",
                                     **light)
            validate(buf, f"{m} at {elevation} deg")
            assert not buf["uv"][~buf["coverage"]].any()
            assert np.all((buf["visibility"] >= 0) & (buf["visibility"] <= 1))


def test_precision_f16_samples_half_rounded_heights(renderer):
    # precision='f16' stores the map as R16F: it must equal the f32 march of the
    # half-rounded map (and differ from the f32 one somewhere).
    d = bumpy_map(24)
    hf = renderer.heightfield(d)
    args = view_args(40, size=48)
    buf16, st = renderer.render(hf, **args, depth_scale=DS, method="pom",
                                params={"steps": 16}, precision="f16")
    d16 = d.astype(np.float16).astype(np.float32)
    buf_ref, _ = renderer.render(renderer.heightfield(d16), **args, depth_scale=DS,
                                 method="pom", params={"steps": 16})
    np.testing.assert_allclose(buf16["uv"], buf_ref["uv"], atol=1e-6)
    assert st["precision"] == "f16"


# -- user method files ------------------------------------------------------------------

USER_STEEP = """\
// My steep parallax (a user's file): includes the shared march, one parameter.
#include "march.glsl"
uniform int layers = 12;
vec3 parallax(vec2 uv, vec3 viewTS, float depthScale) {
    vec2 delta = rayDelta(viewTS, depthScale);
    RayBracket r = linearSearch(uv, delta, clampSteps(layers));
    return rayPoint(uv, delta, r.dBelow);
}
float shadow(vec2 uv, float depth, vec3 lightTS, float depthScale) { return 1.0; }
"""


def test_user_method_plugs_in(renderer, tmp_path):
    path = tmp_path / "my_steep.glsl"
    path.write_text(USER_STEEP)
    assert pom_gl.method_params(path) == {"layers": 12}
    d = bumpy_map(16)
    hf = renderer.heightfield(d)
    args = view_args(45, size=48)
    mine, stats = renderer.render(hf, **args, depth_scale=DS, method_file=path,
                                  params={"layers": 10})
    steep, _ = renderer.render(hf, **args, depth_scale=DS, method="steep",
                               params={"steps": 10})
    assert stats["params"] == {"layers": 10}
    # the same search with the same step count: the same image and the same cost
    for name in ("coverage", "uv", "fetches_view"):
        np.testing.assert_array_equal(mine[name], steep[name])


def test_syntax_error_names_the_file_and_line(renderer, tmp_path):
    path = tmp_path / "broken.glsl"
    path.write_text(
        "// line 1\n"
        "vec3 parallax(vec2 uv, vec3 viewTS, float depthScale) {\n"
        "    float D = fetchDepth(uv);\n"
        "    return vec3(uv, D) oops;\n"  # line 4: syntax error
        "}\n"
        "float shadow(vec2 uv, float depth, vec3 lightTS, float depthScale) { return 1.0; }\n"
    )
    hf = renderer.heightfield(np.zeros((4, 4), np.float32))
    with pytest.raises(pom_gl.ShaderCompileError) as exc:
        renderer.render(hf, **view_args(60, size=16), depth_scale=DS, method_file=path)
    assert f"{path}:4:" in str(exc.value)
    assert "syntax error" in str(exc.value)


def test_type_error_names_the_user_file_not_the_frame(renderer, tmp_path):
    # Mesa reports overload-resolution errors with source string 0 (the frame); the line
    # number alone still carries the file (file k's line L is compiled as k * 10^6 + L).
    path = tmp_path / "typo.glsl"
    path.write_text("// line 1\n"
                    "vec3 parallax(vec2 uv, vec3 v, float s) { return vec3(clamp(uv, 0.0), 0.0); }\n"
                    "float shadow(vec2 uv, float d, vec3 l, float s) { return 1.0; }\n")
    hf = renderer.heightfield(np.zeros((4, 4), np.float32))
    with pytest.raises(pom_gl.ShaderCompileError) as exc:
        renderer.render(hf, **view_args(60, size=16), depth_scale=DS, method_file=path)
    msg = str(exc.value)
    assert f"{path}:2:" in msg and "clamp" in msg and "frame.frag.glsl" not in msg


def test_missing_interface_function_is_refused(tmp_path):
    path = tmp_path / "half.glsl"
    path.write_text("vec3 parallax(vec2 uv, vec3 v, float s) { return vec3(uv, 0.0); }\n")
    with pytest.raises(pom_gl.MethodRefused, match="must define `float shadow"):
        pom_gl.method_params(path)


def test_frame_private_names_are_refused(tmp_path):
    path = tmp_path / "sneaky.glsl"
    path.write_text("vec3 parallax(vec2 uv, vec3 v, float s) {\n"
                    "    _pom_fetch_count = 0.0;\n    return vec3(uv, 0.0);\n}\n"
                    "float shadow(vec2 uv, float d, vec3 l, float s) { return 1.0; }\n")
    with pytest.raises(pom_gl.MethodRefused, match="sneaky.glsl:2: .*private name"):
        pom_gl.method_params(path)


def test_error_in_included_file_names_that_file(renderer, tmp_path):
    (tmp_path / "helper.glsl").write_text("// helper\nfloat helper(float x) {\n"
                                          "    return x * undefinedThing;\n}\n")
    path = tmp_path / "uses_helper.glsl"
    path.write_text('#include "helper.glsl"\n'
                    "vec3 parallax(vec2 uv, vec3 v, float s) { return vec3(uv, helper(0.0)); }\n"
                    "float shadow(vec2 uv, float d, vec3 l, float s) { return 1.0; }\n")
    hf = renderer.heightfield(np.zeros((4, 4), np.float32))
    with pytest.raises(pom_gl.ShaderCompileError) as exc:
        renderer.render(hf, **view_args(60, size=16), depth_scale=DS, method_file=path)
    assert f"{tmp_path / 'helper.glsl'}:3:" in str(exc.value)


@pytest.mark.parametrize("line", [
    "    float D = textureLod(_pom_height, uv, 0.0).r;",
    "    float D = texture(myHeights, uv).r;",
    "    float D = texelFetch(myHeights, ivec2(0), 0).r;",
])
def test_file_reading_the_sampler_is_refused(renderer, tmp_path, line):
    path = tmp_path / "cheat.glsl"
    path.write_text("// reads the texture itself\n"
                    "vec3 parallax(vec2 uv, vec3 viewTS, float depthScale) {\n"
                    f"{line}\n"
                    "    return vec3(uv, D);\n}\n"
                    "float shadow(vec2 uv, float d, vec3 l, float s) { return 1.0; }\n")
    hf = renderer.heightfield(np.zeros((4, 4), np.float32))
    with pytest.raises(pom_gl.MethodRefused) as exc:
        renderer.render(hf, **view_args(60, size=16), depth_scale=DS, method_file=path)
    msg = str(exc.value)
    assert f"{path}:3:" in msg and "fetchDepth" in msg


def test_sampler_declaration_and_param_without_default_are_refused(tmp_path):
    a = tmp_path / "decl.glsl"
    a.write_text("uniform sampler2D extra;\n")
    with pytest.raises(pom_gl.MethodRefused, match="decl.glsl:1:"):
        pom_gl.method_params(a)
    b = tmp_path / "nodefault.glsl"
    b.write_text("// x\nuniform int steps;\n")
    with pytest.raises(pom_gl.MethodRefused, match="nodefault.glsl:2: .*default"):
        pom_gl.method_params(b)


def test_include_cycle_and_depth_limit(tmp_path):
    (tmp_path / "a.glsl").write_text('#include "b.glsl"\n')
    (tmp_path / "b.glsl").write_text('#include "a.glsl"\n')
    with pytest.raises(pom_gl.ShaderError, match="cycle: .*a.glsl -> .*b.glsl -> .*a.glsl"):
        pom_gl.method_params(tmp_path / "a.glsl")
    for k in range(12):
        (tmp_path / f"deep{k}.glsl").write_text(f'#include "deep{k + 1}.glsl"\n')
    (tmp_path / "deep12.glsl").write_text("\n")
    with pytest.raises(pom_gl.ShaderError, match="deeper than 8"):
        pom_gl.method_params(tmp_path / "deep0.glsl")


def test_unknown_define_override_is_refused():
    from pom_gl.glsl import compose, load_builtin
    from pom_gl.methods import load_method

    frame = load_builtin("frame.frag.glsl")
    src = compose(frame, load_method("pom"), defines={"POM_LOOP_BUDGET": 99}).source
    assert "#define POM_LOOP_BUDGET 99" in src
    with pytest.raises(pom_gl.ShaderError, match="unknown #define override"):
        compose(frame, load_method("pom"), defines={"POM_NOPE": 1})


def test_endless_loop_in_a_user_file_is_bounded(renderer, tmp_path):
    # `while (true)` becomes `while ((true) && _pom_tick())`: the frame's loop budget
    # (POM_LOOP_BUDGET iterations per fragment) ends it, and the pixel is reported.
    path = tmp_path / "hang.glsl"
    path.write_text("vec3 parallax(vec2 uv, vec3 viewTS, float depthScale) {\n"
                    "    float d = 0.0;\n"
                    "    while (true) { d += fetchDepth(uv); }\n"
                    "    for (;;) { d += 1.0; }\n"
                    "    return vec3(uv, 0.0);\n}\n"
                    "float shadow(vec2 uv, float d, vec3 l, float s) { return 1.0; }\n")
    hf = renderer.heightfield(np.zeros((4, 4), np.float32))
    buf, stats = renderer.render(hf, **view_args(60, size=16), depth_scale=DS, method_file=path)
    cov = buf["coverage"]
    assert cov.any() and stats["loop_budget_px"] == cov.sum()
    assert buf["fetches_view"][cov].max() <= 4096


# -- GL displacement reference ----------------------------------------------------------


def plane_mesh(z: float, n: int = 4):
    """An n x n grid over the patch at height z, upward normals, CCW from +z."""
    g = np.linspace(-0.5, 0.5, n + 1)
    x, y = np.meshgrid(g, g)
    verts = np.stack([x.ravel(), y.ravel(), np.full(x.size, z)], axis=-1)
    uv = verts[:, :2] + 0.5
    normals = np.tile([0.0, 0.0, 1.0], (verts.shape[0], 1))
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, :-1], idx[1:, 1:]
    faces = np.concatenate([np.stack([a, b, d], -1).reshape(-1, 3),
                            np.stack([a, d, c], -1).reshape(-1, 3)])
    return verts, faces, uv, normals


def test_mesh_reference_matches_ray_plane_intersection(renderer):
    # A plane mesh at z = -ds * c drawn as geometry: a pixel is covered where its
    # pixel-center ray meets that plane inside the patch (numpy, same matrices); uv and t
    # follow from the intersection point. With winding reversed the result is the same.
    c = 0.4
    z = -DS * c
    args = view_args(45, size=64)
    verts, faces, uv, normals = plane_mesh(z)
    buf, stats = renderer.render_mesh(verts, faces, uv, normals, **args)
    validate(buf)
    _, vts, _ = entry(args)
    eye = args["eye"]
    s = (eye[2] - z) / vts[..., 2]
    p = eye - vts * s[..., None]
    want_uv = p[..., :2] + 0.5
    want = np.all((want_uv >= 0) & (want_uv <= 1), axis=-1)
    edge = np.abs(np.abs(want_uv - 0.5).max(axis=-1) - 0.5) < 0.01  # centers near the border
    assert ((buf["coverage"] != want) & ~edge).sum() == 0
    both = buf["coverage"] & want
    np.testing.assert_allclose(buf["uv"][both], want_uv[both], atol=2e-5)
    np.testing.assert_allclose(buf["t"][both], s[both], rtol=2e-5)
    assert np.abs(buf["normal"][both] - [0.0, 0.0, 1.0]).max() < 1e-6
    flipped, _ = renderer.render_mesh(verts, faces[:, ::-1], uv, normals, **args)
    np.testing.assert_array_equal(flipped["coverage"], buf["coverage"])


def test_mesh_reference_agrees_with_pom_and_sees_no_underside(renderer):
    # On a constant-depth map POM's visible point is the plane's (exact, above): where POM
    # covers, the plane mesh covers with the same uv and t. Rays entering through the open
    # side above the sunken plane are seen by the mesh only (that is silhouette error).
    # Seen from below (elevation -30), the mesh shows its underside only: no coverage.
    c = 0.4
    args = view_args(45, size=64)
    hf = renderer.heightfield(np.full((8, 8), c, np.float32))
    pom, _ = renderer.render(hf, **args, depth_scale=DS, method="pom", params={"steps": 8})
    verts, faces, uv, normals = plane_mesh(-DS * c)
    mesh, _ = renderer.render_mesh(verts, faces, uv, normals, **args)
    assert np.all(mesh["coverage"][pom["coverage"]])
    both = pom["coverage"] & mesh["coverage"]
    np.testing.assert_allclose(pom["uv"][both], mesh["uv"][both], atol=3e-5)
    np.testing.assert_allclose(pom["t"][both], mesh["t"][both], rtol=3e-5)
    below = view_args(-30, size=32)
    under, _ = renderer.render_mesh(verts, faces, uv, normals, **below)
    assert not under["coverage"].any()


def test_one_recipe_turns_a_step_count_into_parameters():
    # every sweep of the study (run, check, stress, bench, the report's step strips) calls it
    assert pom_gl.step_params("pom", 32) == {"steps": 32}
    assert pom_gl.step_params("pom", 32, shadow_steps=True) == {"steps": 32, "shadow_steps": 32}
    assert pom_gl.step_params("flat", 32, shadow_steps=True) == {}
    # the method's own default is a value of its own (not a count, not None): its defaults
    assert pom_gl.step_params("pom", pom_gl.DEFAULT_STEPS, shadow_steps=True) == {}
    info = pom_gl.method_info("quadtree")
    got = pom_gl.step_params(info, 8, shadow_steps=True)
    assert got[info.main_param] == 8
    assert ("shadow_steps" in got) == ("shadow_steps" in info.params)
