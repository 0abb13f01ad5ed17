"""From a scene to both renderers: the products of one scene, view and light.

This is where ``study`` builds what ``pom_gl`` and the truth take (depth and albedo arrays,
cameras, light directions, matrices) and caches them. The sweep and the ``render`` /
``truth`` verbs all come through here, so every product has one recipe and one cache key.
"""

from __future__ import annotations

import json
import weakref
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from study.core import buffers as buffers_mod
from study.core.cache import (
    CODE_SOURCES,
    BadEntry,
    Cache,
    hash_inputs,
    require_array,
    require_keys,
    require_numbers,
)
from study.core.camera import Camera
from study.core.errors import UsageError, as_usage
from study.core.scene import Light, Scene, View

HEIGHTFIELD_SOURCES = CODE_SOURCES


# per Cache object (weakly: it goes with its cache; keying by id() once let a new cache
# reuse a dead one's entries, skipping its own lookups)
_MEMO: weakref.WeakKeyDictionary[Cache, dict[tuple[str, str], Any]] = weakref.WeakKeyDictionary()


def _memo(cache: Cache, kind: str, inputs: Any, compute, sources=HEIGHTFIELD_SOURCES,
          unpack=None, validate=None) -> Any:
    """In-process memo over the cache: one load per product and run. ``unpack`` turns the
    stored arrays into the product (default: the array named ``kind``); ``validate`` is
    the cached entry's schema check (default: it holds a finite array named ``kind``)."""
    memo = _MEMO.setdefault(cache, {})
    key = (kind, hash_inputs(inputs))
    if key not in memo:
        if validate is None and unpack is None:
            def validate(arrays: dict[str, np.ndarray]) -> None:
                a = arrays[kind]
                if not a.size or not np.isfinite(a).all():
                    raise BadEntry(f"{kind}: empty or not finite")
        arrays = cache.arrays(kind, inputs, sources, compute, validate=validate)
        memo[key] = unpack(arrays) if unpack else arrays[kind]
    return memo[key]


def _check_heightfield(arrays: dict[str, np.ndarray]) -> None:
    """Schema of a cached depth map: (R, R') float32, finite."""
    require_array(arrays, "heightfield", 2, "heightfield", np.float32)


def _check_albedo(arrays: dict[str, np.ndarray]) -> None:
    """Schema of a cached albedo: (R, R', 3) float32, finite."""
    if require_array(arrays, "albedo", 3, "albedo", np.float32).shape[2] != 3:
        raise BadEntry("albedo: expected 3 channels")


def depth_map(scene: Scene, cache: Cache) -> np.ndarray:
    """The scene's depth map, (H, W) float32 in [0, 1], row 0 at v = 0 (cached): (R, R)
    for a generator, a file's aspect kept (R its long side)."""
    from study.core import heightfield

    spec = scene.heightfield
    inputs = {"spec": spec}  # a file's bytes are in the spec (file_sha256)

    def compute() -> dict[str, np.ndarray]:
        try:
            depth = heightfield.make_heightfield(
                generator=spec.generator, file=spec.file, texture=spec.texture,
                resolution=spec.resolution, seed=spec.seed, params=spec.params_dict(),
                invert=spec.invert, nodata=spec.nodata, nodata_fill=spec.nodata_fill,
                elevation=spec.elevation,
            )
        except ValueError as exc:
            raise ValueError(f"{scene.path}: {exc}") from None
        return {"heightfield": depth}

    return _memo(cache, "heightfield", inputs, compute, validate=_check_heightfield)


def albedo_map(scene: Scene, resolution: int, cache: Cache) -> np.ndarray:
    """The scene's albedo, (R, R, 3) float32 linear RGB (cached)."""
    from study.core import heightfield

    spec = scene.albedo
    inputs = {"spec": spec, "resolution": resolution}  # a file's bytes: spec.file_sha256

    def compute() -> dict[str, np.ndarray]:
        try:
            return {"albedo": heightfield.make_albedo(
                constant=spec.constant, checker=spec.checker, file=spec.file,
                texture=spec.texture, resolution=resolution,
            )}
        except ValueError as exc:  # a missing or corrupt albedo file: name the scene too
            raise ValueError(f"{scene.path}: {exc}") from None

    return _memo(cache, "albedo", inputs, compute, validate=_check_albedo)


def pick(items: tuple, name: str | None, what: str, scene: Scene):
    """The item called ``name`` (or the first), with an error naming the choices."""
    if not items:
        return None
    if name is None:
        return items[0]
    for it in items:
        if it.name == name:
            return it
    raise ValueError(f"{scene.path}: no {what} named '{name}'; "
                     f"{what}s: {', '.join(i.name for i in items)}")


