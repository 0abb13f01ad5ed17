"""The base-surface interface (:class:`Surface`), its registry, and what the curved kinds
share (:class:`Parametric`, :class:`Tessellation`, the truth mesh).

A surface is one file in this package: a frozen dataclass subclassing :class:`Surface`
(or :class:`Parametric`, for a parametric surface over ``(a, b)`` in [0, 1]^2) with a
``kind``. Defining the class registers it under its kind; the package imports every module
of its folder, so the registry is the folder (:func:`surface_class`, :func:`known_kinds`).

Conventions of the curved kinds (docs/curved.md says the same at more length):

* **Parameters.** ``(a, b)`` in [0, 1]^2 are the surface parameters; the texture
  coordinate is ``uv = (tile_u * a, tile_v * b)`` (``tiling = (tile_u, tile_v)``).
* **The seam** is a = 0 = 1, i.e. ``phi = 0``: the half-plane y = 0, x > 0. Its vertices
  are duplicated (one copy with a = 0, one with a = 1; same position, frame and normal).
* **Frame.** tangent ``T = dP/da / |dP/da|``; bitangent ``B`` = dP/db orthogonalized
  against T and normalized; normal ``N = T x B``, the outward normal. So T, B, N is
  orthonormal and right-handed, and it reduces to the flat patch's (+x, +y, +z) in the
  tangent plane.
* **Texel size** (world length of one texel): along u ``|dP/da| / (tile_u W)``, along v
  ``|dP/db| / (tile_v H)`` for a W x H map.
* **Depth unit.** The truth displaces a point inward by ``depth_scale * depth_unit * D``
  with ``depth_unit = |dP/db| / tile_v``, the world length of one UV unit along v,
  constant over each surface, so the height volume is a shell of constant thickness
  ``depth_scale * depth_unit`` (on the flat patch the same rule gives ``depth_scale * S``).
* Faces are counter-clockwise seen from outside (geometric normal outward, like the
  patch's from +z); zero-area triangles (a sphere's poles) are left out.
"""

from __future__ import annotations

import dataclasses
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from study.core import budget
from study.core.mesh import NORMAL_WEIGHTING, DisplacedMesh, arrays_checksum, bilinear_depth
from study.core.schema import Field, SceneError, check_table, fmt_value

DEFAULT_KIND = "patch"
# what the study asks a surface instead of which kind it is (Surface's docstring)
DECISIONS = ("has_volume", "measures_floor", "takes_view_grid", "sweep_only", "curved_lists",
             "scored_by_view_angle", "periodic_u")
_REGISTRY: dict[str, type[Surface]] = {}


