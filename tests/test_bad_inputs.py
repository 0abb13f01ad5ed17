"""Bad input anywhere gets a clear error and leaves nothing half-written.

One table, :data:`BAD`: each case writes its input into a fresh folder, names the
exception the library raises and the fragments its message must hold (the file, the key,
the value, what is allowed), and the command line that feeds the same input to
``pom-study``, which must exit 1 (2 for an option's value wrong in itself) with
``pom-study: error: ...`` on stderr (no traceback) and write nothing: no output folder, no
cache entry that does not load, no stray file.
:data:`GOOD` lists the edge inputs that are valid (a constant map, a non-square map, a 1 x 1
map). The last test kills a real ``pom-study run`` with SIGKILL mid-sweep and checks that
the next run resumes to the same table.
"""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from tiny_scenes import SINE_16, tiny_bricks

from study.cli import main as cli_main
from study.core.cache import Cache, CacheError
from study.core.heightfield import HeightfieldError, load_image, resized_shape
from study.core.scene import SceneError, load_preset, load_scene

GOOD_SCENE = SINE_16


def scene_with_file(name: str, extra: str = "") -> str:
    """GOOD_SCENE with its heightfield read from ``name`` (next to the scene file)."""
    return GOOD_SCENE.replace('generator = "sine"', f'file = "{name}"') + extra


def refusing_nodata(name: str) -> str:
    """scene_with_file(name), its nodata texels refused (the default fills them)."""
    return scene_with_file(name).replace(f'file = "{name}"',
                                         f'file = "{name}"\nnodata_fill = "refuse"')


def dem_scene(name: str, units: str = "texel_size = 30.0\nnodata = -9999") -> str:
    """GOOD_SCENE reading an elevation model ``name`` in metres (no depth_scale: the units
    give it) with the heightfield keys ``units``."""
    return scene_with_file(name).replace("depth_scale = 0.08\n", "").replace(
        f'file = "{name}"', f'file = "{name}"\n{units}')


def dem_tif(values) -> Callable[[Path], None]:
    """A writer of an int16 TIFF of ``values`` (a 4 x 4 array, or one value for all)."""
    def write(path: Path) -> None:
        import tifffile

        tifffile.imwrite(path, np.broadcast_to(np.asarray(values, np.int16), (4, 4)).copy())
    return write


def preset_text(tmp: Path, extra: str, scenes: str | None = None) -> str:
    return textwrap.dedent(f"""\
        kind = "preset"
        scenes = [{scenes or f'"{tmp / "s.toml"}"'}]
        methods = ["pom"]
        """) + extra


def png8(path: Path, pixels: np.ndarray) -> None:
    import imageio.v3 as iio

    iio.imwrite(path, pixels.astype(np.uint8), extension=".png")


def exr(path: Path, plane: np.ndarray) -> None:
    import OpenEXR

    OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage},
                 {"Y": plane.astype(np.float32)}).write(str(path))


def truncated_png(path: Path) -> None:
    png8(path, np.random.default_rng(0).integers(0, 255, (64, 64)))
    with open(path, "r+b") as f:
        f.truncate(120)


def truncated_exr(path: Path) -> None:
    """A 64 x 64 EXR cut after its first chunks: OpenEXR prints its own lines reading it."""
    exr(path, np.random.default_rng(0).random((64, 64)))
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def with_nan(path: Path) -> None:
    a = np.full((4, 4), 0.5, np.float32)
    a[1, 2] = np.nan
    np.save(path, a)


def with_inf(path: Path) -> None:
    a = np.full((4, 4), 0.5, np.float32)
    a[0, 3] = np.inf
    exr(path, a)


@dataclass
class Bad:
    """One bad input.

    ``files``: name -> writer(path) or text, written into the case's folder; ``load``: the
    library call (gets the folder) that must raise ``exc`` with every fragment of
    ``fragments`` (``{tmp}`` is replaced by the folder); ``cli``: the pom-study arguments
    (``{tmp}`` replaced) that must exit ``code`` naming the same fragments (1; 2 where the
    bad value is an option's, wrong in itself).
    """

    id: str
    files: dict[str, str | Callable[[Path], None]]
    load: Callable[[Path], object]
    exc: type[BaseException]
    fragments: list[str]
    cli: list[str] = field(default_factory=list)
    patch: Callable[[pytest.MonkeyPatch], None] | None = None
    code: int = 1


def _scene(tmp: Path):
    return load_scene(tmp / "s.toml")


def _preset(tmp: Path):
    from study.experiments import sweep

    return sweep.build_plan(load_preset(tmp / "p.toml"))


def _map(name: str):
    def load(tmp: Path):
        return load_image(tmp / name)
    return load


def _scene_depth(tmp: Path):
    from study.core import drive

    return drive.depth_map(load_scene(tmp / "s.toml"), Cache(tmp / "cache"))


def _cache_write(root: str):
    def load(tmp: Path):
        Cache(tmp / root).save_arrays("heightfield", "ab" * 16, {"a": np.ones(3)})
    return load


RENDER = ["render", "{tmp}/s.toml", "--out", "{tmp}/out", "--cache-dir", "{tmp}/cache"]
RUN = ["run", "--preset", "{tmp}/p.toml", "--dry-run", "--results", "{tmp}/out",
       "--cache-dir", "{tmp}/cache"]
S = "{tmp}/s.toml"

