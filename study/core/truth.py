"""The ground truth: the displaced mesh ray traced by Mitsuba 3 from a :class:`Camera`.

Buffers (the record of docs/conventions.md, row 0 at the top, uncovered pixels 0):

* ``coverage``, ``uv``, ``t``, ``normal`` from one primary ray per pixel **center**, built
  by hand from :meth:`Camera.primary_rays` (so ``t`` is the distance from the eye; Mitsuba's
  ``sample_ray`` would start on the near plane). A pixel is covered when its first hit is on
  the upper (front) side of the open surface: geometric normal ``si.n`` (counter-clockwise
  from +z, so up) against the ray, ``si.n . d < 0``. A first hit on the underside (a ray
  that entered the volume through a side) is no coverage. ``normal`` is the same geometric
  normal ``si.n``, the one the light-facing test below and the shading use: the mesh is
  given to Mitsuba without vertex normals, so its shading frame is the facet's own (no
  interpolated normal smears a wall's slope onto the flat top beside it). At mesh refine
  >= 2 it lies close to the exact normal of the bilinear surface;
  :func:`study.core.metrics.normal_floor` measures how close.
* **Made exact** (the patch; :func:`_exact_stage`, docs/truth.md): each covered pixel's ray
  is walked exactly on the bilinear surface, and ``uv``, ``t``, ``normal`` (the exact normal)
  and the shadow rays' start come from that point; a hard light's visibility is the exact
  shadow ray's, a soft light's Mitsuba's ``ray_test`` from the exact point. What follows
  is the truth before that step (``exact=False``, and a curved surface's mesh).
* ``visibility``: shadow rays ``si.spawn_ray(l)`` tested with ``scene.ray_test``. A hard
  light (angular radius 0) casts one ray; a light of angular radius ``r`` casts
  ``shadow_rays`` (default 64) rays inside its cone, on a spherical Fibonacci lattice of
  the cap (ray ``i`` lies in the ``i``-th of N rings of equal solid angle, the azimuths
  step by the golden angle; the same deterministic set for every pixel), and visibility is
  the fraction that escape. A direction below the horizon (``l.z <= 0``) or behind the hit
  facet (``si.n . l <= 0``, the surface itself is in the way) counts as blocked.
* ``radiance``: Mitsuba's ``direct`` integrator (emitter sampling only, which is exact for
  a delta light), ``diffuse`` BSDF whose reflectance is the albedo as a ``bitmap``
  (bilinear, clamp, raw: the same lookup as GL's LINEAR / CLAMP_TO_EDGE on texel centers;
  numpy row 0 is v = 0 as in a GL upload), ``directional`` emitter(s) of irradiance E, box
  pixel filter, fixed seed: reruns are bit-identical. So ``L = albedo/pi * E * max(0, n.l)
  * V``, averaged over the pixel's area at ``spp`` samples (a pixel-center-only renderer
  differs at texture and shading edges by that filtering). The light is ``shadow_rays``
  directional emitters of ``E / N`` each: for an angular radius > 0 along the same
  directions as the visibility rays (Mitsuba picks one per sample, so the penumbra carries
  sampling noise that falls as ``1/sqrt(spp)``), for a hard light all along its direction.
  The scene (mesh, BVH, emitters) does not depend on the view or the light: the last one is
  kept in the process and re-aimed (:func:`set_light`), the sensor is given to
  ``mi.render``, so a sweep builds each mesh's BVH once.
* optionally ``radiance_gi``: the ``path`` integrator (global illumination), kept beside
  the buffers, never in them.

The sidecar records the camera, the light, ``depth_scale``, ``patch_size``, the mesh
statistics with the reference floor (:func:`study.core.mesh.measure_floor`), the variant,
versions and content keys. Works in ``llvm_ad_rgb`` (one vectorized wavefront per ray
batch) and in ``scalar_rgb`` (a per-pixel Python loop, slow but the same answer).

``python -m study.core.truth --bench`` times mesh builds and truth buffers (see ``--help``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from study import __version__
from study.core import buffers as buffers_mod
from study.core.cache import CODE_SOURCES, Cache, hash_inputs, write_bytes_atomic
from study.core.camera import Camera
from study.core.mesh import DisplacedMesh, build_mesh, mesh_checksum, mesh_inputs
from study.core.scene import Light
from study.core.variant import active_variant, mitsuba

TRUTH_SOURCES = CODE_SOURCES
DEFAULT_ALBEDO = (0.8, 0.8, 0.8)
GOLDEN_ANGLE = math.pi * (3.0 - math.sqrt(5.0))

Albedo = np.ndarray | tuple[float, float, float]


@dataclass
class Truth:
    """Truth of one view: the ``buffers`` (docs/conventions.md), the sidecar ``meta`` and, when asked
    for, the path-traced ``radiance_gi`` (H, W, 3) float32."""

    buffers: dict[str, np.ndarray]
    meta: dict[str, Any]
    radiance_gi: np.ndarray | None = None


# -- light ---------------------------------------------------------------------------------


def cone_directions(
    direction: np.ndarray, angular_radius_deg: float, count: int = 64
) -> np.ndarray:
    """Shadow-ray directions toward a light, (N, 3) float64 unit vectors.

    Radius 0: the one direction. Otherwise ``count`` directions uniform in solid angle
    inside the cone: ``cos(theta_i) = 1 - (1 - cos r) (i + 1/2) / N`` (one per ring of
    equal solid angle), ``phi_i = i * golden angle``, about ``direction``.
    """
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d)
    if angular_radius_deg <= 0.0:
        return d[None, :]
    if count < 1:
        raise ValueError(f"need at least one shadow ray, got {count}")
    cos_r = math.cos(math.radians(angular_radius_deg))
    i = np.arange(count, dtype=np.float64)
    cos_t = 1.0 - (1.0 - cos_r) * (i + 0.5) / count
    sin_t = np.sqrt(np.maximum(0.0, 1.0 - cos_t * cos_t))
    phi = i * GOLDEN_ANGLE
    helper = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    a = np.cross(d, helper)
    a /= np.linalg.norm(a)
    b = np.cross(d, a)
    out = (
        cos_t[:, None] * d[None, :]
        + (sin_t * np.cos(phi))[:, None] * a[None, :]
        + (sin_t * np.sin(phi))[:, None] * b[None, :]
    )
    return out / np.linalg.norm(out, axis=1, keepdims=True)


# -- Mitsuba scene -------------------------------------------------------------------------


def albedo_texture(mi, albedo: Albedo) -> dict:
    """Mitsuba reflectance for an albedo: (H, W, 3) or (H, W) linear array in [0, 1]
    (row 0 at v = 0) as a bilinear, clamped, raw ``bitmap``; or a constant RGB."""
    if isinstance(albedo, np.ndarray):
        a = np.asarray(albedo, dtype=np.float32)
        if a.ndim == 2:
            a = np.repeat(a[..., None], 3, axis=2)
        if a.ndim != 3 or a.shape[2] != 3:
            raise ValueError(f"albedo array must be (H, W) or (H, W, 3), got {a.shape}")
        return {
            "type": "bitmap",
            "bitmap": mi.Bitmap(np.ascontiguousarray(a)),
            "raw": True,
            "filter_type": "bilinear",
            "wrap_mode": "clamp",
        }
    rgb = [float(c) for c in albedo]
    if len(rgb) != 3:
        raise ValueError(f"albedo must be an RGB triple or an array, got {albedo!r}")
    return {"type": "rgb", "value": rgb}


def mitsuba_mesh(mi, mesh: DisplacedMesh, albedo: Albedo = DEFAULT_ALBEDO):
    """An ``mi.Mesh`` filled from numpy through ``mi.traverse`` (faster than a PLY), with
    positions, faces and UVs set in one ``update``, and a diffuse BSDF with the albedo. No
    vertex normals: shading uses each facet's geometric normal, the normal of the
    light-facing test (``mesh.normals`` are not used here)."""
    props = mi.Properties()
    props["bsdf"] = mi.load_dict({"type": "diffuse", "reflectance": albedo_texture(mi, albedo)})
    m = mi.Mesh(
        "heightfield",
        mesh.vertex_count,
        mesh.face_count,
        props,
        has_vertex_normals=False,
        has_vertex_texcoords=True,
    )
    params = mi.traverse(m)
    float_t = type(params["vertex_positions"])
    uint_t = type(params["faces"])
    params["vertex_positions"] = float_t(np.ascontiguousarray(mesh.vertices, np.float32).ravel())
    params["faces"] = uint_t(np.ascontiguousarray(mesh.faces, np.uint32).ravel())
    params["vertex_texcoords"] = float_t(np.ascontiguousarray(mesh.uv, np.float32).ravel())
    params.update()
    return m


def build_scene(mi, mesh: DisplacedMesh, albedo: Albedo = DEFAULT_ALBEDO, emitters: int = 1):
    """The Mitsuba scene of a mesh: the mesh with its diffuse BSDF, the ``direct``
    integrator and ``emitters`` directional emitters (0 for geometry only), all dark until
    :func:`set_light` aims them. No sensor: it is passed to ``mi.render`` per view, so one
    scene (one BVH) serves every view and light of a mesh."""
    scene: dict[str, Any] = {
        "type": "scene",
        "integrator": {"type": "direct", "emitter_samples": 1, "bsdf_samples": 0},
        "heightfield": mitsuba_mesh(mi, mesh, albedo),
    }
    for i in range(emitters):
        scene[f"light_{i:03d}"] = {
            "type": "directional",
            "direction": [0.0, 0.0, -1.0],
            "irradiance": {"type": "rgb", "value": [0.0, 0.0, 0.0]},
        }
    return mi.load_dict(scene)


def set_light(mi, scene, light: Light, shadow_rays: int) -> np.ndarray:
    """Aim the scene's N directional emitters at ``light``: for an angular radius > 0 one
    per :func:`cone_directions` direction, ``E / N`` each; for a hard light all N along the
    light's direction (``E / N`` each: the same image as one emitter of E). Returns the
    directions (N, 3) toward the light."""
    params = mi.traverse(scene)
    names = sorted(k[: -len(".to_world")] for k in params.keys()
                   if k.startswith("light_") and k.endswith(".to_world"))
    n = len(names)
    if n == 0:
        raise ValueError("the scene has no emitters to aim")
    dirs = cone_directions(light.direction(), light.angular_radius, shadow_rays)
    if len(dirs) == 1:
        dirs = np.repeat(dirs, n, axis=0)
    if len(dirs) != n:
        raise ValueError(f"scene has {n} emitters, light needs {len(dirs)}")
    for name, d in zip(names, dirs, strict=True):
        travel = -d  # Mitsuba's emitter points the way light travels
        helper = np.array([1.0, 0.0, 0.0]) if abs(travel[0]) < 0.9 else np.array([0, 1.0, 0])
        up = np.cross(travel, helper)
        params[f"{name}.to_world"] = mi.Transform4f().look_at(
            origin=[0.0, 0.0, 0.0], target=[float(c) for c in travel],
            up=[float(c) for c in up],
        )
        params[f"{name}.irradiance.value"] = mi.Color3f(float(light.irradiance) / n)
    params.update()
    return dirs


_SCENE_MEMO: dict[tuple, Any] = {}


def scene_for(mi, mesh: DisplacedMesh, albedo: Albedo, emitters: int, reuse: bool = True):
    """:func:`build_scene`, keeping the last scene built in this process for reuse (the BVH
    of a 2M-triangle mesh takes about 1 s); keyed by variant, mesh checksum, albedo and
    emitter count."""
    key = (mi.variant(), mesh_checksum(mesh), hash_inputs(_albedo_key(albedo)), emitters)
    if reuse and key in _SCENE_MEMO:
        return _SCENE_MEMO[key]
    _SCENE_MEMO.clear()  # one at a time: a big scene holds hundreds of MB
    scene = build_scene(mi, mesh, albedo, emitters)
    if reuse:
        _SCENE_MEMO[key] = scene
    return scene


def clear_scene_memo() -> None:
    """Drop the kept Mitsuba scene (frees its memory)."""
    _SCENE_MEMO.clear()


# -- geometry buffers ----------------------------------------------------------------------


def normalized_frame(
    mesh: DisplacedMesh, camera: Camera, scale: float
) -> tuple[DisplacedMesh, Camera]:
    """The mesh and the camera in units of ``scale`` (the patch size; a curved surface's
    depth unit), where Mitsuba traces: its ray offsets (``spawn_ray`` starts a shadow ray
    ``(1 + max|p|) * 8.9e-5`` off the surface, an absolute length) then stand in the same
    ratio to the volume at every world scale. Only ``t`` has a unit; the caller multiplies
    it back by ``scale``. At scale 1 both come back unchanged."""
    if scale == 1.0:
        return mesh, camera
    vertices = (np.asarray(mesh.vertices, np.float64) / scale).astype(np.float32)
    scaled = DisplacedMesh(vertices=vertices, faces=mesh.faces, uv=mesh.uv,
                           normals=mesh.normals, stats=mesh.stats)
    return scaled, camera.scaled(1.0 / scale)



def trace_geometry(
    mi, scene, camera: Camera, light_dirs: np.ndarray | None, start: float = 0.0
) -> dict[str, np.ndarray]:
    """coverage, uv, t, normal (and visibility when ``light_dirs`` (N, 3) is given) from
    hand-built pixel-center rays; arrays (H, W[, C]) row 0 at the top, not yet cleaned.

    ``start``: a distance along every ray that holds no geometry (the near side of the
    mesh's bounding sphere). The rays are traced from there (float32 intersection error
    grows with the origin's distance from the mesh: from 1e3 patch sizes away some rays
    slipped between triangles) and ``t`` is still counted from the eye."""
    origins, dirs = camera.primary_rays()
    origins = origins + dirs * start
    if mi.variant().startswith("scalar"):
        out = _trace_scalar(mi, scene, origins.reshape(-1, 3), dirs.reshape(-1, 3), light_dirs)
    else:
        out = _trace_vectorized(
            mi, scene, origins.reshape(-1, 3), dirs.reshape(-1, 3), light_dirs
        )
    covered = out["coverage"]
    out["t"] = np.where(covered, out["t"].astype(np.float64) + start, 0.0).astype(np.float32)
    h, w = camera.height, camera.width
    return {k: v.reshape((h, w) + v.shape[1:]) for k, v in out.items()}


def _usable(light_dirs: np.ndarray | None) -> tuple[np.ndarray, int]:
    """The light directions above the horizon, and N (all directions, for the fraction)."""
    if light_dirs is None:
        return np.zeros((0, 3)), 0
    light_dirs = np.asarray(light_dirs, dtype=np.float64)
    return light_dirs[light_dirs[:, 2] > 0.0], len(light_dirs)


def _trace_vectorized(mi, scene, o: np.ndarray, d: np.ndarray, light_dirs) -> dict:
    import drjit as dr

    def vec(cls, a):
        a = np.ascontiguousarray(a, dtype=np.float32)
        return cls(mi.Float(a[:, 0]), mi.Float(a[:, 1]), mi.Float(a[:, 2]))

    ray = mi.Ray3f(o=vec(mi.Point3f, o), d=vec(mi.Vector3f, d))
    si = scene.ray_intersect(ray)
    covered = si.is_valid() & (dr.dot(si.n, ray.d) < 0.0)
    dr.eval(si, covered)
    out = {
        "coverage": np.asarray(covered, dtype=bool),
        "uv": np.asarray(si.uv, dtype=np.float32).T,
        "t": np.asarray(si.t, dtype=np.float32),
        "normal": np.asarray(si.n, dtype=np.float32).T,
    }
    usable, total = _usable(light_dirs)
    if light_dirs is not None:
        escaped = dr.zeros(mi.Float, dr.width(covered))
        for ld in usable:
            # opaque: one compiled kernel for every direction, not one per literal
            lv = mi.Vector3f(*(dr.opaque(mi.Float, float(c)) for c in ld))
            facing = covered & (dr.dot(si.n, lv) > 0.0)
            blocked = scene.ray_test(si.spawn_ray(lv), facing)
            escaped += dr.select(facing & ~blocked, 1.0, 0.0)
            dr.eval(escaped)
        out["visibility"] = (np.asarray(escaped, dtype=np.float64) / max(total, 1)).astype(
            np.float32
        )
    return out


def _trace_scalar(mi, scene, o: np.ndarray, d: np.ndarray, light_dirs) -> dict:
    n_px = o.shape[0]
    coverage = np.zeros(n_px, dtype=bool)
    uv = np.zeros((n_px, 2), dtype=np.float32)
    t = np.zeros(n_px, dtype=np.float32)
    normal = np.zeros((n_px, 3), dtype=np.float32)
    vis = np.zeros(n_px, dtype=np.float32)
    usable, total = _usable(light_dirs)
    lvs = [mi.Vector3f(*(float(c) for c in ld)) for ld in usable]
    o32 = o.astype(np.float32).tolist()
    d32 = d.astype(np.float32).tolist()
    for p in range(n_px):
        ray = mi.Ray3f(mi.Point3f(*o32[p]), mi.Vector3f(*d32[p]))
        si = scene.ray_intersect(ray)
        if not si.is_valid():
            continue
        n_geo = si.n
        if n_geo[0] * ray.d[0] + n_geo[1] * ray.d[1] + n_geo[2] * ray.d[2] >= 0.0:
            continue
        coverage[p] = True
        uv[p] = (si.uv[0], si.uv[1])
        t[p] = si.t
        normal[p] = (n_geo[0], n_geo[1], n_geo[2])
        escaped = 0
        for lv in lvs:
            if n_geo[0] * lv[0] + n_geo[1] * lv[1] + n_geo[2] * lv[2] <= 0.0:
                continue
            if not scene.ray_test(si.spawn_ray(lv)):
                escaped += 1
        vis[p] = escaped / max(total, 1)
    out = {"coverage": coverage, "uv": uv, "t": t, "normal": normal}
    if light_dirs is not None:
        out["visibility"] = vis
    return out


# -- the visible point made exact on the heightfield ---------------------------------------

LIFT = 1e-4  # volume depths: a Mitsuba shadow ray starts this far above the mesh


@dataclass(frozen=True)
class Surface:
    """The heightfield the truth is of: ``depth`` (H, W) float32, ``depth_scale`` and the
    patch's ``extent`` (Sx, Sy) in the units Mitsuba traces in (the long side is 1)."""

    depth: np.ndarray
    depth_scale: float
    extent: tuple[float, float] = (1.0, 1.0)


