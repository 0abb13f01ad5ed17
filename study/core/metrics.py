"""Per-render metrics: one function of (truth buffers, POM buffers), as docs/metrics.md
defines them, and the metric registry :data:`METRICS`, one :class:`Metric` record per
metric, from which the results columns, the gate's tolerances, the report's labels and
docs/metrics.md's table are derived (a new metric is one record there, its computation
in :func:`compute`, and ``pom-study check --update``).

All error statistics compare a POM render with the truth of the *same* view (same camera,
same light). Definitions (also in ``docs/metrics.md``):

* **Silhouette**: ``sil_1miou = 1 - |A and B| / |A or B|`` of the coverage masks (0 when both
  are empty); ``sil_false_px``: POM covers, truth does not; ``sil_hole_px``: the reverse.
* **Occlusion / parallax**: over pixels both cover, the UV error in texels of the height map,
  ``|(du * W, dv * H)|`` (Euclidean); mean, p95, p99, max, and the fraction above 1 texel.
* **Self-shadow**: over pixels both cover whose UV error is under 1 texel, the mean absolute
  visibility difference ``shadow_mad``; for a hard light (angular radius 0) also the fraction
  whose lit/unlit state (visibility > 0.5) disagrees, ``shadow_disagree``. Split by the
  light-facing test (a pixel *faces* the light in a renderer when its ``normal`` buffer,
  the normal that renderer's facing test used, has ``n . l > 0`` with ``l`` the light's
  central direction): ``shadow_occl_disagree``, pixels where both face the light and the
  lit state differs (did the light ray escape?), and ``shadow_term_disagree``, pixels where
  they disagree on facing and on the lit state (the terminator); both are fractions of the
  same compared pixels, so ``shadow_disagree = shadow_occl_disagree +
  shadow_term_disagree``. For every light ``shadow_occl_mad``: mean |visibility
  difference| over the compared pixels where both face the light.
* **Depth**: mean ``|t_pom - t_gt|`` over pixels both cover, in units of ``depth_scale * S``.
* **Image**: FLIP (LDR, on radiance clipped to [0, 1], linear input) and PSNR (peak 1, same
  clipped radiance, over all pixels) of ``radiance`` against the truth.
* **Cost**: height fetches per pixel (view + light) over the pixels POM covers: mean, p95, max.

A metric that does not apply is ``None`` (an empty cell), never 0.
"""

from __future__ import annotations

import argparse
import sys
import threading
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from study.core import flip_worker
from study.core.cache import arrays_digest, write_text_atomic

NEEDS = ("none", "shadows", "hard light", "image", "timing")
GROUPS = ("silhouette", "occlusion", "shadow", "depth", "image", "cost", "timing", "renderer")


@dataclass(frozen=True)
class Metric:
    """One metric, the one place it is declared: everything else (the results columns,
    the gate's tolerances, the report's labels, docs/metrics.md's table) is derived from
    :data:`METRICS`.

    ``name``: its column; ``unit``: of its values; ``lower_is_better``: its direction;
    ``tolerance``: the gate's ``(absolute, relative)`` (a value may move the bad way by
    ``absolute + relative * |baseline|``), None when it is not gated; ``label``: short, for
    figure axes; ``description``: one line for docs/metrics.md; ``needs``: what must hold
    for it to be computed (one of :data:`NEEDS`; else it is None, an empty cell);
    ``group``: the step of :attr:`computed_by` that computes it (one of :data:`GROUPS`);
    ``computed_by``: the dotted name of the function that computes it; ``plotted``: drawn
    against steps in the report's error-vs-steps figure; ``column``: a column of
    results.csv (False: a value only the gate keeps, from the renderer's stats)."""

    name: str
    unit: str
    lower_is_better: bool
    tolerance: tuple[float, float] | None
    label: str
    description: str
    needs: str = "none"
    group: str = "silhouette"
    computed_by: str = "study.core.metrics.compute"
    plotted: bool = False
    column: bool = True

    def __post_init__(self) -> None:
        if self.needs not in NEEDS:
            raise ValueError(f"metric {self.name!r}: needs {self.needs!r} is not one of "
                             f"{', '.join(NEEDS)}")
        if self.group not in GROUPS:
            raise ValueError(f"metric {self.name!r}: group {self.group!r} is not one of "
                             f"{', '.join(GROUPS)}")
        if self.tolerance is not None and (len(self.tolerance) != 2
                                           or min(self.tolerance) < 0):
            raise ValueError(f"metric {self.name!r}: tolerance {self.tolerance!r} is not "
                             f"(absolute, relative) with both >= 0")


