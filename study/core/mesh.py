"""The displaced mesh: the heightfield as triangles, built by pymeshlab.

The ground truth ray traces the surface function (docs/conventions.md) ``D(u, v)`` (bilinear between texel
centers, clamp-to-edge) as an explicit triangle mesh:

* **Grid.** Vertices sit on the texel centers plus the clamped border, so along u the
  vertex coordinates are ``0, 0.5/W, 1.5/W, ..., (W - 0.5)/W, 1`` (``W + 2`` of them; the
  same along v with H) and the mesh spans the whole patch, ``[-Sx/2, Sx/2] x [-Sy/2, Sy/2]``
  (``pom_gl.patch.patch_extent``: S = ``patch_size`` the long side, texels square). The border
  strips are exact (there D is constant across the strip and linear along it); each
  interior cell is a bilinear patch cut into two triangles along its (0,0)-(1,1) diagonal.
  ``refine = r`` (1, 2 or 4) splits each interior cell into ``r x r`` sub-cells whose
  vertices are sampled from the bilinear function, so the triangles approach it.
  Triangles are counter-clockwise seen from +z (geometric normal up).
* **Displacement** by a pymeshlab filter: the flat grid goes in with the vertex depth as
  vertex quality and ``compute_coord_by_function(z='-q*K')``, ``K = depth_scale * S``,
  moves it down to ``(x, y, -depth_scale * S * D(u, v))``. Per-vertex UVs are the vertex
  ``(u, v)`` (``u = x/Sx + 1/2``, ``v = y/Sy + 1/2``); per-vertex normals come from pymeshlab
  (``compute_normal_per_vertex``, weighted by angle).
* **Optional simplification** with a bounded error: ``max_error`` (in depth units, i.e. a
  fraction of ``depth_scale * S``) bounds the two-sided Hausdorff distance between the
  simplified and the full mesh, measured by pymeshlab with ``samplenum`` = the full vertex
  count (its default of 8 samples is meaningless). The target face count of pymeshlab's
  quadric edge collapse is found by bisection; UVs and the patch outline are kept
  (``optimalplacement=False, preserveboundary=True, preservetopology=True``).
* **The floor.** :func:`measure_floor` samples every triangle on a barycentric lattice
  and compares the mesh's depth with the numpy bilinear function there: ``floor_max`` and
  the area-weighted ``floor_mean`` of ``|dz|`` in depth units. For the unsimplified grid the
  lattice contains each cell's diagonal midpoint, where the error of a triangulated
  bilinear patch peaks (``|twist| / 4``, twist = ``D00 - D10 - D01 + D11``), so the
  maximum is exact. The floor is the mesh as Mitsuba sees it (float32 positions).

:func:`build_mesh` does all of this and caches the result by content key (depth array,
parameters, this file); a cached entry carries a checksum and is checked on load: a
corrupt or altered entry is deleted and rebuilt, never used.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pom_gl.patch import patch_extent
from study.core.cache import CODE_SOURCES, Cache, arrays_digest

MESH_SOURCES = CODE_SOURCES
REFINE_CHOICES = (1, 2, 4)
NORMAL_WEIGHTING = "By Angle"
_ARRAY_NAMES = ("vertices", "faces", "uv", "normals")


@dataclass(frozen=True)
class DisplacedMesh:
    """A displaced heightfield mesh ready for Mitsuba.

    ``vertices`` (N, 3) float32 world units; ``faces`` (F, 3) uint32, counter-clockwise from
    +z; ``uv`` (N, 2) float32; ``normals`` (N, 3) float32 unit; ``stats`` JSON-able dict
    (counts, options, floor, Hausdorff distance, build time, content key).
    """

    vertices: np.ndarray
    faces: np.ndarray
    uv: np.ndarray
    normals: np.ndarray
    stats: dict[str, Any] = field(default_factory=dict)

    @property
    def vertex_count(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def face_count(self) -> int:
        return int(self.faces.shape[0])


class MeshError(ValueError):
    """Bad input to the mesh builder, or a mesh that fails its integrity check."""


# -- the surface function ------------------------------------------------------------------


def bilinear_depth(depth: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The surface function D(u, v) of docs/conventions.md: bilinear between texel centers, clamp-to-edge.

    ``depth`` (H, W) array, row 0 at v = 0; ``u``, ``v`` arrays of the same shape, any
    values (clamped). Returns float64 depth, shape of ``u``. What ``textureLod`` with LINEAR
    filtering and CLAMP_TO_EDGE returns (in exact arithmetic).
    """
    d = np.asarray(depth, dtype=np.float64)
    h, w = d.shape
    x = np.clip(np.asarray(u, dtype=np.float64) * w - 0.5, 0.0, w - 1)
    y = np.clip(np.asarray(v, dtype=np.float64) * h - 0.5, 0.0, h - 1)
    j0 = np.minimum(np.floor(x).astype(np.int64), max(w - 2, 0))
    i0 = np.minimum(np.floor(y).astype(np.int64), max(h - 2, 0))
    j1 = np.minimum(j0 + 1, w - 1)
    i1 = np.minimum(i0 + 1, h - 1)
    fx = x - j0
    fy = y - i0
    top = d[i0, j0] * (1.0 - fx) + d[i0, j1] * fx
    bottom = d[i1, j0] * (1.0 - fx) + d[i1, j1] * fx
    return top * (1.0 - fy) + bottom * fy