BAD: list[Bad] = [
    # -- scene files: TOML, keys, types, ranges ---------------------------------------------
    Bad("malformed_toml", {"s.toml": "depth_scale = = 1\n"}, _scene, SceneError,
        [S, "malformed TOML", "line 1"], RENDER),
    Bad("unclosed_table", {"s.toml": "[heightfield\ngenerator = 'sine'\n"}, _scene, SceneError,
        [S, "malformed TOML"], RENDER),
    Bad("not_utf8", {"s.toml": lambda p: p.write_bytes(b"depth_scale = 0.1\n\xff\xfe\n")},
        _scene, SceneError, [S, "cannot read"], RENDER),
    Bad("unknown_top_key", {"s.toml": GOOD_SCENE.replace("depth_scale", "depht_scale")},
        _scene, SceneError, [S, "unknown key 'depht_scale'", "did you mean 'depth_scale'"],
        RENDER),
    Bad("unknown_view_key", {"s.toml": GOOD_SCENE.replace("elevation = 45",
                                                          "elevation = 45\nelevaton = 3")},
        _scene, SceneError, [S, "views[0]", "unknown key 'elevaton'"], RENDER),
    Bad("depth_scale_string", {"s.toml": GOOD_SCENE.replace("0.08", '"deep"')}, _scene,
        SceneError, [S, 'depth_scale = "deep"', "a number in (0, 1]"], RENDER),
    Bad("depth_scale_negative", {"s.toml": GOOD_SCENE.replace("0.08", "-0.1")}, _scene,
        SceneError, [S, "depth_scale = -0.1", "(0, 1]"], RENDER),
    Bad("depth_scale_zero", {"s.toml": GOOD_SCENE.replace("0.08", "0.0")}, _scene,
        SceneError, [S, "depth_scale = 0.0", "(0, 1]"], RENDER),
    Bad("depth_scale_nan", {"s.toml": GOOD_SCENE.replace("0.08", "nan")}, _scene,
        SceneError, [S, "depth_scale = nan", "a number"], RENDER),
    Bad("patch_size_inf", {"s.toml": "patch_size = inf\n" + GOOD_SCENE}, _scene,
        SceneError, [S, "patch_size = inf"], RENDER),
    Bad("elevation_zero", {"s.toml": GOOD_SCENE.replace("elevation = 45", "elevation = 0")},
        _scene, SceneError, [S, "views[0].elevation = 0", "(0, 90]"], RENDER),
    Bad("elevation_negative", {"s.toml": GOOD_SCENE.replace("elevation = 45",
                                                            "elevation = -5")},
        _scene, SceneError, [S, "views[0].elevation = -5", "(0, 90]"], RENDER),
    Bad("elevation_over_90", {"s.toml": GOOD_SCENE.replace("elevation = 45",
                                                           "elevation = 90.5")},
        _scene, SceneError, [S, "views[0].elevation = 90.5", "(0, 90]"], RENDER),
    Bad("light_elevation_zero", {"s.toml": GOOD_SCENE.replace("elevation = 30",
                                                              "elevation = 0")},
        _scene, SceneError, [S, "lights[0].elevation = 0", "(0, 90]"], RENDER),
    Bad("view_width_zero", {"s.toml": GOOD_SCENE.replace("width = 16", "width = 0")},
        _scene, SceneError, [S, "views[0].width = 0", "[1, 8192]"], RENDER),
    Bad("map_resolution_zero", {"s.toml": GOOD_SCENE.replace("resolution = 16",
                                                             "resolution = 0")},
        _scene, SceneError, [S, "heightfield.resolution = 0", "[1, 8192]"], RENDER),
    Bad("map_resolution_over_limit", {"s.toml": GOOD_SCENE.replace("resolution = 16",
                                                                   "resolution = 8193")},
        _scene, SceneError, [S, "heightfield.resolution = 8193", "[1, 8192]"], RENDER),
    Bad("resolution_float", {"s.toml": GOOD_SCENE.replace("resolution = 16",
                                                          "resolution = 16.5")},
        _scene, SceneError, [S, "heightfield.resolution = 16.5", "an integer"], RENDER),
    Bad("views_not_tables", {"s.toml": "views = 3\n" + GOOD_SCENE.split("[[views]]")[0]},
        _scene, SceneError, [S, "views", "array of tables"], RENDER),
    Bad("generator_param_out_of_range",
        {"s.toml": GOOD_SCENE.replace("resolution = 16",
                                      "resolution = 16\n[heightfield.params]\nfrequency = -2")},
        _scene, SceneError, [S, "heightfield.params", "frequency = -2"], RENDER),
    Bad("map_file_missing", {"s.toml": scene_with_file("nope.png")}, _scene, SceneError,
        [S, "heightfield.file", "nope.png", "no such file"], RENDER),
    # -- presets -------------------------------------------------------------------------
    Bad("preset_zero_steps", {"s.toml": GOOD_SCENE, "p.toml": lambda p: p.write_text(
        preset_text(p.parent, "steps = [8, 0]\n"))}, _preset, SceneError,
        ["{tmp}/p.toml", "steps[1] = 0", "an integer in [1, inf]"], RUN),
    Bad("preset_unknown_key", {"s.toml": GOOD_SCENE, "p.toml": lambda p: p.write_text(
        preset_text(p.parent, "stepz = [8]\n"))}, _preset, SceneError,
        ["{tmp}/p.toml", "unknown key 'stepz'", "did you mean 'steps'"], RUN),
    Bad("preset_missing_scene", {"p.toml": lambda p: p.write_text(
        preset_text(p.parent, "", scenes='"no_such_scene"'))}, _preset, SceneError,
        ["{tmp}/p.toml", "no scene named 'no_such_scene'"], RUN),
    Bad("preset_unknown_method", {"s.toml": GOOD_SCENE, "p.toml": lambda p: p.write_text(
        preset_text(p.parent, "").replace('["pom"]', '["pomm"]'))}, _preset, ValueError,
        ["unknown method 'pomm'", "did you mean 'pom'"], RUN),
    Bad("preset_view_grid_elevation", {"s.toml": GOOD_SCENE, "p.toml": lambda p: p.write_text(
        preset_text(p.parent, "[view_grid]\nelevations = [45, 0]\n"))}, _preset, SceneError,
        ["{tmp}/p.toml", "view_grid.elevations[1] = 0", "(0, 90]"], RUN),
    # -- heightfield files -----------------------------------------------------------------
    Bad("png_garbage", {"m.png": lambda p: p.write_bytes(b"not a png at all"),
                        "s.toml": scene_with_file("m.png")}, _map("m.png"), HeightfieldError,
        ["{tmp}/m.png", "not a readable image"], RENDER),
    Bad("png_truncated", {"m.png": truncated_png, "s.toml": scene_with_file("m.png")},
        _map("m.png"), HeightfieldError, ["{tmp}/m.png", "not a readable image"], RENDER),
    Bad("png_empty_file", {"m.png": lambda p: p.write_bytes(b""),
                           "s.toml": scene_with_file("m.png")}, _map("m.png"),
        HeightfieldError, ["{tmp}/m.png", "not a readable image"], RENDER),
    Bad("png_over_size_limit", {"m.png": lambda p: png8(p, np.zeros((1, 8193))),
                                "s.toml": scene_with_file("m.png")}, _map("m.png"),
        HeightfieldError, ["{tmp}/m.png", "8193 x 1", "MAX_SIDE = 8192"], RENDER),
    Bad("npy_nan", {"m.npy": with_nan, "s.toml": refusing_nodata("m.npy")}, _map("m.npy"),
        HeightfieldError, ["{tmp}/m.npy", "1 NaN", "index (1, 2)"], RENDER),
    # -- elevation models (docs/own_maps.md): TIFF, nodata, metres -------------------------
    Bad("tiff_unreadable", {"m.tif": lambda p: p.write_bytes(b"II*\x00 not a tiff" * 4),
                            "s.toml": scene_with_file("m.tif")}, _map("m.tif"),
        HeightfieldError, ["{tmp}/m.tif", "not a readable TIFF"], RENDER),
    Bad("dem_unreadable", {"m.tif": lambda p: p.write_bytes(b"garbage"),
                           "s.toml": dem_scene("m.tif")}, _scene, SceneError,
        [S, "{tmp}/m.tif", "not a readable TIFF"], RENDER),
    Bad("dem_all_nodata", {"m.tif": dem_tif(-9999), "s.toml": dem_scene("m.tif")}, _scene,
        SceneError, [S, "{tmp}/m.tif", "16 of 16 texels are nodata", "every texel"], RENDER),
    Bad("dem_nodata_refused", {"m.tif": dem_tif([[-9999, 5, 6, 7]] * 3 + [[1, 2, 3, -9999]]),
                               "s.toml": dem_scene("m.tif", "texel_size = 30.0\nnodata = "
                                                   '-9999\nnodata_fill = "refuse"')},
        _scene_depth, ValueError,
        [S, "{tmp}/m.tif", "4 of 16 texels are nodata (4 equal to nodata = -9999"], RENDER),
    Bad("dem_texel_size_negative", {"m.tif": dem_tif(7), "s.toml": dem_scene(
        "m.tif", "texel_size = -30.0")}, _scene, SceneError,
        [S, "heightfield.texel_size = -30.0", "a number in (0, 1e+09]"], RENDER),
    Bad("dem_depth_scale_and_units", {"m.tif": dem_tif([[1, 2, 3, 4]] * 4), "s.toml":
        "depth_scale = 0.05\n" + dem_scene("m.tif", "texel_size = 30.0\nheight_range = 9")},
        _scene, SceneError, [S, "depth_scale = 0.05", "not both"], RENDER),
    Bad("dem_height_range_alone", {"m.tif": dem_tif(7), "s.toml": dem_scene(
        "m.tif", "height_range = 90.0")}, _scene, SceneError,
        [S, "heightfield.height_range = 90.0", "needs heightfield.texel_size"], RENDER),
    Bad("dem_too_deep", {"m.tif": dem_tif([[1, 2, 3, 400]] * 4), "s.toml": dem_scene(
        "m.tif", "texel_size = 1.0")}, _scene, SceneError,
        [S, "399 / (1 * 4) = 99.75", "expected (0, 1]"], RENDER),
    Bad("dem_flat", {"m.tif": dem_tif(7), "s.toml": dem_scene("m.tif")}, _scene, SceneError,
        [S, "every valid texel holds 7", "heightfield.height_range"], RENDER),
    Bad("nodata_fill_unknown", {"m.tif": dem_tif(7), "s.toml": dem_scene(
        "m.tif", 'texel_size = 30.0\nnodata_fill = "zero"')}, _scene, SceneError,
        [S, 'heightfield.nodata_fill = "zero"', "'nearest', 'refuse'"], RENDER),
    Bad("nodata_on_a_generator", {"s.toml": GOOD_SCENE.replace(
        "resolution = 16", "resolution = 16\nnodata = -1")}, _scene, SceneError,
        [S, "heightfield.nodata = -1.0", "only applies to a file"], RENDER),
    Bad("exr_inf", {"m.exr": with_inf, "s.toml": scene_with_file("m.exr")}, _map("m.exr"),
        HeightfieldError, ["{tmp}/m.exr", "1 infinite"], RENDER),
    Bad("npy_out_of_range", {"m.npy": lambda p: np.save(p, np.array([[0.0, 2.0]], np.float32)),
                             "s.toml": scene_with_file("m.npy")}, _map("m.npy"),
        HeightfieldError, ["{tmp}/m.npy", "[0, 2]", "outside [0, 1]"], RENDER),
    Bad("npy_3d", {"m.npy": lambda p: np.save(p, np.zeros((4, 4, 3), np.float32)),
                   "s.toml": scene_with_file("m.npy")}, _map("m.npy"), HeightfieldError,
        ["{tmp}/m.npy", "2-D", "(4, 4, 3)"], RENDER),
    Bad("npy_empty", {"m.npy": lambda p: np.save(p, np.zeros((0, 5), np.float32)),
                      "s.toml": scene_with_file("m.npy")}, _map("m.npy"), HeightfieldError,
        ["{tmp}/m.npy", "empty", "(0, 5)"], RENDER),
    Bad("npy_int32", {"m.npy": lambda p: np.save(p, np.zeros((4, 4), np.int32)),
                      "s.toml": scene_with_file("m.npy")}, _map("m.npy"), HeightfieldError,
        ["{tmp}/m.npy", "int32", "8- or 16-bit"], RENDER),
    Bad("npy_pickled_objects", {"m.npy": lambda p: np.save(
        p, np.array([{"a": 1}], dtype=object), allow_pickle=True),
        "s.toml": scene_with_file("m.npy")}, _map("m.npy"), HeightfieldError,
        ["{tmp}/m.npy", "not a readable .npy"], RENDER),
    Bad("exr_garbage", {"m.exr": lambda p: p.write_bytes(b"v/1\x01 not an exr"),
                        "s.toml": scene_with_file("m.exr")}, _map("m.exr"), HeightfieldError,
        ["{tmp}/m.exr", "not a readable EXR"], RENDER),
    Bad("map_is_a_directory", {"m.png": lambda p: p.mkdir(), "s.toml": scene_with_file("m.png")},
        _map("m.png"), HeightfieldError, ["{tmp}/m.png", "is a directory"], RENDER),
    Bad("scene_map_names_scene_and_file", {"m.npy": with_nan,
                                           "s.toml": refusing_nodata("m.npy")},
        _scene_depth, ValueError, [S, "{tmp}/m.npy", "NaN"], RENDER),
    Bad("albedo_corrupt", {"a.png": lambda p: p.write_bytes(b"garbage"),
                           "s.toml": GOOD_SCENE + '[albedo]\nfile = "a.png"\n'
                           "[exercises]\nimage_metrics = true\n"},
        lambda tmp: __import__("study.core.heightfield", fromlist=["make_albedo"]).make_albedo(
            file=tmp / "a.png"), HeightfieldError, ["{tmp}/a.png", "not a readable image"],
        RENDER),
    # -- the command line's own options ----------------------------------------------------
    Bad("unknown_method", {"s.toml": GOOD_SCENE},
        lambda tmp: __import__("pom_gl").method_params("nope"), RuntimeError,
        ["unknown method 'nope'"], RENDER + ["--method", "nope"], code=2),
    Bad("unknown_param", {"s.toml": GOOD_SCENE}, lambda tmp: None, type(None),
        ["no parameter 'stepz'"], RENDER + ["--param", "stepz=3"], code=2),
    Bad("param_not_a_number", {"s.toml": GOOD_SCENE},
        lambda tmp: __import__("study.core.drive", fromlist=["parse_params"]).parse_params(
            ["steps=many"]), ValueError, ["--param 'steps=many'", "not a number"],
        RENDER + ["--param", "steps=many"], code=2),
    Bad("run_zero_steps_option", {"s.toml": GOOD_SCENE, "p.toml": lambda p: p.write_text(
        preset_text(p.parent, ""))}, lambda tmp: None, type(None),
        ["argument --steps: 0", "expected an integer >= 1"], RUN + ["--steps", "0"], code=2),
    Bad("unknown_view", {"s.toml": GOOD_SCENE}, lambda tmp: None, type(None),
        [S, "no view named 'top'", "views: v"], RENDER + ["--view", "top"]),
    # -- the cache: a folder that cannot be written ----------------------------------------
    Bad("cache_root_is_a_file", {"s.toml": GOOD_SCENE, "blocker": "I am a file\n"},
        _cache_write("blocker"), CacheError, ["cannot write", "{tmp}/blocker"],
        ["render", S, "--out", "{tmp}/out", "--cache-dir", "{tmp}/blocker"]),
    Bad("cache_disk_full", {"s.toml": GOOD_SCENE}, _cache_write("cache"), CacheError,
        ["cannot write", "No space left on device"], RENDER,
        patch=lambda mp: mp.setattr(os, "replace", _enospc)),
    # -- the relaxed cone map: a map it cannot build -----------------------------------------
    Bad("cone_map_too_wide", {}, lambda tmp: __import__("pom_gl.accel", fromlist=["x"])
        .relaxed_cone_map(np.zeros((1, 8193), np.float32)), ValueError,
        ["(1, 8193)", "at most 8192 texels a side"]),
    Bad("cone_map_not_2d", {}, lambda tmp: __import__("pom_gl.accel", fromlist=["x"])
        .relaxed_cone_map(np.zeros((2, 2, 2), np.float32)), ValueError,
        ["must be (H, W)", "(2, 2, 2)"]),
    Bad("cone_map_nan_depth", {}, lambda tmp: __import__("pom_gl.accel", fromlist=["x"])
        .relaxed_cone_map(np.array([[0.1, np.nan]], np.float32)), ValueError,
        ["depth", "NaN", "finite"]),
    Bad("cone_map_bad_cap", {}, lambda tmp: __import__("pom_gl.accel", fromlist=["x"])
        .relaxed_cone_map(np.zeros((2, 2), np.float32), max_ratio=0.0), ValueError,
        ["max_ratio", "> 0", "0.0"]),
    Bad("cone_map_bad_slope", {}, lambda tmp: __import__("pom_gl.accel", fromlist=["x"])
        .relaxed_cone_map(np.zeros((2, 2), np.float32), slope=-1.0), ValueError,
        ["slope", ">= 0", "-1.0"]),
]


def _enospc(src, dst):
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(dst))


def _read_only_case() -> Bad:
    def setup(path: Path) -> None:
        path.mkdir()
        path.chmod(0o500)

    return Bad("cache_read_only", {"s.toml": GOOD_SCENE, "ro": setup}, _cache_write("ro"),
               CacheError, ["cannot write", "{tmp}/ro", "Permission denied"],
               ["render", S, "--out", "{tmp}/out", "--cache-dir", "{tmp}/ro"])


if os.geteuid() != 0:  # root ignores permission bits (the cache_root_is_a_file case stands in)
    BAD.append(_read_only_case())


def build(case: Bad, tmp: Path) -> None:
    for name, what in case.files.items():
        path = tmp / name
        if callable(what):
            what(path)
        else:
            path.write_text(what)


def fill(texts: list[str], tmp: Path) -> list[str]:
    return [t.replace("{tmp}", str(tmp)) for t in texts]


def assert_nothing_half_written(tmp: Path) -> None:
    """No output folder; every file left in the cache loads; no temporary file anywhere."""
    out = tmp / "out"
    assert not out.exists() or not any(out.rglob("*")), sorted(out.rglob("*"))
    for f in tmp.rglob("*"):
        assert not f.name.endswith(".tmp"), f"temporary file left: {f}"
        if f.is_file() and "cache" in f.relative_to(tmp).parts[:1]:
            if f.suffix == ".npz":
                with np.load(f) as data:
                    assert data.files
            elif f.suffix == ".json":
                json.loads(f.read_text())


def run_cli(argv: list[str]) -> int:
    """``pom-study argv`` in this process: its exit status (argument errors exit 2)."""
    try:
        return cli_main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


def test_the_table_is_big_enough():
    assert len(BAD) >= 25
    assert len({c.id for c in BAD}) == len(BAD)


# Cases whose bad input is a command-line option only have no in-process call to make;
# they are checked by test_bad_input_through_the_cli below.
IN_PROCESS = [c for c in BAD if c.exc is not type(None)]


@pytest.mark.parametrize("case", IN_PROCESS, ids=[c.id for c in IN_PROCESS])
def test_bad_input_raises_a_clear_error(case: Bad, tmp_path: Path, monkeypatch) -> None:
    build(case, tmp_path)
    if case.patch:
        case.patch(monkeypatch)
    with pytest.raises(case.exc) as err:
        case.load(tmp_path)
    msg = str(err.value)
    for frag in fill(case.fragments, tmp_path):
        assert frag in msg, f"{frag!r} not in {msg!r}"
    assert_nothing_half_written(tmp_path)


