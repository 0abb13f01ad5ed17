"""Bad input anywhere gets a clear error and leaves nothing half-written.

One table, :data:`BAD`: each case writes its input into a fresh folder, names the
exception the library raises and the fragments its message must hold (the file, the key,
the value, what is allowed), and the command line that feeds the same input to
``pom-study``, which must exit 1 with ``pom-study: error: ...`` on stderr (no traceback)
and write nothing: no output folder, no cache entry that does not load, no stray file.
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

from study.cache import Cache, CacheError
from study.cli import main as cli_main
from study.heightfield import HeightfieldError, load_image
from study.scene import SceneError, load_preset, load_scene

GOOD_SCENE = """\
depth_scale = 0.08
[heightfield]
generator = "sine"
resolution = 16
[[views]]
name = "v"
elevation = 45
width = 16
height = 16
[[lights]]
name = "sun"
elevation = 30
"""


def scene_with_file(name: str, extra: str = "") -> str:
    """GOOD_SCENE with its heightfield read from ``name`` (next to the scene file)."""
    return GOOD_SCENE.replace('generator = "sine"', f'file = "{name}"') + extra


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
    (``{tmp}`` replaced) that must exit 1 naming the same fragments.
    """

    id: str
    files: dict[str, str | Callable[[Path], None]]
    load: Callable[[Path], object]
    exc: type[BaseException]
    fragments: list[str]
    cli: list[str] = field(default_factory=list)
    patch: Callable[[pytest.MonkeyPatch], None] | None = None


def _scene(tmp: Path):
    return load_scene(tmp / "s.toml")


def _preset(tmp: Path):
    from study import sweep

    return sweep.build_plan(load_preset(tmp / "p.toml"))


def _map(name: str):
    def load(tmp: Path):
        return load_image(tmp / name)
    return load


def _scene_depth(tmp: Path):
    from study import drive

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
        ["{tmp}/p.toml", "steps[1] = 0", "an integer in [1, 4096]"], RUN),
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
    Bad("npy_nan", {"m.npy": with_nan, "s.toml": scene_with_file("m.npy")}, _map("m.npy"),
        HeightfieldError, ["{tmp}/m.npy", "1 NaN", "index (1, 2)"], RENDER),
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
                                           "s.toml": scene_with_file("m.npy")},
        _scene_depth, ValueError, [S, "{tmp}/m.npy", "NaN"], RENDER),
    Bad("albedo_corrupt", {"a.png": lambda p: p.write_bytes(b"garbage"),
                           "s.toml": GOOD_SCENE + '[albedo]\nfile = "a.png"\n'
                           "[exercises]\nimage_metrics = true\n"},
        lambda tmp: __import__("study.heightfield", fromlist=["make_albedo"]).make_albedo(
            file=tmp / "a.png"), HeightfieldError, ["{tmp}/a.png", "not a readable image"],
        RENDER),
    # -- the command line's own options ----------------------------------------------------
    Bad("unknown_method", {"s.toml": GOOD_SCENE},
        lambda tmp: __import__("pom_gl").method_params("nope"), RuntimeError,
        ["unknown method 'nope'"], RENDER + ["--method", "nope"]),
    Bad("unknown_param", {"s.toml": GOOD_SCENE}, lambda tmp: None, type(None),
        ["no parameter 'stepz'"], RENDER + ["--param", "stepz=3"]),
    Bad("param_not_a_number", {"s.toml": GOOD_SCENE},
        lambda tmp: __import__("study.drive", fromlist=["parse_params"]).parse_params(
            ["steps=many"]), ValueError, ["--param 'steps=many'", "not a number"],
        RENDER + ["--param", "steps=many"]),
    Bad("run_zero_steps_option", {"s.toml": GOOD_SCENE, "p.toml": lambda p: p.write_text(
        preset_text(p.parent, ""))}, lambda tmp: None, type(None),
        ["argument --steps: 0", "expected an integer >= 1"], RUN + ["--steps", "0"]),
    Bad("unknown_view", {"s.toml": GOOD_SCENE}, lambda tmp: None, type(None),
        [S, "no view named 'top'", "views: v"], RENDER + ["--view", "top"]),
    # -- the cache: a folder that cannot be written ----------------------------------------
    Bad("cache_root_is_a_file", {"s.toml": GOOD_SCENE, "blocker": "I am a file\n"},
        _cache_write("blocker"), CacheError, ["cannot write", "{tmp}/blocker"],
        ["render", S, "--out", "{tmp}/out", "--cache-dir", "{tmp}/blocker"]),
    Bad("cache_disk_full", {"s.toml": GOOD_SCENE}, _cache_write("cache"), CacheError,
        ["cannot write", "No space left on device"], RENDER,
        patch=lambda mp: mp.setattr(os, "replace", _enospc)),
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
    assert code in (1, 2), captured.err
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
    assert sampled.shape == (16, 16) and np.isfinite(sampled).all()
    if name.startswith("constant"):
        assert np.ptp(sampled) < 1e-6  # flat: every texel the same depth


# -- a run killed mid-sweep -------------------------------------------------------------------

TIMING = ["wall_ms", "gpu_ms", "git_commit"]


def _tiny_preset(tmp: Path) -> Path:
    (tmp / "tiny_bricks.toml").write_text(textwrap.dedent("""\
        depth_scale = 0.08
        [heightfield]
        generator = "bricks"
        resolution = 32
        seed = 1
        [exercises]
        shadows = true
        [[views]]
        name = "oblique"
        elevation = 35
        azimuth = 30
        width = 48
        height = 48
        [[lights]]
        name = "sun"
        elevation = 40
        azimuth = 200
        """))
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
    assert _check_consistent(cache, results) <= 1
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