class Surface(ABC):
    """A base surface of a scene: its ``[surface]`` keys and their rules, its tessellation,
    the pom_gl entry that draws it, its view size. Subclasses are frozen dataclasses of
    the parameters the scene gives; a class with a ``kind`` is registered under it.

    ``keys``: the ``[surface]`` keys it takes besides ``kind`` (a key two kinds share must
    be the same :class:`study.core.schema.Field`); ``tiling``: ``(tile_u, tile_v)``.

    What the rest of the study asks a surface, each a class attribute named for what it
    decides (callers ask these, never which kind it is):

    * ``has_volume``: the patch's volume mode applies (the height volume's sides drawn too;
      docs/methods.md, Side entry);
    * ``measures_floor``: the reference floor is measured on it (the same mesh drawn as GL
      geometry against the truth, which covers by +z facing: the patch's check);
    * ``takes_view_grid``: a preset's view grid (elevations above the patch plane) replaces
      its views; else it keeps its own views at the grid's image size;
    * ``sweep_only``: only the sweep (``pom-study run``) measures it; the bench, the stress
      test, the tune and its check measure the patch and refuse it;
    * ``curved_lists``: the sweep renders it with the preset's ``curved_methods`` and
      ``curved_steps`` (with the curvature-aware variant), not ``methods`` and ``steps``;
    * ``scored_by_view_angle``: its rows are scored by :mod:`study.core.curved` (UV across
      the seam, depth in its depth unit, ``uv_err_world_*``) and carry view-angle bins
      beside the flat patch's (those render: it is scored on the GL thread);
    * ``periodic_u``: u wraps around (the seam): the auxiliary maps a method reads are
      built for the periodic tiling (pom_gl's ``aux_kinds(surface=True)``).

    And, as methods: :meth:`geometry` (what pom_gl draws), :meth:`gl_upload` (what that
    costs in memory), :meth:`triangles` (the truth mesh's size), :meth:`tessellate`.
    """

    kind: ClassVar[str]
    keys: ClassVar[dict[str, Field]] = {}
    has_volume: ClassVar[bool]
    measures_floor: ClassVar[bool]
    takes_view_grid: ClassVar[bool]
    sweep_only: ClassVar[bool]
    curved_lists: ClassVar[bool]
    scored_by_view_angle: ClassVar[bool]
    periodic_u: ClassVar[bool]

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "kind" not in cls.__dict__:
            return  # an intermediate base (Parametric)
        unset = [name for name in DECISIONS if not isinstance(getattr(cls, name, None), bool)]
        if unset:
            raise ValueError(f"surface kind {cls.kind!r}: set {', '.join(unset)} (True or "
                             "False; Surface's docstring says what each decides)")
        if cls.kind in _REGISTRY:
            raise ValueError(f"surface kind {cls.kind!r}: defined twice "
                             f"({_REGISTRY[cls.kind].__module__} and {cls.__module__})")
        for key, f in cls.keys.items():
            for other in _REGISTRY.values():
                if key in other.keys and other.keys[key] != f:
                    raise ValueError(f"surface kind {cls.kind!r}: key {key!r} differs from "
                                     f"{other.kind!r}'s")
        _REGISTRY[cls.kind] = cls

    @classmethod
    @abstractmethod
    def from_table(cls, values: dict[str, Any], raw: dict[str, Any], where: str) -> Surface:
        """The surface of a ``[surface]`` table: ``values`` its keys checked against
        :attr:`keys` (absent ones at their defaults), ``raw`` the table as written (for
        messages); the rules between keys raise :class:`SceneError` naming ``where``."""

    @classmethod
    def refuse(cls, key: str) -> str:
        """Why this kind refuses ``key``, a key another kind takes (the message's tail)."""
        owners = " or ".join(k for k in known_kinds() if key in _REGISTRY[k].keys)
        return f"only a {owners} has a {key}"

    @abstractmethod
    def view_size(self, patch_size: float) -> float:
        """World length a view's ``distance`` is counted in (the scene's ``patch_size``
        given for the patch)."""

    @abstractmethod
    def triangles(self, map_shape: tuple[int, int], mesh_refine: int) -> tuple[int, str]:
        """The truth mesh's triangle count for a map of shape (H, W) (an upper bound for
        the memory budget) and how to name that mesh in a message."""

    @abstractmethod
    def tessellate(self, map_shape: tuple[int, int]) -> Tessellation | None:
        """The base mesh for a map of shape (H, W); None for the patch (pom_gl draws it as
        one quad and :mod:`study.core.mesh` builds its truth mesh)."""

    @abstractmethod
    def gl_matrices(self, camera: Any, depth_scale: float, patch_size: float
                    ) -> tuple[np.ndarray, np.ndarray, float]:
        """(view, projection, the ``patch_size`` pom_gl takes) for ``camera``
        (:class:`study.core.camera.Camera`)."""

    @abstractmethod
    def geometry(self, tess: Tessellation | None, volume: bool = False) -> Any:
        """What pom_gl draws for this surface (a :data:`pom_gl.Geometry`): the patch's
        quad (``volume``: with the height volume's sides) or the curved base mesh
        ``tess``; ValueError for a volume of a surface that has none."""

    @abstractmethod
    def gl_upload(self, map_shape: tuple[int, int], mesh_refine: int) -> tuple[int, str]:
        """What a pom_gl render of it uploads beside the frame's buffers, for the memory
        budget: (bytes, how to name it in a message, "" for nothing)."""


def known_kinds() -> tuple[str, ...]:
    """The registered kinds: the default (``patch``) first, then the rest sorted."""
    rest = sorted(k for k in _REGISTRY if k != DEFAULT_KIND)
    return ((DEFAULT_KIND,) if DEFAULT_KIND in _REGISTRY else ()) + tuple(rest)