def exact_points(raw: dict[str, np.ndarray], camera: Camera,
                 surface: Surface) -> dict[str, Any]:
    """Make Mitsuba's visible points exact on the bilinear surface, in place on ``raw``
    (:func:`trace_geometry`'s buffers, the camera's units): each pixel Mitsuba covers has
    its ray walked exactly from the eye (:func:`pom_gl.reference.surface_hit`: the first
    root, cell by cell). A polish of Mitsuba's hit in its cell and the 8 around it was
    measured first and dropped: on bricks at 512 texels, a 160 px view at 45 degrees, a
    ray that grazes a brick's edge before Mitsuba's hit came out 15 texels off. ``uv``,
    ``t`` and ``normal`` (the exact normal, :func:`study.core.metrics.surface_normal`) come
    from the exact point; a pixel the mesh covers and the exact surface does not keeps the
    mesh's (counted: ``mesh_only_px``). Returns the points for :func:`exact_visibility` and
    the counts for the sidecar."""
    from pom_gl import reference
    from study.core.metrics import surface_normal

    cov = raw["coverage"]
    o, d = camera.primary_rays()
    o, d = o[cov], d[cov]
    hit = reference.surface_hit(surface.depth, o, d, surface.depth_scale, surface.extent)
    ok = hit["covered"]
    uv = np.where(ok[:, None], hit["uv"], raw["uv"][cov])
    t = np.where(ok, hit["t"], raw["t"][cov])
    normal = np.where(ok[:, None], surface_normal(surface.depth, uv, surface.depth_scale),
                      raw["normal"][cov])
    raw["uv"][cov], raw["t"][cov], raw["normal"][cov] = uv, t, normal
    counts = {"covered_px": int(cov.sum()), "mesh_only_px": int((~ok).sum()),
              "ill_px": int(hit["ill"].sum())}
    return {"point": o + d * t[:, None], "uv": uv, "normal": normal,
            "depth": np.where(ok, hit["depth"], 0.0), "exact": ok, "counts": counts}


