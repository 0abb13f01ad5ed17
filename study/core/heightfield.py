"""Heightfields: procedural generators, image loaders, photographed textures, albedo.

A heightfield is a ``(H, W) float32`` array ``D[i, j]`` of *depth* in [0, 1]: 0 is the
top reference surface (the polygon), 1 the deepest point. Texel ``[i, j]`` has its
center at ``uv = ((j + 0.5) / W, (i + 0.5) / H)``: row 0 is at v = 0.

Sources (exactly one per heightfield, see :func:`make_heightfield`):

``generator``
    A procedural map from :data:`GENERATORS`, by name, with typed and range-checked
    parameters (:func:`validate_params`). Every generator is vectorized numpy,
    deterministic in ``seed`` and works at any resolution from 1 to :data:`MAX_SIDE`.

    ================  ======================================================
    ``flat``          constant depth ``depth``
    ``sine``          a sine wave (or two crossed ones) of ``frequency`` cycles
    ``bricks``        running-bond bricks; mortar grooves are the deepest texels
    ``cobblestones``  Voronoi stones with rounded tops and deep grooves
    ``stairs``        ``steps`` discontinuous levels along u
    ``spikes``        isolated one-texel spikes rising from a deep base
    ``fbm``           fractal Brownian motion (value or gradient noise)
    ``step_edge``     depth 0 for u < ``edge``, depth ``low`` beyond
    ================  ======================================================

``file``
    An image or array file (:func:`load_image`; with nodata texels or as an elevation
    model, :func:`load_map`), which a scene gives relative to its own folder:

    - PNG (and other formats Pillow reads: JPEG...), 8 bit (value / 255) or 16 bit
      (value / 65535); RGB(A) is reduced to its Rec. 709 luminance of the stored values
      (exactly the channel when R = G = B), alpha is ignored. 16-bit RGB(A) PNGs, which
      Pillow would cut to 8 bits, are read through Mitsuba's libpng ``Bitmap``.
    - TIFF through ``tifffile``: its first image, 8/16/32-bit integer or float; 8/16-bit
      unsigned scaled as a PNG's, floats as they are (other integers: an elevation model).
    - EXR: channel ``Y``; else R, G, B (luminance, as above); else ``R``; else the only
      channel. Values are used as they are.
    - NPY: the depth array itself, ``D[i, j]`` exactly (as written by ``--out DIR``'s
      ``depth.npy``): **not** flipped. float, or uint8 / uint16 (normalized as images).

    Image files (PNG, EXR...) store their top row first; loaders flip them vertically
    (``np.flipud``) so that a picture of the map viewed from above looks upright, and
    :func:`save_image` flips back: a round trip is exact.

    Float values must already lie in [0, 1] (a slack of 1e-6 is clipped); otherwise the
    error names the file and the actual range. ``normalize=True`` instead rescales
    min..max to 0..1 (a constant map becomes depth 0). A file holds *depth* by default;
    a height map (1 = top) is read with ``invert=True`` (D = 1 - h).

``texture``
    A photographed texture that ships inside scikit-image's wheel (no download):
    ``brick``, ``gravel``, ``grass`` (512 x 512, 8-bit gray). Brightness is taken as
    *height* (bright = top), so D = 1 - brightness, rescaled to the full [0, 1] range.
    (In ``brick`` the mortar is lighter than the bricks, so it comes out as ridges; use
    ``invert = true`` for grooves.)

For every source ``invert=True`` returns ``1 - D`` of what it would return otherwise
(for a file: the file holds height; for an elevation model: it holds depth; for a texture:
brightness is depth).

Nodata (:func:`fill_nodata`): a file's NaN texels, and those equal to a ``nodata`` value,
are filled from the nearest valid texel or refused with their count (``nodata_fill``). An
elevation model (``elevation=True``; a scene's ``texel_size``) holds heights in data units:
its valid min..max becomes depth 1..0 (docs/own_maps.md).

:func:`make_albedo` builds the matching ``(H, W, 3) float32`` linear-RGB albedo.

Errors are :class:`HeightfieldError` (a ``ValueError``) and name the file or the scene
key they come from.
"""

from __future__ import annotations

import contextlib
import difflib
import io
import math
import os
import sys
import tempfile
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "GENERATORS",
    "MAX_SIDE",
    "TEXTURES",
    "Generator",
    "HeightfieldError",
    "Param",
    "describe",
    "NODATA_FILLS",
    "elevation_extent",
    "fill_nodata",
    "load_image",
    "load_map",
    "load_texture",
    "make_albedo",
    "make_heightfield",
    "resample",
    "save_image",
    "validate_depth",
    "validate_params",
]

MAX_SIDE = 8192
"""Largest width or height of a heightfield, a loaded image or a generator's resolution."""

TEXTURES = ("brick", "gravel", "grass")
"""Photographed textures shipped inside scikit-image (``skimage.data.<name>()``)."""

_RANGE_SLACK = 1e-6
_CHUNK_TEXELS = 1 << 20  # generators work in row blocks of about this many texels


class HeightfieldError(ValueError):
    """A heightfield or albedo could not be made; the message names the file or key."""


# --------------------------------------------------------------------------------------
# Parameters and the generator registry
# --------------------------------------------------------------------------------------

_KIND_NAMES = {float: "a number", int: "an integer", bool: "true or false"}


@dataclass(frozen=True)
class Param:
    """One generator parameter: ``default``, ``kind`` (float, int or bool), the inclusive
    allowed range ``[min, max]`` (ignored for bool) and a one-line ``doc``."""

    default: float | int | bool
    kind: type
    min: float | int | None = None
    max: float | int | None = None
    doc: str = ""

    def allowed(self) -> str:
        """The allowed values in words, e.g. ``'a number in [0, 1]'``."""
        if self.kind is bool:
            return _KIND_NAMES[bool]
        return f"{_KIND_NAMES[self.kind]} in [{_fmt(self.min)}, {_fmt(self.max)}]"

    def help(self) -> str:
        return f"{self.allowed()}, default {_fmt(self.default)}: {self.doc}"


@dataclass(frozen=True)
class Generator:
    """A procedural heightfield.

    ``function(resolution, seed, **params)`` returns ``(resolution, resolution) float32``
    depth in [0, 1]; it expects validated parameters (call the generator itself, or
    :func:`validate_params` first). ``random`` says whether ``seed`` matters.
    """

    name: str
    doc: str
    params: dict[str, Param]
    function: Callable[..., np.ndarray] = field(repr=False)
    random: bool = False

    def __call__(self, resolution: int, seed: int = 0, **params: Any) -> np.ndarray:
        """Validate ``params`` (defaults filled) and make the map."""
        resolution = _check_resolution(resolution, f"generator '{self.name}'")
        seed = _check_seed(seed, f"generator '{self.name}'")
        values = validate_params(self.name, params, where=f"generator '{self.name}'")
        depth = self.function(resolution, seed, **values)
        return validate_depth(depth, f"generator '{self.name}'")

    def help(self) -> str:
        """The generator's documentation with one line per parameter."""
        lines = [f"{self.name}: {self.doc}"]
        lines += [f"  {key}: {p.help()}" for key, p in self.params.items()]
        return "\n".join(lines)

    def describe(self, params: Mapping[str, Any] | None = None, seed: int = 0) -> str:
        """``'bricks(rows=8, columns=4, ...) seed 0'`` with all parameters, defaults filled."""
        values = validate_params(self.name, dict(params or {}), where=f"generator '{self.name}'")
        text = f"{self.name}(" + ", ".join(f"{k}={_fmt(v)}" for k, v in values.items()) + ")"
        return text + (f" seed {seed}" if self.random else "")


