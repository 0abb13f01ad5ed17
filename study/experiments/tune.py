"""``pom-study tune``: the cheapest step schedule that meets an error target (docs/tune.md).

For one method (its main parameter: POM's steps, relief's linear steps, quadtree's node
budget), on the tuning settings (scenes x view elevations x azimuths, no light: the targets
are view-ray errors):

1. **Search.** Per setting, the fewest fixed steps whose render meets the target, by
   bisection on [1, :data:`MAX_STEPS`]; every render's metrics are cached under a content
   key, so a rerun renders nothing.
2. **Fit.** Three schedules through those counts (:class:`Schedule`): ``table`` (steps per
   view elevation, interpolated), ``lerp`` (the classic ``mix(max, min, viewTS.z)``) and
   ``texels`` (``clamp(ceil(k * texels along the ray), lo, hi)``, the texels the ray crosses
   being ``depthScale * N / tan(elevation)``).
3. **Verify.** Each schedule is rendered as a method file (:func:`method_file_text`: the base
   method with its step count taken from ``parallaxSteps``) on every tuning setting; where
   one misses, its constants grow and it is rendered again. The cheapest (fewest mean fetches)
   schedule that meets the target everywhere is the answer.
4. **Held out.** The schedules and the engines' defaults (:data:`ENGINES`) are rendered on
   settings the fit never saw: other elevations and azimuths, other scenes, the same scenes at
   a second map resolution.

Every step count is per pixel in the shader: a view's pixels see the patch at elevations
around the view's, so a schedule is checked by rendering it, never by its fitted points.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from study import __version__
from study.core import drive
from study.core.cache import CODE_SOURCES, BadEntry, Cache, write_text_atomic
from study.core.errors import UsageError, as_usage
from study.core.paths import OutputError, check_name, reading

MAX_STEPS = 1024  # the frame's POM_MAX_STEPS: the search's upper end
TUNE_SOURCES = CODE_SOURCES  # a row is one render scored by the core: the core's code
# target keys -> metric columns (docs/metrics.md); all but sil in texels
TARGET_KEYS = {"p95": "uv_err_p95", "p99": "uv_err_p99", "max": "uv_err_max",
               "mean": "uv_err_mean", "sil": "sil_1miou"}
ROW_KEYS = ("uv_err_mean", "uv_err_p95", "uv_err_p99", "uv_err_max", "sil_1miou",
            "fetches_mean", "fetches_p95")
FORMS = ("table", "lerp", "texels")
VERIFY_ROUNDS = 8
GROW = 1.2


# -- targets -----------------------------------------------------------------------------

@dataclass(frozen=True)
class Target:
    """An error target: every (metric column, limit) must hold, ``metric <= limit``."""

    terms: tuple[tuple[str, float], ...]

    def met(self, row: dict[str, Any]) -> bool:
        """Whether a render's metrics meet every term (a metric that is empty, as where the
        two renderers share no pixel, does not)."""
        for column, limit in self.terms:
            v = row.get(column)
            if v is None or not math.isfinite(float(v)) or float(v) > limit:
                return False
        return True

    def label(self) -> str:
        keys = {v: k for k, v in TARGET_KEYS.items()}
        return ",".join(f"{keys[c]}={limit:g}" for c, limit in self.terms)

    def text(self) -> str:
        """``uv_err_p95 <= 0.5 texel``, for pages and headers."""
        return " and ".join(f"{c} <= {limit:g}" + ("" if c == "sil_1miou" else " texel")
                            for c, limit in self.terms)


def parse_target(text: str) -> Target:
    """``"p95=0.5"`` or ``"p95=0.5,sil=0.1"`` (keys: :data:`TARGET_KEYS`; a limit a finite
    number > 0) -> :class:`Target`; anything else is one :class:`UsageError` naming the
    part."""
    terms: list[tuple[str, float]] = []
    known = ", ".join(f"{k}= ({v})" for k, v in TARGET_KEYS.items())
    for part in [p.strip() for p in str(text).split(",")]:
        if "=" not in part:
            raise UsageError(f"--target {text!r}: {part!r} is not KEY=LIMIT; keys: {known}")
        key, value = (s.strip() for s in part.split("=", 1))
        if key not in TARGET_KEYS:
            raise UsageError(f"--target {text!r}: unknown key {key!r}; keys: {known} "
                             "(shadow targets are not tuned: the view steps do not move them)")
        try:
            limit = float(value)
        except ValueError:
            limit = float("nan")
        if not (math.isfinite(limit) and limit > 0):
            raise UsageError(f"--target {text!r}: {key}={value!r}: expected a finite number "
                             "> 0 (texels; a fraction for sil)")
        if any(c == TARGET_KEYS[key] for c, _ in terms):
            raise UsageError(f"--target {text!r}: {key} given twice")
        terms.append((TARGET_KEYS[key], limit))
    return Target(tuple(terms))


# -- schedules ---------------------------------------------------------------------------

@dataclass(frozen=True)
class Schedule:
    """A step count per pixel from the view direction and the map.

    ``form``: ``table`` (``elevations`` ascending, degrees, and ``steps`` there, interpolated
    linearly in ``viewTS.z = sin(elevation)``, ceil, clamped to the ends), ``lerp`` (``int(mix(max_steps, min_steps,
    viewTS.z))``), ``texels`` (``clamp(ceil(k * texels), lo, hi)``, texels = ``depthScale *
    |viewTS.xy * texSize| / viewTS.z``, the texels the ray crosses on its way to depth 1) or
    ``fixed`` (``steps[0]``)."""

    form: str
    elevations: tuple[float, ...] = ()
    steps: tuple[int, ...] = ()
    min_steps: int = 1
    max_steps: int = 1
    k: float = 1.0
    lo: int = 1
    hi: int = MAX_STEPS

    def constants(self) -> dict[str, Any]:
        """The form's constants (what schedule.json records)."""
        return {"table": {"elevations_deg": list(self.elevations), "steps": list(self.steps)},
                "lerp": {"min_steps": self.min_steps, "max_steps": self.max_steps},
                "texels": {"k": self.k, "lo": self.lo, "hi": self.hi},
                "fixed": {"steps": self.steps[0] if self.steps else None}}[self.form]

    @classmethod
    def from_record(cls, form: str, constants: dict[str, Any]) -> Schedule:
        """The schedule :meth:`constants` recorded."""
        c = constants
        if form == "table":
            return cls("table", elevations=tuple(c["elevations_deg"]), steps=tuple(c["steps"]))
        if form == "lerp":
            return cls("lerp", min_steps=c["min_steps"], max_steps=c["max_steps"])
        if form == "texels":
            return cls("texels", k=c["k"], lo=c["lo"], hi=c["hi"])
        return cls("fixed", steps=(c["steps"],))

    def count(self, view_z: np.ndarray, texels: np.ndarray) -> np.ndarray:
        """Steps per pixel, int64, as the GLSL of :meth:`glsl` computes them (float32):
        ``view_z`` the z of the unit tangent-space direction toward the eye, ``texels`` the
        texels the ray crosses down to depth 1 (same shape)."""
        z = np.clip(np.asarray(view_z, np.float32), 0, 1)
        t = np.asarray(texels, np.float32)
        if self.form == "fixed":
            n = np.full(z.shape, self.steps[0], np.float32)
        elif self.form == "lerp":
            mx, mn = np.float32(self.max_steps), np.float32(self.min_steps)
            n = np.floor(mx * (np.float32(1) - z) + mn * z)
        elif self.form == "texels":
            n = np.clip(np.ceil(np.float32(self.k) * t), self.lo, self.hi)
        else:  # linear in viewTS.z between the table's elevations, as the GLSL's if-chain
            zs = self._table_z()
            st = np.asarray(self.steps, np.float32)
            n = np.full(z.shape, st[-1], np.float32)
            done = np.zeros(z.shape, bool)
            first = z <= zs[0]
            n[first], done[first] = st[0], True
            for k in range(1, len(zs)):
                here = ~done & (z <= zs[k])
                w = (z[here] - zs[k - 1]) / (zs[k] - zs[k - 1])
                n[here] = np.ceil(st[k - 1] * (np.float32(1) - w) + st[k] * w)
                done |= here
        return np.clip(n, 1, MAX_STEPS).astype(np.int64)

    def _table_z(self) -> np.ndarray:
        """The table's elevations as viewTS.z = sin(elevation), float32."""
        return np.sin(np.radians(np.asarray(self.elevations, np.float64))).astype(np.float32)

    def at_elevation(self, elevation: float, texels: float) -> int:
        """Steps of a ray at ``elevation`` degrees crossing ``texels`` texels."""
        z = np.float32(math.sin(math.radians(elevation)))
        return int(self.count(np.array([z]), np.array([texels]))[0])

    def glsl(self, comment: str = "") -> str:
        """``int parallaxSteps(vec3 viewTS, float depthScale, vec2 texSize)``: plain GLSL with
        the constants written in, for any engine (``comment`` goes on top)."""
        head = "".join(f"// {line}\n" if line else "//\n" for line in comment.splitlines())
        head += ("// viewTS: unit tangent-space direction toward the eye (z > 0); depthScale: "
                 "depth of\n// the height volume in UV units; texSize: the height map's size "
                 "in texels.\n")
        sig = "int parallaxSteps(vec3 viewTS, float depthScale, vec2 texSize) {\n"
        if self.form == "fixed":
            body = f"    return {self.steps[0]};\n"
        elif self.form == "lerp":
            body = (f"    return max(1, int(mix({self.max_steps:.1f}, {self.min_steps:.1f}, "
                    "clamp(viewTS.z, 0.0, 1.0))));\n")
        elif self.form == "texels":
            body = ("    // texels the ray crosses on its way to depth 1: depthScale * N / "
                    "tan(elevation)\n"
                    "    float texels = depthScale * length(viewTS.xy * texSize) / "
                    "max(viewTS.z, 1e-6);\n"
                    f"    return clamp(int(ceil({_f(self.k)} * texels)), {self.lo}, {self.hi});\n")
        else:
            zs, st = self._table_z(), self.steps
            body = ("    // steps at view elevations " + ", ".join(f"{e:g}" for e in
                                                           self.elevations)
                    + " deg (z = sin(elevation)),\n    // linear in z between them\n"
                    "    float z = viewTS.z;\n"
                    f"    if (z <= {_f32(zs[0])}) return {st[0]};\n")
            for k in range(1, len(zs)):
                body += (f"    if (z <= {_f32(zs[k])}) {{\n"
                         f"        float w = (z - {_f32(zs[k - 1])}) / "
                         f"({_f32(zs[k])} - {_f32(zs[k - 1])});\n"
                         f"        return int(ceil({st[k - 1]:.1f} * (1.0 - w) + "
                         f"{st[k]:.1f} * w));\n    }}\n")
            body += f"    return {st[-1]};\n"
        return head + sig + body + "}\n"

    def describe(self) -> str:
        c = self.constants()
        if self.form == "table":
            return "steps " + ", ".join(f"{n} at {e:g} deg" for e, n in
                                         zip(self.elevations, self.steps, strict=True))
        if self.form == "lerp":
            return f"mix({c['max_steps']}, {c['min_steps']}, viewTS.z)"
        if self.form == "texels":
            return f"clamp(ceil({self.k:.3g} * texels), {self.lo}, {self.hi})"
        return f"{c['steps']} fixed"