@dataclass(frozen=True)
class Setting:
    """One (scene, view, light) combination with the truth options of its sweep.

    ``light`` is None where the scene needs no light (no shadows, no image metrics).
    """

    scene: Scene
    view: View
    light: Light | None
    truth_spp: int = 16
    shadow_rays: int = 64
    mesh_refine: int = 1

    @property
    def camera(self) -> Camera:
        """The view's camera: an orbit about the patch's or the curved surface's center,
        ``distance`` in units of :attr:`study.core.scene.Scene.view_size`."""
        return self.view.camera(self.scene.view_size)

    @property
    def shadows(self) -> bool:
        ex = self.scene.exercises
        return self.light is not None and (ex.shadows or ex.soft_shadows)

    @property
    def image(self) -> bool:
        return self.light is not None and self.scene.exercises.image_metrics

    def label(self) -> str:
        return f"{self.scene.name}/{self.view.name}/{self.light.name if self.light else '-'}"


def settings_of(scene: Scene, truth_spp: int = 16, shadow_rays: int = 64,
                mesh_refine: int = 1) -> list[Setting]:
    """Every (view, light) of a scene that its exercises need."""
    ex = scene.exercises
    lights: tuple[Light | None, ...] = scene.lights
    if not (ex.shadows or ex.soft_shadows or ex.image_metrics) or not lights:
        lights = (None,)
    elif not ex.soft_shadows:
        lights = tuple(lt for lt in lights if lt.angular_radius == 0) or lights[:1]
    return [Setting(scene, v, lt, truth_spp, shadow_rays, mesh_refine)
            for v in scene.views for lt in lights]


# -- truth -------------------------------------------------------------------------------


def check_memory(setting: Setting, depth_shape: tuple[int, int], truth: bool) -> None:
    """Refuse a render of ``setting`` that would not fit in memory (:mod:`study.core.budget`),
    before anything is allocated: the truth's (``truth``) or pom_gl's."""
    from study.core import budget

    view, surface = setting.view, setting.scene.surface
    size = f"a {view.width} x {view.height} view"
    triangles, mesh = surface.triangles(depth_shape, setting.mesh_refine)
    where = f"{setting.scene.path}: {setting.label()}"
    if truth:
        budget.require(budget.truth_bytes(view.width, view.height, triangles),
                       f"{where}: the truth of {size} and {mesh} ({triangles:,} triangles)")
    else:
        upload, on = surface.gl_upload(depth_shape, setting.mesh_refine)
        budget.require(budget.gl_render_bytes(view.width, view.height) + upload,
                       f"{where}: a pom_gl render of {size}{on}")


def truth_of(setting: Setting, cache: Cache, exact: bool = True):
    """The truth of a setting (:class:`study.core.truth.Truth`), cached by content key.
    ``exact=False``: the truth before its visible points are made exact on the bilinear
    surface (Mitsuba's mesh hits; no image), for measuring what the refinement does."""
    from study.core import truth
    from study.core.variant import active_variant

    active_variant(cache)  # the first call decides; its probe is kept in this cache

    scene = setting.scene
    depth = depth_map(scene, cache)
    check_memory(setting, depth.shape, truth=True)
    albedo = (albedo_map(scene, max(depth.shape), cache) if setting.image
              else truth.DEFAULT_ALBEDO)
    depth_unit, mesh = truth_geometry(scene, cache)
    options = truth.TruthOptions(
        scene.depth_scale, albedo, patch_size=depth_unit, refine=setting.mesh_refine,
        mesh=mesh, shadow_rays=setting.shadow_rays, spp=setting.truth_spp,
        radiance=setting.image and exact, exact=exact and mesh is None,
        scene_hash=hash_inputs(scene)[:16])
    light = setting.light if (setting.shadows or setting.image) else None
    return truth.render_truth(depth, setting.camera, light, options, cache)


# -- curved surfaces (docs/curved.md) ----------------------------------------------------

SURFACE_SOURCES = CODE_SOURCES
_SURFACES: dict[str, Any] = {}


def surface_of(scene: Scene, cache: Cache):
    """The scene's tessellated base surface (:class:`study.core.surfaces.Tessellation`)
    for its depth map, None for the patch; made once per process (milliseconds)."""
    shape = depth_map(scene, cache).shape
    key = hash_inputs([scene.surface, list(shape)])
    if key not in _SURFACES:
        _SURFACES[key] = scene.surface.tessellate(shape)
    return _SURFACES[key]


