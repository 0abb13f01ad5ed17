"""The exact first hit of a ray on the bilinear surface (reference.surface_hit and
reference.exact_hit): analytic cases to 1e-9, the volume's sides and the open surface's
underside, tangent rays flagged, a non-square patch, and agreement with an independent dense
search on random maps. numpy only (no GL, no Mitsuba).

Each expected value says in a comment why it is right.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from bilinear_cells import exact_bilinear_hits

from pom_gl import reference as ref
from study.core.scene import View

DS = 0.1


def view_ts(delta: tuple[float, float], depth_scale: float = DS) -> np.ndarray:
    """The unit tangent-space direction toward the eye whose ray moves by ``-delta`` in UV
    per unit of depth (delta = view_ts.xy / view_ts.z * depth_scale)."""
    v = np.array([delta[0] / depth_scale, delta[1] / depth_scale, 1.0])
    return v / np.linalg.norm(v)


def dense_hit(depth: np.ndarray, uv0: np.ndarray, vts: np.ndarray, depth_scale: float,
              samples: int = 8192, bisections: int = 50) -> dict:
    """An independent first hit: a dense linear search in depth (``samples`` steps) then
    bisection of the first bracket; float64 (what exact_hit was before it became exact)."""
    delta = vts[:, :2] / vts[:, 2:3] * depth_scale
    p = uv0.shape[0]
    lo, hi = np.zeros(p), np.zeros(p)
    active = ref.sample_depth(depth, uv0, np.float64) > 0
    prev = np.zeros(p)
    for i in range(1, samples + 1):
        idx = np.nonzero(active)[0]
        if idx.size == 0:
            break
        d = i / samples
        hit = ref.sample_depth(depth, uv0[idx] - delta[idx] * d, np.float64) <= d
        lo[idx[hit]], hi[idx[hit]] = prev[idx[hit]], d
        active[idx[hit]] = False
        prev[idx[~hit]] = d
    a, b = lo.copy(), hi.copy()
    for _ in range(bisections):
        mid = 0.5 * (a + b)
        below = ref.sample_depth(depth, uv0 - delta * mid[:, None], np.float64) <= mid
        b, a = np.where(below, mid, b), np.where(below, a, mid)
    d_hit = np.where(hi > lo, 0.5 * (a + b), hi)
    uv = uv0 - delta * d_hit[:, None]
    return {"uv": uv, "depth": d_hit, "covered": np.all((uv >= 0) & (uv <= 1), axis=-1)}


def test_constant_plane():
    # D = c everywhere: the ray uv0 - delta d meets it at depth c, so uv = uv0 - delta c.
    c = 0.37
    depth = np.full((16, 16), c)
    uv0 = np.array([[0.5, 0.5], [0.3, 0.8], [0.9, 0.1]])
    delta = np.array([[0.02, -0.05], [-0.1, 0.03], [0.0, 0.0]])
    vts = np.stack([view_ts(dl) for dl in delta])
    hit = ref.exact_hit(depth, uv0, vts, DS)
    assert hit["covered"].all() and not hit["ill"].any()
    np.testing.assert_allclose(hit["depth"], c, atol=1e-9)
    np.testing.assert_allclose(hit["uv"], uv0 - delta * c, atol=1e-9)


def test_tilted_plane():
    # Texel j holds alpha + beta u_j (u_j = (j + 1/2) / W): between the first and the last
    # texel center D(u) = alpha + beta u exactly. The ray u = u0 - dx d, v = v0 - dy d
    # meets it where d = alpha + beta (u0 - dx d): d = (alpha + beta u0) / (1 + beta dx).
    w = 32
    alpha, beta = 0.1, 0.7
    u = (np.arange(w) + 0.5) / w
    depth = np.tile(alpha + beta * u, (8, 1))
    uv0 = np.array([[0.6, 0.5], [0.4, 0.3], [0.7, 0.55]])
    delta = np.array([[0.2, 0.05], [-0.15, 0.1], [0.05, -0.2]])
    vts = np.stack([view_ts(dl) for dl in delta])
    hit = ref.exact_hit(depth, uv0, vts, DS)
    d = (alpha + beta * uv0[:, 0]) / (1.0 + beta * delta[:, 0])
    assert hit["covered"].all()
    np.testing.assert_allclose(hit["depth"], d, atol=1e-9)
    np.testing.assert_allclose(hit["uv"], uv0 - delta * d[:, None], atol=1e-9)


def test_single_step_edge():
    # Texels 0..31 at depth 0, 32..63 at depth 1: the bilinear wall is the ramp
    # D = (u - u_a) / (u_b - u_a) between the centers u_a = 31.5/64 and u_b = 32.5/64. A
    # ray from u0 > u_b moving to -u (delta_x > 0) meets the floor (d = 1) at u0 - delta_x
    # if that is still beyond u_b; otherwise the ramp, where d (1/64 + delta_x) = u0 - u_a.
    w = 64
    depth = np.zeros((8, w))
    depth[:, w // 2:] = 1.0
    u_a, u_b = 31.5 / w, 32.5 / w
    uv0 = np.array([[0.9, 0.5], [0.6, 0.5], [0.52, 0.5]])
    dx = 0.2
    vts = np.repeat(view_ts((dx, 0.0))[None], 3, axis=0)
    hit = ref.exact_hit(depth, uv0, vts, DS)
    floor = uv0[:, 0] - dx > u_b
    d = np.where(floor, 1.0, (uv0[:, 0] - u_a) / (1.0 / w + dx))
    assert floor.tolist() == [True, False, False]
    np.testing.assert_allclose(hit["depth"], d, atol=1e-9)
    np.testing.assert_allclose(hit["uv"][:, 0], uv0[:, 0] - dx * d, atol=1e-9)
    # a ray moving to +u from the top stays on the top: it is on the surface at depth 0
    top = ref.exact_hit(depth, np.array([[0.3, 0.5]]), view_ts((-dx, 0.0))[None], DS)
    assert top["depth"][0] == 0.0 and top["uv"][0, 0] == pytest.approx(0.3, abs=1e-12)


def saddle():
    # A 2 x 2 map [[0, 1], [1, 0]]: the center cell (u, v in [1/4, 3/4]) is the saddle
    # D = fx + fy - 2 fx fy, fx = 2 (u - 1/4), fy = 2 (v - 1/4).
    return np.array([[0.0, 1.0], [1.0, 0.0]])


def saddle_ray(k: float) -> tuple[np.ndarray, np.ndarray]:
    # From the corner (fx, fy) = (0, 1) (u, v) = (1/4, 3/4) at depth 0 along fx = f,
    # fy = 1 - f, the ray's depth k f: uv moves by (1/2, -1/2) per unit of f, so by
    # (1/(2k), -1/(2k)) per unit of depth: delta = (-1/(2k), 1/(2k)).
    return np.array([[0.25, 0.75]]), view_ts((-0.5 / k, 0.5 / k))[None]


def test_saddle_cell():
    # Along fx = f, fy = 1 - f the saddle is D = 1 - 2f + 2f^2, and k f = D gives
    # 2f^2 - (2 + k) f + 1 = 0: first root f = ((2 + k) - sqrt((2 + k)^2 - 8)) / 4. At k = 2:
    # f = 1 - sqrt(2)/2, depth 2 f, uv = (1/4 + f/2, 3/4 - f/2). A genuine quadratic.
    k = 2.0
    uv0, vts = saddle_ray(k)
    hit = ref.exact_hit(saddle(), uv0, vts, DS)
    f = 1.0 - math.sqrt(2.0) / 2.0
    assert hit["covered"][0] and not hit["ill"][0]
    assert hit["depth"][0] == pytest.approx(k * f, abs=1e-9)
    np.testing.assert_allclose(hit["uv"][0], [0.25 + f / 2, 0.75 - f / 2], atol=1e-9)


def test_tangent_ray_is_flagged():
    # At k = 2 sqrt(2) - 2 the discriminant (2 + k)^2 - 8 is 0: the ray touches the saddle
    # at the double root f = (2 + k) / 4 = sqrt(2)/2 and is tangent there (flagged); a ray
    # slightly steeper (k larger) crosses it transversally, unflagged.
    k = 2.0 * math.sqrt(2.0) - 2.0
    uv0, vts = saddle_ray(k)
    hit = ref.exact_hit(saddle(), uv0, vts, DS)
    assert hit["ill"][0]
    if hit["covered"][0]:
        assert hit["depth"][0] == pytest.approx(k * math.sqrt(2.0) / 2.0, abs=1e-6)
    steeper = ref.exact_hit(saddle(), *saddle_ray(1.0), DS)
    assert steeper["covered"][0] and not steeper["ill"][0]


def test_rays_through_a_side():
    # D = 0.5 everywhere, depth_scale 0.1, S = 1: the surface is z = -0.05 over the patch
    # [-1/2, 1/2]^2. A ray from (-1, 0, -0.02) along (1, 0, -0.03) (unnormalized) is at
    # z = -0.035 at the side x = -1/2, above the surface, and meets it where -0.02 - 0.03 t
    # = -0.05: t = 1, x = 0. A ray from (-1, 0, -0.06) along (1, 0, 0.01) enters the side at
    # z = -0.055, below the surface: its first hit would be the underside, no coverage. A
    # ray that passes beside the patch covers nothing either.
    depth = np.full((8, 8), 0.5)
    origins = np.array([[-1.0, 0.0, -0.02], [-1.0, 0.0, -0.06], [-1.0, 0.8, -0.02]])
    dirs = np.array([[1.0, 0.0, -0.03], [1.0, 0.0, 0.01], [1.0, 0.0, -0.03]])
    hit = ref.surface_hit(depth, origins, dirs, DS)
    assert hit["covered"].tolist() == [True, False, False]
    assert hit["t"][0] == pytest.approx(1.0, abs=1e-9)
    np.testing.assert_allclose(hit["uv"][0], [0.5, 0.5], atol=1e-9)
    assert hit["depth"][0] == pytest.approx(0.5, abs=1e-9)


def test_non_square_patch_extents():
    # A 4 x 8 map (H = 4, W = 8) over a patch 2 wide and 1 high: u = x / 2 + 1/2,
    # v = y + 1/2, and the volume's depth unit is depth_scale * S with S = 2, the long side.
    # Texel j = alpha + beta u_j, so D = alpha + beta u between the centers; a vertical ray
    # down from (x, y, 1) meets z = -0.2 (alpha + beta u) at t = 1 + 0.2 D.
    alpha, beta = 0.2, 0.5
    u = (np.arange(8) + 0.5) / 8
    depth = np.tile(alpha + beta * u, (4, 1))
    origins = np.array([[0.3, -0.2, 1.0], [-0.5, 0.3, 1.0]])
    dirs = np.array([[0.0, 0.0, -1.0], [0.0, 0.0, -1.0]])
    hit = ref.surface_hit(depth, origins, dirs, DS, extent=(2.0, 1.0))
    uv = np.stack([origins[:, 0] / 2 + 0.5, origins[:, 1] + 0.5], axis=-1)
    d = alpha + beta * uv[:, 0]
    assert hit["covered"].all()
    np.testing.assert_allclose(hit["uv"], uv, atol=1e-9)
    np.testing.assert_allclose(hit["depth"], d, atol=1e-9)
    np.testing.assert_allclose(hit["t"], 1.0 + DS * 2.0 * d, atol=1e-9)


@pytest.mark.parametrize("seed, shape", [(0, (12, 12)), (1, (12, 12)), (2, (40, 56))])
def test_agrees_with_a_dense_search_on_random_maps(seed, shape):
    # The dense search's bracket is one 1/8192 depth step, bisected to 1e-15: where the ray
    # crosses the surface transversally and no feature thinner than a step lies before the
    # crossing, both find the same first root; a dense search can only skip a thin
    # crossing (then it is deeper), never find one the walk misses. The 40 x 56 map (a
    # smooth hill plus noise) has whole blocks of cells that the walk skips above their
    # least depth: skipping must not change the answer.
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:shape[0], 0:shape[1]] / max(shape)
    hill = 0.5 + 0.4 * np.cos(4 * xx) * np.cos(3 * yy)
    depth = hill + 0.1 * rng.random(shape) if shape != (12, 12) else rng.random(shape)
    n = 600
    uv0 = rng.uniform(0.05, 0.95, (n, 2))
    elev = np.radians(rng.uniform(20, 80, n))
    az = rng.uniform(0, 2 * np.pi, n)
    vts = np.stack([np.cos(elev) * np.cos(az), np.cos(elev) * np.sin(az), np.sin(elev)], -1)
    exact = ref.exact_hit(depth, uv0, vts, DS)
    dense = dense_hit(depth, uv0, vts, DS)
    assert (exact["covered"] != dense["covered"]).sum() <= 2
    both = exact["covered"] & dense["covered"]
    err = np.hypot(*((exact["uv"] - dense["uv"])[both] * shape[::-1]).T)  # texels
    assert (err < 1e-9).mean() >= 0.99
    assert (exact["depth"][both] <= dense["depth"][both] + 1e-9).all()


def test_equals_an_all_cells_solver_on_random_views_with_side_entries():
    # Every ray against every cell (tests/bilinear_cells.py: the smallest root inside its
    # cell, front-facing for coverage) is the first hit by definition, with no walk to get
    # wrong. Random maps (noise and 0/1 steps, 2 to 19 texels), depth scales up to 0.4 and
    # views down to 2 degrees, so many rays enter the volume through a side, above or
    # below the surface: the walk must cover the same pixels and find the same t.
    rng = np.random.default_rng(42)
    compared = 0
    for trial in range(12):
        n = int(rng.integers(2, 20))
        depth = rng.random((n, n)).astype(np.float32)
        if trial % 3 == 0:
            depth = np.round(depth)
        ds = float(rng.uniform(0.02, 0.4))
        cam = View("v", elevation=float(rng.uniform(2, 89)), azimuth=float(rng.uniform(0, 360)),
                   distance=float(rng.uniform(1.2, 3)), fov=40.0, width=32,
                   height=32).camera()
        brute = exact_bilinear_hits(depth, ds, cam)
        o, d = cam.primary_rays()
        hit = ref.surface_hit(depth, o, d, ds)
        assert np.array_equal(hit["covered"], brute["coverage"]), trial
        both = hit["covered"]
        compared += int(both.sum())
        assert np.abs(hit["t"] - brute["t"])[both].max(initial=0.0) < 1e-9, trial
    assert compared > 3000
