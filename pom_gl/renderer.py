"""The renderer: heightfield textures, program cache, the patch pass and the mesh pass.

Both passes draw into the same four float32 render targets and read them back flipped
once (GL row 0 is the bottom; every returned array has row 0 at the **top**):

====  =============================  ===========================================
RT    channels                       buffers
====  =============================  ===========================================
0     u, v, t, coverage              ``uv``, ``t`` (patch pass: t / S), ``coverage``
1     nx, ny, nz, visibility         ``normal``, ``visibility``
2     R, G, B, loop budget flag      ``radiance`` (flag -> stats)
3     fetches_view, fetches_light,   ``fetches_view``, ``fetches_light``
      ray depth, 1                   (ray depth -> stats)
====  =============================  ===========================================

Targets are cleared to 0, so uncovered pixels hold 0 in every buffer.
"""

from __future__ import annotations

import hashlib
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import moderngl
import numpy as np

from pom_gl import accel
from pom_gl.compile_guard import check_in_child
from pom_gl.context import get_context, gl_renderer, timer_queries_meaningful
from pom_gl.glsl import (
    Composed,
    ShaderCompileError,
    compose,
    load_builtin,
    map_log,
)
from pom_gl.methods import (
    is_method_path,
    load_method,
    method_info,
    method_snapshot,
    method_version,
    resolve_params,
)
from pom_gl.patch import patch_extent, patch_scale

SHADOW_MODES = {None: 0, "none": 0, "hard": 1, "soft": 2}
PRECISIONS = {"f32": "f4", "f16": "f2"}


@dataclass
class Heightfield:
    """A depth map and its albedo uploaded to GL; made by :meth:`Renderer.heightfield`.

    ``depth``: (H, W) float32 in [0, 1], row 0 at v = 0; ``albedo``: (Ha, Wa, 3) float32.
    Textures are created once: the f32 (and, on first use, f16) height texture, the
    albedo, and one baked normal map per depth_scale used. ``aux``: the auxiliary maps of
    the accelerated methods (:mod:`pom_gl.accel`) by kind, built on first use or given by
    :meth:`Renderer.set_aux`.
    """

    key: str
    depth: np.ndarray
    albedo: np.ndarray
    textures: dict[str, moderngl.Texture] = field(default_factory=dict)
    aux: dict[str, Any] = field(default_factory=dict)

    @property
    def shape(self) -> tuple[int, int]:
        return self.depth.shape  # type: ignore[return-value]


@dataclass
class _Mesh:
    key: str
    vao: moderngl.VertexArray
    buffers: list[moderngl.Buffer]
    faces: int


@dataclass
class _SurfaceMesh:
    """A curved base mesh resident on the GPU (:meth:`Renderer.render_surface`): vertex
    buffers, index buffer, one VAO per method program, and its frame constants."""

    key: str
    buffers: list[tuple[moderngl.Buffer, str, str]]
    ibo: moderngl.Buffer
    faces: int
    depth_unit: float
    uv_max: tuple[float, float]
    vaos: dict[int, moderngl.VertexArray] = field(default_factory=dict)

    def release(self) -> None:
        for vao in self.vaos.values():
            vao.release()
        for buf, _, _ in self.buffers:
            buf.release()
        self.ibo.release()


def _hash_arrays(*arrays: np.ndarray) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str(a.dtype).encode() + str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _check_matrix(m: np.ndarray, name: str) -> np.ndarray:
    m = np.asarray(m, dtype=np.float64)
    if m.shape != (4, 4) or not np.isfinite(m).all():
        raise ValueError(f"{name} must be a finite (4, 4) matrix, got shape {m.shape}")
    return m


def _gl_mat(m: np.ndarray) -> bytes:
    """A column-vector numpy matrix as the column-major float32 bytes GL expects."""
    return np.ascontiguousarray(m.T, dtype=np.float32).tobytes()


# Where a corner of the patch quad projects beyond this many viewport half-widths (a narrow
# field of view, or an eye very close to the patch), the quad is clipped on the CPU to the
# frustum enlarged by QUAD_GUARD before it is drawn. Measured on llvmpipe: with corners near
# 1e7 half-widths off screen one of the quad's two triangles was lost (fov 1e-6 deg at
# distance 2; an eye 1e-5 patch sizes above the patch), and the varyings interpolated across
# such a triangle lose float32 precision long before that. Ordinary views never reach it.
QUAD_CLIP_LIMIT = 1e3
QUAD_GUARD = 2.0


def patch_polygon(view_proj: np.ndarray, extent: tuple[float, float]) -> np.ndarray | None:
    """The part of the patch quad near the view, as a convex polygon (K, 2) float32 of
    ``in_corner`` coordinates (world xy / (Sx/2, Sy/2); ``extent`` is (Sx, Sy),
    :func:`pom_gl.patch.patch_extent`), or None where the whole quad projects
    within :data:`QUAD_CLIP_LIMIT` half-widths (drawn as is). Clipped in float64 clip space
    (Sutherland-Hodgman) against ``|x|, |y| <= QUAD_GUARD * w`` and the near plane; world
    positions are linear in clip coordinates, so the clipped vertices lie on the quad's
    edges exactly. An empty polygon (K = 0): nothing of the patch is in view."""
    corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=np.float64)
    half = 0.5 * np.asarray(extent, dtype=np.float64)
    world = np.column_stack([corners * half, np.zeros(4), np.ones(4)])
    clip = world @ view_proj.T  # (4, 4): x, y, z, w per corner
    w = clip[:, 3]
    if (w > 0).all() and (np.abs(clip[:, :2]) <= QUAD_CLIP_LIMIT * w[:, None]).all():
        return None
    poly = [np.concatenate([c, p]) for c, p in zip(clip, corners, strict=True)]
    g = QUAD_GUARD
    planes = [lambda v: g * v[3] - v[0], lambda v: g * v[3] + v[0],
              lambda v: g * v[3] - v[1], lambda v: g * v[3] + v[1],
              lambda v: v[3] + v[2]]
    for inside in planes:
        out = []
        for i, a in enumerate(poly):
            b = poly[(i + 1) % len(poly)]
            fa, fb = inside(a), inside(b)
            if fa >= 0:
                out.append(a)
            if (fa >= 0) != (fb >= 0):
                out.append(a + (b - a) * (fa / (fa - fb)))
        poly = out
        if not poly:
            break
    return np.array([v[4:6] for v in poly], dtype=np.float32).reshape(-1, 2)