def truth_geometry(scene: Scene, cache: Cache):
    """What the truth takes for the scene's surface: (the world length of unit depth, the
    displaced mesh). The patch: ``(patch_size, None)``, render_truth building the patch's
    mesh at its ``refine``; a curved surface: its tessellation's depth unit and
    :func:`surface_mesh`."""
    tess = surface_of(scene, cache)
    if tess is None:
        return scene.patch_size, None
    return tess.depth_unit, surface_mesh(scene, cache)


def surface_mesh(scene: Scene, cache: Cache):
    """The truth mesh of a curved scene: its surface displaced inward by pymeshlab
    (:func:`study.core.surfaces.displace_surface`), cached by content key."""
    from study.core.mesh import DisplacedMesh
    from study.core.surfaces import displace_surface

    depth = depth_map(scene, cache)
    inputs = {"surface": scene.surface, "segments": scene.surface.segments_for(depth.shape),
              "depth": depth, "depth_scale": scene.depth_scale}

    def compute() -> dict[str, np.ndarray]:
        m = displace_surface(surface_of(scene, cache), depth, scene.depth_scale)
        return {"vertices": m.vertices, "faces": m.faces, "uv": m.uv, "normals": m.normals,
                "stats": np.array(json.dumps(m.stats))}

    def unpack(arrays: dict[str, np.ndarray]):
        return DisplacedMesh(vertices=arrays["vertices"], faces=arrays["faces"],
                             uv=arrays["uv"], normals=arrays["normals"],
                             stats=json.loads(str(arrays["stats"])))

    def check(arrays: dict[str, np.ndarray]) -> None:
        for name, ndim in (("vertices", 2), ("faces", 2), ("uv", 2), ("normals", 2)):
            require_array(arrays, name, ndim, "surface_mesh")
        json.loads(str(arrays["stats"]))

    return _memo(cache, "surface_mesh", inputs, compute, SURFACE_SOURCES, unpack, check)


# -- POM ---------------------------------------------------------------------------------

_RENDERER = None


def renderer():
    """The process's one pom_gl renderer (one GL context, textures uploaded once)."""
    global _RENDERER
    if _RENDERER is None:
        from pom_gl import Renderer

        _RENDERER = Renderer()
    return _RENDERER


def requests(setting: Setting):
    """The one place a setting becomes what pom_gl draws: (:class:`pom_gl.FrameRequest`,
    :class:`pom_gl.LightRequest`), the camera's matrices through the surface's, the light
    and its shadow mode where the scene exercises shadows."""
    from pom_gl import FrameRequest, LightRequest

    cam = setting.camera
    scene = setting.scene
    view, proj, s = scene.surface.gl_matrices(cam, scene.depth_scale, scene.patch_size)
    frame = FrameRequest.of(view, proj, np.asarray(cam.eye), cam.width, cam.height,
                            scene.depth_scale, s)
    light = setting.light
    if light is None:
        return frame, LightRequest.of(None)
    shadows = None if not setting.shadows else ("soft" if light.angular_radius > 0 else "hard")
    return frame, LightRequest.of(light.direction(), light.irradiance, light.angular_radius,
                                  shadows)


AUX_SOURCES = CODE_SOURCES


def aux_map(depth: np.ndarray, kind: str, cache: Cache):
    """An auxiliary map of the accelerated methods (``pom_gl.accel``: ``min_pyramid``, a
    list of (P/2^k, P/2^k) float32 levels, or ``cone_map``, (H, W) float32; or the curved
    surfaces' ``cone_map_periodic``, :func:`pom_gl.accel.periodic_cone_map`), cached
    under the depth map's content."""
    from pom_gl import accel

    inputs = {"depth": depth}

    def compute() -> dict[str, np.ndarray]:
        value = accel.build(kind, depth)
        if kind == "min_pyramid":
            return {f"level_{k}": lv for k, lv in enumerate(value)}
        return {kind: value}

    def levels(arrays: dict[str, np.ndarray]) -> list[np.ndarray]:
        return [arrays[f"level_{k}"] for k in range(len(arrays))]

    def check_levels(arrays: dict[str, np.ndarray]) -> None:
        if not arrays:
            raise BadEntry("min_pyramid: no levels")
        for k in range(len(arrays)):
            require_array(arrays, f"level_{k}", 2, "min_pyramid")

    if kind == "min_pyramid":
        return _memo(cache, kind, inputs, compute, AUX_SOURCES, levels, check_levels)
    return _memo(cache, kind, inputs, compute, AUX_SOURCES)


