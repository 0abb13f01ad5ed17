"""The sphere: center at the origin, radius R (docs/curved.md).

Longitude ``phi = 2 pi a``, latitude ``theta = pi (b - 1/2)`` (b = 0 the south pole
z = -R, b = 1 the north pole), ``P = R (cos theta cos phi, cos theta sin phi, sin theta)``.
Tangent ``(-sin phi, cos phi, 0)`` (at the poles, where dP/da = 0, the same formula: the
limit along the meridian), bitangent ``(-sin theta cos phi, -sin theta sin phi,
cos theta)``, outward normal ``P / R``. The poles are duplicated per column, each copy
with its own phi; their zero-area triangles are left out. Texel size
``2 pi R cos(theta) / (tile_u W)`` along u (0 at the poles) and ``pi R / (tile_v H)``
along v; depth unit ``pi R / tile_v``; curvature ``(1/R, 1/R)``. ``[surface]`` keys:
``radius``, ``segments`` (at least [3, 2]), ``tiling``; no height (it is 2 R).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from study.core.surfaces.base import Parametric, Tessellation, grid_faces


@dataclass(frozen=True)
class Sphere(Parametric):
    """A sphere of ``radius`` (world units)."""

    kind = "sphere"
    min_segments: ClassVar[tuple[int, int]] = (3, 2)

    @classmethod
    def refuse(cls, key: str) -> str:
        hint = " (a sphere's is 2 radius)" if key == "height" else ""
        return super().refuse(key) + hint

    def view_size(self, patch_size: float) -> float:
        """The diameter, ``2 R``."""
        return 2.0 * self.radius

    def grid(self, aa: np.ndarray, bb: np.ndarray, cp: np.ndarray, sp: np.ndarray,
             n_a: int, n_b: int) -> dict[str, Any]:
        radius = self.radius
        theta = math.pi * (bb - 0.5)
        ct, st = np.cos(theta), np.sin(theta)
        ct[(bb == 0.0) | (bb == 1.0)] = 0.0
        st[bb == 0.0], st[bb == 1.0] = -1.0, 1.0
        return {
            "vertices": radius * np.stack([ct * cp, ct * sp, st], axis=1),
            "bitangents": np.stack([-st * cp, -st * sp, ct], axis=1),
            "da": 2.0 * math.pi * radius * ct,
            "db": np.full(aa.size, math.pi * radius),
            "faces": grid_faces(n_a, n_b, True, True),
            "curvature": np.full((aa.size, 2), 1.0 / radius),
            "height": 2.0 * radius,
        }

    def frame(self, tess: Tessellation, a: np.ndarray, b: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        phi = 2.0 * math.pi * a
        theta = math.pi * (b - 0.5)
        ct = np.cos(theta)
        normal = np.stack([ct * np.cos(phi), ct * np.sin(phi), np.sin(theta)], axis=-1)
        return normal, 2.0 * math.pi * tess.radius * ct, np.full(a.shape, math.pi * tess.radius)

    def inward(self, c: str) -> tuple[str, str, str]:
        return f"x-x*q*{c}", f"y-y*q*{c}", f"z-z*q*{c}"  # n = p / R


__all__ = ["Sphere"]