def exact_visibility(mi, scene, points: dict[str, Any], surface: Surface,
                     light_dirs: np.ndarray, hard: bool
                     ) -> tuple[np.ndarray, np.ndarray, dict]:
    """Visibility (P,) of :func:`exact_points`' points, their lit cosine (P,): the mean
    over the light's N directions of ``max(0, n . l) * lit``, what the Lambertian shading
    multiplies (:func:`exact_radiance`), and the cross-check counts. Facing
    uses the exact normal. Each shadow ray starts at the exact point's (x, y), on or above
    the mesh there (``LIFT`` volume depths over the higher of the two), and Mitsuba's
    ``ray_test`` on the mesh answers it; for a hard light the exact shadow ray on the
    bilinear surface (:func:`pom_gl.reference.exact_shadow`) decides, and where Mitsuba's
    answer differs is counted (``mesh_shadow_disagree_px``)."""
    from pom_gl import patch, reference

    usable, total = _usable(light_dirs)
    p = points["point"]
    origin = p.copy()
    k = surface.depth_scale * max(surface.extent)
    origin[:, 2] = np.maximum(p[:, 2], _mesh_height(mi, scene, p[:, :2])) + LIFT * k
    escaped = np.zeros(len(p))
    shade = np.zeros(len(p))
    mesh_lit = np.zeros(len(p), bool)
    for ld in usable:
        cosine = points["normal"] @ ld
        facing = cosine > 0.0
        lit = facing & ~_ray_test(mi, scene, origin, ld, facing)
        escaped += lit
        shade += np.where(lit, cosine, 0.0)
        mesh_lit = lit
    counts: dict[str, Any] = {}
    if hard and len(usable):
        ld = usable[0]
        facing = points["normal"] @ ld > 0.0
        ld_ts = patch.to_method(ld, surface.depth.shape)  # the method's (UV) tangent space
        exact = facing & ~reference.exact_shadow(surface.depth, points["uv"], ld_ts,
                                                 surface.depth_scale, points["depth"])
        exact = np.where(points["exact"], exact, mesh_lit)
        counts["mesh_shadow_disagree_px"] = int((exact != mesh_lit).sum())
        escaped = np.where(exact, float(total), 0.0)
        shade = np.where(exact, (points["normal"] @ ld) * total, 0.0)
    return escaped / max(total, 1), shade / max(total, 1), counts