# The registry, in the order of results.csv's metric columns (then the gate-only values).
# Tolerances are the gate's, in the metrics' own units on its 64 x 64 px images: one pixel
# of coverage is about 0.0005 of sil_1miou on a typical view; UV errors are in texels of a
# 64-texel map. They are wide enough for the noise between Mesa and Mitsuba builds (a pixel
# or two of coverage on an edge, float rounding in a march) and far below what a change of
# a method does (a step count 16 -> 4 moves uv_err_p95 by 10x). Fetch counts are
# deterministic: the maximum must not move at all, mean and p95 only by what one or two
# pixels of coverage change. Timings (gpu_ms, wall_ms) are not gated (None): they measure
# the machine, not the shader.
METRICS: tuple[Metric, ...] = (
    Metric("sil_1miou", "fraction", True, (0.002, 0.02), "silhouette 1 - IoU",
           "1 - IoU of the two coverage masks (0 when both are empty)", plotted=True),
    Metric("sil_false_px", "px", True, (3, 0.02), "false-surface pixels",
           "pixels POM covers and the truth does not (false surface)"),
    Metric("sil_hole_px", "px", True, (3, 0.02), "hole pixels",
           "pixels the truth covers and POM does not (holes)"),
    Metric("uv_err_mean", "texels", True, (0.005, 0.02), "UV error mean (texels)",
           "over pixels both cover: mean UV distance in texels of the height map, "
           "`|(du * W, dv * H)|`", group="occlusion"),
    Metric("uv_err_p95", "texels", True, (0.01, 0.03), "UV error p95 (texels)",
           "95th percentile of the same UV distance", group="occlusion", plotted=True),
    Metric("uv_err_p99", "texels", True, (0.03, 0.05), "UV error p99 (texels)",
           "99th percentile of the same UV distance", group="occlusion"),
    Metric("uv_err_max", "texels", True, (0.25, 0.10), "UV error max (texels)",
           "maximum of the same UV distance", group="occlusion"),
    Metric("uv_frac_gt1", "fraction", True, (0.002, 0.02), "UV error > 1 texel",
           "fraction of those pixels whose UV error exceeds 1 texel", group="occlusion"),
    Metric("shadow_mad", "visibility", True, (0.003, 0.03), "shadow mean |dV|",
           "over pixels both cover with UV error < 1 texel: mean |visibility difference|",
           needs="shadows", group="shadow", plotted=True),
    Metric("shadow_disagree", "fraction", True, (0.003, 0.03), "shadow: disagree (total)",
           "fraction of those pixels whose lit state (visibility > 0.5) differs",
           needs="hard light", group="shadow", plotted=True),
    Metric("shadow_occl_disagree", "fraction", True, (0.003, 0.03),
           "shadow: occlusion disagree",
           "fraction of the same pixels where both renderers face the light and the lit "
           "state differs (occlusion: does the light ray escape?)",
           needs="hard light", group="shadow", plotted=True),
    Metric("shadow_term_disagree", "fraction", True, (0.003, 0.03),
           "shadow: terminator disagree",
           "fraction of the same pixels where the renderers disagree on facing the light "
           "and the lit state differs (terminator)",
           needs="hard light", group="shadow", plotted=True),
    Metric("shadow_occl_mad", "visibility", True, (0.003, 0.03), "shadow: occlusion |dV|",
           "mean |visibility difference| over the compared pixels where both renderers "
           "face the light (empty where there are none)", needs="shadows", group="shadow"),
    Metric("depth_err_mean", "depth_scale * patch_size", True, (0.002, 0.02),
           "depth error mean",
           "mean |t_pom - t_truth| over pixels both cover, in units of "
           "`depth_scale * patch_size`", group="depth"),
    Metric("flip_mean", "FLIP", True, (0.002, 0.02), "FLIP mean",
           "mean LDR FLIP of the radiance, clipped to [0, 1] (linear input)",
           needs="image", group="image"),
    Metric("psnr", "dB", False, (0.1, 0.005), "PSNR (dB)",
           "PSNR in dB, peak 1, of the same clipped radiance over the whole image",
           needs="image", group="image"),
    Metric("fetches_mean", "fetches", True, (0.02, 0.001), "height fetches per pixel (mean)",
           "mean height fetches per pixel (view + light ray) over pixels POM covers",
           group="cost"),
    Metric("fetches_p95", "fetches", True, (0.5, 0.0), "height fetches per pixel (p95)",
           "95th percentile of the same fetch count", group="cost"),
    Metric("fetches_max", "fetches", True, (0.0, 0.0), "height fetches per pixel (max)",
           "maximum of the same fetch count", group="cost"),
    Metric("gpu_ms", "ms", True, None, "GPU ms",
           "GL timer-query time, recorded only where it means something (not on llvmpipe)",
           needs="timing", group="timing"),
    Metric("wall_ms", "ms", True, None, "frame time, wall ms",
           "wall time around render + `ctx.finish()`", needs="timing", group="timing"),
    Metric("loop_budget_px", "px", True, (0.0, 0.0), "pixels at the loop budget",
           "gate only (not a results column): pixels whose loops hit the iteration "
           "budget (0 for a sane method)", group="renderer",
           computed_by="pom_gl.renderer.Renderer.render", column=False),
)


