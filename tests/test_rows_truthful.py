"""What a row says is what ran, and what a check or a grade says is what it measured.

Issue 30, item 6 (the cases that are not one bad input): a scene at the bounds of
``patch_size`` renders to finite rows; the stress test fails a method whose answer is NaN;
a grade awards nothing for a criterion measured on no pixels; row keys depend on the
scene's content, not on how its path is spelled; ``git_commit`` is only the package's own
checkout's. The bad inputs of the same item are rows of ``tests/test_bad_inputs.py``
(``rows_cases``).
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from tiny_scenes import SINE_16

from study.core import drive
from study.core.cache import Cache
from study.core.scene import SCENE_KEYS, load_preset, load_scene

REPO = Path(__file__).resolve().parents[1]
INTERFACE = ("float shadow(vec2 uv, float depth, vec3 lightTS, float depthScale) "
             "{ return 1.0; }\n")


def _scene(tmp: Path, patch_size: float, distance: float) -> Path:
    path = tmp / f"s_{patch_size:g}_{distance:g}.toml"
    path.write_text(f"patch_size = {patch_size!r}\n" + SINE_16.replace(
        "elevation = 45", f"elevation = 45\ndistance = {distance!r}", 1))
    return path


@pytest.mark.parametrize("distance", [2.0, 1e-5])
def test_the_patch_size_bounds_render_finite_rows(tmp_path: Path, distance: float) -> None:
    # The allowed range is what float32 GL renders: at 1e-20 (inside the old range) GL
    # covered nothing and every error was NaN, at 1e-300 the camera failed. At both new
    # bounds, from the default distance and the closest allowed one, GL covers the pixels
    # the truth covers and every metric of the row is a finite number.
    lo, hi = SCENE_KEYS["patch_size"].lo, SCENE_KEYS["patch_size"].hi
    assert (lo, hi) == (1e-6, 1e4)
    cache = Cache(tmp_path / "cache")
    for size in (lo, hi):
        setting = drive.settings_of(load_scene(_scene(tmp_path, size, distance)))[0]
        bufs, _ = drive.render_pom(setting, "pom", {"steps": 32}, cache)
        truth = drive.truth_of(setting, cache)
        cov, gt = bufs["coverage"], truth.buffers["coverage"]
        assert gt.sum() >= 64 and (cov != gt).sum() <= 0.02 * gt.sum(), (size, cov.sum())
        row = drive.score(setting, truth, bufs, cache)
        for k in ("uv_err_mean", "uv_err_p95", "depth_err_mean", "shadow_mad", "sil_1miou"):
            assert row[k] is not None and math.isfinite(row[k]), (size, k, row[k])
        assert row["uv_err_p95"] < 0.05, (size, row["uv_err_p95"])


def test_stress_fails_a_method_that_returns_nan(tmp_path: Path) -> None:
    # A NaN answer is discarded by the frame, so the pixel is uncovered and holds 0: no
    # check of covered pixels or of buffer values sees it, and the method passed. Where the
    # ray's whole footprint lies inside the patch any answer on the ray is on the patch, so
    # a discarded pixel there is a wrong answer: the `discarded` check.
    from study.experiments import stress

    nan = tmp_path / "nan.glsl"
    nan.write_text("uniform float zero = 0.0;\n"
                   "vec3 parallax(vec2 uv, vec3 viewTS, float depthScale) "
                   "{ return vec3(zero / zero); }\n" + INTERFACE)
    case = next(c for c in stress.plan(quick=True) if c.family == "steps")
    maps = stress.MapStore()
    try:
        rows = stress.run_case(drive.renderer(), case, maps, [str(nan), "pom"])
    finally:
        maps.close()
    stress.finish_rows(rows)
    mine = [r for r in rows if r["method"] == str(nan)]
    theirs = [r for r in rows if r["method"] == "pom"]
    assert mine and all(not r["ok"] and "discarded:" in r["problems"] for r in mine), mine
    assert all(r["discarded_px"] > 100 for r in mine)
    assert theirs and all(r["ok"] and r["discarded_px"] == 0 for r in theirs), theirs


def test_a_grade_awards_nothing_for_a_criterion_measured_on_no_pixels(tmp_path: Path) -> None:
    # A method that discards every fragment (its UV is off the patch) is measured on no
    # pixel by the shadow and cost criteria: their errors over no pixels were 0, and it got
    # their 25 points. No pixel is no evidence: 0 points, and a line that says why.
    from study.gates import grade

    off = tmp_path / "off.glsl"
    off.write_text("vec3 parallax(vec2 uv, vec3 viewTS, float depthScale) "
                   "{ return vec3(-1.0, -1.0, 0.0); }\n" + INTERFACE)
    g = grade.grade(off, Cache(tmp_path / "cache"))
    assert g.total == 0, [(c.name, c.points) for c in g.criteria]
    for name in ("shadow", "cost"):
        c = g.criterion(name)
        assert c.points == 0 and c.zeroed and "measured on no pixels" in c.zeroed, c
        assert any("measured on no pixels" in s for s in c.symptoms), c.symptoms
    assert g.criterion("shadow").measured["wrong_per_shadowed_px"] is None
    assert g.criterion("cost").measured["fetches_per_px"] is None


def _keys(preset: str | Path, cache: Cache) -> list[str]:
    from study.experiments import sweep

    plan = sweep.build_plan(load_preset(preset))
    return [sweep.row_key(cache, s, j) for s, js in plan.groups for j in js]


def test_row_keys_depend_on_content_not_on_how_a_path_is_spelled(tmp_path: Path,
                                                                 monkeypatch) -> None:
    # The same preset and scene, spelled relative, absolute and through `sub/..`, with the
    # map file spelled `map.npy` and `./map.npy`: one set of keys. The key changes with the
    # content: another depth scale, or other bytes in the map file.
    np.save(tmp_path / "map.npy", np.linspace(0, 1, 64, dtype=np.float32).reshape(8, 8))
    (tmp_path / "sub").mkdir()
    scene = SINE_16.replace('generator = "sine"\nresolution = 16', 'file = "map.npy"')
    (tmp_path / "tiny.toml").write_text(scene)
    preset = 'kind = "preset"\nscenes = ["{}"]\nmethods = ["pom"]\nsteps = [2]\nname = "p"\n'
    (tmp_path / "p.toml").write_text(preset.format("tiny.toml"))
    (tmp_path / "sub" / "p.toml").write_text(preset.format("../tiny.toml"))
    cache = Cache(tmp_path / "cache")
    monkeypatch.chdir(tmp_path)
    keys = _keys("p.toml", cache)
    assert len(keys) == 2
    assert _keys(tmp_path / "p.toml", cache) == keys
    assert _keys("sub/../p.toml", cache) == keys
    assert _keys("sub/p.toml", cache) == keys
    (tmp_path / "tiny.toml").write_text(scene.replace('"map.npy"', '"./map.npy"'))
    assert _keys("p.toml", cache) == keys
    (tmp_path / "tiny.toml").write_text(scene.replace("depth_scale = 0.08", "depth_scale = 0.07"))
    assert set(_keys("p.toml", cache)).isdisjoint(keys)
    (tmp_path / "tiny.toml").write_text(scene)
    np.save(tmp_path / "map.npy", np.linspace(0, 0.5, 64, dtype=np.float32).reshape(8, 8))
    assert set(_keys("p.toml", cache)).isdisjoint(keys)


def test_git_commit_is_only_the_packages_own_checkouts(tmp_path: Path) -> None:
    # A copy of the package inside another git repository (a wheel in a virtual
    # environment, ignored by that repository) records no commit; it once recorded the
    # other repository's. The package run from its own checkout records that commit.
    from study.experiments.sweep import git_commit

    if shutil.which("git") is None or not (REPO / ".git").exists():
        pytest.fail("these tests run from a git checkout with git installed")
    head = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], cwd=REPO,
                          capture_output=True, text=True, check=True).stdout.strip()
    assert (git_commit() or "").startswith(head)
    host = tmp_path / "host"
    site = host / "venv" / "site-packages"
    site.mkdir(parents=True)
    git = ["git", "-c", "user.email=t@example.com", "-c", "user.name=t"]
    subprocess.run([*git, "init", "-q"], cwd=host, check=True)
    (host / ".gitignore").write_text("venv/\n")
    subprocess.run([*git, "add", ".gitignore"], cwd=host, check=True)
    subprocess.run([*git, "commit", "-qm", "host"], cwd=host, check=True)
    for pkg in ("study", "pom_gl"):
        shutil.copytree(REPO / pkg, site / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    out = subprocess.run(
        [sys.executable, "-c", "from study.experiments.sweep import git_commit, __file__ as f;"
                               "print(f); print(git_commit())"],
        cwd=tmp_path, capture_output=True, text=True, check=True,
        env={**os.environ, "PYTHONPATH": str(site)})
    where, commit = out.stdout.split()
    assert where.startswith(str(site)), where
    assert commit == "None", out.stdout


# -- item 8: smaller -------------------------------------------------------------------------


def test_a_truncated_exr_is_one_line_and_openexr_prints_nothing(tmp_path: Path, capfd) -> None:
    # OpenEXR writes its own warnings to the process's stdout and stderr (file descriptors,
    # past Python's sys.stdout): a truncated map printed two OpenEXR lines beside the
    # pom-study error, which said only "file has 0 parts". Now the error holds the reason.
    from test_bad_inputs import truncated_exr

    from study.core.heightfield import HeightfieldError, load_image

    path = tmp_path / "t.exr"
    truncated_exr(path)
    capfd.readouterr()
    with pytest.raises(HeightfieldError) as err:
        load_image(path)
    out, errs = capfd.readouterr()
    assert (out, errs) == ("", ""), (out, errs)
    assert str(path) in str(err.value) and "corrupt" in str(err.value), err.value
    # a whole EXR still loads, and prints nothing either
    from test_bad_inputs import exr

    exr(path, np.full((4, 4), 0.25, np.float32))
    assert np.allclose(load_image(path), 0.25)
    assert capfd.readouterr() == ("", "")


def test_a_scene_and_a_preset_with_a_utf8_bom_load(tmp_path: Path) -> None:
    # Some editors write a byte-order mark first; tomllib called such a file malformed.
    bom = b"\xef\xbb\xbf"
    (tmp_path / "plain.toml").write_text(SINE_16)
    (tmp_path / "bom.toml").write_bytes(bom + SINE_16.encode())
    plain, marked = load_scene(tmp_path / "plain.toml"), load_scene(tmp_path / "bom.toml")
    assert marked.views == plain.views and marked.heightfield == plain.heightfield
    (tmp_path / "p.toml").write_bytes(bom + b'kind = "preset"\nscenes = ["bom.toml"]\n'
                                      b'methods = ["pom"]\n')
    assert load_preset(tmp_path / "p.toml").scenes == (str(tmp_path / "bom.toml"),)


@pytest.mark.parametrize("argv", [["cache", "info"], ["run", "--dry-run", "--preset", "quick"],
                                  ["run", "--help"]], ids=lambda a: "_".join(a[:2]))
def test_a_closed_stdout_ends_quietly(tmp_path: Path, argv: list[str]) -> None:
    # `pom-study cache info | head -1`: the reader goes away, the next write fails with
    # EPIPE. That ended in "pom-study: error: [Errno 32] Broken pipe" and status 1. The
    # read end is closed before the command starts, so its first write fails, every time.
    Cache(tmp_path / "cache").save_arrays("heightfield", "ab" * 16, {"a": np.ones(3)})
    read, write = os.pipe()
    os.close(read)
    try:
        done = subprocess.run([sys.executable, "-m", "study.cli", *argv, "--cache-dir",
                               str(tmp_path / "cache")], stdout=write, stderr=subprocess.PIPE,
                              text=True, cwd=tmp_path, timeout=120,
                              env={**os.environ, "PYTHONPATH": str(REPO)})
    finally:
        os.close(write)
    assert done.stderr == "", done.stderr
    assert done.returncode in (0, 141), done.returncode


TUNE = ["--preset", "tiny.toml", "--target", "max=0.25", "--held-out-scenes", "--elevations",
        "30", "--azimuths", "20", "--held-out-elevations", "27", "--held-out-azimuths", "25",
        "--second-resolution", "0", "--size", "32", "--no-engines"]


def test_tune_tunes_a_method_that_includes_a_file_of_its_folder(tmp_path: Path, capsys,
                                                                monkeypatch) -> None:
    # tune renders a rewritten copy of the method from a temporary folder: an include of
    # the method's own folder was looked up there ("no file /tmp/pom-study-tune-.../
    # helper.glsl"), and the errors named the copy. The copy now has the included files
    # beside it, and a compile error names the user's file and its line.
    from test_tune import _files

    from study.cli import main

    _files(tmp_path)
    monkeypatch.chdir(tmp_path)
    steep = (REPO / "pom_gl/shaders/methods/steep.glsl").read_text()
    mine = steep.replace('#include "shadow.glsl"\n', '#include "shadow.glsl"\n'
                         '#include "lib/helper.glsl"\n').replace(
        "return rayPoint(uv, delta, r.dBelow);", "return helperPoint(uv, delta, r.dBelow);")
    (tmp_path / "lib").mkdir()
    (tmp_path / "lib" / "helper.glsl").write_text(
        "vec3 helperPoint(vec2 uv, vec2 delta, float d) { return rayPoint(uv, delta, d); }\n")
    (tmp_path / "mine.glsl").write_text(mine)
    cache = ["--cache-dir", str(tmp_path / "cache")]
    assert main(["tune", "--method", str(tmp_path / "mine.glsl"), *TUNE, *cache,
                 "--out", str(tmp_path / "out")]) == 0, capsys.readouterr().err
    assert (tmp_path / "out" / "schedule.json").is_file()
    capsys.readouterr()

    line = next(i for i, ln in enumerate(mine.splitlines(), 1) if "helperPoint(" in ln)
    (tmp_path / "broken.glsl").write_text(mine.replace("r.dBelow);", "r.dBelow) + ;"))
    assert main(["tune", "--method", str(tmp_path / "broken.glsl"), *TUNE, *cache,
                 "--out", str(tmp_path / "out2")]) == 1
    err = capsys.readouterr().err
    assert err.count("pom-study: error:") == 1, err
    assert f"{tmp_path / 'broken.glsl'}:{line}:" in err and "pom-study-tune" not in err, err
    (tmp_path / "lib" / "helper.glsl").write_text("vec3 helperPoint( {\n")
    assert main(["tune", "--method", str(tmp_path / "mine.glsl"), *TUNE, *cache,
                 "--out", str(tmp_path / "out3")]) == 1
    err = capsys.readouterr().err
    assert f"{tmp_path / 'lib' / 'helper.glsl'}:1" in err and "pom-study-tune" not in err, err
