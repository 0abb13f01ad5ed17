"""Per-view measurement: every number the rubric and the defect tests read from one
render of one view, against the truth of that view (:class:`ViewMeasure`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from study.core import drive, metrics
from study.core.cache import Cache
from study.gates.grade.rubric import (
    DEEP_DEPTH,
    DEEP_TOL,
    FLAT_DEPTH_TOL,
    FLAT_DEPTH_ZERO,
    FLAT_UV_TOL,
    FLAT_UV_ZERO,
)


@dataclass
class ViewMeasure:
    """What the grader measured on one view (numbers only; JSON-able)."""

    label: str
    scene: str
    view: str
    elevation: float
    metrics: dict[str, Any]
    covered_px: int = 0
    truth_quad_px: int = 0
    coverage: float = 0.0
    nan_px: int = 0
    shadow_nan_px: int = 0
    loop_budget_px: int = 0
    loop_budget_shadow_px: int = 0   # of those, where the budget ran out in shadow()
    uv_p95: float | None = None
    uv_mean: float | None = None
    no_parallax_p95: float | None = None
    shift_ratio: float | None = None
    deep_px: int = 0
    deep_reached: int = 0
    deepest_returned: float | None = None
    deepest_truth: float | None = None
    sil_false_px: int = 0
    sil_holes_in_px: int = 0
    sil_union_in_px: int = 0
    quad_false_px: int = 0
    quad_union_px: int = 0
    shadowed_px: int = 0
    shadow_missed_px: int = 0
    shadow_false_px: int = 0
    shadow_dark_px: int = 0
    shadow_mirror_only_px: int = 0
    shadow_truth_only_px: int = 0
    shadow_missed_own_px: int = 0    # of the missed: the exact ray from your own point is blocked
    shadow_false_own_px: int = 0     # of the false: the exact ray from your own point escapes
    fetches_mean: float | None = None
    fetches_light_mean: float | None = None
    fetches_view_max: float | None = None
    fetches_view_top: float | None = None
    layers: float | None = None        # the view march's layer count (march_layers)
    layer_texels: float | None = None
    surface_gap: float | None = None
    surface_gap_abs: float | None = None
    ray_gap: float | None = None
    ray_surface_gap_abs: float | None = None
    flat_unchanged: float | None = None
    flat_uv_max: float | None = None
    flat_depth_max: float | None = None
    flat_coverage_diff_px: int = 0
    flat_uv_median: float | None = None
    flat_depth_median: float | None = None
    flat_along_ray: float | None = None
    images: dict[str, str] = field(default_factory=dict)


def entry(setting: drive.Setting) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(uv0 (H, W, 2), delta (H, W, 2), inside (H, W) bool): each pixel's entry point on the
    reference plane, the UV its ray moves per unit of depth (viewTS.xy / viewTS.z *
    depth_scale; 0 outside the patch) and whether it enters the patch from above."""
    from pom_gl import reference

    f, _ = drive.requests(setting)
    uv0, view_ts, inside = reference.entry_points(f.view, f.proj, f.eye, f.width, f.height,
                                                  setting.scene.patch_size)
    with np.errstate(divide="ignore", invalid="ignore"):
        delta = view_ts[..., :2] / view_ts[..., 2:3] * setting.scene.depth_scale
    delta = np.where(inside[..., None], delta, 0.0)
    return uv0, delta, inside


