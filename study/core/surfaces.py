"""Curved base surfaces (issue 9): a parametric cylinder and sphere with a per-vertex TBN.

Conventions (docs/curved.md says the same at more length):

* **Parameters.** ``(a, b)`` in [0, 1]^2 are the surface parameters; the texture
  coordinate is ``uv = (tile_u * a, tile_v * b)`` (``tiling = (tile_u, tile_v)``).
* **Cylinder** (axis +z, radius R, height Hc, centered on the origin):
  ``phi = 2 pi a``, ``P = (R cos phi, R sin phi, (b - 1/2) Hc)``.
* **Sphere** (center at the origin, radius R): longitude ``phi = 2 pi a``, latitude
  ``theta = pi (b - 1/2)`` (b = 0 the south pole z = -R, b = 1 the north pole),
  ``P = R (cos theta cos phi, cos theta sin phi, sin theta)``.
* **The seam** is a = 0 = 1, i.e. ``phi = 0``: the half-plane y = 0, x > 0. Its vertices
  are duplicated (one copy with a = 0, one with a = 1; same position, frame and normal).
  The sphere's poles are duplicated per column too, each copy with its own phi.
* **Frame.** tangent ``T = dP/da / |dP/da|`` = ``(-sin phi, cos phi, 0)`` on both shapes
  (at the poles, where dP/da = 0, the same formula: the limit along the meridian);
  bitangent ``B`` = dP/db orthogonalized against T and normalized (cylinder ``+z``,
  sphere ``(-sin theta cos phi, -sin theta sin phi, cos theta)``); normal
  ``N = T x B``, the outward normal. So T, B, N is orthonormal and right-handed, and it
  reduces to the flat patch's (+x, +y, +z) in the tangent plane.
* **Texel size** (world length of one texel): along u ``|dP/da| / (tile_u W)``, along v
  ``|dP/db| / (tile_v H)`` for a W x H map. Cylinder: ``2 pi R / (tile_u W)`` and
  ``Hc / (tile_v H)``, constant. Sphere: ``2 pi R cos(theta) / (tile_u W)`` (0 at the
  poles) and ``pi R / (tile_v H)``.
* **Depth unit.** The truth displaces a point inward by ``depth_scale * depth_unit * D``
  with ``depth_unit = |dP/db| / tile_v``, the world length of one UV unit along v: Hc /
  tile_v on the cylinder, pi R / tile_v on the sphere, constant over each surface, so the
  height volume is a shell of constant thickness ``depth_scale * depth_unit`` (on the
  flat patch the same rule gives ``depth_scale * S``).
* Faces are counter-clockwise seen from outside (geometric normal outward, like the
  patch's from +z); the sphere's zero-area triangles at the poles are left out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from study.core.mesh import NORMAL_WEIGHTING, DisplacedMesh, arrays_checksum, bilinear_depth

SURFACE_KINDS = ("cylinder", "sphere")


@dataclass(frozen=True)
class Surface:
    """A tessellated base surface with its frame.

    Per vertex (N rows): ``vertices`` (N, 3) float64 world; ``normals``, ``tangents``,
    ``bitangents`` (N, 3) float64 unit; ``params`` (N, 2) float64 surface parameters (a, b)
    in [0, 1]; ``uv`` (N, 2) float64 texture coordinates (params times tiling);
    ``texel_scale`` (N, 2) float64 world length of one UV unit along u and along v
    (``|dP/da| / tile_u``, ``|dP/db| / tile_v``; divide by the map's W, H for one texel).
    ``faces`` (F, 3) int64, counter-clockwise from outside. ``depth_unit``: world length of
    the height volume's unit depth (module docstring). ``curvature`` (N, 2) float64: the
    normal curvature along T and along B, 1 / world units, convex > 0 (cylinder (1/R, 0),
    sphere (1/R, 1/R)).
    """

    kind: str
    radius: float
    height: float
    tiling: tuple[float, float]
    vertices: np.ndarray
    normals: np.ndarray
    tangents: np.ndarray
    bitangents: np.ndarray
    params: np.ndarray
    uv: np.ndarray
    texel_scale: np.ndarray
    faces: np.ndarray
    depth_unit: float
    curvature: np.ndarray

    @property
    def vertex_count(self) -> int:
        return int(self.vertices.shape[0])

    def texel_size(self, map_shape: tuple[int, int]) -> np.ndarray:
        """(N, 2) float64: world length of one texel along u and v at each vertex, for a
        map of shape (H, W)."""
        h, w = map_shape
        return self.texel_scale / np.array([float(w), float(h)])


def _grid_faces(n_a: int, n_b: int, drop_south: bool, drop_north: bool) -> np.ndarray:
    """Faces of an (n_b + 1) x (n_a + 1) vertex grid (rows along b), counter-clockwise
    with T x B outward; optionally without the degenerate triangles of a collapsed first
    (south) or last (north) row."""
    idx = np.arange((n_b + 1) * (n_a + 1), dtype=np.int64).reshape(n_b + 1, n_a + 1)
    a = idx[:-1, :-1]
    b = idx[:-1, 1:]
    c = idx[1:, 1:]
    d = idx[1:, :-1]
    lower = np.stack([a, b, c], axis=-1)  # (n_b, n_a, 3): edge a-b lies on row j
    upper = np.stack([a, c, d], axis=-1)  # edge d-c lies on row j + 1
    keep_lower = np.ones((n_b, n_a), dtype=bool)
    keep_upper = np.ones((n_b, n_a), dtype=bool)
    if drop_south:
        keep_lower[0] = False  # a and b are the same point (the south pole)
    if drop_north:
        keep_upper[-1] = False  # c and d are the same point (the north pole)
    faces = np.concatenate([lower[keep_lower], upper[keep_upper]], axis=0)
    return faces


def make_surface(
    kind: str,
    radius: float = 1.0,
    segments: tuple[int, int] = (64, 32),
    tiling: tuple[float, float] = (1.0, 1.0),
    height: float | None = None,
) -> Surface:
    """A cylinder or sphere (module docstring) with ``segments = (n_a, n_b)`` quads along
    a and b. ``height``: the cylinder's length (default ``2 pi R * tile_v / tile_u``, which
    makes texels of a square map square); ignored for the sphere (recorded as ``2 R``)."""
    if kind not in SURFACE_KINDS:
        raise ValueError(f"kind must be one of {SURFACE_KINDS}, got {kind!r}")
    n_a, n_b = int(segments[0]), int(segments[1])
    if n_a < 3 or n_b < 1 or (kind == "sphere" and n_b < 2):
        raise ValueError(f"too few segments {segments} for a {kind}")
    if not (radius > 0.0 and math.isfinite(radius)):
        raise ValueError(f"radius must be finite and > 0, got {radius}")
    tile_u, tile_v = float(tiling[0]), float(tiling[1])
    if not (tile_u > 0.0 and tile_v > 0.0):
        raise ValueError(f"tiling must be > 0, got {tiling}")
    a = np.arange(n_a + 1, dtype=np.float64) / n_a
    b = np.arange(n_b + 1, dtype=np.float64) / n_b
    aa, bb = np.meshgrid(a, b)  # (n_b + 1, n_a + 1), rows along b
    aa, bb = aa.ravel(), bb.ravel()
    phi = 2.0 * math.pi * aa
    cp, sp = np.cos(phi), np.sin(phi)
    # exact values on the seam and quarter turns keep duplicated vertices identical
    cp[aa == 1.0], sp[aa == 1.0] = 1.0, 0.0
    tangents = np.stack([-sp, cp, np.zeros_like(cp)], axis=1)
    if kind == "cylinder":
        hc = float(height) if height is not None else 2.0 * math.pi * radius * tile_v / tile_u
        if not (hc > 0.0 and math.isfinite(hc)):
            raise ValueError(f"height must be finite and > 0, got {height}")
        vertices = np.stack([radius * cp, radius * sp, (bb - 0.5) * hc], axis=1)
        bitangents = np.tile([0.0, 0.0, 1.0], (aa.size, 1))
        da = np.full(aa.size, 2.0 * math.pi * radius)
        db = np.full(aa.size, hc)
        faces = _grid_faces(n_a, n_b, False, False)
        curvature = np.tile([1.0 / radius, 0.0], (aa.size, 1))
    else:
        hc = 2.0 * radius
        theta = math.pi * (bb - 0.5)
        ct, st = np.cos(theta), np.sin(theta)
        ct[(bb == 0.0) | (bb == 1.0)] = 0.0
        st[bb == 0.0], st[bb == 1.0] = -1.0, 1.0
        vertices = radius * np.stack([ct * cp, ct * sp, st], axis=1)
        bitangents = np.stack([-st * cp, -st * sp, ct], axis=1)
        da = 2.0 * math.pi * radius * ct
        db = np.full(aa.size, math.pi * radius)
        faces = _grid_faces(n_a, n_b, True, True)
        curvature = np.full((aa.size, 2), 1.0 / radius)
    # orthogonalize B against T (exact already; kept so the rule is the code's) and N = T x B
    bitangents = bitangents - np.sum(bitangents * tangents, axis=1, keepdims=True) * tangents
    bitangents /= np.linalg.norm(bitangents, axis=1, keepdims=True)
    normals = np.cross(tangents, bitangents)
    params = np.stack([aa, bb], axis=1)
    uv = params * np.array([tile_u, tile_v])
    texel_scale = np.stack([da / tile_u, db / tile_v], axis=1)
    return Surface(
        kind=kind, radius=float(radius), height=hc, tiling=(tile_u, tile_v),
        vertices=vertices, normals=normals, tangents=tangents, bitangents=bitangents,
        params=params, uv=uv, texel_scale=texel_scale, faces=faces,
        depth_unit=float(db[0] / tile_v), curvature=curvature,
    )


def frame_at(surface: Surface, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The smooth base surface at texture coordinates ``uv`` (..., 2) (any points, not only
    vertices): the outward unit normal (..., 3) and the world length of one UV unit along
    u and v (..., 2), float64 (module docstring; the sphere's ``Su`` is 0 at the poles)."""
    uv = np.asarray(uv, dtype=np.float64)
    a = uv[..., 0] / surface.tiling[0]
    b = uv[..., 1] / surface.tiling[1]
    phi = 2.0 * math.pi * a
    r = surface.radius
    if surface.kind == "cylinder":
        normal = np.stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)], axis=-1)
        su = np.full(a.shape, 2.0 * math.pi * r)
        sv = np.full(a.shape, surface.height)
    else:
        theta = math.pi * (b - 0.5)
        ct = np.cos(theta)
        normal = np.stack([ct * np.cos(phi), ct * np.sin(phi), np.sin(theta)], axis=-1)
        su = 2.0 * math.pi * r * ct
        sv = np.full(a.shape, math.pi * r)
    scale = np.stack([su / surface.tiling[0], sv / surface.tiling[1]], axis=-1)
    return normal, scale