def _exact_stage(mi, scene, raw: dict[str, np.ndarray], camera: Camera, surface: Surface,
                 light: Light | None, light_dirs: np.ndarray | None) -> dict[str, Any]:
    """:func:`exact_points` then, with a light, :func:`exact_visibility`, on ``raw`` in
    place (the camera's units); returns their counts (the sidecar's ``exact``)."""
    hw = raw["coverage"].shape
    if light is not None:
        raw["visibility"] = np.zeros(hw, np.float32)
    if not raw["coverage"].any():  # nothing to make exact (and no empty Mitsuba batch)
        raw["lit_cosine"] = np.zeros(hw, np.float32)
        return {"covered_px": 0, "mesh_only_px": 0, "ill_px": 0}
    points = exact_points(raw, camera, surface)
    counts = points["counts"]
    raw["lit_cosine"] = np.zeros(hw, np.float32)
    if light is not None and light_dirs is not None:
        vis, shade, more = exact_visibility(mi, scene, points, surface, light_dirs,
                                            light.angular_radius <= 0)
        raw["visibility"][raw["coverage"]] = vis
        raw["lit_cosine"][raw["coverage"]] = shade
        counts.update(more)
    return counts


def exact_radiance(raw: dict[str, np.ndarray], albedo: Albedo, light: Light | None
                   ) -> np.ndarray:
    """(H, W, 3) float32: the Lambertian shading of the exact visible points,
    ``albedo(uv) / pi * E * lit_cosine`` (``lit_cosine``: :func:`exact_visibility`'s mean
    of ``max(0, n . l) * lit`` over the light's directions), the albedo sampled as the GL
    frame samples its texture (bilinear on texel centers, clamp to edge), at each pixel's
    center as the frame shades it; 0 where nothing is covered or no light is given. The
    exact truth's image: noise-free, where Mitsuba's ``direct`` render of the mesh sampled
    one of the N emitters per sample at its own (faceted) hit."""
    from pom_gl import reference

    cov = raw["coverage"].astype(bool)
    out = np.zeros(cov.shape + (3,), np.float32)
    if light is None or not cov.any():
        return out
    uv = raw["uv"][cov].astype(np.float64)
    if isinstance(albedo, np.ndarray):
        a = np.asarray(albedo, np.float64)
        a = np.repeat(a[..., None], 3, axis=2) if a.ndim == 2 else a
        rgb = np.stack([reference.sample_depth(a[..., c], uv, np.float64) for c in range(3)],
                       axis=-1)
    else:
        rgb = np.broadcast_to(np.asarray(albedo, np.float64), (len(uv), 3))
    shade = raw["lit_cosine"][cov].astype(np.float64) * float(light.irradiance) / math.pi
    out[cov] = (rgb * shade[:, None]).astype(np.float32)
    return out


