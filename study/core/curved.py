"""Metrics of a render of a curved surface against its truth (issue 9, docs/curved.md).

The metrics of docs/metrics.md (:func:`study.core.metrics.compute`) apply unchanged: silhouette
(``sil_false_px``: POM covers, the truth does not; ``sil_hole_px``: the reverse; on a
sphere or a cylinder these pixels lie along the outline, where the truth's silhouette is
bumpy and POM's is the base mesh's), UV error in texels, shadows, depth. Depth errors are in
units of ``depth_scale * depth_unit`` (the volume's thickness). This module adds what the
curved study needs beside them:

* ``uv_err_world``: the UV error as a world length on the surface, with the **local**
  texel size at the truth's point, ``hypot(du * Su, dv * Sv)`` (``Su``, ``Sv``: world per
  UV unit along T and B there, :func:`study.core.surfaces.frame_at`); on the sphere a texel
  shrinks with cos(latitude), so texels alone overstate errors near the poles;
* ``view_angle_deg``: per pixel, the angle between the direction toward the eye and the
  *base* surface's normal at the truth's point (0: seen head-on, 90: at the outline);
* :func:`by_view_angle`: those errors binned by view angle, the figure the issue asks for.
"""

from __future__ import annotations

import numpy as np

from study.core import metrics
from study.core.camera import Camera
from study.core.surfaces import Tessellation, frame_at

ANGLE_BINS = (0.0, 15.0, 30.0, 45.0, 60.0, 75.0, 90.0)


def pixel_geometry(truth: dict[str, np.ndarray], surface: Tessellation, camera: Camera
                   ) -> dict[str, np.ndarray]:
    """Per pixel the truth covers: ``view_angle_deg`` (H, W) float64 (NaN where it does
    not cover) and ``uv_scale`` (H, W, 2) float64, world per UV unit along u and v at the
    truth's UV (0 where it does not cover)."""
    cov = truth["coverage"].astype(bool)
    normal, uv_scale = frame_at(surface, truth["uv"].astype(np.float64))
    _, dirs = camera.primary_rays()
    cos = np.clip(-np.sum(dirs * normal, axis=-1), -1.0, 1.0)
    angle = np.where(cov, np.degrees(np.arccos(cos)), np.nan)
    return {"view_angle_deg": angle, "uv_scale": np.where(cov[..., None], uv_scale, 0.0)}


def uv_error_world(truth: dict[str, np.ndarray], pom: dict[str, np.ndarray],
                   uv_scale: np.ndarray) -> np.ndarray:
    """(H, W) float64: ``hypot(du * Su, dv * Sv)`` world units, with the local scale at
    the truth's point; meaningful where both cover."""
    d = pom["uv"].astype(np.float64) - truth["uv"].astype(np.float64)
    return np.hypot(d[..., 0] * uv_scale[..., 0], d[..., 1] * uv_scale[..., 1])


def align_u(truth: dict[str, np.ndarray], pom: dict[str, np.ndarray], surface: Tessellation
            ) -> dict[str, np.ndarray]:
    """``pom`` with its u moved by whole turns (``tile_u``) to the copy nearest the
    truth's u: u is periodic, and at the seam the truth reports u = 0 or tile_u (the two
    copies of the seam's vertices) where the GL frame wraps its hit into [0, tile_u)."""
    period = float(surface.tiling[0])
    uv = pom["uv"].astype(np.float64)
    du = uv[..., 0] - truth["uv"][..., 0].astype(np.float64)
    uv[..., 0] -= period * np.round(du / period)
    return {**pom, "uv": uv.astype(np.float32)}


def compute(truth: dict[str, np.ndarray], pom: dict[str, np.ndarray], surface: Tessellation,
            camera: Camera, map_shape: tuple[int, int], depth_scale: float,
            options: metrics.MetricOptions | None = None,
            timing: dict[str, float] | None = None,
            ) -> dict[str, float | int | None]:
    """The metric columns (depth in units of ``depth_scale * depth_unit``; default
    options: no shadows, no image metrics; UV errors across the seam by :func:`align_u`)
    plus ``uv_err_world_mean`` and ``uv_err_world_p95`` (world units, local texel size)."""
    if options is None:
        options = metrics.MetricOptions(shadows=False)
    pom = align_u(truth, pom, surface)
    out = metrics.compute(truth, pom, map_shape, depth_scale, surface.depth_unit, options,
                          timing=timing)
    geo = pixel_geometry(truth, surface, camera)
    both = truth["coverage"].astype(bool) & pom["coverage"].astype(bool)
    world = uv_error_world(truth, pom, geo["uv_scale"])[both]
    out["uv_err_world_mean"] = float(world.mean()) if world.size else None
    out["uv_err_world_p95"] = float(np.percentile(world, 95)) if world.size else None
    return out