def tile_local(uv: np.ndarray) -> np.ndarray:
    """Texture coordinates within their tile, float64: ``uv mod 1``, except that a
    positive whole number maps to 1 (so the last row and column of a tiled surface sample
    the map's far edge, as an untiled one does)."""
    uv = np.asarray(uv, dtype=np.float64)
    return np.where(uv > 0.0, uv - np.ceil(uv) + 1.0, uv - np.floor(uv))


def _weld_normals(vertices: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Average the normals of vertices at the same position (the seam's and the poles'
    copies), so the shading normal is smooth across the seam; (N, 3) float64 unit."""
    _, inverse = np.unique(vertices, axis=0, return_inverse=True)
    inverse = inverse.ravel()
    summed = np.zeros((inverse.max() + 1, 3))
    np.add.at(summed, inverse, normals)
    out = summed[inverse]
    return out / np.maximum(np.linalg.norm(out, axis=1, keepdims=True), 1e-30)


def displace_surface(surface: Surface, depth: np.ndarray, depth_scale: float) -> DisplacedMesh:
    """The truth mesh of a curved surface: each vertex moved inward along its normal by
    ``depth_scale * depth_unit * D(uv)`` by pymeshlab.

    ``D`` is :func:`study.core.mesh.bilinear_depth` of ``depth`` ((H, W) in [0, 1], row 0 at
    v = 0) at the vertex's :func:`tile_local` UV, given to pymeshlab as vertex quality ``q``;
    ``compute_coord_by_function`` moves ``p`` to ``p - n * q * K`` (``K = depth_scale *
    depth_unit``, ``n`` the surface's unit normal). pymeshlab's ``Mesh`` recomputes any
    normals it is given (checked with 2025.7), so the filter writes ``n`` from the position:
    on both shapes the outward normal is radial, ``n = (x, y, 0) / R`` on the cylinder and
    ``p / R`` on the sphere, so each coordinate scales by ``1 - q K / R`` (the cylinder's z
    stays). Normals are then
    recomputed by pymeshlab (weighted by angle) and averaged over the seam's and the poles'
    duplicated vertices. The surface function is sampled only at the vertices: tessellate
    at least as finely as the map's texels (the truth's floor is then the flat patch's).
    Faces keep the surface's outward winding; UVs are the surface's (tiled) UVs.
    """
    import pymeshlab

    depth = np.ascontiguousarray(depth, dtype=np.float32)
    if depth.ndim != 2 or min(depth.shape) < 1 or not np.isfinite(depth).all():
        raise ValueError(f"depth must be a finite (H, W) array, got shape {depth.shape}")
    if not (depth_scale >= 0.0 and math.isfinite(depth_scale)):
        raise ValueError(f"depth_scale must be finite and >= 0, got {depth_scale}")
    local = tile_local(surface.uv)
    q = bilinear_depth(depth, local[:, 0], local[:, 1])
    k = float(depth_scale) * surface.depth_unit
    ms = pymeshlab.MeshSet()
    ms.add_mesh(
        pymeshlab.Mesh(
            vertex_matrix=surface.vertices,
            face_matrix=surface.faces.astype(np.int32),
            v_tex_coords_matrix=surface.uv,
            v_scalar_array=q,
        ),
        surface.kind,
    )
    # muparser reads the literal back exactly (repr round-trips a float64)
    c = k / surface.radius
    ms.compute_coord_by_function(x=f"x-x*q*{c!r}", y=f"y-y*q*{c!r}",
                                 z=f"z-z*q*{c!r}" if surface.kind == "sphere" else "z")
    ms.compute_normal_per_vertex(weightmode=NORMAL_WEIGHTING)
    m = ms.current_mesh()
    vertices = m.vertex_matrix().astype(np.float64)
    normals = _weld_normals(vertices, m.vertex_normal_matrix().astype(np.float64))
    arrays = {
        "vertices": vertices.astype(np.float32),
        "faces": m.face_matrix().astype(np.uint32),
        "uv": m.vertex_tex_coord_matrix().astype(np.float32),
        "normals": normals.astype(np.float32),
    }
    stats: dict[str, Any] = {
        "surface": surface.kind,
        "radius": surface.radius,
        "height": surface.height,
        "tiling": list(surface.tiling),
        "depth_unit": surface.depth_unit,
        "map_width": int(depth.shape[1]),
        "map_height": int(depth.shape[0]),
        "vertices": int(arrays["vertices"].shape[0]),
        "faces": int(arrays["faces"].shape[0]),
        "normal_weighting": NORMAL_WEIGHTING,
        "checksum": arrays_checksum(arrays),
        "key": None,
    }
    return DisplacedMesh(stats=stats, **arrays)


__all__ = ["SURFACE_KINDS", "Surface", "displace_surface", "frame_at", "make_surface",
           "tile_local"]