def _mesh_height(mi, scene, xy: np.ndarray) -> np.ndarray:
    """The mesh's z under each (x, y) (P, 2) (a ray straight down from above the volume;
    -inf where there is no mesh)."""
    top = 1.0
    o = np.concatenate([xy, np.full((len(xy), 1), top)], axis=1)
    t, valid = _intersect_t(mi, scene, o, np.array([0.0, 0.0, -1.0]))
    return np.where(valid, top - t, -np.inf)


def _intersect_t(mi, scene, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(t, valid) of Mitsuba's first intersection of rays from ``o`` (P, 3) along one ``d``."""
    if mi.variant().startswith("scalar"):
        out = [scene.ray_intersect(mi.Ray3f(mi.Point3f(*map(float, q)),
                                            mi.Vector3f(*map(float, d)))) for q in o]
        return (np.array([float(si.t) if si.is_valid() else 0.0 for si in out]),
                np.array([bool(si.is_valid()) for si in out], bool))
    import drjit as dr

    ray = mi.Ray3f(o=_points(mi, o), d=mi.Vector3f(*(float(c) for c in d)))
    si = scene.ray_intersect(ray)
    dr.eval(si)
    return np.asarray(si.t, np.float64), np.asarray(si.is_valid(), bool)


def _ray_test(mi, scene, o: np.ndarray, d: np.ndarray, active: np.ndarray) -> np.ndarray:
    """Mitsuba's ``ray_test`` of rays from ``o`` (P, 3) along one unit ``d``, where
    ``active``; blocked (P,) bool."""
    if mi.variant().startswith("scalar"):
        lv = mi.Vector3f(*(float(c) for c in d))
        return np.array([bool(a) and bool(scene.ray_test(mi.Ray3f(mi.Point3f(*map(float, q)),
                                                                  lv)))
                         for q, a in zip(o, active, strict=True)], bool)
    import drjit as dr

    lv = mi.Vector3f(*(dr.opaque(mi.Float, float(c)) for c in d))
    blocked = scene.ray_test(mi.Ray3f(o=_points(mi, o), d=lv), mi.Bool(active))
    dr.eval(blocked)
    return np.asarray(blocked, bool)


def _points(mi, a: np.ndarray):
    a = np.ascontiguousarray(a, dtype=np.float32)
    return mi.Point3f(mi.Float(a[:, 0]), mi.Float(a[:, 1]), mi.Float(a[:, 2]))


# -- the truth of a view -------------------------------------------------------------------


def _versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {"pom-study": __version__}
    for dist in ("mitsuba", "drjit", "pymeshlab", "numpy", "OpenEXR"):
        try:
            out[dist] = version(dist)
        except PackageNotFoundError:
            out[dist] = "missing"
    return out


def _albedo_key(albedo: Albedo) -> Any:
    if isinstance(albedo, np.ndarray):
        return np.ascontiguousarray(albedo, dtype=np.float32)
    return [float(c) for c in albedo]


@dataclass(frozen=True, eq=False)
class TruthOptions:
    """What one truth is made of besides the map, the camera and the light (the one typed
    request :func:`render_truth` takes; :func:`study.core.drive.truth_of` builds the
    sweep's).

    ``depth_scale`` in UV units of the long side; ``albedo`` an RGB triple or an (H', W'[,
    3]) linear array; the patch's mesh built at ``patch_size`` with ``refine`` /
    ``max_error`` (:func:`study.core.mesh.build_mesh`) unless ``mesh`` (a displaced mesh,
    a curved surface's) is given; ``shadow_rays`` per pixel (a light of angular radius >
    0); the ``direct`` image (``radiance``) and the path-traced one (``gi``,
    ``gi_max_depth`` bounces) at ``spp`` with ``seed``, both only with a light; ``exact``
    (the patch only: ignored for a curved surface's mesh, whose stats name its
    ``surface``): Mitsuba's visible points made exact on the bilinear surface
    (:func:`_exact_stage`), False keeps the mesh's (the truth before that, for measuring
    it); ``reuse_scene`` keeps the Mitsuba scene of the last mesh for the next view or
    light (same result, bit for bit; :func:`scene_for`); ``scene_hash`` the scene's
    content key, recorded in the sidecar. ValueError on ``shadow_rays`` or ``spp`` < 1.
    """

    depth_scale: float
    albedo: Albedo = DEFAULT_ALBEDO
    patch_size: float = 1.0
    refine: int = 1
    max_error: float | None = None
    mesh: DisplacedMesh | None = None
    shadow_rays: int = 64
    spp: int = 64
    seed: int = 0
    radiance: bool = True
    gi: bool = False
    gi_max_depth: int = 8
    exact: bool = True
    reuse_scene: bool = True
    scene_hash: str | None = None

    def __post_init__(self) -> None:
        if self.shadow_rays < 1 or self.spp < 1:
            raise ValueError(f"need shadow_rays >= 1 and spp >= 1, got {self.shadow_rays}, "
                             f"{self.spp}")

    @property
    def images(self) -> bool:
        return self.radiance or self.gi

    @property
    def sampled_images(self) -> bool:
        """Whether Mitsuba renders an image at ``spp`` (the direct image of a mesh truth, or
        the path-traced one): the exact truth shades its exact points, with no samples."""
        return (self.radiance and not self.exact) or self.gi

    def applied(self, light: Light | None) -> TruthOptions:
        """These options as they apply with ``light``: no images without one, no exact stage
        on a curved surface's mesh."""
        return dataclasses.replace(
            self, shadow_rays=int(self.shadow_rays), spp=int(self.spp), seed=int(self.seed),
            radiance=self.radiance and light is not None, gi=self.gi and light is not None,
            gi_max_depth=int(self.gi_max_depth),
            exact=bool(self.exact and (self.mesh is None or "surface" not in self.mesh.stats)))

    def key_inputs(self, depth: np.ndarray, lit: bool) -> dict[str, Any]:
        """The options' part of the truth's content key (what does not apply is None): the
        mesh's inputs and what is computed on it."""
        mesh = (mesh_inputs(depth, self.depth_scale, self.patch_size, self.refine,
                            self.max_error) if self.mesh is None
                else {"checksum": mesh_checksum(self.mesh), "depth": depth,
                      "depth_scale": float(self.depth_scale),
                      "patch_size": float(self.patch_size)})
        return {
            "mesh": mesh,
            "albedo": _albedo_key(self.albedo) if self.images else None,
            "shadow_rays": self.shadow_rays if lit else None,
            "spp": self.spp if self.sampled_images else None,
            "seed": self.seed,
            "radiance": self.radiance,
            "gi": self.gi,
            "gi_max_depth": self.gi_max_depth if self.gi else None,
            "exact": self.exact,
        }


def render_truth(depth: np.ndarray, camera: Camera, light: Light | None,
                 options: TruthOptions, cache: Cache | None = None) -> Truth:
    """The truth buffers of one view (module docstring): ``depth`` (H, W) float in [0, 1]
    (row 0 at v = 0), ``camera`` the view, ``light`` None for geometry only (no visibility,
    no images), ``options`` what else it is made of (:class:`TruthOptions`). With a
    ``cache``, the mesh and the truth are stored by content key."""
    opts = options.applied(light)
    depth = np.ascontiguousarray(depth, dtype=np.float32)
    choice = active_variant()
    inputs = opts.key_inputs(depth, light is not None)
    inputs = {"mesh": inputs.pop("mesh"), "camera": camera.to_json(),
              "light": None if light is None else light.to_json(), **inputs,
              "variant": choice.name}
    key = None
    if cache is not None:
        key = cache.key("truth", inputs, TRUTH_SOURCES)
        found = _cached_truth(cache, key)
        if found is not None:
            return found

    timing: dict[str, float] = {}
    t0 = time.perf_counter()
    mesh = opts.mesh if opts.mesh is not None else build_mesh(
        depth, opts.depth_scale, opts.patch_size, refine=opts.refine,
        max_error=opts.max_error, cache=cache)
    timing["mesh"] = time.perf_counter() - t0
    counts: dict[str, Any] = {}
    from pom_gl import patch

    surface = (Surface(depth, float(opts.depth_scale), patch.patch_extent(1.0, depth.shape))
               if opts.exact else None)
    raw, gi_img = _trace(mesh, camera, light, opts, timing, surface, counts)
    bufs = buffers_mod.clean(raw)
    norm = np.linalg.norm(bufs["normal"], axis=-1, keepdims=True)
    bufs["normal"] = np.where(norm > 0, bufs["normal"] / np.maximum(norm, 1e-30), 0.0).astype(
        np.float32
    )
    buffers_mod.validate(bufs, "truth")
    timing["total"] = time.perf_counter() - t0

    meta = _truth_meta(depth, camera, light, opts, dict(mesh.stats), choice,
                       {"scene": opts.scene_hash, "depth_sha256": hash_inputs(depth),
                        "mesh": mesh.stats.get("key"), "truth": key}, timing)
    meta["exact"] = counts if opts.exact else None
    truth = Truth(bufs, meta, gi_img)
    if cache is not None and key is not None:
        arrays = buffers_mod.to_arrays(bufs)
        arrays["meta_json"] = np.array(json.dumps(meta))
        if gi_img is not None:
            arrays["radiance_gi"] = gi_img
        cache.save_arrays("truth", key, arrays)
    return truth


def _cached_truth(cache: Cache, key: str) -> Truth | None:
    """The cached truth under ``key`` (a hit), or None (a miss; a bad entry is deleted)."""
    found = cache.load_arrays("truth", key, required=("meta_json", "coverage"))
    if found is not None:
        try:
            meta = json.loads(str(found.pop("meta_json")))
            gi_img = found.pop("radiance_gi", None)
            bufs = buffers_mod.from_arrays(found)
            buffers_mod.validate(bufs, "cached truth")
            cache.hits["truth"] += 1
            return Truth(bufs, meta, gi_img)
        except (KeyError, ValueError):
            cache.path("truth", key, "npz").unlink(missing_ok=True)
    cache.misses["truth"] += 1
    return None


def _trace(mesh: DisplacedMesh, camera: Camera, light: Light | None, opts: TruthOptions,
           timing: dict[str, float], surface: Surface | None = None,
           counts: dict[str, Any] | None = None
           ) -> tuple[dict[str, np.ndarray], np.ndarray | None]:
    """Ray trace one view in the patch's own units (:func:`normalized_frame`): the raw
    geometry buffers (``t`` back in world units), the ``direct`` image and the path-traced
    one where asked. With a ``surface`` the visible points are made exact on it
    (:func:`_exact_stage`, its counts into ``counts``). Adds each stage's seconds to
    ``timing``."""
    mi = mitsuba()
    t1 = time.perf_counter()
    patch_size, albedo = float(opts.patch_size), opts.albedo
    mesh, camera_n = normalized_frame(mesh, camera, patch_size)
    emitters = opts.shadow_rays if light is not None else 0
    scene = scene_for(mi, mesh, albedo, emitters, reuse=opts.reuse_scene)
    light_dirs = None
    if light is not None:
        set_light(mi, scene, light, opts.shadow_rays)
        light_dirs = cone_directions(light.direction(), light.angular_radius, opts.shadow_rays)
    timing["scene"] = time.perf_counter() - t1

    t1 = time.perf_counter()
    lo, hi = (np.asarray(f(mesh.vertices, axis=0), np.float64) for f in (np.min, np.max))
    center, radius = 0.5 * (lo + hi), 0.5 * float(np.linalg.norm(hi - lo))
    start = max(0.0, float(np.linalg.norm(center - camera_n.eye)) - 1.05 * radius)
    raw = trace_geometry(mi, scene, camera_n, None if surface else light_dirs, start)
    timing["geometry"] = time.perf_counter() - t1
    if surface is not None:
        t1 = time.perf_counter()
        found = _exact_stage(mi, scene, raw, camera_n, surface, light, light_dirs)
        if counts is not None:
            counts.update(found)
        timing["exact"] = time.perf_counter() - t1
    raw["t"] = (raw["t"].astype(np.float64) * patch_size).astype(np.float32)  # world

    gi_img = None
    if opts.images:
        clip = camera_n.near_far(center, radius, (tuple(lo), tuple(hi)))
        sensor = mi.load_dict(camera_n.mitsuba_sensor(mi, spp=opts.spp, seed=opts.seed,
                                                      clip=clip))
    if opts.radiance:
        t1 = time.perf_counter()
        if surface is not None:  # the exact points, shaded as the frame shades
            raw["radiance"] = exact_radiance(raw, albedo, light)
        else:
            img = mi.render(scene, sensor=sensor, spp=opts.spp, seed=opts.seed)
            raw["radiance"] = np.asarray(img, dtype=np.float32)[..., :3]
        timing["radiance"] = time.perf_counter() - t1
    raw.pop("lit_cosine", None)
    if opts.gi:
        t1 = time.perf_counter()
        path = mi.load_dict({"type": "path", "max_depth": opts.gi_max_depth})
        img = mi.render(scene, sensor=sensor, integrator=path, spp=opts.spp, seed=opts.seed)
        cov = raw["coverage"][..., None]
        gi_img = np.where(cov, np.asarray(img, dtype=np.float32)[..., :3], 0.0)
        gi_img = np.nan_to_num(gi_img).astype(np.float32)
        timing["gi"] = time.perf_counter() - t1
    return raw, gi_img


def _truth_meta(depth: np.ndarray, camera: Camera, light: Light | None, opts: TruthOptions,
                mesh_stats: dict[str, Any], choice, keys: dict[str, Any],
                timing: dict[str, float]) -> dict[str, Any]:
    """The truth's sidecar (docs/truth.md): camera, light, patch, mesh and its floor,
    variant, versions, content keys, timing."""
    return {
        "renderer": "truth",
        "integrator": (None if not opts.radiance else
                       "exact points shaded (Lambert)" if opts.exact else "direct"),
        "gi_integrator": {"type": "path", "max_depth": opts.gi_max_depth} if opts.gi else None,
        "camera": camera.to_json(),
        "light": None if light is None else light.to_json(),
        "depth_scale": float(opts.depth_scale),
        "patch_size": float(opts.patch_size),
        "map_shape": list(depth.shape),
        "shadow_rays": opts.shadow_rays if light is not None else None,
        "shadow_rays_cast": (None if light is None else
                             1 if light.angular_radius <= 0 else opts.shadow_rays),
        "spp": opts.spp if opts.sampled_images else None,
        "seed": opts.seed,
        "albedo": ("bitmap" if isinstance(opts.albedo, np.ndarray)
                   else [float(c) for c in opts.albedo]),
        "mesh": mesh_stats,
        "floor": {"max": mesh_stats.get("floor_max"), "mean": mesh_stats.get("floor_mean"),
                  "units": "depth (fraction of depth_scale * patch_size)"},
        "mitsuba_variant": choice.name,
        "libllvm": choice.llvm_path,
        "versions": _versions(),
        "keys": keys,
        "timing_s": timing,
    }


# -- files ---------------------------------------------------------------------------------


def _srgb8(linear: np.ndarray) -> np.ndarray:
    x = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    s = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)
    return np.round(s * 255.0).astype(np.uint8)


