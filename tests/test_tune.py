"""`pom-study tune`: the search finds a step count known from trigonometry, the emitted
method file renders the fetch counts its schedule says, bad input is one line.

Real renders (moderngl) against real truths (Mitsuba) on 64 px views of 64^2 maps."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from study.core import drive
from study.core.cache import Cache
from study.core.scene import View, load_scene
from study.experiments import tune

STEP_EDGE = """\
depth_scale = 0.1
[heightfield]
generator = "step_edge"
resolution = 64
params = {{ edge = {edge} }}
[exercises]
shadows = false
[[views]]
name = "v"
elevation = 30
"""

PRESET = """\
kind = "preset"
scenes = ["edge.toml"]
methods = ["steep"]
steps = [1]
truth_spp = 2
shadow_rays = 4
"""


def _files(tmp_path: Path, edge: float = 0.5) -> Path:
    (tmp_path / "edge.toml").write_text(STEP_EDGE.format(edge=edge))
    preset = tmp_path / "tiny.toml"
    preset.write_text(PRESET)
    return preset


def test_step_edge_steps_follow_from_trigonometry(tmp_path, capsys):
    # steep parallax returns the first sample at or below the surface. On the step's wall
    # (depth 0 -> 1 across one texel) that sample lies past the true hit by less than one
    # step, 1/n of the ray's way to depth 1, and that way crosses T = depth_scale * N /
    # tan(elevation) texels. So the UV error is < T/n texels, and it comes within a few
    # percent of T/n once the pixels sample every phase of the samples against the wall
    # (azimuth 20: the pixel rows cross the wall obliquely). The fewest steps meeting
    # max <= tau are then n* = T / tau (perspective: pixels below the view's elevation
    # cross a little more), and the texel form's k is 1 / tau.
    from study.cli import main

    tau = 0.25
    preset = _files(tmp_path)
    out = tmp_path / "out"
    rc = main(["tune", "--cache-dir", str(tmp_path / "cache"), "--preset", str(preset),
               "--method", "steep", "--target", f"max={tau}", "--held-out-scenes",
               "--elevations", "25", "30", "--azimuths", "20", "--held-out-elevations", "27",
               "--held-out-azimuths", "25", "--second-resolution", "0", "--size", "64",
               "--no-engines", "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    rec = json.loads((out / "schedule.json").read_text())
    for row in rec["fewest_steps"]:
        expected = 0.1 * 64 / math.tan(math.radians(row["elevation"])) / tau
        assert 0.85 * expected <= row["fewest_steps"] <= 1.25 * expected, (row, expected)
    k = rec["forms"]["texels"]["constants"]["k"]
    assert 0.85 / tau <= k <= 1.35 / tau
    assert rec["form"] in tune.FORMS and rec["held_out_pass_rate"] == 1.0
    for name in ("tuned_steep.glsl", "parallax_steps.glsl", "settings.csv",
                 "steps_vs_elevation.png"):
        assert (out / name).is_file(), name
    # a rerun renders nothing: every render is cached
    assert main(["tune", "--cache-dir", str(tmp_path / "cache"), "--preset", str(preset),
                 "--method", "steep", "--target", f"max={tau}", "--held-out-scenes",
                 "--elevations", "25", "30", "--azimuths", "20", "--held-out-elevations",
                 "27", "--held-out-azimuths", "25", "--second-resolution", "0", "--size",
                 "64", "--no-engines", "--out", str(out)]) == 0
    assert json.loads((out / "schedule.json").read_text())["provenance"]["renders"] == 0


@pytest.mark.parametrize("schedule", [
    tune.Schedule("texels", k=2.0, lo=3, hi=40),
    tune.Schedule("table", elevations=(20.0, 40.0, 90.0), steps=(30, 12, 4)),
    tune.Schedule("lerp", min_steps=4, max_steps=30),
], ids=lambda s: s.form)
def test_emitted_method_renders_the_schedules_fetches(tmp_path, schedule):
    # A map of depth 1 but for one texel column at depth 0 (u < 1/64): a ray marching
    # toward +u from u > 0.1 meets nothing but the floor, first at its last sample d = 1,
    # so POM's linear search (which starts at the entry point: the map's minimum is 0)
    # fetches exactly n + 1 times, n the pixel's scheduled steps. The schedule is evaluated
    # here from each pixel's own view direction (the camera's ray, reversed).
    import pom_gl

    (tmp_path / "edge.toml").write_text(STEP_EDGE.format(edge=1 / 64).replace(
        "depth_scale = 0.1", "depth_scale = 0.05"))
    scene = load_scene(tmp_path / "edge.toml")
    path = tmp_path / "tuned_pom.glsl"
    path.write_text(tune.method_file_text("pom", schedule))
    info = pom_gl.method_info(path)
    assert info.main_param == "steps" and info.params["steps"] == 0
    assert info.side_entry == pom_gl.method_info("pom").side_entry  # the base's interface kept
    cache = Cache(tmp_path / "cache")
    setting = drive.Setting(scene, View("v", 35.0, 180.0, width=64, height=64), None)
    bufs, _ = drive.render_pom(setting, str(path), {}, cache)
    o, d = setting.camera.primary_rays()
    t = -o[..., 2] / d[..., 2]
    u = (o[..., 0] + t * d[..., 0]) / scene.patch_size + 0.5
    view = -d
    texels = 0.05 * np.linalg.norm(view[..., :2] * 64, axis=-1) / view[..., 2]
    n = schedule.count(view[..., 2], texels)
    px = bufs["coverage"] & (u > 0.1)
    assert px.sum() > 500
    got = bufs["fetches_view"][px]
    want = n[px] + 1
    assert np.mean(got == want) >= 0.99
    assert np.abs(got - want).max() <= 1  # rounding at a ceil's edge, in float32
    assert len(np.unique(want)) > 1  # the count does vary across the image
    # a fixed count still fixes it, as in the base method
    bufs, _ = drive.render_pom(setting, str(path), {"steps": 7}, cache)
    assert (bufs["fetches_view"][px] == 8).all()


@pytest.mark.parametrize("args, fragments", [
    (["--target", "p96=0.5"], ["--target", "unknown key 'p96'", "p95="]),
    (["--target", "p95=-1"], ["--target", "expected a finite number > 0"]),
    (["--target", "p95"], ["--target", "not KEY=LIMIT"]),
    (["--method", "nosuch"], ["--method nosuch", "unknown method"]),
    (["--method", "flat"], ["--method flat", "no step count to tune"]),
])
def test_bad_input_is_one_line(tmp_path, capsys, args, fragments):
    from study.cli import main

    out = tmp_path / "out"
    rc = main(["tune", "--cache-dir", str(tmp_path / "cache"), "--out", str(out), *args])
    err = capsys.readouterr().err
    assert rc == 2  # each a command-line value wrong in itself (docs/stability.md)
    assert err.count("\n") == 1 and err.startswith("pom-study: error:"), err
    for f in fragments:
        assert f in err, (f, err)
    assert not out.exists()


def test_choice_prefers_the_form_that_scales_among_ties():
    def form(fetches, meets=True):
        return {"meets_all_fit": meets, "fit": {"mean_fetches": fetches}}

    # within 2%: tied, the texel form wins; a clearly cheaper table wins; a form that
    # misses a fit setting is never chosen while another meets them all
    assert tune.choose({"table": form(6.91), "lerp": form(8.8), "texels": form(6.93)}) == "texels"
    assert tune.choose({"table": form(5.0), "lerp": form(8.8), "texels": form(6.9)}) == "table"
    assert tune.choose({"table": form(1.0, False), "lerp": form(8.8),
                        "texels": form(9.9)}) == "lerp"
