"""Auxiliary maps of the accelerated methods, precomputed in numpy once per heightfield.

Both describe the surface function ``D(u, v)`` (bilinear on texel centers, clamp to edge) in
the depth convention (0 = top, 1 = deepest):

* :func:`min_pyramid`: the **min-depth pyramid** of the ``quadtree`` method (maximum mipmaps,
  Tevs et al. 2008; quadtree displacement mapping, Drobot 2009). Level 0 has one entry per
  *cell between texel centers*: with cell coordinates ``s = u W + 1/2``, ``t = v H + 1/2``,
  cell ``[ci, cj]`` covers ``s in [cj, cj + 1]``, ``t in [ci, ci + 1]``, where ``D`` is the
  bilinear patch of texels ``[ci - 1 .. ci, cj - 1 .. cj]`` (indices clamped: the border
  cells hold the clamped halves). A bilinear patch lies between its corner values, so the
  minimum of the four corners is the exact shallowest depth of the cell. Level ``k + 1`` is
  the minimum of 2 x 2 entries of level ``k``. Level 0 is padded to a power of two ``P``
  with 1 (the deepest depth: padding never blocks a ray, and it lies outside the patch).
  Every level's entry is a conservative bound: no point of the surface over a node is
  shallower than it.
* :func:`relaxed_cone_map`: the **relaxed cone ratio** per texel of the ``relaxed_cone``
  method (Policarpo & Oliveira, GPU Gems 3 ch. 18, 2007), in UV units per unit of depth,
  computed on the GL context (``shaders/cone_map.comp.glsl``, a search bounded by a pyramid
  of exits, :func:`exit_pyramid`, in passes from every 16th texel to every texel, each
  search started from the exits its coarser neighbours found);
  :func:`relaxed_cone_map_reference` is the same map in numpy, offset by offset (minutes at
  512^2), kept as the definition the tests compare to; :func:`periodic_cone_map`, the same
  for a map that repeats (curved surfaces' tiles and seam).

The renderer builds them on first use (``Renderer.aux_map``); ``study`` passes cached copies
(``Renderer.set_aux``) so each is computed once per heightfield.
"""

from __future__ import annotations

import math

import numpy as np

AUX_KINDS = ("min_pyramid", "cone_map", "cone_map_periodic")


def min_pyramid(depth: np.ndarray) -> list[np.ndarray]:
    """The min-depth pyramid of a depth map: a list of (P / 2^k, P / 2^k) float32 levels.

    ``depth``: (H, W) in [0, 1]. Level 0 is the (H + 1, W + 1) grid of cell minima (see the
    module docstring) padded with 1 to P x P, P the smallest power of two >= max(H, W) + 1;
    the last level is 1 x 1 and holds the map's minimum depth.
    """
    d = np.asarray(depth, dtype=np.float32)
    if d.ndim != 2:
        raise ValueError(f"depth must be (H, W), got shape {d.shape}")
    h, w = d.shape
    pad = np.pad(d, 1, mode="edge")  # (H + 2, W + 2): clamped neighbours
    # cell [ci, cj] has corners texels [ci-1..ci, cj-1..cj] = pad[ci..ci+1, cj..cj+1]
    cells = np.minimum(np.minimum(pad[:-1, :-1], pad[:-1, 1:]),
                       np.minimum(pad[1:, :-1], pad[1:, 1:]))  # (H + 1, W + 1)
    p = 1 << max(0, math.ceil(math.log2(max(h, w) + 1)))
    level = np.ones((p, p), np.float32)
    level[: h + 1, : w + 1] = cells
    levels = [level]
    while level.shape[0] > 1:
        level = np.minimum(np.minimum(level[0::2, 0::2], level[0::2, 1::2]),
                           np.minimum(level[1::2, 0::2], level[1::2, 1::2]))
        levels.append(level)
    return levels


def _one_sided_differences(d: np.ndarray) -> tuple[np.ndarray, ...]:
    """(dxp, dxm, dyp, dym), each (H, W) like ``d``: the differences to the next texel in
    +x, -x, +y, -y (0 beyond the edge: clamp)."""
    dxp = np.zeros_like(d)
    dxm = np.zeros_like(d)
    dyp = np.zeros_like(d)
    dym = np.zeros_like(d)
    dxp[:, :-1] = d[:, 1:] - d[:, :-1]
    dxm[:, 1:] = d[:, :-1] - d[:, 1:]
    dyp[:-1, :] = d[1:, :] - d[:-1, :]
    dym[1:, :] = d[:-1, :] - d[1:, :]
    return dxp, dxm, dyp, dym