def _f32(x: np.float32) -> str:
    """A GLSL literal that is exactly the float32 ``x``."""
    s = np.format_float_positional(np.float32(x), unique=True)
    return s + "0" if s.endswith(".") else s


def _f(x: float) -> str:
    """A GLSL float literal."""
    s = f"{float(x):.6g}"
    return s if any(c in s for c in ".e") else s + ".0"


@dataclass(frozen=True)
class Engine:
    """An engine's default step schedule, as a :class:`Schedule` (numbers from the sources
    named in docs/tune.md)."""

    name: str
    schedule: Schedule
    source: str


ENGINES: tuple[Engine, ...] = (
    Engine("seed POM (Tatarchuk 2006)", Schedule("lerp", min_steps=8, max_steps=50),
           "pom.glsl's defaults: n = int(mix(50, 8, viewTS.z))"),
    Engine("Godot deep parallax", Schedule("lerp", min_steps=8, max_steps=32),
           "BaseMaterial3D heightmap_deep_parallax min/max layers 8, 32; "
           "mix(max, min, |dot(N, V)|)"),
    Engine("Unity HDRP", Schedule("lerp", min_steps=5, max_steps=15),
           "Lit _PPDMinSamples 5, _PPDMaxSamples 15; (int)lerp(max, min, viewDirTS.z)"),
    Engine("Bevy", Schedule("lerp", min_steps=1, max_steps=16),
           "StandardMaterial max_parallax_layer_count 16; mix(max, 1.0, |V.z|)"),
    Engine("O3DE", Schedule("fixed", steps=(16,)), "StandardPBR parallax, 16 steps (brief)"),
    Engine("three.js example", Schedule("lerp", min_steps=20, max_steps=25),
           "webgl_materials_parallaxmap minLayers 20, maxLayers 25; mix(max, min, |V.z|)"),
    Engine("LearnOpenGL", Schedule("lerp", min_steps=8, max_steps=32),
           "Parallax Mapping chapter: minLayers 8, maxLayers 32; mix(max, min, |V.z|)"),
)