def by_view_angle(truth: dict[str, np.ndarray], pom: dict[str, np.ndarray], surface: Tessellation,
                  camera: Camera, map_shape: tuple[int, int],
                  bins: tuple[float, ...] = ANGLE_BINS) -> list[dict[str, float | int | None]]:
    """One row per view-angle bin ``[lo, hi)`` (the last one closed) of the pixels the
    truth covers: ``pixels``, ``both`` (POM covers too), ``hole_px`` (POM does not), and
    over ``both`` the mean UV error in texels and in world units (local texel size).
    ``false_px``: POM's false-surface pixels (the truth does not cover them, so they have
    no truth point), binned by the view angle at POM's own point (its UV on the base
    surface)."""
    geo = pixel_geometry(truth, surface, camera)
    false = pom["coverage"].astype(bool) & ~truth["coverage"].astype(bool)
    own = pixel_geometry({"coverage": false, "uv": pom["uv"]}, surface, camera)
    # a march past the base surface's outline ends where its normal faces away (> 90 deg)
    false_angle = np.minimum(own["view_angle_deg"], bins[-1])
    angle = np.minimum(geo["view_angle_deg"], bins[-1])  # relief shows past the outline
    pom = align_u(truth, pom, surface)
    gt = truth["coverage"].astype(bool)
    both = gt & pom["coverage"].astype(bool)
    texels = metrics.uv_error_texels(pom["uv"], truth["uv"], map_shape)
    world = uv_error_world(truth, pom, geo["uv_scale"])
    rows = []
    for k, (lo, hi) in enumerate(zip(bins[:-1], bins[1:], strict=True)):
        last = k == len(bins) - 2
        inside = gt & (angle >= lo) & ((angle <= hi) if last else (angle < hi))
        sel = inside & both
        f_in = false & (false_angle >= lo) & ((false_angle <= hi) if last else (false_angle < hi))
        rows.append({
            "angle_lo": float(lo), "angle_hi": float(hi),
            "pixels": int(inside.sum()), "both": int(sel.sum()),
            "hole_px": int((inside & ~both).sum()),
            "false_px": int(f_in.sum()),
            "uv_err_mean": float(texels[sel].mean()) if sel.any() else None,
            "uv_err_world_mean": float(world[sel].mean()) if sel.any() else None,
        })
    return rows


def flat_patch_by_view_angle(
    renderer, depth: np.ndarray, depth_scale: float, angles_deg: tuple[float, ...],
    method="pom", params: dict | None = None, patch_size: float = 1.0, azimuth: float = 30.0,
    size: int = 64, distance: float = 2.0, fov: float = 20.0, cache=None,
) -> list[dict[str, float | int | None]]:
    """The flat patch's error for the same map seen at each view angle: the reference that
    separates POM's own error from the flat-tangent-plane assumption on a curved surface.

    For each angle (between the view and the normal) the patch is rendered and traced from
    elevation ``90 - angle`` (``renderer``: a :class:`pom_gl.Renderer`; ``method`` a name or
    a path; no light). Compare a curved surface's bin with the patch at the same angle with
    ``patch_size`` = its depth unit and square texels, which gives both the same depth in
    texels. Returns one row per angle: ``angle``, ``both``, ``uv_err_mean`` (texels, over
    pixels both cover), ``sil_false_px``, ``sil_hole_px`` (the patch's own edges).
    ``cache`` (a :class:`study.core.cache.Cache`) stores the patch's truths.
    """
    from pom_gl import FrameRequest, LightRequest
    from study.core.scene import View
    from study.core.truth import TruthOptions, render_truth

    hf = renderer.heightfield(depth)
    rows = []
    for angle in angles_deg:
        view = View(f"angle{angle:g}", elevation=90.0 - float(angle), azimuth=azimuth,
                    distance=distance, fov=fov, width=size, height=size)
        cam = view.camera(patch_size)
        frame = FrameRequest.of(*cam.patch_matrices(depth_scale, patch_size),
                                np.asarray(cam.eye), size, size, depth_scale, patch_size)
        pom, _ = renderer.draw(hf, frame, LightRequest.of(None), method, params)
        truth = render_truth(depth, cam, None, TruthOptions(
            depth_scale, patch_size=patch_size, radiance=False), cache).buffers
        m = metrics.compute(truth, pom, depth.shape, depth_scale, patch_size,
                            metrics.MetricOptions(shadows=False))
        both = truth["coverage"].astype(bool) & pom["coverage"].astype(bool)
        rows.append({"angle": float(angle), "both": int(both.sum()),
                     "uv_err_mean": m["uv_err_mean"], "sil_false_px": m["sil_false_px"],
                     "sil_hole_px": m["sil_hole_px"]})
    return rows


__all__ = ["ANGLE_BINS", "align_u", "by_view_angle", "compute", "flat_patch_by_view_angle",
           "pixel_geometry", "uv_error_world"]