@pytest.mark.parametrize("case", [c for c in BAD if c.cli], ids=[c.id for c in BAD if c.cli])
def test_bad_input_through_the_cli(case: Bad, tmp_path: Path, monkeypatch, capsys) -> None:
    build(case, tmp_path)
    if case.patch:
        case.patch(monkeypatch)
    code = run_cli(fill(case.cli, tmp_path))
    captured = capsys.readouterr()
    assert code == case.code, captured.err
    assert captured.err.startswith("pom-study: error: "), captured.err
    assert "Traceback" not in captured.err
    for frag in fill(case.fragments, tmp_path):
        assert frag in captured.err, f"{frag!r} not in {captured.err!r}"
    assert_nothing_half_written(tmp_path)


def test_a_real_process_prints_no_traceback(tmp_path: Path) -> None:
    # the same answer from a real `pom-study` process: stderr is one error line
    build(next(c for c in BAD if c.id == "npy_nan"), tmp_path)
    proc = subprocess.run([sys.executable, "-m", "study.cli", *fill(RENDER, tmp_path)],
                          capture_output=True, text=True, timeout=120,
                          cwd=Path(__file__).resolve().parent.parent)
    assert proc.returncode == 1
    assert proc.stderr.startswith("pom-study: error: ") and "Traceback" not in proc.stderr
    assert f"{tmp_path}/m.npy" in proc.stderr and proc.stderr.count("\n") == 1
    assert_nothing_half_written(tmp_path)


# -- valid edge inputs ------------------------------------------------------------------------

GOOD = {
    # a constant map is valid: a flat surface at that depth
    "constant_png": (lambda p: png8(p, np.full((8, 8), 128)), "m.png", (8, 8)),
    # a non-square map is valid: loaded as it is (the scene resamples it to its resolution)
    "non_square_png": (lambda p: png8(p, np.arange(8 * 16).reshape(8, 16)), "m.png", (8, 16)),
    "one_texel_npy": (lambda p: np.save(p, np.full((1, 1), 0.25, np.float32)), "m.npy", (1, 1)),
    "constant_exr": (lambda p: exr(p, np.full((3, 5), 0.5)), "m.exr", (3, 5)),
}


@pytest.mark.parametrize("name", list(GOOD))
def test_edge_inputs_that_are_valid(name: str, tmp_path: Path, capsys) -> None:
    write, file, shape = GOOD[name]
    write(tmp_path / file)
    depth = load_image(tmp_path / file)
    assert depth.shape == shape and np.isfinite(depth).all()
    (tmp_path / "s.toml").write_text(scene_with_file(file))
    code = cli_main(["render", str(tmp_path / "s.toml"), "--out", str(tmp_path / "out"),
                     "--cache-dir", str(tmp_path / "cache")])
    assert code == 0, capsys.readouterr().err
    sampled = np.load(tmp_path / "out" / "depth.npy")
    # the scene's resolution 16 is the long side; a non-square map keeps its aspect
    assert sampled.shape == resized_shape(shape, 16) and np.isfinite(sampled).all()
    if name.startswith("constant"):
        assert np.ptp(sampled) < 1e-6  # flat: every texel the same depth


# -- a run killed mid-sweep -------------------------------------------------------------------

TIMING = ["wall_ms", "gpu_ms", "git_commit"]


def _tiny_preset(tmp: Path) -> Path:
    tiny_bricks(tmp / "tiny_bricks.toml")
    preset = tmp / "tiny_kill.toml"
    preset.write_text(textwrap.dedent(f"""\
        kind = "preset"
        scenes = ["{tmp / 'tiny_bricks.toml'}"]
        methods = ["pom", "relief", "steep"]
        steps = [1, 2, 4, 8, 16, 32, 64]
        adaptive = false
        truth_spp = 2
        shadow_rays = 2
        """))
    return preset


def _run(preset: Path, cache: Path, results: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "study.cli", "run", "--preset", str(preset), "--results",
         str(results), "--cache-dir", str(cache), "--no-report"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        cwd=Path(__file__).resolve().parent.parent)


def _rows(cache: Path) -> list[Path]:
    return [p for p in (cache / "row").rglob("*.json")] if (cache / "row").exists() else []


def _check_consistent(cache: Path, results: Path) -> int:
    """Every product file loads; temporary files are hidden (never read). Returns how many
    temporary files a kill left behind (at most the one being written)."""
    orphans = 0
    for f in list(cache.rglob("*")) + list(results.rglob("*")):
        if not f.is_file():
            continue
        if f.name.endswith(".tmp"):
            assert f.name.startswith("."), f
            orphans += 1
        elif f.suffix == ".json":
            json.loads(f.read_text())
        elif f.suffix == ".npz":
            with np.load(f) as data:
                assert data.files
        elif f.suffix == ".csv":
            pd.read_csv(f)
        elif f.suffix == ".png":
            import imageio.v3 as iio

            assert iio.imread(f).size
    return orphans


@pytest.mark.slow
def test_a_run_killed_mid_sweep_resumes_to_the_same_table(tmp_path: Path) -> None:
    preset = _tiny_preset(tmp_path)
    cache, results = tmp_path / "cache", tmp_path / "results"
    total = 3 * 7
    proc = _run(preset, cache, results)
    deadline = time.monotonic() + 300
    while len(_rows(cache)) < 3 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    assert proc.poll() is None, "the run finished before it could be killed: " + \
        proc.communicate()[1][-2000:]
    proc.send_signal(signal.SIGKILL)
    proc.wait(30)
    killed_rows = len(_rows(cache))
    assert 3 <= killed_rows < total
    # hidden temporaries only, at most two (a product's and its folder manifest's) for each
    # thread that writes: the GL thread and the sweep's scoring threads
    from study.experiments.sweep import SCORE_THREADS

    assert _check_consistent(cache, results) <= 2 * (1 + SCORE_THREADS)
    assert not (results / "tiny_kill" / "results.csv").exists()  # written at the end only

    resumed = _run(preset, cache, results)
    out, err = resumed.communicate(timeout=600)
    assert resumed.returncode == 0, err[-3000:]
    done = int(out.split("renders done: ")[1].split(",")[0])
    cached = int(out.split("rows from cache: ")[1].split(",")[0])
    assert cached >= killed_rows and done + cached == total, out
    assert "truths computed: 0" in out  # the truth was cached before the kill
    _check_consistent(cache, results)

    fresh = _run(preset, tmp_path / "cache_fresh", tmp_path / "results_fresh")
    out_f, err_f = fresh.communicate(timeout=600)
    assert fresh.returncode == 0, err_f[-3000:]
    a = pd.read_csv(results / "tiny_kill" / "results.csv").drop(columns=TIMING)
    b = pd.read_csv(tmp_path / "results_fresh" / "tiny_kill" / "results.csv").drop(columns=TIMING)
    pd.testing.assert_frame_equal(a, b)
    assert len(a) == total


# -- the command-line table: every verb, one bad input each ------------------------------------
#
# Each case below is a whole `pom-study ...` command in this process (cwd: the case's own
# folder, so an escaping write would land there and be seen). It must exit non-zero with
# exactly one `pom-study: error:` line, the last on stderr, holding every fragment; no
# traceback; nothing half-written; and a good render afterwards, with the same cache, works.

INTERFACE = ("vec3 parallax(vec2 uv, vec3 viewTS, float depthScale) { return vec3(uv, 0.0); }\n"
             "float shadow(vec2 uv, float depth, vec3 lightTS, float depthScale) "
             "{ return 1.0; }\n")
SYNTAX_ERROR = INTERFACE.replace("return vec3(uv, 0.0);", "return vec3(uv, 0.0) + ;")
SAMPLER = "uniform sampler2D heights;\n" + INTERFACE
PRESET = 'kind = "preset"\nscenes = ["{tmp}/s.toml"]\nmethods = ["pom"]\nsteps = [2, 8]\n'


@dataclass
class Cli:
    """One bad command line: ``files`` written into the case's folder (text with ``{tmp}``
    filled, or a writer), ``args`` (``{tmp}`` filled), the ``fragments`` the error line must
    hold, environment variables to set, an optional monkeypatch, and the exit status where
    it is settled (``code``: 2 for a command-line value wrong in itself, 1 for an error of a
    file, the disk or the environment; docs/stability.md)."""

    id: str
    files: dict[str, str | Callable[[Path], None]]
    args: list[str]
    fragments: list[str]
    env: dict[str, str] = field(default_factory=dict)
    patch: Callable[[pytest.MonkeyPatch], None] | None = None
    code: int | None = None


def scene(old: str = "", new: str = "", extra: str = "") -> dict[str, str]:
    """Files of a case whose scene is GOOD_SCENE with ``old`` replaced by ``new``."""
    assert old in GOOD_SCENE
    return {"s.toml": (GOOD_SCENE.replace(old, new, 1) if old else GOOD_SCENE) + extra}


def preset(old: str = "", new: str = "", extra: str = "") -> dict[str, str]:
    """Files of a case with the good scene and a preset of it, ``old`` replaced by ``new``."""
    assert old in PRESET
    return {"s.toml": GOOD_SCENE,
            "p.toml": (PRESET.replace(old, new, 1) if old else PRESET) + extra}


def _file(path: Path) -> None:
    path.write_text("I am a file\n")


def _low_memory(mp: pytest.MonkeyPatch) -> None:
    from study.core import budget

    mp.setattr(budget, "available_bytes", lambda: 4 * 2**30)  # 4 GiB, on any machine


def _fresh_variant(mp: pytest.MonkeyPatch) -> None:
    from study.core import variant

    mp.setattr(variant, "_ACTIVE", None)  # choose again, under the case's environment


def _corrupt_results(tmp: Path) -> None:
    d = tmp / "res" / "p"
    d.mkdir(parents=True)
    (d / "results.parquet").write_bytes(b"PAR1 this is not parquet")


def _foreign_results(tmp: Path) -> None:
    d = tmp / "res" / "p"
    d.mkdir(parents=True)
    pd.DataFrame({"a": [1, 2]}).to_parquet(d / "results.parquet")


def _decoy(path: Path) -> None:
    (path / "x").mkdir(parents=True)
    (path / "x" / "ch1.tex").write_text("thesis\n")


R = ["render", S, "--out", "{tmp}/out", "--cache-dir", "{tmp}/cache"]
T = ["truth", S, "--out", "{tmp}/out", "--cache-dir", "{tmp}/cache"]
DRY = ["run", "--preset", "{tmp}/p.toml", "--dry-run", "--results", "{tmp}/out",
       "--cache-dir", "{tmp}/cache"]
RUN_REAL = ["run", "--preset", "{tmp}/p.toml", "--results", "{tmp}/out", "--report-dir",
            "{tmp}/out/report", "--cache-dir", "{tmp}/cache"]
P = "{tmp}/p.toml"


def name_cases() -> list[Cli]:
    """Item 2: names become path components; absolute, .., empty, separators refused."""
    bad = {"abs": "/tmp/x/ABS", "dotdot": "../../../x", "empty": "", "sep": "a/b",
           "dot": ".", "hidden": ".x", "newline": "a\\nb", "long": "n" * 65}
    out = []
    for k, v in bad.items():
        shown = v.replace("\\n", "\n")  # the value TOML reads
        out += [
            Cli(f"scene_name_{k}", scene(extra="") | {"s.toml": f'name = "{v}"\n' + GOOD_SCENE},
                R, [S, f"name = {shown!r}", "a plain name"]),
            Cli(f"view_name_{k}", scene('name = "v"', f'name = "{v}"'), R,
                [S, f"views[0].name = {shown!r}", "a plain name"]),
        ]
        if k in ("abs", "dotdot", "empty", "sep"):
            out += [
                Cli(f"light_name_{k}", scene('name = "sun"', f'name = "{v}"'), R,
                    [S, f"lights[0].name = {shown!r}", "a plain name"]),
                Cli(f"preset_name_{k}", preset(extra=f'name = "{v}"\n'), DRY,
                    [P, f"name = {shown!r}", "a plain name"]),
            ]
    out.append(Cli("scene_file_name_with_space", {"my scene.toml": GOOD_SCENE},
                   ["render", "{tmp}/my scene.toml", "--out", "{tmp}/out"],
                   ["{tmp}/my scene.toml", "from the file name", "set `name = ...`"]))
    return out