def grid_axis(texels: int, refine: int = 1) -> np.ndarray:
    """Vertex coordinates in [0, 1] along one axis of ``texels`` texels, float64.

    ``0``, the texel centers with ``refine - 1`` extra samples between neighbours, ``1``:
    ``(texels - 1) * refine + 3`` values.
    """
    inner = (np.arange((texels - 1) * refine + 1, dtype=np.float64) / refine + 0.5) / texels
    return np.concatenate([[0.0], inner, [1.0]])


def grid_mesh(depth: np.ndarray, refine: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The flat grid: vertex uv (N, 2) float64, faces (F, 3) int32 (counter-clockwise from
    +z), and the vertex depth D(u, v) (N,) float64 sampled from the bilinear function."""
    h, w = depth.shape
    us = grid_axis(w, refine)
    vs = grid_axis(h, refine)
    uu, vv = np.meshgrid(us, vs)  # (rows along v, cols along u)
    uv = np.stack([uu.ravel(), vv.ravel()], axis=1)
    q = bilinear_depth(depth, uu, vv).ravel()
    ncol, nrow = len(us), len(vs)
    idx = np.arange(nrow * ncol, dtype=np.int64).reshape(nrow, ncol)
    a = idx[:-1, :-1].ravel()  # (u0, v0)
    b = idx[:-1, 1:].ravel()  # (u1, v0)
    c = idx[1:, 1:].ravel()  # (u1, v1)
    d = idx[1:, :-1].ravel()  # (u0, v1)
    faces = np.empty((2 * a.size, 3), dtype=np.int32)
    faces[0::2] = np.stack([a, b, c], axis=1)
    faces[1::2] = np.stack([a, c, d], axis=1)
    return uv, faces, q


# -- pymeshlab -----------------------------------------------------------------------------


def _meshset_displaced(uv: np.ndarray, faces: np.ndarray, q: np.ndarray, k: float,
                       extent: tuple[float, float]):
    """A pymeshlab MeshSet holding the grid displaced by pymeshlab, with vertex normals;
    ``extent`` is the patch's (Sx, Sy)."""
    import pymeshlab

    flat = np.zeros((uv.shape[0], 3), dtype=np.float64)
    flat[:, 0] = (uv[:, 0] - 0.5) * extent[0]
    flat[:, 1] = (uv[:, 1] - 0.5) * extent[1]
    ms = pymeshlab.MeshSet()
    ms.add_mesh(
        pymeshlab.Mesh(
            vertex_matrix=flat,
            face_matrix=faces,
            v_tex_coords_matrix=uv,
            v_scalar_array=q,
        ),
        "heightfield",
    )
    # muparser reads the literal back exactly (repr round-trips a float64)
    ms.compute_coord_by_function(z=f"-q*{k!r}")
    ms.compute_normal_per_vertex(weightmode=NORMAL_WEIGHTING)
    return ms


def _current_arrays(ms) -> dict[str, np.ndarray]:
    m = ms.current_mesh()
    normals = m.vertex_normal_matrix().astype(np.float64)
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-30)
    return {
        "vertices": m.vertex_matrix().astype(np.float32),
        "faces": m.face_matrix().astype(np.uint32),
        "uv": m.vertex_tex_coord_matrix().astype(np.float32),
        "normals": normals.astype(np.float32),
    }