def _offsets_by_length(h: int, w: int, reach: float) -> np.ndarray:
    """Every texel offset of UV length in (0, ``reach``] on an (h, w) map, by increasing
    length (stable): (K, 3) rows of (dy, dx, length in UV)."""
    rx, ry = min(w - 1, int(math.ceil(reach * w))), min(h - 1, int(math.ceil(reach * h)))
    oy, ox = np.mgrid[-ry:ry + 1, -rx:rx + 1]
    length = np.hypot(ox / w, oy / h)
    keep = (length > 0) & (length <= reach)
    order = np.argsort(length[keep], kind="stable")
    return np.stack([oy[keep][order], ox[keep][order], length[keep][order]], axis=1)


def _narrow_cones(d: np.ndarray, ratio: np.ndarray, offsets: np.ndarray,
                  diffs: tuple[np.ndarray, ...], dmin: float, slope: float = 1.0) -> None:
    """Narrow ``ratio`` ((H, W) float32, in place) offset by offset (``offsets`` from
    :func:`_offsets_by_length`) to the exits of :func:`relaxed_cone_map`; ``diffs`` are
    :func:`_one_sided_differences` of ``d``."""
    h, w = d.shape
    dxp, dxm, dyp, dym = diffs
    # A texel A can still narrow at an offset of length |o| only while |o| < ratio(A) (D(A) -
    # min D) (the rise to any exit is at most D(A) - min D): only those "open" texels are
    # visited, a shrinking set, re-filtered every few offsets.
    flat = d.ravel()
    ratio_flat = ratio.ravel()  # a view: writes land in ``ratio``
    headroom = (d - np.float32(dmin)).ravel()  # D(A) - min D
    fx_of = {1: dxp.ravel(), -1: dxm.ravel(), 0: dxm.ravel()}
    fy_of = {1: dyp.ravel(), -1: dym.ravel(), 0: dym.ravel()}
    open_idx = np.flatnonzero(ratio_flat * headroom > 0)
    ii, jj = np.divmod(open_idx, w)
    for k, (dy_, dx_, dist) in enumerate(offsets):
        if k % 32 == 0:
            still = ratio_flat[open_idx] * headroom[open_idx] > dist
            open_idx, ii, jj = open_idx[still], ii[still], jj[still]
        if not open_idx.size:
            break
        dy_, dx_ = int(dy_), int(dx_)
        qi, qj = ii + dy_, jj + dx_
        inside = (qi >= 0) & (qi < h) & (qj >= 0) & (qj < w)
        a_idx = open_idx[inside]
        q_idx = qi[inside] * w + qj[inside]
        q = flat[q_idx]
        fx = fx_of[int(np.sign(dx_))][q_idx]
        fy = fy_of[int(np.sign(dy_))][q_idx]
        rise = flat[a_idx] - q
        ok = ((abs(dx_) * fx + abs(dy_) * fy) > np.float32(slope) * q) & (rise > 0)
        if not ok.any():
            continue
        target = a_idx[ok]
        cand = (np.float32(dist) / rise[ok]).astype(np.float32)
        ratio_flat[target] = np.minimum(ratio_flat[target], cand)


