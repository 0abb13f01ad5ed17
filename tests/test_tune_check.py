"""`pom-study tune --check`: a schedule fit on a smooth map fails on a map with cliffs at a
grazing view, and the check says which view and why the map is unlike the fit's; a map like
the fit's passes without a word; a bad schedule.json is one line.

Real renders (moderngl) against real truths (Mitsuba) on 64 px views of 64^2 maps."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from study.cli import main
from study.core import drive
from study.core.cache import Cache
from study.core.scene import load_scene
from study.experiments import tune, tune_check

SCENE = """\
depth_scale = {depth_scale}
[heightfield]
generator = "{generator}"
resolution = 64
{params}
[exercises]
shadows = false
"""

VIEW = """
[[views]]
name = "{name}"
elevation = {elevation}
azimuth = {azimuth}
width = 64
height = 64
"""

PRESET = """\
kind = "preset"
scenes = ["fit.toml"]
methods = ["pom"]
steps = [1]
truth_spp = 2
shadow_rays = 4
"""

SMOOTH = {"generator": "sine", "depth_scale": 0.05, "params": ""}
# three levels 0, 0.5, 1 along u: two cliffs of 0.5 * 0.3 * 64 = 9.6 texels
CLIFFS = {"generator": "stairs", "depth_scale": 0.3, "params": "params = { steps = 3 }"}


def _scene(path: Path, kind: dict, views: list[tuple[str, float, float]]) -> Path:
    path.write_text(SCENE.format(**kind) + "".join(
        VIEW.format(name=n, elevation=e, azimuth=a) for n, e, a in views))
    return path


@pytest.fixture(scope="module")
def fitted(tmp_path_factory) -> tuple[Path, Path]:
    """A pom schedule for p95 <= 0.5 texel fit on a smooth sine map (relief 3.1 texels) at
    40 and 25 deg: (its schedule.json, the cache). About 5 s."""
    root = tmp_path_factory.mktemp("tunecheck")
    _scene(root / "fit.toml", SMOOTH, [("v", 30, 0)])
    (root / "tiny.toml").write_text(PRESET)
    cache = root / "cache"
    out = root / "out"
    rc = main(["tune", "--cache-dir", str(cache), "--preset", str(root / "tiny.toml"),
               "--method", "pom", "--target", "p95=0.5", "--held-out-scenes",
               "--elevations", "40", "25", "--azimuths", "20", "--held-out-elevations", "30",
               "--held-out-azimuths", "25", "--second-resolution", "0", "--size", "64",
               "--no-engines", "--out", str(out)])
    assert rc == 0
    return out / "schedule.json", cache


def _check(capsys, schedule: Path, cache: Path, *scenes: Path) -> tuple[int, str, str]:
    rc = main(["tune", "--cache-dir", str(cache), "--check", str(schedule), "--scenes",
               *map(str, scenes)])
    out, err = capsys.readouterr()
    return rc, out, err


def test_schedule_records_the_fit_maps(fitted):
    schedule, cache = fitted
    rec = json.loads(schedule.read_text())
    assert rec["format"] == tune.SCHEDULE_FORMAT
    assert rec["format_version"] == tune.SCHEDULE_VERSION
    assert rec["truth_options"] == {"truth_spp": 2, "shadow_rays": 4, "mesh_refine": 1}
    (fit,) = rec["fit_maps"]
    scene = load_scene(schedule.parent.parent / "fit.toml")
    depth = drive.depth_map(scene, Cache(cache))
    assert fit["scene"] == "fit" and fit["shape"] == [64, 64] and fit["depth_scale"] == 0.05
    want = tune.map_statistics(depth, 0.05)
    assert {k: fit[k] for k in want} == pytest.approx(want)
    # the sine's depth spans nearly [0, 1]: its relief is nearly 0.05 * 64 = 3.2 texels
    assert 3.0 < fit["relief_texels"] < 3.2 and fit["cliff_fraction"] == 0.0


def test_map_statistics_of_a_ramp_and_a_step():
    # a ramp D = j / 63 rises 1 / 63 of D per texel along u, which is 0.1 * 64 / 63 texels
    # of depth per texel: its slope (depth over run, both in the same units) everywhere
    ramp = np.tile(np.arange(64, dtype=np.float32) / 63, (64, 1))
    s = tune.map_statistics(ramp, 0.1)
    slope = 0.1 * 64 / 63
    for k in ("slope_p50", "slope_p95", "slope_max", "jump_max_texels"):
        assert s[k] == pytest.approx(slope, rel=1e-5), k
    assert s["relief_texels"] == pytest.approx(6.4) and s["cliff_fraction"] == 0.0
    # a step of depth 0.5 between columns 31 and 32: 0.5 * 0.1 * 64 = 3.2 texels high, one
    # pair of neighbours in each of the 64 rows, out of 2 * 64 * 63 pairs
    step = np.zeros((64, 64), np.float32)
    step[:, 32:] = 0.5
    s = tune.map_statistics(step, 0.1)
    assert s["jump_max_texels"] == pytest.approx(3.2) and s["relief_texels"] == pytest.approx(3.2)
    assert s["cliff_fraction"] == pytest.approx(64 / (2 * 64 * 63))
    assert s["slope_p50"] == 0.0 and s["slope_max"] == pytest.approx(3.2)
    # a non-square map keeps square texels: N is its long side (64 of 32 x 64), so the same
    # step is as many texels high, and a 1 x 1 map has no slope and no cliff
    s = tune.map_statistics(step[:32], 0.1)
    assert s["jump_max_texels"] == pytest.approx(3.2)
    assert s["cliff_fraction"] == pytest.approx(32 / (32 * 63 + 64 * 31))
    s = tune.map_statistics(np.ones((1, 1), np.float32), 0.1)
    assert s["relief_texels"] == 0 and s["slope_max"] == 0 and s["cliff_fraction"] == 0


def test_check_names_the_failing_grazing_view_on_a_map_with_cliffs(fitted, tmp_path, capsys):
    schedule, cache = fitted
    cliffs = _scene(tmp_path / "cliffs.toml", CLIFFS, [("top", 90, 0), ("grazing", 15, 30)])
    rc, out, err = _check(capsys, schedule, cache, cliffs)
    assert rc == tune_check.FAILED, err
    lines = out.splitlines()
    assert f"rendering {schedule.parent / 'tuned_pom.glsl'}" in lines[0]
    assert "tune --check: 1 of 2 views meet uv_err_p95 <= 0.5 texel (50%)" in lines
    (fail,) = [ln for ln in lines if ln.startswith("FAIL")]
    assert fail.startswith("FAIL cliffs/grazing (elevation 15, azimuth 30): uv_err_p95 ")
    assert float(fail.split("uv_err_p95 ")[1].split()[0]) > 0.5 and fail.endswith("> 0.5")
    assert [ln for ln in lines if ln.startswith("worst view: cliffs/grazing: uv_err_p95")]
    # the map is unlike the fit's: its relief is 0.3 * 64 = 19.2 texels against 3.1
    warnings = [ln for ln in lines if ln.startswith("warning:") and "fit maps' range" in ln]
    assert any(ln.startswith("warning: cliffs: relief_texels 19.2 is outside the fit maps' "
                             "range 3.1") and "(fit)" in ln for ln in warnings), warnings
    assert {ln.split()[2] for ln in warnings} == {"relief_texels", "slope_max",
                                                  "cliff_fraction", "jump_max_texels"}
    # and the grazing view's ray crosses 0.3 * 64 / tan(15 deg) = 71.7 texels down to depth
    # 1, where the fit's crossed at most 0.05 * 64 / tan(25 deg) = 6.86 (the top view: 0)
    (view,) = [ln for ln in lines if ln.startswith("warning:") and "crosses" in ln]
    assert view.startswith("warning: cliffs/grazing: its ray crosses 71.7 texels")
    assert "at most 6.86 (fit@64/el25_az20)" in view


def test_a_map_like_the_fit_maps_passes_without_a_warning(fitted, tmp_path, capsys):
    schedule, cache = fitted
    like = _scene(tmp_path / "like.toml", SMOOTH, [("oblique", 35, 20), ("low", 25, 100)])
    rc, out, err = _check(capsys, schedule, cache, like)
    assert rc == 0, err
    assert "warning" not in out and "FAIL" not in out
    assert "tune --check: 2 of 2 views meet uv_err_p95 <= 0.5 texel (100%)" in out


def test_a_schedule_from_before_the_fit_maps_still_checks(fitted, tmp_path, capsys):
    # schedule.json alone, without format keys (as tune wrote before format 2) and without
    # its tuned_pom.glsl: the method file is rebuilt from the record, the maps not compared
    schedule, cache = fitted
    rec = json.loads(schedule.read_text())
    for k in ("format", "format_version", "fit_maps", "truth_options"):
        del rec[k]
    old = tmp_path / "old" / "schedule.json"
    old.parent.mkdir()
    old.write_text(json.dumps(rec))
    like = _scene(tmp_path / "like.toml", SMOOTH, [("oblique", 35, 20)])
    rc, out, err = _check(capsys, old, cache, like)
    assert rc == 0, err
    assert f"note: {old} records no fit maps" in out
    assert "no tuned_pom.glsl beside it" in out
    assert "1 of 1 views meet" in out


@pytest.mark.parametrize("case, fragment", [
    ("missing", "no such schedule file"),
    ("not json", "not JSON"),
    ("not a schedule", "not a pom-study tune schedule: no 'method', 'main_parameter'"),
    ("version 3", "format_version 3: this pom-study reads version 2"),
    ("bad target", "target {'terms': {'uv_err_p95': -1}}: expected"),
    ("no method file", "is not beside it, and 'my_pom' is no built-in method"),
    ("bad constants", "constants {'steps': 'many'} of form"),
    ("bad truth options", "truth_options {'truth_spp': 0}: expected 'truth_spp'"),
])
def test_a_bad_schedule_is_one_line(fitted, tmp_path, capsys, case, fragment):
    schedule, cache = fitted
    rec = json.loads(schedule.read_text())
    path = tmp_path / "schedule.json"
    if case == "not json":
        path.write_text("{ form: texels")
    elif case == "not a schedule":
        path.write_text(json.dumps({"kind": "preset", "scenes": ["fit.toml"]}))
    elif case == "version 3":
        path.write_text(json.dumps({**rec, "format_version": 3}))
    elif case == "bad target":
        path.write_text(json.dumps({**rec, "target": {"terms": {"uv_err_p95": -1}}}))
    elif case == "bad constants":
        path.write_text(json.dumps({**rec, "constants": {"steps": "many"}}))
    elif case == "bad truth options":
        path.write_text(json.dumps({**rec, "truth_options": {"truth_spp": 0}}))
    elif case == "no method file":
        path.write_text(json.dumps({**rec, "method": "my_pom"}))
    like = _scene(tmp_path / "like.toml", SMOOTH, [("oblique", 35, 20)])
    rc, out, err = _check(capsys, path, cache, like)
    assert rc == 1
    assert err.count("\n") == 1 and err.startswith(f"pom-study: error: {path}: "), err
    assert fragment in err, (fragment, err)
    assert "views meet" not in out  # refused before any render


def test_check_needs_scenes(fitted, capsys):
    schedule, cache = fitted
    rc = main(["tune", "--cache-dir", str(cache), "--check", str(schedule)])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "--check" in err and "--scenes" in err


def test_a_tall_maps_resolution_is_its_long_side(tmp_path):
    # depth_scale is in UV units of the long side, so the texels a ray crosses (the tune's
    # and the check's TuneSetting.texels) count the long side: 20 for a 20 x 10 map, not W
    np.save(tmp_path / "tall.npy", np.linspace(0, 1, 200, dtype=np.float32).reshape(20, 10))
    (tmp_path / "tall.toml").write_text(
        'depth_scale = 0.1\n[heightfield]\nfile = "tall.npy"\n'
        '[exercises]\nshadows = false\n'
        '[[views]]\nname = "v"\nelevation = 30\nwidth = 16\nheight = 16\n')
    scene = load_scene(tmp_path / "tall.toml")
    assert tune.map_resolution(scene, Cache(tmp_path / "cache")) == 20