def _hausdorff_two_sided(ms, full_id: int, other_id: int, samples: int) -> tuple[float, float]:
    """(max, mean) of the two-sided Hausdorff distance, world units."""
    worst, mean = 0.0, 0.0
    for a, b in ((full_id, other_id), (other_id, full_id)):
        res = ms.get_hausdorff_distance(
            sampledmesh=a, targetmesh=b, samplevert=True, sampleface=True, samplenum=samples
        )
        worst = max(worst, float(res["max"]))
        mean = max(mean, float(res["mean"]))
    return worst, mean


def _simplify(ms, max_error_world: float, max_steps: int = 14) -> tuple[dict, dict[str, Any]]:
    """Bisect the quadric-collapse target face count so that the two-sided Hausdorff
    distance to the full mesh stays within ``max_error_world``. Returns the arrays of the
    smallest mesh found within the bound and the search record."""
    full = ms.current_mesh()
    full_id = ms.current_mesh_id()
    n_faces = full.face_number()
    samples = max(full.vertex_number(), 1000)
    best = _current_arrays(ms)
    best_h = (0.0, 0.0)
    lo, hi = 2, n_faces  # lo: not known feasible; hi: feasible (the full mesh)
    tried: list[list[float]] = []
    for _ in range(max_steps):
        if hi <= lo * 1.05 or hi - lo <= 16:
            break
        target = int(round(math.sqrt(lo * hi)))
        ms.add_mesh(full, "trial")
        trial_id = ms.current_mesh_id()
        ms.meshing_decimation_quadric_edge_collapse(
            targetfacenum=target,
            qualitythr=0.3,
            preserveboundary=True,
            boundaryweight=1.0,
            preservenormal=True,
            preservetopology=True,
            optimalplacement=False,
            planarquadric=True,
            autoclean=True,
        )
        ms.compute_normal_per_vertex(weightmode=NORMAL_WEIGHTING)
        got_faces = ms.current_mesh().face_number()
        h_max, h_mean = _hausdorff_two_sided(ms, full_id, trial_id, samples)
        tried.append([target, got_faces, h_max])
        if h_max <= max_error_world:
            hi = target
            ms.set_current_mesh(trial_id)
            best = _current_arrays(ms)
            best_h = (h_max, h_mean)
        else:
            lo = target
        ms.set_current_mesh(trial_id)
        ms.delete_current_mesh()
        ms.set_current_mesh(full_id)
    return best, {
        "target_faces": int(hi),
        "hausdorff_max_world": best_h[0],
        "hausdorff_mean_world": best_h[1],
        "bisection": tried,
    }


# -- the floor -----------------------------------------------------------------------------


def _lattice(samples_per_edge: int) -> np.ndarray:
    n = samples_per_edge
    pts = [(i / n, j / n, (n - i - j) / n) for i in range(n + 1) for j in range(n + 1 - i)]
    return np.array(pts, dtype=np.float64)  # (P, 3) barycentric


def measure_floor(
    vertices: np.ndarray,
    faces: np.ndarray,
    depth: np.ndarray,
    depth_scale: float,
    patch_size: float = 1.0,
    samples_per_edge: int = 4,
    chunk: int = 100_000,
) -> dict[str, float]:
    """The mesh's deviation from the bilinear surface, in depth units.

    Samples each triangle at the ``(n+1)(n+2)/2`` points of a barycentric lattice
    (``n = samples_per_edge``) and compares ``-z / (depth_scale * S)`` there with
    :func:`bilinear_depth` at the point's ``(u, v) = (x/Sx + 1/2, y/Sy + 1/2)`` (the
    patch of ``depth``'s shape, S its long side). Returns
    ``floor_max`` and ``floor_mean`` (mean weighted by projected triangle area) of ``|dz|``,
    and ``floor_samples``.
    """
    k = depth_scale * patch_size
    if k <= 0:
        raise MeshError(f"depth_scale * patch_size must be > 0, got {k}")
    sx, sy = patch_extent(patch_size, np.shape(depth))
    bary = _lattice(samples_per_edge)
    verts = np.asarray(vertices, dtype=np.float64)
    tris = np.asarray(faces, dtype=np.int64)
    worst, weighted, area_sum = 0.0, 0.0, 0.0
    for start in range(0, tris.shape[0], chunk):
        f = tris[start : start + chunk]
        p0, p1, p2 = verts[f[:, 0]], verts[f[:, 1]], verts[f[:, 2]]
        # (T, P, 3) sample points
        pts = (
            bary[None, :, 0, None] * p0[:, None, :]
            + bary[None, :, 1, None] * p1[:, None, :]
            + bary[None, :, 2, None] * p2[:, None, :]
        )
        u = pts[..., 0] / sx + 0.5
        v = pts[..., 1] / sy + 0.5
        dz = np.abs(-pts[..., 2] / k - bilinear_depth(depth, u, v))
        e1, e2 = p1[:, :2] - p0[:, :2], p2[:, :2] - p0[:, :2]
        area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
        worst = max(worst, float(dz.max(initial=0.0)))
        weighted += float(np.sum(dz.mean(axis=1) * area))
        area_sum += float(area.sum())
    return {
        "floor_max": worst,
        "floor_mean": weighted / area_sum if area_sum > 0 else 0.0,
        "floor_samples": int(tris.shape[0] * bary.shape[0]),
        "floor_samples_per_edge": int(samples_per_edge),
    }


