"""The flat patch (the default surface): ``[-Sx/2, Sx/2] x [-Sy/2, Sy/2]`` in the z = 0
plane, the tangent frame the world's (+x, +y, +z). Its texels are square: ``S``, the scene's
``patch_size``, is the long side and the other follows the map's aspect, ``(Sx, Sy) = S (W,
H) / max(W, H)`` (``pom_gl.patch.patch_extent``; a square map: the square ``[-S/2, S/2]^2``).
pom_gl takes the shape from the map it draws and the truth mesh from the map it displaces,
so nothing here depends on it: views orbit the patch's center at distances in units of S,
and the clip planes bound the square of side S, which holds the patch of any aspect.

pom_gl draws it as one quad (``Renderer.draw`` with a ``QuadGeometry``, with the patch matrices that put the
volume's depth in the camera's clip range); its truth mesh is the depth map's own, built at
the truth's ``mesh_refine`` by :mod:`study.core.mesh`, so it has no :class:`Tessellation`.
Its ``[surface]`` table takes no key but ``kind``: its size is the scene's ``patch_size``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from study.core import budget
from study.core.surfaces.base import Surface, Tessellation, known_kinds, surface_class


@dataclass(frozen=True)
class Patch(Surface):
    """The flat patch; its parameters are the scene's (``patch_size``)."""

    kind = "patch"
    tiling: ClassVar[tuple[float, float]] = (1.0, 1.0)
    has_volume: ClassVar[bool] = True
    measures_floor: ClassVar[bool] = True
    takes_view_grid: ClassVar[bool] = True
    sweep_only: ClassVar[bool] = False
    curved_lists: ClassVar[bool] = False
    scored_by_view_angle: ClassVar[bool] = False
    periodic_u: ClassVar[bool] = False

    @classmethod
    def from_table(cls, values: dict[str, Any], raw: dict[str, Any], where: str) -> Surface:
        return cls()

    @classmethod
    def refuse(cls, key: str) -> str:
        owners = " or ".join(f'"{k}"' for k in known_kinds() if key in surface_class(k).keys)
        return (f"a patch takes no surface parameters (its size is patch_size); expected "
                f"kind = {owners} to use it")

    def view_size(self, patch_size: float) -> float:
        return patch_size

    def triangles(self, map_shape: tuple[int, int], mesh_refine: int) -> tuple[int, str]:
        return (budget.patch_triangles(map_shape, mesh_refine),
                f"a {map_shape[1]} x {map_shape[0]} map at mesh refine {mesh_refine}")

    def tessellate(self, map_shape: tuple[int, int]) -> Tessellation | None:
        return None

    def gl_matrices(self, camera: Any, depth_scale: float, patch_size: float
                    ) -> tuple[np.ndarray, np.ndarray, float]:
        view, proj = camera.patch_matrices(depth_scale, patch_size)
        return view, proj, patch_size

    def geometry(self, tess: Tessellation | None, volume: bool = False) -> Any:
        from pom_gl import QuadGeometry

        return QuadGeometry(volume=volume)

    def gl_upload(self, map_shape: tuple[int, int], mesh_refine: int) -> tuple[int, str]:
        return 0, ""  # one quad


__all__ = ["Patch"]