def preview_image(bufs: dict[str, np.ndarray]) -> np.ndarray:
    """A side-by-side (H, k*W, 3) uint8 preview: radiance (sRGB), uv, normal, visibility."""
    cov = bufs["coverage"][..., None]
    panels = []
    if "radiance" in bufs:
        panels.append(_srgb8(bufs["radiance"]))
    uv = bufs["uv"]
    panels.append(
        np.where(cov, np.round(np.concatenate(
            [np.clip(uv, 0, 1), np.zeros(uv.shape[:2] + (1,))], axis=-1) * 255), 0
        ).astype(np.uint8)
    )
    panels.append(np.where(cov, np.round((bufs["normal"] + 1.0) * 127.5), 0).astype(np.uint8))
    if "visibility" in bufs:
        vis = np.round(np.clip(bufs["visibility"], 0, 1) * 255).astype(np.uint8)
        panels.append(np.where(cov, np.repeat(vis[..., None], 3, axis=2), 40).astype(np.uint8))
    return np.concatenate(panels, axis=1)


def write_png(path: Path, image: np.ndarray) -> None:
    """Write an (H, W, 3) uint8 image (row 0 at the top) atomically."""
    import io

    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(image), "RGB").save(buf, format="PNG")
    write_bytes_atomic(Path(path), buf.getvalue())