# -- integrity and cache -------------------------------------------------------------------


def arrays_checksum(arrays: dict[str, np.ndarray]) -> str:
    """The mesh's identity: the cache's digest (:func:`study.core.cache.arrays_digest`) of
    its geometry arrays alone (vertices, faces, uv, normals), whatever else travels along."""
    return arrays_digest({name: arrays[name] for name in _ARRAY_NAMES})


def mesh_checksum(mesh: DisplacedMesh) -> str:
    """sha256 of a mesh's arrays (the one in ``stats["checksum"]`` when present)."""
    return mesh.stats.get("checksum") or arrays_checksum(_arrays_of(mesh))


def check_mesh(arrays: dict[str, np.ndarray], stats: dict[str, Any] | None = None) -> None:
    """Raise :class:`MeshError` unless the arrays form a sane mesh (and match the checksum
    in ``stats``, when it has one)."""
    for name in _ARRAY_NAMES:
        if name not in arrays:
            raise MeshError(f"mesh has no {name!r} array")
    v, f, uv, n = (arrays[k] for k in _ARRAY_NAMES)
    nv = v.shape[0] if v.ndim == 2 else -1
    if v.shape != (nv, 3) or nv < 3 or v.dtype != np.float32:
        raise MeshError(f"vertices: bad shape/dtype {v.shape} {v.dtype}")
    if f.ndim != 2 or f.shape[1] != 3 or f.shape[0] < 1 or f.dtype != np.uint32:
        raise MeshError(f"faces: bad shape/dtype {f.shape} {f.dtype}")
    if uv.shape != (nv, 2) or n.shape != (nv, 3):
        raise MeshError(f"uv {uv.shape} / normals {n.shape} do not match {nv} vertices")
    if int(f.max()) >= nv:
        raise MeshError(f"faces index vertex {int(f.max())} of {nv}")
    for name, a in (("vertices", v), ("uv", uv), ("normals", n)):
        if not np.isfinite(a).all():
            raise MeshError(f"{name} hold NaN or Inf")
    if stats is not None and "checksum" in stats and stats["checksum"] != arrays_checksum(arrays):
        raise MeshError("mesh arrays do not match their checksum")


def mesh_inputs(
    depth: np.ndarray, depth_scale: float, patch_size: float, refine: int, max_error: float | None
) -> dict[str, Any]:
    """The canonical inputs of a mesh's content key."""
    import pymeshlab

    try:
        from importlib.metadata import version

        pml = version("pymeshlab")
    except Exception:  # noqa: BLE001
        pml = getattr(pymeshlab, "__version__", "unknown")
    return {
        "depth": np.ascontiguousarray(depth, dtype=np.float32),
        "depth_scale": float(depth_scale),
        "patch_size": float(patch_size),
        "refine": int(refine),
        "max_error": None if max_error is None else float(max_error),
        "normal_weighting": NORMAL_WEIGHTING,
        "pymeshlab": pml,
    }