def surface_class(kind: str) -> type[Surface]:
    """The class registered under ``kind``; ValueError naming the known kinds."""
    if kind not in _REGISTRY:
        raise ValueError(f"kind must be one of {known_kinds()}, got {kind!r}")
    return _REGISTRY[kind]


def unregister(kind: str) -> None:
    """Remove ``kind`` from the registry (a test's own surface, after the test)."""
    _REGISTRY.pop(kind, None)


def parse_surface(table: Any, where: str) -> Surface:
    """The ``[surface]`` table of the scene file ``where``: strict like every other table
    (types, ranges, an unknown key with a suggestion, an unknown kind with the known
    kinds), then a key the kind does not take, then the kind's own rules."""
    schema: dict[str, Field] = {"kind": Field("str", DEFAULT_KIND, choices=known_kinds())}
    for kind in known_kinds():
        schema.update(_REGISTRY[kind].keys)
    values = check_table(table, schema, f"{where}: surface")
    cls = _REGISTRY[values["kind"]]
    for key in sorted(set(table) - {"kind"} - set(cls.keys)):
        raise SceneError(f"{where}: surface.{key} = {fmt_value(table[key])}: "
                         f"{cls.refuse(key)}")
    return cls.from_table({k: values[k] for k in cls.keys}, table, where)


@dataclass(frozen=True)
class Tessellation:
    """A tessellated base surface with its frame.

    Per vertex (N rows): ``vertices`` (N, 3) float64 world; ``normals``, ``tangents``,
    ``bitangents`` (N, 3) float64 unit; ``params`` (N, 2) float64 surface parameters (a, b)
    in [0, 1]; ``uv`` (N, 2) float64 texture coordinates (params times tiling);
    ``texel_scale`` (N, 2) float64 world length of one UV unit along u and along v
    (``|dP/da| / tile_u``, ``|dP/db| / tile_v``; divide by the map's W, H for one texel).
    ``faces`` (F, 3) int64, counter-clockwise from outside. ``depth_unit``: world length of
    the height volume's unit depth (module docstring). ``curvature`` (N, 2) float64: the
    normal curvature along T and along B, 1 / world units, convex > 0 (cylinder (1/R, 0),
    sphere (1/R, 1/R)). ``shape``: the :class:`Parametric` surface it tessellates.
    """

    shape: Parametric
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
    def kind(self) -> str:
        return self.shape.kind

    @property
    def vertex_count(self) -> int:
        return int(self.vertices.shape[0])

    def texel_size(self, map_shape: tuple[int, int]) -> np.ndarray:
        """(N, 2) float64: world length of one texel along u and v at each vertex, for a
        map of shape (H, W)."""
        h, w = map_shape
        return self.texel_scale / np.array([float(w), float(h)])


def grid_faces(n_a: int, n_b: int, drop_south: bool, drop_north: bool) -> np.ndarray:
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