def volume_sides(patch_size: float, depth_scale: float, max_depth: float,
                 map_shape: tuple[int, int] = (1, 1)) -> tuple[np.ndarray, np.ndarray]:
    """The four sides of the height volume's box (the volume mode of :meth:`Renderer.render`):
    (positions, normals), each (24, 3) float32 world, two triangles per side. The sides stand
    on the patch's edges x = +-Sx/2, y = +-Sy/2 (:func:`pom_gl.patch.patch_extent` of
    ``map_shape``, (H, W); square by default) from the reference plane z = 0 down to the
    map's deepest point ``z = -depth_scale * S * max_depth``: a ray that enters a side deeper
    than that is below the whole surface. Normals point out of the box. The box's top is the
    patch quad itself, so rays through it are the flat mode's, and its bottom is never
    needed (a ray through it comes from below the surface)."""
    half = [0.5 * e for e in patch_extent(patch_size, map_shape)]
    z = -depth_scale * patch_size * max_depth
    positions, normals = [], []
    for axis in (0, 1):
        for sign in (-1.0, 1.0):
            a, b = np.zeros(3), np.zeros(3)   # the side's edge on z = 0, from a to b
            a[axis] = b[axis] = sign * half[axis]
            a[1 - axis], b[1 - axis] = -half[1 - axis], half[1 - axis]
            lo_a, lo_b = a + [0.0, 0.0, z], b + [0.0, 0.0, z]
            positions += [a, b, lo_b, a, lo_b, lo_a]
            n = np.zeros(3)
            n[axis] = sign
            normals += [n] * 6
    return (np.array(positions, dtype=np.float32), np.array(normals, dtype=np.float32))


def _in_turn(*draws):
    """One draw call of several (the volume's top, then its sides)."""
    def draw() -> None:
        for d in draws:
            d()
    return draw


def _uv_offset(uv_offset: tuple[float, float] | None) -> tuple[float, float]:
    """The ``_pom_uv_offset`` uniform: (0, 0) when off, else the offset's fraction.

    The frame samples the height function at ``uv - offset``, so shifting the offset by
    whole units changes no result, while float32 arithmetic on UVs near 1e5 resolves only
    1/128 (a quarter texel of a 64-texel map per rounding; found by ``pom-study stress``).
    Reducing the offset modulo 1 in float64 keeps every GPU UV within [0, 2).
    """
    if uv_offset is None:
        return (0.0, 0.0)
    off = np.asarray(uv_offset, dtype=np.float64).reshape(2)
    if not np.isfinite(off).all():
        raise ValueError(f"uv_offset must be finite, got {uv_offset!r}")
    off = off - np.floor(off)
    return (float(off[0]), float(off[1]))