def write_truth(out_dir: str | Path, depth: np.ndarray, camera: Camera, light: Light | None,
                options: TruthOptions, cache: Cache | None = None, name: str = "truth"
                ) -> dict[str, Path]:
    """Render (or load from the ``cache``) the truth (:func:`render_truth`) and write its
    files in ``out_dir`` (:func:`save_truth`): ``<name>.exr`` + ``<name>.json`` (buffers +
    sidecar), ``depth.npy`` (the exact float32 depth array sampled), ``<name>.png``
    (preview) and, with ``options.gi``, ``<name>_gi.exr`` + ``.json``. Returns the paths
    written."""
    depth = np.ascontiguousarray(depth, dtype=np.float32)
    return save_truth(out_dir, render_truth(depth, camera, light, options, cache), depth, name)


def save_truth(out_dir: str | Path, truth: Truth, depth: np.ndarray, name: str = "truth"
               ) -> dict[str, Path]:
    """Write a truth's files in ``out_dir`` (what :func:`write_truth` lists): the buffers
    and sidecar, ``depth.npy``, the preview and, where traced, the GI image."""
    out = Path(out_dir)  # made by the first write, so a failed render leaves no folder
    paths: dict[str, Path] = {}
    paths["buffers"] = buffers_mod.save(out / f"{name}.exr", truth.buffers, truth.meta)
    paths["sidecar"] = paths["buffers"].with_suffix(".json")
    paths["depth"] = buffers_mod.save_depth(out, depth)
    write_png(out / f"{name}.png", preview_image(truth.buffers))
    paths["preview"] = out / f"{name}.png"
    if truth.radiance_gi is not None:
        gi_meta = dict(truth.meta, integrator=None, radiance="path-traced global illumination")
        paths["gi"] = buffers_mod.save(
            out / f"{name}_gi.exr",
            {"coverage": truth.buffers["coverage"], "radiance": truth.radiance_gi},
            gi_meta,
        )
    return paths