def metric_columns(registry: tuple[Metric, ...] | None = None) -> tuple[str, ...]:
    """The metric columns of results.csv, in order (``registry``: default :data:`METRICS`)."""
    return tuple(m.name for m in (METRICS if registry is None else registry) if m.column)


def get(name: str) -> Metric:
    """The record of metric ``name`` (KeyError naming it and the known ones)."""
    for m in METRICS:
        if m.name == name:
            return m
    raise KeyError(f"no metric named {name!r}; known: {', '.join(m.name for m in METRICS)}")


METRIC_COLUMNS = metric_columns()
LOWER_IS_BETTER = {m.name: m.lower_is_better for m in METRICS if m.column}
LABELS = {m.name: m.label for m in METRICS}
# the gate-only values the renderer's stats give (check.render_row copies them)
RENDERER_STATS = tuple(m.name for m in METRICS if m.group == "renderer")


@dataclass(frozen=True)
class MetricOptions:
    """What to compute. ``shadows``: a light exists and shadows are compared;
    ``hard_light``: its angular radius is 0; ``image``: shaded-image metrics;
    ``light_dir``: unit world direction toward the light's center, for the split of the
    shadow error by the light-facing test (None: no split)."""

    shadows: bool = True
    hard_light: bool = True
    image: bool = False
    light_dir: tuple[float, float, float] | None = None


def faces_light(normal: np.ndarray, light_dir) -> np.ndarray:
    """Whether each pixel's normal faces the light: ``(..., 3)`` world normals and a unit
    direction toward the light -> ``(...)`` bool, ``n . l > 0``."""
    n = np.asarray(normal, np.float64)
    return (n @ np.asarray(light_dir, np.float64)) > 0.0


def uv_error_texels(uv_pom: np.ndarray, uv_gt: np.ndarray, map_shape: tuple[int, int]) -> np.ndarray:
    """Per-pixel UV distance in texels, ``(..., 2)`` UV arrays -> ``(...)`` float64."""
    h, w = map_shape
    d = (uv_pom.astype(np.float64) - uv_gt.astype(np.float64)) * np.array([w, h], np.float64)
    return np.hypot(d[..., 0], d[..., 1])


