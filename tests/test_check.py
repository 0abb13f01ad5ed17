"""The regression gate: tolerances, verdicts, the committed baseline, a worse shader fails."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from study.cli import main as cli_main
from study.core.cache import Cache
from study.core.metrics import METRIC_COLUMNS
from study.gates import check

FIXTURES = Path(__file__).parent / "fixtures" / "shaders"


@pytest.fixture(scope="session")
def check_cache(tmp_path_factory) -> Path:
    """One cache for the session: the suite's truths are traced once."""
    return tmp_path_factory.mktemp("check-cache")


def run(*argv: str) -> int:
    return cli_main(["check", *argv])


def test_tolerance_table_covers_every_gated_metric():
    # a new metric column must get a tolerance (or be declared not gated) here
    assert set(check.TOLERANCES) == (set(METRIC_COLUMNS) - set(check.NOT_GATED)) | {
        "loop_budget_px"}
    assert check.TOLERANCES["fetches_max"].allowed(40) == 0  # deterministic: exact
    assert "wall_ms" not in check.TOLERANCES and "gpu_ms" not in check.TOLERANCES


def test_compare_verdicts_follow_direction_and_tolerance():
    base = {"a": {"uv_err_mean": 0.10, "psnr": 30.0, "fetches_max": 17, "shadow_mad": None,
                  "flip_mean": 0.05},
            "gone": {"uv_err_mean": 0.1}}
    now = {"a": {"uv_err_mean": 0.20,       # worse by 0.1 > 0.005 + 2% of 0.1
                 "psnr": "inf",             # higher is better: identical images now
                 "fetches_max": 17,         # unchanged: not listed
                 "shadow_mad": 0.01,        # a metric that now applies
                 "flip_mean": 0.0505},      # moved by 0.0005 < 0.002: within tolerance
           "added": {"uv_err_mean": 0.1}}
    verdicts = {(c.key, c.metric): c.verdict for c in check.compare(base, now)}
    assert verdicts == {
        ("a", "uv_err_mean"): "worse", ("a", "psnr"): "better",
        ("a", "shadow_mad"): "filled", ("a", "flip_mean"): "within",
        ("gone", "*"): "missing", ("added", "*"): "new",
    }
    failing = {k for k, c in [((c.key, c.metric), c) for c in check.compare(base, now)] if c.fails}
    assert ("a", "psnr") not in failing and ("a", "flip_mean") not in failing
    # lower is better: a smaller error is an improvement, never a failure
    assert check.compare_value("uv_err_p95", 1.0, 0.5)[0] == "better"
    assert check.compare_value("psnr", 30.0, 29.0)[0] == "worse"
    assert check.compare_value("fetches_max", 17, 18)[0] == "worse"


def test_check_passes_on_the_committed_baseline(check_cache, capsys):
    assert run("--cache-dir", str(check_cache)) == 0
    out = capsys.readouterr().out
    assert "PASS" in out and "0 worse" in out


def test_suite_renders_are_deterministic():
    # two runs with no cache at all: every value identical (llvmpipe, one Mitsuba variant)
    first = check.measure(Cache(enabled=False)).rows
    second = check.measure(Cache(enabled=False)).rows
    assert first == second
    assert not [c for c in check.compare(first, second)]


def test_gate_fails_when_pom_is_swapped_for_a_worse_shader(check_cache, tmp_path, capsys):
    # the same POM with its step count pinned at min_steps (8): worse at 16 steps and at its
    # adaptive default on the grazing views, so the gate must fail and say where
    shader = Path(__file__).parent / "defects" / "pinned_steps.glsl"
    code = run("--cache-dir", str(check_cache), "--method-file", f"pom={shader}",
               "--out", str(tmp_path / "fail"))
    out = capsys.readouterr().out
    assert code == 1
    assert "FAIL" in out and "WORSE" in out
    worse = [line for line in out.splitlines() if line.rstrip().endswith("WORSE")]
    assert worse and all(" pom " in line for line in worse)
    assert any("grazing" in line and "uv_err_p95" in line for line in worse)
    strips = list((tmp_path / "fail").glob("*.png"))
    assert strips and all("_pom_" in p.name for p in strips)


def test_gate_passes_when_pom_is_swapped_for_its_own_file(check_cache, capsys):
    from pom_gl import method_info

    assert run("--cache-dir", str(check_cache), "--method-file",
               f"pom={method_info('pom').path}") == 0
    assert "PASS" in capsys.readouterr().out


def test_update_rewrites_the_baseline_atomically_and_prints_the_diff(check_cache, tmp_path,
                                                                      capsys):
    # a baseline of this tree's own numbers (not the committed file, so that the test holds
    # while someone's uncommitted shader change moves them), with one render tampered with
    rows = check.measure(Cache(check_cache)).rows
    baseline = tmp_path / "baseline" / "check.json"
    check.write_baseline(baseline, rows)
    data = json.loads(baseline.read_text())
    key = "check_stairs/oblique/sun pom 16"
    data["rows"][key]["uv_err_p95"] = 5.0      # pretend the baseline was worse ...
    data["rows"][key]["fetches_max"] = 1       # ... and cheaper
    baseline.write_text(json.dumps(data))
    assert run("--cache-dir", str(check_cache), "--baseline", str(baseline)) == 1
    out = capsys.readouterr().out
    assert key in out and "better" in out and "WORSE" in out  # p95 better, fetches worse

    assert run("--cache-dir", str(check_cache), "--baseline", str(baseline), "--update") == 0
    out = capsys.readouterr().out
    assert "diff against the old baseline: 1 worse, 1 better, 0 within" in out
    assert key in out and f"wrote {baseline}" in out
    assert [p.name for p in baseline.parent.iterdir()] == ["check.json"]  # no temp left
    assert json.loads(baseline.read_text())["rows"] == rows
    assert run("--cache-dir", str(check_cache), "--baseline", str(baseline)) == 0


def test_missing_baseline_and_bad_options_are_clear_errors(tmp_path, capsys):
    assert run("--baseline", str(tmp_path / "none.json"), "--cache-dir", str(tmp_path)) == 1
    assert "check --update" in capsys.readouterr().err
    shader = Path(__file__).parent / "defects" / "pinned_steps.glsl"
    # options wrong in themselves exit 2 (docs/stability.md); a file that is not there, 1
    assert run("--update", "--method-file", f"pom={shader}", "--cache-dir", str(tmp_path)) == 2
    assert "--update with --method-file" in capsys.readouterr().err
    assert run("--method-file", f"nosuch={shader}", "--cache-dir", str(tmp_path)) == 2
    assert "not a method of the check suite" in capsys.readouterr().err
    assert run("--method-file", "pom=nope.glsl", "--cache-dir", str(tmp_path)) == 1
    assert "does not exist" in capsys.readouterr().err


def pom_gl_side_entry() -> list[str]:
    import pom_gl

    return [m for m in pom_gl.list_methods() if pom_gl.method_info(m).side_entry]


def test_dry_run_lists_the_suite(tmp_path, capsys):
    assert run("--dry-run", "--cache-dir", str(tmp_path)) == 0
    out = capsys.readouterr().out
    assert "check_bricks/grazing/soft pom default" in out
    assert "0 of 182 rows cached" in out
    # and every side-entry method in the volume mode too
    for name in pom_gl_side_entry():
        assert f"/sun {name} 16 volume" in out or f"/sun {name} 8 volume" in out, name
    # the suite is the registry: every built-in method is gated (a new .glsl file too)
    import pom_gl

    for name in pom_gl.list_methods():
        assert f"/sun {name}" in out, name
