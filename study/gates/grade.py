"""Grading a parallax method against the truth: ``pom-study grade FILE.glsl``.

A user's method (the plug-in interface of ``docs/methods.md``, ``docs/assignment.md``), or a built-in by
name, is rendered with its default parameters on a fixed suite, the scenes
``study/data/scenes/suites/grade_*.toml`` (a flat map; bricks, sine waves and stairs seen from above,
at 45 degrees and at 15 degrees, lit by a low hard light), and compared with the
ray-traced truth of every view. Each criterion of :data:`RUBRIC` turns measured numbers
into points between two stated thresholds; the total is out of 100.

Where points are lost, :func:`diagnose` names the cause from the table :data:`DEFECTS`, one
row per class of defect (its name, the criteria that carry it, the words that name it, what
it measures and its test); docs/assignment.md lists them.

Everything is judged from the truth and the camera alone, never from the shader's text:
the entry point of every pixel (where its ray meets the reference plane, from the camera)
and the truth's visible point give the true parallax shift, the truth's depth there, its
coverage and its shadows. From these, and from whether the returned point lies on the
surface (hit.z against D(hit.xy)) and on its own view ray, the grader also names the
*cause* of a lost criterion (an offset not divided by viewTS.z, a stale depth, a march that
stops before the deepest layers, a step count that does not grow at grazing views, a
shadow that never darkens ...), because those are the defects engines have shipped.

A file that does not compile, is refused (it reads a sampler, misses a function), loops
without end (pom_gl stops every loop after ``POM_LOOP_BUDGET`` iterations and counts the
pixels) or returns NaN (found by rendering it a second time through a small wrapper that
turns NaN into a visible point) gets a clear message and zero on the criteria it fails;
the grader itself never crashes or hangs on it.

Outputs: a text table (or ``--json``), and an HTML page with the user's images beside the
truth and the error maps, each criterion explained with its numbers and thresholds.
"""

from __future__ import annotations

import html
import json
import math
import sys
import tempfile
import textwrap
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from study.core import drive, metrics
from study.core.cache import Cache, write_text_atomic
from study.core.scene import SCENES_DIR, load_scene

SUITE_DIR = SCENES_DIR / "suites"
FLAT_SCENE = "grade_flat"
RELIEF_SCENES = ("grade_bricks", "grade_sine", "grade_stairs")
TRUTH_OPTIONS = {"truth_spp": 4, "shadow_rays": 4, "mesh_refine": 2}

# thresholds, in one place (docs/assignment.md repeats them)
FLAT_UV_TOL = 0.01          # texels: "unchanged" on the flat map
FLAT_DEPTH_TOL = 0.01       # depth units
FLAT_UV_ZERO = 1.0          # texels: a pixel of the flat map moved this far scores 0 ...
FLAT_DEPTH_ZERO = 0.25      # ... or returned this deep (log-linear from the tolerances)
UV_FULL_P95 = 0.05          # texels: full points at or below this p95 UV error
MIN_COVERAGE = 0.5          # a view covering less of the truth's surface scores 0
DEEP_DEPTH = 0.75           # a visible point this deep is a "deep feature"
DEEP_TOL = 0.05             # depth units: a deep pixel is reached within this
DEEP_FULL = 0.95            # fraction of deep pixels reached for full points
SIL_FULL = 0.01             # in-patch silhouette error for full points
SHADOW_FULL = 0.15          # wrong shadow pixels per truth-shadowed pixel, full points
SHADOW_ZERO = 1.0           # ... zero points (what a shadow that never darkens scores)
FETCH_BUDGET = 64.0         # fetches per pixel (view + light), full points
FETCH_ZERO = 256.0          # ... zero points


@dataclass(frozen=True)
class Criterion:
    """One line of the rubric: ``views`` are the view names it is measured on."""

    name: str
    title: str
    points: float
    views: tuple[str, ...]
    explanation: str
    thresholds: str


RUBRIC: tuple[Criterion, ...] = (
    Criterion(
        "flat", "Flat map unchanged", 10, ("moderate", "grazing"),
        "On a map of depth 0 everywhere there is no relief: every parallax method must give "
        "exactly plain texturing (the entry point's UV, depth 0, the same coverage). A method "
        "that moves anything here has a convention wrong (depth read as height, a constant "
        "offset).",
        f"per pixel: 0 where the coverage differs from that of plain texturing, else the lower "
        f"of two log scales, the UV's move (full at {FLAT_UV_TOL} texel, zero at "
        f"{FLAT_UV_ZERO:g}) and the returned depth (full at {FLAT_DEPTH_TOL}, zero at "
        f"{FLAT_DEPTH_ZERO}); points in proportion to the mean, full from 99.9%",
    ),
    Criterion(
        "parallax_moderate", "Parallax error at a moderate view (45 degrees)", 20,
        ("moderate",),
        "Where the visible point lies on the surface: the 95th percentile of the UV distance "
        "between your visible point and the truth's, in texels, over the pixels both cover, "
        "on bricks, sine waves and stairs seen at 45 degrees. Scored on a log scale per view "
        "and averaged.",
        f"per view: full at p95 <= {UV_FULL_P95} texel, zero at the p95 error of no parallax "
        "at all (plain texturing) on that view, log-linear between",
    ),
    Criterion(
        "parallax_grazing", "Parallax error at a grazing view (15 degrees)", 20, ("grazing",),
        "The same measure at 15 degrees, where the ray crosses many texels per unit of depth: "
        "an offset of the wrong length, a coarse march or one that does not add steps toward "
        "grazing angles shows here first.",
        f"per view: full at p95 <= {UV_FULL_P95} texel, zero at the p95 error of no parallax, "
        "log-linear between",
    ),
    Criterion(
        "depth", "Depth reached on deep features", 15, ("top", "moderate"),
        f"Pixels whose true visible point is deeper than {DEEP_DEPTH} (mortar grooves, the "
        "lower stairs, wave troughs), seen from above and at 45 degrees: the depth your "
        f"parallax() returns must be within {DEEP_TOL} of the truth's. A march that cannot "
        "reach the bottom of the height volume fails here.",
        f"points in proportion to the deep pixels reached; full at {DEEP_FULL:.0%}",
    ),
    Criterion(
        "silhouette", "Silhouette clipping", 10, ("moderate", "grazing"),
        "Inside the patch's outline, rays that leave the height volume through its sides see "
        "nothing: the frame discards a fragment whose returned UV leaves [0,1]^2. Measured as "
        "1 - IoU of your coverage and the truth's over the pixels the patch quad covers (what "
        "no quad-based method can cover, outside it, is not counted).",
        f"full at <= {SIL_FULL}, zero at the error of plain texturing (no clipping at all), "
        "linear between",
    ),
    Criterion(
        "shadow", "Self-shadowing", 15, ("top", "moderate"),
        "A low hard light casts shadows into grooves and down the stairs. Over the pixels "
        "whose visible point you find within a texel and that face the light in both your "
        "normal and the truth's: missed shadows plus false shadows, per pixel the truth shows "
        "in cast shadow. A method without self-shadowing (shadow() returns 1) scores zero.",
        f"full at <= {SHADOW_FULL} wrong pixels per truth-shadowed pixel, zero at "
        f">= {SHADOW_ZERO}, linear between",
    ),
    Criterion(
        "cost", "Cost within the fetch budget", 10, ("top", "moderate", "grazing"),
        "Height fetches per covered pixel, view ray plus light ray (fetchDepth calls, counted "
        "exactly by the frame), averaged over the relief views. A loop that never ends is "
        "stopped by pom_gl's loop budget and scores zero.",
        f"full at <= {FETCH_BUDGET:g} fetches per pixel, zero at >= {FETCH_ZERO:g}, linear "
        "between",
    ),
)
MAX_TOTAL = sum(c.points for c in RUBRIC)


# -- scoring helpers -------------------------------------------------------------------


def log_score(value: float, full_at: float, zero_at: float) -> float:
    """1 at or below ``full_at``, 0 at or above ``zero_at``, log-linear between."""
    if not math.isfinite(value):
        return 0.0
    if value <= full_at:
        return 1.0
    if value >= zero_at or zero_at <= full_at:
        return 0.0
    return math.log(zero_at / value) / math.log(zero_at / full_at)


def linear_score(value: float, full_at: float, zero_at: float) -> float:
    """1 at ``full_at``, 0 at ``zero_at`` (either order), linear between, clamped."""
    if not math.isfinite(value):
        return 0.0
    if full_at == zero_at:
        return 1.0 if value == full_at else 0.0
    return float(min(1.0, max(0.0, (value - zero_at) / (full_at - zero_at))))


# -- the suite ---------------------------------------------------------------------------


def suite_settings() -> list[drive.Setting]:
    """The grading views, flat map first: one setting per (scene, view)."""
    out = []
    for name in (FLAT_SCENE, *RELIEF_SCENES):
        scene = load_scene(SUITE_DIR / f"{name}.toml")
        out.extend(drive.settings_of(scene, **TRUTH_OPTIONS))
    return out


# -- the NaN probe ---------------------------------------------------------------------------

PROBE_TEMPLATE = """\
// NaN probe of pom-study grade (generated): the method under test, with NaN or Inf
// results turned into something visible, so that a second render shows where they were.
#define parallax gradeUserParallax
#define shadow gradeUserShadow
#include "{name}"
#undef parallax
#undef shadow

vec3 parallax(vec2 uv, vec3 viewTS, float depthScale{entry_param}) {{
    vec3 hit = gradeUserParallax(uv, viewTS, depthScale{entry_arg});
    if (any(isnan(hit)) || any(isinf(hit))) return vec3(uv, 0.0);
    return hit;
}}

float shadow(vec2 uv, float depth, vec3 lightTS, float depthScale) {{
    float v = gradeUserShadow(uv, depth, lightTS, depthScale);
    if (isnan(v) || isinf(v)) return 0.5;
    return v;
}}
"""


