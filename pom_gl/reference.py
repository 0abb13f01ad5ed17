"""A numpy twin of the frame and of ``shaders/march.glsl``, for tests.

Same conventions and, where it matters, the same float32 arithmetic in the same order as
the shader, so a GL method and its reference agree to rounding, pixel by pixel:

* :func:`sample_depth` is the surface function ``D(uv)``: bilinear on texel centers with
  clamp to edge, what ``textureLod(tex, uv, 0)`` returns for a LINEAR, CLAMP_TO_EDGE
  texture (texel ``[i, j]`` centered at ``((j + .5)/W, (i + .5)/H)``).
* :func:`entry_points` casts the pixel-center rays of a view/projection pair onto the
  reference plane z = 0: the entry UV and the unit tangent-space direction toward the eye.
* :func:`march` runs the linear search (samples at depth ``i / n``, the entry fetched) and
  the refinement of ``steep``, ``pom``, ``relief``, ``secant`` or ``contact``; it returns
  the visible UV, the ray depth, the fetch count and whether the UV stayed in [0, 1]^2.
* :func:`surface_hit` is the exact first hit of a ray with the surface function, float64:
  the ray clipped to the volume's box, the cells it crosses walked in order (a 2-D DDA), the
  root of a quadratic per cell, the volume's sides and the open surface's underside
  included; :func:`exact_hit` asks it for rays entering at the reference plane. What every
  method converges to, and the meter of the truth's own error.
* :func:`exact_shadow` is the exact hard-shadow test of a visible point: the light ray
  against every cell's bilinear patch it crosses (a 2-D DDA, a quadratic per cell),
  float64: what ``shaders/shadow_exact.glsl`` computes and every shadow march converges to.

All per-pixel arrays are flat or (H, W); UVs (..., 2).
"""

from __future__ import annotations

import numpy as np

from pom_gl.patch import patch_extent, to_method

F32 = np.float32


def sample_depth(depth: np.ndarray, uv: np.ndarray, dtype=np.float32) -> np.ndarray:
    """``D(uv)``: bilinear on texel centers, clamp to edge. uv (..., 2) -> (...)."""
    depth = np.asarray(depth, dtype=dtype)
    h, w = depth.shape
    uv = np.asarray(uv, dtype=dtype)
    x = uv[..., 0] * dtype(w) - dtype(0.5)
    y = uv[..., 1] * dtype(h) - dtype(0.5)
    x0 = np.floor(x)
    y0 = np.floor(y)
    fx = (x - x0).astype(dtype)
    fy = (y - y0).astype(dtype)
    j0 = np.clip(x0.astype(np.int64), 0, w - 1)
    j1 = np.clip(x0.astype(np.int64) + 1, 0, w - 1)
    i0 = np.clip(y0.astype(np.int64), 0, h - 1)
    i1 = np.clip(y0.astype(np.int64) + 1, 0, h - 1)
    top = depth[i0, j0] + fx * (depth[i0, j1] - depth[i0, j0])
    bot = depth[i1, j0] + fx * (depth[i1, j1] - depth[i1, j0])
    return (top + fy * (bot - top)).astype(dtype)


def _pixel_rays(view: np.ndarray, proj: np.ndarray, eye: np.ndarray, width: int,
                height: int) -> np.ndarray:
    """Unit world directions (H, W, 3) float64 of the pixel-center rays, from the eye."""
    eye = np.asarray(eye, dtype=np.float64)
    inv = np.linalg.inv(np.asarray(proj, dtype=np.float64) @ np.asarray(view, dtype=np.float64))
    xs = (np.arange(width) + 0.5) / width * 2.0 - 1.0
    ys = 1.0 - (np.arange(height) + 0.5) / height * 2.0
    ndc = np.stack(np.broadcast_arrays(xs[None, :], ys[:, None], np.ones((height, width)),
                                       np.ones((height, width))), axis=-1)
    far = ndc @ inv.T
    far = far[..., :3] / far[..., 3:4]
    d = far - eye
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def entry_points(view: np.ndarray, proj: np.ndarray, eye: np.ndarray, width: int,
                 height: int, patch_size: float = 1.0,
                 map_shape: tuple[int, int] | None = None):
    """Pixel-center rays onto z = 0. Returns ``(uv0, view_ts, inside)``.

    uv0 (H, W, 2) and view_ts (H, W, 3) float64 (unit, toward the eye, in the method's
    tangent space: :func:`pom_gl.patch.to_method`), row 0 at the top; ``inside`` (H, W)
    bool: the ray meets z = 0 inside the patch from above. ``map_shape`` (H, W) of the map
    sets the patch's aspect (``patch_size`` its long side); None: a square patch.
    """
    shape = (1, 1) if map_shape is None else map_shape
    eye = np.asarray(eye, dtype=np.float64)
    d = _pixel_rays(view, proj, eye, width, height)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = -eye[2] / d[..., 2]
    p = eye + d * s[..., None]
    uv0 = p[..., :2] / np.asarray(patch_extent(patch_size, shape)) + 0.5
    inside = (s > 0) & np.all((uv0 >= 0) & (uv0 <= 1), axis=-1) & (eye[2] > 0)
    uv0 = np.where(inside[..., None], uv0, 0.5)
    return uv0, to_method(-d, shape), inside