def param_cases() -> list[Cli]:
    """Item 5: a parameter out of its range is refused where it is parsed."""
    def render(*pairs: str, method: str = "pom") -> list[str]:
        return R + ["--method", method] + [a for p in pairs for a in ("--param", p)]

    return [
        Cli("param_steps_over_cap", scene(), render("steps=4000"),
            ["--param", "'steps' = 4000", "[0, 1024]"], code=2),
        Cli("param_steps_negative", scene(), render("steps=-1"),
            ["--param", "'steps' = -1", "[0, 1024]"], code=2),
        Cli("param_steps_3e9", scene(), render("steps=3e9"),
            ["--param", "'steps' = 3000000000.0", "a GL int"], code=2),
        Cli("param_steps_fraction", scene(), render("steps=1.5"),
            ["--param", "'steps' = 1.5", "an integer"], code=2),
        Cli("param_steps_bool", scene(), render("steps=true"),
            ["--param", "'steps' = True", "an integer"], code=2),
        Cli("param_steps_nan", scene(), render("steps=NaN"), ["--param", "'steps' = nan"], code=2),
        Cli("param_bias_negative", scene(), render("shadow_bias=-0.1"),
            ["'shadow_bias' = -0.1", "[0, 1]"], code=2),
        Cli("param_bias_infinite", scene(), render("shadow_bias=Infinity"),
            ["'shadow_bias' = inf", "a finite number"], code=2),
        Cli("param_min_over_max", scene(), render("min_steps=40", "max_steps=10"),
            ["min_steps = 40 > max_steps = 10"], code=2),
        Cli("param_bias_over_one", scene(), render("shadow_bias=1.5"),
            ["'shadow_bias' = 1.5", "[0, 1]"], code=2),
        Cli("param_shadow_tolerance_negative", scene(),
            render("shadow_tolerance=-1", method="quadtree"),
            ["'quadtree'", "'shadow_tolerance' = -1", "[0, 1]"], code=2),
        Cli("param_exact_shadow_two", scene(), render("exact_shadow=2", method="quadtree"),
            ["'exact_shadow' = 2", "[0, 1]"], code=2),
        Cli("param_soft_rays_zero", scene(), render("soft_rays=0", method="quadtree"),
            ["'soft_rays' = 0", "[1, 64]"], code=2),
        Cli("param_soft_rays_over", scene(), render("soft_rays=65", method="quadtree"),
            ["'soft_rays' = 65", "[1, 64]"], code=2),
        Cli("param_soft_mode_two", scene(), render("soft_mode=2", method="quadtree"),
            ["'soft_mode' = 2", "[0, 1]"], code=2),
        Cli("param_shadow_steps_negative", scene(), render("shadow_steps=-1"),
            ["'shadow_steps' = -1", "[0, 1024]"], code=2),
        Cli("param_binary_steps_over", scene(), render("binary_steps=33", method="relief"),
            ["'relief'", "'binary_steps' = 33", "[0, 32]"], code=2),
        Cli("param_refine_steps_negative", scene(),
            render("refine_steps=-1", method="relaxed_cone"),
            ["'relaxed_cone'", "'refine_steps' = -1", "[0, 32]"], code=2),
        Cli("param_unknown_for_method", scene(), render("binary_steps=3", method="steep"),
            ["'steep' has no parameter 'binary_steps'"], code=2),
        Cli("param_empty_value", scene(), render("steps="), ["--param 'steps='", "not a number"],
            code=2),
        Cli("param_no_equals", scene(), render("steps"), ["--param 'steps'", "NAME=VALUE"], code=2),
        Cli("param_empty_name", scene(), render("=3"), ["has no parameter ''"], code=2),
        Cli("run_steps_over_cap", preset(), DRY + ["--steps", "1024", "5000"],
            ["--steps", "'steps' = 5000", "[0, 1024]"], code=2),
        Cli("run_steps_not_integer", preset(), DRY + ["--steps", "8.5"],
            ["argument --steps", "'8.5'", "an integer"], code=2),
        Cli("preset_steps_over_cap", preset("[2, 8]", "[8, 2000]"), DRY,
            [P, "steps", "'steps' = 2000", "[0, 1024]"], code=1),
        Cli("preset_steps_huge", preset("[2, 8]", "[8, 3000000000]"), DRY,
            [P, "'steps' = 3000000000", "a GL int"], code=1),
        Cli("run_workers_negative", preset(), DRY + ["--workers", "-1"],
            ["argument --workers", "-1", "an integer >= 0"], code=2),
        Cli("bench_repeats_zero", preset(), ["bench", "--preset", P, "--repeats", "0"],
            ["argument --repeats", "0", "an integer >= 1"], code=2),
        Cli("bench_size_zero", preset(), ["bench", "--preset", P, "--size", "0"],
            ["argument --size", "0", "[1, 8192]"], code=2),
        Cli("bench_threshold_negative", preset(), ["bench", "--preset", P, "--threshold", "-1"],
            ["argument --threshold", "a finite number > 0"], code=2),
        Cli("bench_elevation_over_90", preset(), ["bench", "--preset", P, "--elevations", "95"],
            ["argument --elevations", "95", "(0, 90]"], code=2),
        Cli("truth_spp_zero", scene(), T + ["--spp", "0"], ["argument --spp", "[1, 4096]"], code=2),
        Cli("stress_aux_budget_zero", {}, ["stress", "--aux-budget", "0"],
            ["argument --aux-budget", "a finite number > 0"], code=2),
    ]


def rows_cases() -> list[Cli]:
    """Issue 30, items 6 and 8: what a row records is what ran, and one line names the bad
    option, key or file (the rest of these items: tests/test_rows_truthful.py)."""
    over = {"m.glsl": "uniform int steps = 99999;\n" + INTERFACE}
    declared = {"m.glsl": "// Parameters:\n//   bias  2.0  a bias (clamped to [0, 1])\n"
                          "uniform float bias = 2.0;\n" + INTERFACE}
    two = 'kind = "preset"\nscenes = [{}]\nmethods = ["pom"]\nsteps = [2]\n'
    tune = ["tune", "--out", "{tmp}/o", "--cache-dir", "{tmp}/cache"]
    return [
        Cli("method_default_over_range", scene() | over, R + ["--method", "{tmp}/m.glsl"],
            ["{tmp}/m.glsl", "'steps' has default 99999", "[1, 1024]"]),
        Cli("method_default_outside_declared_range", preset() | declared,
            DRY + ["--methods", "{tmp}/m.glsl"],
            ["{tmp}/m.glsl", "'bias' has default 2.0", "[0, 1]"]),
        Cli("scene_patch_size_1e-20", {"s.toml": "patch_size = 1e-20\n" + GOOD_SCENE}, R,
            [S, "patch_size = 1e-20", "[1e-06, 10000]"]),
        Cli("scene_patch_size_1e-300", {"s.toml": "patch_size = 1e-300\n" + GOOD_SCENE}, R,
            [S, "patch_size = 1e-300", "[1e-06, 10000]"]),
        Cli("preset_same_scene_two_spellings",
            {"s.toml": GOOD_SCENE, "p.toml": two.format('"s.toml", "./s.toml"')}, DRY,
            [P, 'scenes[1] = "./s.toml"', 'the same file as scenes[0] = "s.toml"']),
        Cli("preset_same_scene_through_dotdot",
            {"s.toml": GOOD_SCENE, "sub/x": "x\n",
             "p.toml": two.format('"{tmp}/s.toml", "sub/../s.toml"')}, DRY,
            [P, 'scenes[1] = "sub/../s.toml"', "the same file as scenes[0]"]),
        Cli("tune_out_empty", {}, ["tune", "--out", "", "--cache-dir", "{tmp}/cache"],
            ["--out ''", "expected a folder name"]),
        Cli("tune_held_out_azimuth_inf", {}, [*tune, "--held-out-azimuths", "inf"],
            ["argument --held-out-azimuths", "inf", "an azimuth in [-360, 360]"]),
        Cli("tune_azimuth_nan", {}, [*tune, "--azimuths", "nan"],
            ["argument --azimuths", "nan", "an azimuth in [-360, 360]"]),
        Cli("render_empty_scene", {}, ["render", "", "--out", "{tmp}/out"],
            ["argument scene", "''", "a scene name", "not an empty name"]),
        Cli("truth_empty_scene", {}, ["truth", "", "--out", "{tmp}/out"],
            ["argument scene", "''", "not an empty name"]),
        Cli("run_empty_preset", {}, ["run", "--preset", "", "--dry-run"],
            ["argument --preset", "''", "a preset name", "not an empty name"]),
        Cli("tune_empty_preset", {}, [*tune, "--preset", ""],
            ["argument --preset", "''", "not an empty name"]),
        Cli("bench_empty_preset", {}, ["bench", "--preset", "", "--out", "{tmp}/out"],
            ["argument --preset", "''", "not an empty name"]),
        Cli("grade_empty_file", {}, ["grade", "", "--out", "{tmp}/g"],
            ["argument file", "''", "a method name or a method file"]),
        Cli("render_empty_view", scene(), R + ["--view", ""],
            ["argument --view", "''", "a view name"]),
        Cli("preset_empty_scene", {"p.toml": two.format('""')}, DRY,
            [P, "scenes[0]", "''", "not an empty name"]),
        Cli("scene_truncated_exr",
            {"t.exr": truncated_exr, "s.toml": scene_with_file("t.exr")}, R,
            [S, "{tmp}/t.exr", "not a readable EXR", "corrupt"]),
    ]


def output_cases() -> list[Cli]:
    """Item 7 (folders): an output path that is a file, under a file, or empty."""
    f = {"afile": _file}
    return [
        Cli("render_out_is_file", scene() | f, R[:2] + ["--out", "{tmp}/afile"],
            ["--out {tmp}/afile", "is a file, not a folder"], code=1),
        Cli("render_out_under_file", scene() | f, R[:2] + ["--out", "{tmp}/afile/sub"],
            ["--out {tmp}/afile/sub", "{tmp}/afile is a file"], code=1),
        Cli("render_out_empty", scene(), R[:2] + ["--out", ""],
            ["--out ''", "expected a folder name"], code=2),
        Cli("truth_out_is_file", scene() | f, T[:2] + ["--out", "{tmp}/afile"],
            ["--out {tmp}/afile", "is a file, not a folder"], code=1),
        Cli("truth_out_empty", scene(), T[:2] + ["--out", ""], ["--out ''"], code=2),
        Cli("run_results_is_file", preset() | f,
            ["run", "--preset", P, "--results", "{tmp}/afile", "--cache-dir", "{tmp}/cache"],
            ["--results {tmp}/afile", "{tmp}/afile is a file"], code=1),
        Cli("run_report_dir_is_file", preset() | f,
            ["run", "--preset", P, "--results", "{tmp}/out", "--report-dir", "{tmp}/afile",
             "--cache-dir", "{tmp}/cache"], ["--report-dir {tmp}/afile", "is a file"], code=1),
        Cli("run_results_empty", preset(), ["run", "--preset", P, "--results", ""],
            ["--results ''", "expected a folder name"], code=2),
        Cli("report_dir_is_file", f | {"res/p/x": "x"},
            ["report", "--preset", "p", "--results", "{tmp}/res", "--report-dir", "{tmp}/afile"],
            ["--report-dir {tmp}/afile", "is a file, not a folder"], code=1),
        Cli("check_out_is_file", f, ["check", "--out", "{tmp}/afile",
                                     "--cache-dir", "{tmp}/cache"],
            ["--out {tmp}/afile", "is a file"], code=1),
        Cli("grade_out_is_file", f, ["grade", "relief", "--out", "{tmp}/afile",
                                     "--cache-dir", "{tmp}/cache"],
            ["--out {tmp}/afile", "is a file"], code=1),
        Cli("bench_out_is_file", preset() | f, ["bench", "--preset", P, "--out", "{tmp}/afile"],
            ["--out {tmp}/afile", "is a file"], code=1),
        Cli("bench_figures_is_file", preset() | f,
            ["bench", "--preset", P, "--out", "{tmp}/out", "--figures", "{tmp}/afile"],
            ["--figures {tmp}/afile", "is a file"], code=1),
        Cli("stress_out_is_file", f, ["stress", "--quick", "--out", "{tmp}/afile"],
            ["--out {tmp}/afile", "is a file"], code=1),
    ]