GENERATORS: dict[str, Generator] = {}
"""Every procedural generator, by name."""


def _fmt(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def _register(name: str, doc: str, random: bool = False, **params: Param):
    def wrap(function: Callable[..., np.ndarray]) -> Callable[..., np.ndarray]:
        GENERATORS[name] = Generator(name, doc, dict(params), function, random)
        return function

    return wrap


def _suggest(word: str, choices: list[str] | tuple[str, ...]) -> str:
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.5)
    hint = f"; did you mean '{close[0]}'?" if close else ""
    return hint + f" (valid: {', '.join(choices) or 'none'})"


def _coerce(key: str, value: Any, param: Param) -> tuple[Any, str | None]:
    """(value converted to the param's kind, None) or (None, what is wrong)."""
    shown = f"{key} = {value!r}"
    if param.kind is bool:
        if isinstance(value, bool | np.bool_):
            return bool(value), None
        return None, f"{shown} must be {param.allowed()}, not {type(value).__name__}"
    if isinstance(value, bool | np.bool_):
        return None, f"{shown} must be {param.allowed()}, not a boolean"
    if param.kind is int:
        if not isinstance(value, int | np.integer):
            return None, f"{shown} must be {param.allowed()}, not {type(value).__name__}"
        value = int(value)
    else:
        if not isinstance(value, int | float | np.integer | np.floating):
            return None, f"{shown} must be {param.allowed()}, not {type(value).__name__}"
        value = float(value)
        if not math.isfinite(value):
            return None, f"{shown} must be {param.allowed()}, not {value}"
    if (param.min is not None and value < param.min) or (
        param.max is not None and value > param.max
    ):
        return None, f"{shown} is out of range: must be {param.allowed()}"
    return value, None


def validate_params(generator_name: str, params: Mapping[str, Any] | None, where: str) -> dict:
    """Check ``params`` against the generator's declaration and fill in the defaults.

    ``where`` names their origin for the message (e.g. ``'scenes/bricks.toml
    [heightfield.params]'``). Raises :class:`HeightfieldError` (a ``ValueError``) listing
    every problem: an unknown generator or parameter (with the closest valid name), a
    wrong type (ints are accepted for floats, nothing else is converted), a value out of
    range. Returns ``{name: value}`` in declaration order, values of the declared kind.
    """
    if generator_name not in GENERATORS:
        raise HeightfieldError(
            f"{where}: unknown heightfield generator '{generator_name}'"
            + _suggest(str(generator_name), sorted(GENERATORS))
        )
    declared = GENERATORS[generator_name].params
    params = dict(params or {})
    problems = []
    for key in params:
        if key not in declared:
            problems.append(
                f"generator '{generator_name}' has no parameter '{key}'"
                + _suggest(str(key), list(declared))
            )
    values: dict[str, Any] = {}
    for key, param in declared.items():
        if key not in params:
            values[key] = param.default
            continue
        value, problem = _coerce(key, params[key], param)
        if problem:
            problems.append(f"{generator_name}.{problem}")
        values[key] = value
    if problems:
        raise HeightfieldError(f"{where}: " + "; ".join(problems))
    return values


def _check_resolution(resolution: Any, where: str) -> int:
    if isinstance(resolution, bool) or not isinstance(resolution, int | np.integer):
        raise HeightfieldError(f"{where}: resolution = {resolution!r} must be an integer")
    if not 1 <= resolution <= MAX_SIDE:
        raise HeightfieldError(
            f"{where}: resolution = {resolution} is out of range: must be in [1, {MAX_SIDE}]"
            f" (MAX_SIDE = {MAX_SIDE})"
        )
    return int(resolution)


def _check_seed(seed: Any, where: str) -> int:
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise HeightfieldError(f"{where}: seed = {seed!r} must be a non-negative integer")
    return int(seed)


def validate_depth(depth: np.ndarray, where: str = "heightfield") -> np.ndarray:
    """Check that ``depth`` is a non-empty finite 2-D array in [0, 1]; return it as a
    C-contiguous ``(H, W) float32`` array. Raises :class:`HeightfieldError` naming ``where``."""
    depth = np.asarray(depth)
    if depth.ndim != 2:
        raise HeightfieldError(f"{where}: expected a 2-D depth array, got shape {depth.shape}")
    if depth.size == 0:
        raise HeightfieldError(f"{where}: the depth array is empty (shape {depth.shape})")
    if not np.issubdtype(depth.dtype, np.floating):
        raise HeightfieldError(f"{where}: expected float depth, got dtype {depth.dtype}")
    depth = np.ascontiguousarray(depth, dtype=np.float32)
    _check_finite(depth, where)
    lo, hi = float(depth.min()), float(depth.max())
    if lo < 0.0 or hi > 1.0:
        raise HeightfieldError(f"{where}: depth spans [{lo:.6g}, {hi:.6g}], outside [0, 1]")
    return depth


def _check_finite(values: np.ndarray, where: str) -> None:
    bad = ~np.isfinite(values)
    if bad.any():
        nan = int(np.isnan(values).sum())
        inf = int(bad.sum()) - nan
        first = tuple(int(x) for x in np.argwhere(bad)[0])
        raise HeightfieldError(
            f"{where}: {nan} NaN and {inf} infinite values (first at index {first})"
        )


# --------------------------------------------------------------------------------------
# Generator helpers
# --------------------------------------------------------------------------------------


def _texel_centers(resolution: int) -> np.ndarray:
    """(resolution,) float64 texel-center coordinates ``(k + 0.5) / resolution``."""
    return (np.arange(resolution, dtype=np.float64) + 0.5) / resolution


def _level_index(resolution: int, levels: int) -> np.ndarray:
    """(resolution,) int64: which of ``levels`` equal bins each texel center falls in,
    ``floor((k + 0.5) / resolution * levels)`` computed exactly in integers."""
    k = np.arange(resolution, dtype=np.int64)
    return ((2 * k + 1) * levels) // (2 * resolution)