def bake_normal_map(depth: np.ndarray, depth_scale: float) -> np.ndarray:
    """Unit normals at texel centers by central differences with clamped neighbours.

    (H, W, 3) float32: ``normalize(ds * dD/du, ds * dD/dv, 1)`` with
    ``dD/du = (D[i, j+1] - D[i, j-1]) * W / 2`` (indices clamped), which is exactly what
    the frame's ``heightNormal`` gives at a texel center.
    """
    d = np.asarray(depth, dtype=np.float64)
    h, w = d.shape
    pad = np.pad(d, 1, mode="edge")
    du = (pad[1:-1, 2:] - pad[1:-1, :-2]) * (w / 2.0)
    dv = (pad[2:, 1:-1] - pad[:-2, 1:-1]) * (h / 2.0)
    n = np.stack([depth_scale * du, depth_scale * dv, np.ones_like(d)], axis=-1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return n.astype(np.float32)


@dataclass(frozen=True)
class FrameRequest:
    """Where and how big: the camera's ``view``, ``proj`` ((4, 4) float64, column vectors)
    and ``eye`` ((3,) world), the film, and the patch's ``depth_scale`` and ``patch_size``
    (its long side: the patch of a W x H map is ``pom_gl.patch.patch_extent`` wide and
    high, texels square)."""

    view: np.ndarray
    proj: np.ndarray
    eye: np.ndarray
    width: int
    height: int
    depth_scale: float
    patch_size: float = 1.0

    @classmethod
    def of(cls, view, proj, eye, width, height, depth_scale: float,
           patch_size: float = 1.0) -> FrameRequest:
        """Checked: finite matrices, a film of at least 1 x 1, finite depth_scale >= 0,
        patch_size > 0."""
        width, height = int(width), int(height)
        if width < 1 or height < 1:
            raise ValueError(f"film must be at least 1x1, got {width}x{height}")
        if not (depth_scale >= 0.0 and math.isfinite(depth_scale)):
            raise ValueError(f"depth_scale must be finite and >= 0, got {depth_scale}")
        if not (patch_size > 0.0):
            raise ValueError(f"patch_size must be > 0, got {patch_size}")
        return cls(_check_matrix(view, "view"), _check_matrix(proj, "proj"),
                   np.asarray(eye, dtype=np.float64).reshape(3), width, height,
                   float(depth_scale), float(patch_size))


@dataclass(frozen=True)
class LightRequest:
    """The light: unit ``direction`` toward it (world), ``irradiance`` (0: no light),
    ``angular_radius`` (degrees) and the shadow mode (None, ``'hard'``, ``'soft'``)."""

    direction: np.ndarray
    irradiance: float = 0.0
    angular_radius: float = 0.0
    shadows: str | None = None

    @classmethod
    def of(cls, light_dir, irradiance: float = 0.0, angular_radius: float = 0.0,
           shadows: str | None = None) -> LightRequest:
        """Checked; ``light_dir`` None is no light (straight up, E = 0)."""
        if shadows not in SHADOW_MODES:
            raise ValueError(f"shadows must be None, 'hard' or 'soft', got {shadows!r}")
        if light_dir is None:
            return cls(np.array([0.0, 0.0, 1.0]), 0.0, float(angular_radius), shadows)
        light = np.asarray(light_dir, dtype=np.float64).reshape(3)
        norm = float(np.linalg.norm(light))
        if not (norm > 0.0 and math.isfinite(norm)):
            raise ValueError(f"light_dir must be a non-zero vector, got {light_dir!r}")
        return cls(light / norm, float(irradiance), float(angular_radius), shadows)


@dataclass(frozen=True)
class RenderOptions:
    """How to render: the heightfield's sampled ``precision`` and the targets' (``'f32'``
    or ``'f16'``), the LOD distance (None: off) and a UV offset (None: off)."""

    precision: str = "f32"
    lod_distance: float | None = None
    uv_offset: tuple[float, float] | None = None
    targets: str = "f32"

    @classmethod
    def of(cls, precision: str = "f32", lod_distance: float | None = None,
           uv_offset: tuple[float, float] | None = None, targets: str = "f32"
           ) -> RenderOptions:
        if targets not in PRECISIONS:
            raise ValueError(f"targets must be one of {list(PRECISIONS)}, got {targets!r}")
        return cls(precision, lod_distance, uv_offset, targets)


@dataclass(frozen=True)
class QuadGeometry:
    """The patch: its top quad; with ``volume``, the height volume's four sides too, where
    a ray entering through a side starts its search at the entry depth (docs/methods.md,
    Side entry; only for a method that supports side entry, else the top quad alone)."""

    volume: bool = False


@dataclass(frozen=True)
class SurfaceGeometry:
    """A curved base mesh (docs/curved.md), per vertex (N rows): ``vertices`` (N, 3) world,
    ``uv`` (N, 2), ``normals`` and ``tangents`` (N, 3) unit (the bitangent is ``N x T``),
    ``uv_scale`` (N, 2) world length of one UV unit along T and B, ``curvature`` (N, 2)
    normal curvature along T and B (1 / world units, convex > 0); ``faces`` (M, 3);
    ``depth_unit``: world depth of unit depth per ``depth_scale``; ``uv_max``: the
    surface's UV range is ``[0, uv_max]``. Build it with :meth:`of`, which checks it."""

    vertices: np.ndarray
    faces: np.ndarray
    uv: np.ndarray
    normals: np.ndarray
    tangents: np.ndarray
    uv_scale: np.ndarray
    curvature: np.ndarray
    depth_unit: float
    uv_max: tuple[float, float] = (1.0, 1.0)

    @classmethod
    def of(cls, vertices, faces, uv, normals, tangents, uv_scale, depth_unit: float,
           uv_max: tuple[float, float] = (1.0, 1.0), curvature=None) -> SurfaceGeometry:
        """Checked: float32 arrays of matching (N, k) shapes, finite; faces (M, 3) inside
        the vertex array; depth_unit finite and > 0; curvature None is 0."""
        n = np.asarray(vertices).shape[0]
        if curvature is None:
            curvature = np.zeros((n, 2), dtype=np.float32)
        named = {"vertices": (vertices, 3), "normals": (normals, 3), "tangents": (tangents, 3),
                 "uv": (uv, 2), "uv_scale": (uv_scale, 2), "curvature": (curvature, 2)}
        arrays = {}
        for name, (a, w) in named.items():
            a = np.ascontiguousarray(a, dtype=np.float32)
            if a.shape != (n, w):
                raise ValueError(f"{name} must be ({n}, {w}), got {a.shape}")
            if not np.isfinite(a).all():
                raise ValueError(f"{name} hold NaN or Inf")
            arrays[name] = a
        faces = np.ascontiguousarray(faces, dtype=np.uint32)
        if faces.ndim != 2 or faces.shape[1] != 3 or faces.shape[0] < 1:
            raise ValueError(f"faces must be (M, 3), got {faces.shape}")
        if int(faces.max()) >= n:
            raise ValueError("faces index past the vertex array")
        if not (depth_unit > 0.0 and math.isfinite(depth_unit)):
            raise ValueError(f"depth_unit must be finite and > 0, got {depth_unit}")
        return cls(faces=faces, depth_unit=float(depth_unit),
                   uv_max=(float(uv_max[0]), float(uv_max[1])), **arrays)


Geometry = QuadGeometry | SurfaceGeometry


def _buffers_of(rts: list[np.ndarray], patch_size: float) -> dict[str, np.ndarray]:
    """The buffers record from the four render targets (docs/conventions.md)."""
    rt0, rt1, rt2, rt3 = rts
    return {
        "coverage": rt0[..., 3] > 0.5,
        "uv": rt0[..., 0:2].copy(),
        "t": rt0[..., 2] * np.float32(patch_size),  # the frame writes t / S
        "normal": rt1[..., 0:3].copy(),
        "visibility": rt1[..., 3].copy(),
        "radiance": rt2[..., 0:3].copy(),
        "fetches_view": rt3[..., 0].copy(),
        "fetches_light": rt3[..., 1].copy(),
    }


class Renderer:
    """Draws the patch with a parallax method, or a triangle mesh, into the buffers of docs/conventions.md.

    One per process is enough; all renderers share :func:`pom_gl.get_context`.
    """

    def __init__(self, ctx: moderngl.Context | None = None):
        self.ctx = ctx or get_context()
        self._heightfields: dict[str, Heightfield] = {}
        self._programs: dict[str, moderngl.Program] = {}
        self._method_programs: dict[tuple[Any, bool], moderngl.Program] = {}
        self._patch_vaos: dict[int, moderngl.VertexArray] = {}
        self._fbos: dict[tuple[int, int], moderngl.Framebuffer] = {}
        self._meshes: dict[str, _Mesh] = {}
        self._mesh_program: moderngl.Program | None = None
        self._surface: _SurfaceMesh | None = None
        self._quad = self.ctx.buffer(
            np.array([-1, -1, 1, -1, -1, 1, 1, 1], dtype="f4").tobytes()
        )
        self._query = self.ctx.query(time=True)
        self.uploads = 0  # texture uploads so far (tests check "once per heightfield")

    # -- resources ------------------------------------------------------------------------

    def heightfield(self, depth: np.ndarray, albedo: np.ndarray | None = None) -> Heightfield:
        """Upload a depth map (and albedo) once; the same content returns the same handle.

        ``depth``: (H, W) float in [0, 1], uploaded as-is (row 0 first, so texel [i, j] is
        centered at uv = ((j + .5)/W, (i + .5)/H)). ``albedo``: (Ha, Wa, 3) linear RGB,
        any size, or None for albedo 1.
        """
        depth = np.ascontiguousarray(depth, dtype=np.float32)
        if depth.ndim != 2 or min(depth.shape) < 1:
            raise ValueError(f"depth must be a (H, W) array, got shape {depth.shape}")
        if not np.isfinite(depth).all():
            raise ValueError("depth holds NaN or Inf")
        if depth.min() < 0.0 or depth.max() > 1.0:
            raise ValueError(f"depth must lie in [0, 1], got [{depth.min()}, {depth.max()}]")
        if albedo is None:
            albedo = np.ones((1, 1, 3), dtype=np.float32)
        albedo = np.ascontiguousarray(albedo, dtype=np.float32)
        if albedo.ndim != 3 or albedo.shape[2] != 3:
            raise ValueError(f"albedo must be (H, W, 3), got shape {albedo.shape}")
        key = _hash_arrays(depth, albedo)
        hf = self._heightfields.get(key)
        if hf is None:
            hf = Heightfield(key=key, depth=depth, albedo=albedo)
            hf.textures["albedo"] = self._texture(albedo, 3, "f4")
            self._heightfields[key] = hf
        return hf

    def _texture(self, data: np.ndarray, components: int, dtype: str) -> moderngl.Texture:
        h, w = data.shape[:2]
        np_dtype = np.float16 if dtype == "f2" else np.float32
        tex = self.ctx.texture((w, h), components, data=data.astype(np_dtype).tobytes(),
                               dtype=dtype)
        tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
        tex.repeat_x = False  # CLAMP_TO_EDGE
        tex.repeat_y = False
        self.uploads += 1
        return tex

    def _height_texture(self, hf: Heightfield, precision: str) -> moderngl.Texture:
        if precision not in PRECISIONS:
            raise ValueError(f"precision must be one of {list(PRECISIONS)}, got {precision!r}")
        name = f"height_{precision}"
        if name not in hf.textures:
            hf.textures[name] = self._texture(hf.depth, 1, PRECISIONS[precision])
        return hf.textures[name]

    def _normal_texture(self, hf: Heightfield, depth_scale: float) -> moderngl.Texture:
        name = f"normal_map_{float(depth_scale)!r}"
        if name not in hf.textures:
            hf.textures[name] = self._texture(bake_normal_map(hf.depth, depth_scale), 3, "f4")
        return hf.textures[name]

    # -- auxiliary maps of the accelerated methods ----------------------------------------

    AUX_UNIFORMS = {"min_pyramid": "_pom_min_pyramid", "cone_map": "_pom_cone_map"}

    def aux_kinds(self, method: str | Path, surface: bool = False) -> list[str]:
        """The auxiliary maps (:data:`pom_gl.accel.AUX_KINDS`) a method's program reads;
        with ``surface``, as the curved-surface pass reads them (the cone map built for
        the periodic tiling, ``cone_map_periodic``)."""
        prog = self._method_program(method)
        kinds = [k for k, u in self.AUX_UNIFORMS.items() if prog.get(u, None) is not None]
        if surface:
            kinds = ["cone_map_periodic" if k == "cone_map" else k for k in kinds]
        return kinds

    def set_aux(self, hf: Heightfield, kind: str, value: Any) -> None:
        """Give ``hf`` a precomputed auxiliary map (what :func:`pom_gl.accel.build` makes
        of ``hf.depth``), so the renderer does not build it."""
        if kind not in accel.AUX_KINDS:
            raise ValueError(f"unknown auxiliary map {kind!r}; kinds: {accel.AUX_KINDS}")
        hf.aux[kind] = value

    def _sampled_depth(self, hf: Heightfield, precision: str) -> np.ndarray:
        """The depth map as the height texture of ``precision`` stores it (f32 values)."""
        if precision == "f32":
            return hf.depth
        name = f"depth_{precision}"
        if name not in hf.aux:
            hf.aux[name] = hf.depth.astype(np.float16).astype(np.float32)
        return hf.aux[name]

    def _aux(self, hf: Heightfield, kind: str, precision: str) -> Any:
        name = kind if precision == "f32" else f"{kind}_{precision}"
        if name not in hf.aux:
            hf.aux[name] = accel.build(kind, self._sampled_depth(hf, precision))
        return hf.aux[name]

    def _aux_texture(self, hf: Heightfield, kind: str, precision: str) -> moderngl.Texture:
        name = f"{kind}_{precision}"
        if name in hf.textures:
            return hf.textures[name]
        value = self._aux(hf, kind, precision)
        if kind == "min_pyramid":
            levels = [np.ascontiguousarray(lv, np.float32) for lv in value]
            p = levels[0].shape[0]
            tex = self.ctx.texture((p, p), 1, data=levels[0].tobytes(), dtype="f4")
            tex.build_mipmaps(0, len(levels) - 1)
            for k, lv in enumerate(levels[1:], start=1):
                tex.write(lv.tobytes(), level=k)
            tex.filter = (moderngl.NEAREST_MIPMAP_NEAREST, moderngl.NEAREST)
            tex.repeat_x = tex.repeat_y = False
            self.uploads += 1
        else:
            tex = self._texture(accel.cone_texture(self._sampled_depth(hf, precision), value),
                                2, "f4")
        hf.textures[name] = tex
        return tex

    def _fbo(self, width: int, height: int, dtype: str = "f4") -> moderngl.Framebuffer:
        key = (width, height) if dtype == "f4" else (width, height, dtype)
        if key not in self._fbos:
            color = [self.ctx.renderbuffer((width, height), 4, dtype=dtype) for _ in range(4)]
            depth = self.ctx.depth_renderbuffer((width, height))
            self._fbos[key] = self.ctx.framebuffer(color_attachments=color,
                                                   depth_attachment=depth)
        return self._fbos[key]

    def _compile(self, composed: dict[str, Composed]) -> moderngl.Program:
        key = hashlib.sha256("".join(c.key() for c in composed.values()).encode()).hexdigest()
        prog = self._programs.get(key)
        if prog is not None:
            return prog
        user = next((f for c in composed.values() for f in c.files if not f.builtin), None)
        if user is not None:  # a user's file: first in a child process, under limits
            check_in_child({stage: c.source for stage, c in composed.items()}, user.name)
        try:
            prog = self.ctx.program(**{stage: c.source for stage, c in composed.items()})
        except moderngl.Error as exc:
            files = []
            for c in composed.values():
                files = c.files if len(c.files) > len(files) else files
            # every stage numbers its files from 0; map with the stage that failed
            log = str(exc)
            for stage, c in composed.items():
                if stage in log:
                    files = c.files
            raise ShaderCompileError("GLSL compile failed:\n" + map_log(log, files)) from None
        self._programs[key] = prog
        return prog

    def _method_program(self, method: str | Path, surface: bool = False,
                        side: bool = False, version=None) -> moderngl.Program:
        """The method composed with the frame: the patch program, with ``surface`` the
        curved-surface one (surface.vert.glsl, the frame with POM_SURFACE 1), with ``side``
        the volume's sides (volume.vert.glsl, POM_VOLUME_SIDE 1). A side-entry method is
        composed with POM_METHOD_SIDE_ENTRY 1 in each. Composed once per version of the
        method's files (:func:`pom_gl.methods.method_version`; ``version``: that version,
        where the caller looked already)."""
        version = (version or method_version(method), surface, side)
        prog = self._method_programs.get(version)
        if prog is None:
            prog = self._method_programs[version] = self._compose_method(method, surface, side)
        return prog

    def _compose_method(self, method: str | Path, surface: bool, side: bool) -> moderngl.Program:
        src = load_method(method)
        defines: dict[str, object] = {}
        if method_info(method).side_entry:
            defines["POM_METHOD_SIDE_ENTRY"] = 1
        vertex = "patch.vert.glsl"
        if surface:
            vertex, defines["POM_SURFACE"] = "surface.vert.glsl", 1
        elif side:
            vertex, defines["POM_VOLUME_SIDE"] = "volume.vert.glsl", 1
        composed = {
            "vertex_shader": compose(load_builtin(vertex)),
            "fragment_shader": compose(load_builtin("frame.frag.glsl"), method=src,
                                       defines=defines or None),
        }
        return self._compile(composed)

    # -- the patch pass -------------------------------------------------------------------

    # The keyword form of draw() (the public API of tests and users): its body builds the
    # typed requests and draws.
    def render(
        self,
        hf: Heightfield,
        view: np.ndarray,
        proj: np.ndarray,
        eye: np.ndarray,
        width: int,
        height: int,
        *,
        depth_scale: float,
        patch_size: float = 1.0,
        method: str | Path = "pom",
        params: dict[str, Any] | None = None,
        light_dir: np.ndarray | None = None,
        irradiance: float = 0.0,
        light_angular_radius: float = 0.0,
        shadows: str | None = None,
        method_file: str | Path | None = None,
        precision: str = "f32",
        lod_distance: float | None = None,
        uv_offset: tuple[float, float] | None = None,
        targets: str = "f32",
        volume: bool = False,
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Draw the patch quad with a parallax method; return (buffers, stats).

        ``view``, ``proj``: (4, 4) float64, column vectors (``M @ p``); ``eye``: (3,) world.
        ``method``: a built-in name (:func:`pom_gl.list_methods`) or a method file path;
        ``method_file`` (a path) overrides it. ``params`` override the method's defaults
        (:func:`pom_gl.method_params`); an unknown name is an error. ``light_dir``: unit
        world vector toward the light (None: no light, E = 0); ``light_angular_radius`` in
        degrees; ``shadows``: None, ``'hard'`` or ``'soft'``. ``precision``: ``'f16'``
        samples an R16F copy of the heightfield (arithmetic stays f32). ``lod_distance``:
        None (off) or the eye distance beyond which step counts fall off as
        ``lod_distance / distance``. ``uv_offset``: None (off) or the UV the method sees at
        the patch's uv (0, 0), as on a surface tiled far from the origin (the stress test
        uses 1e3 and 1e5); returned UVs stay patch UVs. ``targets``: ``'f16'`` renders into
        RGBA16F targets instead of RGBA32F (the buffers come back as float32 either way).
        ``volume``: draw the height volume's box, not the top quad only: its four sides
        (:func:`volume_sides`) too, where a ray entering through a side starts its search
        at the entry depth (docs/methods.md, Side entry). Only for a method that supports
        side entry (``method_info(m).side_entry``); for another the top quad is all that is
        drawn, as without ``volume``. Rays through the top are the flat mode's exactly.

        buffers: the buffers dict (row 0 at the top, uncovered pixels 0). stats:
        ``wall_ms`` (render + finish), ``gpu_ms`` (timer query; see
        ``gpu_ms_meaningful``), ``gl_renderer``, ``method``, ``params`` (all, resolved),
        ``loop_budget_px`` (pixels whose loops hit the iteration budget;
        ``loop_budget_shadow_px`` of them where it ran out in ``shadow()``), ``ray_depth``
        ((H, W) float32, the returned depth in [0, 1]), ``entry`` (``'volume'`` where the
        sides were drawn, else ``'quad'``).
        """
        return self.draw(hf, *self._requests(
            view, proj, eye, width, height, depth_scale, patch_size=patch_size, method=method,
            params=params, light_dir=light_dir, irradiance=irradiance,
            light_angular_radius=light_angular_radius, shadows=shadows,
            method_file=method_file, precision=precision, lod_distance=lod_distance,
            uv_offset=uv_offset, targets=targets), geometry=QuadGeometry(volume))

    def draw(self, hf: Heightfield, frame: FrameRequest, light: LightRequest,
             method: str | Path = "pom", params: dict[str, Any] | None = None,
             options: RenderOptions | None = None, geometry: Geometry | None = None
             ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Draw ``geometry`` (the patch's :class:`QuadGeometry`, the default, or a curved
        :class:`SurfaceGeometry`) with a parallax method: the typed entry every caller of
        the study uses; :meth:`render` and :meth:`render_surface` are its keyword forms,
        whose docstrings say what each field means. Returns (buffers, stats)."""
        options = options if options is not None else RenderOptions()
        geometry = geometry if geometry is not None else QuadGeometry()
        surface = self._resident(geometry) if isinstance(geometry, SurfaceGeometry) else None
        info, version = method_snapshot(method)  # one look at the method's files
        resolved = resolve_params(info, params)
        prog = self._method_program(method, surface=surface is not None, version=version)
        self._set_uniforms(prog, hf, frame, light, options, resolved, surface)
        self._bind_textures(prog, hf, frame, options, surface)
        draw, temporary = self._draw_call(prog, hf, frame, surface)
        sides = surface is None and geometry.volume and info.side_entry
        if sides:
            side_prog = self._method_program(method, side=True, version=version)
            self._set_uniforms(side_prog, hf, frame, light, options, resolved, None)
            self._bind_textures(side_prog, hf, frame, options, None)
            draw_sides, more = self._volume_draw_call(side_prog, hf, frame, options)
            temporary += more
            draw = _in_turn(draw, draw_sides)
        rts, timing = self._draw(frame.width, frame.height, draw, PRECISIONS[options.targets])
        for obj in temporary:
            obj.release()
        stats = {
            **timing,
            "method": info.name,
            "method_path": str(info.path),
            "params": resolved,
            "shadows": light.shadows,
            "precision": options.precision,
            "lod_distance": options.lod_distance,
            "uv_offset": options.uv_offset,
            "targets": options.targets,
            "loop_budget_px": int((rts[2][..., 3] > 0.5).sum()),
            "loop_budget_shadow_px": int((rts[2][..., 3] > 1.5).sum()),
            "ray_depth": rts[3][..., 2].copy(),
            "entry": "volume" if sides else "quad",
        }
        return _buffers_of(rts, frame.patch_size), stats

    def _volume_draw_call(self, prog, hf: Heightfield, frame: FrameRequest,
                          options: RenderOptions):
        """(draw, temporary GL objects) of the volume's sides (:func:`volume_sides`, down
        to the sampled map's deepest point); nothing where the volume has no depth."""
        max_depth = float(self._sampled_depth(hf, options.precision).max())
        if not (frame.depth_scale * max_depth > 0.0):
            return (lambda: None), []
        positions, normals = volume_sides(frame.patch_size, frame.depth_scale, max_depth,
                                          hf.shape)
        vbo = self.ctx.buffer(np.ascontiguousarray(positions).tobytes())
        nbo = self.ctx.buffer(np.ascontiguousarray(normals).tobytes())
        vao = self.ctx.vertex_array(prog, [(vbo, "3f", "in_position"),
                                           (nbo, "3f", "in_normal")])
        return (lambda: vao.render(moderngl.TRIANGLES)), [vao, vbo, nbo]

    def _set_uniforms(self, prog, hf: Heightfield, frame: FrameRequest, light: LightRequest,
                      options: RenderOptions, resolved: dict[str, Any],
                      surface: _SurfaceMesh | None) -> None:
        """Every frame uniform and the method's parameters (an unused one is skipped)."""
        sampled = self._sampled_depth(hf, options.precision)
        uniforms: dict[str, Any] = {
            "_pom_view_proj": _gl_mat(frame.proj @ frame.view),
            "_pom_eye": tuple(frame.eye),
            "_pom_patch_size": float(frame.patch_size),
            "_pom_patch_extent": patch_extent(frame.patch_size, hf.shape),
            "_pom_patch_scale": patch_scale(hf.shape),
            "_pom_depth_scale": float(frame.depth_scale),
            "_pom_height_size": (float(hf.shape[1]), float(hf.shape[0])),
            "_pom_light_dir": tuple(light.direction),
            "_pom_irradiance": float(light.irradiance),
            "_pom_light_radius": math.radians(float(light.angular_radius)),
            "_pom_shadow_mode": SHADOW_MODES[light.shadows],
            "_pom_lod_distance": float(options.lod_distance) if options.lod_distance else 0.0,
            "_pom_uv_offset": _uv_offset(options.uv_offset),
            "_pom_depth_min": float(sampled.min()),
            "_pom_depth_max": float(sampled.max()),
            "_pom_pyramid_top": max(0, math.ceil(math.log2(max(hf.shape) + 1))),
            **resolved,
        }
        if surface is not None:
            uniforms["_pom_depth_unit"] = float(surface.depth_unit)
            uniforms["_pom_uv_max"] = surface.uv_max
            # u is periodic where the surface closes on a whole number of tiles
            uniforms["_pom_wrap_u"] = int(float(surface.uv_max[0]).is_integer())
        for name, value in uniforms.items():
            u = prog.get(name, None)
            if u is None:
                continue  # optimized out
            if isinstance(value, bytes):
                u.write(value)
            else:
                u.value = value

    def _bind_textures(self, prog, hf: Heightfield, frame: FrameRequest,
                       options: RenderOptions, surface: _SurfaceMesh | None) -> None:
        """The textures the program reads, each on its own unit (made only when read)."""
        precision = options.precision
        textures = {
            "_pom_height": lambda: self._height_texture(hf, precision),
            "_pom_albedo": lambda: hf.textures["albedo"],
            "_pom_normal_map": lambda: self._normal_texture(hf, frame.depth_scale),
            "_pom_min_pyramid": lambda: self._aux_texture(hf, "min_pyramid", precision),
            "_pom_cone_map": lambda: self._aux_texture(
                hf, "cone_map" if surface is None else "cone_map_periodic", precision),
        }
        for unit, (name, texture) in enumerate(textures.items()):
            u = prog.get(name, None)
            if u is None:
                continue  # unused by this method (the normal map is baked only when used)
            u.value = unit
            texture().use(location=unit)

    def _draw_call(self, prog, hf: Heightfield, frame: FrameRequest,
                   surface: _SurfaceMesh | None):
        """(draw, temporary GL objects): the patch quad (clipped to the view where it
        reaches far outside it, :func:`patch_polygon`) or the curved surface's mesh."""
        if surface is not None:
            vao = surface.vaos.get(prog.glo)
            if vao is None:
                used = [b for b in surface.buffers if prog.get(b[2], None) is not None]
                vao = self.ctx.vertex_array(prog, used, index_buffer=surface.ibo,
                                            index_element_size=4)  # unread ones optimized out
                surface.vaos[prog.glo] = vao
            return (lambda: vao.render(moderngl.TRIANGLES, vertices=3 * surface.faces)), []
        polygon = patch_polygon(frame.proj @ frame.view, patch_extent(frame.patch_size, hf.shape))
        if polygon is None:
            vao = self._patch_vaos.get(prog.glo)
            if vao is None:
                vao = self.ctx.vertex_array(prog, [(self._quad, "2f", "in_corner")])
                self._patch_vaos[prog.glo] = vao
            return (lambda: vao.render(moderngl.TRIANGLE_STRIP)), []
        if len(polygon) < 3:
            return (lambda: None), []  # nothing of the patch in view
        vbo = self.ctx.buffer(np.ascontiguousarray(polygon).tobytes())
        vao = self.ctx.vertex_array(prog, [(vbo, "2f", "in_corner")])
        return (lambda: vao.render(moderngl.TRIANGLE_FAN)), [vao, vbo]

    def _draw(self, width: int, height: int, draw, dtype: str = "f4"
              ) -> tuple[list[np.ndarray], dict[str, Any]]:
        fbo = self._fbo(width, height, dtype)
        fbo.use()
        self.ctx.viewport = (0, 0, width, height)
        fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        self.ctx.enable_only(moderngl.DEPTH_TEST)
        self.ctx.depth_func = "<"
        self.ctx.finish()
        query = self._query
        start = time.perf_counter()
        with query:
            draw()
        self.ctx.finish()
        wall_ms = (time.perf_counter() - start) * 1e3
        gpu_ms = query.elapsed / 1e6
        targets = []
        for k in range(4):
            raw = fbo.read(components=4, attachment=k, dtype=dtype)
            arr = np.frombuffer(raw, dtype=np.float16 if dtype == "f2" else np.float32)
            arr = arr.reshape(height, width, 4).astype(np.float32)
            targets.append(np.ascontiguousarray(arr[::-1]))  # GL row 0 is the bottom
        timing = {
            "wall_ms": wall_ms,
            "gpu_ms": gpu_ms,
            "gpu_ms_meaningful": timer_queries_meaningful(),
            "gl_renderer": gl_renderer(),
        }
        return targets, timing

    # -- the curved-surface pass (docs/curved.md) -----------------------------------------

    def _resident(self, g: SurfaceGeometry) -> _SurfaceMesh:
        """The GPU copy of a curved base mesh: uploaded once, one surface kept resident."""
        arrays = [g.vertices, g.normals, g.tangents, g.uv, g.uv_scale, g.curvature]
        key = _hash_arrays(*arrays, g.faces) + repr((g.depth_unit, g.uv_max))
        if self._surface is not None and self._surface.key == key:
            return self._surface
        if self._surface is not None:  # keep one surface resident
            self._surface.release()
        names = ("in_position", "in_normal", "in_tangent", "in_uv", "in_uv_scale",
                 "in_curvature")
        bufs = [(self.ctx.buffer(a.tobytes()), f"{a.shape[1]}f", name)
                for a, name in zip(arrays, names, strict=True)]
        self._surface = _SurfaceMesh(key=key, buffers=bufs,
                                     ibo=self.ctx.buffer(g.faces.tobytes()),
                                     faces=int(g.faces.shape[0]), depth_unit=g.depth_unit,
                                     uv_max=g.uv_max)
        return self._surface

    def render_surface(
        self,
        hf: Heightfield,
        vertices: np.ndarray,
        faces: np.ndarray,
        uv: np.ndarray,
        normals: np.ndarray,
        tangents: np.ndarray,
        uv_scale: np.ndarray,
        view: np.ndarray,
        proj: np.ndarray,
        eye: np.ndarray,
        width: int,
        height: int,
        *,
        depth_scale: float,
        depth_unit: float,
        uv_max: tuple[float, float] = (1.0, 1.0),
        curvature: np.ndarray | None = None,
        **options: Any,
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Draw a curved base mesh with a parallax method in its tangent space; return
        (buffers, stats) as :meth:`render` does (docs/curved.md).

        Per vertex (N rows): ``vertices`` (N, 3) world, ``uv`` (N, 2), ``normals`` and
        ``tangents`` (N, 3) unit (the bitangent is ``N x T``: the frame is right-handed),
        ``uv_scale`` (N, 2) world length of one UV unit along T and along B. ``faces``
        (M, 3), front faces are those whose normal faces the eye. ``depth_unit``: world
        depth of unit depth per ``depth_scale`` (the volume is ``depth_scale * depth_unit``
        deep). ``uv_max``: the surface's UV range is ``[0, uv_max]`` (its tiling); a ray
        that leaves it is discarded. ``curvature``: (N, 2) normal curvature of the base
        surface along T and along B, 1 / world units, convex > 0 (None: 0), which only
        curvature-aware methods read (``surfaceCurvature()``, e.g.
        :func:`pom_gl.curved_method_path`). ``options``: :meth:`render`'s keyword options
        (method, params, light, shadows, precision, ...); ``patch_size`` there only scales
        the stored ``t`` for f16 targets (default 1, world units).
        """
        if options.pop("volume", False):
            raise ValueError("volume=True draws the patch's height volume; a curved surface "
                             "has no volume mode (docs/curved.md)")
        return self.draw(hf, *self._requests(view, proj, eye, width, height, depth_scale, **options),
                         geometry=SurfaceGeometry.of(vertices, faces, uv, normals, tangents,
                                                     uv_scale, depth_unit, uv_max, curvature))

    @staticmethod
    def _requests(view, proj, eye, width, height, depth_scale, *, patch_size: float = 1.0,
                  method: str | Path = "pom", params: dict[str, Any] | None = None,
                  light_dir=None, irradiance: float = 0.0, light_angular_radius: float = 0.0,
                  shadows: str | None = None, method_file: str | Path | None = None,
                  precision: str = "f32", lod_distance: float | None = None,
                  uv_offset: tuple[float, float] | None = None, targets: str = "f32"):
        """The positional arguments of :meth:`draw` from :meth:`render`'s keywords."""
        return (FrameRequest.of(view, proj, eye, width, height, depth_scale, patch_size),
                LightRequest.of(light_dir, irradiance, light_angular_radius, shadows),
                Path(method_file) if method_file is not None else method, params,
                RenderOptions.of(precision, lod_distance, uv_offset, targets))

    # -- the mesh pass (GL displacement reference) ----------------------------------------

    def _mesh_prog(self) -> moderngl.Program:
        if self._mesh_program is None:
            self._mesh_program = self._compile({
                "vertex_shader": compose(load_builtin("mesh.vert.glsl")),
                "geometry_shader": compose(load_builtin("mesh.geom.glsl")),
                "fragment_shader": compose(load_builtin("mesh.frag.glsl")),
            })
        return self._mesh_program

    def _mesh(self, vertices, faces, uv, normals) -> _Mesh:
        vertices = np.ascontiguousarray(vertices, dtype=np.float32)
        faces = np.ascontiguousarray(faces, dtype=np.uint32)
        uv = np.ascontiguousarray(uv, dtype=np.float32)
        normals = np.ascontiguousarray(normals, dtype=np.float32)
        n = vertices.shape[0]
        if vertices.shape != (n, 3) or uv.shape != (n, 2) or normals.shape != (n, 3):
            raise ValueError(f"need vertices (N, 3), uv (N, 2), normals (N, 3); got "
                             f"{vertices.shape}, {uv.shape}, {normals.shape}")
        if faces.ndim != 2 or faces.shape[1] != 3:
            raise ValueError(f"faces must be (M, 3), got {faces.shape}")
        if faces.size and int(faces.max()) >= n:
            raise ValueError("faces index past the vertex array")
        key = _hash_arrays(vertices, faces, uv, normals)
        mesh = self._meshes.get(key)
        if mesh is None:
            prog = self._mesh_prog()
            bufs = [self.ctx.buffer(a.tobytes()) for a in (vertices, uv, normals)]
            ibo = self.ctx.buffer(faces.tobytes())
            vao = self.ctx.vertex_array(
                prog,
                [(bufs[0], "3f", "in_position"), (bufs[1], "2f", "in_uv"),
                 (bufs[2], "3f", "in_normal")],
                index_buffer=ibo,
                index_element_size=4,
            )
            # keep one mesh resident: the truth meshes are large
            for old in self._meshes.values():
                old.vao.release()
                for b in old.buffers:
                    b.release()
            self._meshes = {key: _Mesh(key=key, vao=vao, buffers=[*bufs, ibo],
                                       faces=faces.shape[0])}
            mesh = self._meshes[key]
        return mesh

    def render_mesh(
        self,
        vertices: np.ndarray,
        faces: np.ndarray,
        uv: np.ndarray,
        normals: np.ndarray,
        view: np.ndarray,
        proj: np.ndarray,
        eye: np.ndarray,
        width: int,
        height: int,
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Draw a triangle mesh as real geometry with the same camera; return (buffers, stats).

        ``vertices`` (N, 3) world, ``faces`` (M, 3) indices, ``uv`` (N, 2), ``normals``
        (N, 3) per-vertex. A pixel is covered when its nearest fragment is on the upper
        side of its triangle (the side whose geometric normal has z > 0, whatever the
        winding); a nearer underside fragment blocks and leaves the pixel uncovered.
        buffers: ``coverage``, ``uv``, ``t`` (eye distance), ``normal`` (normalized
        interpolated vertex normal). stats: ``wall_ms``, ``gpu_ms``, ``gl_renderer``,
        ``faces``.
        """
        width, height = int(width), int(height)
        view = _check_matrix(view, "view")
        proj = _check_matrix(proj, "proj")
        eye = np.asarray(eye, dtype=np.float64).reshape(3)
        mesh = self._mesh(vertices, faces, uv, normals)
        prog = self._mesh_prog()
        prog["_pom_view_proj"].write(_gl_mat(proj @ view))
        prog["_pom_eye"].value = tuple(eye)
        targets, timing = self._draw(
            width, height, lambda: mesh.vao.render(moderngl.TRIANGLES, vertices=3 * mesh.faces)
        )
        rt0, rt1 = targets[0], targets[1]
        buffers = {
            "coverage": rt0[..., 3] > 0.5,
            "uv": rt0[..., 0:2].copy(),
            "t": rt0[..., 2].copy(),
            "normal": rt1[..., 0:3].copy(),
        }
        return buffers, {**timing, "faces": mesh.faces}

    # -- bookkeeping ----------------------------------------------------------------------

    def method_program_source(self, method: str | Path) -> str:
        """The composed fragment source of a method (for inspection and debugging)."""
        return compose(load_builtin("frame.frag.glsl"), method=load_method(method)).source


__all__ = ["Heightfield", "Renderer", "bake_normal_map", "is_method_path", "volume_sides"]