def relaxed_cone_map(depth: np.ndarray, max_ratio: float = 1.0, slope: float = 1.0
                     ) -> np.ndarray:
    """Relaxed cone ratios, (H, W) float32, UV units per unit of depth, in [0, max_ratio]:
    :func:`relaxed_cone_map_reference`'s map, computed on the GL context by
    ``shaders/cone_map.comp.glsl`` (a walk of a pyramid of exit depths that visits only
    the nodes that could still narrow a texel's cone, in passes coarse to fine, each walk
    seeded with the exits found for the texel's neighbours of the pass before; the same
    float32 leaf test, so the same map: tests/test_cone_map.py compares them).

    ``slope`` scales the exit test's right side (``... > slope D(q)``): 1 is Policarpo's
    (rays from the top of A's column, depth 0); 0 counts every point where the surface
    falls away from A, an exit for a ray that crosses A's axis at any depth (what a cone
    step from below the top needs; narrower cones: see :func:`conservative_cone_map`)."""
    d = np.asarray(depth, dtype=np.float32)
    if d.ndim != 2:
        raise ValueError(f"depth must be (H, W), got shape {d.shape}")
    h, w = d.shape
    if max(h, w) > CONE_MAX_SIDE:
        raise ValueError(f"depth of shape {d.shape}: the cone map is built for maps of at most "
                         f"{CONE_MAX_SIDE} texels a side")
    if not np.isfinite(d).all():
        raise ValueError("depth holds NaN or Inf: the cone map needs finite depths")
    if not (math.isfinite(max_ratio) and max_ratio > 0):
        raise ValueError(f"max_ratio must be finite and > 0, got {max_ratio}")
    if not (math.isfinite(slope) and slope >= 0):
        raise ValueError(f"slope must be finite and >= 0, got {slope}")
    if float(d.max()) <= float(d.min()):
        return np.full((h, w), np.float32(max_ratio), np.float32)
    return _cone_map_gl(d, max_ratio, float(slope))


def cell_min(cone: np.ndarray) -> np.ndarray:
    """(H, W) float32: each texel's ratio replaced by the least of its 3 x 3 neighbourhood
    (clamped), so that the bilinear fetch of a cone map anywhere in a cell returns at most
    the least ratio of the cell's four corners (``fetchConeDepth`` interpolates ratios:
    between texels it otherwise returns a wider cone than any corner's own)."""
    c = np.pad(np.asarray(cone, np.float32), 1, mode="edge")
    h, w = c.shape[0] - 2, c.shape[1] - 2
    return np.min([c[i:i + h, j:j + w] for i in range(3) for j in range(3)], axis=0)


def conservative_cone_map(depth: np.ndarray) -> np.ndarray:
    """The relaxed cone map with both of the measured non-convergence causes removed: exits
    for rays crossing the axis at any depth (``slope`` 0) and :func:`cell_min` (no ratio
    interpolated wider than a corner's). Measured, not the method's default: at 256 steps
    it converges on photographed gravel where Policarpo's cones do not, but its cones are
    narrower, so it needs about 4 times the fetches and is worse at 4 to 16 steps (the bench's
    ``cone_convergence``; docs/methods.md)."""
    return cell_min(relaxed_cone_map(depth, slope=0.0))


def exit_pyramid(depth: np.ndarray, slope: float = 1.0) -> list[tuple[np.ndarray, np.ndarray]]:
    """Levels of the cone map's search, P the smallest power of two >= max(H, W): per
    level k a pair ((P / 2^k, P / 2^k, 4) float32 depths, same shape reaches), one channel
    per quadrant of the offset o = q - a (channel ``(o_x < 0) + 2 (o_y < 0)``).

    Level 0: where texel q can be an exit for offsets in that quadrant (a positive one-sided
    difference toward it: see :func:`relaxed_cone_map_reference`), its depth D(q) and its
    reach ``slope D(q) / |(Fx, Fy)|``, Fx, Fy the positive parts of those differences: an
    exit needs |o_x| dD_x + |o_y| dD_y > slope D(q), so |o| > reach (texels, Euclidean,
    rounded down). Elsewhere, and in the padding, (2, inf): never an exit. Level k + 1: the minima
    of 2 x 2 entries."""
    d = np.asarray(depth, dtype=np.float32)
    h, w = d.shape
    dxp, dxm, dyp, dym = _one_sided_differences(d)
    p = 1 << max(0, math.ceil(math.log2(max(h, w))))
    depth0 = np.full((p, p, 4), 2.0, np.float32)
    reach0 = np.full((p, p, 4), np.inf, np.float32)
    for k, (fx, fy) in enumerate(((dxp, dyp), (dxm, dyp), (dxp, dym), (dxm, dym))):
        fsum = np.hypot(np.maximum(fx, 0).astype(np.float64), np.maximum(fy, 0).astype(np.float64))
        can_exit = fsum > 0
        with np.errstate(divide="ignore", invalid="ignore"):
            reach = np.where(can_exit, slope * d.astype(np.float64) / fsum, np.inf)
        reach = np.nextafter(np.float32(reach * (1.0 - 1e-6)), np.float32(0))
        depth0[:h, :w, k] = np.where(can_exit, d, np.float32(2.0))
        reach0[:h, :w, k] = reach
    levels = [(depth0, reach0)]
    while depth0.shape[0] > 1:
        depth0, reach0 = (np.minimum(np.minimum(a[0::2, 0::2], a[0::2, 1::2]),
                                     np.minimum(a[1::2, 0::2], a[1::2, 1::2]))
                          for a in (depth0, reach0))
        levels.append((depth0, reach0))
    return levels