def write_probe(method_path: Path, folder: Path) -> Path | None:
    """The probe wrapper of a method file, or None where its name cannot be included.

    A method file may include only files of its own folder (or built-ins), so the probe is
    written beside a copy of the method's files in ``folder``: the method file and every
    file it includes from its folder, at the same paths relative to that folder."""
    import pom_gl
    from pom_gl.glsl import load_user, method_tree

    src = load_user(method_path)
    if '"' in src.path.name:
        return None
    copy = folder / "method"
    copied = set()
    for f, _ in method_tree(src):
        if f.builtin or f.path is None:
            continue
        rel = f.path.relative_to(src.root)
        (copy / rel).parent.mkdir(parents=True, exist_ok=True)
        (copy / rel).write_text(f.text, encoding="utf-8", newline="")
        copied.add(rel.as_posix())
    probe = "nan_probe.glsl"
    while probe in copied:
        probe = "_" + probe
    path = copy / probe
    # the probe keeps the method's interface: with side entry (docs/methods.md) or without
    side = pom_gl.method_info(method_path).side_entry
    path.write_text(PROBE_TEMPLATE.format(
        name=src.path.name, entry_param=", float entryDepth" if side else "",
        entry_arg=", entryDepth" if side else ""), encoding="utf-8")
    return path


# -- per-view measurement --------------------------------------------------------------------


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