# -- the method file ---------------------------------------------------------------------

def base_info(method: str):
    """The base method's :class:`pom_gl.MethodInfo`, refusing one without a step count (one
    line: an unknown name lists the methods). A built-in name that is unknown or has no step
    count is a :class:`UsageError`; a method file without one, its content's error."""
    import pom_gl
    from pom_gl.methods import is_method_path

    info = drive.method_option(method)
    reading(*info.sources)  # no output may replace the method file or what it includes
    kind = ValueError if is_method_path(method) else UsageError
    if info.main_param is None:
        raise kind(f"--method {method}: it has no step count to tune (its header says "
                   "`Main parameter: none`); methods with one: "
                   + ", ".join(m for m in pom_gl.list_methods()
                               if pom_gl.method_info(m).main_param))
    if not isinstance(info.params[info.main_param], int):
        raise kind(f"--method {method}: its main parameter {info.main_param!r} is not "
                   "an integer step count")
    return info


def method_file_text(method: str, schedule: Schedule, comment: str = "") -> str:
    """A method file: ``method`` (a built-in name or a .glsl path) with its main parameter
    taken per pixel from ``schedule``'s ``parallaxSteps`` (a value > 0 of that parameter
    still fixes it, as in the base method). The rest of the base method is its own text."""
    return _tuned_text(method, schedule, comment)[0]


def _tuned_text(method: str, schedule: Schedule, comment: str = ""
                ) -> tuple[str, int, int, int]:
    """(:func:`method_file_text`, the lines of the tuned text where the base's body starts
    and ends, the base's line at its start): the body keeps its lines, so a line of the body
    in the tuned text is a line of the base file (a compile error names the base's line)."""
    info = base_info(method)
    main = info.main_param
    text = info.path.read_text()
    lines = text.splitlines(keepends=True)
    n_head = 0
    while n_head < len(lines) and (lines[n_head].startswith("//") or not lines[n_head].strip()):
        n_head += 1
    body = "".join(lines[n_head:])
    decl = re.compile(rf"\buniform\s+int\s+{main}\s*=\s*[^;]+;")
    if len(decl.findall(body)) != 1:
        raise ValueError(f"--method {method}: expected one `uniform int {main} = ...;` in "
                         f"{info.path} (the step count tune replaces)")
    body = decl.sub("int tunedSteps = 1;  // set per fragment by parallax() below", body)
    word = re.compile(rf"\b{main}\b")
    body = "".join(  # in code only, not in the comments after //
        word.sub("tunedSteps", code) + rest for code, rest in
        (re.match(r"(.*?)((?://.*)?\n?)$", ln, re.S).groups()
         for ln in body.splitlines(keepends=True)))
    body, n = re.subn(r"\bvec3\s+parallax\s*\(", "vec3 tunedBaseParallax(", body)
    if n != 1:
        raise ValueError(f"--method {method}: expected one `vec3 parallax(` in {info.path}")
    others = [p for p in info.params if p != main and p in info.own_params]
    params = "".join(
        f"//   {p}  {_lit(info.params[p])}  as in {info.name}"
        + (f" ([{_lit(info.range_of(p)[0])}, {_lit(info.range_of(p)[1])}])"
           if info.range_of(p) else "") + "\n" for p in others)
    header = (
        f"// {info.title} with a tuned step schedule ({schedule.form})\n"
        "//\n"
        f"// Source: pom-study tune (docs/tune.md) on {info.title}; its source: the header of "
        f"{info.path.name}.\n"
        + "".join(f"// {line}\n" if line else "//\n" for line in comment.splitlines())
        + "// The base method's text, with its step count from parallaxSteps (below) per pixel.\n"
        "//\n"
        "// Parameters:\n"
        f"//   {main}  0  > 0 fixes the count as in {info.name}; 0 = the tuned schedule "
        "([0, POM_MAX_STEPS])\n"
        + params +
        f"// Main parameter: {main}\n\n"
        f"uniform int {main} = 0;\n")
    # the wrapper keeps the base's interface: with side entry (docs/methods.md) or without
    entry = (", float entryDepth", ", entryDepth") if info.side_entry else ("", "")
    wrapper = (
        "\n" + schedule.glsl() + "\n"
        f"vec3 parallax(vec2 uv, vec3 viewTS, float depthScale{entry[0]}) {{\n"
        f"    tunedSteps = {main} > 0 ? {main} : parallaxSteps(viewTS, depthScale, "
        "1.0 / heightTexelSize());\n"
        f"    return tunedBaseParallax(uv, viewTS, depthScale{entry[1]});\n"
        "}\n")
    start = header.count("\n") + 1
    return header + body + wrapper, start, start + body.count("\n") - 1, n_head + 1


def _lit(v: Any) -> str:
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, float) and v.is_integer():
        return str(int(v))
    return str(v)


# -- settings ----------------------------------------------------------------------------

def map_resolution(scene, cache: Cache) -> int:
    """The long side of a scene's map in texels: what ``depth_scale`` (UV units of the long
    side) multiplies to give a depth in texels (:meth:`TuneSetting.texels`)."""
    return max(drive.depth_map(scene, cache).shape)


@dataclass(frozen=True)
class TuneSetting:
    """A setting of the tune (no light) and where it belongs: ``group`` ``fit``, or a
    held-out group: ``views`` (other elevations and azimuths), ``scenes`` (scenes the fit
    never saw), ``resolution`` (the fit scenes' maps at another resolution)."""

    setting: drive.Setting
    group: str
    resolution: int

    @property
    def elevation(self) -> float:
        return float(self.setting.view.elevation)

    def texels(self) -> float:
        """Texels a ray from the view's center crosses down to depth 1."""
        e = math.radians(self.elevation)
        return self.setting.scene.depth_scale * self.resolution / max(math.tan(e), 1e-6)

    def label(self) -> str:
        s = self.setting
        return f"{s.scene.name}@{self.resolution}/el{s.view.elevation:g}_az{s.view.azimuth:g}"


@dataclass
class Plan:
    """What a tune renders: the fit settings and the held-out ones."""

    fit: list[TuneSetting]
    held_out: list[TuneSetting]
    notes: list[str] = field(default_factory=list)


def _views(elevations, azimuths, grid) -> list:
    from study.core.scene import View

    kw = {} if grid is None else {"distance": grid.distance, "fov": grid.fov,
                                  "width": grid.width, "height": grid.height}
    return [View(f"el{e:g}_az{a:g}", float(e), float(a), **kw)
            for e in elevations for a in azimuths]


