"""The patch's shape for a map of W x H texels (docs/conventions.md, Patch geometry).

Texels are square in the world: the patch's long side is ``patch_size`` (S) and the other
side follows the map's aspect, so it spans x in [-Sx/2, Sx/2], y in [-Sy/2, Sy/2] with
``(Sx, Sy) = S * (W, H) / max(W, H)`` (a square map: Sx = Sy = S). ``u = x / Sx + 1/2``,
``v = y / Sy + 1/2``, and the surface point of (u, v) is ``(x, y, -depth_scale * S * D)``.

A parallax method works in UV units of the long side: a ray reaches depth d at
``uv - viewTS.xy / viewTS.z * depth_scale * d``. With u = x / Sx that holds when a world
direction w is given to it as ``m = (w.x * S / Sx, w.y * S / Sy, w.z)``, normalized
(:func:`to_method`); a method's normal n in that space is the world normal
``normalize(n.x * S / Sx, n.y * S / Sy, n.z)`` (:func:`to_world_normal`). The factors
``S / Sx = max(W, H) / W`` and ``S / Sy`` (:func:`patch_scale`) are exactly 1 on a square
map, where both maps are the identity and are skipped, so a square patch is computed with
the same float operations as before non-square maps were supported.

Used by the renderer (the quad, the volume's sides, the frame's uniforms), the numpy twin
(:mod:`pom_gl.reference`) and the study (the truth mesh, the normals of the metrics).
"""

from __future__ import annotations

import numpy as np


def _shape(map_shape) -> tuple[int, int]:
    h, w = (int(n) for n in map_shape[:2])
    if h < 1 or w < 1:
        raise ValueError(f"map_shape must be (H, W) with H, W >= 1, got {tuple(map_shape)}")
    return h, w


def patch_scale(map_shape) -> tuple[float, float]:
    """``(S / Sx, S / Sy) = (max(W, H) / W, max(W, H) / H)`` for a map of ``map_shape``
    (H, W): the method's UV unit per axis over the world length of that axis; (1.0, 1.0)
    exactly for a square map, and >= 1 along the short side."""
    h, w = _shape(map_shape)
    long = max(h, w)
    return (long / w, long / h)


def patch_extent(patch_size: float, map_shape) -> tuple[float, float]:
    """``(Sx, Sy)``, the patch's world width and height for a map of ``map_shape`` (H, W):
    ``patch_size`` times ``(W, H) / max(W, H)``; exactly (S, S) for a square map."""
    h, w = _shape(map_shape)
    long = max(h, w)
    s = float(patch_size)
    return (s * (w / long), s * (h / long))


def is_square(map_shape) -> bool:
    """Whether the map of ``map_shape`` (H, W) lies on a square patch (W == H)."""
    h, w = _shape(map_shape)
    return h == w


def to_method(directions: np.ndarray, map_shape) -> np.ndarray:
    """World directions (..., 3) as the method's unit tangent-space directions (float64,
    same shape): ``(w.x S/Sx, w.y S/Sy, w.z)`` normalized; unchanged on a square map."""
    w = np.asarray(directions, dtype=np.float64)
    if is_square(map_shape):
        return w
    m = w * np.array([*patch_scale(map_shape), 1.0])
    return m / np.linalg.norm(m, axis=-1, keepdims=True)


def to_world_normal(normals: np.ndarray, map_shape) -> np.ndarray:
    """A method's tangent-space normals (..., 3) as unit world normals (float64):
    ``(n.x S/Sx, n.y S/Sy, n.z)`` normalized; unchanged on a square map."""
    n = np.asarray(normals, dtype=np.float64)
    if is_square(map_shape):
        return n
    m = n * np.array([*patch_scale(map_shape), 1.0])
    return m / np.linalg.norm(m, axis=-1, keepdims=True)


__all__ = ["is_square", "patch_extent", "patch_scale", "to_method", "to_world_normal"]