def surface_normal(depth: np.ndarray, uv: np.ndarray, depth_scale: float) -> np.ndarray:
    """The exact normal of the surface function D at ``uv`` (..., 2), in float64: the
    gradient of the bilinear patch of the cell the point lies in (texel centers at
    ``(j + 1/2) / W``, clamp to edge, so 0 along an axis in the border half-texel; a point on
    a cell boundary belongs to the cell on its +u / +v side), as the unit world normal of
    the patch ``z = -depth_scale * S * D(x/Sx + 1/2, y/Sy + 1/2)`` (S the long side):
    ``normalize(ds S/Sx dD/du, ds S/Sy dD/dv, 1)``, (..., 3), which on a square map is
    ``normalize(ds dD/du, ds dD/dv, 1)``. The same definition as the frame's
    ``surfaceNormal`` mapped to the world. With ``S/Sx = max(W, H)/W`` the gradient along
    each axis is the cell's difference per texel times ``max(W, H)``."""
    depth = np.asarray(depth, np.float64)
    h, w = depth.shape
    uv = np.asarray(uv, np.float64)
    x = uv[..., 0] * w - 0.5
    y = uv[..., 1] * h - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = x - x0, y - y0
    j0 = np.clip(x0.astype(np.int64), 0, w - 1)
    j1 = np.clip(x0.astype(np.int64) + 1, 0, w - 1)
    i0 = np.clip(y0.astype(np.int64), 0, h - 1)
    i1 = np.clip(y0.astype(np.int64) + 1, 0, h - 1)
    d00, d10, d01, d11 = depth[i0, j0], depth[i0, j1], depth[i1, j0], depth[i1, j1]
    long = max(h, w)  # S/Sx * W = S/Sy * H = max(W, H): per unit of the long side's UV
    du = ((1 - fy) * (d10 - d00) + fy * (d11 - d01)) * long
    dv = ((1 - fx) * (d01 - d00) + fx * (d11 - d10)) * long
    n = np.stack([depth_scale * du, depth_scale * dv, np.ones_like(du)], axis=-1)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def normal_floor(truth_buffers: dict[str, np.ndarray], depth: np.ndarray,
                 depth_scale: float) -> dict[str, float | None]:
    """How far a truth's normal (a mesh truth's: the mesh's geometric normal, its ``normal``
    buffer) lies
    from the exact normal of the surface function (:func:`surface_normal`) at the truth's
    own visible points (its ``uv``), over the pixels it covers: ``normal_floor_mean_deg``
    and ``normal_floor_max_deg``, degrees (None where it covers nothing). Patch only (the
    normal is the patch's world normal). The part of the terminator error no renderer
    using the exact normal can remove."""
    cov = truth_buffers["coverage"].astype(bool)
    if not cov.any():
        return {"normal_floor_mean_deg": None, "normal_floor_max_deg": None}
    exact = surface_normal(depth, truth_buffers["uv"][cov], depth_scale)
    n = np.asarray(truth_buffers["normal"][cov], np.float64)
    n = n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-30)
    angle = np.degrees(np.arccos(np.clip(np.sum(n * exact, axis=-1), -1.0, 1.0)))
    return {"normal_floor_mean_deg": float(angle.mean()),
            "normal_floor_max_deg": float(angle.max())}


def _stats(values: np.ndarray) -> tuple[float | None, ...]:
    if values.size == 0:
        return (None, None, None, None)
    p95, p99 = np.percentile(values, [95, 99])
    return float(values.mean()), float(p95), float(p99), float(values.max())


def to_display(radiance: np.ndarray) -> np.ndarray:
    """Linear radiance clipped to [0, 1], (H, W, 3) float32: what FLIP and PSNR compare."""
    return np.clip(np.nan_to_num(radiance.astype(np.float32)), 0.0, 1.0)


def psnr(reference: np.ndarray, test: np.ndarray) -> float:
    """PSNR in dB with peak 1 of two (H, W, 3) images in [0, 1]; inf for identical ones."""
    mse = float(np.mean((reference.astype(np.float64) - test.astype(np.float64)) ** 2))
    return float("inf") if mse == 0.0 else float(10.0 * np.log10(1.0 / mse))


# How far FLIP's error reaches beyond the pixels where the two images differ, in pixels, at
# its default 67 pixels per degree: its filters' radius (measured: a difference region's
# error map is nonzero up to 10 pixels out, never 11). Where both images are equal within
# this radius of a pixel its error is exactly 0, and a pixel's error depends only on the
# images within this radius, clamped at the image's edges.
FLIP_REACH_PX = 10
# The crop FLIP is evaluated on: the box of the pixels that changed grown by twice the reach,
# so that every pixel within a reach of them (every error that can change) sees all of its
# neighbourhood inside the crop. Measured: 20 gives the whole image's map bit for bit on
# noise backgrounds, 19 does not (tests/test_metrics.py).
FLIP_CROP_MARGIN_PX = 2 * FLIP_REACH_PX