@dataclass(frozen=True)
class Parametric(Surface):
    """A closed parametric surface over ``(a, b)`` (module docstring), u periodic: drawn by
    ``Renderer.draw`` (a ``SurfaceGeometry``), its truth the tessellation displaced by pymeshlab.

    ``radius`` (world units); ``segments = (n_a, n_b)`` quads along u and v (None: two
    quads per texel, ``(2 tile_u W, 2 tile_v H)`` for a W x H map, so that a vertex lies on
    every texel center, where the truth samples the map); ``tiling = (tile_u, tile_v)``
    (tile_u a whole number: u is periodic). A subclass gives :meth:`grid`, :meth:`frame`,
    :meth:`inward` and :meth:`view_size`, and ``min_segments``.
    """

    radius: float = 1.0
    segments: tuple[int, int] | None = None
    tiling: tuple[float, float] = (1.0, 1.0)

    has_volume: ClassVar[bool] = False
    measures_floor: ClassVar[bool] = False
    takes_view_grid: ClassVar[bool] = False
    sweep_only: ClassVar[bool] = True
    curved_lists: ClassVar[bool] = True
    scored_by_view_angle: ClassVar[bool] = True
    periodic_u: ClassVar[bool] = True
    min_segments: ClassVar[tuple[int, int]] = (3, 1)
    keys: ClassVar[dict[str, Field]] = {
        "radius": Field("float", 1.0, lo=0.0, lo_open=True, hi=1e4),
        "segments": Field("list[int]", lo=1, hi=8192),
        "tiling": Field("list[float]", (1.0, 1.0), lo=0.0, lo_open=True, hi=1024.0),
    }

    @classmethod
    def from_table(cls, values: dict[str, Any], raw: dict[str, Any], where: str) -> Surface:
        for key in ("segments", "tiling"):
            if values[key] is not None and len(values[key]) != 2:
                raise SceneError(f"{where}: surface.{key} = {fmt_value(raw[key])}: expected "
                                 "a list of 2 (along u, along v)")
        segments = None
        if values["segments"] is not None:
            n_a, n_b = values["segments"]
            if n_a < cls.min_segments[0] or n_b < cls.min_segments[1]:
                raise SceneError(f"{where}: surface.segments = {fmt_value(raw['segments'])}: "
                                 f"expected at least {list(cls.min_segments)} for a {cls.kind}")
            segments = (int(n_a), int(n_b))
        tile_u, tile_v = values["tiling"]
        if not float(tile_u).is_integer():
            raise SceneError(f"{where}: surface.tiling = {fmt_value(raw['tiling'])}: expected a "
                             "whole number of tiles around u (u is periodic; a fraction opens "
                             "the seam)")
        return cls(**{**values, "segments": segments, "tiling": (float(tile_u), float(tile_v))})

    def segments_for(self, map_shape: tuple[int, int]) -> tuple[int, int]:
        """The tessellation for a map of shape (H, W)."""
        if self.segments is not None:
            return self.segments
        h, w = map_shape
        return (max(3, round(2 * self.tiling[0] * w)), max(2, round(2 * self.tiling[1] * h)))

    def triangles(self, map_shape: tuple[int, int], mesh_refine: int) -> tuple[int, str]:
        n_a, n_b = self.segments_for(map_shape)
        return 2 * n_a * n_b, f"{self.kind} segments [{n_a}, {n_b}]"

    def tessellate(self, map_shape: tuple[int, int]) -> Tessellation:
        return self.mesh(self.segments_for(map_shape))

    def gl_matrices(self, camera: Any, depth_scale: float, patch_size: float
                    ) -> tuple[np.ndarray, np.ndarray, float]:
        # clip planes about the bounding sphere; render_surface takes t in world units
        near, far = camera.near_far((0.0, 0.0, 0.0), 0.5 * self.view_size(patch_size))
        return camera.view_matrix(), camera.projection_matrix(near, far), 1.0

    def geometry(self, tess: Tessellation | None, volume: bool = False) -> Any:
        from pom_gl import SurfaceGeometry

        if volume:
            raise ValueError(f"a {self.kind} has no volume mode: the volume's sides are the "
                             "patch's (docs/curved.md)")
        return SurfaceGeometry.of(tess.vertices, tess.faces, tess.uv, tess.normals,
                                  tess.tangents, tess.texel_scale, tess.depth_unit,
                                  tess.tiling, tess.curvature)

    def gl_upload(self, map_shape: tuple[int, int], mesh_refine: int) -> tuple[int, str]:
        # the base mesh goes up as GL buffers (counted as the truth's bytes per triangle)
        triangles, mesh = self.triangles(map_shape, mesh_refine)
        return (budget.TRUTH_BYTES_PER_TRIANGLE * triangles,
                f" on {mesh} ({triangles:,} triangles)")

    @abstractmethod
    def grid(self, aa: np.ndarray, bb: np.ndarray, cp: np.ndarray, sp: np.ndarray,
             n_a: int, n_b: int) -> dict[str, Any]:
        """The surface at the grid's parameters ``aa``, ``bb`` (N,) (``cp``, ``sp``: cos
        and sin of ``phi = 2 pi a``, exact on the seam): ``vertices``, ``bitangents`` (N,
        3), ``da``, ``db`` (N,) ``|dP/da|``, ``|dP/db|``, ``faces``, ``curvature`` (N, 2)
        and ``height`` (the recorded height)."""

    @abstractmethod
    def frame(self, tess: Tessellation, a: np.ndarray, b: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """At any parameters ``a``, ``b`` (...): the outward unit normal (..., 3) and
        ``|dP/da|``, ``|dP/db|`` (...), float64."""

    @abstractmethod
    def inward(self, c: str) -> tuple[str, str, str]:
        """The muparser expressions of x, y, z that move a vertex inward along the outward
        normal by ``q * K`` (``c``: the literal ``K / radius``)."""

    def mesh(self, segments: tuple[int, int]) -> Tessellation:
        """The tessellation with ``segments = (n_a, n_b)`` quads along a and b; ValueError
        on too few segments or a radius or tiling out of range."""
        n_a, n_b = int(segments[0]), int(segments[1])
        if n_a < self.min_segments[0] or n_b < self.min_segments[1]:
            raise ValueError(f"too few segments {segments} for a {self.kind}")
        radius = self.radius
        if not (radius > 0.0 and math.isfinite(radius)):
            raise ValueError(f"radius must be finite and > 0, got {radius}")
        tile_u, tile_v = float(self.tiling[0]), float(self.tiling[1])
        if not (tile_u > 0.0 and tile_v > 0.0):
            raise ValueError(f"tiling must be > 0, got {self.tiling}")
        a = np.arange(n_a + 1, dtype=np.float64) / n_a
        b = np.arange(n_b + 1, dtype=np.float64) / n_b
        aa, bb = np.meshgrid(a, b)  # (n_b + 1, n_a + 1), rows along b
        aa, bb = aa.ravel(), bb.ravel()
        phi = 2.0 * math.pi * aa
        cp, sp = np.cos(phi), np.sin(phi)
        # exact values on the seam and quarter turns keep duplicated vertices identical
        cp[aa == 1.0], sp[aa == 1.0] = 1.0, 0.0
        tangents = np.stack([-sp, cp, np.zeros_like(cp)], axis=1)
        g = self.grid(aa, bb, cp, sp, n_a, n_b)
        # orthogonalize B against T (exact already; kept so the rule is the code's), N = T x B
        bitangents = g["bitangents"]
        bitangents = bitangents - np.sum(bitangents * tangents, axis=1, keepdims=True) * tangents
        bitangents /= np.linalg.norm(bitangents, axis=1, keepdims=True)
        normals = np.cross(tangents, bitangents)
        params = np.stack([aa, bb], axis=1)
        uv = params * np.array([tile_u, tile_v])
        texel_scale = np.stack([g["da"] / tile_u, g["db"] / tile_v], axis=1)
        return Tessellation(
            shape=self, radius=float(radius), height=g["height"], tiling=(tile_u, tile_v),
            vertices=g["vertices"], normals=normals, tangents=tangents, bitangents=bitangents,
            params=params, uv=uv, texel_scale=texel_scale, faces=g["faces"],
            depth_unit=float(g["db"][0] / tile_v), curvature=g["curvature"],
        )


def make_surface(
    kind: str,
    radius: float = 1.0,
    segments: tuple[int, int] = (64, 32),
    tiling: tuple[float, float] = (1.0, 1.0),
    height: float | None = None,
) -> Tessellation:
    """The tessellation of the curved ``kind`` with ``segments = (n_a, n_b)`` quads along
    a and b. ``height``: for a kind that takes one (the cylinder's length; default
    ``2 pi R * tile_v / tile_u``, square texels of a square map); ignored otherwise."""
    cls = surface_class(kind)
    if not issubclass(cls, Parametric):
        raise ValueError(f"kind must be a curved one, got {kind!r} (the patch is drawn as a QuadGeometry)")
    names = {f.name for f in dataclasses.fields(cls)}
    extra = {"height": height} if "height" in names else {}
    return cls(radius=radius, segments=tuple(segments), tiling=tuple(tiling), **extra).mesh(
        segments)


def frame_at(surface: Tessellation, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The smooth base surface at texture coordinates ``uv`` (..., 2) (any points, not only
    vertices): the outward unit normal (..., 3) and the world length of one UV unit along
    u and v (..., 2), float64 (the sphere's ``Su`` is 0 at the poles)."""
    uv = np.asarray(uv, dtype=np.float64)
    a = uv[..., 0] / surface.tiling[0]
    b = uv[..., 1] / surface.tiling[1]
    normal, su, sv = surface.shape.frame(surface, a, b)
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


def _displaced_arrays(surface: Tessellation, depth: np.ndarray,
                      depth_scale: float) -> dict[str, np.ndarray]:
    """pymeshlab's displacement of ``surface`` by ``depth`` ((H, W) float32 in [0, 1]), as
    described in :func:`displace_surface`: vertices (N, 3) and normals (N, 3) float32,
    faces (F, 3) uint32, uv (N, 2) float32."""
    import pymeshlab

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
    x, y, z = surface.shape.inward(repr(c))
    ms.compute_coord_by_function(x=x, y=y, z=z)
    ms.compute_normal_per_vertex(weightmode=NORMAL_WEIGHTING)
    m = ms.current_mesh()
    vertices = m.vertex_matrix().astype(np.float64)
    normals = _weld_normals(vertices, m.vertex_normal_matrix().astype(np.float64))
    return {
        "vertices": vertices.astype(np.float32),
        "faces": m.face_matrix().astype(np.uint32),
        "uv": m.vertex_tex_coord_matrix().astype(np.float32),
        "normals": normals.astype(np.float32),
    }


def _displaced_stats(surface: Tessellation, depth: np.ndarray,
                     arrays: dict[str, np.ndarray]) -> dict[str, Any]:
    """The displaced mesh's stats: the surface's shape, the map's size, the counts,
    the normal weighting and the arrays' checksum (its cache key is set later)."""
    return {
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


def displace_surface(surface: Tessellation, depth: np.ndarray, depth_scale: float) -> DisplacedMesh:
    """The truth mesh of a curved surface: each vertex moved inward along its normal by
    ``depth_scale * depth_unit * D(uv)`` by pymeshlab.

    ``D`` is :func:`study.core.mesh.bilinear_depth` of ``depth`` ((H, W) in [0, 1], row 0 at
    v = 0) at the vertex's :func:`tile_local` UV, given to pymeshlab as vertex quality ``q``;
    ``compute_coord_by_function`` moves ``p`` to ``p - n * q * K`` (``K = depth_scale *
    depth_unit``, ``n`` the surface's unit normal). pymeshlab's ``Mesh`` recomputes any
    normals it is given (checked with 2025.7), so the filter writes ``n`` from the position:
    each kind's :meth:`Parametric.inward` (radial on the cylinder and the sphere, ``n = (x,
    y, 0) / R`` and ``p / R``, so each coordinate scales by ``1 - q K / R``; the cylinder's
    z stays). Normals are then
    recomputed by pymeshlab (weighted by angle) and averaged over the seam's and the poles'
    duplicated vertices. The surface function is sampled only at the vertices: tessellate
    at least as finely as the map's texels (the truth's floor is then the flat patch's).
    Faces keep the surface's outward winding; UVs are the surface's (tiled) UVs.
    """
    depth = np.ascontiguousarray(depth, dtype=np.float32)
    if depth.ndim != 2 or min(depth.shape) < 1 or not np.isfinite(depth).all():
        raise ValueError(f"depth must be a finite (H, W) array, got shape {depth.shape}")
    if not (depth_scale >= 0.0 and math.isfinite(depth_scale)):
        raise ValueError(f"depth_scale must be finite and >= 0, got {depth_scale}")
    arrays = _displaced_arrays(surface, depth, depth_scale)
    return DisplacedMesh(stats=_displaced_stats(surface, depth, arrays), **arrays)



__all__ = ["DECISIONS", "DEFAULT_KIND", "Parametric", "Surface", "Tessellation",
           "displace_surface", "frame_at", "grid_faces", "known_kinds", "make_surface",
           "parse_surface", "surface_class", "tile_local", "unregister"]