def _resized(views, size: int | None):
    if not size:
        return views
    return [replace(v, width=size, height=size) for v in views]


def build_plan(preset, scenes: list[str] | None, held_out_scenes: list[str] | None,
               elevations, azimuths, held_elevations, held_azimuths, second_resolution: int,
               size: int | None, cache: Cache) -> Plan:
    """The tune's settings: each fit scene (the preset's, or ``scenes``: names or files,
    with the preset's settings) at ``elevations`` x ``azimuths``; held out: the same scenes
    at ``held_elevations`` x ``held_azimuths``, the ``held_out_scenes`` at both grids' views,
    and the fit scenes' generated maps at ``second_resolution`` (0: none) on the held-out
    views."""
    from study.core.scene import load_scene
    from study.experiments.sweep import select_scenes

    chosen = select_scenes(preset, scenes)
    if not chosen:
        raise ValueError("tune: no patch scenes to tune on (curved surfaces are not tuned)")
    names = {s.name for s in chosen}
    extra = []
    for ref in held_out_scenes or []:
        scene = preset.apply(load_scene(ref))
        if scene.surface.sweep_only:
            raise ValueError(f"--held-out-scenes {ref}: a curved surface; tune measures the "
                             "patch")
        if scene.name in names:
            raise ValueError(f"--held-out-scenes {ref}: '{scene.name}' is also a tuning scene")
        extra.append(scene)
    grid = preset.view_grid
    fit_views = _resized(_views(elevations, azimuths, grid), size)
    held_views = _resized(_views(held_elevations, held_azimuths, grid), size)
    opts = (preset.truth_spp, preset.shadow_rays, preset.mesh_refine)

    def make(scene, views, group) -> list[TuneSetting]:
        res = map_resolution(scene, cache)
        return [TuneSetting(drive.Setting(scene, v, None, *opts), group, res) for v in views]

    plan = Plan([], [])
    for scene in chosen:
        plan.fit += make(scene, fit_views, "fit")
        plan.held_out += make(scene, held_views, "views")
    for scene in extra:
        plan.held_out += make(scene, fit_views + held_views, "scenes")
    if second_resolution:
        for scene in chosen:
            if scene.heightfield.generator is None:
                plan.notes.append(f"{scene.name}: a map file, not generated: no second "
                                  "resolution")
                continue
            other = replace(scene, heightfield=replace(scene.heightfield,
                                                       resolution=second_resolution))
            plan.held_out += make(other, held_views, "resolution")
    return plan


# -- the fit maps ------------------------------------------------------------------------

SCHEDULE_FORMAT = "pom-study tune schedule"  # schedule.json's "format"
SCHEDULE_VERSION = 2  # its "format_version": 2 added the fit maps' statistics
CLIFF_TEXELS = 1.0  # a cliff: neighbour texels whose depths differ by more than this (texels)
# what a schedule.json records of each fit map (:func:`map_statistics`), and what
# ``tune --check`` compares: every one is larger on a map that is harder to march
MAP_STATISTICS = {
    "relief_texels": "the map's depth range in texels, depth_scale * N * (max D - min D)",
    "slope_p50": "the median slope, rise over run (|grad D| * depth_scale, D per UV; 1 = 45 deg)",
    "slope_p95": "the 95th percentile of the slope",
    "slope_max": "the steepest slope",
    "cliff_fraction": f"the fraction of neighbour texel pairs whose depths differ by more "
                      f"than {CLIFF_TEXELS:g} texel",
    "jump_max_texels": "the largest depth difference between neighbour texels, in texels",
}


def map_statistics(depth: np.ndarray, depth_scale: float) -> dict[str, float]:
    """What a map is like for a step schedule: ``depth`` (H, W) float32 in [0, 1],
    ``depth_scale`` in UV units of the long side, N = max(H, W) its texels (square
    texels): ``depth_min``, ``depth_max`` and :data:`MAP_STATISTICS`. A texel of depth is
    ``1 / (depth_scale * N)`` of D, so a depth difference ``dD`` is ``depth_scale * N * dD``
    texels high and a slope of one texel per texel is 45 deg. The slope is that of each
    bilinear cell (its mean gradient); a 1 x 1 map has none (0)."""
    d = np.asarray(depth, np.float32)  # float32 as sampled: an 8192^2 map stays in memory
    scale = float(depth_scale) * max(d.shape)
    gx, gy = np.abs(np.diff(d, axis=1)), np.abs(np.diff(d, axis=0))  # neighbour |dD|
    pairs = gx.size + gy.size
    jump_max = max(float(gx.max(initial=0)), float(gy.max(initial=0)))
    cliffs = int(np.count_nonzero(gx * scale > CLIFF_TEXELS)
                 + np.count_nonzero(gy * scale > CLIFF_TEXELS))
    if min(d.shape) > 1:  # the cell's mean gradient, from the signed differences
        sx, sy = np.diff(d, axis=1), np.diff(d, axis=0)
        slope = np.hypot(0.5 * (sx[1:] + sx[:-1]), 0.5 * (sy[:, 1:] + sy[:, :-1])).ravel()
    else:  # a single row or column: its differences
        slope = np.concatenate([gx.ravel(), gy.ravel()])
    slope = slope if slope.size else np.zeros(1, np.float32)
    p50, p95 = np.percentile(slope, [50, 95])
    return {"depth_min": float(d.min()), "depth_max": float(d.max()),
            "relief_texels": scale * float(d.max() - d.min()),
            "slope_p50": scale * float(p50), "slope_p95": scale * float(p95),
            "slope_max": scale * float(slope.max()),
            "cliff_fraction": cliffs / pairs if pairs else 0.0,
            "jump_max_texels": scale * jump_max}


def map_record(scene, cache: Cache) -> dict[str, Any]:
    """One map of schedule.json's ``fit_maps``: the scene's name, its map's ``shape``
    [H, W], ``depth_scale`` and :func:`map_statistics`."""
    depth = drive.depth_map(scene, cache)
    return {"scene": scene.name, "shape": list(depth.shape), "depth_scale": scene.depth_scale,
            **map_statistics(depth, scene.depth_scale)}


def _fit_description(plan: Plan, cache: Cache) -> dict[str, Any]:
    """What schedule.json records of the fit besides its results (format 2): the format,
    each fit scene's map (:func:`map_record`) and the truth options it was scored with."""
    scenes = {ts.setting.scene.name: ts.setting.scene for ts in plan.fit}
    s = plan.fit[0].setting
    return {"format": SCHEDULE_FORMAT, "format_version": SCHEDULE_VERSION,
            "fit_maps": [map_record(scene, cache) for scene in scenes.values()],
            "truth_options": {"truth_spp": s.truth_spp, "shadow_rays": s.shadow_rays,
                              "mesh_refine": s.mesh_refine}}