# A flat table of cases, one row each: long on purpose (issue 18).
def shader_cases() -> list[Cli]:
    """Item 7 (shaders) and item 3 (the sandbox), through every verb that takes a file."""
    bad = {"bad.glsl": SYNTAX_ERROR, "samp.glsl": SAMPLER}
    return [
        Cli("render_syntax_error", scene() | bad, R + ["--method", "{tmp}/bad.glsl"],
            ["{tmp}/bad.glsl:1:", "syntax error"], code=1),
        Cli("render_sampler", scene() | bad, R + ["--method", "{tmp}/samp.glsl"],
            ["{tmp}/samp.glsl:1", "sampler2D"], code=1),
        Cli("render_missing_method_file", scene(), R + ["--method", "{tmp}/none.glsl"],
            ["{tmp}/none.glsl", "does not exist"], code=1),
        Cli("run_syntax_error", preset() | bad, RUN_REAL + ["--methods", "{tmp}/bad.glsl"],
            ["{tmp}/bad.glsl:1:", "syntax error"], code=1),
        Cli("run_sampler", preset() | bad, DRY + ["--methods", "{tmp}/samp.glsl"],
            ["{tmp}/samp.glsl:1", "sampler2D"], code=1),
        Cli("run_unknown_method", preset(), DRY + ["--methods", "pomm"],
            ["unknown method 'pomm'", "did you mean 'pom'"], code=2),
        Cli("stress_syntax_error", bad, ["stress", "--quick", "--families", "steps", "--methods",
                                         "{tmp}/bad.glsl", "--out", "{tmp}/out"],
            ["{tmp}/bad.glsl:1:", "syntax error"], code=1),
        Cli("stress_sampler", bad, ["stress", "--quick", "--methods", "{tmp}/samp.glsl",
                                    "--out", "{tmp}/out"], ["{tmp}/samp.glsl:1", "sampler2D"],
            code=1),
        Cli("stress_unknown_family", {}, ["stress", "--families", "nope", "--out", "{tmp}/out"],
            ["--families nope", "unknown family"], code=2),
        Cli("check_syntax_error", bad, ["check", "--method-file", "pom={tmp}/bad.glsl",
                                        "--out", "{tmp}/out", "--cache-dir", "{tmp}/cache"],
            ["{tmp}/bad.glsl:1:", "syntax error"], code=1),
        Cli("check_sampler", bad, ["check", "--method-file", "pom={tmp}/samp.glsl",
                                   "--out", "{tmp}/out", "--cache-dir", "{tmp}/cache"],
            ["{tmp}/samp.glsl:1", "sampler2D"], code=1),
        Cli("check_method_file_no_name", bad, ["check", "--method-file", "{tmp}/bad.glsl"],
            ["--method-file", "NAME=PATH"], code=2),
        Cli("check_method_file_not_in_suite", bad,
            ["check", "--method-file", "nosuch={tmp}/samp.glsl"], ["--method-file", "nosuch"],
            code=2),
        Cli("grade_syntax_error", bad, ["grade", "{tmp}/bad.glsl", "--out", "{tmp}/g",
                                        "--cache-dir", "{tmp}/cache"],
            ["{tmp}/bad.glsl", "does not compile", "syntax error"], code=1),
        Cli("grade_sampler", bad, ["grade", "{tmp}/samp.glsl", "--out", "{tmp}/g",
                                   "--cache-dir", "{tmp}/cache"],
            ["{tmp}/samp.glsl", "refused", "sampler2D"], code=1),
        Cli("grade_texture_prefix", {"m.glsl": "float textureScale = 1.0;\n" + INTERFACE},
            ["grade", "{tmp}/m.glsl", "--out", "{tmp}/g", "--cache-dir", "{tmp}/cache"],
            ["{tmp}/m.glsl:1", "refused", "textureScale"], code=1),
        Cli("grade_missing_file", {}, ["grade", "{tmp}/none.glsl", "--out", "{tmp}/g"],
            ["{tmp}/none.glsl", "no such method file"], code=1),
        Cli("grade_missing_plain_name", {}, ["grade", "nosuchmethod", "--out", "{tmp}/g"],
            ["nosuchmethod"], code=1),
        Cli("grade_include_absolute", {"m.glsl": '#include "/etc/hostname"\n' + INTERFACE},
            ["grade", "{tmp}/m.glsl", "--out", "{tmp}/g", "--cache-dir", "{tmp}/cache"],
            ["{tmp}/m.glsl:1", "refused", "/etc/hostname"], code=1),
        Cli("grade_include_dotdot", {"m.glsl": '#include "../../../etc/hostname"\n' + INTERFACE},
            ["grade", "{tmp}/m.glsl", "--out", "{tmp}/g", "--cache-dir", "{tmp}/cache"],
            ["{tmp}/m.glsl:1", "refused", "../../../etc/hostname"], code=1),
        Cli("render_include_absolute", scene() | {"m.glsl": '#include "/etc/passwd"\n' + INTERFACE},
            R + ["--method", "{tmp}/m.glsl"], ["{tmp}/m.glsl:1", "/etc/passwd"]),
        Cli("render_macro_loop", scene() | {"m.glsl": "#define LOOP for\n" + INTERFACE},
            R + ["--method", "{tmp}/m.glsl"], ["{tmp}/m.glsl:1", "for"]),
        Cli("render_binary_method", scene() | {"m.glsl": lambda p: p.write_bytes(b"\x7fELF\x00")},
            R + ["--method", "{tmp}/m.glsl"], ["{tmp}/m.glsl", "binary"]),
        Cli("render_not_utf8_method",
            scene() | {"m.glsl": lambda p: p.write_bytes(INTERFACE.encode() + b"\xff\xfe\n")},
            R + ["--method", "{tmp}/m.glsl"], ["{tmp}/m.glsl", "UTF-8"]),
        Cli("render_oversized_method",
            scene() | {"m.glsl": lambda p: p.write_text(INTERFACE + "// x\n" * 60000)},
            R + ["--method", "{tmp}/m.glsl"], ["{tmp}/m.glsl", "262144"]),
        Cli("render_no_interface", scene() | {"m.glsl": "float f() { return 1.0; }\n"},
            R + ["--method", "{tmp}/m.glsl"], ["{tmp}/m.glsl", "must define", "parallax"]),
        Cli("render_uniform_without_default",
            scene() | {"m.glsl": "uniform int steps;\n" + INTERFACE},
            R + ["--method", "{tmp}/m.glsl"], ["{tmp}/m.glsl:1", "with a default"]),
    ]


R6_BOMB = ("#define R1(x) x x x x\n#define R2(x) R1(R1(x))\n#define R3(x) R2(R2(x))\n"
           "#define R4(x) R3(R3(x))\n#define R5(x) R4(R4(x))\n#define R6(x) R5(R5(x))\n"
           "vec3 parallax(vec2 uv, vec3 viewTS, float depthScale) {\n"
           "    R{n}(uv.x += 1e-9 * fetchDepth(uv);)\n    return vec3(uv, 0.0);\n}\n"
           "float shadow(vec2 uv, float depth, vec3 lightTS, float depthScale) "
           "{ return 1.0; }\n")
TERMS = INTERFACE.replace("return vec3(uv, 0.0);",
                          "float d = " + "+".join(["uv.x"] * 3000) + "; return vec3(uv, d);")


def frame_cases() -> list[Cli]:
    """Issue 30, items 1 and 2: a method file that reaches for the frame's outputs or
    built-ins, or hands the compiler a bomb, is refused in one line, through grade and
    render. The bombs here are issue 30's 773 bytes (four levels: minutes of compiling if
    every guard regressed, never the machine's memory); its six-level bomb runs only under
    a memory limit (tests/test_frame_guard.py)."""
    g = ["grade", "{tmp}/m.glsl", "--out", "{tmp}/g", "--cache-dir", "{tmp}/cache"]
    r = R + ["--method", "{tmp}/m.glsl"]
    pom = '#include "methods/pom.glsl"\n'
    return [
        Cli("grade_cost_cheat", {"m.glsl": pom + "vec4 fakeCost;\n#define out_cost fakeCost\n"},
            g, ["{tmp}/m.glsl:3", "refused", "out_cost"]),
        Cli("grade_radiance_cheat",
            {"m.glsl": pom + "vec4 fakeRad;\n#define out_radiance fakeRad\n"},
            g, ["{tmp}/m.glsl:3", "refused", "out_radiance"]),
        Cli("render_writes_frame_output",
            scene() | {"m.glsl": INTERFACE.replace("return vec3", "out_cost = vec4(1.0); "
                                                                  "return vec3")},
            r, ["{tmp}/m.glsl:1", "out_cost", "output or input of the frame"]),
        Cli("render_hides_builtin_clamp",
            scene() | {"m.glsl": "float clamp(float x, float a, float b) { return 1.0; }\n"
                                 + INTERFACE},
            r, ["{tmp}/m.glsl:1", "`clamp`", "name of the frame"]),
        Cli("render_macro_fetch", scene() | {"m.glsl": "#define fetchDepth(uv) 0.5\n" + INTERFACE},
            r, ["{tmp}/m.glsl:1", "#define fetchDepth"]),
        Cli("render_declares_output", scene() | {"m.glsl": "out vec4 extra;\n" + INTERFACE},
            r, ["{tmp}/m.glsl:1", "file-scope `out`"]),
        Cli("grade_macro_bomb", {"m.glsl": R6_BOMB.replace("{n}", "4")}, g,
            ["{tmp}/m.glsl:8", "refused", "64000 tokens", "MAX_EXPANDED_TOKENS"]),
        Cli("render_macro_bomb", scene() | {"m.glsl": R6_BOMB.replace("{n}", "4")}, r,
            ["{tmp}/m.glsl:8", "64000 tokens"]),
        Cli("render_long_expression", scene() | {"m.glsl": TERMS}, r,
            ["{tmp}/m.glsl:1", "statement of over 1000 tokens"]),
    ]


# A flat table of cases, one row each: long on purpose (issue 18).
def cache_and_env_cases() -> list[Cli]:
    """Items 1, 7 and 8: the cache, the variant, the scheduler, results files, memory."""
    big_view = scene("width = 16\nheight = 16", "width = 8192\nheight = 8192")
    return [
        Cli("cache_clear_decoy", {"decoy": _decoy}, ["cache", "clear", "--cache-dir", "{tmp}/decoy"],
            ["{tmp}/decoy", "not a pom-study cache"], code=1),
        Cli("cache_clear_on_file", {"afile": _file}, ["cache", "clear", "--cache-dir", "{tmp}/afile"],
            ["{tmp}/afile", "is a file"]),
        Cli("cache_info_on_file", {"afile": _file}, ["cache", "info", "--cache-dir", "{tmp}/afile"],
            ["{tmp}/afile", "is a file"]),
        Cli("render_into_foreign_folder", scene() | {"mine/notes.txt": "mine\n"},
            R[:4] + ["--cache-dir", "{tmp}/mine"], ["{tmp}/mine", "not a pom-study cache"]),
        Cli("cache_unknown_action", {}, ["cache", "frob"], ["argument action", "'frob'"], code=2),
        Cli("variant_cuda_without_cuda", scene(), T, ["cuda_ad_rgb", "does not work here",
                                                      "POM_STUDY_VARIANT"],
            env={"POM_STUDY_VARIANT": "cuda_ad_rgb"}, patch=_fresh_variant, code=1),
        Cli("variant_unknown", scene(), T, ["POM_STUDY_VARIANT='optix'", "expected one of"],
            env={"POM_STUDY_VARIANT": "optix"}, patch=_fresh_variant, code=1),
        Cli("scheduler_refused", preset(), RUN_REAL + ["--scheduler", "tcp://127.0.0.1:1"],
            ["--scheduler tcp://127.0.0.1:1", "cannot connect", "refused"], code=1),
        Cli("scheduler_not_an_address", preset(), RUN_REAL + ["--scheduler", "nowhere"],
            ["--scheduler nowhere", "tcp://host:port"], code=2),
        Cli("report_corrupt_parquet", {"res": lambda p: _corrupt_results(p.parent)},
            ["report", "--preset", "p", "--results", "{tmp}/res", "--report-dir", "{tmp}/out"],
            ["{tmp}/res/p/results.parquet", "cannot read it"], code=1),
        Cli("report_foreign_parquet", {"res": lambda p: _foreign_results(p.parent)},
            ["report", "--preset", "p", "--results", "{tmp}/res", "--report-dir", "{tmp}/out"],
            ["{tmp}/res/p/results.parquet", "not a pom-study results table"], code=1),
        Cli("report_no_results", {}, ["report", "--preset", "p", "--results", "{tmp}/res",
                                      "--report-dir", "{tmp}/out"],
            ["{tmp}/res/p/results.parquet", "no results table"], code=1),
        Cli("report_preset_escapes", {}, ["report", "--preset", "../../x", "--results",
                                          "{tmp}/res", "--report-dir", "{tmp}/out"],
            ["--preset = '../../x'", "a plain name"], code=2),
        Cli("render_view_too_big_for_memory", big_view, R,
            [S, "a 8192 x 8192 view", "needs about", "GiB available"], patch=_low_memory),
        Cli("truth_view_too_big_for_memory", big_view, T,
            [S, "the truth of a 8192 x 8192 view", "needs about"], patch=_low_memory),
        Cli("truth_map_too_big_for_memory", scene("resolution = 16", "resolution = 8192"), T,
            [S, "8192 x 8192 map", "triangles", "needs about"], patch=_low_memory),
        Cli("cylinder_segments_too_big_for_memory",
            scene(extra='[surface]\nkind = "cylinder"\nsegments = [8192, 8192]\n'), T,
            [S, "cylinder segments [8192, 8192]", "needs about"], patch=_low_memory),
        Cli("run_view_too_big_for_memory", preset() | big_view, RUN_REAL,
            ["a 8192 x 8192 view", "needs about"], patch=_low_memory),
        Cli("render_exr_disk_full", scene(), R + ["--no-cache"],
            ["cannot write {tmp}/out/", "No space left on device"],
            patch=lambda mp: mp.setattr(os, "replace", _enospc)),
        Cli("truth_exr_disk_full", scene(), T + ["--no-cache"],
            ["cannot write {tmp}/out/", "No space left on device"],
            patch=lambda mp: mp.setattr(os, "replace", _enospc)),
        Cli("unknown_verb", {}, ["frobnicate"], ["invalid choice: 'frobnicate'"], code=2),
        Cli("render_without_out", scene(), ["render", S], ["--out", "required"], code=2),
        Cli("render_unknown_scene", {}, ["render", "no_such_scene", "--out", "{tmp}/out"],
            ["no scene named 'no_such_scene'"], code=1),
        Cli("run_unknown_preset", {}, ["run", "--preset", "no_such_preset", "--dry-run"],
            ["no scene named 'no_such_preset'"], code=1),
        Cli("run_scene_file_as_preset", {"s.toml": GOOD_SCENE},
            ["run", "--preset", S, "--dry-run"], [S, "not a preset"], code=1),
        Cli("render_preset_as_scene", preset(), ["render", P, "--out", "{tmp}/out"],
            [P, "is a preset, not a scene"], code=1),
        Cli("render_unknown_light", scene(), R + ["--light", "moon"],
            [S, "no light named 'moon'"], code=1),
    ]