def _box(differ: np.ndarray) -> tuple[int, int, int, int] | None:
    """(row0, row1, col0, col1) of a (H, W) mask's True pixels, or None."""
    rows = np.flatnonzero(differ.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(differ.any(axis=0))
    return int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1


def _grown(box: tuple[int, int, int, int], by: int, shape: tuple[int, ...]
           ) -> tuple[slice, slice]:
    r0, r1, c0, c1 = box
    return (slice(max(0, r0 - by), min(shape[0], r1 + by)),
            slice(max(0, c0 - by), min(shape[1], c1 + by)))


def _area(crop: tuple[slice, slice]) -> int:
    return (crop[0].stop - crop[0].start) * (crop[1].stop - crop[1].start)


def _flip_evaluate(reference: np.ndarray, test: np.ndarray,
                   base: tuple[np.ndarray, np.ndarray, float] | None = None
                   ) -> tuple[np.ndarray | None, float]:
    """FLIP (LDR) of two (H, W, 3) float32 images: (the (H, W) float32 error map, or None
    where the images are equal; the mean over the image), evaluated only where it can
    differ from a map already known. The same numbers as FLIP of the whole images, bit for
    bit (tests/test_metrics.py checks both against the whole-image call).

    The known map is the reference against itself (zero) or ``base``, (another test image,
    its map and mean against the same reference), whichever differs from ``test`` in the smaller
    box. FLIP runs on that box grown by :data:`FLIP_CROP_MARGIN_PX`; within a reach of the
    box every pixel sees its whole neighbourhood there, so the crop's map is the whole
    image's, and beyond it nothing any pixel sees has changed, so the known map holds. The
    mean is flip_evaluator's own: the float32 sum of the map in row-major order over H W
    (its own call's mean where the crop is the whole image). A sweep's renders of one
    setting share the reference, and the last one's map is the next one's ``base``: most of
    a render's scoring is FLIP, and most of FLIP is spared where renders converge."""
    shape = reference.shape[:2]
    box = _box(np.any(reference != test, axis=-1))
    if box is None:
        return None, 0.0
    known, crop = None, _grown(box, FLIP_CROP_MARGIN_PX, shape)
    if base is not None:
        base_box = _box(np.any(base[0] != test, axis=-1))
        if base_box is None:
            return base[1], base[2]
        base_crop = _grown(base_box, FLIP_CROP_MARGIN_PX, shape)
        if _area(base_crop) < _area(crop):
            known, box, crop = base[1], base_box, base_crop
    err, mean = flip_worker.evaluate(np.ascontiguousarray(reference[crop]),
                                     np.ascontiguousarray(test[crop]))
    if err.shape == shape:  # the whole image: its own map and mean
        return err, mean
    full = np.zeros(shape, np.float32) if known is None else known.copy()
    inner = _grown(box, FLIP_REACH_PX, shape)  # what can change, inside the crop
    full[inner] = err[inner[0].start - crop[0].start:inner[0].stop - crop[0].start,
                      inner[1].start - crop[1].start:inner[1].stop - crop[1].start]
    return full, _map_mean(full)


def _map_mean(err: np.ndarray) -> float:
    """flip_evaluator's mean of an (H, W) map: its float32 sum in row-major order / (H W)
    (numpy's pairwise sum is not it)."""
    return float(np.cumsum(err.ravel(), dtype=np.float32)[-1] / np.float32(err.size))


# FLIP of the last few image pairs, by the digests of both (FLIP is a pure function of its
# two images): a sweep's renders that come out identical (an exact method past convergence,
# a default equal to a swept step count) are scored once. And per reference (a setting's
# truth) its latest pair, the base of the next FLIP against it (_flip_evaluate). Scoring
# threads share both, under the lock; a base one thread has not seen yet only costs time.
_FLIPS: OrderedDict[tuple[str, str], tuple[np.ndarray | None, float]] = OrderedDict()
_FLIPS_KEPT = 32
_BASES: OrderedDict[str, tuple[np.ndarray, np.ndarray, float]] = OrderedDict()
_BASES_KEPT = 4
_FLIP_LOCK = threading.Lock()


def _flip_of(reference: np.ndarray, test: np.ndarray) -> tuple[np.ndarray | None, float]:
    """:func:`_flip_evaluate`, remembered (the one FLIP memo of :func:`flip` and
    :func:`flip_mean`)."""
    reference = np.ascontiguousarray(reference, np.float32)
    test = np.ascontiguousarray(test, np.float32)
    key = (arrays_digest({"reference": reference}), arrays_digest({"test": test}))
    with _FLIP_LOCK:
        found, base = _FLIPS.get(key), _BASES.get(key[0])
    if found is None:
        found = _flip_evaluate(reference, test, base)
        with _FLIP_LOCK:
            _FLIPS[key] = found
            while len(_FLIPS) > _FLIPS_KEPT:
                _FLIPS.popitem(last=False)
            if found[0] is not None:
                _BASES[key[0]] = (test.copy(), *found)  # the caller's test may change
                _BASES.move_to_end(key[0])
                while len(_BASES) > _BASES_KEPT:
                    _BASES.popitem(last=False)
    return found


def flip(reference: np.ndarray, test: np.ndarray) -> tuple[np.ndarray, float]:
    """FLIP error map (H, W) float32 and its mean, LDR, linear [0, 1] inputs."""
    err, mean = _flip_of(reference, test)
    return (np.zeros(np.shape(reference)[:2], np.float32) if err is None else err.copy(),
            mean)


def flip_mean(reference: np.ndarray, test: np.ndarray) -> float:
    """The mean of :func:`flip`'s error map, and only that (what the results table reads)."""
    return _flip_of(reference, test)[1]


def _shadow_metrics(out: dict[str, float | int | None], truth: dict[str, np.ndarray],
                    pom: dict[str, np.ndarray], both: np.ndarray, err: np.ndarray,
                    options: MetricOptions) -> None:
    """The shadow columns into ``out``, over the pixels both cover (``both``, (H, W) bool)
    whose UV error ``err`` (one per such pixel, texels) is under a texel."""
    close = err < 1.0
    v_pom = pom["visibility"][both][close].astype(np.float64)
    v_gt = truth["visibility"][both][close].astype(np.float64)
    if v_pom.size:
        out["shadow_mad"] = float(np.abs(v_pom - v_gt).mean())
        lit_differs = (v_pom > 0.5) != (v_gt > 0.5)
        if options.hard_light:
            out["shadow_disagree"] = float(lit_differs.mean())
        if options.light_dir is not None and "normal" in pom and "normal" in truth:
            f_pom = faces_light(pom["normal"][both][close], options.light_dir)
            f_gt = faces_light(truth["normal"][both][close], options.light_dir)
            both_face = f_pom & f_gt
            if both_face.any():
                out["shadow_occl_mad"] = float(np.abs(v_pom - v_gt)[both_face].mean())
            if options.hard_light:
                # fractions of the same compared pixels: the two parts sum to the total
                out["shadow_occl_disagree"] = float((lit_differs & both_face).mean())
                out["shadow_term_disagree"] = float((lit_differs & (f_pom != f_gt)).mean())


def _fetch_metrics(out: dict[str, float | int | None], pom: dict[str, np.ndarray],
                   pom_cov: np.ndarray) -> None:
    """The height fetch columns into ``out`` (view plus light fetches per covered pixel:
    mean, p95, max)."""
    fetches = pom["fetches_view"].astype(np.float64)
    if "fetches_light" in pom:
        fetches = fetches + pom["fetches_light"]
    f = fetches[pom_cov]
    if f.size:
        out["fetches_mean"] = float(f.mean())
        out["fetches_p95"] = float(np.percentile(f, 95))
        out["fetches_max"] = float(f.max())


class _TruthView:
    """What every render of one truth reads of it, made once (a group's renders score
    against the same truth buffers): its coverage as a bool mask, the rows and columns it
    covers, and its display radiance (:func:`to_display`, made at first use)."""

    def __init__(self, truth: dict[str, np.ndarray]) -> None:
        self.coverage = truth["coverage"]  # the identity this view is kept by
        self.cov = np.asarray(self.coverage).astype(bool, copy=False)
        self.rows, self.cols = self.cov.any(axis=1), self.cov.any(axis=0)
        self._radiance = truth.get("radiance")
        self._display: np.ndarray | None = None

    def display(self) -> np.ndarray:
        if self._display is None:
            self._display = to_display(self._radiance)
        return self._display


_TRUTH_VIEWS: OrderedDict[int, _TruthView] = OrderedDict()
_TRUTH_VIEWS_KEPT = 4  # a group's truth, and those of groups scored beside it


def _truth_view(truth: dict[str, np.ndarray]) -> _TruthView:
    """:class:`_TruthView` of ``truth``, kept while its coverage array is the same object
    (a truth loaded again is another object: viewed again)."""
    view = _TRUTH_VIEWS.get(id(truth["coverage"]))
    if view is None or view.coverage is not truth["coverage"]:
        view = _TruthView(truth)
        _TRUTH_VIEWS[id(truth["coverage"])] = view
        while len(_TRUTH_VIEWS) > _TRUTH_VIEWS_KEPT:
            _TRUTH_VIEWS.popitem(last=False)
    return view


def _covered_box(view: _TruthView, pom_cov: np.ndarray) -> tuple[slice, slice]:
    """The bounding box of the pixels either covers: every pixel statistic but the image
    metrics is over covered pixels, so over this box it sees the same pixels in the same
    order (boolean indexing is row-major), and gives the same values."""
    rows = np.flatnonzero(view.rows | pom_cov.any(axis=1))
    cols = np.flatnonzero(view.cols | pom_cov.any(axis=0))
    if not rows.size:
        return slice(0, 0), slice(0, 0)
    return slice(int(rows[0]), int(rows[-1]) + 1), slice(int(cols[0]), int(cols[-1]) + 1)


def compute(
    truth: dict[str, np.ndarray],
    pom: dict[str, np.ndarray],
    map_shape: tuple[int, int],
    depth_scale: float,
    patch_size: float = 1.0,
    options: MetricOptions = MetricOptions(),
    timing: dict[str, float] | None = None,
) -> dict[str, float | int | None]:
    """All metric columns (docs/metrics.md) for one render against its truth.

    ``truth`` and ``pom`` are buffers dicts (see :mod:`study.core.buffers`) of the same size;
    ``map_shape`` is the height map's (H, W) in texels; ``timing`` may hold ``gpu_ms`` and
    ``wall_ms`` of the render. The pixel statistics are taken over the covered pixels'
    bounding box, the image metrics (FLIP's filters reach across pixels, PSNR averages
    every pixel) over the whole image.
    """
    view = _truth_view(truth)
    pom_full = np.asarray(pom["coverage"]).astype(bool, copy=False)
    if view.cov.shape != pom_full.shape:
        raise ValueError(f"truth is {view.cov.shape[::-1]} px but the render is "
                         f"{pom_full.shape[::-1]}")
    box = _covered_box(view, pom_full)
    gt_cov, pom_cov = view.cov[box], pom_full[box]
    gt = {k: v[box] for k, v in truth.items()}  # views, no copies
    test = {k: v[box] for k, v in pom.items()}
    both = gt_cov & pom_cov
    union = int((gt_cov | pom_cov).sum())
    out: dict[str, float | int | None] = dict.fromkeys(METRIC_COLUMNS)
    out["sil_1miou"] = 0.0 if union == 0 else 1.0 - int(both.sum()) / union
    out["sil_false_px"] = int((pom_cov & ~gt_cov).sum())
    out["sil_hole_px"] = int((gt_cov & ~pom_cov).sum())

    err = uv_error_texels(test["uv"][both], gt["uv"][both], map_shape)
    out["uv_err_mean"], out["uv_err_p95"], out["uv_err_p99"], out["uv_err_max"] = _stats(err)
    out["uv_frac_gt1"] = float((err > 1.0).mean()) if err.size else None

    if options.shadows and "visibility" in pom and "visibility" in truth:
        _shadow_metrics(out, gt, test, both, err, options)

    if both.any():
        dt = np.abs(test["t"][both].astype(np.float64) - gt["t"][both].astype(np.float64))
        out["depth_err_mean"] = float(dt.mean() / (depth_scale * patch_size))

    if options.image and "radiance" in pom and "radiance" in truth:
        ref, image = view.display(), to_display(pom["radiance"])
        out["psnr"] = psnr(ref, image)
        out["flip_mean"] = flip_mean(ref, image)

    if "fetches_view" in pom:
        _fetch_metrics(out, test, pom_cov)
    if timing:
        for k in ("gpu_ms", "wall_ms"):
            if timing.get(k) is not None:
                out[k] = float(timing[k])
    return out


# RGB of error_images()["silhouette"] classes: neither, both, false surface, hole
SILHOUETTE_COLORS = np.array([[0, 0, 0], [0.35, 0.35, 0.35], [1.0, 0.2, 0.1], [0.1, 0.5, 1.0]])


def error_images(
    truth: dict[str, np.ndarray], pom: dict[str, np.ndarray], map_shape: tuple[int, int],
    shadow: bool = True,
) -> dict[str, np.ndarray]:
    """Per-pixel error maps for figures, each (H, W) float32:

    ``silhouette``: 0 neither covers, 1 both, 2 false surface (POM only), 3 hole (truth only);
    ``uv_err``: texels where both cover, else 0; ``shadow_err`` (where both have visibility
    and ``shadow``): |visibility difference|.
    """
    gt_cov = truth["coverage"].astype(bool)
    pom_cov = pom["coverage"].astype(bool)
    sil = np.zeros(gt_cov.shape, np.float32)
    sil[gt_cov & pom_cov] = 1
    sil[pom_cov & ~gt_cov] = 2
    sil[gt_cov & ~pom_cov] = 3
    both = gt_cov & pom_cov
    uv = np.where(both, uv_error_texels(pom["uv"], truth["uv"], map_shape), 0.0)
    out = {"silhouette": sil, "uv_err": uv.astype(np.float32)}
    if shadow and "visibility" in pom and "visibility" in truth:
        out["shadow_err"] = np.where(
            both, np.abs(pom["visibility"] - truth["visibility"]), 0.0
        ).astype(np.float32)
    return out


# -- docs/metrics.md's table, generated from the registry ----------------------------------

DOCS_BEGIN = "<!-- metrics table: generated by python -m study.core.metrics --docs -->"
DOCS_END = "<!-- end -->"


def _tolerance_cell(t: tuple[float, float] | None) -> str:
    if t is None:
        return "not gated"
    a, r = t
    if a == 0 and r == 0:
        return "exact"
    return " + ".join(([f"{a:g}"] if a else []) + ([f"{100 * r:g}%"] if r else []))


def docs_table(registry: tuple[Metric, ...] | None = None) -> str:
    """The Markdown table of every metric (name, unit, better, needs, gate tolerance,
    definition), between the :data:`DOCS_BEGIN` / :data:`DOCS_END` markers."""
    rows = [DOCS_BEGIN,
            "| column | unit | better | needs | gate tolerance (+ % of baseline) | computed by "
            "| definition |",
            "|---|---|---|---|---|---|---|"]
    for m in METRICS if registry is None else registry:
        cells = (f"`{m.name}`", m.unit, "lower" if m.lower_is_better else "higher", m.needs,
                 _tolerance_cell(m.tolerance), f"`{'.'.join(m.computed_by.split('.')[-2:])}` "
                 f"({m.group})", m.description)
        rows.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    rows.append(DOCS_END)
    return "\n".join(rows) + "\n"


def docs_block(text: str, where: str = "the document") -> str:
    """The generated block of a document's text, markers included (ValueError naming
    ``where`` when the markers are missing)."""
    i, j = text.find(DOCS_BEGIN), text.find(DOCS_END, max(text.find(DOCS_BEGIN), 0))
    if i < 0 or j < 0:
        raise ValueError(f"{where}: no metrics table between {DOCS_BEGIN!r} and {DOCS_END!r}")
    return text[i:j + len(DOCS_END)] + "\n"


def write_docs(path: str) -> None:
    """Replace the generated block of the Markdown file ``path`` with :func:`docs_table`."""
    text = Path(path).read_text(encoding="utf-8")
    old = docs_block(text, path)
    write_text_atomic(Path(path), text.replace(old, docs_table(), 1), product=False)


def main(argv: list[str] | None = None) -> int:
    """``python -m study.core.metrics --docs [FILE.md]``: print the generated table, or
    rewrite FILE's block between the markers."""
    parser = argparse.ArgumentParser(prog="python -m study.core.metrics",
                                     description="The metric registry.")
    parser.add_argument("--docs", nargs="?", const="-", metavar="FILE.md", required=True,
                        help="print docs/metrics.md's table (or rewrite FILE's block)")
    args = parser.parse_args(argv)
    if args.docs == "-":
        sys.stdout.write(docs_table())
        return 0
    try:
        write_docs(args.docs)
    except (OSError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