# -- renders -----------------------------------------------------------------------------

@dataclass(frozen=True)
class _Origin:
    """Where a tuned copy comes from: the base file, the copy's lines where the base's body
    starts and ends and the base's line at its start, and the base's own included files
    (relative paths)."""

    base: Path
    line: int
    last_line: int
    base_line: int
    includes: tuple[str, ...]


def _own_includes(info) -> dict[str, str]:
    """The files of a user's method's own folder that it includes (relative path -> text);
    none for a built-in, whose includes are the library's."""
    from pom_gl.glsl import shader_root

    base = info.path
    if base is None or base.resolve().is_relative_to(shader_root().resolve()):
        return {}
    folder = base.parent
    out = {}
    for p in info.sources:
        if p != base and p.is_relative_to(folder) and p.suffix == ".glsl" and \
                not p.resolve().is_relative_to(shader_root().resolve()):
            out[str(p.relative_to(folder))] = p.read_text()
    return out


class Renders:
    """Renders of method files on tune settings, each scored against the setting's truth
    and cached (kind ``tune``) under the setting, the file's text and the parameters.

    The generated files live in a temporary folder for the run (removed at the end)."""

    def __init__(self, cache: Cache, folder: Path) -> None:
        self.cache = cache
        self.folder = folder
        self.rendered = 0
        self.cached = 0
        self._files: dict[str, Path] = {}
        self._origins: dict[Path, _Origin] = {}

    def file(self, name: str, text: str) -> Path:
        """``text`` as a method file ``name.glsl`` (content-addressed in the run's folder)."""
        return self._place(name, text, {})

    def method(self, method: str, schedule: Schedule, comment: str = "") -> Path:
        """``method`` with ``schedule`` (:func:`method_file_text`) as a file of the run's
        folder, beside copies of the files of the base's own folder that it includes, so its
        ``#include`` lines find what they find beside the base; a compile error or refusal in
        the copy names the base's file and line (:meth:`row`)."""
        text, line, last_line, base_line = _tuned_text(method, schedule, comment)
        info = base_info(method)
        own = _own_includes(info)
        path = self._place(f"tuned_{Path(method).stem}", text, own)
        self._origins[path] = _Origin(info.path, line, last_line, base_line, tuple(own))
        return path

    def _place(self, name: str, text: str, own: dict[str, str]) -> Path:
        sha = hashlib.sha256(json.dumps([text, own], sort_keys=True).encode()).hexdigest()
        if sha not in self._files:
            path = self.folder / sha[:16] / f"{name}.glsl"
            for rel, included in own.items():
                (path.parent / rel).parent.mkdir(parents=True, exist_ok=True)
                (path.parent / rel).write_text(included)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
            self._files[sha] = path
        return self._files[sha]

    def _named_as_the_base(self, path: Path, message: str) -> str:
        """``message`` (about the copy ``path``) with the copy's files named as the base's:
        a line of the base's body by the base's line, another by the copy's line."""
        origin = self._origins.get(path)
        if origin is None:
            return message
        base = origin.base
        for rel in origin.includes:
            message = message.replace(str(path.parent / rel), str(base.parent / rel))

        def line(m: re.Match) -> str:
            n = int(m.group(1))
            if origin.line <= n <= origin.last_line:
                return f"{base}:{n - origin.line + origin.base_line}"
            return f"{base} (tune's own lines of its copy, line {n})"

        message = re.sub(re.escape(str(path)) + r":(\d+)", line, message)
        return message.replace(str(path), f"{base} (tune's copy)")

    def row(self, ts: TuneSetting, path: Path, params: dict[str, Any] | None = None
            ) -> dict[str, Any]:
        """The metrics (:data:`ROW_KEYS`) of the method file ``path`` on ``ts``."""
        import pom_gl

        params = dict(params or {})
        inputs = {"setting": ts.setting, "method_text": path.read_text(), "params": params}
        origin = self._origins.get(path)
        if origin is not None and origin.includes:  # the base's own included files too
            inputs["includes"] = {rel: (path.parent / rel).read_text()
                                  for rel in origin.includes}
        key = self.cache.key("tune", inputs, TUNE_SOURCES)
        row = self.cache.load_json("tune", key, validate=_check_row)
        if row is not None:
            self.cached += 1
            return row
        truth = drive.truth_of(ts.setting, self.cache)
        try:
            bufs, _ = drive.render_pom(ts.setting, str(path), params, self.cache)
        except pom_gl.ShaderError as exc:
            raise pom_gl.ShaderError(self._named_as_the_base(path, str(exc))) from None
        m = drive.score(ts.setting, truth, bufs, self.cache, image=False)
        row = {k: (None if m.get(k) is None or not math.isfinite(float(m[k]))
                   else float(m[k])) for k in ROW_KEYS}
        self.cache.save_json("tune", key, row)
        self.rendered += 1
        return row


def _check_row(value: Any) -> None:
    if not isinstance(value, dict) or set(value) != set(ROW_KEYS):
        raise BadEntry("tune row: keys")
    for k in ROW_KEYS:
        if value[k] is not None and not isinstance(value[k], (int, float)):
            raise BadEntry(f"tune row: {k}")


def fewest_steps(renders: Renders, ts: TuneSetting, path: Path, main: str, target: Target,
                 hi: int = MAX_STEPS) -> tuple[int | None, dict[str, Any]]:
    """The fewest fixed steps in [1, ``hi``] meeting ``target`` on ``ts``, by bisection
    (assuming more steps never hurt: the verification renders catch where that fails), and
    the row there; (None, the row at ``hi``) where even ``hi`` misses."""
    top = renders.row(ts, path, {main: hi})
    if not target.met(top):
        return None, top
    lo, best, best_row = 0, hi, top  # lo misses (0: nothing rendered), best meets
    while best - lo > 1:
        mid = (lo + best) // 2
        row = renders.row(ts, path, {main: mid})
        if target.met(row):
            best, best_row = mid, row
        else:
            lo = mid
    return best, best_row


# -- fitting -----------------------------------------------------------------------------

