"""A user's own maps (docs/own_maps.md): a scene in a folder of its own, given by a relative
path from another working folder; image and array files at their native size; elevation
models (TIFF, nodata, metres); ``render --volume`` and the outputs named after the method;
the example scenes of docs/examples/, each rendered."""

from __future__ import annotations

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
