"""The cylinder: axis +z, radius R, height Hc, centered on the origin (docs/curved.md).

``phi = 2 pi a``, ``P = (R cos phi, R sin phi, (b - 1/2) Hc)``; tangent
``(-sin phi, cos phi, 0)``, bitangent ``+z``, outward normal ``(cos phi, sin phi, 0)``.
Texel size ``2 pi R / (tile_u W)`` along u and ``Hc / (tile_v H)`` along v, constant;
depth unit ``Hc / tile_v``; curvature ``(1/R, 0)``. ``[surface]`` keys: ``radius``,
``height`` (None: ``2 pi R tile_v / tile_u``, square texels of a square map),
``segments`` (at least [3, 1]), ``tiling``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from study.core.schema import Field
from study.core.surfaces.base import Parametric, Tessellation, grid_faces


@dataclass(frozen=True)
class Cylinder(Parametric):
    """A cylinder of ``radius`` and ``height`` (world units; None: square texels)."""

    height: float | None = None

    kind = "cylinder"
    keys: ClassVar[dict[str, Field]] = {
        **Parametric.keys, "height": Field("float", lo=0.0, lo_open=True, hi=1e4)}

    def length(self) -> float:
        """Hc: ``height``, or ``2 pi R tile_v / tile_u`` where it is not given."""
        if self.height is not None:
            return float(self.height)
        return 2.0 * math.pi * self.radius * float(self.tiling[1]) / float(self.tiling[0])

    def view_size(self, patch_size: float) -> float:
        """The bounding sphere's diameter, ``2 sqrt(R^2 + (Hc / 2)^2)``."""
        return 2.0 * math.hypot(self.radius, 0.5 * self.length())

    def grid(self, aa: np.ndarray, bb: np.ndarray, cp: np.ndarray, sp: np.ndarray,
             n_a: int, n_b: int) -> dict[str, Any]:
        radius, hc = self.radius, self.length()
        if not (hc > 0.0 and math.isfinite(hc)):
            raise ValueError(f"height must be finite and > 0, got {self.height}")
        return {
            "vertices": np.stack([radius * cp, radius * sp, (bb - 0.5) * hc], axis=1),
            "bitangents": np.tile([0.0, 0.0, 1.0], (aa.size, 1)),
            "da": np.full(aa.size, 2.0 * math.pi * radius),
            "db": np.full(aa.size, hc),
            "faces": grid_faces(n_a, n_b, False, False),
            "curvature": np.tile([1.0 / radius, 0.0], (aa.size, 1)),
            "height": hc,
        }

    def frame(self, tess: Tessellation, a: np.ndarray, b: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        phi = 2.0 * math.pi * a
        normal = np.stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)], axis=-1)
        return normal, np.full(a.shape, 2.0 * math.pi * tess.radius), np.full(a.shape,
                                                                               tess.height)

    def inward(self, c: str) -> tuple[str, str, str]:
        return f"x-x*q*{c}", f"y-y*q*{c}", "z"  # n = (x, y, 0) / R


__all__ = ["Cylinder"]