def fit_table(needs: list[tuple[TuneSetting, int]]) -> Schedule:
    """Steps per fit elevation: the most any setting there needs, then made to grow toward
    grazing (a lower elevation never gets fewer steps than a higher one)."""
    by_el: dict[float, int] = {}
    for ts, n in needs:
        by_el[ts.elevation] = max(by_el.get(ts.elevation, 1), n)
    els = sorted(by_el)
    steps = [by_el[e] for e in els]
    for k in range(len(steps) - 2, -1, -1):
        steps[k] = max(steps[k], steps[k + 1])
    return Schedule("table", elevations=tuple(els), steps=tuple(steps))


def fit_lerp(needs: list[tuple[TuneSetting, int]]) -> Schedule:
    """The (min, max) of ``int(mix(max, min, z))`` that gives every setting (at its view's
    z) its steps, with the fewest steps summed over the settings."""
    pts = [(np.float32(math.sin(math.radians(ts.elevation))), n) for ts, n in needs]
    top = max(n for _, n in pts)
    best: tuple[int, int, int] | None = None
    for mn in range(1, top + 1):
        if any(z >= 1 and n > mn for z, n in pts):
            continue
        mx = mn
        for z, n in pts:
            if z < 1:
                mx = max(mx, int(math.ceil((n - mn * float(z)) / (1 - float(z)) - 1e-9)))
        s = Schedule("lerp", min_steps=mn, max_steps=min(mx, MAX_STEPS))
        while s.max_steps < MAX_STEPS and any(s.count(np.array([z]), np.array([0.0]))[0] < n
                                              for z, n in pts):
            s = replace(s, max_steps=s.max_steps + 1)
        cost = sum(int(s.count(np.array([z]), np.array([0.0]))[0]) for z, _ in pts)
        if best is None or cost < best[0]:
            best = (cost, s.min_steps, s.max_steps)
    assert best is not None
    return Schedule("lerp", min_steps=best[1], max_steps=best[2])


def fit_texels(needs: list[tuple[TuneSetting, int]]) -> Schedule:
    """``clamp(ceil(k * texels), lo, hi)``: ``lo`` the most steps a (near) head-on view
    needs (under one texel crossed), ``k`` the least that gives every other setting its
    steps at its view's center, ``hi`` the most any setting needs."""
    flat = [n for ts, n in needs if ts.texels() < 1.0]
    lo = max(flat) if flat else 1
    hi = max(max(n for _, n in needs), lo)
    k = max([n / ts.texels() for ts, n in needs if n > lo and ts.texels() > 0] or [1.0])
    return Schedule("texels", k=float(f"{k:.4g}") * (1 + 1e-3), lo=lo, hi=hi)


def grow(schedule: Schedule, missed: list[TuneSetting]) -> Schedule:
    """The schedule with more steps where it missed: the table's entries at and just below
    each missed view's elevation, the lerp's max (and min for a head-on miss), the texel
    form's k (and lo where the miss crossed under a texel)."""
    def more(n: int) -> int:
        return min(MAX_STEPS, max(n + 1, int(math.ceil(n * GROW))))

    if schedule.form == "table":
        steps = list(schedule.steps)
        els = schedule.elevations
        for ts in missed:
            k = int(np.searchsorted(els, ts.elevation))
            for j in {max(0, k - 1), min(k, len(els) - 1)}:
                steps[j] = more(steps[j])
        for j in range(len(steps) - 2, -1, -1):
            steps[j] = max(steps[j], steps[j + 1])
        return replace(schedule, steps=tuple(steps))
    if schedule.form == "lerp":
        head_on = any(ts.elevation >= 80 for ts in missed)
        mn = more(schedule.min_steps) if head_on else schedule.min_steps
        return replace(schedule, min_steps=mn, max_steps=max(mn, more(schedule.max_steps)))
    if schedule.form == "texels":
        flat = any(ts.texels() < 1.0 for ts in missed)
        lo = more(schedule.lo) if flat else schedule.lo
        return replace(schedule, k=float(f"{schedule.k * GROW:.4g}"), lo=lo,
                       hi=max(lo, more(schedule.hi)))
    return replace(schedule, steps=(more(schedule.steps[0]),))


TIE = 0.02  # forms within 2% of the cheapest's fit fetches count as equally cheap
PREFERENCE = ("texels", "lerp", "table")  # of equally cheap forms: the one that scales


def choose(forms: dict[str, dict[str, Any]]) -> str:
    """The answer among the fitted forms: of those that meet the target on every fit
    setting (all, where none does), the cheapest by mean fetches on the fit settings; forms
    within :data:`TIE` of it are equally cheap, and of those the first of
    :data:`PREFERENCE` wins: the texel form carries the map's depth scale and resolution,
    a table or a lerp fitted on one map does not know another (decided before any
    held-out render is looked at)."""
    passing = [f for f in FORMS if forms[f]["meets_all_fit"]] or list(FORMS)
    cost = {f: forms[f]["fit"]["mean_fetches"] or 1e30 for f in passing}
    cheapest = min(cost.values())
    tied = [f for f in passing if cost[f] <= cheapest * (1 + TIE)]
    return min(tied, key=PREFERENCE.index)


# -- the run -----------------------------------------------------------------------------

@dataclass
class Evaluated:
    """A schedule's renders on settings: per setting (label, group, elevation, met, fetches,
    the target's metric values)."""

    name: str
    schedule: Schedule
    rows: list[dict[str, Any]]

    def on(self, groups: tuple[str, ...]) -> list[dict[str, Any]]:
        return [r for r in self.rows if r["group"] in groups]

    def summary(self, groups: tuple[str, ...]) -> dict[str, Any]:
        rows = self.on(groups)
        fetches = [r["fetches_mean"] for r in rows if r["fetches_mean"] is not None]
        return {"settings": len(rows), "passed": sum(r["met"] for r in rows),
                "pass_rate": (sum(r["met"] for r in rows) / len(rows)) if rows else None,
                "mean_fetches": float(np.mean(fetches)) if fetches else None}

    def missed_elevations(self, groups: tuple[str, ...]) -> list[float]:
        return sorted({r["elevation"] for r in self.on(groups) if not r["met"]})


HELD_OUT = ("views", "scenes", "resolution")


def evaluate(renders: Renders, name: str, schedule: Schedule, method: str,
             settings: list[TuneSetting], target: Target, comment: str = "") -> Evaluated:
    """``schedule`` rendered as a method file on every setting."""
    path = renders.method(method, schedule, comment)
    rows = []
    for ts in settings:
        r = renders.row(ts, path)
        rows.append({"setting": ts.label(), "group": ts.group, "scene": ts.setting.scene.name,
                     "resolution": ts.resolution, "elevation": ts.elevation,
                     "azimuth": float(ts.setting.view.azimuth), "met": target.met(r),
                     **{k: r[k] for k in ROW_KEYS}})
    return Evaluated(name, schedule, rows)