def volume_entry_points(view: np.ndarray, proj: np.ndarray, eye: np.ndarray, width: int,
                        height: int, depth_scale: float, max_depth: float,
                        patch_size: float = 1.0, map_shape: tuple[int, int] | None = None):
    """Pixel-center rays into the height volume's box (the volume mode; its sides are
    ``pom_gl.renderer.volume_sides``): the top z = 0 and the four sides down to
    ``z = -depth_scale * S * max_depth``. Returns ``(uv0, view_ts, entry_depth, inside)``.

    uv0 (H, W, 2) float64: where the ray is at depth 0 (on the top face: its entry; through
    a side: outside the patch, ``uv_entry + delta * entry_depth`` in float32 as the frame
    computes it); view_ts (H, W, 3) unit, toward the eye, in the method's tangent space
    (``map_shape`` as in :func:`entry_points`); entry_depth (H, W): 0 on the top,
    the side's entry depth d0 > 0; ``inside`` (H, W) bool: the ray enters the box from
    outside through the top or a side, going down (not through the bottom).
    """
    uv_top, view_ts, top = entry_points(view, proj, eye, width, height, patch_size, map_shape)
    eye = np.asarray(eye, dtype=np.float64)
    d = _pixel_rays(view, proj, eye, width, height).reshape(-1, 3)
    extent = np.asarray(patch_extent(patch_size, (1, 1) if map_shape is None else map_shape))
    hx, hy = 0.5 * extent
    z_lo = -depth_scale * patch_size * max_depth
    lo = np.array([-hx, -hy, z_lo])
    hi = np.array([hx, hy, 0.0])
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (lo - eye) / d
        t2 = (hi - eye) / d
    t_near = np.where(np.isnan(t1), -np.inf, np.minimum(t1, t2))
    t_far = np.where(np.isnan(t1), np.inf, np.maximum(t1, t2))
    t_in = t_near.max(axis=1)
    face = t_near.argmax(axis=1)
    hits = (t_in <= t_far.min(axis=1)) & (t_in > 0) & (d[:, 2] < 0)
    p = eye + d * t_in[:, None]
    side = hits & (face < 2)
    if not depth_scale * max_depth > 0:
        side[:] = False
    d0 = np.where(side, -p[:, 2] / (depth_scale * patch_size), 0.0).clip(0.0, 1.0)
    side &= d0 > 0
    uv_e = p[:, :2] / extent + 0.5
    rows = np.nonzero(side)[0]
    uv_e[rows, face[rows]] = (d[rows, face[rows]] < 0).astype(np.float64)  # the edge exactly
    v32 = view_ts.reshape(-1, 3).astype(F32)
    delta = (v32[:, :2] / v32[:, 2:3] * F32(depth_scale)).astype(F32)
    uv_side = (uv_e.astype(F32) + delta * d0.astype(F32)[:, None]).astype(F32)
    shape = (height, width)
    uv0 = np.where(side[:, None], uv_side.astype(np.float64), uv_top.reshape(-1, 2))
    inside = top.reshape(-1) | side
    return (uv0.reshape(*shape, 2), view_ts, np.where(side, d0, 0.0).reshape(shape),
            inside.reshape(shape))


def _as_f32(uv0, view_ts, depth_scale):
    uv0 = np.asarray(uv0, dtype=F32).reshape(-1, 2)
    v = np.asarray(view_ts, dtype=F32).reshape(-1, 3)
    delta = (v[:, :2] / v[:, 2:3] * F32(depth_scale)).astype(F32)
    return uv0, delta


def linear_search(depth: np.ndarray, uv0: np.ndarray, delta: np.ndarray, n: int,
                  start_at_min: bool = True, entry_depth: np.ndarray | None = None) -> dict:
    """march.glsl ``linearSearch`` for flat arrays uv0 (P, 2), delta (P, 2) float32.

    With the shader's early exits: the search starts at ``i0 = max(0, floor(dmin n) - 1)``
    (``dmin``: the map's minimum depth), and a constant map fetches nothing;
    ``start_at_min=False`` runs the full search from the entry point (for comparison).
    ``entry_depth`` (P,): rays with d0 > 0 entered through a side of the volume's box and
    are searched as ``linearSearchFrom`` does (:func:`_side_search`).
    Returns d_above, h_above, d_below, h_below (P,) float32 and fetches (P,) int.
    """
    if entry_depth is not None:
        d0 = np.asarray(entry_depth, dtype=F32).reshape(-1)
        side = d0 > 0
        if side.any():
            out = linear_search(depth, uv0, delta, n, start_at_min)
            part = _side_search(depth, uv0[side], delta[side], n, d0[side])
            for k, v in part.items():
                out[k][side] = v
            return out
    p = uv0.shape[0]
    depth = np.asarray(depth, dtype=F32)
    dmin, dmax = F32(depth.min()), F32(depth.max())
    fn = F32(n)
    if not start_at_min:
        dmin = F32(0)
    if dmax <= dmin and start_at_min:  # constant map: the bracket is known
        return _constant_bracket(dmin, n, p)
    i0 = max(0, int(np.floor(dmin * fn)) - 1) if dmin > 0 else 0
    d0 = F32(i0) / fn
    h = sample_depth(depth, uv0 if i0 == 0 else uv0 - delta * d0)
    fetches = np.ones(p, dtype=np.int64)
    d_above = np.full(p, d0, F32)
    h_above = h.copy()
    d_below = np.full(p, d0, F32)
    h_below = h.copy()
    active = ~(h <= d0)
    d_prev = np.full(p, d0, F32)
    h_prev = h.copy()
    for i in range(i0 + 1, n + 1):
        if not active.any():
            break
        idx = np.nonzero(active)[0]
        d = F32(i) / F32(n)
        hi = sample_depth(depth, uv0[idx] - delta[idx] * d)
        fetches[idx] += 1
        hit = hi <= d
        hidx = idx[hit]
        d_above[hidx] = d_prev[hidx]
        h_above[hidx] = h_prev[hidx]
        d_below[hidx] = d
        h_below[hidx] = hi[hit]
        active[hidx] = False
        midx = idx[~hit]
        d_prev[midx] = d
        h_prev[midx] = hi[~hit]
    return {"d_above": d_above, "h_above": h_above, "d_below": d_below,
            "h_below": h_below, "fetches": fetches}