def _entry(setting: drive.Setting) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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
    counts over the evaluated pixels (see shadow_masks); where the method darkens anything,
    also how many of its dark pixels only the mirrored light (its direction's xy negated:
    the exact shadow of the surface function at the truth's visible points) explains, and
    how many only the truth's light explains. depth (h, w) is the map."""
    from pom_gl import reference

    if not setting.shadows:
        return
    ev, t_dark, m_dark = shadow_masks(setting, truth_bufs, bufs, err)
    vm.shadowed_px = int((ev & t_dark).sum())
    vm.shadow_missed_px = int((ev & t_dark & ~m_dark).sum())
    vm.shadow_false_px = int((ev & ~t_dark & m_dark).sum())
    vm.shadow_dark_px = int((ev & m_dark).sum())
    if vm.shadow_dark_px:
        lx, ly, lz = setting.light.direction()
        mirror = np.zeros_like(ev)
        mirror[ev] = reference.exact_shadow(depth, truth_bufs["uv"][ev], (-lx, -ly, lz),
                                            setting.scene.depth_scale)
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
        vm.layer_texels = float(ray_texels / _steps(vm))


LAYER_PROBE_DEPTHS = (0.25, 0.75)  # the constant maps march_layers renders the method on


def march_layers(setting: drive.Setting, method: str, cache: Cache) -> float | None:
    """The layer count of a method's view march on a view, measured, not guessed from its
    most fetches (those count the fetches before the loop and in a refinement too: a
    32-layer march looked like 28 layers).

    The method is rendered from the view on two constant maps, depth 0.25 and 0.75 (one
    corner texel each at 0 and 1, so that the map's range gives no early exit). A
    linear march of n layers stops at the first layer at or below the surface, about
    0.25 n and 0.75 n layers in; what it fetches before its loop and in its refinement is
    the same on both, so n = 2 x (median fetches at 0.75 - median at 0.25). None where the
    view covers no pixel on both maps, or where the fetches do not grow with depth (an
    accelerated method, which jumps over a constant map)."""
    import pom_gl

    r = drive.renderer()
    shape = drive.depth_map(setting.scene, cache).shape
    frame, _ = drive.requests(setting)
    no_light = pom_gl.LightRequest.of(None)
    geometry = setting.scene.surface.geometry(drive.surface_of(setting.scene, cache))
    medians = []
    for level in LAYER_PROBE_DEPTHS:
        depth = np.full(shape, level, np.float32)
        depth[0, 0], depth[-1, -1] = 0.0, 1.0  # the map's range is [0, 1]: no early exit
        hf = r.heightfield(depth)
        for kind in r.aux_kinds(method, surface=setting.curved):
            r.set_aux(hf, kind, drive.aux_map(depth, kind, cache))
        bufs, _ = r.draw(hf, frame, no_light, method, {}, geometry=geometry)
        cov = bufs["coverage"]
        if not cov.any():
            return None
        medians.append(float(np.median(bufs["fetches_view"][cov])))
    layers = (medians[1] - medians[0]) / (LAYER_PROBE_DEPTHS[1] - LAYER_PROBE_DEPTHS[0])
    return layers if layers >= 2.0 else None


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
    (median, depth units). shape is the depth map's (H, W); delta (H, W, 2) as _entry."""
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
    uv0, delta, inside = _entry(setting)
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


# -- criteria ------------------------------------------------------------------------------


@dataclass
class CriterionResult:
    """One rubric line as graded: points, the numbers, and what the feedback says. ``defects``
    are the names of the :data:`DEFECTS` classes found that this line's symptoms name."""

    name: str
    title: str
    points: float
    max_points: float
    explanation: str
    thresholds: str
    measured: dict[str, Any] = field(default_factory=dict)
    symptoms: list[str] = field(default_factory=list)
    views: list[str] = field(default_factory=list)
    zeroed: str | None = None
    defects: list[str] = field(default_factory=list)


def _views_of(c: Criterion, views: list[ViewMeasure]) -> list[ViewMeasure]:
    scenes = (FLAT_SCENE,) if c.name == "flat" else RELIEF_SCENES
    return [v for v in views if v.scene in scenes and v.view in c.views]


def _r(x: float | None, nd: int = 3) -> float | None:
    return None if x is None else float(round(x, nd))


def _pct(x: float) -> str:
    return f"{100 * x:.1f}%"


def _where(items: list[tuple[str, int]]) -> str:
    total = sum(n for _, n in items)
    shown = ", ".join(f"{lbl}: {n}" for lbl, n in items[:3])
    more = f", ... ({len(items)} views)" if len(items) > 3 else ""
    return f"{total} px ({shown}{more})"


def _gate(c: Criterion, vs: list[ViewMeasure]) -> str | None:
    """Why a criterion is zero whatever its numbers: NaN or a loop that did not end."""
    reasons = []
    nan = [(v.label, v.nan_px) for v in vs if v.nan_px]
    if nan:
        reasons.append(f"parallax() returned NaN or Inf at {_where(nan)}")
    if c.name == "shadow":
        snan = [(v.label, v.shadow_nan_px) for v in vs if v.shadow_nan_px]
        if snan:
            reasons.append(f"shadow() returned NaN or Inf at {_where(snan)}")
    loops = [(v.label, v.loop_budget_px) for v in vs if v.loop_budget_px]
    if loops:
        reasons.append(f"a loop {_loop_where(vs)} did not end at {_where(loops)}; pom_gl "
                       "stopped it after POM_LOOP_BUDGET = 4096 iterations")
    return "; ".join(reasons) or None


def _loop_where(vs: list[ViewMeasure]) -> str:
    """Which function's loop ran out of the budget: parallax() (the frame notes it before
    shadow() runs), shadow(), or both, on different pixels."""
    light = sum(v.loop_budget_shadow_px for v in vs)
    view = sum(v.loop_budget_px for v in vs) - light
    return ("in parallax() and in shadow()" if view and light else
            "in shadow()" if light else "in parallax()")


def _unmeasured(res: CriterionResult, why: str) -> float:
    """Zero points for a criterion measured on no pixels, and the line that says why: no
    pixel is no evidence, so it earns nothing (a method that discards every fragment once
    got the full shadow and cost points, whose errors over no pixels were 0)."""
    res.zeroed = f"measured on no pixels: {why}"
    res.symptoms.append(f"Zero points: {res.zeroed}.")
    return 0.0


def score_flat(c: Criterion, vs: list[ViewMeasure], res: CriterionResult) -> float:
    """The mean per-pixel flat score (:func:`flat_pixel_score`); full from 0.999."""
    fracs = [v.flat_unchanged if v.flat_unchanged is not None else 0.0 for v in vs]
    frac = float(np.mean(fracs)) if fracs else 0.0
    res.measured = {"unchanged": {v.label: _r(v.flat_unchanged, 4) for v in vs},
                    "uv_move_max_texels": {v.label: _r(v.flat_uv_max, 4) for v in vs},
                    "uv_move_median_texels": {v.label: _r(v.flat_uv_median, 4) for v in vs},
                    "along_ray_median": {v.label: _r(v.flat_along_ray, 4) for v in vs},
                    "depth_returned_max": {v.label: _r(v.flat_depth_max, 4) for v in vs},
                    "coverage_changed_px": {v.label: v.flat_coverage_diff_px for v in vs}}
    return 1.0 if frac >= 0.999 else frac


def _parallax_view_scores(vs: list[ViewMeasure], res: CriterionResult) -> dict[str, float]:
    """Each view's score, by label: log-scaled from UV_FULL_P95 down to the error plain
    texturing would make; 0 where the method covers under MIN_COVERAGE of the patch."""
    scores = {}
    for v in vs:
        if v.coverage < MIN_COVERAGE or v.uv_p95 is None:
            scores[v.label] = 0.0
            res.symptoms.append(f"At {v.label} your method covers only {_pct(v.coverage)} of "
                                "the surface the truth sees through the patch: the view "
                                "scores 0.")
            continue
        scores[v.label] = log_score(v.uv_p95, UV_FULL_P95, v.no_parallax_p95 or 0.0)
    return scores


def score_parallax(c: Criterion, vs: list[ViewMeasure], res: CriterionResult) -> float:
    scores = _parallax_view_scores(vs, res)
    res.measured = {
        "uv_err_p95_texels": {v.label: _r(v.uv_p95) for v in vs},
        "uv_err_mean_texels": {v.label: _r(v.uv_mean) for v in vs},
        "full_at_texels": UV_FULL_P95,
        "zero_at_texels": {v.label: _r(v.no_parallax_p95) for v in vs},
        "shift_ratio": {v.label: _r(v.shift_ratio) for v in vs},
        "layer_texels": {v.label: _r(v.layer_texels) for v in vs},
        "view_fetches_max": {v.label: _r(v.fetches_view_max, 1) for v in vs},
        "march_layers": {v.label: _r(v.layers, 1) for v in vs},
        "hit_below_surface": {v.label: _r(v.surface_gap, 4) for v in vs},
        "uv_ahead_of_depth": {v.label: _r(v.ray_gap, 4) for v in vs},
        "coverage": {v.label: _r(v.coverage) for v in vs},
        "view_scores": {k: _r(s) for k, s in scores.items()},
    }
    return float(np.mean(list(scores.values()))) if scores else 0.0


def score_depth(c: Criterion, vs: list[ViewMeasure], res: CriterionResult) -> float:
    deep = sum(v.deep_px for v in vs)
    reached = sum(v.deep_reached for v in vs)
    frac = reached / deep if deep else 1.0
    returned = [v.deepest_returned for v in vs if v.deepest_returned is not None]
    truth = [v.deepest_truth for v in vs if v.deepest_truth is not None]
    res.measured = {
        "deep_px": {v.label: v.deep_px for v in vs},
        "reached_px": {v.label: v.deep_reached for v in vs},
        "reached": _r(frac, 4),
        "deepest_returned": _r(max(returned)) if returned else None,
        "deepest_truth": _r(max(truth)) if truth else None,
        "full_at": DEEP_FULL,
    }
    if not deep:
        return _unmeasured(res, "the truth sees no deep pixel in these views")
    return min(1.0, frac / DEEP_FULL)


def score_silhouette(c: Criterion, vs: list[ViewMeasure], res: CriterionResult) -> float:
    false_px = sum(v.sil_false_px for v in vs)
    holes = sum(v.sil_holes_in_px for v in vs)
    union = sum(v.sil_union_in_px for v in vs)
    err = (false_px + holes) / union if union else 0.0
    zero = sum(v.quad_false_px for v in vs) / max(sum(v.quad_union_px for v in vs), 1)
    res.measured = {
        "false_surface_px": {v.label: v.sil_false_px for v in vs},
        "holes_in_patch_px": {v.label: v.sil_holes_in_px for v in vs},
        "error_in_patch": _r(err, 4),
        "full_at": SIL_FULL,
        "zero_at": _r(zero, 4),
        "sil_1miou": {v.label: _r(v.metrics.get("sil_1miou"), 4) for v in vs},
    }
    if not union:
        return _unmeasured(res, "neither your method nor the truth covers a pixel of the patch")
    return linear_score(err, SIL_FULL, zero) if zero > SIL_FULL else float(err <= SIL_FULL)


def score_shadow(c: Criterion, vs: list[ViewMeasure], res: CriterionResult) -> float:
    shadowed = sum(v.shadowed_px for v in vs)
    missed = sum(v.shadow_missed_px for v in vs)
    false_px = sum(v.shadow_false_px for v in vs)
    err = (missed + false_px) / shadowed if shadowed else None
    res.measured = {
        "truth_shadowed_px": {v.label: v.shadowed_px for v in vs},
        "missed_px": {v.label: v.shadow_missed_px for v in vs},
        "false_px": {v.label: v.shadow_false_px for v in vs},
        "dark_only_under_mirrored_light_px": {v.label: v.shadow_mirror_only_px for v in vs},
        "light_fetches_per_px": {v.label: _r(v.fetches_light_mean, 2) for v in vs},
        "wrong_per_shadowed_px": _r(err, 4),
        "full_at": SHADOW_FULL,
        "zero_at": SHADOW_ZERO,
        **{k: {v.label: _r(v.metrics.get(k), 4) for v in vs}
           for k in ("shadow_disagree", "shadow_occl_disagree", "shadow_term_disagree")},
    }
    if not shadowed:
        return _unmeasured(res, "no pixel the truth shows in cast shadow is one your method "
                                "covers, finds within a texel and faces the light at")
    return linear_score(err, SHADOW_FULL, SHADOW_ZERO)


def score_cost(c: Criterion, vs: list[ViewMeasure], res: CriterionResult) -> float:
    per_view = [v.fetches_mean for v in vs if v.fetches_mean is not None]
    mean = float(np.mean(per_view)) if per_view else None
    res.measured = {
        "fetches_per_px": _r(mean, 2),
        "fetches_per_px_by_view": {v.label: _r(v.fetches_mean, 2) for v in vs},
        "fetches_max": {v.label: v.metrics.get("fetches_max") for v in vs},
        "full_at": FETCH_BUDGET,
        "zero_at": FETCH_ZERO,
    }
    if not per_view:
        return _unmeasured(res, "your method covers no pixel, so no fetch per covered pixel "
                                "was counted")
    return linear_score(mean, FETCH_BUDGET, FETCH_ZERO)


SCORERS = {"flat": score_flat, "parallax_moderate": score_parallax,
           "parallax_grazing": score_parallax, "depth": score_depth,
           "silhouette": score_silhouette, "shadow": score_shadow, "cost": score_cost}


def score_criteria(views: list[ViewMeasure],
                   params: dict[str, Any] | None = None) -> list[CriterionResult]:
    """Every rubric line scored, then the defect classes that explain the lost points
    (:func:`diagnose`; ``params`` are the method's declared parameter defaults)."""
    out = []
    for c in RUBRIC:
        vs = _views_of(c, views)
        res = CriterionResult(c.name, c.title, 0.0, c.points, c.explanation, c.thresholds,
                              views=[v.label for v in vs])
        s = SCORERS[c.name](c, vs, res)
        gate = _gate(c, vs)
        if gate:
            res.zeroed = gate
            res.symptoms = [f"Zero points: {gate}."]
            s = 0.0
        res.points = round(c.points * s, 1)
        out.append(res)
    diagnose(views, out, params or {})
    return out


# -- defect classes ------------------------------------------------------------------------
# One home: each class of defect the grader can name is one row of DEFECTS, with the rubric
# lines whose feedback carries it, the words that name it there (unique to the class), what
# it measures (docs/assignment.md repeats these) and its test. A test reads the measured
# views only and returns the feedback sentence, with its numbers, or None.

STALE_TOL = 0.005           # depth units: a returned point this far off the surface (median)
LAYER_ERROR = 0.25          # an error "of the size of a layer": p95 >= this x a layer's span
COARSE_LAYER = 2.0          # texels: a layer of the view march spanning more is coarse


@dataclass
class Evidence:
    """What a defect test reads: the measured views, the criteria as scored (fraction of
    their points, by name) and the method's declared parameters."""

    views: list[ViewMeasure]
    scores: dict[str, float]
    params: dict[str, Any]
    target: str | None = None  # the rubric line a test's sentence will go to

    def target_views(self, vs: list[ViewMeasure]) -> list[ViewMeasure]:
        """Those of ``vs`` that the target line scores (all of them where none do), so a
        sentence quotes the numbers of the line it stands under."""
        names = next((c.views for c in RUBRIC if c.name == self.target), ())
        return [v for v in vs if v.view in names] or vs

    def relief(self, *names: str) -> list[ViewMeasure]:
        return [v for v in self.views if v.scene in RELIEF_SCENES
                and (not names or v.view in names)]

    def flat(self) -> list[ViewMeasure]:
        return [v for v in self.views if v.scene == FLAT_SCENE]

    def ratio(self, view: str) -> float | None:
        """The median shift ratio of the relief views named ``view``."""
        r = [v.shift_ratio for v in self.relief(view) if v.shift_ratio is not None]
        return float(np.median(r)) if r else None


@dataclass(frozen=True)
class Defect:
    """One class of defect: ``test`` returns the feedback sentence (containing ``words``) or
    None; the sentence goes to the first of ``criteria`` that lost points (none lost: the
    defect costs nothing and is not named). ``unless``: classes (earlier rows) that, when
    found, explain this one's evidence away."""

    name: str
    criteria: tuple[str, ...]
    words: str
    measures: str
    test: Callable[[Evidence], str | None]
    unless: tuple[str, ...] = ()


def _steps(v: ViewMeasure) -> float:
    """The view march's layer count on a view: measured (:func:`march_layers`) where it
    could be, else guessed from its most fetches (one is the entry)."""
    if v.layers is not None:
        return v.layers
    return max((v.fetches_view_max or 1.0) - 1.0, 1.0)


def _t_depth_as_height(e: Evidence) -> str | None:
    fl = [v for v in e.flat() if v.flat_depth_median is not None]
    if not fl or max(v.flat_depth_median for v in fl) < 0.5:
        return None
    d = max(v.flat_depth_median for v in fl)
    uv = max(v.flat_uv_median or 0.0 for v in fl)
    return (f"On the flat map (depth 0 everywhere) parallax() returns depth {d:.2f} (median) "
            f"and moves the UV {uv:.1f} texels: the depth read as a height (1 - D), so the "
            "flat top is taken for the bottom of the volume. The map stores depth: 0 is the "
            "top (docs/assignment.md).")


def _t_half_layer(e: Evidence) -> str | None:
    fl = [v for v in e.flat() if v.flat_uv_median is not None and v.flat_along_ray is not None]
    if not fl or any(v.flat_depth_median > FLAT_DEPTH_TOL for v in fl):
        return None
    if not all(v.flat_uv_median > FLAT_UV_TOL and 0.0 < v.flat_along_ray < 0.25 for v in fl):
        return None
    parts = ", ".join(f"{v.flat_uv_median:.2f} texels at {v.elevation:g} degrees "
                      f"({v.flat_along_ray:.3f} depth units along the ray, half a layer of "
                      f"{0.5 / v.flat_along_ray:.0f})" for v in fl)
    return (f"On the flat map the depth returned is 0 but the UV moves along the view ray: "
            f"{parts}. The search starts half a layer along the ray from the entry point "
            "(its first UV sample at uv - 0.5 * delta / n while its depth starts at 0): the "
            "UV and the depth of every sample are out of step by half a layer.")


def _t_flat_offset(e: Evidence) -> str | None:
    if e.scores.get("flat", 1.0) >= 0.999:
        return None
    fl = e.flat()
    uv = max((v.flat_uv_max or 0.0) for v in fl)
    dmax = max((v.flat_depth_max or 0.0) for v in fl)
    cov = sum(v.flat_coverage_diff_px for v in fl)
    return (f"On the flat map (depth 0 everywhere) the UV moves by up to {uv:.2f} texels, the "
            f"returned depth reaches {dmax:.2f} and {cov} px change coverage: where D = 0 a "
            "method must return the entry point itself at depth 0; is there an offset that "
            "does not scale with D?")


def _t_uv_sign(e: Evidence) -> str | None:
    r = [x for x in (e.ratio("moderate"), e.ratio("grazing")) if x is not None]
    if not r or max(r) > -0.3:
        return None
    return (f"The parallax shift points the wrong way: x{r[0]:.2f} of the truth's (median "
            "over the pixels that move). The ray marches the wrong way in UV: the point at "
            "depth d is uv0 - viewTS.xy / viewTS.z * depthScale * d (viewTS points toward "
            "the eye).")


def _t_no_divide_z(e: Evidence) -> str | None:
    r_mod, r_graz = e.ratio("moderate"), e.ratio("grazing")
    if r_mod is None or r_graz is None or not (r_graz < 0.8 and r_graz < r_mod - 0.1):
        return None
    return (f"The parallax shift shrinks toward grazing views: x{r_mod:.2f} of the truth's at "
            f"45 degrees, x{r_graz:.2f} at 15 degrees. A shift that shrinks with the view "
            "angle like viewTS.z (sin 45 = 0.71, sin 15 = 0.26) is the signature of an offset "
            "not divided by viewTS.z: the ray must move viewTS.xy / viewTS.z * depthScale in "
            "UV per unit of depth.")


def _t_no_parallax(e: Evidence) -> str | None:
    r = [x for x in (e.ratio("moderate"), e.ratio("grazing")) if x is not None]
    if not r or max(abs(x) for x in r) >= 0.05:
        return None
    return ("There is no parallax shift at all: the visible point is the entry point, "
            "wherever the truth's moves.")


def _t_first_layer(e: Evidence) -> str | None:
    vs = [v for v in e.relief() if v.fetches_view_max is not None
          and v.deepest_returned is not None]
    if not vs or any(v.fetches_view_max > 3 for v in vs):
        return None
    deepest = max(v.deepest_returned for v in vs)
    if not 0.0 < deepest <= 0.2:
        return None
    f = max(v.fetches_view_max for v in vs)
    return (f"The view march stops after its first layer: at most {f:.0f} fetches per pixel "
            f"and no returned depth below {deepest:.2f}, wherever the truth's visible point "
            "lies. Is a break or return outside the test for the surface?")


def _t_march_short(e: Evidence) -> str | None:
    vs = [v for v in e.relief() if v.deepest_returned is not None
          and v.deepest_truth is not None]
    short = [v for v in vs if v.deepest_returned < v.deepest_truth - 0.1]
    if not short:
        return None
    by = ", ".join(f"{v.deepest_returned:.2f} at {v.label} (truth {v.deepest_truth:.2f})"
                   for v in short[:4])
    reached = [v for v in vs if v not in short]
    if reached and max(v.deepest_returned for v in short) < min(
            v.deepest_returned for v in reached) - 0.1:
        why = ("it reaches the bottom at some views and not at others, where the march has "
               "more layers: a loop trip cap (a fixed iteration limit) below the layer count")
    else:
        why = "its layers do not span depths 0 to 1"
    return (f"The march stops before the deepest layers of the height volume: the deepest "
            f"point parallax() returns is {by}; {why}.")


def _moving(e: Evidence) -> list[ViewMeasure]:
    return [v for v in e.relief("moderate", "grazing") if v.surface_gap is not None
            and v.ray_gap is not None and v.ray_surface_gap_abs is not None]


def _t_stale_depth(e: Evidence) -> str | None:
    vs = _moving(e)
    stale = [v for v in vs if v.surface_gap_abs > STALE_TOL
             and v.ray_surface_gap_abs < 0.3 * v.surface_gap_abs]
    if not vs or len(stale) * 2 <= len(vs):
        return None
    gap = float(np.median([v.surface_gap for v in stale]))
    return (f"A stale depth: the UV you return is where the view ray meets the surface, but "
            f"the depth returned with it is not D at that UV (hit.z - D(hit.xy) = {gap:+.3f} "
            f"median, on {len(stale)} of {len(vs)} views): the depth of a layer, not of the "
            "refined point. Return the ray depth of the refined point; the light march starts "
            "from it.")


def _t_no_refinement(e: Evidence) -> str | None:
    vs = _moving(e)
    below = [v for v in vs if v.surface_gap > 0.2 / _steps(v)
             and abs(v.ray_gap) < 0.3 * v.surface_gap and v.uv_p95 is not None
             and v.layer_texels and v.uv_p95 >= LAYER_ERROR * v.layer_texels]
    if not vs or len(below) * 2 <= len(vs):
        return None
    v = max(e.target_views(below), key=lambda x: x.uv_p95)
    return (f"The hit is not refined between the layers: the returned point lies on the view "
            f"ray but below the surface (hit.z - D(hit.xy) = {v.surface_gap:.3f} median at "
            f"{v.label}, {v.surface_gap * _steps(v):.1f} of a layer of 1/{_steps(v):.0f}), "
            f"and the UV error (p95 {v.uv_p95:.2f} texels) is of the size of a layer's span "
            f"({v.layer_texels:.2f} texels). Refine between the last sample above the "
            "surface and the first below (POM's segment intersection, a binary or secant "
            "search).")


def _fixed_count(e: Evidence) -> tuple[float, float, float] | None:
    """(steps looking straight down, most steps at 15 degrees, median layer span there in
    texels) when the step count does not grow toward grazing views and the grazing error
    is of the size of a layer; else None."""
    tops = [_steps(v) for v in e.relief("top") if v.fetches_view_max is not None]
    graz = [v for v in e.relief("grazing") if v.fetches_view_max is not None
            and v.layer_texels is not None and v.uv_p95 is not None]
    if not tops or not graz:
        return None
    n_top, n_graz = max(tops), max(_steps(v) for v in graz)
    layer = float(np.median([v.layer_texels for v in graz]))
    big = max(v.uv_p95 / v.layer_texels for v in graz)
    if n_graz < 2 or n_graz > 1.25 * n_top or layer <= COARSE_LAYER or big < LAYER_ERROR:
        return None
    return n_top, n_graz, layer


def _pinned(e: Evidence) -> bool:
    lo, hi = e.params.get("min_steps"), e.params.get("max_steps")
    found = _fixed_count(e)
    return (found is not None and isinstance(lo, int) and isinstance(hi, int) and hi > lo
            and abs(found[0] - lo) <= 1)


def _t_pinned_steps(e: Evidence) -> str | None:
    if not _pinned(e):
        return None
    n_top, n_graz, layer = _fixed_count(e)
    return (f"The view march takes about {n_top:.0f} steps at every angle ({n_graz:.0f} at 15 "
            f"degrees), its min_steps = {e.params['min_steps']} although max_steps = "
            f"{e.params['max_steps']}: the step count is pinned at its minimum. At 15 degrees "
            f"a layer then spans about {layer:.1f} texels along the ray and the march steps "
            "over features; the count should grow toward grazing views (Tatarchuk 2006: "
            "mix(max_steps, min_steps, viewTS.z)).")


def _t_fixed_steps(e: Evidence) -> str | None:
    found = _fixed_count(e)
    if found is None or _pinned(e):
        return None
    n_top, n_graz, layer = found
    return (f"The view march is fixed at about {n_top:.0f} steps at every angle ({n_graz:.0f} "
            f"at 15 degrees): there a layer spans about {layer:.1f} texels along the ray, and "
            "the error is of that size. Let the step count grow toward grazing views "
            "(Tatarchuk 2006: mix(max_steps, min_steps, viewTS.z)).")


def _t_no_march(e: Evidence) -> str | None:
    graz = [v for v in e.relief("grazing") if v.fetches_view_max is not None]
    if not graz or max(v.fetches_view_max for v in graz) > 2:
        return None
    most = max(v.fetches_view_max for v in graz)
    fetches = ("No height fetch" if most == 0 else
               f"At most {most:.0f} height fetch{'es' if most > 1 else ''}")
    return (f"{fetches} per pixel on the view ray: the method does not march, so it "
            "cannot find where the ray meets the surface; occlusion is missed and the error "
            "grows at grazing views.")


def _t_coarse(e: Evidence) -> str | None:
    graz = [v for v in e.relief("grazing") if v.layer_texels is not None
            and v.uv_p95 is not None]
    coarse = [v for v in graz if v.layer_texels > COARSE_LAYER
              and v.uv_p95 >= LAYER_ERROR * v.layer_texels]
    if not coarse:
        return None
    v = max(coarse, key=lambda x: x.uv_p95)
    return (f"At 15 degrees a layer of the view march spans about {v.layer_texels:.1f} texels "
            f"along the ray and the error is of that size (p95 {v.uv_p95:.2f} texels at "
            f"{v.label}): the march is too coarse to resolve the relief; take more steps at "
            "grazing views.")


def _t_shift_short(e: Evidence) -> str | None:
    r = e.ratio("grazing")
    if r is None or not 0.05 <= r < 0.85:
        return None
    return f"The parallax shift is too short: x{r:.2f} of the truth's (median over the pixels " \
           "that move)."


def _t_overshoot(e: Evidence) -> str | None:
    r = e.ratio("grazing")
    if r is None or r <= 1.2:
        return None
    return (f"The parallax shift overshoots: x{r:.2f} of the truth's. The UV moves too far "
            "along the view ray, as single-step parallax mapping does wherever the depth "
            "changes along the ray.")


def _shadow_views(e: Evidence) -> list[ViewMeasure]:
    names = next(c.views for c in RUBRIC if c.name == "shadow")
    return e.relief(*names)


def _light_fetches(vs: list[ViewMeasure]) -> float:
    f = [v.fetches_light_mean for v in vs if v.fetches_light_mean is not None]
    return float(np.mean(f)) if f else 0.0


def _t_shadow_none(e: Evidence) -> str | None:
    vs = _shadow_views(e)
    shadowed = sum(v.shadowed_px for v in vs)
    if not shadowed or sum(v.shadow_dark_px for v in vs) or _light_fetches(vs) > 0:
        return None
    return (f"No self-shadowing: shadow() returns 1 without a single light fetch, so none of "
            f"the {shadowed} pixels the truth shows in cast shadow is dark. March the light "
            "ray from the visible point toward the light (docs/assignment.md).")


def _t_shadow_never_dark(e: Evidence) -> str | None:
    vs = _shadow_views(e)
    shadowed = sum(v.shadowed_px for v in vs)
    if not shadowed or sum(v.shadow_dark_px for v in vs) or _light_fetches(vs) <= 0:
        return None
    return (f"shadow() marches the light ray but never darkens: {_light_fetches(vs):.1f} "
            f"light fetches per pixel, and none of the {shadowed} pixels the truth shows in "
            "cast shadow is dark. Its occlusion test can never succeed: compare the light "
            "ray's depth with the surface's depth, both in [0, 1].")


def _t_light_sign(e: Evidence) -> str | None:
    vs = _shadow_views(e)
    shadowed = sum(v.shadowed_px for v in vs)
    mirror = sum(v.shadow_mirror_only_px for v in vs)
    truth = sum(v.shadow_truth_only_px for v in vs)
    if not shadowed or mirror < 0.2 * shadowed or mirror < 2 * truth:
        return None
    return (f"The light march looks for blockers away from the light: {mirror} of your dark "
            f"pixels are shadows of the mirrored light (its direction's xy negated) and not of "
            f"the real one, against {truth} that only the real light explains. The light ray "
            "climbs toward the light: uv + lightTS.xy / lightTS.z * depthScale * t.")


def _t_shadow_missed(e: Evidence) -> str | None:
    vs = _shadow_views(e)
    shadowed = sum(v.shadowed_px for v in vs)
    missed = sum(v.shadow_missed_px for v in vs)
    if not shadowed or missed <= 0.3 * shadowed:
        return None
    return (f"{_pct(missed / shadowed)} of the cast shadows are missed: the light march does "
            "not find the blockers (too few steps, or it skips them).")


def _t_shadow_acne(e: Evidence) -> str | None:
    vs = _shadow_views(e)
    shadowed = sum(v.shadowed_px for v in vs)
    false_px = sum(v.shadow_false_px for v in vs)
    if not shadowed or false_px <= 0.3 * shadowed:
        return None
    return (f"{false_px} px are dark where the truth is lit ({false_px / shadowed:.2f} per "
            "truth-shadowed pixel): shadow acne. The light march starts below the surface (a "
            "view march that returns the first sample under it) or has no bias.")


def _silhouette(e: Evidence) -> tuple[int, int, int]:
    vs = e.relief(*next(c.views for c in RUBRIC if c.name == "silhouette"))
    return (sum(v.sil_false_px for v in vs), sum(v.sil_holes_in_px for v in vs),
            sum(v.sil_union_in_px for v in vs))


def _t_sil_kept(e: Evidence) -> str | None:
    false_px, _, union = _silhouette(e)
    if not union or false_px <= 0.005 * union:
        return None
    return (f"{false_px} px are kept where the truth sees nothing: there the ray leaves the "
            "height volume through the patch's side, and the returned UV should lie outside "
            "[0,1]^2 (the frame then discards the fragment). A shift that is too short near "
            "the edges keeps them.")


def _t_sil_holes(e: Evidence) -> str | None:
    _, holes, union = _silhouette(e)
    if not union or holes <= 0.005 * union:
        return None
    return (f"{holes} px inside the patch are discarded where the truth sees the surface: the "
            "returned UV left [0,1]^2 (a shift too long) or was not a number.")


def _t_over_budget(e: Evidence) -> str | None:
    vs = e.relief(*next(c.views for c in RUBRIC if c.name == "cost"))
    f = [v.fetches_mean for v in vs if v.fetches_mean is not None]
    mean = float(np.mean(f)) if f else 0.0
    if mean <= FETCH_BUDGET:
        return None
    return (f"{mean:.1f} height fetches per pixel on average, over the budget of "
            f"{FETCH_BUDGET:g}: fewer linear steps with a refinement (secant or binary) reach "
            "the same accuracy for less.")


_CONVENTION = ("depth_as_height", "half_layer_start", "uv_sign_flip")
_MARCH = ("no_parallax", "first_layer", "march_short")
_SHIFT = (*_CONVENTION, "no_divide_z", *_MARCH)

DEFECTS: tuple[Defect, ...] = (
    Defect("depth_as_height", ("flat",), "depth read as a height",
           "flat map: the median depth returned is 0.5 or more (a flat top taken for the "
           "bottom)", _t_depth_as_height),
    Defect("half_layer_start", ("flat",), "starts half a layer along the ray",
           "flat map: depth 0 returned, the UV moved along the view ray by less than a "
           "quarter of the ray's depth (half a layer: 0.5 / n)", _t_half_layer,
           unless=("depth_as_height",)),
    Defect("flat_offset", ("flat",), "an offset that does not scale with D",
           "flat map: anything else that changes (coverage, UV, depth)", _t_flat_offset,
           unless=("depth_as_height", "half_layer_start")),
    Defect("uv_sign_flip", ("parallax_moderate", "parallax_grazing"), "marches the wrong way",
           "relief views at 45 and 15 degrees: the median ratio of your shift to the truth's "
           "(projected on it) is below -0.3", _t_uv_sign, unless=("depth_as_height",)),
    Defect("no_parallax", ("parallax_moderate", "parallax_grazing"), "no parallax shift at all",
           "shift ratio within 0.05 of 0 at 45 and 15 degrees", _t_no_parallax,
           unless=_CONVENTION),
    Defect("first_layer", ("depth", "parallax_moderate", "parallax_grazing"),
           "stops after its first layer",
           "every relief view: at most 3 view fetches per pixel, returned depths all in "
           "(0, 0.2]", _t_first_layer, unless=(*_CONVENTION, "no_parallax")),
    Defect("march_short", ("depth", "parallax_grazing", "parallax_moderate"),
           "stops before the deepest layers",
           "per relief view: the deepest depth returned is over 0.1 above the truth's deepest "
           "visible point (a trip cap when it reaches the bottom at other views)",
           _t_march_short, unless=(*_CONVENTION, "no_parallax", "first_layer")),
    Defect("no_divide_z", ("parallax_grazing", "parallax_moderate"), "not divided by viewTS.z",
           "shift ratio at 15 degrees under 0.8 and 0.1 below the ratio at 45 degrees",
           _t_no_divide_z, unless=(*_CONVENTION, *_MARCH)),
    Defect("stale_depth", ("depth", "shadow", "parallax_moderate", "parallax_grazing"),
           "a stale depth",
           "views at 45 and 15 degrees: median |hit.z - D(hit.xy)| over 0.005 while the ray "
           "depth of hit.xy (where the ray is at that UV) is within 0.3 of that of "
           "D(hit.xy): the UV is on the surface, the depth is not", _t_stale_depth,
           unless=_SHIFT),
    Defect("no_refinement", ("parallax_moderate", "parallax_grazing", "depth"),
           "not refined between the layers",
           "views at 45 and 15 degrees: the returned point on its view ray but below the "
           "surface by over 0.2 of a layer (median hit.z - D(hit.xy)), and the p95 UV error "
           f"at least {LAYER_ERROR} of a layer's span", _t_no_refinement, unless=_SHIFT),
    Defect("pinned_steps", ("parallax_grazing",), "pinned at its minimum",
           "the most view fetches at 15 degrees at most 1.25 x those looking straight down, a "
           f"layer over {COARSE_LAYER:g} texels there, the p95 error at least {LAYER_ERROR} of "
           "it, and that count is the declared min_steps (under max_steps)", _t_pinned_steps,
           unless=_SHIFT),
    Defect("fixed_steps", ("parallax_grazing",), "fixed at about",
           "as pinned_steps, with a count that is not a declared min_steps", _t_fixed_steps,
           unless=(*_SHIFT, "pinned_steps")),
    Defect("no_march", ("parallax_grazing",), "does not march",
           "at most 2 view fetches per pixel at 15 degrees", _t_no_march,
           unless=("first_layer",)),
    Defect("coarse_layers", ("parallax_grazing",), "too coarse",
           f"at 15 degrees a layer over {COARSE_LAYER:g} texels and a p95 error of at least "
           f"{LAYER_ERROR} of it, the count growing toward grazing views", _t_coarse,
           unless=(*_SHIFT, "no_refinement", "pinned_steps", "fixed_steps", "no_march")),
    Defect("shift_short", ("parallax_grazing", "parallax_moderate"),
           "the parallax shift is too short",
           "shift ratio at 15 degrees in [0.05, 0.85)", _t_shift_short,
           unless=(*_SHIFT, "no_march")),
    Defect("overshoot", ("parallax_grazing", "parallax_moderate"), "overshoots",
           "shift ratio at 15 degrees over 1.2", _t_overshoot, unless=_SHIFT),
    Defect("shadow_none", ("shadow",), "no self-shadowing",
           "no pixel dark where the truth has cast shadows, and no light fetch",
           _t_shadow_none),
    Defect("shadow_never_dark", ("shadow",), "marches the light ray but never darkens",
           "no pixel dark where the truth has cast shadows, though light fetches are spent",
           _t_shadow_never_dark),
    Defect("light_sign", ("shadow",), "away from the light",
           "your dark pixels that only the mirrored light's exact shadows explain: at least "
           "0.2 per truth-shadowed pixel and twice those only the real light explains",
           _t_light_sign, unless=_SHIFT),
    Defect("shadow_missed", ("shadow",), "cast shadows are missed",
           "over 30% of the truth's cast-shadow pixels lit", _t_shadow_missed,
           unless=(*_SHIFT, "light_sign", "shadow_none", "shadow_never_dark")),
    Defect("shadow_acne", ("shadow",), "shadow acne",
           "dark pixels where the truth is lit: over 0.3 per truth-shadowed pixel",
           _t_shadow_acne, unless=(*_SHIFT, "stale_depth", "light_sign")),
    Defect("silhouette_kept", ("silhouette",), "kept where the truth sees nothing",
           "pixels you cover and the truth does not, inside the quad: over 0.5% of the union",
           _t_sil_kept, unless=(*_SHIFT, "no_march", "shift_short")),
    Defect("silhouette_holes", ("silhouette",), "discarded where the truth sees the surface",
           "pixels the truth covers inside the quad and you do not: over 0.5% of the union",
           _t_sil_holes, unless=(*_SHIFT, "overshoot")),
    Defect("over_budget", ("cost",), "over the budget",
           f"mean fetches per covered pixel over {FETCH_BUDGET:g}", _t_over_budget),
)


def diagnose(views: list[ViewMeasure], results: list[CriterionResult],
             params: dict[str, Any]) -> list[str]:
    """The defect classes found, in :data:`DEFECTS` order; each one's sentence is added to
    the first of its criteria that lost points and was not zeroed (NaN, endless loops).
    Where a criterion lost points and no class names why, a note says so (no defect)."""
    by = {r.name: r for r in results}
    e = Evidence(views, {r.name: r.points / r.max_points for r in results}, params)
    found: list[str] = []
    for d in DEFECTS:
        if any(u in found for u in d.unless):
            continue
        where = next((by[c] for c in d.criteria
                      if by[c].points < by[c].max_points and by[c].zeroed is None), None)
        if where is None:
            continue
        e.target = where.name
        sentence = d.test(e)
        if sentence is None:
            continue
        found.append(d.name)
        where.symptoms.append(sentence)
        where.defects.append(d.name)
    for r in results:
        if r.points < r.max_points and r.zeroed is None and not r.symptoms:
            r.symptoms.append(_unexplained(r, results, found, views))
    return found


def _unexplained(r: CriterionResult, results: list[CriterionResult], found: list[str],
                 views: list[ViewMeasure]) -> str:
    """The feedback of a line that lost points no class named on it: a class found on
    another line that can move this one too (its DEFECTS row lists this line), else what
    lowers this line's error, with its own numbers."""
    by_name = {d.name: d for d in DEFECTS}
    for name in found:
        if r.name in by_name[name].criteria:
            holder = next(x for x in results if name in x.defects)
            return (f"No defect is named on this line; {name}, named under "
                    f"\"{holder.title}\", also moves it and may account for these points.")
    vs = [v for v in views if v.label in r.views]
    advice = ADVICE.get(r.name)
    tip = advice(vs) if advice else None
    return ("No defect the grader knows explains the points lost here" +
            (f": {tip}" if tip else "; the numbers below show where the error is."))


def _advice_parallax(vs: list[ViewMeasure]) -> str | None:
    worst = max((v for v in vs if v.uv_p95 is not None), key=lambda v: v.uv_p95, default=None)
    if worst is None:
        return None
    layer = (f" with {_steps(worst):.0f} layers of {worst.layer_texels:.2f} texels each"
             if worst.layer_texels is not None else "")
    return (f"the p95 error is {worst.uv_p95:.2f} texels at {worst.label}{layer}. More "
            "layers at grazing views, or a refinement between the last sample above the "
            "surface and the first below (secant or binary), lowers it.")


def _advice_shadow(vs: list[ViewMeasure]) -> str | None:
    shadowed = sum(v.shadowed_px for v in vs)
    missed = sum(v.shadow_missed_px for v in vs)
    false_px = sum(v.shadow_false_px for v in vs)
    if not shadowed or not (missed or false_px):
        return None
    if false_px > missed:
        return (f"{false_px} px are dark where the truth is lit, against {missed} shadowed "
                "pixels missed: false shadows dominate. A shadow bias (start the light ray "
                "a little above the surface, or from the refined hit) removes them.")
    return (f"{missed} of the {shadowed} pixels the truth shows in cast shadow are lit: more "
            "light-march samples (about one per texel the light ray crosses) find thin "
            "blockers.")


def _advice_depth(vs: list[ViewMeasure]) -> str | None:
    deep = sum(v.deep_px for v in vs)
    if not deep:
        return None
    return (f"{deep - sum(v.deep_reached for v in vs)} of {deep} deep pixels are not "
            "reached within 0.05: the march must span depths 0 to 1 and refine its hit.")


ADVICE: dict[str, Callable[[list[ViewMeasure]], str | None]] = {
    "parallax_moderate": _advice_parallax, "parallax_grazing": _advice_parallax,
    "shadow": _advice_shadow, "depth": _advice_depth,
}


# -- the grade ---------------------------------------------------------------------------


@dataclass
class Grade:
    """The result of grading one method file."""

    file: str
    method: str
    status: str                      # "graded", "does not compile", "refused"
    total: float
    max_total: float
    criteria: list[CriterionResult]
    messages: list[str] = field(default_factory=list)
    views: list[ViewMeasure] = field(default_factory=list)
    defects: list[str] = field(default_factory=list)   # DEFECTS classes found, in order
    provenance: dict[str, Any] = field(default_factory=dict)
    page: str | None = None
    seconds: float = 0.0
    # the files the method includes: built-in ones by name ("methods/relief.glsl"), the
    # file's own by path relative to its folder
    includes: dict[str, list[str]] = field(default_factory=dict)

    def criterion(self, name: str) -> CriterionResult:
        return next(c for c in self.criteria if c.name == name)

    def to_json(self) -> dict[str, Any]:
        return _json_safe(asdict(self))


def _json_safe(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None if math.isnan(x) else ("inf" if x > 0 else "-inf")
    if isinstance(x, np.generic):
        return _json_safe(x.item())
    return x


def _zero_grade(file: str, method: str, status: str, message: str) -> Grade:
    criteria = [CriterionResult(c.name, c.title, 0.0, c.points, c.explanation, c.thresholds,
                                symptoms=[f"Zero points: {status}."], zeroed=status)
                for c in RUBRIC]
    return Grade(file=file, method=method, status=status, total=0.0, max_total=MAX_TOTAL,
                 criteria=criteria, messages=[message])


def resolve_method(name_or_path: str | Path) -> tuple[str, Path | None]:
    """(what to render, the file) for a built-in name or a path; FileNotFoundError for a
    path that does not exist."""
    import pom_gl

    s = str(name_or_path)
    if s in pom_gl.list_methods():
        return s, pom_gl.method_info(s).path
    p = Path(s).expanduser()
    if not p.is_file():
        raise FileNotFoundError(f"{p}: no such method file (and not a built-in method: "
                                f"{', '.join(pom_gl.list_methods())})")
    return str(p.resolve()), p.resolve()


def _provenance() -> dict[str, Any]:
    from study.gates.check import provenance

    return provenance()


class _ZeroGrade(Exception):
    """A method that scores zero during the suite: its status and the message to show."""

    def __init__(self, status: str, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message


def _render_or_zero(setting: drive.Setting, method: str,
                    cache: Cache) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """(buffers, stats) of the method on one setting; _ZeroGrade where it does not compile,
    is refused or cannot be rendered."""
    import pom_gl

    try:
        return drive.render_pom(setting, method, {}, cache)
    except pom_gl.ShaderCompileError as exc:
        raise _ZeroGrade("does not compile", f"Does not compile:\n{exc}") from exc
    except pom_gl.MethodRefused as exc:
        raise _ZeroGrade("refused", str(exc)) from exc
    except pom_gl.ShaderError as exc:
        raise _ZeroGrade("refused", f"Cannot be rendered: {exc}") from exc


def _measure_suite(method: str, path: Path | None, cache: Cache, images: bool
                   ) -> tuple[list[ViewMeasure], dict[str, dict[str, np.ndarray]], list[str]]:
    """(views, image strips by label when ``images``, messages): the method rendered and
    measured on every setting of the suite, with the NaN probe and, on the flat map, plain
    texturing beside it. _ZeroGrade where a render fails."""
    import pom_gl

    views: list[ViewMeasure] = []
    strips: dict[str, dict[str, np.ndarray]] = {}
    messages: list[str] = []
    with tempfile.TemporaryDirectory(prefix="pom-grade-") as tmp:
        probe_file = write_probe(path, Path(tmp)) if path is not None else None
        if probe_file is None:
            messages.append("NaN probe skipped: the file's name cannot be #included.")
        for setting in suite_settings():
            truth = drive.truth_of(setting, cache)
            bufs, stats = _render_or_zero(setting, method, cache)
            probe = None
            if probe_file is not None:
                try:
                    probe, _ = drive.render_pom(setting, str(probe_file), {}, cache)
                except pom_gl.ShaderError as exc:
                    messages.append(f"NaN probe failed to build ({exc}); NaN not checked.")
                    probe_file = None
            plain = None
            if setting.scene.name == FLAT_SCENE:
                plain, _ = drive.render_pom(setting, "flat", {}, cache)
            layers = march_layers(setting, method, cache) \
                if setting.scene.name in RELIEF_SCENES else None
            vm = measure_view(setting, cache, truth, bufs, stats, probe, plain, layers)
            views.append(vm)
            if images:
                strips[vm.label] = _images(setting, cache, truth, bufs)
    return views, strips, messages


def _suite_messages(views: list[ViewMeasure]) -> list[str]:
    """The page's messages on NaN, Inf and loops that did not end, summed over the views."""
    messages = []
    nan = sum(v.nan_px for v in views)
    if nan:
        messages.append(f"parallax() returned NaN or Inf at {nan} pixels (those fragments are "
                        "discarded): every criterion measured on such a view scores zero.")
    snan = sum(v.shadow_nan_px for v in views)
    if snan:
        messages.append(f"shadow() returned NaN or Inf at {snan} pixels.")
    loops = sum(v.loop_budget_px for v in views)
    if loops:
        messages.append(f"A loop {_loop_where(views)} did not end at {loops} pixels: pom_gl "
                        "stopped it after "
                        "POM_LOOP_BUDGET = 4096 iterations. Every loop must advance toward "
                        "its exit; every criterion measured on such a view scores zero.")
    return messages


def included_files(method: str) -> dict[str, list[str]]:
    """What a method includes (after the method checks): ``builtin``, the built-in files by
    name (``methods/relief.glsl``, ``march.glsl``), and ``own``, the file's own includes by
    path relative to its folder. A built-in graded by name lists what it includes."""
    from pom_gl.glsl import builtin_name, method_tree
    from pom_gl.methods import load_method

    src = load_method(method)
    builtin, own = [], []
    for f, _ in method_tree(src)[1:]:
        name = builtin_name(f)
        if name is not None:
            builtin.append(name)
        elif f.path is not None and src.root is not None:
            own.append(f.path.relative_to(src.root).as_posix())
    return {"builtin": builtin, "own": own}


def builtin_methods_refusal(file: str, includes: dict[str, list[str]]) -> str | None:
    """The message that refuses a file including a built-in method, under
    ``--no-builtin-methods`` (a course's setting); None where it includes none."""
    from pom_gl.glsl import BUILTIN_METHOD_FOLDERS

    methods = [n for n in includes.get("builtin", []) if n.startswith(BUILTIN_METHOD_FOLDERS)]
    if not methods:
        return None
    return (f"{file}: method file refused: it includes the built-in method "
            f"{', '.join(methods)}, and this grade does not allow built-in methods "
            "(--no-builtin-methods): write the method yourself; the library files "
            "(march.glsl, shadow.glsl, ...) may still be included")


def grade(name_or_path: str | Path, cache: Cache, out_dir: Path | None = None,
          builtin_methods: bool = True) -> Grade:
    """Grade one method (a built-in name or a .glsl path) on the fixed suite; with
    ``out_dir``, also write the feedback page, its images and ``grade.json`` there. With
    ``builtin_methods`` False (a course's ``--no-builtin-methods``), a file that includes a
    built-in method (``methods/*.glsl``) is refused with zero points."""
    import pom_gl

    t0 = time.perf_counter()
    method, path = resolve_method(name_or_path)
    shown = str(name_or_path)
    name = Path(method).stem if path is not None and method not in pom_gl.list_methods() \
        else method
    try:
        pom_gl.method_info(method)
        includes = included_files(method)
    except pom_gl.MethodRefused as exc:  # its message says "method file refused" once
        g = _zero_grade(shown, name, "refused", str(exc))
        return _finish(g, out_dir, t0)
    except pom_gl.ShaderError as exc:
        g = _zero_grade(shown, name, "refused", f"Method file cannot be composed: {exc}")
        return _finish(g, out_dir, t0)
    refusal = None if builtin_methods else builtin_methods_refusal(shown, includes)
    if refusal is not None:
        g = _zero_grade(shown, name, "refused", refusal)
        g.includes = includes
        return _finish(g, out_dir, t0)

    try:
        views, strips, messages = _measure_suite(method, path, cache, out_dir is not None)
    except _ZeroGrade as z:
        return _finish(_zero_grade(shown, name, z.status, z.message), out_dir, t0)
    criteria = score_criteria(views, dict(pom_gl.method_info(method).params))
    messages += _suite_messages(views)
    g = Grade(file=shown, method=name, status="graded",
              total=round(sum(c.points for c in criteria), 1), max_total=MAX_TOTAL,
              criteria=criteria, messages=messages, views=views,
              defects=[d for c in criteria for d in c.defects], includes=includes)
    return _finish(g, out_dir, t0, strips)


def _finish(g: Grade, out_dir: Path | None, t0: float,
            strips: dict[str, dict[str, np.ndarray]] | None = None) -> Grade:
    g.provenance = _provenance()
    if out_dir is not None:
        from study.core import buffers as buffers_mod

        out_dir = Path(out_dir)
        for v in g.views:
            for kind, img in (strips or {}).get(v.label, {}).items():
                rel = f"images/{v.scene}__{v.view}_{kind}.png"
                buffers_mod.save_png(out_dir / rel, img)
                v.images[kind] = rel
        page = out_dir / "index.html"
        g.page = str(page)
        g.seconds = time.perf_counter() - t0
        write_text_atomic(page, render_html(g))
        write_text_atomic(out_dir / "grade.json", json.dumps(g.to_json(), indent=1) + "\n")
    g.seconds = time.perf_counter() - t0
    return g


# -- pictures and the page -------------------------------------------------------------------


def _images(setting: drive.Setting, cache: Cache, truth, bufs) -> dict[str, np.ndarray]:
    """``view``: truth | yours (UV colors, darkened in shadow) | UV error | silhouette (the
    truth's pixels outside the patch quad, which no quad method covers, in dim blue);
    ``shadow``: truth visibility | yours | disagreement on the evaluated pixels (red
    missed, blue false; others dark gray)."""
    from study.core import buffers as buffers_mod
    from study.experiments.sweep import error_strip

    shape = drive.depth_map(setting.scene, cache).shape
    no_rad = {k: v for k, v in bufs.items() if k != "radiance"}
    t_no_rad = {k: v for k, v in truth.buffers.items() if k != "radiance"}
    strip = error_strip(t_no_rad, no_rad, shape)
    _, _, inside = _entry(setting)
    w = bufs["coverage"].shape[1]
    sil = strip[:, 3 * w:]
    sil[truth.buffers["coverage"] & ~inside & ~bufs["coverage"]] = buffers_mod.rgba8(
        np.array([[[0.1, 0.2, 0.4]]]))[0, 0]
    out = {"view": strip}
    shadow_views = next(c.views for c in RUBRIC if c.name == "shadow")
    if setting.shadows and setting.view.name in shadow_views:
        err = metrics.uv_error_texels(bufs["uv"], truth.buffers["uv"], shape)
        ev, t_dark, m_dark = shadow_masks(setting, truth.buffers, bufs, err)
        diff = np.zeros((*ev.shape, 3))
        diff[truth.buffers["coverage"] & bufs["coverage"]] = 0.2
        diff[ev] = 0.45
        diff[ev & t_dark & ~m_dark] = (1.0, 0.2, 0.1)
        diff[ev & ~t_dark & m_dark] = (0.1, 0.5, 1.0)
        out["shadow"] = np.concatenate([
            buffers_mod.picture(truth.buffers, "visibility"),
            buffers_mod.picture(bufs, "visibility"), diff], axis=1)
    return out


CSS = """
body { font-family: system-ui, sans-serif; max-width: 70em; margin: 2em auto; padding: 0 1em;
       color: #222; line-height: 1.45; }
table { border-collapse: collapse; margin: 0.6em 0; }
th, td { border-bottom: 1px solid #ddd; padding: 0.25em 0.7em; text-align: left;
         vertical-align: top; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
.total { font-size: 1.4em; font-weight: bold; }
.lost { color: #a40; }
.symptom { background: #fff4e5; border-left: 4px solid #e80; padding: 0.3em 0.7em;
           margin: 0.4em 0; }
.message { background: #fde; border-left: 4px solid #c03; padding: 0.3em 0.7em;
           white-space: pre-wrap; font-family: monospace; }
img { image-rendering: pixelated; width: 100%; max-width: 60em; display: block; }
figure { margin: 0.6em 0 1.2em 0; }
figcaption { font-size: 0.9em; color: #555; }
"""


def _e(x: Any) -> str:
    return html.escape(str(x))


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def render_html(g: Grade) -> str:
    """The feedback page: the total, the rubric table, then one section per criterion with
    its explanation, numbers, thresholds, symptoms and the images of its views."""
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>Grade: {_e(g.method)}"
             f"</title><style>{CSS}</style></head><body>",
             f"<h1>Grade of <code>{_e(g.file)}</code></h1>",
             f"<p class='total'>{g.total:g} / {g.max_total:g} points</p>",
             f"<p>Status: {_e(g.status)}. Graded by <code>pom-study grade</code> against the "
             "ray-traced truth (Mitsuba 3) of each view; the assignment and the rubric are in "
             "<code>docs/assignment.md</code>.</p>"]
    for m in g.messages:
        parts.append(f"<div class='message'>{_e(m)}</div>")
    parts.append(f"<p>{_e(includes_line(g))}</p>")
    if g.defects:
        parts.append("<p>Defect classes found (<code>docs/assignment.md</code>): "
                     + ", ".join(f"<code>{_e(d)}</code>" for d in g.defects) + "</p>")
    parts.append("<table><tr><th>criterion</th><th>points</th><th>thresholds</th></tr>")
    for c in g.criteria:
        lost = " class='num lost'" if c.points < c.max_points else " class='num'"
        parts.append(f"<tr><td><a href='#{c.name}'>{_e(c.title)}</a></td>"
                     f"<td{lost}>{c.points:g} / {c.max_points:g}</td><td>{_e(c.thresholds)}</td></tr>")
    parts.append(f"<tr><th>total</th><th class='num'>{g.total:g} / {g.max_total:g}</th><th></th>"
                 "</tr></table>")
    parts.append("<p>Images: truth | yours (UV as red/green, darkened in shadow) | UV error "
                 "(magma, 0 to 4 texels) | silhouette (gray both, red: you cover and the truth "
                 "does not, blue: the truth covers and you do not). Shadow images: truth "
                 "visibility | yours | disagreement (red: shadow missed, blue: false shadow)."
                 "</p>")
    views = {v.label: v for v in g.views}
    for c in g.criteria:
        parts.append(f"<h2 id='{c.name}'>{_e(c.title)}: {c.points:g} / {c.max_points:g}</h2>")
        parts.append(f"<p>{_e(c.explanation)}</p><p><b>Thresholds:</b> {_e(c.thresholds)}</p>")
        for s in c.symptoms:
            parts.append(f"<div class='symptom'>{_e(s)}</div>")
        if c.measured:
            parts.append(_measured_table(c.measured))
        for label in c.views:
            v = views.get(label)
            if v is None:
                continue
            kind = "shadow" if c.name == "shadow" and "shadow" in v.images else "view"
            if kind in v.images:
                parts.append(f"<figure><img src='{_e(v.images[kind])}' alt='{_e(label)}'>"
                             f"<figcaption>{_e(label)} (elevation {v.elevation:g} degrees)"
                             "</figcaption></figure>")
    prov = ", ".join(f"{k}: {v}" for k, v in g.provenance.items())
    parts.append(f"<hr><p><small>Rerun: <code>pom-study grade {_e(g.file)}</code>. {_e(prov)}. "
                 f"{g.seconds:.1f} s.</small></p></body></html>")
    return "\n".join(parts)


def _measured_table(measured: dict[str, Any]) -> str:
    scalars = {k: v for k, v in measured.items() if not isinstance(v, dict)}
    per_view = {k: v for k, v in measured.items() if isinstance(v, dict)}
    rows = []
    if per_view:
        labels = list(dict.fromkeys(lbl for d in per_view.values() for lbl in d))
        rows.append("<table><tr><th>measured</th>"
                    + "".join(f"<th>{_e(lbl)}</th>" for lbl in labels) + "</tr>")
        for k, d in per_view.items():
            rows.append(f"<tr><td>{_e(k)}</td>"
                        + "".join(f"<td class='num'>{_e(_fmt(d.get(lbl)))}</td>" for lbl in labels)
                        + "</tr>")
        rows.append("</table>")
    if scalars:
        rows.append("<table>" + "".join(f"<tr><td>{_e(k)}</td><td class='num'>{_e(_fmt(v))}"
                                        "</td></tr>" for k, v in scalars.items()) + "</table>")
    return "\n".join(rows)


def includes_line(g: Grade) -> str:
    """What the graded file included, in one sentence (the page and the text say it)."""
    from pom_gl.glsl import BUILTIN_METHOD_FOLDERS

    builtin = g.includes.get("builtin", [])
    own = g.includes.get("own", [])
    if not builtin and not own:
        return "Included files: none."
    parts = []
    if builtin:
        parts.append("built-in " + ", ".join(
            n + (" (a built-in method)" if n.startswith(BUILTIN_METHOD_FOLDERS) else "")
            for n in builtin))
    if own:
        parts.append("its own " + ", ".join(own))
    return "Included files: " + "; ".join(parts) + "."


def format_text(g: Grade) -> str:
    """The grade as a terminal table with the symptoms under it."""
    if g.status != "graded":  # no table of zeros: what went wrong is all there is to say
        lines = [f"pom-study grade {g.file}: {g.status}, 0 / {g.max_total:g} points"]
        lines.extend(f"  ! {line}" for m in g.messages for line in m.splitlines())
        return "\n".join(lines)
    lines = [f"pom-study grade {g.file}: {g.status}"]
    lines.extend(f"  ! {line}" for m in g.messages for line in m.splitlines())
    if g.includes:
        lines.append(f"  {includes_line(g)}")
    width = max(len(c.title) for c in g.criteria)
    for c in g.criteria:
        headline = "zero: see above" if c.zeroed else _headline(c)
        lines.append(f"  {c.title:<{width}}  {c.points:>5g} / {c.max_points:<3g}  {headline}")
    lines.append(f"  {'total':<{width}}  {g.total:>5g} / {g.max_total:<3g}")
    if g.defects:
        lines.append(f"defect classes found (docs/assignment.md): {', '.join(g.defects)}")
    symptoms = [(c.title, s) for c in g.criteria for s in c.symptoms]
    if symptoms and g.status == "graded":
        lines.append("what lost points:")
        lines.extend(f"  - {t}: {s}" for t, s in symptoms)
    return "\n".join(lines)


def _headline(c: CriterionResult) -> str:
    m = c.measured
    if not m:
        return ""
    if c.name == "flat":
        return "unchanged: " + ", ".join(_fmt(v) for v in m["unchanged"].values())
    if c.name.startswith("parallax"):
        return ("uv p95 " + "/".join(_fmt(v) for v in m["uv_err_p95_texels"].values())
                + f" texels (full <= {UV_FULL_P95}, zero at "
                + "/".join(_fmt(v) for v in m["zero_at_texels"].values()) + ")")
    if c.name == "depth":
        return f"deep pixels reached {_fmt(m['reached'])} (full >= {DEEP_FULL})"
    if c.name == "silhouette":
        return (f"in-patch 1-IoU {_fmt(m['error_in_patch'])} (full <= {SIL_FULL}, zero at "
                f"{_fmt(m['zero_at'])})")
    if c.name == "shadow":
        return (f"wrong per shadowed px {_fmt(m['wrong_per_shadowed_px'])} "
                f"(full <= {SHADOW_FULL}, zero >= {SHADOW_ZERO})")
    return f"{_fmt(m['fetches_per_px'])} fetches/px (full <= {FETCH_BUDGET:g}, zero >= {FETCH_ZERO:g})"


# -- the verb --------------------------------------------------------------------------------


def main(args) -> int:
    from study.core.paths import check_outputs, output_dir

    cache = Cache(args.cache_dir, enabled=not args.no_cache)
    out_dir = output_dir(args.out if args.out is not None else default_out(args.file), "--out")
    check_outputs(out_dir, ["index.html", "grade.json"], "--out")
    g = grade(args.file, cache, out_dir, builtin_methods=not args.no_builtin_methods)
    if args.json:
        print(json.dumps(g.to_json(), indent=1))
    else:
        print(format_text(g))
        print(f"feedback page: {g.page} ({g.seconds:.1f} s)")
    if g.status != "graded":  # the grade (0 points, the page) is written; the exit says why
        print(f"pom-study: error: {error_line(g)}", file=sys.stderr)
        return 1
    return 0


def error_line(g: Grade) -> str:
    """One line for a file that was not graded: the file, the status and the message, each
    once (a refusal's message already names the file and says "refused")."""
    why = " ".join(" ".join(g.messages).split()) or g.status
    if why.lower().startswith(g.status.lower() + ":"):  # "Does not compile: ..."
        why = why[len(g.status) + 1:].strip()
    names_file = any(str(f) in why for f in (g.file, Path(g.file).expanduser().resolve()))
    says_status = g.status.lower() in why.lower()
    head = "" if names_file else f"{g.file}: "
    head += "" if says_status else f"{g.status}: "
    return textwrap.shorten(head + why, 700)


def default_out(file: str) -> Path:
    """``results/grade/<name>`` for a built-in, ``results/grade/<stem>-<hash>`` for a file
    (the hash of its absolute path, so two ``method.glsl`` in different folders do not
    share a page)."""
    import hashlib
    import re

    import pom_gl
    from study.core.paths import MAX_NAME, check_name

    path = Path(str(file))
    if str(file) in pom_gl.list_methods():
        return Path("results") / "grade" / str(file)
    digest = hashlib.sha256(str(path.expanduser().resolve()).encode()).hexdigest()[:8]
    # the stem as a plain name (paths.check_name): other characters become _, no leading . or -
    stem = re.sub(r"[^A-Za-z0-9_.+-]", "_", path.stem).lstrip(".-")[:MAX_NAME - 9] or "method"
    return Path("results") / "grade" / check_name(f"{stem}-{digest}", "--out")
