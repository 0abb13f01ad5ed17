"""The numerical stress test (`pom-study stress`): its checks catch what they are for, and
its quick run passes on every method. (The fixes it led to are tested in
tests/test_precision.py.)
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import pom_gl
from study.cli import main as cli_main
from study.experiments import stress

pytestmark = pytest.mark.usefixtures("gl_ctx")


@pytest.fixture(scope="module")
def renderer(gl_context):
    return pom_gl.Renderer(gl_context)


# -- the checks catch what they are for -------------------------------------------------------

BAD_METHODS = {
    # returns a UV beside the ray: the frame keeps it (inside the patch), off_ray must say so
    "sideways": ("none", "vec3 parallax(vec2 uv, vec3 v, float s) "
                         "{ return vec3(uv + vec2(0.02, 0.0), 0.0); }\n", "off_ray"),
    # NaN in the shading normal (not in the UV, which the frame would discard)
    "nan_normal": ("none", "#define METHOD_NORMAL\n"
                           "vec3 parallax(vec2 uv, vec3 v, float s) { return vec3(uv, 0.0); }\n"
                           "vec3 methodNormal(vec2 uv, float s) "
                           "{ float z = 0.0; return vec3(z / z); }\n", "nonfinite"),
    # more steps, a worse answer: a steep search that overshoots once past 64 steps
    "worse_with_steps": ("steps", '#include "march.glsl"\n'
                                  "uniform int steps = 16;\n"
                                  "vec3 parallax(vec2 uv, vec3 viewTS, float s) {\n"
                                  "    vec2 delta = rayDelta(viewTS, s);\n"
                                  "    RayBracket r = linearSearch(uv, delta, clampSteps(steps));\n"
                                  "    float d = steps > 64 ? min(1.0, r.dBelow + 0.2) : r.dBelow;\n"
                                  "    return rayPoint(uv, delta, d);\n}\n", "error_grows"),
}


def bad_method(tmp_path: Path, name: str) -> Path:
    """A user method file from BAD_METHODS, with the header a method file needs."""
    main, body, _ = BAD_METHODS[name]
    path = tmp_path / f"{name}.glsl"
    path.write_text(f"// A broken method ({name})\n//\n// Source: this test.\n//\n"
                    f"// Main parameter: {main}\n\n" + body
                    + "float shadow(vec2 uv, float d, vec3 l, float s) { return 1.0; }\n")
    return path


@pytest.mark.parametrize("name", list(BAD_METHODS))
def test_stress_flags_a_broken_method(renderer, tmp_path, name):
    path = bad_method(tmp_path, name)
    check = BAD_METHODS[name][2]
    maps = stress.MapStore()
    try:
        case = stress.Case("steps", "smooth64", 40.0, 25.0, steps=(4, 16, 64, 256))
        rows = stress.run_case(renderer, case, maps, [str(path), "pom"])
    finally:
        maps.close()
    stress.check_growth(rows)
    stress.finish_rows(rows)
    mine = [r for r in rows if r["method"] == str(path)]
    assert any(check in r["problems"] for r in mine), [r["problems"] for r in mine]
    assert all(r["ok"] for r in rows if r["method"] == "pom"), "POM itself passes"


def test_checks_on_hand_made_buffers():
    # one covered pixel at uv (0.5, 0.5) whose ray runs from (0.5, 0.5) toward +u: on the
    # footprint at first; then moved outside the patch, off the ray, and given a NaN
    case = stress.Case("steps", "smooth64", 45.0)
    geo = stress.Geometry(uv0=np.array([[[0.5, 0.5]]]), view_ts=np.array([[[-0.6, 0.0, 0.8]]]),
                          inside=np.array([[True]]), delta=np.array([[[-0.075, 0.0]]]))
    bufs = {name: np.zeros((1, 1) + ((2,) if name == "uv" else (3,) if name in (
        "normal", "radiance") else ()), np.float32) for name in stress.FLOAT_BUFFERS}
    bufs["coverage"] = np.array([[True]])
    bufs["uv"][0, 0] = (0.55, 0.5)  # on the segment (0.5, 0.5) -> (0.575, 0.5)
    stats = {"ray_depth": np.zeros((1, 1), np.float32)}
    assert stress.check_render(bufs, stats, case, geo, (64, 64), None)["problems"] == []
    bufs["uv"][0, 0] = (0.55, 0.51)  # 0.64 texels beside it
    assert "off_ray" in stress.check_render(bufs, stats, case, geo, (64, 64), None)["problems"][0]
    bufs["uv"][0, 0] = (1.2, 0.5)
    probs = stress.check_render(bufs, stats, case, geo, (64, 64), None)["problems"]
    assert any("uv_outside" in p for p in probs)
    bufs["uv"][0, 0] = (0.55, 0.5)
    bufs["radiance"][0, 0, 1] = np.nan
    assert "nonfinite" in stress.check_render(bufs, stats, case, geo, (64, 64), None)["problems"][0]
    # an uncovered pixel that is not 0
    bufs["radiance"][0, 0, 1] = 0.0
    bufs["coverage"] = np.array([[False]])
    probs = stress.check_render(bufs, stats, case, geo, (64, 64), None)["problems"]
    assert any("uncovered_nonzero" in p for p in probs)


def test_growth_check_ignores_unresolved_counts_but_not_the_trend():
    def rows(errs, foot=10.0):
        return [{"case": "c", "method": "m", "steps": n, "uv_err_common": e,
                 "footprint_max": foot, "problems": []} for n, e in errs]

    # below the resolving count (16 for a 10-texel footprint) luck may raise the error
    r = rows([(1, 0.14), (4, 0.22), (16, 0.01), (64, 0.001)])
    stress.check_growth(r)
    assert not any(x["problems"] for x in r)
    # past it, a rise beyond 25 % + 0.02 texel is flagged
    r = rows([(1, 0.5), (16, 0.01), (64, 0.2), (256, 0.001)])
    stress.check_growth(r)
    assert [bool(x["problems"]) for x in r] == [False, False, True, False]
    # and the most steps may never be worse than the fewest
    r = rows([(1, 0.1), (4, 0.1), (8, 0.5)], foot=100.0)
    stress.check_growth(r)
    assert r[-1]["problems"] and "error_grows" in r[-1]["problems"][0]


# -- the verb ---------------------------------------------------------------------------------


def test_stress_quick_runs_every_method_and_passes(tmp_path, capsys):
    # Its run time is measured by the command itself (run.json), not asserted here: machines
    # are shared and a timed test would only measure the neighbours.
    out = tmp_path / "stress"
    code = cli_main(["stress", "--quick", "--out", str(out), "--no-progress"])
    text = capsys.readouterr().out
    df = stress.load_table(out)
    assert df is not None and list(df.columns) == list(stress.COLUMNS)
    failing = df[~df["ok"]]
    assert code == 0, "\n".join(f"{r.case} {r.method} {r.steps}: {r.problems}"
                                for r in failing.itertuples())
    assert set(df["method"]) == set(pom_gl.list_methods())
    assert set(df["family"]) == {"angles", "depth", "steps", "maps", "uv_offset", "precision"}
    # the edges the issue names are all there
    assert df["elevation"].min() == 0.5 and df["depth_scale"].min() == 0.001
    assert df["depth_scale"].max() == 0.5 and df["steps"].min() == 1 and df["steps"].max() == 4096
    assert {(1, 1), (2, 2)} <= set(zip(df["map_h"], df["map_w"], strict=True))
    assert (df["map_h"] != df["map_w"]).any()
    assert {"png8_64", "png16_64", "stairs64", "spikes64"} <= set(df["map"])
    assert df["uv_offset"].abs().max() > 1e5 and {"f16"} <= set(df["targets"]) | set(df["heights"])
    assert (df["reference"] == "exact").mean() > 0.8
    assert df["nonfinite_px"].sum() == 0 and df["uv_outside_px"].sum() == 0
    run = json.loads((out / "run.json").read_text())
    assert run["failing"] == 0 and run["quick"] is True
    assert "0 fail" in text and "stress.csv" in text


def test_stress_exit_status_says_failure(tmp_path, capsys):
    path = bad_method(tmp_path, "sideways")
    out = tmp_path / "stress"
    code = cli_main(["stress", "--quick", "--families", "depth", "--methods", str(path),
                     "--out", str(out), "--no-progress"])
    assert code == stress.EXIT_FAILED
    text = capsys.readouterr().out
    assert "off_ray" in text
    df = pd.read_csv(out / "stress.csv")
    assert not df["ok"].any()


def test_stress_bad_options_are_clear(tmp_path, capsys):
    assert cli_main(["stress", "--quick", "--families", "angels", "--out",
                     str(tmp_path / "s")]) == 2  # a name outside the set: as argparse's
    err = capsys.readouterr().err
    assert "--families angels" in err and "angles" in err and "Traceback" not in err
    assert not (tmp_path / "s").exists()


def test_report_section_from_the_stress_table(tmp_path):
    from study.report.document import Doc, Report
    from study.report.sections import stress as stress_section

    results = tmp_path / "results"
    (results / "quick").mkdir(parents=True)
    doc = Doc()
    stress_section.write(doc, Report(results / "quick", tmp_path / "report"))
    # no table: the section only says how to make it
    assert "Not run" in doc.markdown() and "pom-study stress" in doc.markdown()
    doc = Doc()
    rows = [{c: None for c in stress.COLUMNS} | {
        "family": "angles", "case": "angles/x", "map": "smooth64", "map_h": 64, "map_w": 64,
        "elevation": 0.5, "azimuth": 0.0, "depth_scale": 0.1, "uv_offset": 0.0,
        "method": "pom", "steps": 8, "ok": True, "problems": "", "nonfinite_px": 0,
        "uv_outside_px": 0, "off_ray_px": 0, "uv_err_mean": 0.1}]
    stress.write_table(stress.to_frame(rows), results / "stress")
    stress_section.write(doc, Report(results / "quick", tmp_path / "report"))
    md = doc.markdown()
    assert "Numerical stress test" in md and "pom-study stress" in md and "angles" in md


def test_case_names_are_unique():
    for quick in (True, False):
        names = [c.name for c in stress.plan(quick)]
        assert len(names) == len(set(names))


def test_fit_view_fills_the_image_at_grazing_views():
    # at 0.5 degrees the patch is a sliver 0.9 % of its width high; the fitted camera
    # still puts it on over half of the rows and a third of the pixels
    for el in (0.5, 5.0, 90.0):
        case = stress.Case("angles", "smooth64", el, 30.0)
        args = stress.fit_view(case)
        geo = stress.geometry(case, args)
        assert geo.inside.any(axis=1).mean() > 0.5 and geo.inside.mean() > 0.3, el


def test_stress_map_files_are_what_the_study_loads(tmp_path):
    maps = stress.MapStore()
    try:
        d8, d16, smooth = maps("png8_64"), maps("png16_64"), maps("smooth64")
    finally:
        maps.close()
    # 8-bit and 16-bit files quantize to k / 255 and k / 65535
    assert np.allclose(d8 * 255, np.rint(d8 * 255), atol=1e-4)
    assert np.abs(d16 - smooth).max() <= 0.5 / 65535 + 1e-7
    assert Path(maps._tmp.name).exists() is False