def _constant_bracket(dmin: np.float32, n: int, p: int) -> dict:
    """:func:`linear_search` on a constant map of depth ``dmin``, as the shader's early exit
    answers it without a fetch: the first layer i / n at or below it, for ``p`` rays."""
    fn = F32(n)
    i = int(min(max(np.ceil(dmin * fn), 0), n))
    if i > 0 and dmin <= F32(i - 1) / fn:
        i -= 1
    if i < n and not dmin <= F32(i) / fn:
        i += 1
    full = np.full(p, dmin, F32)
    return {"d_above": np.full(p, F32(i - 1) / fn if i > 0 else F32(0), F32),
            "h_above": full, "d_below": np.full(p, F32(i) / fn, F32),
            "h_below": full.copy(), "fetches": np.zeros(p, dtype=np.int64)}


def _side_search(depth: np.ndarray, uv0: np.ndarray, delta: np.ndarray, n: int,
                 d0: np.ndarray) -> dict:
    """march.glsl ``linearSearchFrom`` for rays entering at depth d0 > 0 (P,) float32: the
    entry sample at d0 (or the grid sample i0 where that is deeper), then every sample
    i / n deeper than it. Returns what :func:`linear_search` does."""
    depth = np.asarray(depth, dtype=F32)
    fn = F32(n)
    dmin = F32(depth.min())
    i0 = max(0, int(np.floor(dmin * fn)) - 1) if dmin > 0 else 0
    d_prev = d0.astype(F32).copy()
    i_first = np.floor((d0 * fn).astype(F32)).astype(np.int64) + 1
    grid = F32(i0) / fn > d0
    d_prev[grid] = F32(i0) / fn
    i_first[grid] = i0 + 1
    h = sample_depth(depth, (uv0 - delta * d_prev[:, None]).astype(F32))
    p = uv0.shape[0]
    fetches = np.ones(p, dtype=np.int64)
    d_above, h_above = d_prev.copy(), h.copy()
    d_below, h_below = d_prev.copy(), h.copy()
    active = ~(h <= d_prev)
    h_prev = h.copy()
    for i in range(int(i_first.min(initial=n + 1)), n + 1):
        idx = np.nonzero(active & (i_first <= i))[0]
        if not active.any():
            break
        d = F32(i) / fn
        hi = sample_depth(depth, uv0[idx] - delta[idx] * d)
        fetches[idx] += 1
        hit = hi <= d
        hidx = idx[hit]
        d_above[hidx], h_above[hidx] = d_prev[hidx], h_prev[hidx]
        d_below[hidx], h_below[hidx] = d, hi[hit]
        active[hidx] = False
        midx = idx[~hit]
        d_prev[midx], h_prev[midx] = d, hi[~hit]
    left = np.nonzero(active)[0]  # no hit: both ends at the last sample
    d_above[left], h_above[left] = d_prev[left], h_prev[left]
    d_below[left], h_below[left] = d_prev[left], h_prev[left]
    return {"d_above": d_above, "h_above": h_above, "d_below": d_below,
            "h_below": h_below, "fetches": fetches}


def _segment(dA, hA, dB, hB):
    fA = (hA - dA).astype(F32)
    fB = (hB - dB).astype(F32)
    denom = (fA - fB).astype(F32)
    ok = denom > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        w = np.where(ok, fA / np.where(ok, denom, F32(1)), F32(0)).astype(F32)
    return np.where(ok, dA + w * (dB - dA), dB).astype(F32)


def _relief(depth: np.ndarray, uv0f: np.ndarray, delta: np.ndarray, dA: np.ndarray,
            hA: np.ndarray, dB: np.ndarray, hB: np.ndarray, bracket: np.ndarray,
            fetches: np.ndarray, refine: int) -> np.ndarray:
    """relief's ``refine`` binary steps inside the bracket [dA, dB] (one fetch each,
    counted into ``fetches``); the midpoint of the last interval, or dB without a bracket."""
    lo, hi = dA.copy(), dB.copy()
    idx = np.nonzero(bracket)[0]
    for _ in range(refine):
        mid = (F32(0.5) * (lo[idx] + hi[idx])).astype(F32)
        h = sample_depth(depth, uv0f[idx] - delta[idx] * mid[:, None])
        fetches[idx] += 1
        below = h <= mid
        hi[idx[below]] = mid[below]
        lo[idx[~below]] = mid[~below]
    return np.where(bracket, F32(0.5) * (lo + hi), dB).astype(F32)


def _secant(depth: np.ndarray, uv0f: np.ndarray, delta: np.ndarray, dA: np.ndarray,
            hA: np.ndarray, dB: np.ndarray, hB: np.ndarray, bracket: np.ndarray,
            fetches: np.ndarray, refine: int) -> np.ndarray:
    """``refine`` secant steps inside the bracket (one fetch each, counted into
    ``fetches``), stopping where the bracket degenerates; the last secant root, or dB."""
    a, fa = dA.copy(), (hA - dA).astype(F32)
    b, fb = dB.copy(), (hB - dB).astype(F32)
    active = bracket.copy()
    for _ in range(refine):
        denom = (fa - fb).astype(F32)
        active &= denom > 0
        idx = np.nonzero(active)[0]
        if idx.size == 0:
            break
        ds = (a[idx] + fa[idx] / denom[idx] * (b[idx] - a[idx])).astype(F32)
        fs = (sample_depth(depth, uv0f[idx] - delta[idx] * ds[:, None]) - ds).astype(F32)
        fetches[idx] += 1
        up = fs > 0
        a[idx[up]], fa[idx[up]] = ds[up], fs[up]
        b[idx[~up]], fb[idx[~up]] = ds[~up], fs[~up]
    denom = (fa - fb).astype(F32)
    ok = denom > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        root = (a + fa / np.where(ok, denom, F32(1)) * (b - a)).astype(F32)
    return np.where(bracket, np.where(ok, root, b), dB).astype(F32)