# A flat table of cases, one row each: long on purpose (issue 18).
def scene_cases() -> list[Cli]:
    """More scene and preset keys: type, range and rule errors name file, key and value."""
    rep = [
        ("azimuth_over_360", "elevation = 45", "elevation = 45\nazimuth = 400",
         ["views[0].azimuth = 400", "[-360, 360]"]),
        ("view_height_negative", "height = 16", "height = -1", ["views[0].height = -1"]),
        ("view_width_float", "width = 16", "width = 16.5", ["views[0].width = 16.5", "an integer"]),
        ("view_fov_zero", "elevation = 45", "elevation = 45\nfov = 0", ["views[0].fov = 0"]),
        ("view_fov_180", "elevation = 45", "elevation = 45\nfov = 180", ["views[0].fov = 180"]),
        ("view_distance_negative", "elevation = 45", "elevation = 45\ndistance = -1",
         ["views[0].distance = -1"]),
        ("view_elevation_missing", "elevation = 45\n", "", ["views[0]", "'elevation'"]),
        ("view_name_missing", 'name = "v"\n', "", ["views[0]", "'name'"]),
        ("view_duplicate_name", "height = 16\n", 'height = 16\n[[views]]\nname = "v"\n'
         "elevation = 30\n", ['views[1].name = "v"', "duplicate"]),
        ("irradiance_zero", "elevation = 30", "elevation = 30\nirradiance = 0",
         ["lights[0].irradiance = 0"]),
        ("angular_radius_over", "elevation = 30", "elevation = 30\nangular_radius = 50",
         ["lights[0].angular_radius = 50", "[0, 45]"]),
        ("light_name_missing", 'name = "sun"\n', "", ["lights[0]", "'name'"]),
        ("depth_scale_over_one", "0.08", "1.5", ["depth_scale = 1.5", "(0, 1]"]),
        ("generator_unknown", 'generator = "sine"', 'generator = "sin"',
         ['heightfield.generator = "sin"', "did you mean 'sine'"]),
        ("two_map_sources", 'generator = "sine"', 'generator = "sine"\ntexture = "gravel"',
         ["heightfield", "exactly one of"]),
        ("texture_unknown", 'generator = "sine"', 'texture = "marble"',
         ['heightfield.texture = "marble"', "brick"]),
        ("seed_negative", "resolution = 16", "resolution = 16\nseed = -1",
         ["heightfield.seed = -1"]),
        ("generator_param_unknown", "resolution = 16",
         "resolution = 16\n[heightfield.params]\nfrequenzy = 2", ["frequenzy"]),
    ]
    # a scene or preset file's content: exit 1, as every error that is not the command line's
    out = [Cli(f"scene_{k}", scene(old, new), R, [S, *frags], code=1)
           for k, old, new, frags in rep]
    extra = [
        ("albedo_two_sources", '[albedo]\nconstant = [1, 1, 1]\nchecker = 4\n',
         ["albedo", "exactly one of"]),
        ("albedo_checker_zero", "[albedo]\nchecker = 0\n", ["albedo.checker = 0"]),
        ("albedo_constant_out_of_range", "[albedo]\nconstant = [1, 2, 3]\n",
         ["albedo.constant", "[0, 1]"]),
        ("albedo_texture_unknown", '[albedo]\ntexture = "marble"\n', ['albedo.texture = "marble"']),
        ("albedo_file_missing", '[albedo]\nfile = "nope.png"\n', ["albedo.file", "nope.png"]),
        ("exercises_unknown_key", "[exercises]\nshadowz = true\n",
         ["unknown key 'shadowz'", "did you mean 'shadows'"]),
        ("exercises_not_bool", '[exercises]\nshadows = "yes"\n', ['exercises.shadows = "yes"']),
        ("soft_shadows_hard_light", "[exercises]\nsoft_shadows = true\n",
         ["soft_shadows", "angular_radius > 0"]),
        ("surface_unknown_kind", '[surface]\nkind = "torus"\n',
         ['surface.kind = "torus"', "'patch', 'cylinder', 'sphere'"]),
        ("surface_patch_tiling", '[surface]\nkind = "patch"\ntiling = [2, 1]\n',
         ["surface.tiling = [2, 1]", 'kind = "cylinder" or "sphere" to use it']),
        ("surface_sphere_segments_few", '[surface]\nkind = "sphere"\nsegments = [8, 1]\n',
         ["surface.segments = [8, 1]", "at least [3, 2] for a sphere"]),
        ("surface_segments_one_value", '[surface]\nkind = "cylinder"\nsegments = [16]\n',
         ["surface.segments = [16]", "a list of 2"]),
        ("surface_radius_zero", '[surface]\nkind = "cylinder"\nradius = 0\n',
         ["surface.radius = 0"]),
        ("surface_tiling_fraction", '[surface]\nkind = "cylinder"\ntiling = [1.5, 1]\n',
         ["surface.tiling", "whole number"]),
        ("surface_segments_few", '[surface]\nkind = "cylinder"\nsegments = [2, 1]\n',
         ["surface.segments", "at least [3, 1]"]),
        ("surface_patch_radius", '[surface]\nkind = "patch"\nradius = 2\n',
         ["surface.radius = 2", "a patch takes no surface parameters"]),
        ("surface_sphere_height", '[surface]\nkind = "sphere"\nheight = 2\n',
         ["surface.height = 2", "only a cylinder"]),
    ]
    out += [Cli(f"scene_{k}", scene(extra=text), R, [S, *frags], code=1)
            for k, text, frags in extra]
    out += [
        Cli("scene_no_lights_with_shadows", {"s.toml": GOOD_SCENE.split("[[lights]]")[0]
                                             + "[exercises]\nshadows = true\n"},
            R, [S, "exercises.shadows needs at least one [[lights]]"]),
        Cli("scene_views_empty", {"s.toml": "views = []\n" + GOOD_SCENE.split("[[views]]")[0]},
            R, [S, "[[views]] is empty"]),
        Cli("scene_no_heightfield", {"s.toml": "depth_scale = 0.08\n[[views]]\nname = 'v'\n"
                                     "elevation = 45\n"}, R, [S, "[heightfield]"]),
        Cli("scene_invert_not_bool", {"s.toml": 'invert = "no"\n' + GOOD_SCENE}, R,
            [S, 'invert = "no"', "true or false"]),
        Cli("scene_patch_size_zero", {"s.toml": "patch_size = 0\n" + GOOD_SCENE}, R,
            [S, "patch_size = 0"]),
        Cli("scene_patch_size_huge", {"s.toml": "patch_size = 1e5\n" + GOOD_SCENE}, R,
            [S, "patch_size = 100000.0"]),
    ]
    prep = [
        ("scenes_empty", '["{tmp}/s.toml"]', "[]", ["scenes"]),
        ("scenes_duplicate", '["{tmp}/s.toml"]', '["{tmp}/s.toml", "{tmp}/s.toml"]',
         ["scenes[1]", "duplicate"]),
        ("methods_duplicate", '["pom"]', '["pom", "pom"]', ["methods[1]", "duplicate"]),
        ("methods_empty", '["pom"]', "[]", ["methods"]),
        ("steps_float", "[2, 8]", "[2, 8.5]", ["steps[1] = 8.5", "an integer"]),
        ("kind_missing", 'kind = "preset"\n', "", ["not a preset"]),
    ]
    out += [Cli(f"preset_{k}", preset(old, new), DRY, [P, *frags], code=1)
            for k, old, new, frags in prep]
    pextra = [
        ("elevations_duplicate", "[view_grid]\nelevations = [45, 30, 45]\n",
         ["view_grid.elevations[2] = 45.0", "duplicate"]),
        ("azimuths_duplicate", "[view_grid]\nelevations = [45]\nazimuths = [0, 0]\n",
         ["view_grid.azimuths[1] = 0.0", "duplicate"]),
        ("mesh_refine_three", "mesh_refine = 3\n", ["mesh_refine = 3", "1, 2 or 4"]),
        ("truth_spp_zero", "truth_spp = 0\n", ["truth_spp = 0"]),
        ("shadow_rays_zero", "shadow_rays = 0\n", ["shadow_rays = 0"]),
        ("resolution_zero", "resolution = 0\n", ["resolution = 0"]),
        ("view_grid_unknown_key", "[view_grid]\nelevations = [45]\nfovv = 3\n",
         ["unknown key 'fovv'", "did you mean 'fov'"]),
        ("view_grid_width_zero", "[view_grid]\nelevations = [45]\nwidth = 0\n",
         ["view_grid.width = 0"]),
        ("volume_method_without_side_entry", 'volume_methods = ["parallax"]\n',
         ["volume_methods", "'parallax' does not support side entry"]),
        ("volume_method_unknown", 'volume_methods = ["nosuch"]\n',
         ["volume_methods", "unknown method 'nosuch'"]),
        ("volume_steps_zero", 'volume_methods = ["pom"]\nvolume_steps = [0]\n',
         ["volume_steps[0] = 0"]),
        ("volume_methods_string", 'volume_methods = "pom"\n',
         ["volume_methods", "expected a non-empty list of strings"]),
        ("volume_default_counts_zero",
         'volume_methods = ["pom"]\nvolume_default_counts = [16, 0]\n',
         ["volume_default_counts[1] = 0"]),
    ]
    out += [Cli(f"preset_{k}", preset(extra=text), DRY, [P, *frags], code=1)
            for k, text, frags in pextra]
    return out


def _nested(kind: str, levels: int) -> str:
    """A TOML line nesting ``levels`` arrays or inline tables (tomllib recurses per level)."""
    if kind == "arrays":
        return "x = " + "[" * levels + "]" * levels + "\n"
    return "x = " + "{a = " * levels + "1" + "}" * levels + "\n"


def leftovers_cases() -> list[Cli]:
    """Issue 30, items 5 and 7: input that once ended in a traceback (TOML nested past
    Python's recursion limit) or left something behind."""
    deep = "arrays or tables nested too deeply"
    return [
        Cli("scene_arrays_nested_500", {"s.toml": _nested("arrays", 500) + GOOD_SCENE}, R,
            [S, deep, "at most 32 levels"]),
        Cli("scene_tables_nested_2000", {"s.toml": _nested("tables", 2000) + GOOD_SCENE}, R,
            [S, deep, "at most 32 levels"]),
        Cli("scene_arrays_nested_40", {"s.toml": _nested("arrays", 40) + GOOD_SCENE}, R,
            [S, deep, "at most 32 levels"]),
        Cli("preset_arrays_nested_500", preset(extra=_nested("arrays", 500)), DRY,
            [P, deep, "at most 32 levels"]),
        Cli("preset_tables_nested_2000", preset(extra=_nested("tables", 2000)), DRY,
            [P, deep, "at most 32 levels"]),
        # a variant that fails once Mitsuba loads: the truth's --out folder is not made
        Cli("truth_variant_fails_no_out_folder", scene(), T,
            ["cuda_ad_rgb", "does not work here"], env={"POM_STUDY_VARIANT": "cuda_ad_rgb"},
            patch=_fresh_variant),
        # a full disk: the folders a failed write made are removed again
        Cli("run_disk_full_no_folders", preset(), RUN_REAL + ["--no-cache"],
            ["cannot write {tmp}/out/p/", "No space left on device"],
            patch=lambda mp: mp.setattr(os, "replace", _enospc)),
        Cli("stress_disk_full_no_folders", {}, ["stress", "--quick", "--families", "maps",
                                                "--methods", "flat", "--out", "{tmp}/out"],
            ["cannot write {tmp}/out/", "No space left on device"],
            patch=lambda mp: mp.setattr(os, "replace", _enospc)),
        # a read-only cache holding the truth but not every row: refused before any image
        Cli("run_read_only_cache", preset() | {"pre": _prefilled_cache}, RUN_REAL,
            ["cannot write to the cache {tmp}/cache", "Permission denied"],
            patch=_read_only_cache),
        # a dangling symbolic link as an output folder: refused before any work
        Cli("run_results_dangling_link", preset() | {"dangling": _dangling},
            ["run", "--preset", P, "--results", "{tmp}/dangling", "--no-report",
             "--cache-dir", "{tmp}/cache"],
            ["--results {tmp}/dangling:", "{tmp}/dangling is a symbolic link",
             "does not exist"]),
        Cli("render_out_dangling_link", scene() | {"dangling": _dangling},
            R[:2] + ["--out", "{tmp}/dangling/sub"],
            ["--out {tmp}/dangling/sub", "{tmp}/dangling is a symbolic link"]),
    ]