def verify(renders: Renders, schedule: Schedule, method: str, fit: list[TuneSetting],
           target: Target) -> tuple[Evaluated, int]:
    """Render ``schedule`` on the fit settings and grow it where it misses, at most
    :data:`VERIFY_ROUNDS` times: (the last evaluation, rounds taken)."""
    for k in range(VERIFY_ROUNDS):
        ev = evaluate(renders, schedule.form, schedule, method, fit, target)
        missed = [ts for ts, r in zip(fit, ev.rows, strict=True) if not r["met"]]
        if not missed:
            return ev, k
        schedule = grow(schedule, missed)
    return evaluate(renders, schedule.form, schedule, method, fit, target), VERIFY_ROUNDS


def _fewest_per_setting(renders: Renders, plan: Plan, fixed: Path, main: str, target: Target
                        ) -> tuple[list[tuple[TuneSetting, int]], list[TuneSetting], list[dict]]:
    """Bisection on every fit setting: (setting, fewest steps) where the target is reached,
    the settings where it is not, and one record per setting for schedule.json."""
    needs: list[tuple[TuneSetting, int]] = []
    unreachable: list[TuneSetting] = []
    per_setting = []
    for ts in plan.fit:
        n, row = fewest_steps(renders, ts, fixed, main, target)
        per_setting.append({"setting": ts.label(), "elevation": ts.elevation,
                            "texels": ts.texels(), "fewest_steps": n,
                            **{c: row[c] for c, _ in target.terms}})
        if n is None:
            unreachable.append(ts)
        else:
            needs.append((ts, n))
    return needs, unreachable, per_setting


def _fit_forms(renders: Renders, needs: list[tuple[TuneSetting, int]], method: str,
               plan: Plan, target: Target, log: Callable[[str], None]
               ) -> tuple[dict[str, Any], dict[str, Evaluated]]:
    """The three forms fitted to ``needs``, each verified (grown where a fit setting misses)
    and evaluated on every setting: (form -> its schedule.json record, form -> evaluation)."""
    reachable = [ts for ts, _ in needs]
    fitted = {"table": fit_table(needs), "lerp": fit_lerp(needs), "texels": fit_texels(needs)}
    forms: dict[str, Any] = {}
    evals: dict[str, Evaluated] = {}
    for form, sched in fitted.items():
        ev, rounds = verify(renders, sched, method, reachable, target)
        full = evaluate(renders, form, ev.schedule, method, plan.fit + plan.held_out, target)
        evals[form] = full
        forms[form] = {"constants": ev.schedule.constants(),
                       "describe": ev.schedule.describe(),
                       "fitted_constants": sched.constants(),
                       "verify_rounds": rounds,
                       "meets_all_fit": all(r["met"] for r in ev.rows),
                       "missed_elevations": full.missed_elevations(("fit", *HELD_OUT)),
                       "fit": full.summary(("fit",)),
                       "held_out": full.summary(HELD_OUT),
                       **{f"held_out_{g}": full.summary((g,)) for g in HELD_OUT}}
        log(f"tune: {form}: {ev.schedule.describe()}; fit "
            f"{forms[form]['fit']['passed']}/{forms[form]['fit']['settings']} "
            f"(mean fetches {_fmt(forms[form]['fit']['mean_fetches'])}), held out "
            f"{forms[form]['held_out']['passed']}/{forms[form]['held_out']['settings']}")
    return forms, evals


def _engine_rows(renders: Renders, method: str, plan: Plan, target: Target,
                 evals: dict[str, Evaluated]) -> list[dict[str, Any]]:
    """Every engine's default schedule (:data:`ENGINES`) evaluated on every setting; each
    evaluation is added to ``evals`` as ``"engine: <name>"``."""
    rows = []
    allg = ("fit", *HELD_OUT)
    for eng in ENGINES:
        ev = evaluate(renders, eng.name, eng.schedule, method, plan.fit + plan.held_out, target)
        evals["engine: " + eng.name] = ev
        rows.append({
            "engine": eng.name, "schedule": eng.schedule.describe(),
            "form": eng.schedule.form, "constants": eng.schedule.constants(),
            "source": eng.source, "all": ev.summary(allg),
            "held_out": ev.summary(HELD_OUT),
            "missed_elevations": ev.missed_elevations(allg)})
    return rows


def tune(method: str, target: Target, plan: Plan, cache: Cache, engines: bool = True,
         log: Callable[[str], None] = print) -> dict[str, Any]:
    """The whole tune (module docstring): the record schedule.json holds, plus
    ``"_evaluations"`` (name -> :class:`Evaluated`, for the figure and settings.csv)."""
    info = base_info(method)
    main = info.main_param
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="pom-study-tune-") as tmp:
        renders = Renders(cache, Path(tmp))
        fixed = renders.method(method, Schedule("fixed", steps=(1,)))
        needs, unreachable, per_setting = _fewest_per_setting(renders, plan, fixed, main,
                                                              target)
        log(f"tune: fewest steps found on {len(needs)} of {len(plan.fit)} fit settings "
            f"({renders.rendered} renders, {renders.cached} cached)")
        if not needs:
            raise ValueError(f"tune: no fit setting meets {target.text()} even at "
                             f"{MAX_STEPS} steps: the target is under the error floor")
        forms, evals = _fit_forms(renders, needs, method, plan, target, log)
        best = choose(forms)
        engine_rows = _engine_rows(renders, method, plan, target, evals) if engines else []
        held = forms[best]["held_out"]
        record = {
            **_fit_description(plan, cache), "method": info.name, "main_parameter": main,
            "target": {"text": target.text(), "label": target.label(),
                       "terms": {c: v for c, v in target.terms}},
            "form": best, "constants": forms[best]["constants"],
            "choice_rule": (f"the cheapest form meeting the target on every fit setting; "
                            f"forms within {TIE:.0%} of its fit fetches are tied, and of "
                            f"those the first of {', '.join(PREFERENCE)} wins"),
            "describe": forms[best]["describe"],
            "held_out_pass_rate": held["pass_rate"],
            "held_out_mean_fetches": held["mean_fetches"],
            "fit_mean_fetches": forms[best]["fit"]["mean_fetches"],
            "forms": forms, "engines": engine_rows,
            "fewest_steps": per_setting,
            "unreachable": [ts.label() for ts in unreachable],
            "settings": {
                "fit": [ts.label() for ts in plan.fit],
                **{g: [ts.label() for ts in plan.held_out if ts.group == g] for g in HELD_OUT}},
            "reference_map": {"depth_scale": plan.fit[0].setting.scene.depth_scale,
                              "resolution": plan.fit[0].resolution,
                              "scene": plan.fit[0].setting.scene.name},
            "notes": plan.notes,
            "provenance": {"package_version": __version__, "git_commit": _git_commit(),
                           "renders": renders.rendered, "renders_cached": renders.cached,
                           "seconds": round(time.perf_counter() - t0, 1)},
            "_evaluations": evals, "_chosen": evals[best],
        }
    return record