# -- benchmark -----------------------------------------------------------------------------


def bench_depth(size: int, seed: int = 0) -> np.ndarray:
    """A smooth deterministic (size, size) float32 depth map in [0, 1] for benchmarks."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:size, 0:size] / size
    d = np.zeros((size, size))
    for _ in range(12):
        fx, fy = rng.uniform(1, 12, 2)
        ph = rng.uniform(0, 2 * np.pi, 2)
        d += rng.uniform(0.2, 1.0) * np.sin(2 * np.pi * fx * x + ph[0]) * np.sin(
            2 * np.pi * fy * y + ph[1]
        )
    d = (d - d.min()) / (d.max() - d.min())
    return d.astype(np.float32)


def _bench_mesh_builds(map_sizes, cache: Cache) -> dict[int, float]:
    """Seconds of a cold mesh build of each ``map_sizes`` map into ``cache``, by size; one
    line printed per map (vertices, faces, where the time went, the mesh's floor)."""
    out: dict[int, float] = {}
    for size in map_sizes:
        depth = bench_depth(size)
        t0 = time.perf_counter()
        m = build_mesh(depth, 0.08, cache=cache)
        dt = time.perf_counter() - t0
        out[size] = dt
        b = m.stats["build_s"]
        print(
            f"mesh build {size}^2 map: {dt:.2f} s ({m.vertex_count} vertices, "
            f"{m.face_count} faces; grid+pymeshlab {b['mesh']:.2f} s, floor "
            f"{b['total'] - b['mesh']:.2f} s, cache write {dt - b['total']:.2f} s); "
            f"floor max {m.stats['floor_max']:.4g} mean {m.stats['floor_mean']:.3g}"
        )
    return out


def bench(map_sizes=(512, 1024), image: int = 512, spp: int = 16, soft: bool = True) -> dict:
    """Time mesh builds (cold) and the truth of an ``image``^2 view once the mesh is cached
    (mesh load + scene + buffers), on the largest map. Prints one line per measurement."""
    import tempfile

    from study.core.scene import View

    choice = active_variant()
    print(choice.line())
    print(f"versions: {_versions()}")
    results: dict[str, Any] = {"variant": choice.name, "mesh_build_s": {}, "truth_s": {}}
    camera = View("bench", elevation=45.0, azimuth=30.0, distance=1.8, fov=40.0,
                  width=image, height=image).camera(1.0)
    hard = Light("hard", elevation=35.0, azimuth=200.0, irradiance=3.0)
    soft_light = Light("soft", elevation=35.0, azimuth=200.0, irradiance=3.0,
                       angular_radius=2.0)
    with tempfile.TemporaryDirectory(prefix="pom-bench-") as tmp:
        cache = Cache(tmp)
        results["mesh_build_s"] = _bench_mesh_builds(map_sizes, cache)
        depth = bench_depth(map_sizes[-1])
        other = View("bench2", elevation=60.0, azimuth=120.0, distance=1.8, fov=40.0,
                     width=image, height=image).camera(1.0)
        # (label, camera, light, radiance, reuse the kept scene, exact)
        cases = [
            ("buffers, hard shadow, first call", camera, hard, False, False, True),
            ("buffers, hard shadow", camera, hard, False, False, True),
            ("buffers, hard shadow, mesh hits (not made exact)", camera, hard, False, False,
             False),
            ("buffers + the exact points shaded", camera, hard, True, False, True),
            (f"buffers + direct {spp} spp, mesh hits (not made exact)", camera, hard, True,
             False, False),
            ("buffers, hard shadow, scene kept for the next call", other, hard, False, True,
             True),
            ("buffers + the exact points shaded, next view on the kept scene", camera, hard, True,
             True, True),
        ]
        if soft:
            cases.append(("buffers, soft shadow 64 rays", camera, soft_light, False, False,
                          True))
        clear_scene_memo()
        for label, cam, light, rad, reuse, exact in cases:
            t0 = time.perf_counter()
            m = build_mesh(depth, 0.08, cache=cache)  # a cache hit
            t_load = time.perf_counter() - t0
            tr = render_truth(depth, cam, light, TruthOptions(
                0.08, mesh=m, spp=spp, radiance=rad, reuse_scene=reuse, exact=exact))
            dt = time.perf_counter() - t0
            tm = tr.meta["timing_s"]
            results["truth_s"][label] = dt
            parts = ", ".join(f"{k} {v:.3f}" for k, v in tm.items() if k not in ("mesh",))
            print(
                f"truth {image}^2 of the {map_sizes[-1]}^2 map ({m.vertex_count} vertices), "
                f"{label}: {dt:.3f} s (mesh load {t_load:.3f}; {parts})"
            )
    return results


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m study.core.truth",
        description="Ground-truth tools. --bench times mesh builds and truth buffers.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        epilog="Examples:\n  python -m study.core.truth --bench\n"
        "  python -m study.core.truth --bench --maps 256 512 --image 256",
    )
    parser.add_argument("--bench", action="store_true", help="run the benchmark")
    parser.add_argument("--maps", type=int, nargs="+", default=[512, 1024],
                        help="map sizes whose mesh build is timed; the last one is rendered")
    parser.add_argument("--image", type=int, default=512, help="square image size in pixels")
    parser.add_argument("--spp", type=int, default=16, help="samples per pixel of radiance")
    parser.add_argument("--no-soft", action="store_true", help="skip the soft-shadow case")
    parser.add_argument("--json", type=Path, default=None, help="also write results here")
    args = parser.parse_args(argv)
    if not args.bench:
        parser.print_help()
        return 0
    res = bench(tuple(args.maps), args.image, args.spp, soft=not args.no_soft)
    if args.json:
        args.json.write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