def _row_blocks(resolution: int, texels: int = _CHUNK_TEXELS):
    """Yield (i0, i1) row ranges of about ``texels`` texels each."""
    rows = max(1, texels // resolution)
    for i0 in range(0, resolution, rows):
        yield i0, min(resolution, i0 + rows)


def _rounded(t: np.ndarray) -> np.ndarray:
    """Quarter-circle edge profile: 0 at t = 0 (the edge) rising to 1 at t >= 1."""
    t = np.clip(t, 0.0, 1.0)
    return np.sqrt(np.maximum(0.0, 1.0 - (1.0 - t) ** 2))


def _profile(distance: np.ndarray, half_groove: float, rounding: float) -> np.ndarray:
    """Height profile across an edge: 0 inside the groove (distance < half_groove), then a
    quarter-circle rounding of width ``rounding`` up to 1 (a vertical wall if 0)."""
    if rounding <= 0.0:
        return (distance >= half_groove).astype(np.float64)
    shoulder = _rounded((distance - half_groove) / rounding)
    return np.where(distance < half_groove, 0.0, shoulder)


def _finish(depth: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(np.clip(depth, 0.0, 1.0), dtype=np.float32)


# splitmix64-style integer hash for lattice noise: no tables, any lattice coordinate.
_M1 = np.uint64(0x9E3779B97F4A7C15)
_M2 = np.uint64(0xC2B2AE3D27D4EB4F)
_M3 = np.uint64(0xBF58476D1CE4E5B9)
_M4 = np.uint64(0x94D049BB133111EB)


def _hash01(ix: np.ndarray, iy: np.ndarray, salt: int) -> np.ndarray:
    """float64 in [0, 1), a deterministic hash of int64 lattice coordinates and ``salt``."""
    h = (ix.astype(np.int64).view(np.uint64) * _M1) ^ (iy.astype(np.int64).view(np.uint64) * _M2)
    h ^= np.uint64(salt & 0xFFFFFFFFFFFFFFFF)
    h ^= h >> np.uint64(30)
    h *= _M3
    h ^= h >> np.uint64(27)
    h *= _M4
    h ^= h >> np.uint64(31)
    return (h >> np.uint64(11)).astype(np.float64) * (1.0 / (1 << 53))


def _fade(t: np.ndarray) -> np.ndarray:
    return t * t * t * (t * (t * 6.0 - 15.0) + 10.0)


def _lattice_noise(xs: np.ndarray, ys: np.ndarray, salt: int, gradient: bool) -> np.ndarray:
    """(len(ys), len(xs)) lattice noise on the grid of points ``(xs[j], ys[i])``: value noise
    in [0, 1) or gradient (Perlin) noise in about [-0.7071, 0.7071], quintic fade.

    The grid is axis-aligned, so corners are hashed once per distinct lattice coordinate
    (a small table) and gathered by outer indexing.
    """
    x0, y0 = np.floor(xs), np.floor(ys)
    fx, fy = (xs - x0)[None, :], (ys - y0)[:, None]
    ix, iy = x0.astype(np.int64), y0.astype(np.int64)
    lx, ly = np.unique(np.concatenate([ix, ix + 1])), np.unique(np.concatenate([iy, iy + 1]))
    table = _hash01(lx[None, :], ly[:, None], salt)  # (len(ly), len(lx))
    jx0, jx1 = np.searchsorted(lx, ix), np.searchsorted(lx, ix + 1)
    jy0, jy1 = np.searchsorted(ly, iy), np.searchsorted(ly, iy + 1)
    if gradient:
        angle = 2.0 * np.pi * table
        gx, gy = np.cos(angle), np.sin(angle)

        def corner(jy: np.ndarray, jx: np.ndarray, dx: int, dy: int) -> np.ndarray:
            index = np.ix_(jy, jx)
            return gx[index] * (fx - dx) + gy[index] * (fy - dy)
    else:

        def corner(jy: np.ndarray, jx: np.ndarray, dx: int, dy: int) -> np.ndarray:
            return table[np.ix_(jy, jx)]

    sx, sy = _fade(fx), _fade(fy)
    c00, c01 = corner(jy0, jx0, 0, 0), corner(jy0, jx1, 1, 0)
    c10, c11 = corner(jy1, jx0, 0, 1), corner(jy1, jx1, 1, 1)
    bottom = c00 + sx * (c01 - c00)
    top = c10 + sx * (c11 - c10)
    return bottom + sy * (top - bottom)


# --------------------------------------------------------------------------------------
# The generators
# --------------------------------------------------------------------------------------


@_register(
    "flat",
    "constant depth everywhere (every parallax method must equal plain texturing)",
    depth=Param(0.0, float, 0.0, 1.0, "the constant depth"),
)
def _flat(resolution: int, seed: int, depth: float) -> np.ndarray:
    return np.full((resolution, resolution), depth, dtype=np.float32)


@_register(
    "sine",
    "D = amplitude * (1 + sin(2 pi frequency s + phase)) / 2 along direction s; "
    "crossed multiplies in a perpendicular wave (an egg crate)",
    frequency=Param(4.0, float, 0.0, 1024.0, "cycles across the patch along the direction"),
    amplitude=Param(1.0, float, 0.0, 1.0, "depth range covered, from 0 (crests) down"),
    direction=Param(0.0, float, -360.0, 360.0, "degrees from +u; 0 = waves vary along u"),
    phase=Param(0.0, float, -360.0, 360.0, "phase offset in degrees"),
    crossed=Param(False, bool, doc="multiply by the same wave along the perpendicular"),
)
def _sine(
    resolution: int,
    seed: int,
    frequency: float,
    amplitude: float,
    direction: float,
    phase: float,
    crossed: bool,
) -> np.ndarray:
    c = _texel_centers(resolution)
    u, v = c[None, :], c[:, None]
    theta, phi = np.radians(direction), np.radians(phase)
    along = u * np.cos(theta) + v * np.sin(theta)
    wave = 0.5 * (1.0 + np.sin(2.0 * np.pi * frequency * along + phi))
    if crossed:
        across = -u * np.sin(theta) + v * np.cos(theta)
        wave = wave * 0.5 * (1.0 + np.sin(2.0 * np.pi * frequency * across + phi))
    return _finish(amplitude * np.broadcast_to(wave, (resolution, resolution)))


@_register(
    "bricks",
    "running-bond bricks (odd rows shifted by half a brick) with mortar grooves at "
    "mortar_depth, the deepest texels; each brick face sits at a random depth",
    random=True,
    rows=Param(8, int, 1, 1024, "brick courses along v"),
    columns=Param(4, int, 1, 1024, "bricks per course along u"),
    mortar_width=Param(0.015, float, 0.0, 1.0, "mortar groove width in UV units"),
    mortar_depth=Param(1.0, float, 0.0, 1.0, "depth of the mortar grooves"),
    bevel=Param(0.01, float, 0.0, 1.0, "width of the rounded brick edge in UV (0 = sharp)"),
    depth_jitter=Param(
        0.2, float, 0.0, 0.9, "brick faces lie at mortar_depth * depth_jitter * U[0, 1)"
    ),
)
def _bricks(
    resolution: int,
    seed: int,
    rows: int,
    columns: int,
    mortar_width: float,
    mortar_depth: float,
    bevel: float,
    depth_jitter: float,
) -> np.ndarray:
    c = _texel_centers(resolution)
    row = _level_index(resolution, rows)[:, None]  # (R, 1)
    fv = (c * rows)[:, None] - row
    shifted = c[None, :] * columns + 0.5 * (row % 2)  # (R, R)
    column = np.floor(shifted).astype(np.int64)
    fu = shifted - column
    edge = np.minimum(
        np.minimum(fu, 1.0 - fu) / columns,
        np.broadcast_to(np.minimum(fv, 1.0 - fv) / rows, fu.shape),
    )
    faces = np.random.default_rng(seed).random((rows, columns + 1))
    face = mortar_depth * depth_jitter * faces[np.broadcast_to(row, column.shape), column]
    height = _profile(edge, 0.5 * mortar_width, bevel)
    return _finish(mortar_depth + (face - mortar_depth) * height)


@_register(
    "cobblestones",
    "Voronoi stones on a jittered grid (tileable) with rounded tops, grooves at "
    "groove_depth between them, and a random depth per stone",
    random=True,
    cells=Param(8, int, 1, 512, "stones per side (one feature point per grid cell)"),
    jitter=Param(0.9, float, 0.0, 1.0, "how far points stray from cell centers (0 = grid)"),
    gap=Param(0.06, float, 0.0, 1.0, "groove width, in cell sizes"),
    roundness=Param(0.35, float, 0.0, 1.0, "width of the rounded shoulder, in cell sizes"),
    groove_depth=Param(1.0, float, 0.0, 1.0, "depth of the grooves"),
    depth_jitter=Param(
        0.2, float, 0.0, 0.9, "stone tops lie at groove_depth * depth_jitter * U[0, 1)"
    ),
)
def _cobblestones(
    resolution: int,
    seed: int,
    cells: int,
    jitter: float,
    gap: float,
    roundness: float,
    groove_depth: float,
    depth_jitter: float,
) -> np.ndarray:
    rng = np.random.default_rng(seed)
    points = 0.5 + jitter * (rng.random((cells, cells, 2)) - 0.5)  # offset inside cell
    tops = groove_depth * depth_jitter * rng.random((cells, cells))
    grid = _texel_centers(resolution) * cells
    cell = np.floor(grid).astype(np.int64)
    local = (grid - cell).astype(np.float32)  # position inside the texel's own cell
    # Feature points of the 5 x 5 cells around each texel's cell, relative to that cell.
    offsets = [(dx, dy) for dy in range(-2, 3) for dx in range(-2, 3)]
    out = np.empty((resolution, resolution), dtype=np.float32)
    for i0, i1 in _row_blocks(resolution, _CHUNK_TEXELS // 4):
        fx, fy = local[None, :], local[i0:i1, None]
        cx, cy = cell, cell[i0:i1]
        px = np.empty((len(offsets), i1 - i0, resolution), dtype=np.float32)
        py = np.empty_like(px)
        for k, (dx, dy) in enumerate(offsets):
            index = np.ix_((cy + dy) % cells, (cx + dx) % cells)
            px[k] = dx + points[..., 0][index] - fx
            py[k] = dy + points[..., 1][index] - fy
        d2 = px * px + py * py  # squared distance from the texel to each point
        nearest = np.argmin(d2, axis=0)[None]  # F1: the stone the texel belongs to
        best = np.take_along_axis(d2, nearest, axis=0)
        ax = np.take_along_axis(px, nearest, axis=0)
        ay = np.take_along_axis(py, nearest, axis=0)
        # Distance to the bisector of (a, b) = (|x - b|^2 - |x - a|^2) / (2 |b - a|); the
        # stone's border is the nearest bisector. b = a gives 0 / 0 = NaN, ignored by nanmin.
        with np.errstate(invalid="ignore", divide="ignore"):
            dist = 0.5 * (d2 - best) / np.sqrt((px - ax) ** 2 + (py - ay) ** 2)
        edge = np.nanmin(dist, axis=0).astype(np.float64)
        k = nearest[0]
        ox = np.asarray([o[0] for o in offsets])[k]
        oy = np.asarray([o[1] for o in offsets])[k]
        top = tops[(cy[:, None] + oy) % cells, (cx[None, :] + ox) % cells]
        height = _profile(edge, 0.5 * gap, roundness)
        out[i0:i1] = groove_depth + (top - groove_depth) * height
    return _finish(out)


@_register(
    "stairs",
    "steps discontinuous levels along u, from start_depth at u = 0 to end_depth at u = 1",
    steps=Param(8, int, 1, MAX_SIDE, "number of levels (each spans 1/steps of u)"),
    start_depth=Param(0.0, float, 0.0, 1.0, "depth of the first step (at u = 0)"),
    end_depth=Param(1.0, float, 0.0, 1.0, "depth of the last step (at u = 1)"),
)
def _stairs(
    resolution: int, seed: int, steps: int, start_depth: float, end_depth: float
) -> np.ndarray:
    level = _level_index(resolution, steps).astype(np.float64)
    fraction = level / (steps - 1) if steps > 1 else np.zeros_like(level)
    row = start_depth + (end_depth - start_depth) * fraction
    return _finish(np.broadcast_to(row[None, :], (resolution, resolution)))


@_register(
    "spikes",
    "isolated one-texel spikes (no two touch, even at a corner) rising from a flat base "
    "at base_depth; at most ceil(R/2)^2 fit, more are clamped",
    random=True,
    count=Param(16, int, 0, MAX_SIDE * MAX_SIDE, "number of spikes"),
    base_depth=Param(1.0, float, 0.0, 1.0, "depth of the base"),
    spike_height=Param(1.0, float, 0.0, 1.0, "rise above the base (tip depth clipped at 0)"),
)
def _spikes(
    resolution: int, seed: int, count: int, base_depth: float, spike_height: float
) -> np.ndarray:
    out = np.full((resolution, resolution), base_depth, dtype=np.float32)
    side = (resolution + 1) // 2  # candidate sites on the even lattice: never adjacent
    count = min(count, side * side)
    if count:
        sites = np.random.default_rng(seed).choice(side * side, size=count, replace=False)
        out[2 * (sites // side), 2 * (sites % side)] = max(0.0, base_depth - spike_height)
    return out


@_register(
    "fbm",
    "fractal Brownian motion: octaves of lattice noise, each lacunarity times the "
    "frequency and gain times the amplitude of the one before",
    random=True,
    octaves=Param(6, int, 1, 16, "number of noise octaves"),
    frequency=Param(4.0, float, 0.0, 4096.0, "lattice cells across the patch, first octave"),
    lacunarity=Param(2.0, float, 1.0, 4.0, "frequency ratio between octaves"),
    gain=Param(0.5, float, 0.0, 1.0, "amplitude ratio between octaves"),
    gradient=Param(True, bool, doc="gradient (Perlin) noise; false = value noise"),
    normalize=Param(True, bool, doc="rescale the result's min..max to exactly 0..1"),
)
def _fbm(
    resolution: int,
    seed: int,
    octaves: int,
    frequency: float,
    lacunarity: float,
    gain: float,
    gradient: bool,
    normalize: bool,
) -> np.ndarray:
    rng = np.random.default_rng(seed)
    offsets = rng.random((octaves, 2)) * 1024.0  # decorrelate the octaves' lattices
    salts = rng.integers(0, 2**63, size=octaves)
    amplitudes = gain ** np.arange(octaves, dtype=np.float64)
    total = float(amplitudes.sum()) or 1.0
    c = _texel_centers(resolution)
    out = np.empty((resolution, resolution), dtype=np.float64)
    for i0, i1 in _row_blocks(resolution):
        acc = np.zeros((i1 - i0, resolution))
        for octave in range(octaves):
            f = frequency * lacunarity**octave
            xs, ys = c * f + offsets[octave, 0], c[i0:i1] * f + offsets[octave, 1]
            acc += amplitudes[octave] * _lattice_noise(xs, ys, int(salts[octave]), gradient)
        out[i0:i1] = acc / total
    if gradient:  # about [-sqrt(1/2), sqrt(1/2)] to [0, 1]; value noise is in [0, 1)
        out = 0.5 + out / (2.0 * math.sqrt(0.5))
    if normalize:
        lo, hi = float(out.min()), float(out.max())
        if hi > lo:
            out = (out - lo) / (hi - lo)
    return _finish(out)


@_register(
    "step_edge",
    "a single straight step: depth 0 for u < edge, depth low for u >= edge",
    edge=Param(0.5, float, 0.0, 1.0, "u of the step"),
    low=Param(1.0, float, 0.0, 1.0, "depth beyond the step"),
)
def _step_edge(resolution: int, seed: int, edge: float, low: float) -> np.ndarray:
    row = np.where(_texel_centers(resolution) < edge, 0.0, low)
    return _finish(np.broadcast_to(row[None, :], (resolution, resolution)))


# --------------------------------------------------------------------------------------
# Files
# --------------------------------------------------------------------------------------

_LUMA = (0.2126, 0.7152, 0.0722)  # Rec. 709


def _luminance(rgb: np.ndarray) -> np.ndarray:
    """(H, W) from (H, W, 3): the channel itself when R = G = B, else Rec. 709 luma."""
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    if np.array_equal(r, g) and np.array_equal(g, b):
        return r
    return _LUMA[0] * r + _LUMA[1] * g + _LUMA[2] * b


def _check_size(path: Path, width: int, height: int) -> None:
    if width > MAX_SIDE or height > MAX_SIDE:
        raise HeightfieldError(
            f"{path}: image is {width} x {height} pixels; the largest side allowed is "
            f"MAX_SIDE = {MAX_SIDE}"
        )


def _scale_integers(pixels: np.ndarray, path: Path) -> np.ndarray:
    """Integer pixels to float64 in [0, 1] by their bit depth; floats as they are."""
    if pixels.dtype == np.bool_:
        return pixels.astype(np.float64)
    if pixels.dtype == np.uint8:
        return pixels.astype(np.float64) / 255.0
    if pixels.dtype == np.uint16:
        return pixels.astype(np.float64) / 65535.0
    if np.issubdtype(pixels.dtype, np.floating):
        return pixels.astype(np.float64)
    raise HeightfieldError(
        f"{path}: unsupported pixel type {pixels.dtype} (use 8- or 16-bit unsigned or float; "
        "an elevation model in data units: give heightfield.texel_size, docs/own_maps.md)"
    )


def _as_float(pixels: np.ndarray, path: Path) -> np.ndarray:
    """Integer or float pixels as float64, as stored (an elevation model's data units)."""
    if pixels.dtype == np.bool_ or np.issubdtype(pixels.dtype, np.integer) or np.issubdtype(
            pixels.dtype, np.floating):
        return pixels.astype(np.float64)
    raise HeightfieldError(f"{path}: unsupported pixel type {pixels.dtype} (expected integers "
                           "or floats)")


TIFF_SUFFIXES = (".tif", ".tiff")


def _read_tiff(path: Path) -> np.ndarray:
    """The first image of a TIFF (8/16/32-bit integer or float, as stored; a GeoTIFF's
    overviews, later pages, are not read): (H, W) or (H, W, C), top row first."""
    import tifffile

    try:
        with tifffile.TiffFile(path) as tif:
            page = tif.pages[0]
            _check_size(path, int(page.imagewidth), int(page.imagelength))
            frames = sum(1 for p in tif.pages if not getattr(p, "is_reduced", False))
            if frames != 1:
                raise HeightfieldError(f"{path}: has {frames} frames; expected a single image")
            pixels = np.asarray(page.asarray())
            samples = int(page.samplesperpixel)
    except HeightfieldError:
        raise
    except Exception as exc:  # noqa: BLE001 - any decoder failure is a bad file
        raise HeightfieldError(f"{path}: not a readable TIFF ({exc})") from exc
    if pixels.ndim == 3 and samples > 1 and pixels.shape[0] == samples \
            and pixels.shape[-1] != samples:
        pixels = np.moveaxis(pixels, 0, -1)  # planar samples: (C, H, W)
    return pixels


def _png_is_16bit_color(path: Path) -> bool:
    """Pillow reduces 16-bit RGB(A) and gray+alpha PNGs to 8 bits; detect them by IHDR."""
    with open(path, "rb") as f:
        head = f.read(26)
    return (
        len(head) == 26
        and head[:8] == b"\x89PNG\r\n\x1a\n"
        and head[12:16] == b"IHDR"
        and head[24] == 16
        and head[25] in (2, 4, 6)
    )


def _read_raster(path: Path) -> np.ndarray:
    """Pixels of a PNG/TIFF/JPEG... as stored: (H, W) or (H, W, C), top row first."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as image:
            width, height = image.size
            frames = getattr(image, "n_frames", 1)
    except UnidentifiedImageError as exc:
        raise HeightfieldError(
            f"{path}: not a readable image (supported: .png, .exr, .npy and what Pillow reads)"
        ) from exc
    except Exception as exc:  # noqa: BLE001 - any decoder failure is a bad file
        raise HeightfieldError(f"{path}: not a readable image ({exc})") from exc
    _check_size(path, width, height)
    if frames != 1:
        raise HeightfieldError(f"{path}: has {frames} frames; expected a single image")
    try:
        if _png_is_16bit_color(path):
            import mitsuba as mi  # libpng keeps all 16 bits of each channel

            pixels = np.array(mi.Bitmap(str(path)))
        else:
            import imageio.v3 as iio

            pixels = np.asarray(iio.imread(path, extension=path.suffix or ".png"))
    except Exception as exc:  # noqa: BLE001
        raise HeightfieldError(f"{path}: not a readable image ({exc})") from exc
    return pixels


@contextlib.contextmanager
def _output_kept() -> Iterator[Callable[[], str]]:
    """Catch what C code writes to file descriptors 1 and 2 meanwhile (OpenEXR prints its
    own warnings there, to stdout and to stderr: lines no pom-study error would explain);
    yields a function that returns it, so that one pom-study line says what went wrong."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = {fd: os.dup(fd) for fd in (1, 2)}
    said = io.StringIO()  # the bindings print through Python's sys.stdout, the library to fds

    def text() -> str:
        kept.seek(0)
        return said.getvalue() + kept.read().decode(errors="replace")

    with tempfile.TemporaryFile() as kept, contextlib.redirect_stdout(said), \
            contextlib.redirect_stderr(said):
        for fd in saved:
            os.dup2(kept.fileno(), fd)
        try:
            yield text
        finally:
            for fd, copy in saved.items():
                os.dup2(copy, fd)
                os.close(copy)


def open_exr(path: Path, **options: Any):
    """``OpenEXR.File(path, **options)`` with OpenEXR's own output held back: on a
    failure they become the message of the :class:`ValueError` raised (a truncated file:
    "... found corrupt leader ..."), on success they are passed on to stderr. Callers name
    the file and what it was for."""
    import OpenEXR

    with _output_kept() as said:
        try:
            f = OpenEXR.File(str(path), **options)
            if not options.get("header_only"):
                f.channels()  # the pixels are read here: a truncated file fails here
        except Exception as exc:  # noqa: BLE001 - any decoder failure is a bad file
            text = " ".join(said().replace("Warning: ", "").split()) or str(exc)
            raise ValueError(text) from exc
        printed = said()
    if printed:
        sys.stderr.write(printed)
    return f


def _read_exr_channels(path: Path) -> dict[str, np.ndarray]:
    """{name: (H, W) pixels} of an EXR, top row first, after a header-only size check."""
    try:
        header = open_exr(path, header_only=True).header()
        (xmin, ymin), (xmax, ymax) = header["dataWindow"]
        _check_size(path, int(xmax - xmin + 1), int(ymax - ymin + 1))
        channels = open_exr(path, separate_channels=True).channels()
        return {name: np.asarray(ch.pixels) for name, ch in channels.items()}
    except HeightfieldError:
        raise
    except Exception as exc:  # noqa: BLE001
        raise HeightfieldError(f"{path}: not a readable EXR ({exc})") from exc


def _exr_gray(path: Path, scale: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    channels = {k: scale(v) for k, v in _read_exr_channels(path).items()}
    if "Y" in channels:
        plane = channels["Y"]
    elif all(c in channels for c in "RGB"):
        plane = _luminance(np.stack([channels[c] for c in "RGB"], axis=-1))
    elif "R" in channels:
        plane = channels["R"]
    elif len(channels) == 1:
        plane = next(iter(channels.values()))
    else:
        raise HeightfieldError(
            f"{path}: no 'Y' or 'R' channel and more than one channel ({', '.join(channels)})"
        )
    return plane


def _read_npy(path: Path) -> np.ndarray:
    """The array of a .npy file, shape checked before the data is read."""
    try:
        array = np.load(path, mmap_mode="r", allow_pickle=False)
    except Exception as exc:  # noqa: BLE001
        raise HeightfieldError(f"{path}: not a readable .npy file ({exc})") from exc
    if not isinstance(array, np.ndarray):
        raise HeightfieldError(f"{path}: not a single array")
    if array.ndim >= 2:
        _check_size(path, array.shape[1], array.shape[0])
    return array


def _gray(pixels: np.ndarray, path: Path) -> np.ndarray:
    """(H, W) from (H, W), (H, W, 1), gray + alpha, RGB or RGBA pixels."""
    if pixels.ndim == 3 and pixels.shape[-1] in (1, 2):
        return pixels[..., 0]
    if pixels.ndim == 3 and pixels.shape[-1] in (3, 4):
        return _luminance(pixels[..., :3])
    return pixels


def _to_unit_range(values: np.ndarray, path: Path, normalize: bool) -> np.ndarray:
    _check_finite(values, str(path))
    lo, hi = float(values.min()), float(values.max())
    if normalize:
        return (values - lo) / (hi - lo) if hi > lo else np.zeros_like(values)
    if lo < -_RANGE_SLACK or hi > 1.0 + _RANGE_SLACK:
        raise HeightfieldError(
            f"{path}: values span [{lo:.6g}, {hi:.6g}], outside [0, 1]; rescale the file "
            "or load it with normalize=True (min..max -> 0..1)"
        )
    return np.clip(values, 0.0, 1.0)


def _read_plane(path: Path, raw: bool = False) -> np.ndarray:
    """The ``(H, W)`` values of a depth-map file, row 0 at v = 0 (image files flipped, NPY
    as it is), not range-checked: NaN and values outside [0, 1] are the caller's. ``raw``:
    integers as stored (an elevation model's data units), else scaled by their bit depth
    (:func:`_scale_integers`). A missing, unreadable, empty or non-2-D file is refused."""
    if not path.is_file():
        what = "is a directory, not" if path.is_dir() else "no such"
        raise HeightfieldError(f"{path}: {what} heightfield file")

    def scale(pixels: np.ndarray) -> np.ndarray:
        return _as_float(pixels, path) if raw else _scale_integers(pixels, path)

    suffix = path.suffix.lower()
    if suffix == ".npy":
        array = _read_npy(path)
        if array.size == 0:
            raise HeightfieldError(f"{path}: the array is empty (shape {array.shape})")
        if array.ndim != 2:
            raise HeightfieldError(f"{path}: expected a 2-D depth array, got shape {array.shape}")
        return scale(np.asarray(array))
    if suffix == ".exr":
        values = np.flipud(_exr_gray(path, scale))
    else:
        pixels = _read_tiff(path) if suffix in TIFF_SUFFIXES else _read_raster(path)
        values = np.flipud(_gray(scale(pixels), path))
    if values.size == 0:
        raise HeightfieldError(f"{path}: the image is empty (shape {values.shape})")
    if values.ndim != 2:
        raise HeightfieldError(f"{path}: expected a 2-D image, got shape {values.shape}")
    return values


def load_image(path: str | Path, invert: bool = False, normalize: bool = False) -> np.ndarray:
    """Load a depth map from a PNG (8/16 bit), TIFF, EXR or NPY file; ``(H, W) float32`` in
    [0, 1].

    Image files are flipped so that row 0 is v = 0; NPY arrays are taken as they are.
    ``invert=True`` reads a height map (D = 1 - h); ``normalize=True`` rescales the
    file's min..max to 0..1 first. Raises :class:`HeightfieldError` naming the file for a
    missing, unreadable, empty, non-2-D, non-finite, out-of-range or too large
    (side > :data:`MAX_SIDE`) file. Nodata texels and elevation models: :func:`load_map`.
    """
    path = Path(path)
    values = _to_unit_range(_read_plane(path), path, normalize)
    if invert:
        values = 1.0 - values
    return np.ascontiguousarray(values, dtype=np.float32)


def load_map(path: str | Path, nodata: float | None = None, nodata_fill: str = "refuse",
             elevation: bool = False, normalize: bool = False) -> np.ndarray:
    """A depth map file with nodata texels and, for an elevation model, heights in data
    units: ``(H, W) float32`` depth in [0, 1], row 0 at v = 0.

    Texels that are NaN or equal ``nodata`` are filled by ``nodata_fill``
    (:func:`fill_nodata`). ``elevation``: the values are *heights* (high = top) as stored,
    integers unscaled; their min..max becomes depth 1..0 (a constant map: depth 0).
    Otherwise the values are read as by :func:`load_image` (depth, ``normalize``)."""
    path = Path(path)
    values = fill_nodata(_read_plane(path, raw=elevation), nodata, nodata_fill, str(path))
    if not elevation:
        values = _to_unit_range(values, path, normalize)
        return np.ascontiguousarray(values, dtype=np.float32)
    _check_finite(values, str(path))
    lo, hi = float(values.min()), float(values.max())
    height = (values - lo) / (hi - lo) if hi > lo else np.ones_like(values)
    return _finish(1.0 - height)


def elevation_extent(path: str | Path,
                     nodata: float | None = None) -> tuple[tuple[int, int], float, float]:
    """``((H, W), lo, hi)`` of an elevation model's file: its native shape and the least and
    greatest of its valid heights (not NaN, not ``nodata``), in data units as stored. Refused
    (:class:`HeightfieldError`, with the count) when every texel is nodata."""
    path = Path(path)
    values = _read_plane(path, raw=True)
    mask = _nodata_mask(values, nodata)
    if mask.all():
        raise HeightfieldError(_all_nodata(path, values, mask, nodata))
    valid = values[~mask]
    _check_finite(valid, str(path))
    return (int(values.shape[0]), int(values.shape[1])), float(valid.min()), float(valid.max())


NODATA_FILLS = ("nearest", "refuse")
"""How nodata texels are handled: each takes the value of the nearest valid texel (Euclidean
distance in texels; the first found on a tie), or the map is refused with their count."""


def _nodata_mask(values: np.ndarray, nodata: float | None) -> np.ndarray:
    mask = np.isnan(values)
    if nodata is not None:
        mask |= values == nodata
    return mask


def _nodata_words(values: np.ndarray, mask: np.ndarray, nodata: float | None) -> str:
    """``'3 of 16 texels are nodata (2 NaN, 1 equal to nodata = -9999; first at index
    (1, 2))'``."""
    nan = int(np.isnan(values).sum())
    parts = [f"{nan} NaN"] if nan or nodata is None else []
    if nodata is not None:
        parts.append(f"{int(mask.sum()) - nan} equal to nodata = {nodata:g}")
    first = tuple(int(x) for x in np.argwhere(mask)[0])
    return (f"{int(mask.sum())} of {mask.size} texels are nodata ({', '.join(parts)}; first "
            f"at index {first})")


def _all_nodata(path: Path | str, values: np.ndarray, mask: np.ndarray,
                nodata: float | None) -> str:
    return (f"{path}: {_nodata_words(values, mask, nodata)}: every texel is nodata, there is "
            "nothing to fill them from")


def fill_nodata(values: np.ndarray, nodata: float | None, fill: str, where: str) -> np.ndarray:
    """``values`` (H, W) float with its nodata texels (NaN, or equal to ``nodata``) filled
    by ``fill`` (:data:`NODATA_FILLS`): ``"nearest"`` gives each the value of the nearest
    valid texel; ``"refuse"`` raises :class:`HeightfieldError` with their count, as does a
    map with no valid texel. Returned unchanged where there are none."""
    if fill not in NODATA_FILLS:
        raise HeightfieldError(f"{where}: nodata_fill = {fill!r}: expected one of "
                               f"{', '.join(NODATA_FILLS)}")
    mask = _nodata_mask(values, nodata)
    if not mask.any():
        return values
    if mask.all():
        raise HeightfieldError(_all_nodata(where, values, mask, nodata))
    if fill == "refuse":
        raise HeightfieldError(f"{where}: {_nodata_words(values, mask, nodata)}; "
                               'nodata_fill = "refuse" ("nearest" fills each from the nearest '
                               "valid texel)")
    from scipy import ndimage

    nearest = ndimage.distance_transform_edt(mask, return_distances=False, return_indices=True)
    return values[tuple(nearest)]


def save_image(path: str | Path, depth: np.ndarray, bits: int = 8, invert: bool = False) -> Path:
    """Write ``depth`` ((H, W) in [0, 1]) so that :func:`load_image` reads it back.

    ``.png``: ``bits`` 8 or 16, values rounded to k / 255 or k / 65535, flipped (top row of
    the file = last array row). ``.exr``: float32 channel ``Y``, flipped. ``.npy``: the
    exact float32 array, not flipped. ``invert=True`` stores height (1 - depth). The write
    is atomic. Returns the path.
    """
    from study.core.cache import atomic_path

    path = Path(path)
    values = validate_depth(depth, str(path))
    if invert:
        values = np.float32(1.0) - values
    suffix = path.suffix.lower()
    with atomic_path(path) as tmp:
        if suffix == ".npy":
            with open(tmp, "wb") as f:
                np.save(f, values)
        elif suffix == ".exr":
            import OpenEXR

            header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
            plane = np.ascontiguousarray(np.flipud(values))
            OpenEXR.File(header, {"Y": plane}).write(str(tmp))
        elif suffix == ".png":
            import imageio.v3 as iio

            if bits not in (8, 16):
                raise HeightfieldError(f"{path}: bits = {bits!r} must be 8 or 16")
            dtype, top = (np.uint8, 255.0) if bits == 8 else (np.uint16, 65535.0)
            quantized = np.rint(np.flipud(values).astype(np.float64) * top).astype(dtype)
            iio.imwrite(tmp, quantized, extension=".png")
        else:
            raise HeightfieldError(f"{path}: cannot save '{path.suffix}' (use .png, .exr, .npy)")
    return path


# --------------------------------------------------------------------------------------
# Photographed textures (shipped inside scikit-image)
# --------------------------------------------------------------------------------------


def _check_texture(name: str, where: str) -> None:
    if name not in TEXTURES:
        raise HeightfieldError(f"{where}: unknown texture '{name}'" + _suggest(name, TEXTURES))


def _texture_pixels(name: str) -> np.ndarray:
    """(512, 512) uint8 brightness of a scikit-image texture, flipped: row 0 at v = 0."""
    _check_texture(name, "texture")
    import skimage.data

    try:
        pixels = np.asarray(getattr(skimage.data, name)())
    except Exception as exc:  # noqa: BLE001 - e.g. a build that would need a download
        raise HeightfieldError(f"texture '{name}': scikit-image cannot load it ({exc})") from exc
    if pixels.ndim == 3:
        pixels = _gray(pixels, Path(name))
    return np.flipud(pixels)


def load_texture(name: str, resolution: int | None = None, normalize: bool = True) -> np.ndarray:
    """Depth from a photographed texture (``brick``, ``gravel``, ``grass``):
    brightness is height, so D = 1 - brightness; ``normalize`` rescales to the full
    [0, 1] range (after resizing). ``(R, R)`` when ``resolution`` is given (anti-aliased
    resize), else the native 512 x 512; float32."""
    height = _texture_pixels(name).astype(np.float64) / 255.0
    if resolution is not None:
        height = _resize(height, _check_resolution(resolution, f"texture '{name}'"))
    if normalize:
        lo, hi = float(height.min()), float(height.max())
        if hi > lo:
            height = (height - lo) / (hi - lo)
    return _finish(1.0 - height)


# --------------------------------------------------------------------------------------
# One entry point
# --------------------------------------------------------------------------------------


def resized_shape(shape: tuple[int, ...], resolution: int) -> tuple[int, int]:
    """(H', W'): a map of ``shape`` (H, W, ...) resized so that its long side is
    ``resolution``, the aspect kept: the short side is ``round(short * resolution / long)``,
    at least 1 (a square map: (R, R))."""
    h, w = int(shape[0]), int(shape[1])
    long = max(h, w)
    return (max(1, round(h * resolution / long)), max(1, round(w * resolution / long)))


def _resize(values: np.ndarray, resolution: int) -> np.ndarray:
    """Bilinear resize to a long side of ``resolution`` with the aspect kept
    (:func:`resized_shape`; (R, R[, C]) for a square input), Gaussian anti-aliased when
    shrinking."""
    from skimage.transform import resize

    shape = resized_shape(values.shape, resolution) + values.shape[2:]
    if values.shape == shape:
        return values
    shrinking = resolution < max(values.shape[:2])
    return resize(values, shape, order=1, mode="edge", anti_aliasing=shrinking, preserve_range=True)


def resample(depth: np.ndarray, resolution: int) -> np.ndarray:
    """``depth`` (H, W) resized to a long side of ``resolution``, float32, its aspect kept
    (:func:`resized_shape`: ``(resolution, resolution)`` for a square map; bilinear,
    anti-aliased when shrinking); returned unchanged (as float32) when it already has that
    shape."""
    depth = validate_depth(depth, "resample")
    return _finish(_resize(depth, _check_resolution(resolution, "resample")))


def _one_source(where: str, **sources: Any) -> str:
    given = [name for name, value in sources.items() if value is not None]
    if len(given) != 1:
        names = ", ".join(sources)
        found = ", ".join(given) or "none"
        raise HeightfieldError(f"{where}: give exactly one of {names} (got {found})")
    return given[0]


def _resolve(file: str | Path, base_dir: str | Path | None) -> Path:
    path = Path(file)
    return path if path.is_absolute() or base_dir is None else Path(base_dir) / path


def make_heightfield(
    generator: str | None = None,
    file: str | Path | None = None,
    texture: str | None = None,
    resolution: int | None = 256,
    seed: int = 0,
    params: Mapping[str, Any] | None = None,
    invert: bool = False,
    base_dir: str | Path | None = None,
    normalize: bool = False,
    nodata: float | None = None,
    nodata_fill: str = "refuse",
    elevation: bool = False,
) -> np.ndarray:
    """The depth map of one source: ``(H, W) float32`` in [0, 1], row 0 at v = 0.

    Exactly one of ``generator`` (a :data:`GENERATORS` name, with ``params`` and
    ``seed``; square, ``(R, R)``), ``file`` (relative to ``base_dir``; see :func:`load_map`:
    ``normalize``, ``nodata``, ``nodata_fill`` and ``elevation`` apply here) or ``texture``
    (one of :data:`TEXTURES`). Files and textures are resampled to a long side of
    ``resolution`` with their aspect kept (:func:`resample`) unless it is None (native
    size). ``invert=True`` returns ``1 - D``. Raises :class:`HeightfieldError` (a
    ``ValueError``).
    """
    where = "heightfield"
    source = _one_source(where, generator=generator, file=file, texture=texture)
    if params and source != "generator":
        raise HeightfieldError(f"{where}: params are only for a generator, not a {source}")
    if resolution is None and source == "generator":
        raise HeightfieldError(f"{where}: a generator needs a resolution")
    if resolution is not None:
        resolution = _check_resolution(resolution, where)
    if source == "generator":
        depth = GENERATORS[_known_generator(generator, where)](
            resolution, seed=seed, **dict(params or {})
        )
    elif source == "file":
        depth = load_map(_resolve(file, base_dir), nodata=nodata, nodata_fill=nodata_fill,
                         elevation=elevation, normalize=normalize)
        if resolution is not None:
            depth = resample(depth, resolution)
    else:
        _check_texture(texture, where)
        depth = load_texture(texture, resolution)
    if invert:
        depth = np.float32(1.0) - depth
    return validate_depth(depth, where)


def _known_generator(name: str, where: str) -> str:
    if name not in GENERATORS:
        raise HeightfieldError(
            f"{where}: unknown heightfield generator '{name}'"
            + _suggest(str(name), sorted(GENERATORS))
        )
    return name


def describe(
    generator: str | None = None,
    file: str | Path | None = None,
    texture: str | None = None,
    resolution: int | None = 256,
    seed: int = 0,
    params: Mapping[str, Any] | None = None,
    invert: bool = False,
    base_dir: str | Path | None = None,
    normalize: bool = False,
) -> str:
    """One line for reports, same arguments as :func:`make_heightfield`, e.g.
    ``'bricks(rows=8, ...) seed 0, 256 x 256'`` or ``'file maps/a.png (height), 256 x 256'``."""
    source = _one_source("heightfield", generator=generator, file=file, texture=texture)
    size = "native size" if resolution is None else f"{resolution} x {resolution}"
    if source == "generator":
        text = GENERATORS[_known_generator(generator, "heightfield")].describe(params, seed)
    elif source == "file":
        notes = [n for n, on in (("height", invert), ("normalized", normalize)) if on]
        text = f"file {file}" + (f" ({', '.join(notes)})" if notes else "")
        return f"{text}, {size}"
    else:
        text = f"texture {texture} (scikit-image photo, brightness = {'depth' if invert else 'height'})"
        return f"{text}, {size}"
    return f"{text}{', inverted' if invert else ''}, {size}"


# --------------------------------------------------------------------------------------
# Albedo
# --------------------------------------------------------------------------------------

CHECKER_DARK = 0.2
CHECKER_LIGHT = 0.8


def srgb_to_linear(values: np.ndarray) -> np.ndarray:
    """The sRGB transfer function inverted, elementwise, for values in [0, 1]."""
    values = np.asarray(values, dtype=np.float64)
    return np.where(values <= 0.04045, values / 12.92, ((values + 0.055) / 1.055) ** 2.4)


def _albedo_file(path: Path) -> np.ndarray:
    """(H, W, 3) float64 linear RGB, flipped; 8/16-bit images are decoded from sRGB."""
    if not path.is_file():
        raise HeightfieldError(f"{path}: no such albedo file")
    suffix = path.suffix.lower()
    if suffix == ".npy":
        pixels, encoded = np.asarray(_read_npy(path)), False
    elif suffix == ".exr":
        channels = _read_exr_channels(path)
        if all(c in channels for c in "RGB"):
            pixels = np.stack([channels[c] for c in "RGB"], axis=-1)
        elif "Y" in channels or len(channels) == 1:
            pixels = channels.get("Y", next(iter(channels.values())))
        else:
            raise HeightfieldError(f"{path}: no R, G, B or Y channels ({', '.join(channels)})")
        pixels, encoded = np.flipud(pixels), False
    else:
        pixels = np.flipud(_read_raster(path))
        encoded = not np.issubdtype(pixels.dtype, np.floating)
    if pixels.size == 0:
        raise HeightfieldError(f"{path}: the image is empty (shape {pixels.shape})")
    if pixels.ndim == 3 and pixels.shape[-1] in (1, 2):
        pixels = pixels[..., 0]
    if pixels.ndim == 2:
        pixels = np.repeat(pixels[..., None], 3, axis=-1)
    if pixels.ndim != 3 or pixels.shape[-1] not in (3, 4):
        raise HeightfieldError(f"{path}: expected a gray or RGB(A) image, got shape {pixels.shape}")
    rgb = _to_unit_range(_scale_integers(pixels[..., :3], path), path, normalize=False)
    return srgb_to_linear(rgb) if encoded else rgb


def make_albedo(
    constant: float | tuple[float, float, float] | None = None,
    checker: int | None = None,
    file: str | Path | None = None,
    texture: str | None = None,
    resolution: int | None = 256,
    base_dir: str | Path | None = None,
) -> np.ndarray:
    """Albedo as ``(R, R, 3) float32`` linear RGB in [0, 1], row 0 at v = 0.

    One of ``checker`` (N squares per side, 0.2 and 0.8 gray; the square at the uv
    origin is dark), ``file`` (relative to ``base_dir``; PNG/JPEG are sRGB and
    converted to linear, EXR/NPY are linear; native size if ``resolution`` is None) or
    ``texture`` (a scikit-image photo, sRGB gray, replicated to RGB). ``constant`` (a
    gray or an RGB triple) is the fallback used when none of them is given, so that a
    scene's default constant may stay set beside another source.
    """
    where = "albedo"
    sources = {"checker": checker, "file": file, "texture": texture}
    if all(v is None for v in sources.values()):
        if constant is None:
            raise HeightfieldError(f"{where}: give one of constant, checker, file, texture")
        source = "constant"
    else:
        source = _one_source(where, **sources)
    if resolution is None and source in ("constant", "checker"):
        raise HeightfieldError(f"{where}: a {source} albedo needs a resolution")
    if resolution is not None:
        resolution = _check_resolution(resolution, where)
    if source == "constant":
        rgb = np.broadcast_to(np.asarray(constant, dtype=np.float64), (3,))
        if not np.all(np.isfinite(rgb)) or rgb.min() < 0.0 or rgb.max() > 1.0:
            raise HeightfieldError(f"{where}: constant = {constant!r} must lie in [0, 1]")
        image = np.broadcast_to(rgb, (resolution, resolution, 3))
    elif source == "checker":
        if (
            isinstance(checker, bool)
            or not isinstance(checker, int | np.integer)
            or not (1 <= checker <= MAX_SIDE)
        ):
            raise HeightfieldError(
                f"{where}: checker = {checker!r} must be an integer in [1, {MAX_SIDE}]"
            )
        index = _level_index(resolution, int(checker))
        odd = (index[:, None] + index[None, :]) % 2 == 1
        gray = np.where(odd, CHECKER_LIGHT, CHECKER_DARK)
        image = np.repeat(gray[..., None], 3, axis=-1)
    elif source == "file":
        image = _albedo_file(_resolve(file, base_dir))
        if resolution is not None:
            image = _resize(image, resolution)
    else:
        _check_texture(texture, where)
        gray = srgb_to_linear(_texture_pixels(texture).astype(np.float64) / 255.0)
        if resolution is not None:
            gray = _resize(gray, resolution)
        image = np.repeat(gray[..., None], 3, axis=-1)
    return np.ascontiguousarray(np.clip(image, 0.0, 1.0), dtype=np.float32)