def _contact(depth: np.ndarray, uv0f: np.ndarray, delta: np.ndarray, dA: np.ndarray,
             hA: np.ndarray, dB: np.ndarray, hB: np.ndarray, bracket: np.ndarray,
             fetches: np.ndarray, refine: int) -> np.ndarray:
    """contact's second pass: ``refine`` even steps across the bracket (one fetch
    each, counted into ``fetches``), then POM's segment intersection on the sub-step that
    crosses; dB without a bracket."""
    step = ((dB - dA) / F32(refine)).astype(F32)
    sA, sHA, sB, sHB = dA.copy(), hA.copy(), dB.copy(), hB.copy()
    d_prev, h_prev = dA.copy(), hA.copy()
    active = bracket.copy()
    for j in range(1, refine + 1):
        idx = np.nonzero(active)[0]
        if idx.size == 0:
            break
        dj = (dA[idx] + F32(j) * step[idx]).astype(F32)
        hj = sample_depth(depth, uv0f[idx] - delta[idx] * dj[:, None])
        fetches[idx] += 1
        hit = hj <= dj
        hidx = idx[hit]
        sA[hidx], sHA[hidx] = d_prev[hidx], h_prev[hidx]
        sB[hidx], sHB[hidx] = dj[hit], hj[hit]
        active[hidx] = False
        midx = idx[~hit]
        d_prev[midx], h_prev[midx] = dj[~hit], hj[~hit]
    return np.where(bracket, _segment(sA, sHA, sB, sHB), dB).astype(F32)


def march(depth: np.ndarray, uv0: np.ndarray, view_ts: np.ndarray, depth_scale: float,
          method: str, steps: int, refine: int = 0,
          entry_depth: np.ndarray | None = None) -> dict:
    """The view march of a built-in searching method, as in march.glsl.

    ``method``: ``steep``, ``pom`` (fixed ``steps``), ``relief`` (``refine`` binary steps),
    ``secant`` (``refine`` secant steps) or ``contact`` (``refine`` second-pass steps).
    uv0 (..., 2), view_ts (..., 3); ``entry_depth`` (...) the depth where each ray enters
    the volume's box (:func:`volume_entry_points`; None: 0, the top face). Returns uv
    (..., 2), depth (...), fetches (...), covered (...) (the final UV in [0, 1]^2 and, for a
    side entry, a hit deeper than the entry: the frame discards the rest), all float32 /
    int / bool.
    """
    shape = np.shape(uv0)[:-1]
    depth = np.asarray(depth, dtype=F32)
    uv0f, delta = _as_f32(uv0, view_ts, depth_scale)
    d0 = None if entry_depth is None else np.asarray(entry_depth, dtype=F32).reshape(-1)
    r = linear_search(depth, uv0f, delta, steps, entry_depth=d0)
    dA, hA, dB, hB, fetches = (r[k] for k in ("d_above", "h_above", "d_below", "h_below",
                                              "fetches"))
    bracket = dB > dA
    if method == "steep":
        d = dB
    elif method == "pom":
        d = _segment(dA, hA, dB, hB)
    elif method == "relief":
        d = _relief(depth, uv0f, delta, dA, hA, dB, hB, bracket, fetches, refine)
    elif method == "secant":
        d = _secant(depth, uv0f, delta, dA, hA, dB, hB, bracket, fetches, refine)
    elif method == "contact":
        d = _contact(depth, uv0f, delta, dA, hA, dB, hB, bracket, fetches, refine)
    else:
        raise ValueError(f"no numpy reference for method {method!r}")
    uv = (uv0f - delta * d[:, None]).astype(F32)
    covered = np.all((uv >= 0) & (uv <= 1), axis=-1)
    if d0 is not None:
        covered &= ~(d0 > 0) | (d > d0)  # a side entry under the surface: the underside
    return {"uv": uv.reshape(*shape, 2), "depth": d.reshape(shape),
            "fetches": fetches.reshape(shape), "covered": covered.reshape(shape)}


def _cell_corners(pad: np.ndarray, ci: np.ndarray, cj: np.ndarray) -> tuple:
    """(c00, c10, c01, c11) of cells [ci, cj] (c_xy at texel [ci - 1 + y, cj - 1 + x],
    clamped): ``pad`` is the map padded by one texel at the edges."""
    return (pad[ci, cj], pad[ci, cj + 1], pad[ci + 1, cj], pad[ci + 1, cj + 1])


def _shadow_ray_start(pad: np.ndarray, uv: np.ndarray, lts: np.ndarray, depth_scale: float,
                      point_depth: np.ndarray | None) -> tuple:
    """(p0, step, inv, sgn, cell, top, end) of :func:`exact_shadow`'s rays, one row per
    point: the start in cell coordinates (P, 2), the cells crossed per unit of climbed depth
    (P, 2), its inverse and sign, the start cell (P, 2) int64 (a point on a cell edge takes
    the cell ahead), the start depth ``d0`` (P,) and the depth climbed when the ray reaches
    the reference plane or leaves the patch (P,). ``pad`` is the map padded by one texel."""
    h, w = pad.shape[0] - 2, pad.shape[1] - 2
    size = np.array([w, h], np.float64)
    p0 = uv * size + 0.5                                 # cell coordinates
    step = lts[:, :2] / lts[:, 2:3] * depth_scale * size  # cells per unit of climbed depth
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.where(step != 0, 1.0 / step, np.inf)
    sgn = np.sign(step)
    lo, hi = 0.5, size + 0.5                              # the patch [0, 1]^2 in cells
    # the depth climbed when the ray leaves the patch, per axis
    with np.errstate(invalid="ignore"):
        t_edge = np.where(step > 0, (hi - p0) * inv, np.where(step < 0, (lo - p0) * inv,
                                                                  np.inf))
    # the start cell: the one the ray goes into (a point on a cell edge takes the cell ahead)
    start = p0 + sgn * 1e-9
    cell = np.floor(start).astype(np.int64)
    cell = np.clip(cell, 0, np.array([w, h]))
    c00, c10, c01, c11 = _cell_corners(pad, cell[:, 1], cell[:, 0])
    f0 = p0 - cell
    d_surf = (c00 + (c10 - c00) * f0[:, 0] + (c01 - c00) * f0[:, 1]
              + (c00 - c10 - c01 + c11) * f0[:, 0] * f0[:, 1])
    top = d_surf if point_depth is None else np.minimum(
        np.asarray(point_depth, np.float64).reshape(-1), d_surf)
    end = np.minimum(np.maximum(top, 0.0), np.min(t_edge, axis=1))
    return p0, step, inv, sgn, cell, top, end