def render_pom(
    setting: Setting, method: str | Path, params: dict[str, Any], cache: Cache,
    volume: bool = False,
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Render one method on one setting with pom_gl: (buffers, stats). The auxiliary maps
    a method reads (min-depth pyramid, cone map) come from the cache. ``volume``: the
    patch's volume mode (the height volume's sides drawn too; docs/methods.md)."""
    scene = setting.scene
    depth = depth_map(scene, cache)
    check_memory(setting, depth.shape, truth=False)
    albedo = albedo_map(scene, max(depth.shape), cache) if setting.image else None
    frame, light = requests(setting)
    geometry = scene.surface.geometry(surface_of(scene, cache), volume)
    return draw_on(setting, depth, method, params, cache, frame, light, geometry, albedo)


def draw_on(setting: Setting, depth: np.ndarray, method: str | Path, params: dict[str, Any],
            cache: Cache, frame, light, geometry, albedo: np.ndarray | None = None):
    """Draw ``method`` on the map ``depth`` (the setting's own or another, like the grader's
    constant maps) with the renderer of the process, the auxiliary maps the method reads
    (min-depth pyramid, cone map) from the cache, set once per map: (buffers, stats)."""
    r = renderer()
    hf = r.heightfield(depth, albedo)
    for kind in r.aux_kinds(method, surface=setting.scene.surface.periodic_u):
        if kind not in hf.aux:
            r.set_aux(hf, kind, aux_map(depth, kind, cache))
    return r.draw(hf, frame, light, method, params, geometry=geometry)


def metric_options(setting: Setting, image: bool | None = None):
    """What the metrics of a render of ``setting`` compare: shadows where the scene
    exercises them, the hard-light disagreement for a light of radius 0, and shaded-image
    metrics where the scene asks for them (``image`` overrides that)."""
    from study.core import metrics

    light = setting.light
    return metrics.MetricOptions(
        shadows=setting.shadows,
        hard_light=light is not None and light.angular_radius == 0,
        image=setting.image if image is None else image,
        light_dir=None if light is None else tuple(float(c) for c in light.direction()),
    )


def score(setting: Setting, truth, bufs: dict[str, np.ndarray], cache: Cache,
          image: bool | None = None, timing: dict[str, Any] | None = None) -> dict[str, Any]:
    """The metrics (docs/metrics.md) of one POM render of ``setting`` against its ``truth``
    (:class:`study.core.truth.Truth`): the one place that turns a setting into metric inputs."""
    from study.core import metrics

    scene = setting.scene
    if scene.surface.scored_by_view_angle:  # + uv_err_world_mean/_p95, local texel size
        from study.core import curved

        return curved.compute(truth.buffers, bufs, surface_of(scene, cache), setting.camera,
                              depth_map(scene, cache).shape, scene.depth_scale,
                              metric_options(setting, image), timing=timing)
    return metrics.compute(truth.buffers, bufs, depth_map(scene, cache).shape,
                           scene.depth_scale, scene.patch_size,
                           metric_options(setting, image), timing=timing)


# -- the verbs ---------------------------------------------------------------------------


@dataclass(frozen=True)
class RenderRequest:
    """What ``pom-study render`` draws (study/cli/render.py fills every field): ``scene`` a
    scene name or file, ``view``/``light`` names (None: the scene's first), ``method`` a
    name or a .glsl file, ``params`` its NAME=VALUE pairs as typed, ``volume`` the patch's
    volume mode (the height volume's sides drawn too: correct silhouettes), ``out`` the
    folder; ``cache_dir`` (None: the default) and ``no_cache`` the cache's."""

    scene: str
    view: str | None
    light: str | None
    method: str
    params: tuple[str, ...]
    volume: bool
    out: str
    cache_dir: str | None
    no_cache: bool


@dataclass(frozen=True)
class TruthRequest:
    """What ``pom-study truth`` traces (study/cli/truth.py fills every field): the scene,
    view and light as for :class:`RenderRequest`, ``spp`` samples per pixel, ``mesh_refine``
    sub-cells per texel cell of the truth mesh, ``out`` the folder, and the cache's."""

    scene: str
    view: str | None
    light: str | None
    spp: int
    mesh_refine: int
    out: str
    cache_dir: str | None
    no_cache: bool


def _setting_of(scene_ref: str, view: str | None, light: str | None, **truth: int) -> Setting:
    """The :class:`Setting` of a scene (name or file) and its view and light names (None:
    the first); ``truth``: the Setting's truth options (``truth_spp``, ``mesh_refine``)."""
    from study.core.scene import load_scene

    scene = load_scene(scene_ref)
    return Setting(scene, pick(scene.views, view, "view", scene),
                   pick(scene.lights, light, "light", scene), **truth)


def parse_params(pairs: list[str]) -> dict[str, Any]:
    """``["steps=32", "shadow_bias=0.01"]`` -> ``{"steps": 32, "shadow_bias": 0.01}``; a
    pair that is not NAME=VALUE is a :class:`UsageError`."""
    out: dict[str, Any] = {}
    for pair in pairs:
        if "=" not in pair:
            raise UsageError(f"--param {pair!r}: expected NAME=VALUE")
        name, value = pair.split("=", 1)
        try:
            out[name.strip()] = json.loads(value)
        except ValueError:
            raise UsageError(f"--param {pair!r}: {value!r} is not a number or true/false") from None
    return out


def method_option(method: str, option: str = "--method"):
    """:func:`pom_gl.method_info` of a method given as ``option``: an unknown built-in name is
    a :class:`UsageError` (exit 2); a method file that is missing, refused or unreadable
    stays a ValueError (exit 1), naming the option either way."""
    import pom_gl
    from pom_gl.methods import is_method_path

    try:
        return pom_gl.method_info(method)
    except pom_gl.ShaderError as exc:
        kind = ValueError if is_method_path(method) else UsageError
        raise kind(f"{option} {method}: {exc}") from None


def render_main(request: RenderRequest) -> int:
    """``pom-study render``: the POM buffers of one view, written to ``request.out``."""
    import pom_gl
    from study.core.cache import Cache
    from study.core.paths import check_outputs, output_dir, reading

    cache = Cache(request.cache_dir, enabled=not request.no_cache)
    # the render reads no truth: the Setting's truth options stay its own (as before)
    setting = _setting_of(request.scene, request.view, request.light)
    params = parse_params(list(request.params))
    info = method_option(request.method)
    reading(*info.sources)  # the method file and its includes are inputs too
    with as_usage(pom_gl.ParamError):  # a name the method lacks, a value out of its range
        pom_gl.check_params(info, params, "--param")
    name = _render_name(setting, info, request)
    out = output_dir(request.out, "--out")
    check_outputs(out, [f"{name}.exr", f"{name}.json", "depth.npy", f"{name}.png"], "--out")
    try:
        bufs, stats = render_pom(setting, request.method, params, cache, volume=request.volume)
    except pom_gl.ShaderError as exc:  # a file that does not compile
        raise ValueError(f"--method {request.method}: {exc}") from None
    meta = {
        "entry": "volume" if request.volume else "quad",
        "camera": setting.camera.to_json(),
        "light": None if setting.light is None else setting.light.to_json(),
        "depth_scale": setting.scene.depth_scale,
        "patch_size": setting.scene.patch_size,
        "surface": setting.scene.surface.kind,
        "scene": str(setting.scene.path),
        "scene_hash": hash_inputs(setting.scene)[:16],
        **{k: v for k, v in stats.items() if _jsonable(v)},
    }
    path = buffers_mod.save(out / f"{name}.exr", bufs, meta)
    buffers_mod.save_depth(out, depth_map(setting.scene, cache))
    png = buffers_mod.save_png(out / f"{name}.png", buffers_mod.picture(bufs))
    print(f"{setting.label()}: {stats.get('method')} {json.dumps(stats.get('params', {}))}")
    print(f"wrote {path}, {path.with_suffix('.json')}, {out / 'depth.npy'}, {png}")
    return 0


def _render_name(setting: Setting, info, request: RenderRequest) -> str:
    """The name of ``render``'s outputs (``NAME.exr``, ``.json``, ``.png``): the method's
    (a file's stem); the volume mode refused where it cannot apply (a curved surface, a
    method without side entry: docs/methods.md, Side entry)."""
    import pom_gl
    from study.core.paths import OutputError, check_name

    if request.volume and not setting.scene.surface.has_volume:
        raise UsageError(f"--volume: {setting.scene.path} is a {setting.scene.surface.kind}; "
                         "the volume mode is the patch's")
    if request.volume and not info.side_entry:
        able = [m for m in pom_gl.list_methods() if pom_gl.method_info(m).side_entry]
        raise UsageError(f"--volume: --method {request.method} does not support side entry "
                         f"(docs/methods.md, Side entry); methods that do: {', '.join(able)}")
    try:
        return check_name(info.name, f"--method {request.method}: the outputs' name")
    except OutputError as exc:
        raise UsageError(str(exc)) from None


def _jsonable(v: Any) -> bool:
    try:
        json.dumps(v)
        return True
    except TypeError:
        return False


def truth_main(request: TruthRequest) -> int:
    """``pom-study truth``: the sweep's truth of one view, written to ``request.out``."""
    from study.core import truth
    from study.core.cache import Cache
    from study.core.paths import check_outputs, output_dir
    from study.core.variant import active_variant

    cache = Cache(request.cache_dir, enabled=not request.no_cache)
    setting = _setting_of(request.scene, request.view, request.light,
                          truth_spp=request.spp, mesh_refine=request.mesh_refine)
    check_outputs(output_dir(request.out, "--out"),
                  ["truth.exr", "truth.json", "depth.npy", "truth.png"], "--out")
    print(active_variant(cache).line())
    # the sweep's recipe (truth_of): the same buffers, from the same cache entry
    paths = truth.save_truth(request.out, truth_of(setting, cache), depth_map(setting.scene, cache))
    for p in paths.values():
        print(f"wrote {p}")
    return 0


# -- the reference floor -----------------------------------------------------------------

FLOOR_SOURCES = CODE_SOURCES


def exact_lit(depth: np.ndarray, depth_scale: float, light_dir: np.ndarray,
              uv: np.ndarray) -> np.ndarray:
    """The exact hard-shadow answer (:func:`pom_gl.reference.exact_shadow`, the truth's)
    from the points ``uv`` (P, 2), each on the surface at ``D(uv)``: (P,) bool, True = the
    light ray escapes. ``depth`` (H, W) float32; ``light_dir`` (3,) unit, toward the light in
    the world (the walk takes it in the UV tangent space, :func:`pom_gl.patch.to_method`:
    the same on a square patch); a light below the patch's plane lights nothing (the frame
    agrees)."""
    from pom_gl import patch, reference

    light_dir = np.asarray(light_dir, np.float64)
    uv = np.asarray(uv, np.float64).reshape(-1, 2)
    if light_dir[2] <= 0 or not len(uv):
        return np.zeros(len(uv), dtype=bool)
    return ~reference.exact_shadow(depth, uv, patch.to_method(light_dir, depth.shape),
                                   depth_scale)


def shadow_floor_disagree(depth: np.ndarray, depth_scale: float, light_dir: np.ndarray,
                          truth_buffers: dict[str, np.ndarray]) -> float | None:
    """The truth's hard-shadow visibility against the exact shadow ray on the bilinear
    surface (:func:`exact_lit`) from the truth's own visible points (its ``uv``, at depth
    ``D(uv)``): the fraction of the truth's covered pixels whose lit/unlit state
    (visibility > 0.5) differs. None where the truth covers nothing.
    ``depth`` (H, W) float32; ``light_dir`` (3,) unit, toward the light in the world."""
    covered = truth_buffers["coverage"]
    if not covered.any():
        return None
    lit = exact_lit(depth, depth_scale, light_dir, truth_buffers["uv"][covered])
    return float(((truth_buffers["visibility"][covered] > 0.5) != lit).mean())


def shadow_own_disagree(depth: np.ndarray, depth_scale: float, light_dir: np.ndarray,
                        bufs: dict[str, np.ndarray]) -> dict[str, Any]:
    """The light march's own hard-shadow error, the view's taken out (docs/metrics.md,
    ``own``): over a POM render's covered pixels that face the light by its own normal
    (``bufs["normal"]``, world), the fraction whose lit state (visibility > 0.5) differs from
    the exact shadow ray (:func:`exact_lit`) cast from the render's own visible point (its
    ``uv``, on the surface at ``D(uv)``). Keys: ``own`` (None where no covered pixel faces
    the light), ``own_missed`` / ``own_acne`` (the same fraction split: lit where the exact
    ray is blocked, dark where it escapes) and ``own_px`` (the pixels compared).
    ``depth`` (H, W) float32; ``light_dir`` (3,) unit, toward the light in the world."""
    from study.core import metrics

    ld = np.asarray(light_dir, np.float64)
    cov = bufs["coverage"].astype(bool)
    facing = np.zeros(cov.shape, bool)
    facing[cov] = metrics.faces_light(bufs["normal"][cov], ld)
    px = int(facing.sum())
    if not px:
        return {"own": None, "own_missed": None, "own_acne": None, "own_px": 0}
    lit = bufs["visibility"][facing] > 0.5
    exact = exact_lit(depth, depth_scale, ld, bufs["uv"][facing])
    return {"own": float((lit != exact).mean()), "own_missed": float((lit & ~exact).mean()),
            "own_acne": float((~lit & exact).mean()), "own_px": px}


def exact_reference(depth: np.ndarray, depth_scale: float, camera, light_dir,
                    patch_size: float = 1.0) -> dict[str, np.ndarray]:
    """The exact reference of one view: every pixel-center ray walked exactly on the
    bilinear surface (:func:`pom_gl.reference.surface_hit`; ``covered``, ``uv``, ``depth``,
    ``ill`` per pixel, (H, W)[, 2]) and, for a ``light_dir`` (3,) toward the light, ``lit``
    (H, W) bool: the exact shadow ray from each exact point (facing by the exact normal),
    False where the walk covers nothing or the light is below the patch's plane. One per
    view, shared by every truth compared with it (:func:`truth_residual`)."""
    from pom_gl import patch, reference
    from study.core import metrics

    o, d = camera.primary_rays()
    hit = reference.surface_hit(depth, o, d, depth_scale,
                                patch.patch_extent(patch_size, depth.shape))
    out = {k: hit[k] for k in ("covered", "uv", "depth", "ill")}
    if light_dir is not None:
        ld = np.asarray(light_dir, np.float64)
        cov = hit["covered"]
        lit = np.zeros(cov.shape, bool)
        if ld[2] > 0 and cov.any():
            uv, dep = hit["uv"][cov], hit["depth"][cov]
            facing = metrics.surface_normal(depth, uv, depth_scale) @ ld > 0
            lit[cov] = facing & ~reference.exact_shadow(
                depth, uv, patch.to_method(ld, depth.shape), depth_scale, dep)
        out["lit"] = lit
    return out


def truth_residual(depth: np.ndarray, depth_scale: float, camera, light_dir,
                   truth_buffers: dict[str, np.ndarray], patch_size: float = 1.0,
                   prefix: str = "truth_exact",
                   ill_pixels: list | None = None,
                   exact: dict[str, np.ndarray] | None = None) -> dict[str, Any]:
    """The truth against the exact reference of the bilinear surface, per view
    (:func:`exact_reference`, or ``exact``, one already made for this view and light).
    Keys (``prefix`` + ...): ``_uv_p50`` / ``_uv_p99`` / ``_uv_max`` (texels, over pixels both
    cover and the exact walk finds well-conditioned), ``_coverage_mismatch`` (pixels),
    ``_ill_px`` (rays the exact walk flags tangent to a cell: counted, not compared) and
    ``_shadow_disagree`` (for a ``light_dir`` (3,) toward the light, else None: the fraction
    of the truth's covered pixels whose lit state, visibility > 0.5, differs from the exact
    shadow ray's, where both cover). ``ill_pixels``: a list the (row, column) of every
    ill-conditioned ray is appended to."""
    from study.core import metrics

    if exact is None:
        exact = exact_reference(depth, depth_scale, camera, light_dir, patch_size)
    cov = truth_buffers["coverage"].astype(bool)
    both = cov & exact["covered"]
    good = both & ~exact["ill"]
    if ill_pixels is not None:
        ill_pixels.extend((int(r), int(c)) for r, c in zip(*np.nonzero(exact["ill"]),
                                                          strict=True))
    err = metrics.uv_error_texels(truth_buffers["uv"][good], exact["uv"][good], depth.shape)
    p50, p99 = np.percentile(err, [50, 99]) if err.size else (None, None)
    out: dict[str, Any] = {
        f"{prefix}_uv_p50": None if p50 is None else float(p50),
        f"{prefix}_uv_p99": None if p99 is None else float(p99),
        f"{prefix}_uv_max": float(err.max()) if err.size else None,
        f"{prefix}_coverage_mismatch": int((cov != exact["covered"]).sum()),
        f"{prefix}_ill_px": int(exact["ill"].sum()),
        f"{prefix}_shadow_disagree": None,
    }
    if light_dir is not None and "visibility" in truth_buffers and cov.any():
        differ = (truth_buffers["visibility"][both] > 0.5) != exact["lit"][both]
        out[f"{prefix}_shadow_disagree"] = float(differ.sum() / cov.sum())
    return out


def reference_floor(setting: Setting, cache: Cache, truth=None) -> dict[str, Any] | None:
    """How far the references agree with each other, for one patch setting (cached; None
    for a curved surface, whose truth mesh samples the map only at its vertices):

    ``mesh_floor_max`` / ``mesh_floor_mean``: the truth mesh's deviation from the bilinear
    surface (depth units); ``gl_mesh_coverage_mismatch``: pixels where the same mesh drawn
    as GL geometry and Mitsuba's truth disagree on coverage; ``gl_mesh_uv_p95`` /
    ``gl_mesh_uv_max``: their UV difference in texels over pixels both cover;
    ``shadow_floor_disagree``: for a hard light, the mesh truth's shadows (Mitsuba's rays
    on the mesh, the truth before its points are made exact) against the exact shadow ray
    from its own points (:func:`shadow_floor_disagree`), None otherwise;
    ``normal_floor_mean_deg`` / ``normal_floor_max_deg``: the mesh truth's facet normal
    against the exact normal of the surface function at its visible points
    (:func:`study.core.metrics.normal_floor`); ``truth_hit_*`` and ``mesh_hit_*``: the
    truth and the mesh truth against the exact reference (:func:`truth_residual`); the
    truth is the exact walk from Mitsuba's coverage, so the mesh's cost shows in the latter.
    """
    from study.core import mesh as mesh_mod
    from study.core import metrics

    if not setting.scene.surface.measures_floor:
        return None  # the GL mesh pass covers by +z facing: a patch-only check
    inputs = {"setting": setting}

    def compute() -> dict[str, Any]:
        t = truth if truth is not None else truth_of(setting, cache)
        scene = setting.scene
        depth = depth_map(scene, cache)
        mesh = mesh_mod.build_mesh(depth, scene.depth_scale, scene.patch_size,
                                   refine=setting.mesh_refine, cache=cache)
        frame, _ = requests(setting)
        bufs, _ = renderer().render_mesh(
            mesh.vertices, mesh.faces, mesh.uv, mesh.normals, frame.view, frame.proj,
            frame.eye, frame.width, frame.height,
        )
        both = bufs["coverage"] & t.buffers["coverage"]
        err = metrics.uv_error_texels(bufs["uv"][both], t.buffers["uv"][both], depth.shape)
        light = setting.light
        hard = (setting.shadows and light is not None and light.angular_radius == 0
                and "visibility" in t.buffers)
        mesh_truth = truth_of(setting, cache, exact=False)  # the truth before the exact stage
        shadow_floor = (shadow_floor_disagree(depth, scene.depth_scale, light.direction(),
                                              mesh_truth.buffers) if hard else None)
        return {
            "scene": scene.name, "view": setting.view.name,
            "elevation": setting.view.elevation, "azimuth": setting.view.azimuth,
            "light": setting.light.name if setting.light else None,
            "mesh_faces": mesh.face_count,
            "mesh_floor_max": mesh.stats.get("floor_max"),
            "mesh_floor_mean": mesh.stats.get("floor_mean"),
            "truth_covered_px": int(t.buffers["coverage"].sum()),
            "gl_mesh_coverage_mismatch": int((bufs["coverage"] != t.buffers["coverage"]).sum()),
            "gl_mesh_uv_p95": float(np.percentile(err, 95)) if err.size else None,
            "gl_mesh_uv_max": float(err.max()) if err.size else None,
            "shadow_floor_disagree": shadow_floor,
            **metrics.normal_floor(mesh_truth.buffers, depth, scene.depth_scale),
            **_residuals(setting, depth, t, mesh_truth, hard),
        }

    return cache.json("floor", inputs, FLOOR_SOURCES, compute, validate=_check_floor)


RESIDUAL_KEYS = tuple(f"{who}_hit_{what}" for who in ("truth", "mesh")
                      for what in ("uv_p50", "uv_p99", "uv_max", "coverage_mismatch", "ill_px",
                                   "shadow_disagree"))
FLOOR_KEYS = ("scene", "view", "mesh_faces", "mesh_floor_max", "mesh_floor_mean",
              "truth_covered_px", "gl_mesh_coverage_mismatch", "gl_mesh_uv_p95",
              "gl_mesh_uv_max", "shadow_floor_disagree", "normal_floor_mean_deg",
              "normal_floor_max_deg", *RESIDUAL_KEYS)


def _residuals(setting: Setting, depth: np.ndarray, truth, mesh_truth,
               hard: bool) -> dict[str, Any]:
    """:func:`truth_residual` of the setting's truth (``truth_hit_*``) and of its truth
    before the exact refinement, ``mesh_truth`` (``mesh_hit_*``), shadows for a hard light
    only."""
    scene = setting.scene
    light_dir = setting.light.direction() if hard else None
    exact = exact_reference(depth, scene.depth_scale, setting.camera, light_dir,
                            scene.patch_size)  # once, for both truths
    out = truth_residual(depth, scene.depth_scale, setting.camera, light_dir, truth.buffers,
                         scene.patch_size, prefix="truth_hit", exact=exact)
    out.update(truth_residual(depth, scene.depth_scale, setting.camera, light_dir,
                              mesh_truth.buffers, scene.patch_size, prefix="mesh_hit",
                              exact=exact))
    return out


def _check_floor(value: Any) -> None:
    """Schema of a cached reference floor (raises BadEntry: it is measured again)."""
    require_keys(value, FLOOR_KEYS, "floor")
    require_numbers(value, FLOOR_KEYS[2:], "floor")