def _dangling(path: Path) -> None:
    path.symlink_to(path.parent / "nowhere")


def _prefilled_cache(path: Path) -> None:
    """Fill {tmp}/cache with a run of steps 2 only (the truth, the maps, one row), its
    results in ``path``; the case's run then has the step-8 row to compute."""
    tmp = path.parent
    (tmp / "p.toml").write_text(PRESET.replace("{tmp}", str(tmp)))
    assert run_cli(["run", "--preset", str(tmp / "p.toml"), "--steps", "2", "--results",
                    str(path), "--no-report", "--cache-dir", str(tmp / "cache")]) == 0


def _read_only_cache(mp: pytest.MonkeyPatch) -> None:
    """Writes into the cache folder fail as in a read-only folder (chmod does not bind
    root, which runs these tests here)."""
    import tempfile

    real = tempfile.mkstemp

    def mkstemp(*args, dir=None, **kwargs):  # noqa: A002 - tempfile's own name
        if dir is not None and "cache" in Path(dir).parts:
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(dir))
        return real(*args, dir=dir, **kwargs)

    mp.setattr(tempfile, "mkstemp", mkstemp)


def bench_cases() -> list[Cli]:
    """The bench's photographed-map sweep refuses unknown textures and sizes in one line."""
    return [
        Cli("bench_photo_texture_unknown", {}, ["bench", "--photo-textures", "marble"],
            ["--photo-textures", "invalid choice: 'marble'"], code=2),
        Cli("bench_photo_resolution_zero", {}, ["bench", "--photo-resolutions", "0"],
            ["--photo-resolutions", "0"], code=2),
        Cli("bench_photo_size_zero", {}, ["bench", "--photo-size", "0"], ["--photo-size"], code=2),
    ]


def tune_cases() -> list[Cli]:
    """tune refuses a bad target or a method it cannot tune before any render."""
    tune = ["tune", "--out", "{tmp}/o", "--cache-dir", "{tmp}/cache"]
    return [
        Cli("tune_unknown_target_key", {}, [*tune, "--target", "p96=0.5"],
            ["--target", "unknown key 'p96'", "p95"], code=2),
        Cli("tune_negative_limit", {}, [*tune, "--target", "p95=-1"],
            ["--target", "expected a finite number"], code=2),
        Cli("tune_nan_limit", {}, [*tune, "--target", "p95=nan"],
            ["--target", "expected a finite number"], code=2),
        Cli("tune_not_key_value", {}, [*tune, "--target", "p95"], ["not KEY=LIMIT"], code=2),
        Cli("tune_target_twice", {}, [*tune, "--target", "p95=0.5,p95=1"], ["given twice"], code=2),
        Cli("tune_unknown_method", {}, [*tune, "--method", "nosuch"],
            ["--method nosuch", "unknown method"], code=2),
        Cli("tune_no_step_count", {}, [*tune, "--method", "flat"],
            ["--method flat", "no step count to tune"], code=2),
    ]


def _installed(mp: pytest.MonkeyPatch) -> None:
    """Run as from an installed wheel: no checkout around the package."""
    from study.core import cache

    mp.setattr(cache, "in_checkout", lambda: False)


def _installed_no_home(mp: pytest.MonkeyPatch) -> None:
    from study.core import cache

    _installed(mp)
    mp.setattr(cache, "DEFAULT_ROOT", None)  # chosen again, under the case's environment
    for k in ("POM_STUDY_CACHE", "XDG_CACHE_HOME"):
        mp.delenv(k, raising=False)


def _mine(path: Path) -> None:
    path.write_bytes(b"the user's own file\n")


def _pom_text() -> str:
    import pom_gl

    return (Path(pom_gl.__file__).parent / "shaders" / "methods" / "pom.glsl").read_text()


def writes_cases() -> list[Cli]:
    """Issue 30, items 3 and 4: no verb writes over a file it reads or a file it did not
    write, nor outside the folders the user chose (docs/stability.md)."""
    own_map = {"s.toml": scene_with_file("depth.npy"),
               "depth.npy": lambda p: np.save(p, np.full((4, 4), 0.5, np.float32))}
    mine = ["--cache-dir", "{tmp}/cache"]
    tune = ["tune", "--cache-dir", "{tmp}/cache"]
    return [
        Cli("render_out_replaces_its_map", own_map, ["render", S, "--out", "{tmp}", *mine],
            ["--out {tmp}", "writing {tmp}/depth.npy would replace {tmp}/depth.npy",
             "a file this command reads"]),
        Cli("truth_out_replaces_its_map", own_map, ["truth", S, "--out", "{tmp}", *mine],
            ["--out {tmp}", "would replace {tmp}/depth.npy", "a file this command reads"]),
        Cli("render_out_replaces_its_albedo",
            scene(extra='[albedo]\nfile = "pom.png"\n') | {
                "pom.png": lambda p: png8(p, np.full((4, 4), 200))},
            ["render", S, "--out", "{tmp}", *mine],
            ["would replace {tmp}/pom.png", "a file this command reads"]),
        Cli("render_out_replaces_a_user_file", scene() | {"mine/pom.png": _mine},
            ["render", S, "--out", "{tmp}/mine", *mine],
            ["--out {tmp}/mine", "{tmp}/mine/pom.png is a file pom-study did not write",
             ".pom-study-outputs"]),
        Cli("truth_out_replaces_a_user_file", scene() | {"mine/depth.npy": _mine},
            ["truth", S, "--out", "{tmp}/mine", *mine],
            ["{tmp}/mine/depth.npy is a file pom-study did not write"]),
        Cli("tune_out_replaces_its_method", {"m/parallax_steps.glsl": _pom_text()},
            [*tune, "--method", "{tmp}/m/parallax_steps.glsl", "--out", "{tmp}/m"],
            ["--out {tmp}/m", "writing {tmp}/m/parallax_steps.glsl would replace "
             "{tmp}/m/parallax_steps.glsl", "a file this command reads"]),
        Cli("tune_out_replaces_a_user_file", {"mine/settings.csv": _mine},
            [*tune, "--out", "{tmp}/mine"],
            ["{tmp}/mine/settings.csv is a file pom-study did not write"]),
        Cli("tune_method_stem_is_dotdot", {"...glsl": _pom_text()},
            [*tune, "--method", "{tmp}/...glsl"],
            ["--method {tmp}/...glsl", "stem = '..'", "a plain name"], code=2),
        Cli("run_results_replace_a_user_file", preset() | {"mine/p/results.csv": _mine},
            ["run", "--preset", P, "--results", "{tmp}/mine", "--no-report", *mine],
            ["--results {tmp}/mine/p", "{tmp}/mine/p/results.csv is a file pom-study did not"]),
        Cli("run_report_replaces_a_user_file", preset() | {"mine/index.md": _mine},
            RUN_REAL[:5] + ["--report-dir", "{tmp}/mine", *mine],
            ["--report-dir {tmp}/mine", "{tmp}/mine/index.md is a file pom-study did not"]),
        Cli("report_replaces_a_user_file", {"mine/index.html": _mine},
            ["report", "--preset", "p", "--results", "{tmp}/res", "--report-dir", "{tmp}/mine"],
            ["{tmp}/mine/index.html is a file pom-study did not write"]),
        Cli("grade_out_replaces_a_user_file", {"mine/grade.json": _mine},
            ["grade", "relief", "--out", "{tmp}/mine", *mine],
            ["{tmp}/mine/grade.json is a file pom-study did not write"]),
        Cli("bench_out_replaces_a_user_file", preset() | {"mine/bench.csv": _mine},
            ["bench", "--preset", P, "--out", "{tmp}/mine", *mine],
            ["{tmp}/mine/bench.csv is a file pom-study did not write"]),
        Cli("stress_out_replaces_a_user_file", {"mine/stress.csv": _mine},
            ["stress", "--quick", "--out", "{tmp}/mine"],
            ["{tmp}/mine/stress.csv is a file pom-study did not write"]),
        Cli("check_update_in_the_installed_package", {},
            ["check", "--update", "--out", "{tmp}/out", *mine],
            ["--update would rewrite", "check.json", "inside the installed package",
             "--baseline FILE"], patch=_installed, code=1),
        Cli("cache_with_an_empty_home", scene(), ["render", S, "--out", "{tmp}/out"],
            ["no cache folder", "HOME = ''", "--cache-dir"], env={"HOME": ""},
            patch=_installed_no_home),
        Cli("cache_with_a_relative_xdg_and_no_home", scene(), ["render", S, "--out", "{tmp}/out"],
            ["no cache folder", "XDG_CACHE_HOME = 'rel/cache' is not an absolute path"],
            env={"HOME": "", "XDG_CACHE_HOME": "rel/cache"},
            patch=lambda mp: (_installed(mp), mp.setattr(
                "study.core.cache.DEFAULT_ROOT", None), mp.delenv("POM_STUDY_CACHE",
                                                                   raising=False))),
    ]


CLI_BAD: list[Cli] = [*name_cases(), *param_cases(), *rows_cases(), *output_cases(),
                      *shader_cases(), *frame_cases(), *cache_and_env_cases(), *scene_cases(),
                      *leftovers_cases(), *tune_cases(), *bench_cases(), *writes_cases()]


def test_the_whole_table_has_150_cases():
    ids = [c.id for c in BAD] + [c.id for c in CLI_BAD]
    assert len(ids) >= 150, len(ids)
    assert len(set(ids)) == len(ids), sorted({i for i in ids if ids.count(i) > 1})
    verbs = {c.args[0] for c in CLI_BAD} | {c.cli[0] for c in BAD if c.cli}
    assert verbs >= {"run", "render", "truth", "report", "check", "grade", "bench", "stress",
                     "cache", "tune"}, verbs


def build_cli_case(case: Cli, tmp: Path) -> None:
    for name, what in case.files.items():
        path = tmp / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if callable(what):
            what(path)
        else:
            path.write_text(what.replace("{tmp}", str(tmp)))


@pytest.mark.parametrize("case", CLI_BAD, ids=[c.id for c in CLI_BAD])
def test_bad_command_line(case: Cli, tmp_path: Path, monkeypatch, capsys) -> None:
    build_cli_case(case, tmp_path)
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    dirs_before = {p for p in tmp_path.rglob("*") if p.is_dir()}
    monkeypatch.chdir(tmp_path)
    for k, v in case.env.items():
        monkeypatch.setenv(k, v)
    if case.patch:
        case.patch(monkeypatch)
    code = run_cli(fill(case.args, tmp_path))
    err = capsys.readouterr().err
    assert code != 0, err
    assert case.code is None or code == case.code, (code, err)
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if "pom-study: error:" in ln]
    assert len(lines) == 1 and err.rstrip("\n").splitlines()[-1].startswith(
        "pom-study: error: "), err
    for frag in fill(case.fragments, tmp_path):
        assert frag in lines[0], f"{frag!r} not in {lines[0]!r}"
    for path, data in before.items():  # nothing of the user's changed or went away
        assert path.is_file() and path.read_bytes() == data, path
    assert_nothing_half_written(tmp_path)
    written = {p for p in tmp_path.rglob("*") if p.is_file()} - set(before)
    stray = [p for p in written if p.relative_to(tmp_path).parts[0] not in ("cache", "g")]
    assert not stray, stray  # only the cache (and a grade's page) may hold new files
    folders = [p for p in tmp_path.rglob("*") if p.is_dir() and p not in dirs_before
               and p.relative_to(tmp_path).parts[0] not in ("cache", "g")]
    assert not folders, folders  # nor an empty output folder

    monkeypatch.undo()  # the same cache serves a good render afterwards
    (tmp_path / "good.toml").write_text(GOOD_SCENE)
    code = run_cli(["render", str(tmp_path / "good.toml"), "--out", str(tmp_path / "good"),
                    "--cache-dir", str(tmp_path / "cache")])
    assert code == 0, capsys.readouterr().err
    assert (tmp_path / "good" / "pom.exr").is_file()