def _compute_mesh(
    depth: np.ndarray, depth_scale: float, patch_size: float, refine: int, max_error: float | None
) -> DisplacedMesh:
    t0 = time.perf_counter()
    k = depth_scale * patch_size
    uv, faces, q = grid_mesh(depth, refine)
    ms = _meshset_displaced(uv, faces, q, k, patch_extent(patch_size, depth.shape))
    t_displace = time.perf_counter() - t0
    full_vertices, full_faces = ms.current_mesh().vertex_number(), ms.current_mesh().face_number()
    simplify: dict[str, Any] = {}
    if max_error is not None:
        arrays, simplify = _simplify(ms, max_error * k)
        simplify = {
            "target_faces": simplify["target_faces"],
            "hausdorff_max": simplify["hausdorff_max_world"] / k,
            "hausdorff_mean": simplify["hausdorff_mean_world"] / k,
            "bisection": simplify["bisection"],
        }
    else:
        arrays = _current_arrays(ms)
    t_mesh = time.perf_counter() - t0
    floor = measure_floor(
        arrays["vertices"], arrays["faces"], depth, depth_scale, patch_size,
        samples_per_edge=4 if max_error is None else 8,
    )
    t_total = time.perf_counter() - t0
    h, w = depth.shape
    stats: dict[str, Any] = {
        "map_width": int(w),
        "map_height": int(h),
        "refine": int(refine),
        "max_error": max_error,
        "vertices": int(arrays["vertices"].shape[0]),
        "faces": int(arrays["faces"].shape[0]),
        "full_vertices": int(full_vertices),
        "full_faces": int(full_faces),
        "normal_weighting": NORMAL_WEIGHTING,
        **floor,
        "simplify": simplify or None,
        "build_s": {"displace": t_displace, "mesh": t_mesh, "total": t_total},
        "checksum": arrays_checksum(arrays),
    }
    return DisplacedMesh(stats=stats, **arrays)


def build_mesh(
    depth: np.ndarray,
    depth_scale: float,
    patch_size: float = 1.0,
    *,
    refine: int = 1,
    max_error: float | None = None,
    cache: Cache | None = None,
) -> DisplacedMesh:
    """The displaced mesh of ``depth`` ((H, W) float in [0, 1], row 0 at v = 0) on the
    patch of its shape, ``patch_size`` the long side (``pom_gl.patch.patch_extent``).

    ``refine`` in (1, 2, 4) sub-divides each texel cell; ``max_error`` (depth units, > 0)
    turns on bounded simplification. With a ``cache`` the mesh is stored under its content
    key and reused; a cached entry that fails :func:`check_mesh` is deleted and rebuilt.
    ``stats["key"]`` is the content key (None without a cache).
    """
    depth = np.ascontiguousarray(depth, dtype=np.float32)
    if depth.ndim != 2 or min(depth.shape) < 1:
        raise MeshError(f"depth must be a 2-D array, got shape {depth.shape}")
    if not np.isfinite(depth).all():
        raise MeshError("depth holds NaN or Inf")
    if refine not in REFINE_CHOICES:
        raise MeshError(f"refine must be one of {REFINE_CHOICES}, got {refine}")
    if not depth_scale > 0 or not patch_size > 0:
        raise MeshError(f"need depth_scale > 0 and patch_size > 0, got {depth_scale}, {patch_size}")
    if max_error is not None and not max_error > 0:
        raise MeshError(f"max_error must be > 0 (depth units), got {max_error}")

    if cache is None:
        mesh = _compute_mesh(depth, depth_scale, patch_size, refine, max_error)
        mesh.stats["key"] = None
        return mesh

    inputs = mesh_inputs(depth, depth_scale, patch_size, refine, max_error)
    key = cache.key("mesh", inputs, MESH_SOURCES)
    found = cache.load_arrays("mesh", key, required=(*_ARRAY_NAMES, "stats_json"))
    if found is not None:
        try:
            stats = json.loads(str(found.pop("stats_json")))
            check_mesh(found, stats)
            cache.hits["mesh"] += 1
            return DisplacedMesh(stats=stats, **{k: found[k] for k in _ARRAY_NAMES})
        except (MeshError, KeyError, ValueError):
            path = cache.path("mesh", key, "npz")
            path.unlink(missing_ok=True)
    cache.misses["mesh"] += 1
    mesh = _compute_mesh(depth, depth_scale, patch_size, refine, max_error)
    mesh.stats["key"] = key
    check_mesh(_arrays_of(mesh), mesh.stats)
    cache.save_arrays(
        "mesh", key, {**_arrays_of(mesh), "stats_json": np.array(json.dumps(mesh.stats))}
    )
    return mesh


def _arrays_of(mesh: DisplacedMesh) -> dict[str, np.ndarray]:
    return {name: getattr(mesh, name) for name in _ARRAY_NAMES}