def _shadow_cell_max(pad: np.ndarray, idx: np.ndarray, cell: np.ndarray, p0: np.ndarray,
                     step: np.ndarray, inv: np.ndarray, top: np.ndarray, tau: np.ndarray,
                     end: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(best, t1, t_out) for the rays ``idx`` in their current cells: the maximum of the
    quadratic ``g`` over the climb [tau, t1] inside the cell (its ends or its vertex), the
    depth climbed at the cell's exit (or ``end``), and per axis the depth climbed at the
    cell's far side (inf where the ray does not move along it)."""
    h, w = pad.shape[0] - 2, pad.shape[1] - 2
    ci, cj = cell[idx, 1], cell[idx, 0]
    a, b, c, e = _cell_corners(pad, np.clip(ci, 0, h), np.clip(cj, 0, w))
    bx, by, bxy = b - a, c - a, a - b - c + e
    # the cell's far sides in the direction of travel: the depth climbed there
    far = cell[idx] + (step[idx] > 0)
    with np.errstate(invalid="ignore"):
        t_out = np.where(step[idx] != 0, (far - p0[idx]) * inv[idx], np.inf)
    t1 = np.minimum(np.min(t_out, axis=1), end[idx])
    t1 = np.maximum(t1, tau[idx])
    t0 = tau[idx]
    fa = p0[idx] + step[idx] * t0[:, None] - cell[idx]
    dx, dy = step[idx, 0], step[idx, 1]
    # g(t0 + s) = g0 + g1 s + g2 s^2 with D(fa + dir s) bilinear
    g0 = (top[idx] - t0) - (a + bx * fa[:, 0] + by * fa[:, 1] + bxy * fa[:, 0] * fa[:, 1])
    g1 = -1.0 - (bx * dx + by * dy + bxy * (fa[:, 0] * dy + fa[:, 1] * dx))
    g2 = -bxy * dx * dy
    length = t1 - t0
    g_end = g0 + length * (g1 + g2 * length)
    best = np.maximum(g0, g_end)
    with np.errstate(divide="ignore", invalid="ignore"):
        s_v = np.where(g2 < 0, -g1 / (2.0 * g2), -1.0)
    inner = (s_v > 0) & (s_v < length)
    best = np.where(inner, np.maximum(best, g0 + s_v * (g1 + g2 * s_v)), best)
    return best, t1, t_out


def _shadow_skip(idx: np.ndarray, cell: np.ndarray, p0: np.ndarray, step: np.ndarray,
                 sgn: np.ndarray, tau: np.ndarray, end: np.ndarray, active: np.ndarray,
                 size: tuple[int, int]) -> None:
    """:func:`exact_shadow`'s rays ``idx``, above the least depth of their block of
    BLOCK x BLOCK cells (and rising, so above it all the way through): on to where they leave
    the block (or ``end``), in place; nothing in the block can block them."""
    far = (cell[idx] // BLOCK + (step[idx] > 0)) * BLOCK
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        t_exit = np.where(step[idx] != 0, (far - p0[idx]) / step[idx], np.inf)
    t1 = np.maximum(np.minimum(t_exit.min(axis=1), end[idx]), tau[idx])
    active[idx[t1 >= end[idx]]] = False
    tau[idx] = t1
    p = p0[idx] + step[idx] * t1[:, None] + sgn[idx] * 1e-9
    cell[idx] = np.clip(np.floor(p).astype(np.int64), 0, np.array(size))


def exact_shadow(depth: np.ndarray, uv: np.ndarray, light_ts: np.ndarray,
                 depth_scale: float, point_depth: np.ndarray | None = None,
                 tolerance: float = 1e-9) -> np.ndarray:
    """Exact hard-shadow test on the surface function, float64: is the light ray blocked?

    The ray starts at the visible point (uv, d0) with ``d0 = min(point_depth, D(uv))``
    (``point_depth`` None: ``D(uv)``, the point on the surface; a point given below the
    surface is lifted onto it) and climbs toward the light, ``lightTS`` (unit, z > 0, one
    per point or one for all), to the reference plane: after climbing ``tau`` depth units it
    is at ``uv + lightTS.xy / lightTS.z * depth_scale * tau`` at depth ``d0 - tau``. It is
    blocked where the surface lies above it, ``g(tau) = (d0 - tau) - D > tolerance`` for
    some tau in (0, d0], inside the patch (the surface ends at the patch's edges: a ray that
    leaves the patch is lit from there on).

    Exact, not sampled: a 2-D DDA visits every cell (bilinear patch between texel centers,
    clamp to edge) the ray's footprint crosses, and in each cell g is a quadratic in tau,
    whose maximum over the cell's interval (its ends or its vertex) decides. So a surface
    facing away from the light (g rises from 0) is shadowed, a flat map is lit, and a
    blocker is found however thin. uv (..., 2); returns (...) bool, True = shadowed.
    """
    d = np.asarray(depth, dtype=np.float64)
    h, w = d.shape
    pad = np.pad(d, 1, mode="edge")
    shape = np.shape(uv)[:-1]
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    n = uv.shape[0]
    lts = np.broadcast_to(np.asarray(light_ts, dtype=np.float64), (*shape, 3)).reshape(-1, 3)
    if not np.all(lts[:, 2] > 0):
        raise ValueError("exact_shadow: the light must be above the horizon (lightTS.z > 0)")
    p0, step, inv, sgn, cell, top, end = _shadow_ray_start(pad, uv, lts, depth_scale,
                                                           point_depth)
    shadowed = np.zeros(n, dtype=bool)
    tau = np.zeros(n)
    active = end > 0
    bmin = _block_min(pad)
    while active.any():
        idx = np.nonzero(active)[0]
        blk = cell[idx] // BLOCK
        above = top[idx] - tau[idx] < bmin[blk[:, 1], blk[:, 0]] - 1e-9
        if above.any():  # the rising ray is above the whole block: on to its far side
            _shadow_skip(idx[above], cell, p0, step, sgn, tau, end, active, (w, h))
            idx = idx[~above]
            if idx.size == 0:
                continue
        best, t1, t_out = _shadow_cell_max(pad, idx, cell, p0, step, inv, top, tau, end)
        # the start point itself (g0 <= 0 there) is not a blocker: only tau > 0 counts
        hit = best > tolerance
        shadowed[idx[hit]] = True
        done = hit | (t1 >= end[idx])
        # step into the next cell: along the axis (or both) whose side comes first
        move = (t_out <= t1[:, None]) & (step[idx] != 0)
        cell[idx] += (move * sgn[idx]).astype(np.int64)
        tau[idx] = t1
        active[idx[done]] = False
    return shadowed.reshape(shape)


# -- the exact first hit: a ray against the bilinear surface, cell by cell --------------------

ILL_TOLERANCE = 1e-7  # depth units: a ray whose gap to a cell's surface has a minimum this
#                       close to 0 inside the cell is tangent to it (ill-conditioned)


def _surface_rays(depth: np.ndarray, origins: np.ndarray, dirs: np.ndarray,
                  depth_scale: float, extent: tuple[float, float]) -> tuple:
    """The rays in cell coordinates: ``(a, b)`` (P, 3) with the ray at ``a + b t`` (x, y in
    cells, the map's texel ``[i, j]`` centered at (j + 1, i + 1), so the patch is
    [0.5, W + 0.5] x [0.5, H + 0.5]; z the depth, in units of ``depth_scale * S``, S the long
    side), for world rays ``origins + t dirs`` over the patch of ``extent`` (Sx, Sy)."""
    h, w = depth.shape
    sx, sy = (float(e) for e in extent)
    k = depth_scale * max(sx, sy)
    scale = np.array([w / sx, h / sy, -1.0 / k])
    shift = np.array([0.5 * w + 0.5, 0.5 * h + 0.5, 0.0])
    return origins * scale + shift, dirs * scale


def _volume_span(a: np.ndarray, b: np.ndarray, lo: np.ndarray,
                 hi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t_in, t_out, side) of rays ``a + b t`` (cell coordinates) in the boxes [lo, hi]
    ((3,) or (P, 3): x, y, depth), from t >= 0; t_in > t_out where a ray misses its box.
    ``side``: the ray enters through one of the box's four sides or rises through its bottom
    (not through the top, where it is above the surface)."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        t1 = (lo - a) / b
        t2 = (hi - a) / b
    still = b == 0
    inside = (a >= lo) & (a <= hi)
    t_near = np.where(still, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
    t_far = np.where(still, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
    face = np.argmax(t_near, axis=1)
    t_in = np.maximum(t_near.max(axis=1), 0.0)
    t_out = t_far.min(axis=1)
    from_below = (face == 2) & (b[:, 2] < 0)  # rising through the deepest level
    side = ((face < 2) | from_below) & (t_near.max(axis=1) >= 0)
    return t_in, t_out, side


def _cell_gap(pad: np.ndarray, cell: np.ndarray, a: np.ndarray, b: np.ndarray,
              t0: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(g0, g1, g2): the gap ``D - depth`` between the surface of ``cell`` (P, 2) (x, y,
    in the padded map) and the rays ``a + b t`` (P, 3) as ``g0 + g1 s + g2 s^2``, s = t - t0:
    positive while the ray is above the surface."""
    c00, c10, c01, c11 = _cell_corners(pad, cell[:, 1], cell[:, 0])
    bx, by, bxy = c10 - c00, c01 - c00, c00 - c10 - c01 + c11
    f = a[:, :2] + b[:, :2] * t0[:, None] - cell
    fx, fy = f[:, 0], f[:, 1]
    dx, dy = b[:, 0], b[:, 1]
    g0 = c00 + bx * fx + by * fy + bxy * fx * fy - (a[:, 2] + b[:, 2] * t0)
    g1 = bx * dx + by * dy + bxy * (fx * dy + fy * dx) - b[:, 2]
    return g0, g1, bxy * dx * dy


def _monotone_root(g0, g1, g2, lo, hi):
    """The root of ``g0 + g1 s + g2 s^2`` in [lo, hi], where g is monotone with g(lo) > 0 >=
    g(hi): the numerically stable quadratic formula (the root nearer the bracket), then two
    Newton steps kept inside the bracket. Handles g2 = 0 (a line) and a double root."""
    disc = np.maximum(g1 * g1 - 4.0 * g2 * g0, 0.0)
    q = -0.5 * (g1 + np.where(g1 >= 0, 1.0, -1.0) * np.sqrt(disc))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        r1 = np.where(g2 != 0, q / g2, np.nan)
        r2 = np.where(q != 0, g0 / q, np.nan)
    mid = 0.5 * (lo + hi)
    pick = np.where(np.abs(np.nan_to_num(r1, nan=np.inf) - mid)
                    < np.abs(np.nan_to_num(r2, nan=np.inf) - mid), r1, r2)
    s = np.clip(np.where(np.isfinite(pick), pick, mid), lo, hi)
    for _ in range(2):
        g = g0 + s * (g1 + g2 * s)
        slope = g1 + 2.0 * g2 * s
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            step = np.where(slope != 0, g / slope, 0.0)
        s = np.clip(s - step, lo, hi)
    return s


def _first_root(g0, g1, g2, length, tolerance):
    """(hit, s, tangent) of one cell per ray: the first s in [0, length] where the gap
    ``g0 + g1 s + g2 s^2`` (g0 > 0) reaches 0, and whether the gap has a minimum inside the
    cell within ``tolerance`` of 0 (the ray tangent to the cell: ill-conditioned)."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        s_v = np.where(g2 != 0, -g1 / (2.0 * g2), -1.0)
    inner = (s_v > 0) & (s_v < length)
    e1 = np.where(inner, s_v, length)
    g_e1 = g0 + e1 * (g1 + g2 * e1)
    g_end = g0 + length * (g1 + g2 * length)
    first = g_e1 <= 0
    second = ~first & inner & (g_end <= 0)
    hit = first | second
    lo = np.where(first, 0.0, e1)
    hi = np.where(first, e1, length)
    s = np.where(hit, _monotone_root(g0, g1, g2, lo, hi), 0.0)
    tangent = inner & (g2 > 0) & (np.abs(g_e1) <= tolerance)
    return hit, s, tangent


def surface_hit(depth: np.ndarray, origins: np.ndarray, dirs: np.ndarray,
                depth_scale: float, extent: tuple[float, float] = (1.0, 1.0),
                tolerance: float = ILL_TOLERANCE) -> dict:
    """The exact first hit of world rays ``origins + t dirs`` (t >= 0) with the surface
    ``(x, y, -depth_scale * S * D(u, v))`` over the patch of ``extent`` (Sx, Sy), S the long
    side, ``u = x / Sx + 1/2``, ``v = y / Sy + 1/2``; float64.

    Exact, not sampled: the ray is clipped to the volume's box (the patch, between the map's
    least and greatest depth), then a 2-D DDA visits the cells it crosses in order (the
    bilinear patch between four texel centers, clamp to edge) and in each solves the gap
    ``D - depth``, a quadratic in t, for its first root (:func:`_first_root`). The surface is
    open: a ray that enters the box through a side below the surface meets its underside
    first, and covers nothing. origins, dirs (..., 3). Returns covered (...) bool, uv
    (..., 2), depth (...) (of the hit, depth units), t (...) (in the units of ``dirs``), and
    ``ill`` (...) bool: a visited cell, up to the hit, where the ray is tangent to the
    surface within ``tolerance`` depth units (hit or miss there is ill-conditioned). Rays
    that cover nothing hold 0.
    """
    rays = _RaysInCells(depth, origins, dirs, depth_scale, extent)
    w, h = rays.size
    span = _volume_span(rays.a, rays.b, np.array([0.5, 0.5, rays.surf.min() - 1e-12]),
                        np.array([w + 0.5, h + 0.5, rays.surf.max() + 1e-12]))
    return rays.result(*_walk(rays.pad, rays.a, rays.b, span, tolerance))


class _RaysInCells:
    """World rays over the patch in cell coordinates (:func:`_surface_rays`), flat: ``a``,
    ``b`` (P, 3), the padded map ``pad`` and its ``size`` (W, H), and :meth:`result`, the
    hits as :func:`surface_hit` returns them. A depth_scale of 0 is the plane z = 0 (a map of
    zeros is walked; the depth returned is still D(uv))."""

    def __init__(self, depth, origins, dirs, depth_scale: float, extent) -> None:
        self.depth = np.asarray(depth, dtype=np.float64)
        h, w = self.depth.shape
        self.shape = np.shape(origins)[:-1]
        o = np.broadcast_to(np.asarray(origins, np.float64), (*self.shape, 3)).reshape(-1, 3)
        v = np.broadcast_to(np.asarray(dirs, np.float64), (*self.shape, 3)).reshape(-1, 3)
        self.flat = not depth_scale > 0
        self.surf = np.zeros_like(self.depth) if self.flat else self.depth
        self.a, self.b = _surface_rays(self.surf, o, v, 1.0 if self.flat else depth_scale,
                                       extent)
        self.size = np.array([w, h], np.float64)
        self.pad = np.pad(self.surf, 1, mode="edge")

    def result(self, covered: np.ndarray, t_hit: np.ndarray, ill: np.ndarray) -> dict:
        shape = self.shape
        p = self.a + self.b * t_hit[:, None]
        uv = np.where(covered[:, None], (p[:, :2] - 0.5) / self.size, 0.0)
        hit_depth = np.where(covered, sample_depth(self.depth, uv, np.float64) if self.flat
                             else p[:, 2], 0.0)
        return {"covered": covered.reshape(shape), "uv": uv.reshape(*shape, 2),
                "depth": hit_depth.reshape(shape), "t": t_hit.reshape(shape),
                "ill": ill.reshape(shape)}


BLOCK = 8  # cells per side of the blocks whose least depth lets a ray skip them whole


def _block_min(pad: np.ndarray) -> np.ndarray:
    """The least depth of each block of BLOCK x BLOCK cells of the padded map (cell c has
    the corners c and c + 1), (ceil((H + 1) / BLOCK), ceil((W + 1) / BLOCK))."""
    m = pad
    for axis in (0, 1):
        m = np.moveaxis(m, axis, 0)
        nb = -(-(m.shape[0] - 1) // BLOCK)
        ext = np.full((nb * BLOCK + 1,) + m.shape[1:], np.inf)
        ext[:m.shape[0]] = m
        body = ext[:nb * BLOCK].reshape((nb, BLOCK) + m.shape[1:]).min(axis=1)
        m = np.moveaxis(np.minimum(body, ext[BLOCK::BLOCK][:nb]), 0, axis)
    return m


class _Walk:
    """The state of :func:`_walk`'s rays ``a + b t``: where each is (``tau``, its ``cell``),
    whether it is still walking, and what it found."""

    def __init__(self, pad: np.ndarray, a: np.ndarray, b: np.ndarray, span: tuple) -> None:
        self.pad, self.a, self.b = pad, a, b
        self.t_out, self.side = span[1], span[2]
        h, w = pad.shape[0] - 2, pad.shape[1] - 2
        self.last = np.array([w, h])
        n = len(a)
        self.covered, self.ill, self.t_hit = np.zeros(n, bool), np.zeros(n, bool), np.zeros(n)
        self.active = span[0] <= self.t_out
        self.tau = np.where(self.active, span[0], 0.0)
        self.sgn = np.sign(b[:, :2]).astype(np.int64)
        self.first = self.active.copy()
        self.cell = self.cell_at(np.arange(n), self.tau)
        self.bmin = _block_min(pad)

    def cell_at(self, idx: np.ndarray, t: np.ndarray) -> np.ndarray:
        """The cell the rays ``idx`` are in at ``t`` (on a cell edge: the cell ahead)."""
        p = self.a[idx, :2] + self.b[idx, :2] * t[:, None] + self.sgn[idx] * 1e-9
        return np.clip(np.floor(p).astype(np.int64), 0, self.last)

    def skip(self, idx: np.ndarray, least: np.ndarray) -> None:
        """Rays ``idx`` above the least depth ``least`` of their block: on to where they
        leave the block or reach that depth, whichever is first; no surface lies between."""
        a, b = self.a[idx], self.b[idx]
        far = (self.cell[idx] // BLOCK + (b[:, :2] > 0)) * BLOCK
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            t_side = np.where(b[:, :2] != 0, (far - a[:, :2]) / b[:, :2], np.inf)
            t_reach = np.where(b[:, 2] > 0, (least - a[:, 2]) / b[:, 2], np.inf)
        t1 = np.minimum(np.minimum(t_side.min(axis=1), t_reach), self.t_out[idx])
        t1 = np.maximum(t1, self.tau[idx])
        self.active[idx[t1 >= self.t_out[idx]]] = False
        self.tau[idx] = t1
        self.cell[idx] = self.cell_at(idx, t1)
        self.first[idx] = False

    def step(self, idx: np.ndarray, tolerance: float) -> None:
        """Rays ``idx`` through their current cell: its first root, or on to the next."""
        cell, tau = self.cell[idx], self.tau[idx]
        g0, g1, g2 = _cell_gap(self.pad, cell, self.a[idx], self.b[idx], tau)
        bxy = self.b[idx, :2]
        far = cell + (bxy > 0)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            t_side = np.where(bxy != 0, (far - self.a[idx, :2]) / bxy, np.inf)
        t1 = np.maximum(np.minimum(t_side.min(axis=1), self.t_out[idx]), tau)
        at_start = g0 <= 0  # on or under the surface where the ray comes into this cell
        # entering through a side or the bottom under the surface, or at it but rising
        # away: the first hit is the underside (on a side, within tolerance of the surface
        # and going down into it: a hit on its edge)
        under = at_start & self.first[idx] & self.side[idx] & ((g0 < -tolerance) | (g1 > 0))
        hit, s, tangent = _first_root(np.maximum(g0, 0.0), g1, g2, t1 - tau, tolerance)
        hit |= at_start
        self.ill[idx] |= tangent & ~at_start
        front = hit & ~under
        self.covered[idx[front]] = True
        self.t_hit[idx[front]] = (tau + np.where(at_start, 0.0, s))[front]
        self.active[idx[hit | (t1 >= self.t_out[idx])]] = False
        move = (t_side <= t1[:, None]) & (bxy != 0)
        self.cell[idx] = np.clip(cell + move * self.sgn[idx], 0, self.last)
        self.tau[idx] = t1
        self.first[idx] = False


def _walk(pad: np.ndarray, a: np.ndarray, b: np.ndarray, span: tuple,
          tolerance: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(covered, t, ill) of :func:`surface_hit`'s rays ``a + b t`` (cell coordinates) over
    their ``span`` (t_in, t_out, side) in the box: the DDA, one cell per ray per pass, and
    a whole block of BLOCK x BLOCK cells where the ray is above its least depth."""
    walk = _Walk(pad, a, b, span)
    h, w = pad.shape[0] - 2, pad.shape[1] - 2
    for _ in range(4 * (w + h) + 16):  # a ray crosses at most w + h + 2 cells
        idx = np.nonzero(walk.active)[0]
        if idx.size == 0:
            break
        blk = walk.cell[idx] // BLOCK
        least = walk.bmin[blk[:, 1], blk[:, 0]]
        above = a[idx, 2] + b[idx, 2] * walk.tau[idx] < least - 1e-9
        if above.any():
            walk.skip(idx[above], least[above])
        if not above.all():
            walk.step(idx[~above], tolerance)
    return walk.covered, walk.t_hit, walk.ill


def exact_hit(depth: np.ndarray, uv0: np.ndarray, view_ts: np.ndarray,
              depth_scale: float) -> dict:
    """First intersection of each ray with the surface function, float64: what every method
    converges to. The ray enters at ``uv0`` on the reference plane (z = 0) and goes along
    ``-view_ts`` (tangent space, the patch's frame, S = 1): :func:`surface_hit`, exact.
    Returns uv (..., 2), depth (...), covered (...) and ill (...) (a tangent ray). A ray
    that covers nothing (it leaves the patch first) holds the point where it leaves it, at
    depth at most 1: a point of its footprint, as every method's answer is."""
    uv0 = np.asarray(uv0, np.float64)
    vts = np.asarray(view_ts, np.float64)
    origins = np.concatenate([uv0 - 0.5, np.zeros(uv0.shape[:-1] + (1,))], axis=-1)
    hit = surface_hit(depth, origins, -vts, depth_scale)
    out = {k: hit[k] for k in ("uv", "depth", "covered", "ill")}
    delta = vts[..., :2] / vts[..., 2:3] * depth_scale  # uv per unit of depth
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        to_edge = np.where(delta > 0, uv0 / delta, np.where(delta < 0, (uv0 - 1) / delta,
                                                             np.inf))
    d_exit = np.clip(to_edge.min(axis=-1), 0.0, 1.0)
    miss = ~out["covered"]
    out["depth"] = np.where(miss, d_exit, out["depth"])
    out["uv"] = np.where(miss[..., None], uv0 - delta * d_exit[..., None], out["uv"])
    return out