def _fmt(v: float | None) -> str:
    return "-" if v is None else f"{v:.1f}"


def _git_commit() -> str | None:
    from study.experiments.sweep import git_commit

    return git_commit()


# -- outputs -----------------------------------------------------------------------------

def output_names(method: str) -> list[str]:
    """The files :func:`write_outputs` writes for ``method`` (its stem a plain name)."""
    with as_usage(OutputError):  # the path as typed: its stem names the outputs
        stem = check_name(Path(method).stem, f"--method {method}: its file name's stem")
    return [f"tuned_{stem}.glsl", "parallax_steps.glsl", "settings.csv",
            "steps_vs_elevation.png", "schedule.json"]


def write_outputs(record: dict[str, Any], method: str, target: Target, out: Path,
                  draw: Callable[[dict[str, Any], Any, Path], None] | None = None
                  ) -> list[Path]:
    """schedule.json, tuned_<method>.glsl, parallax_steps.glsl, settings.csv and (``draw``)
    the figure steps_vs_elevation.png, into ``out``; each written atomically, after every
    render is done."""
    import pandas as pd

    chosen: Evaluated = record["_chosen"]
    schedule = chosen.schedule
    stem = Path(method).stem
    comment = (f"Tuned by pom-study tune {__version__}: {record['method']} meeting "
               f"{target.text()} on {len(record['settings']['fit'])} settings; form "
               f"{schedule.form}; held-out pass rate {_pct(record['held_out_pass_rate'])}.")
    paths = []  # the first write makes the folder
    p = out / f"tuned_{stem}.glsl"
    write_text_atomic(p, method_file_text(method, schedule, comment))
    paths.append(p)
    p = out / "parallax_steps.glsl"
    write_text_atomic(p, schedule.glsl(comment))
    paths.append(p)
    rows = pd.DataFrame([{"schedule": name, **r} for name, ev in record["_evaluations"].items()
                         for r in ev.rows])
    p = out / "settings.csv"
    write_text_atomic(p, rows.to_csv(index=False))
    paths.append(p)
    if draw is not None:
        p = out / "steps_vs_elevation.png"
        draw(record, rows, p)
        paths.append(p)
    p = out / "schedule.json"
    public = {k: v for k, v in record.items() if not k.startswith("_")}
    public["files"] = [q.name for q in paths]
    write_text_atomic(p, json.dumps(public, indent=1, sort_keys=False) + "\n")
    paths.append(p)
    return paths


def _pct(v: float | None) -> str:
    return "-" if v is None else f"{100 * v:.0f}%"


def load_record(folder: Path) -> dict[str, Any] | None:
    """A tune's schedule.json from ``folder``, or None where there is none."""
    p = Path(folder) / "schedule.json"
    if not p.is_file():
        return None
    return json.loads(p.read_text())


def load_settings(folder: Path):
    """A tune's settings.csv (one row per schedule and setting) as a DataFrame, or None."""
    import pandas as pd

    p = Path(folder) / "settings.csv"
    return pd.read_csv(p) if p.is_file() else None


@dataclass(frozen=True)
class TuneRequest:
    """What ``pom-study tune`` fits (study/cli/tune.py fills every field): ``method`` a
    built-in name or a .glsl file, ``target`` as typed (KEY=LIMIT[,KEY=LIMIT],
    :func:`parse_target`), the ``preset`` and its ``scenes`` (None: all), the held-out
    scenes, the fit and held-out view grids (degrees), ``second_resolution`` (None: twice
    the preset's map, 0: none), ``size`` (None: the preset's), ``no_engines``, ``out``
    (None: results/tune/<method>), ``cache_dir`` (None: the default) and ``no_cache``."""

    method: str
    target: str
    preset: str
    scenes: tuple[str, ...] | None
    held_out_scenes: tuple[str, ...]
    elevations: tuple[float, ...]
    azimuths: tuple[float, ...]
    held_out_elevations: tuple[float, ...]
    held_out_azimuths: tuple[float, ...]
    second_resolution: int | None
    size: int | None
    no_engines: bool
    out: str | None
    cache_dir: str | None
    no_cache: bool


def main(request: TuneRequest, draw: Callable[[dict[str, Any], Any, Path], None] | None = None
         ) -> int:
    """``pom-study tune`` (study/cli/tune.py): ``draw(record, settings, path)`` is the
    report's figure (:func:`study.report.sections.tuned.draw_figure`)."""
    from study.core.paths import check_outputs, output_dir
    from study.core.scene import load_preset

    target = parse_target(request.target)
    base_info(request.method)
    names = output_names(request.method)  # the stem names the default folder and a file
    out = output_dir(f"results/tune/{Path(request.method).stem}" if request.out is None else request.out,
                     "--out")  # an empty --out is refused there, not taken for the default
    cache = Cache(request.cache_dir, enabled=not request.no_cache)
    preset = load_preset(request.preset)
    grid = preset.view_grid
    res = preset.heightfield_resolution
    second = request.second_resolution if request.second_resolution is not None else (
        2 * res if res else 0)
    r = request
    plan = build_plan(preset, None if r.scenes is None else list(r.scenes),
                      list(r.held_out_scenes), list(r.elevations), list(r.azimuths),
                      list(r.held_out_elevations), list(r.held_out_azimuths),
                      second, r.size or (grid.width if grid else None), cache)
    check_outputs(out, names, "--out")  # its inputs are all read: before any render
    print(f"tune: {Path(request.method).stem} to {target.text()}: {len(plan.fit)} fit settings, "
          f"{len(plan.held_out)} held out")
    record = tune(request.method, target, plan, cache, engines=not request.no_engines)
    paths = write_outputs(record, request.method, target, out, draw)
    print(f"tune: cheapest: {record['form']} ({record['describe']}); held-out pass rate "
          f"{_pct(record['held_out_pass_rate'])}, mean fetches "
          f"{_fmt(record['held_out_mean_fetches'])}")
    for e in record["engines"]:
        h = e["held_out"]
        print(f"  {e['engine']:<28} held out {h['passed']}/{h['settings']} "
              f"mean fetches {_fmt(h['mean_fetches'])}; misses at "
              f"{', '.join(f'{x:g}' for x in e['missed_elevations']) or 'no'} deg")
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0
