"""A user's own maps (docs/own_maps.md): a scene in a folder of its own, given by a relative
path from another working folder; image and array files at their native size; elevation
models (TIFF, nodata, metres); ``render --volume`` and the outputs named after the method;
the example scenes of docs/examples/, each rendered."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]

MY_SCENE = """\
depth_scale = 0.08
[heightfield]
file = "h.npy"
[albedo]
file = "a.png"
[exercises]
image_metrics = true
[[views]]
name = "v"
elevation = 45
width = 16
height = 16
[[lights]]
name = "sun"
elevation = 30
"""


def _cli(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    """``pom-study ARGS`` as a real process in ``cwd`` (this tree's code)."""
    return subprocess.run([sys.executable, "-m", "study.cli", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=600,
                          env=dict(os.environ, PYTHONPATH=str(REPO)))


def _user_folder(tmp: Path) -> Path:
    """tmp/maps/my.toml reading tmp/maps/h.npy and tmp/maps/a.png; the user works in tmp."""
    import imageio.v3 as iio

    maps = tmp / "maps"
    maps.mkdir()
    ramp = np.linspace(0.0, 1.0, 16, dtype=np.float32)
    np.save(maps / "h.npy", np.tile(ramp, (16, 1)))
    iio.imwrite(maps / "a.png", np.full((8, 8, 3), 180, np.uint8), extension=".png")
    (maps / "my.toml").write_text(MY_SCENE)
    (tmp / "tiny.toml").write_text(textwrap.dedent("""\
        kind = "preset"
        scenes = ["maps/my.toml"]
        methods = ["pom"]
        steps = [4]
        adaptive = false
        truth_spp = 2
        """))
    return maps


@pytest.mark.slow
def test_a_scene_in_a_subfolder_by_a_relative_path_from_another_folder(tmp_path) -> None:
    # `pom-study render maps/my.toml` read maps/maps/h.npy: the scene's folder was joined
    # to the file twice (once where the scene is read, once where the map is loaded), the
    # albedo the same. Every path is resolved once, where the scene is read.
    maps = _user_folder(tmp_path)
    cache = ["--cache-dir", str(tmp_path / "cache")]
    for args in (["render", "maps/my.toml", "--out", "r"],
                 ["truth", "maps/my.toml", "--out", "t", "--mesh-refine", "1"],
                 ["run", "--preset", "tiny.toml", "--scenes", "maps/my.toml",
                  "--results", "res", "--no-report"]):
        done = _cli(args + cache, tmp_path)
        assert done.returncode == 0, (args, done.stderr[-2000:])
    sampled = np.load(tmp_path / "r" / "depth.npy")
    np.testing.assert_array_equal(sampled, np.load(maps / "h.npy"))  # native 16 x 16
    np.testing.assert_array_equal(np.load(tmp_path / "t" / "depth.npy"), sampled)
    assert (tmp_path / "res" / "tiny" / "results.csv").is_file()
    assert not (maps / "maps").exists()


# -- render --volume and the outputs' names -----------------------------------------------

DEEP = """\
depth_scale = 0.2
[heightfield]
generator = "bricks"
resolution = 32
[exercises]
shadows = false
[[views]]
name = "low"
elevation = 15
azimuth = 30
width = 48
height = 48
"""


def test_render_volume_writes_the_methods_name_and_the_entry(tmp_path, capsys) -> None:
    # At 15 degrees over a deep map the top quad alone misses the pixels where the view
    # ray enters the volume through a side (the far edge's relief); the volume mode draws
    # the sides too, so its coverage is the truth's up to the relief's own pixel error.
    from study.cli import main as cli_main
    from study.core.buffers import load

    (tmp_path / "s.toml").write_text(DEEP)
    cache = ["--cache-dir", str(tmp_path / "cache")]
    scene = str(tmp_path / "s.toml")
    for out, extra in (("quad", []), ("volume", ["--volume"])):
        assert cli_main(["render", scene, "--method", "quadtree", "--out",
                         str(tmp_path / out), *extra, *cache]) == 0, capsys.readouterr().err
        assert sorted(p.name for p in (tmp_path / out).iterdir() if not p.name.startswith(
            ".")) == ["depth.npy", "quadtree.exr", "quadtree.json", "quadtree.png"]
    assert cli_main(["truth", scene, "--out", str(tmp_path / "truth"), "--mesh-refine", "1",
                     *cache]) == 0
    truth, _ = load(tmp_path / "truth" / "truth.exr")
    mismatch = {}
    for out in ("quad", "volume"):
        bufs, meta = load(tmp_path / out / "quadtree.exr")
        assert meta["entry"] == out and meta["method"] == "quadtree"
        assert json.loads((tmp_path / out / "quadtree.json").read_text())["entry"] == out
        mismatch[out] = int((bufs["coverage"] != truth["coverage"]).sum())
    assert mismatch["volume"] < mismatch["quad"], mismatch


@pytest.mark.parametrize(("scene", "argv", "fragments"), [
    ("{tmp}/s.toml", ["--method", "bump", "--volume"],
     ["--volume", "bump", "side entry", "quadtree"]),
    ("sphere", ["--volume"], ["--volume", "sphere", "the volume mode is the patch's"]),
])
def test_render_volume_is_refused_where_it_cannot_apply(tmp_path, capsys, scene, argv,
                                                        fragments) -> None:
    from study.cli import main as cli_main

    (tmp_path / "s.toml").write_text(DEEP)
    code = cli_main(["render", scene.replace("{tmp}", str(tmp_path)), "--out",
                     str(tmp_path / "o"), "--cache-dir", str(tmp_path / "cache"), *argv])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("pom-study: error: ") and err.count("\n") == 1, err
    assert all(f in err for f in fragments), err
    assert not (tmp_path / "o").exists()


# -- an elevation model: a 16-bit TIFF with nodata texels, heights in metres -----------------

VOID = -32768  # SRTM's void value


def _dem(path: Path) -> np.ndarray:
    """A 32 x 32 int16 TIFF of heights in metres (100 + 2 per column + 1 per row, file rows
    top first) with voids: one texel and a 2 x 2 block. Returns the stored array."""
    import tifffile

    i, j = np.mgrid[0:32, 0:32]
    heights = (100 + 2 * j + i).astype(np.int16)
    heights[5, 20] = VOID
    heights[10:12, 3:5] = VOID
    tifffile.imwrite(path, heights)
    return heights


def test_a_16_bit_tiff_with_voids_in_metres_runs_from_a_scene_file(tmp_path, capsys) -> None:
    # depth_scale is the volume's depth in UV units of the long side: the heights span
    # 100 .. 100 + 2*31 + 31 = 193 m over 32 texels of 30 m, so 93 / (30 * 32).
    from study.cli import main as cli_main
    from study.core.buffers import load
    from study.core.scene import load_scene

    stored = _dem(tmp_path / "dem.tif")
    (tmp_path / "dem.toml").write_text(textwrap.dedent(f"""\
        [heightfield]
        file = "dem.tif"
        nodata = {VOID}
        texel_size = 30.0
        [[views]]
        name = "v"
        elevation = 40
        azimuth = 30
        width = 48
        height = 48
        [[lights]]
        name = "sun"
        elevation = 35
        azimuth = 200
        """))
    scene = load_scene(tmp_path / "dem.toml")
    assert scene.depth_scale == pytest.approx(93 / (30 * 32))
    args = [str(tmp_path / "dem.toml"), "--cache-dir", str(tmp_path / "cache")]
    assert cli_main(["render", *args, "--method", "quadtree", "--out", str(tmp_path / "r")]) == 0
    assert cli_main(["truth", *args, "--mesh-refine", "1", "--out", str(tmp_path / "t")]) == 0
    capsys.readouterr()
    depth = np.flipud(np.load(tmp_path / "r" / "depth.npy"))  # file rows again
    valid = stored != VOID
    # a DEM holds heights: the highest valid texel is depth 0, the lowest depth 1
    np.testing.assert_allclose(depth[valid], (193.0 - stored[valid]) / 93.0, atol=1e-6)
    for r, c in np.argwhere(~valid):  # each void takes a valid neighbour's depth
        near = [depth[a, b] for a in range(r - 1, r + 2) for b in range(c - 1, c + 2)
                if valid[a, b] and (a - r) ** 2 + (b - c) ** 2 <= 2]
        assert np.isclose(near, depth[r, c], atol=1e-6).any(), (r, c, depth[r, c], near)
    pom, meta = load(tmp_path / "r" / "quadtree.exr")
    truth, _ = load(tmp_path / "t" / "truth.exr")
    assert meta["depth_scale"] == pytest.approx(scene.depth_scale)
    both = pom["coverage"] & truth["coverage"]
    assert both.sum() > 500
    err = np.linalg.norm((pom["uv"][both] - truth["uv"][both]) * 32, axis=-1)
    assert np.percentile(err, 95) < 0.1, np.percentile(err, 95)  # texels


# -- the examples of docs/own_maps.md ------------------------------------------------------

EXAMPLES = REPO / "docs" / "examples"
EXAMPLE_SHAPES = {"png_height": (40, 40), "exr_depth": (64, 64), "tiff_dem": (48, 48),
                  "npy_depth": (40, 40)}


def test_every_example_scene_is_documented_and_tested() -> None:
    scenes = sorted(p.stem for p in EXAMPLES.glob("*.toml"))
    assert scenes == sorted(EXAMPLE_SHAPES)
    page = (REPO / "docs" / "own_maps.md").read_text()
    assert all(f"examples/{name}.toml" in page for name in scenes)


@pytest.mark.parametrize("name", list(EXAMPLE_SHAPES))
def test_each_example_scene_renders(name: str, tmp_path, capsys) -> None:
    from study.cli import main as cli_main
    from study.core.buffers import load

    code = cli_main(["render", str(EXAMPLES / f"{name}.toml"), "--out", str(tmp_path / "r"),
                     "--cache-dir", str(tmp_path / "cache")])
    assert code == 0, capsys.readouterr().err
    depth = np.load(tmp_path / "r" / "depth.npy")
    assert depth.shape == EXAMPLE_SHAPES[name] and np.isfinite(depth).all()
    assert depth.min() >= 0 and depth.max() <= 1 and np.ptp(depth) > 0.5
    bufs, _ = load(tmp_path / "r" / "pom.exr")
    assert bufs["coverage"].mean() > 0.2  # the patch fills a good part of the 64 px view


def test_an_elevation_model_read_as_depths_and_its_nodata_rules(tmp_path) -> None:
    # load_map: heights min..max -> depth 1..0; make_heightfield's invert reads the same
    # values as depths; the library refuses nodata unless asked to fill, naming the count
    import tifffile

    from study.core.heightfield import HeightfieldError, load_map, make_heightfield

    values = np.array([[np.nan, 20.0, 25.0], [np.nan, 30.0, 40.0]], np.float32)
    tifffile.imwrite(tmp_path / "m.tif", values)
    depth = load_map(tmp_path / "m.tif", nodata_fill="nearest", elevation=True)
    # file row 0 is the top row: flipped, row 0 (v = 0) holds (nan -> 30, 30, 40); each
    # NaN takes its one valid neighbour at distance 1; 40 m is depth 0, 20 m depth 1
    np.testing.assert_allclose(depth, [[0.5, 0.5, 0.0], [1.0, 1.0, 0.75]])
    inverted = make_heightfield(file=tmp_path / "m.tif", resolution=None, invert=True,
                                nodata_fill="nearest", elevation=True)
    np.testing.assert_allclose(inverted, 1.0 - depth)
    with pytest.raises(HeightfieldError, match=r"2 of 6 texels are nodata \(2 NaN"):
        load_map(tmp_path / "m.tif", elevation=True)
    np.save(tmp_path / "m.npy", np.array([[0.5, -1.0]], np.float32))
    np.testing.assert_allclose(load_map(tmp_path / "m.npy", nodata=-1, nodata_fill="nearest"),
                               [[0.5, 0.5]])
