"""Scenes: TOML files in ``scenes/`` loaded into frozen dataclasses with strict validation.

A scene file names one heightfield (a generator with parameters and a seed, an image file,
or a photographed texture), ``invert``, ``depth_scale``, ``patch_size``, an albedo, its
``[[views]]`` and ``[[lights]]``, and what it ``[exercises]``. A preset file
(``kind = "preset"``) names the scenes, methods and step counts of a sweep. Every key is
checked: an unknown key, a wrong type or a value out of range raises :class:`SceneError`
naming the file, the key, the value and what is allowed; a misspelled key suggests the
closest valid one. The full format is in ``docs/scenes.md``.
"""

from __future__ import annotations

import difflib
import hashlib
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from study.core.cache import KEY, KEY_SKIP
from study.core.camera import Camera, direction_from_angles
from study.core.heightfield import NODATA_FILLS
from study.core.paths import SCENES_DIR, reading
from study.core.schema import Field, SceneError, check_table, fmt_value
from study.core.surfaces import Surface, parse_surface
from study.core.surfaces.patch import Patch


def _file_key(path: Path | None) -> str | None:
    """How a content key sees an input image's path: its suffix (which decoder reads it);
    its bytes are in ``file_sha256``, and where it lies or how it was spelled is no input."""
    return None if path is None else path.suffix.lower()


@dataclass(frozen=True)
class HeightfieldSpec:
    """Where the depth map comes from: exactly one of a generator, a file or a named
    photographed texture (scikit-image's ``brick``, ``gravel``, ``grass``)."""

    generator: str | None = None
    file: Path | None = field(default=None, metadata={KEY: _file_key})
    texture: str | None = None
    resolution: int | None = 256  # None: a file's native size
    seed: int = 0
    params: tuple[tuple[str, Any], ...] = ()
    invert: bool = False
    file_sha256: str | None = None  # the file's bytes when loaded: cache keys see an edit
    nodata: float | None = None  # a file's texels of this value (and NaN) are nodata
    nodata_fill: str = "nearest"  # "nearest" valid texel, or "refuse"
    elevation: bool = False  # a file of heights in data units (texel_size given)

    def params_dict(self) -> dict[str, Any]:
        return dict(self.params)


@dataclass(frozen=True)
class AlbedoSpec:
    """Albedo: a constant RGB, a checkerboard (``checker`` squares per side), an image file,
    or a photographed texture; linear RGB in [0, 1]."""

    constant: tuple[float, float, float] | None = (0.8, 0.8, 0.8)
    checker: int | None = None
    file: Path | None = field(default=None, metadata={KEY: _file_key})
    texture: str | None = None
    file_sha256: str | None = None  # the file's bytes when loaded: cache keys see an edit


@dataclass(frozen=True)
class View:
    """A camera on an orbit around the patch center."""

    name: str
    elevation: float
    azimuth: float = 0.0
    distance: float = 2.0
    fov: float = 40.0
    width: int = 128
    height: int = 128

    def camera(self, patch_size: float = 1.0) -> Camera:
        return Camera.from_orbit(
            self.elevation, self.azimuth, self.distance, self.fov, self.width, self.height,
            patch_size=patch_size,
        )


@dataclass(frozen=True)
class Light:
    """Directional light. ``elevation``/``azimuth`` give the direction *toward* the light;
    ``angular_radius`` in degrees (0 = hard shadows); ``irradiance`` E."""

    name: str
    elevation: float
    azimuth: float = 0.0
    irradiance: float = 3.0
    angular_radius: float = 0.0

    def direction(self) -> np.ndarray:
        """(3,) float64 unit vector toward the light."""
        return direction_from_angles(self.elevation, self.azimuth)

    def to_json(self) -> dict:
        return {
            "name": self.name,
            "direction": [float(c) for c in self.direction()],
            "irradiance": self.irradiance,
            "angular_radius_deg": self.angular_radius,
        }


@dataclass(frozen=True)
class Exercises:
    """What a scene exercises; what it does not declare is not computed."""

    shadows: bool = True
    soft_shadows: bool = False
    image_metrics: bool = False