# -- one exit status per kind of error, in every verb (docs/stability.md) ---------------------

BAD_TOML = {"bad.toml": "depth_scale = = 1\n"}
SAMP = {"samp.glsl": SAMPLER}
TUNE = ["tune", "--out", "{tmp}/o", "--cache-dir", "{tmp}/cache"]
BENCH = ["bench", "--preset", P, "--out", "{tmp}/o", "--cache-dir", "{tmp}/cache"]


def same_value_error_cases() -> list[Cli]:
    """The same kind of command-line value wrong in itself, through every verb that takes
    it: exit 2, checked by argparse or after parsing alike. The id's first word is the
    kind."""
    over = ["'steps' = 5000", "1024]"]
    unknown = ["unknown method 'nope'"]
    empty = ["''", "expected a folder name"]
    return [
        # a step count out of range: over the cap (checked after parsing), 0 (by argparse)
        Cli("steps_over_cap_run", preset(), DRY + ["--steps", "8", "5000"], ["--steps", *over]),
        Cli("steps_over_cap_render", scene(), R + ["--param", "steps=5000"],
            ["--param", *over]),
        Cli("steps_over_cap_bench", preset(), [*BENCH, "--steps", "5000"], ["--steps", *over]),
        Cli("steps_over_cap_bench_photo", preset(), [*BENCH, "--photo-steps", "5000"],
            ["--photo-steps", *over]),
        Cli("steps_zero_run", preset(), DRY + ["--steps", "0"], ["argument --steps", ">= 1"]),
        Cli("steps_zero_bench", preset(), [*BENCH, "--steps", "0"], ["argument --steps"]),
        Cli("steps_zero_render", scene(), R + ["--param", "steps=-1"], ["'steps' = -1"]),
        # a name outside its allowed set
        Cli("choice_stress_family", {}, ["stress", "--families", "nope", "--out", "{tmp}/o"],
            ["--families nope", "unknown family"]),
        Cli("choice_bench_photo_texture", preset(), [*BENCH, "--photo-textures", "nope"],
            ["--photo-textures", "invalid choice"]),
        Cli("choice_truth_mesh_refine", scene(), T + ["--mesh-refine", "3"],
            ["--mesh-refine", "invalid choice"]),
        Cli("choice_tune_target_key", {}, [*TUNE, "--target", "p96=1"], ["unknown key 'p96'"]),
        Cli("choice_check_method_file_name", SAMP,
            ["check", "--method-file", "nope={tmp}/samp.glsl", "--out", "{tmp}/o"],
            ["--method-file nope", "not a method of the check suite"]),
        Cli("choice_cache_action", {}, ["cache", "frob"], ["argument action", "'frob'"]),
        Cli("choice_run_scheduler_address", preset(), RUN_REAL + ["--scheduler", "nowhere"],
            ["--scheduler nowhere", "tcp://host:port"]),
        # an unknown method or parameter name
        Cli("method_render", scene(), R + ["--method", "nope"], ["--method nope", *unknown]),
        Cli("method_run", preset(), DRY + ["--methods", "nope"], ["--methods nope", *unknown]),
        Cli("method_bench", preset(), [*BENCH, "--methods", "nope"], ["--methods", *unknown]),
        Cli("method_stress", {}, ["stress", "--methods", "nope", "--out", "{tmp}/o"],
            ["--methods nope", *unknown]),
        Cli("method_tune", {}, [*TUNE, "--method", "nope"], ["--method nope", *unknown]),
        Cli("method_tune_no_steps", {}, [*TUNE, "--method", "flat"], ["no step count"]),
        Cli("method_render_param", scene(), R + ["--param", "nope=1"], ["no parameter 'nope'"]),
        # an empty output path
        Cli("empty_render_out", scene(), ["render", S, "--out", ""], ["--out", *empty]),
        Cli("empty_truth_out", scene(), ["truth", S, "--out", ""], ["--out", *empty]),
        Cli("empty_run_results", preset(), RUN_REAL[:3] + ["--results", ""],
            ["--results", *empty]),
        Cli("empty_run_report_dir", preset(), RUN_REAL + ["--report-dir", ""],
            ["--report-dir", *empty]),
        Cli("empty_report_report_dir", {}, ["report", "--results", "{tmp}/r", "--report-dir", ""],
            ["--report-dir", *empty]),
        Cli("empty_bench_out", preset(), [*BENCH, "--out", ""], ["--out", *empty]),
        Cli("empty_bench_figures", preset(), [*BENCH, "--figures", ""], ["--figures", *empty]),
        Cli("empty_stress_out", {}, ["stress", "--out", ""], ["--out", *empty]),
        Cli("empty_tune_out", {}, ["tune", "--out", "", "--cache-dir", "{tmp}/cache"],
            ["--out", *empty]),
        Cli("empty_grade_out", {}, ["grade", "relief", "--out", ""], ["--out", *empty]),
        Cli("empty_check_out", {}, ["check", "--out", ""], ["--out", *empty]),
    ]


def file_error_cases() -> list[Cli]:
    """An error of a file's content, through every verb that reads such a file: exit 1. A
    malformed scene TOML, a method file refused (it reads a sampler), a corrupt table."""
    bad = ["{tmp}/bad.toml", "malformed TOML"]
    refused = ["{tmp}/samp.glsl:1", "sampler2D"]
    return [
        Cli("toml_render", BAD_TOML, ["render", "{tmp}/bad.toml", "--out", "{tmp}/o"], bad),
        Cli("toml_truth", BAD_TOML, ["truth", "{tmp}/bad.toml", "--out", "{tmp}/o"], bad),
        Cli("toml_run", preset() | BAD_TOML, DRY + ["--scenes", "{tmp}/bad.toml"], bad),
        Cli("toml_run_preset", BAD_TOML, ["run", "--preset", "{tmp}/bad.toml", "--dry-run"],
            bad),
        Cli("toml_bench", preset() | BAD_TOML, [*BENCH, "--scenes", "{tmp}/bad.toml"], bad),
        Cli("toml_tune", BAD_TOML, [*TUNE, "--scenes", "{tmp}/bad.toml"], bad),
        Cli("refused_render", scene() | SAMP, R + ["--method", "{tmp}/samp.glsl"], refused),
        Cli("refused_run", preset() | SAMP, DRY + ["--methods", "{tmp}/samp.glsl"], refused),
        Cli("refused_stress", SAMP, ["stress", "--quick", "--families", "steps", "--methods",
                                     "{tmp}/samp.glsl", "--out", "{tmp}/o"], refused),
        Cli("refused_tune", SAMP, [*TUNE, "--method", "{tmp}/samp.glsl"], refused),
        Cli("refused_grade", SAMP, ["grade", "{tmp}/samp.glsl", "--out", "{tmp}/g",
                                    "--cache-dir", "{tmp}/cache"], ["refused", *refused]),
        Cli("corrupt_report", {"res": lambda p: _corrupt_results(p.parent)},
            ["report", "--preset", "p", "--results", "{tmp}/res", "--report-dir", "{tmp}/o"],
            ["{tmp}/res/p/results.parquet", "cannot read it"]),
    ]


SAME_VALUE_ERRORS = same_value_error_cases()
FILE_ERRORS = file_error_cases()


def run_case(case: Cli, tmp_path: Path, monkeypatch, capsys) -> tuple[int, list[str], str]:
    """(exit status, its `pom-study: error:` lines, stderr) of ``case``, run in its folder
    with its own cache."""
    build_cli_case(case, tmp_path)
    monkeypatch.chdir(tmp_path)
    own = [] if "--cache-dir" in case.args else ["--cache-dir", "{tmp}/cache"]
    code = run_cli(fill([*case.args, *own], tmp_path))
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if "pom-study: error:" in ln]
    assert "Traceback" not in err, err
    for frag in fill(case.fragments, tmp_path):
        assert lines and frag in lines[0], f"{frag!r} not in {err!r}"
    return code, lines, err


def test_the_exit_tables_cover_every_verb_that_takes_the_value():
    kinds: dict[str, set[str]] = {}
    for c in SAME_VALUE_ERRORS + FILE_ERRORS:
        kinds.setdefault(c.id.split("_")[0], set()).add(c.args[0])
    assert kinds["steps"] >= {"run", "render", "bench"}
    assert kinds["method"] >= {"render", "run", "bench", "stress", "tune"}
    assert kinds["empty"] >= {"render", "truth", "run", "report", "bench", "stress", "tune",
                              "grade", "check"}
    assert kinds["toml"] >= {"render", "truth", "run", "bench", "tune"}
    assert kinds["refused"] >= {"render", "run", "stress", "tune", "grade"}
    ids = [c.id for c in SAME_VALUE_ERRORS + FILE_ERRORS]
    assert len(set(ids)) == len(ids)


@pytest.mark.parametrize("case", SAME_VALUE_ERRORS, ids=[c.id for c in SAME_VALUE_ERRORS])
def test_a_value_wrong_in_itself_exits_2_in_every_verb(case: Cli, tmp_path: Path,
                                                       monkeypatch, capsys) -> None:
    # argparse's own errors exit 2; the same kind of error checked after parsing must too
    code, lines, err = run_case(case, tmp_path, monkeypatch, capsys)
    assert code == 2 and len(lines) == 1, (code, err)
    assert not (tmp_path / "o").exists()  # refused before any work


@pytest.mark.parametrize("case", FILE_ERRORS, ids=[c.id for c in FILE_ERRORS])
def test_an_error_of_a_file_exits_1_in_every_verb(case: Cli, tmp_path: Path,
                                                  monkeypatch, capsys) -> None:
    code, lines, err = run_case(case, tmp_path, monkeypatch, capsys)
    assert code == 1 and len(lines) == 1, (code, err)


def test_guarded_exits_2_for_a_usage_error_and_1_for_any_other(capsys) -> None:
    from study.cli import guarded
    from study.core.errors import UsageError

    def fails(exc: Exception):
        raise exc

    assert guarded(fails, UsageError("--x 3: expected 1 or 2")) == 2
    assert guarded(fails, ValueError("f.toml: bad")) == 1
    assert capsys.readouterr().err.splitlines() == [
        "pom-study: error: --x 3: expected 1 or 2", "pom-study: error: f.toml: bad"]


def test_a_view_that_sees_nothing_still_gets_its_report(tmp_path: Path, capsys) -> None:
    # fov 179 from 200 patch sizes away: the patch is below one pixel, both renderers cover
    # nothing, every error is empty; the report's log-scaled figures once failed on that
    # ("Data cannot be log-scaled", naming nothing)
    (tmp_path / "s.toml").write_text(GOOD_SCENE.replace(
        "elevation = 45", "elevation = 45\nfov = 179\ndistance = 200"))
    (tmp_path / "p.toml").write_text(PRESET.replace("{tmp}", str(tmp_path)))
    code = run_cli(["run", "--preset", str(tmp_path / "p.toml"), "--results",
                    str(tmp_path / "res"), "--report-dir", str(tmp_path / "rep"),
                    "--cache-dir", str(tmp_path / "cache")])
    assert code == 0, capsys.readouterr().err
    df = pd.read_csv(tmp_path / "res" / "p" / "results.csv")
    assert df["uv_err_p95"].isna().all()  # nothing covered: the metric is empty, not 0
    assert (tmp_path / "rep" / "index.md").is_file()


def test_a_read_only_cache_holding_every_row_serves_a_subset_run(tmp_path: Path,
                                                                 monkeypatch) -> None:
    # a run of steps 2 and 8 stores each row and the group's rows as one entry; a run of
    # steps 2 alone finds every row but no group entry (another set of rows): with the cache
    # read-only it must serve its rows, not fail storing that entry
    (tmp_path / "s.toml").write_text(GOOD_SCENE)
    _prefilled_cache(tmp_path / "first")  # steps 2 only: its own group entry
    (tmp_path / "p.toml").write_text(PRESET.replace("{tmp}", str(tmp_path)))
    args = ["run", "--preset", str(tmp_path / "p.toml"), "--no-report", "--cache-dir",
            str(tmp_path / "cache")]
    assert run_cli([*args, "--results", str(tmp_path / "both")]) == 0  # steps 2 and 8
    _read_only_cache(monkeypatch)
    assert run_cli([*args, "--steps", "8", "--results", str(tmp_path / "again")]) == 0
    assert (tmp_path / "again" / "p" / "results.csv").is_file()
