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


@pytest.mark.parametrize(("argv", "fragments"), [
    (["--method", "bump", "--volume"], ["--volume", "bump", "side entry", "quadtree"]),
])
def test_render_volume_refuses_a_method_without_side_entry(tmp_path, capsys, argv,
                                                           fragments) -> None:
    from study.cli import main as cli_main

    (tmp_path / "s.toml").write_text(DEEP)
    code = cli_main(["render", str(tmp_path / "s.toml"), "--out", str(tmp_path / "o"),
                     "--cache-dir", str(tmp_path / "cache"), *argv])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("pom-study: error: ") and err.count("\n") == 1, err
    assert all(f in err for f in fragments), err
    assert not (tmp_path / "o").exists()