@dataclass(frozen=True)
class Scene:
    """A loaded scene. Its content keys (the cache) see what it says, not where its file
    lies: ``path`` is left out of them, an image file's path is its suffix and its bytes'
    sha256, so a scene spelled ``tiny.toml``, ``./tiny.toml`` or by its absolute path makes
    the same products."""

    name: str
    path: Path = field(metadata={KEY: KEY_SKIP})
    heightfield: HeightfieldSpec
    depth_scale: float = 0.08
    patch_size: float = 1.0
    albedo: AlbedoSpec = field(default_factory=AlbedoSpec)
    views: tuple[View, ...] = ()
    lights: tuple[Light, ...] = ()
    exercises: Exercises = field(default_factory=Exercises)
    description: str = ""
    surface: Surface = field(default_factory=Patch)

    @property
    def view_size(self) -> float:
        """World length of one unit of a view's ``distance``: ``patch_size`` on the patch,
        the bounding-sphere diameter of a curved surface (:meth:`Surface.view_size`)."""
        return self.surface.view_size(self.patch_size)


# ---------------------------------------------------------------------------------------
# Loading and validation
# ---------------------------------------------------------------------------------------

SCENE_KEYS = {
    "kind": Field("str", "scene", choices=("scene",)),
    "name": Field("str"),
    "description": Field("str", ""),
    "depth_scale": Field("float", 0.08, lo=0.0, hi=1.0, lo_open=True),
    # measured (docs/truth.md): GL covers the pixels the truth does down to 1e-13 at the
    # closest allowed view (distance 1e-5) and 1e-17 at distance 2; float32 products of the
    # GL camera underflow below (1e-14: 81% of the pixels lost; 1e-20: all); 1e-6 keeps a margin
    "patch_size": Field("float", 1.0, lo=1e-6, hi=1e4),
    "invert": Field("bool", False),
}
SCENE_TABLES = ("heightfield", "albedo", "exercises", "views", "lights", "surface")

HEIGHTFIELD_KEYS = {
    "generator": Field("str"),
    "file": Field("str"),
    "texture": Field("str"),
    # default: 256 for a generator or a texture, a file's native size (docs/own_maps.md)
    "resolution": Field("int", None, lo=1, hi=8192),
    "seed": Field("int", 0, lo=0),
    # a file's elevation model (docs/own_maps.md): nodata texels and physical units
    "nodata": Field("float"),
    "nodata_fill": Field("str", "nearest", choices=NODATA_FILLS),
    "texel_size": Field("float", lo=0.0, lo_open=True, hi=1e9),
    "height_range": Field("float", lo=0.0, lo_open=True, hi=1e9),
}
FILE_ONLY_KEYS = ("nodata", "nodata_fill", "texel_size", "height_range")
DEFAULT_RESOLUTION = 256  # a generator's or a texture's, when the scene gives none
ALBEDO_KEYS = {
    "constant": Field("rgb"),
    "checker": Field("int", lo=1, hi=1024),
    "file": Field("str"),
    "texture": Field("str"),
}
EXERCISE_KEYS = {
    "shadows": Field("bool", True),
    "soft_shadows": Field("bool", False),
    "image_metrics": Field("bool", False),
}
VIEW_KEYS = {
    "name": Field("str", required=True),
    "elevation": Field("float", lo=0.0, hi=90.0, lo_open=True, required=True),
    "azimuth": Field("float", 0.0, lo=-360.0, hi=360.0),
    # measured (docs/truth.md): GL and the truth cover the same pixels down to a distance
    # of 1e-6 patch sizes and a fov of 1e-7 deg; the floors keep a margin of 10 and 100
    "distance": Field("float", 2.0, lo=1e-5, hi=1e4),
    "fov": Field("float", 40.0, lo=1e-5, hi=179.0),
    "width": Field("int", 128, lo=1, hi=8192),
    "height": Field("int", 128, lo=1, hi=8192),
}
LIGHT_KEYS = {
    "name": Field("str", required=True),
    "elevation": Field("float", lo=0.0, hi=90.0, lo_open=True, required=True),
    "azimuth": Field("float", 0.0, lo=-360.0, hi=360.0),
    "irradiance": Field("float", 3.0, lo=0.0, lo_open=True, hi=1e6),
    "angular_radius": Field("float", 0.0, lo=0.0, hi=45.0),
}
PHOTO_TEXTURES = ("brick", "gravel", "grass")
# Arrays and tables a scene or preset file may nest: the files in scenes/ go 2
# deep (views -> a view); tomllib recurses per level and overflows the stack near 300.
MAX_TOML_DEPTH = 32