def shadow_masks(setting: drive.Setting, truth_bufs: dict[str, np.ndarray],
                 bufs: dict[str, np.ndarray], uv_err: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(evaluated, truth dark, yours dark), each (H, W) bool. Evaluated: both cover, UV error
    under a texel, and the point faces the light (n . l > 0.1) in both normals, so that only
    cast shadows count (the frame darkens points facing away without calling shadow())."""
    light = np.asarray(setting.light.direction(), np.float64)
    faces = ((bufs["normal"] @ light) > 0.1) & ((truth_bufs["normal"] @ light) > 0.1)
    ev = truth_bufs["coverage"] & bufs["coverage"] & (uv_err < 1.0) & faces
    return ev, truth_bufs["visibility"] < 0.5, bufs["visibility"] < 0.5


def _measure_coverage(vm: ViewMeasure, gt: np.ndarray, cov: np.ndarray, truth_quad: np.ndarray,
                      bufs: dict[str, np.ndarray], stats: dict[str, Any],
                      probe: dict[str, np.ndarray] | None) -> None:
    """Pixel counts: covered, truth inside the quad, coverage of it, loop budget, NaN probe.
    Masks are (H, W) bool."""
    vm.covered_px = int(cov.sum())
    vm.truth_quad_px = int(truth_quad.sum())
    vm.coverage = float((truth_quad & cov).sum() / max(vm.truth_quad_px, 1))
    vm.loop_budget_px = int(stats.get("loop_budget_px", 0))
    vm.loop_budget_shadow_px = int(stats.get("loop_budget_shadow_px", 0))
    if probe is not None:
        vm.nan_px = int((probe["coverage"] & ~cov).sum())
        vm.shadow_nan_px = int((probe["coverage"] & cov
                                & (probe["visibility"] != bufs["visibility"])).sum())


def _measure_uv(vm: ViewMeasure, err: np.ndarray, uv: np.ndarray, truth_uv: np.ndarray,
                uv0: np.ndarray, texels: np.ndarray, both: np.ndarray, inside: np.ndarray,
                truth_quad: np.ndarray) -> None:
    """UV error (texels, p95 and mean where both cover), the shift plain texturing would
    miss, and the median ratio of the method's shift to the true one. uv (H, W, 2)."""
    if both.any():
        vm.uv_p95 = float(np.percentile(err[both], 95))
        vm.uv_mean = float(err[both].mean())
    true_shift = (truth_uv - uv0) * texels
    if truth_quad.any():
        vm.no_parallax_p95 = float(np.percentile(np.hypot(true_shift[..., 0],
                                                          true_shift[..., 1])[truth_quad], 95))
    shift = (uv - uv0) * texels
    big = both & inside & (np.hypot(true_shift[..., 0], true_shift[..., 1]) > 0.5)
    if big.sum() >= 10:
        ratio = (shift * true_shift).sum(-1)[big] / (true_shift * true_shift).sum(-1)[big]
        vm.shift_ratio = float(np.median(ratio))


def _measure_depth(vm: ViewMeasure, d_truth: np.ndarray, returned: np.ndarray,
                   truth_quad: np.ndarray, cov: np.ndarray) -> None:
    """Depth reached: deep truth pixels (depth >= DEEP_DEPTH) the method returns within
    DEEP_TOL, and the deepest depth each side returns. Depths (H, W) in [0, 1]."""
    deep = truth_quad & (d_truth >= DEEP_DEPTH)
    vm.deep_px = int(deep.sum())
    vm.deep_reached = int((deep & cov & (np.abs(returned - d_truth) <= DEEP_TOL)).sum())
    if cov.any():
        vm.deepest_returned = float(returned[cov].max())
    if truth_quad.any():
        vm.deepest_truth = float(d_truth[truth_quad].max())


def _measure_silhouettes(vm: ViewMeasure, gt: np.ndarray, cov: np.ndarray,
                         truth_quad: np.ndarray, inside: np.ndarray) -> None:
    """Silhouettes inside the quad's outline: false, holes and union pixel counts, for the
    method and for the flat quad."""
    vm.sil_false_px = int((cov & ~gt).sum())
    vm.sil_holes_in_px = int((truth_quad & ~cov).sum())
    vm.sil_union_in_px = int((truth_quad | cov).sum())
    vm.quad_false_px = int((inside & ~gt).sum())
    vm.quad_union_px = int((truth_quad | inside).sum())


def _measure_shadows(vm: ViewMeasure, setting: drive.Setting, truth_bufs: dict[str, np.ndarray],
                     bufs: dict[str, np.ndarray], err: np.ndarray, depth: np.ndarray) -> None:
    """Cast shadows, where the setting has them: shadowed, missed, false and dark pixel
    counts over the evaluated pixels (see shadow_masks); where some are missed or false,
    how many of each the exact shadow ray from the method's own visible point agrees with
    the truth on (the light march's own error: blocked there too, or lit there too), the
    rest being the visible point's; where the method darkens anything, also how many of its
    dark pixels only the mirrored light (its direction's xy negated: the exact shadow of the
    surface function at the truth's visible points) explains, and how many only the truth's
    light explains. depth (h, w) is the map."""
    if not setting.shadows:
        return
    ev, t_dark, m_dark = shadow_masks(setting, truth_bufs, bufs, err)
    ds = setting.scene.depth_scale
    light = setting.light.direction()
    vm.shadowed_px = int((ev & t_dark).sum())
    missed, false = ev & t_dark & ~m_dark, ev & ~t_dark & m_dark
    vm.shadow_missed_px = int(missed.sum())
    vm.shadow_false_px = int(false.sum())
    vm.shadow_dark_px = int((ev & m_dark).sum())
    if vm.shadow_missed_px or vm.shadow_false_px:
        own_lit = np.zeros_like(ev)
        wrong = missed | false
        own_lit[wrong] = drive.exact_lit(depth, ds, light, bufs["uv"][wrong])
        vm.shadow_missed_own_px = int((missed & ~own_lit).sum())
        vm.shadow_false_own_px = int((false & own_lit).sum())
    if vm.shadow_dark_px:
        lx, ly, lz = light
        mirror = np.zeros_like(ev)
        mirror[ev] = ~drive.exact_lit(depth, ds, (-lx, -ly, lz), truth_bufs["uv"][ev])
        vm.shadow_mirror_only_px = int((m_dark & mirror & ~t_dark).sum())
        vm.shadow_truth_only_px = int((ev & m_dark & t_dark & ~mirror).sum())


def _measure_cost(vm: ViewMeasure, setting: drive.Setting, bufs: dict[str, np.ndarray],
                  cov: np.ndarray, shape: tuple[int, int]) -> None:
    """Cost: mean fetches per covered pixel, the most view fetches, and the texels the ray
    crosses per layer (below 89 degrees elevation). shape is the depth map's (H, W)."""
    if not cov.any():
        return
    h, w = shape
    fetches = bufs["fetches_view"] + bufs["fetches_light"]
    vm.fetches_mean = float(fetches[cov].mean())
    vm.fetches_light_mean = float(bufs["fetches_light"][cov].mean())
    vm.fetches_view_max = float(bufs["fetches_view"][cov].max())
    el = math.radians(setting.view.elevation)
    if el < math.radians(89.0):
        ray_texels = setting.scene.depth_scale * max(h, w) / math.tan(el)
        vm.layer_texels = float(ray_texels / march_steps(vm))


LAYER_PROBE_DEPTHS = (0.1, 0.9)  # the constant maps march_layers renders the method on


def march_layers(setting: drive.Setting, method: str, cache: Cache) -> float | None:
    """The layer count of a method's view march on a view, measured, not guessed from its
    most fetches (those count the fetches before the loop and in a refinement too: a
    32-layer march looked like 28 layers).

    The method is rendered from the view on two constant maps, depth 0.1 and 0.9 (one
    corner texel each at 0 and 1, so that the map's range gives no early exit). A
    linear march of n layers stops at the first layer at or below the surface, about
    0.1 n and 0.9 n layers in; what it fetches before its loop and in its refinement is
    the same on both, so n = (median fetches at 0.9 - median at 0.1) / 0.8, good to about
    a layer (each stop is a whole layer: 0.25 and 0.75 measured a 5-layer march as 4).
    None where the view covers no pixel on both maps, or where the fetches do not grow with depth (an
    accelerated method, which jumps over a constant map)."""
    import pom_gl

    shape = drive.depth_map(setting.scene, cache).shape
    frame, _ = drive.requests(setting)
    no_light = pom_gl.LightRequest.of(None)
    geometry = setting.scene.surface.geometry(drive.surface_of(setting.scene, cache))
    medians = []
    for level in LAYER_PROBE_DEPTHS:
        depth = np.full(shape, level, np.float32)
        depth[0, 0], depth[-1, -1] = 0.0, 1.0  # the map's range is [0, 1]: no early exit
        bufs, _ = drive.draw_on(setting, depth, method, {}, cache, frame, no_light, geometry)
        cov = bufs["coverage"]
        if not cov.any():
            return None
        medians.append(float(np.median(bufs["fetches_view"][cov])))
    layers = (medians[1] - medians[0]) / (LAYER_PROBE_DEPTHS[1] - LAYER_PROBE_DEPTHS[0])
    return layers if layers >= 2.0 else None


def march_steps(v: ViewMeasure) -> float:
    """The view march's layer count on a view: measured (:func:`march_layers`) where it
    could be, else guessed from its most fetches (one is the entry)."""
    if v.layers is not None:
        return v.layers
    return max((v.fetches_view_max or 1.0) - 1.0, 1.0)


def flat_pixel_score(uv_move: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """Per pixel of the flat map, how unchanged it is: 1 at or below FLAT_UV_TOL texels of
    UV move and FLAT_DEPTH_TOL of returned depth, 0 at FLAT_UV_ZERO texels or FLAT_DEPTH_ZERO,
    log-linear between (the lower of the two). Arrays of one shape, float64."""
    def curve(x: np.ndarray, full: float, zero: float) -> np.ndarray:
        x = np.where(np.isfinite(x), np.abs(x), np.inf)
        with np.errstate(divide="ignore"):
            s = np.log(zero / np.maximum(x, full)) / math.log(zero / full)
        return np.clip(s, 0.0, 1.0)

    return np.minimum(curve(uv_move, FLAT_UV_TOL, FLAT_UV_ZERO),
                      curve(depth, FLAT_DEPTH_TOL, FLAT_DEPTH_ZERO))


def _along_ray(uv: np.ndarray, uv0: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """The ray depth whose UV is nearest ``uv`` on each pixel's view ray (uv0 - delta * d):
    (uv0 - uv) . delta / |delta|^2, NaN where the ray hardly moves (|delta| = 0). (H, W)."""
    dd = (delta * delta).sum(-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(dd > 0, ((uv0 - uv) * delta).sum(-1) / dd, np.nan)


def _measure_flat(vm: ViewMeasure, bufs: dict[str, np.ndarray], plain: dict[str, np.ndarray],
                  returned: np.ndarray, cov: np.ndarray, delta: np.ndarray,
                  shape: tuple[int, int]) -> None:
    """Flat map: the method must equal plain texturing (same coverage; UV and depth scored
    per pixel by :func:`flat_pixel_score`), and how far along the view ray its UV moved
    (median, depth units). shape is the depth map's (H, W); delta (H, W, 2) as entry."""
    same_cov = cov == plain["coverage"]
    pc = plain["coverage"] & cov
    uv_move = metrics.uv_error_texels(bufs["uv"], plain["uv"], shape)
    ok = np.where(same_cov, np.where(pc, flat_pixel_score(uv_move, returned), 1.0), 0.0)
    union = cov | plain["coverage"]
    vm.flat_unchanged = float(ok[union].mean()) if union.any() else 1.0
    vm.flat_uv_max = float(uv_move[pc].max()) if pc.any() else None
    vm.flat_depth_max = float(np.abs(returned[cov]).max()) if cov.any() else None
    vm.flat_coverage_diff_px = int((~same_cov).sum())
    if pc.any():
        vm.flat_uv_median = float(np.median(uv_move[pc]))
        vm.flat_depth_median = float(np.median(np.abs(returned[pc])))
        along = _along_ray(bufs["uv"], plain["uv"], delta)[pc]
        if np.isfinite(along).any():
            vm.flat_along_ray = float(np.nanmedian(along))


def _measure_ray(vm: ViewMeasure, depth: np.ndarray, uv: np.ndarray, returned: np.ndarray,
                 uv0: np.ndarray, delta: np.ndarray, mask: np.ndarray) -> None:
    """Is the returned point (hit.xy, hit.z) on the surface and on its view ray? Medians
    over ``mask`` (H, W) bool, depth units: hit.z - D(hit.xy) (surface_gap, and its
    absolute value); where the ray moves over 2 texels per unit depth, the ray depth of
    hit.xy minus hit.z (ray_gap: > 0, the UV lies farther along the ray than the depth says)
    and |that ray depth - D(hit.xy)| (ray_surface_gap_abs: ~0 when hit.xy is where the ray
    meets the surface). uv, uv0, delta (H, W, 2); depth the map."""
    from pom_gl import reference

    if not mask.any():
        return
    d_hit = reference.sample_depth(depth, uv, np.float64)
    gap = (returned - d_hit)[mask]
    vm.surface_gap = float(np.median(gap))
    vm.surface_gap_abs = float(np.median(np.abs(gap)))
    texels = max(depth.shape)
    moving = mask & (np.hypot(delta[..., 0], delta[..., 1]) * texels > 2.0)
    if moving.sum() >= 10:
        along = _along_ray(uv, uv0, delta)
        vm.ray_gap = float(np.median((along - returned)[moving]))
        vm.ray_surface_gap_abs = float(np.median(np.abs(along - d_hit)[moving]))


def measure_view(setting: drive.Setting, cache: Cache, truth, bufs: dict[str, np.ndarray],
                 stats: dict[str, Any], probe: dict[str, np.ndarray] | None,
                 plain: dict[str, np.ndarray] | None, layers: float | None = None
                 ) -> ViewMeasure:
    """Every number the rubric needs from one render of one view (``layers``: the view
    march's measured layer count, :func:`march_layers`)."""
    from pom_gl import reference

    scene = setting.scene
    depth = drive.depth_map(scene, cache)
    h, w = depth.shape
    gt = truth.buffers["coverage"]
    cov = bufs["coverage"]
    uv0, delta, inside = entry(setting)
    both = gt & cov
    m = drive.score(setting, truth, bufs, cache, image=False)
    vm = ViewMeasure(label=setting.label(), scene=scene.name, view=setting.view.name,
                     elevation=setting.view.elevation,
                     metrics={k: v for k, v in m.items() if k not in ("gpu_ms", "wall_ms")},
                     layers=layers)
    truth_quad = gt & inside
    _measure_coverage(vm, gt, cov, truth_quad, bufs, stats, probe)
    texels = np.array([w, h], np.float64)
    err = metrics.uv_error_texels(bufs["uv"], truth.buffers["uv"], depth.shape)
    _measure_uv(vm, err, bufs["uv"], truth.buffers["uv"], uv0, texels, both, inside, truth_quad)
    d_truth = reference.sample_depth(depth, truth.buffers["uv"])
    returned = stats["ray_depth"]
    _measure_depth(vm, d_truth, returned, truth_quad, cov)
    _measure_silhouettes(vm, gt, cov, truth_quad, inside)
    _measure_ray(vm, depth, bufs["uv"], returned.astype(np.float64), uv0, delta, cov & inside)
    _measure_shadows(vm, setting, truth.buffers, bufs, err, depth)
    _measure_cost(vm, setting, bufs, cov, depth.shape)
    if plain is not None:
        _measure_flat(vm, bufs, plain, returned, cov, delta, depth.shape)
    return vm