CONE_TILE = 256  # texels per side of one compute dispatch (keeps each one short)
CONE_MAX_SIDE = 8192  # cone_map.comp.glsl packs a node's x, y in 13 bits each
# the passes before the full one: every 16th texel, then 8th, then 4th, each seeded with the
# exits the one before found (measured on fbm 2048^2: a pass at every 2nd texel costs more
# than it saves)
CONE_SEED_STRIDES = (16, 8, 4)


def _cone_map_gl(d: np.ndarray, max_ratio: float, slope: float = 1.0,
                 seed_strides: tuple[int, ...] = CONE_SEED_STRIDES) -> np.ndarray:
    """The cone map of a non-constant (H, W) float32 depth map on the GL context: the
    passes of ``shaders/cone_map.comp.glsl`` at ``seed_strides`` (decreasing, each a
    multiple of the next), then at every texel, each seeded with the exits the one before
    found (the seeds change the time, not the map: tests/test_cone_map.py)."""
    from pom_gl.context import get_context
    from pom_gl.glsl import load_builtin

    ctx = get_context()
    h, w = d.shape
    prog = ctx.compute_shader(load_builtin("cone_map.comp.glsl").text)
    diffs = np.ascontiguousarray(np.stack(_one_sided_differences(d), axis=-1), np.float32)
    levels = exit_pyramid(d, slope)
    made = []
    try:
        depth_tex = ctx.texture((w, h), 1, data=np.ascontiguousarray(d).tobytes(), dtype="f4")
        diff_tex = ctx.texture((w, h), 4, data=diffs.tobytes(), dtype="f4")
        out_tex = ctx.texture((w, h), 1, dtype="f4")
        arg_tex = ctx.texture((w, h), 1, dtype="i4")
        made = [depth_tex, diff_tex, out_tex, arg_tex]
        pyramids = _exit_pyramid_textures(ctx, levels, made)
        depth_tex.bind_to_image(0, read=True, write=False)
        diff_tex.bind_to_image(1, read=True, write=False)
        out_tex.bind_to_image(2, read=False, write=True)
        arg_tex.bind_to_image(3, read=True, write=True)
        pyramids[0].use(location=3)
        pyramids[1].use(location=4)
        prog["exitDepth"] = 3
        prog["exitReach"] = 4
        prog["levels"] = len(levels)
        prog["maxRatio"] = float(max_ratio)
        prog["slope"] = float(slope)
        _run_cone_passes(ctx, prog, w, h, seed_strides)
        out = np.frombuffer(out_tex.read(), np.float32).reshape(h, w).copy()
    finally:
        for t in made:
            t.release()
        prog.release()
    return out


def _exit_pyramid_textures(ctx, levels, made: list) -> list:
    """The exit pyramid's two mip-mapped RGBA32F textures (depths, reaches), one level per
    pyramid level, nearest filtering; each is appended to ``made`` (to be released)."""
    import moderngl

    p = levels[0][0].shape[0]
    pyramids = []
    for which in (0, 1):  # depths, reaches
        tex = ctx.texture((p, p), 4, data=levels[0][which].tobytes(), dtype="f4")
        made.append(tex)
        tex.build_mipmaps(0, len(levels) - 1)
        for k, lv in enumerate(levels[1:], start=1):
            tex.write(np.ascontiguousarray(lv[which]).tobytes(), level=k)
        tex.filter = (moderngl.NEAREST_MIPMAP_NEAREST, moderngl.NEAREST)
        pyramids.append(tex)
    return pyramids