def _read_toml(path: Path) -> dict[str, Any]:
    """A scene or preset file's table. UTF-8, with or without the byte-order mark some
    editors write first (TOML itself has none: tomllib called it malformed)."""
    reading(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise SceneError(f"{path}: no such scene file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneError(f"{path}: cannot read ({exc})") from None
    too_deep = SceneError(f"{path}: arrays or tables nested too deeply: expected at most "
                          f"{MAX_TOML_DEPTH} levels")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{path}: malformed TOML: {exc}") from None
    except RecursionError:  # tomllib recurses once per level: hundreds of [[[... end here
        raise too_deep from None
    if _nesting_depth(data) > MAX_TOML_DEPTH:
        raise too_deep
    return data


def _nesting_depth(value: Any) -> int:
    """How many arrays and tables deep ``value`` goes below the document (``x = [[1]]``:
    2), walked without recursion so no depth can overflow the stack."""
    deepest = 0
    stack = [(value, 0)]
    while stack:
        item, depth = stack.pop()
        children = item.values() if isinstance(item, dict) else item if isinstance(
            item, list) else None
        if children is not None:
            deepest = max(deepest, depth)
            stack.extend((child, depth + 1) for child in children)
    return deepest


def _exactly_one(table: dict[str, Any], keys: tuple[str, ...], where: str) -> str:
    given = [k for k in keys if table.get(k) is not None]
    if len(given) != 1:
        raise SceneError(
            f"{where}: give exactly one of {', '.join(keys)} (got "
            f"{', '.join(given) if given else 'none'})"
        )
    return given[0]


def _resolve_file(path: Path, value: str, where: str) -> Path:
    """The file ``value`` of the scene file ``path``, relative to the scene's folder, as
    an absolute path: the one place a scene's path is resolved, so the bytes hashed here
    (``file_sha256``) and those loaded later come from this same file, whatever the
    working folder."""
    p = Path(value)
    if not p.is_absolute():
        p = path.parent / p
    p = p.resolve()
    if not p.exists():
        raise SceneError(f"{where} = {fmt_value(value)}: no such file {p}")
    if not p.is_file():
        what = "is a directory" if p.is_dir() else "is not a regular file"
        raise SceneError(f"{where} = {fmt_value(value)}: {p} {what}, not a file")
    reading(p)
    return p


def _file_sha256(path: Path | None, where: str) -> str | None:
    """sha256 of an input image's bytes (None without a file). It is part of the scene, so
    every cache key of the scene's products changes when the image is edited in place (a
    key of its path alone would serve the old image's rows)."""
    if path is None:
        return None
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError as exc:
        raise SceneError(f"{where}: cannot read {path}: {exc.strerror or exc}") from None


def _safe_name(value: str, where: str) -> str:
    """A name that becomes a path component of the outputs (study.core.paths.check_name)."""
    from study.core.paths import OutputError, check_name

    try:
        return check_name(value, where)
    except OutputError as exc:
        raise SceneError(str(exc)) from None


def _named_list(items: Any, schema: dict[str, Field], where: str, cls: type) -> tuple:
    if not isinstance(items, list):
        raise SceneError(f"{where}: expected an array of tables ([[{where.split('.')[-1]}]])")
    out = []
    names: set[str] = set()
    for i, item in enumerate(items):
        fields = check_table(item, schema, f"{where}[{i}]")
        _safe_name(fields["name"], f"{where}[{i}].name")
        if fields["name"] in names:
            raise SceneError(f"{where}[{i}].name = {fmt_value(fields['name'])}: duplicate name")
        names.add(fields["name"])
        out.append(cls(**fields))
    return tuple(out)


def _heightfield_params(hf: dict[str, Any], source: str, where: str) -> dict[str, Any]:
    """The generator's validated parameters (empty for a file or a texture); SceneError for
    an unknown generator, a bad parameter, or parameters without a generator."""
    params: dict[str, Any] = {}
    if source == "generator":
        from study.core import heightfield as hfmod

        if hf["generator"] not in hfmod.GENERATORS:
            near = difflib.get_close_matches(hf["generator"], list(hfmod.GENERATORS), n=1)
            hint = f" (did you mean '{near[0]}'?)" if near else ""
            raise SceneError(
                f"{where}: heightfield.generator = {fmt_value(hf['generator'])}{hint}: expected one "
                f"of {', '.join(sorted(hfmod.GENERATORS))}"
            )
        try:
            params = hfmod.validate_params(
                hf["generator"], hf.get("params") or {}, f"{where}: heightfield.params"
            )
        except ValueError as exc:
            raise SceneError(str(exc)) from None
    elif hf.get("params"):
        raise SceneError(f"{where}: heightfield.params only applies to a generator")
    return params


def _parse_heightfield(data: dict[str, Any], path: Path, invert: bool,
                       where: str) -> HeightfieldSpec:
    """The required [heightfield] table: exactly one of generator, file or texture."""
    if "heightfield" not in data:
        raise SceneError(f"{where}: missing required table [heightfield]")
    hf_raw = data["heightfield"]
    hf = check_table(hf_raw, HEIGHTFIELD_KEYS, f"{where}: heightfield", extra=("params",))
    source = _exactly_one(hf, ("generator", "file", "texture"), f"{where}: heightfield")
    params = _heightfield_params(hf, source, where)
    if source == "texture" and hf["texture"] not in PHOTO_TEXTURES:
        raise SceneError(
            f"{where}: heightfield.texture = {fmt_value(hf['texture'])}: expected one of "
            f"{', '.join(PHOTO_TEXTURES)}"
        )
    for key in FILE_ONLY_KEYS:
        if key in hf_raw and source != "file":
            raise SceneError(f"{where}: heightfield.{key} = {fmt_value(hf[key])}: only applies "
                             f"to a file, not a {source}")
    if hf["height_range"] is not None and hf["texel_size"] is None:
        raise SceneError(f"{where}: heightfield.height_range = {fmt_value(hf['height_range'])}: "
                         "needs heightfield.texel_size (metres per texel) to give the depth "
                         "scale")
    file = _resolve_file(path, hf["file"], f"{where}: heightfield.file") if hf["file"] else None
    resolution = hf["resolution"]
    if resolution is None and source != "file":
        resolution = DEFAULT_RESOLUTION
    return HeightfieldSpec(
        generator=hf["generator"],
        file=file,
        texture=hf["texture"],
        resolution=resolution,
        seed=hf["seed"],
        params=tuple(sorted(params.items())),
        invert=invert,
        file_sha256=_file_sha256(file, f"{where}: heightfield.file"),
        nodata=hf["nodata"],
        nodata_fill=hf["nodata_fill"],
        elevation=hf["texel_size"] is not None,
    )


def _depth_scale(data: dict[str, Any], spec: HeightfieldSpec, given: float,
                 where: str) -> float:
    """The scene's ``depth_scale``: as given, or derived from an elevation model's physical
    units, the volume's depth in UV units of the long side: ``height_range / (texel_size *
    long side in texels)`` (the file's own texels; resampling changes neither)."""
    hf = data["heightfield"]
    if not spec.elevation:
        return given
    if "depth_scale" in data:
        raise SceneError(f"{where}: depth_scale = {fmt_value(data['depth_scale'])}: give either "
                         "depth_scale or heightfield.texel_size (with height_range), not both: "
                         "the units give the depth scale")
    from study.core import heightfield as hfmod

    try:
        shape, lo, hi = hfmod.elevation_extent(spec.file, spec.nodata)
    except ValueError as exc:
        raise SceneError(f"{where}: heightfield.file: {exc}") from None
    texel = float(hf["texel_size"])
    height = hf.get("height_range")
    if height is None:
        height = hi - lo
        if height <= 0:
            raise SceneError(f"{where}: heightfield.file {spec.file}: every valid texel holds "
                             f"{lo:g}, so the heights span 0; give heightfield.height_range "
                             "(metres)")
    long_side = max(shape)
    scale = float(height) / (texel * long_side)
    if not 0.0 < scale <= 1.0:
        raise SceneError(f"{where}: depth_scale = height_range / (texel_size * long side) = "
                         f"{height:g} / ({texel:g} * {long_side}) = {scale:.6g}: expected "
                         "(0, 1]; check heightfield.texel_size (metres per texel) and "
                         "height_range (metres)")
    return scale


def _parse_albedo(data: dict[str, Any], path: Path, where: str) -> AlbedoSpec:
    """The [albedo] table (default: constant 0.8 gray): exactly one of constant, checker,
    file or texture."""
    al = check_table(data.get("albedo", {"constant": [0.8, 0.8, 0.8]}), ALBEDO_KEYS,
                      f"{where}: albedo")
    _exactly_one(al, ("constant", "checker", "file", "texture"), f"{where}: albedo")
    if al["texture"] is not None and al["texture"] not in PHOTO_TEXTURES:
        raise SceneError(
            f"{where}: albedo.texture = {fmt_value(al['texture'])}: expected one of "
            f"{', '.join(PHOTO_TEXTURES)}"
        )
    file = _resolve_file(path, al["file"], f"{where}: albedo.file") if al["file"] else None
    return AlbedoSpec(
        constant=al["constant"],
        checker=al["checker"],
        file=file,
        texture=al["texture"],
        file_sha256=_file_sha256(file, f"{where}: albedo.file"),
    )


def _parse_views_lights(data: dict[str, Any], exercises: Exercises,
                        where: str) -> tuple[tuple[View, ...], tuple[Light, ...]]:
    """(views, lights): at least one view, and the lights the exercises need (shadows and
    image metrics need one, soft shadows one with angular_radius > 0)."""
    if "views" not in data:
        raise SceneError(f"{where}: missing required [[views]] (at least one view)")
    views = _named_list(data["views"], VIEW_KEYS, f"{where}: views", View)
    if not views:
        raise SceneError(f"{where}: [[views]] is empty; give at least one view")
    lights = _named_list(data.get("lights", []), LIGHT_KEYS, f"{where}: lights", Light)
    if (exercises.shadows or exercises.soft_shadows) and not lights:
        raise SceneError(f"{where}: exercises.shadows needs at least one [[lights]]")
    if exercises.image_metrics and not lights:
        raise SceneError(f"{where}: exercises.image_metrics needs at least one [[lights]] "
                         "to shade with")
    if exercises.soft_shadows and not any(lt.angular_radius > 0 for lt in lights):
        raise SceneError(
            f"{where}: exercises.soft_shadows needs a light with angular_radius > 0"
        )
    return views, lights


def parse_scene(data: dict[str, Any], path: Path) -> Scene:
    """Validate the parsed TOML ``data`` of the scene file ``path``."""
    where = str(path)
    top = check_table(
        {k: v for k, v in data.items() if k not in SCENE_TABLES}, SCENE_KEYS, where
    )
    name = _safe_name(top["name"], f"{where}: name") if top["name"] is not None else _safe_name(
        path.stem, f"{where}: name (from the file name; set `name = ...`)")
    spec = _parse_heightfield(data, path, top["invert"], where)
    albedo = _parse_albedo(data, path, where)
    exercises = Exercises(**check_table(data.get("exercises", {}), EXERCISE_KEYS,
                                         f"{where}: exercises"))
    views, lights = _parse_views_lights(data, exercises, where)
    surface = parse_surface(data.get("surface", {}), where)
    if exercises.image_metrics and surface.tiling != (1.0, 1.0):
        raise SceneError(f"{where}: exercises.image_metrics = true: expected false on a tiled "
                         f"surface (tiling {list(surface.tiling)}): the truth's albedo bitmap "
                         "clamps at UVs past 1, where GL samples the tile-local UV")
    return Scene(
        name=name,
        path=path,
        heightfield=spec,
        depth_scale=_depth_scale(data, spec, top["depth_scale"], where),
        patch_size=top["patch_size"],
        albedo=albedo,
        views=views,
        lights=lights,
        exercises=exercises,
        description=top["description"],
        surface=surface,
    )


def scene_path(name_or_path: str | Path) -> Path:
    """A scene file by path, or by name in ``scenes/``."""
    if not str(name_or_path).strip():  # Path("") is the current folder: ".: cannot read"
        raise SceneError(f"{str(name_or_path)!r}: expected a scene name (scenes/) "
                         "or a scene file (FILE.toml), not an empty name")
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        return p
    candidate = SCENES_DIR / f"{name_or_path}.toml"
    if candidate.exists():
        return candidate
    known = [q.stem for q in SCENES_DIR.glob("*.toml")]
    near = difflib.get_close_matches(str(name_or_path), known, n=1)
    hint = f" (did you mean '{near[0]}'?)" if near else ""
    raise SceneError(f"no scene named '{name_or_path}'{hint}; scenes in {SCENES_DIR}: "
                     f"{', '.join(sorted(known))}")


def load_scene(name_or_path: str | Path) -> Scene:
    """Load and validate one scene file (a path, or a name in ``scenes/``)."""
    path = scene_path(name_or_path)
    data = _read_toml(path)
    if data.get("kind") == "preset":
        raise SceneError(f"{path}: is a preset, not a scene (load it with load_preset)")
    return parse_scene(data, path)


# ---------------------------------------------------------------------------------------
# Presets: which scenes, views, methods and step counts a sweep covers
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ViewGrid:
    """Views generated for every scene of a preset (replacing the scenes' own views)."""

    elevations: tuple[float, ...]
    azimuths: tuple[float, ...] = (30.0,)
    distance: float = 2.0
    fov: float = 40.0
    width: int = 128
    height: int = 128

    def views(self) -> tuple[View, ...]:
        return tuple(
            View(name=f"el{el:g}_az{az:g}", elevation=el, azimuth=az, distance=self.distance,
                 fov=self.fov, width=self.width, height=self.height)
            for el in self.elevations
            for az in self.azimuths
        )


@dataclass(frozen=True)
class Preset:
    name: str
    path: Path
    scenes: tuple[str, ...]
    methods: tuple[str, ...]
    steps: tuple[int, ...]
    adaptive: bool = True
    view_grid: ViewGrid | None = None
    resolution: int | None = None
    heightfield_resolution: int | None = None
    truth_spp: int = 16
    shadow_rays: int = 64
    mesh_refine: int = 1
    description: str = ""
    curved_methods: tuple[str, ...] | None = None
    curved_steps: tuple[int, ...] | None = None
    volume_methods: tuple[str, ...] | None = None
    volume_steps: tuple[int, ...] | None = None
    volume_default_counts: tuple[int, ...] = ()

    def load_scenes(self) -> list[Scene]:
        """The preset's scenes with its overrides (view grid, image and map size) applied.
        The view grid (elevations above the patch plane) replaces the views of patch
        scenes; a curved scene keeps its own views, at the grid's image size
        (docs/curved.md)."""
        return [self.apply(load_scene(name)) for name in self.scenes]

    def apply(self, scene: Scene) -> Scene:
        """``scene`` with this preset's overrides: its view grid, image and map size (so
        any scene file can be run with a preset's settings: ``run --scenes FILE.toml``)."""
        grid = self.view_grid and scene.surface.takes_view_grid
        views = self.view_grid.views() if grid else scene.views
        if self.view_grid and not scene.surface.takes_view_grid:
            views = tuple(replace(v, width=self.view_grid.width,
                                  height=self.view_grid.height) for v in views)
        if self.resolution:
            views = tuple(_resize_view(v, self.resolution) for v in views)
        hf = scene.heightfield
        if self.heightfield_resolution and hf.generator is not None:
            hf = replace(hf, resolution=self.heightfield_resolution)
        return replace(scene, views=views, heightfield=hf)


def _resize_view(view: View, longest: int) -> View:
    scale = longest / max(view.width, view.height)
    return replace(view, width=max(1, round(view.width * scale)),
                   height=max(1, round(view.height * scale)))


PRESET_KEYS = {
    "kind": Field("str", choices=("preset",), required=True),
    "name": Field("str"),
    "description": Field("str", ""),
    "scenes": Field("list[str]", required=True),
    "methods": Field("list[str]", required=True),
    # the upper bound is each method's own (POM_MAX_STEPS): checked when the plan is built
    "steps": Field("list[int]", (1, 2, 4, 8, 16, 32, 64, 128, 256), lo=1),
    "adaptive": Field("bool", True),
    "resolution": Field("int", lo=1, hi=8192),
    "heightfield_resolution": Field("int", lo=1, hi=8192),
    "truth_spp": Field("int", 16, lo=1, hi=4096),
    "shadow_rays": Field("int", 64, lo=1, hi=4096),
    "mesh_refine": Field("int", 1, lo=1, hi=4),
    "curved_methods": Field("list[str]"),
    "curved_steps": Field("list[int]", lo=1),
    # the patch's volume mode (docs/methods.md, Side entry): these methods are swept again
    # with the height volume's sides drawn (entry = "volume"), at volume_steps (default: steps)
    "volume_methods": Field("list[str]"),
    "volume_steps": Field("list[int]", lo=1),
    # ... and these counts only by a method whose own default step count one of them is
    # (its default is then that count's row, as where volume_steps lists it)
    "volume_default_counts": Field("list[int]", lo=1),
}
VIEW_GRID_KEYS = {
    "elevations": Field("list[float]", lo=0.0, hi=90.0, lo_open=True, required=True),
    "azimuths": Field("list[float]", (30.0,), lo=-360.0, hi=360.0),
    "distance": Field("float", 2.0, lo=1e-5, hi=1e4),  # as a view's (VIEW_KEYS)
    "fov": Field("float", 40.0, lo=1e-5, hi=179.0),
    "width": Field("int", 128, lo=1, hi=8192),
    "height": Field("int", 128, lo=1, hi=8192),
}


def is_scene_file(ref: str | Path) -> bool:
    """Whether a scene reference is a file path (``x.toml``, ``maps/x``), not a name in
    ``scenes/``."""
    return str(ref).endswith(".toml") or "/" in str(ref)


def _relative_to(preset_path: Path, ref: str) -> str:
    """A preset's scene reference: a relative file path is relative to the preset's folder;
    a name stays a name."""
    if is_scene_file(ref) and not Path(ref).is_absolute():
        return str(preset_path.parent / ref)
    return ref


def _no_duplicates(values: tuple, where: str) -> None:
    """Refuse a list that repeats a value (it would repeat every row it makes)."""
    seen: set = set()
    for i, v in enumerate(values):
        if v in seen:
            raise SceneError(f"{where}[{i}] = {fmt_value(v)}: duplicate (already at index "
                             f"{values.index(v)}); each value makes its own rows")
        seen.add(v)


def load_preset(name_or_path: str | Path) -> Preset:
    """Load a preset (``quick``, ``full`` or a path) and check that its scenes load."""
    path = scene_path(name_or_path)
    data = _read_toml(path)
    where = str(path)
    if data.get("kind") != "preset":
        raise SceneError(f"{where}: not a preset (a preset file starts with kind = \"preset\")")
    top = check_table({k: v for k, v in data.items() if k != "view_grid"}, PRESET_KEYS, where)
    if top["mesh_refine"] not in (1, 2, 4):
        raise SceneError(f"{where}: mesh_refine = {top['mesh_refine']}: expected 1, 2 or 4")
    grid = None
    if "view_grid" in data:
        g = check_table(data["view_grid"], VIEW_GRID_KEYS, f"{where}: view_grid")
        for key in ("elevations", "azimuths"):
            _no_duplicates(g[key], f"{where}: view_grid.{key}")
        grid = ViewGrid(**g)
    for key in ("scenes", "methods", "curved_methods", "volume_methods"):
        if top[key]:
            _no_duplicates(top[key], f"{where}: {key}")
    scenes = tuple(_relative_to(path, s) for s in top["scenes"])
    files: dict[Path, int] = {}  # resolved scene file -> its index: one spelling each
    for i, s in enumerate(scenes):
        try:
            resolved = scene_path(s).resolve()
        except SceneError as exc:
            raise SceneError(f"{where}: scenes[{i}]: {exc}") from None
        if resolved in files:
            j = files[resolved]
            raise SceneError(f"{where}: scenes[{i}] = {fmt_value(top['scenes'][i])}: the same "
                             f"file as scenes[{j}] = {fmt_value(top['scenes'][j])} ({resolved}); "
                             "expected each scene once (each makes its own rows)")
        files[resolved] = i
    return Preset(
        name=_safe_name(top["name"], f"{where}: name") if top["name"] is not None else _safe_name(
            path.stem, f"{where}: name (from the file name; set `name = ...`)"),
        path=path,
        scenes=scenes,
        methods=top["methods"],
        steps=tuple(sorted(set(top["steps"]))),
        adaptive=top["adaptive"],
        view_grid=grid,
        resolution=top["resolution"],
        heightfield_resolution=top["heightfield_resolution"],
        truth_spp=top["truth_spp"],
        shadow_rays=top["shadow_rays"],
        mesh_refine=top["mesh_refine"],
        description=top["description"],
        curved_methods=top["curved_methods"],
        curved_steps=tuple(sorted(set(top["curved_steps"]))) if top["curved_steps"] else None,
        volume_methods=top["volume_methods"],
        volume_steps=tuple(sorted(set(top["volume_steps"]))) if top["volume_steps"] else None,
        volume_default_counts=tuple(sorted(set(top["volume_default_counts"] or ()))),
    )


def all_scene_files() -> list[Path]:
    """Every scene (not preset) file in ``scenes/``."""
    out = []
    for p in sorted(SCENES_DIR.glob("*.toml")):
        try:
            kind = _read_toml(p).get("kind", "scene")
        except SceneError:
            kind = "scene"
        if kind != "preset":
            out.append(p)
    return out