def _run_cone_passes(ctx, prog, w: int, h: int, seed_strides: tuple[int, ...]) -> None:
    """The coarse-to-fine passes of the cone walk: every ``stride``-th texel at each seed
    stride, then every texel, each pass seeded with the exits the one before found; tiles of
    CONE_TILE texels, one dispatch each (keeps each dispatch short)."""
    seed_stride = 0
    for stride in (*seed_strides, 1):
        prog["stride"] = stride
        prog["seedStride"] = seed_stride
        gw, gh = -(-w // stride), -(-h // stride)  # this pass's texels
        for y0 in range(0, gh, CONE_TILE):
            for x0 in range(0, gw, CONE_TILE):
                prog["origin"] = (x0, y0)
                prog.run(math.ceil(min(CONE_TILE, gw - x0) / 8),
                         math.ceil(min(CONE_TILE, gh - y0) / 8))
                ctx.finish()
        ctx.memory_barrier()  # the next pass reads this one's exits (argImg)
        seed_stride = stride


def relaxed_cone_map_reference(depth: np.ndarray, max_ratio: float = 1.0, slope: float = 1.0
                               ) -> np.ndarray:
    """Relaxed cone ratios, (H, W) float32, UV units per unit of depth, in [0, max_ratio].

    Policarpo & Oliveira's relaxed cone at texel A (apex on the surface at A, opening
    upward) is the widest cone that a viewing ray entering it from above crosses the
    surface at most once inside: it is limited only by the points where a ray from the top
    of A's column, (a, depth 0), *leaves* the solid. A surface point q is such an exit point
    when, along the direction o = q - a, the surface falls away faster than that ray
    descends: D'(q; o) > D(q) / |o|. On the bilinear surface the shallowest exits of a face
    lie on its upper edge, at texel centers, where the one-sided derivative leaving q along o
    is ``(|o_x| dD_x + |o_y| dD_y) / |o|`` (dD: the difference to the next texel in the
    direction of o, 0 beyond the map's edge: clamp). So, in texel units,

        exit(a, q)  <=>  |o_x| dD_x(q) + |o_y| dD_y(q) > D(q),
        ratio(A)    =    min over exits q with D(q) < D(A) of |o|_uv / (D(A) - D(q)),

    capped at ``max_ratio``; |o|_uv = |(o_x / W, o_y / H)|. One pass per offset o in order
    of length, vectorized over the texels whose ratio that length can still undercut
    (|o|_uv < ratio(A) (D(A) - min D)); it ends when none is left. (That set shrinks fast:
    1.4 to 2 times faster than a pass over every texel at 256^2, same output.)
    """
    d = np.asarray(depth, dtype=np.float32)
    if d.ndim != 2:
        raise ValueError(f"depth must be (H, W), got shape {d.shape}")
    h, w = d.shape
    dmin, dmax = float(d.min()), float(d.max())
    ratio = np.full((h, w), np.float32(max_ratio), np.float32)
    if dmax <= dmin:
        return ratio
    offsets = _offsets_by_length(h, w, max_ratio * (dmax - dmin))  # UV
    _narrow_cones(d, ratio, offsets, _one_sided_differences(d), dmin, slope)
    return ratio


def periodic_cone_map(depth: np.ndarray) -> np.ndarray:
    """Relaxed cone ratios of a map repeated periodically (curved surfaces: u wraps around
    the seam and tiles meet tiles), (H, W) float32 in UV units of one tile per unit depth,
    capped at 1 like :func:`relaxed_cone_map`'s default.

    The cones of the middle tile of a 3 x 3 tiling: they see a full tile of the
    neighbouring relief on every side, where the single-tile map assumes clamp-to-edge.
    The tiled map's UV unit is 3 tiles, hence the cap of 1/3 and the factor 3."""
    d = np.asarray(depth, dtype=np.float32)
    h, w = d.shape
    ratio = relaxed_cone_map(np.tile(d, (3, 3)), max_ratio=1.0 / 3.0)
    return np.ascontiguousarray(3.0 * ratio[h:2 * h, w:2 * w], dtype=np.float32)


def cone_texture(depth: np.ndarray, cone: np.ndarray) -> np.ndarray:
    """(H, W, 2) float32: depth and cone ratio, the RG texture ``fetchConeDepth`` reads."""
    return np.ascontiguousarray(np.stack([np.asarray(depth, np.float32),
                                          np.asarray(cone, np.float32)], axis=-1))


def build(kind: str, depth: np.ndarray):
    """The auxiliary map ``kind`` (:data:`AUX_KINDS`) of a depth map."""
    if kind == "min_pyramid":
        return min_pyramid(depth)
    if kind == "cone_map":
        return relaxed_cone_map(depth)
    if kind == "cone_map_periodic":
        return periodic_cone_map(depth)
    raise ValueError(f"unknown auxiliary map {kind!r}; kinds: {AUX_KINDS}")
