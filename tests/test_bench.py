"""``pom-study bench`` end to end on a tiny configuration (the real bench is not a test)."""

from __future__ import annotations

import json
import re
import textwrap
from pathlib import Path

import pandas as pd
import pytest
from tiny_scenes import tiny_bricks, tiny_preset

from study.cli import main as cli_main
from study.experiments import bench
from study.report.document import Doc, Report
from study.report.sections import performance


# Long on purpose: one tiny bench run (the slow part) with every one of its outputs checked.
def test_tiny_bench_writes_table_summary_and_figures(tmp_path: Path, capsys, monkeypatch):
    # One scene, one view at 64 px, two methods at 2 step counts (plus each method's own
    # default, as the sweep plans it), no cold/warm study timing; renders/s at 64 px.
    tiny_bricks(tmp_path / "tiny_bricks.toml", elevation=25, size=None)
    preset = tmp_path / "tiny.toml"
    preset.write_text(textwrap.dedent(f"""\
        kind = "preset"
        scenes = ["{tmp_path / 'tiny_bricks.toml'}"]
        methods = ["pom"]
        steps = [2, 8]
        truth_spp = 4
        shadow_rays = 4
        """))
    out, figs = tmp_path / "results" / "bench", tmp_path / "results" / "bench" / "figures"
    monkeypatch.chdir(tmp_path)  # a write outside --out (a report/ here) would show
    before = set(tmp_path.iterdir())
    assert cli_main(["bench", "--preset", str(preset), "--size", "64", "--methods", "pom",
                     "quadtree", "--steps", "2", "8", "--repeats", "2", "--rate-size", "64",
                     "--no-study-timing", "--ratio-resolutions", "32", "48",
                     "--ratio-elevations", "20", "--shadow-elevations", "30", "--out", str(out),
                     "--photo-resolutions", "24", "--photo-textures", "gravel",
                     "--photo-steps", "2", "8", "--photo-size", "32",
                     "--cone-time-resolutions", "16",
                     "--no-cone-convergence",
                     "--cache-dir", str(tmp_path / "cache"), "--quiet"]) == 0
    assert set(tmp_path.iterdir()) - before == {tmp_path / "results", tmp_path / "cache"}
    printed = capsys.readouterr().out
    assert "fetch ratio at p95 UV error <= 0.5" in printed and "renders per second" in printed

    df = pd.read_csv(out / "bench.csv")
    assert list(df.columns) == list(bench.CSV_COLUMNS)
    # pom: 2, 8 and its adaptive default; quadtree: 2, 8 and its default (until the hit)
    configs = set(zip(df["method"], df["steps"].fillna(-1).astype(int), strict=True))
    assert configs == {("pom", 2), ("pom", 8), ("pom", -1), ("quadtree", 2), ("quadtree", 8),
                       ("quadtree", -1)}
    assert (df["size"] == 64).all() and (df["wall_ms"] > 0).all()
    assert df["uv_err_p95"].notna().all() and (df["fetches_view_mean"] > 0).all()
    # a node budget of 2 is at most 2 view fetches; the exact default is far more accurate
    qt = df[df["method"] == "quadtree"]
    qt = qt.set_index(qt["steps"].fillna(-1).astype(int))
    assert qt.loc[2, "fetches_view_mean"] <= 2
    assert qt.loc[-1, "uv_err_p95"] < 0.05 and qt.loc[-1, "uv_err_p95"] < qt.loc[2, "uv_err_p95"]

    summary = json.loads((out / "bench.json").read_text())
    assert [r["method"] for r in summary["render_rates"]] == ["pom", "quadtree"]
    assert all(r["renders_per_s"] > 0 for r in summary["render_rates"])
    assert summary["truth_times"][0]["truth_s_per_view"] > 0
    assert summary["study_timing"] == []
    # the exact hard shadow against a 256-step march from the same points (issue 14's goal:
    # at most a quarter of the light fetches), one row per light elevation
    [shadow] = summary["shadow_fetches"]
    assert shadow["light_elevation"] == 30.0 and shadow["views"] == 1
    assert 0 < shadow["exact_fetches_light_mean"] < shadow["march256_fetches_light_mean"]
    assert shadow["fetch_ratio"] <= bench.SHADOW_GOAL_RATIO
    assert len(pd.read_csv(out / "shadow_fetches.csv")) == 1
    # the fetch ratio per (map resolution, elevation): the bench's own view at 32^2 (25
    # deg) and the ratio sweep at 32^2 and 48^2 (20 deg; pom and quadtree only)
    assert [(r["resolution"], r["elevation"], r["method"]) for r in summary["fetch_ratios"]] \
        == [(32, 25.0, "quadtree"), (32, 20.0, "quadtree"), (48, 20.0, "quadtree")]
    ratio = pd.read_csv(out / "ratio.csv")
    assert set(ratio["resolution"]) == {32, 48} and set(ratio["method"]) == {"pom", "quadtree"}
    assert set(ratio["light"]) == {"sun"} and set(ratio["elevation"]) == {20.0}
    # one scene: its own cheapest passing configuration is the fetch ratio's
    for r in summary["fetch_ratios"]:
        c = next(c for c in summary["scene_costs"] if (c["resolution"], c["elevation"],
                                                       c["method"]) == (r["resolution"], r["elevation"], r["method"]))
        assert c["scene"] == "tiny_bricks" and c["steps"] == r["steps"]
        assert c["fetches_view_mean"] == pytest.approx(r["fetches_view_mean"])
    r48 = next(r for r in summary["fetch_ratios"] if r["resolution"] == 48)
    assert r48["pom_passes"] and r48["fetch_ratio"] == pytest.approx(
        r48["fetches_view_mean"] / r48["pom_fetches_view_mean"])
    # the photographed maps: POM, quadtree and relaxed_cone on gravel at 24^2, the ratio
    # judged at p95, p99 and max UV error; the cone map's build time on gravel and fbm
    photo = pd.read_csv(out / "photo_ratio.csv")
    assert set(photo["scene"]) == {"photo_gravel"} and set(photo["resolution"]) == {24}
    assert set(photo["method"]) == {"pom", "quadtree", "relaxed_cone"}
    assert [(r["metric"], r["method"]) for r in summary["photo_fetch_ratios"]] == [
        (m, f) for m in ("uv_err_p95", "uv_err_p99", "uv_err_max")
        for f in ("quadtree", "relaxed_cone")]
    assert [(t["map"], t["resolution"]) for t in summary["cone_map_times"]] == [
        ("gravel", 16), ("fbm", 16)]
    assert all(t["seconds"] > 0 for t in summary["cone_map_times"])
    assert "relaxed cone map build time" in printed
    assert "fetch ratio on photographed maps (gravel)" in printed
    for name in ("bench_error_vs_time.png", "bench_error_vs_fetches.png",
                 "bench_fetch_ratio.png"):
        assert (figs / name).stat().st_size > 1000

    # the report's performance section reads the same folder (results root / bench)
    doc = Doc()
    report_dir = tmp_path / "report"
    performance.write(doc, Report(tmp_path / "results" / "quick", report_dir))
    md = doc.markdown()
    assert re.search(r"^### [\d.]+ Performance$", md, re.M) and "figures/bench_error_vs_time.png" in md
    assert "Fetch ratio" in md and "renders per second" in md
    assert "On photographed relief (gravel" in md and "p99 <= 1" in md
    assert "Relaxed cone map build time" in md and "fbm 16^2" in md
    # the report keeps its own copy of the tables it cites, and a report made where no bench
    # has run (a fresh clone's make study) reads the copy: the same section, not a note
    bench_out = tmp_path / "results" / "bench"
    kept = report_dir / "data" / "bench"
    assert (kept / "bench.csv").read_bytes() == (bench_out / "bench.csv").read_bytes()
    assert "[data/bench/bench.csv](data/bench/bench.csv)" in md
    import shutil

    shutil.rmtree(bench_out)
    again = Doc()
    performance.write(again, Report(tmp_path / "results" / "quick", report_dir))
    assert again.markdown() == md


def test_cone_convergence_rows(tmp_path: Path):
    # the convergence table on a small gravel map: every variant at every step count, the
    # conservative cone map never cheaper than Policarpo's (its cones are narrower)
    from study.core.cache import Cache
    from study.core.scene import load_preset

    rows = bench.cone_convergence(load_preset("quick"), Cache(tmp_path / "cache"),
                                  resolution=32, size=32, steps=(8, 64))
    assert [(r["cone_map"], r["steps"]) for r in rows] == [
        (v, n) for v in (None, *bench.CONE_VARIANTS) for n in (8, 64)]
    assert all(r["covered_px"] > 0 and r["fetches_view_mean"] > 0 for r in rows)
    fetches = {(r["cone_map"], r["steps"]): r["fetches_view_mean"] for r in rows}
    assert fetches[("conservative", 64)] >= fetches[("policarpo", 64)]


def test_the_full_preset_line_says_estimate_or_run_against_the_goal(tmp_path):
    # the bench's full-preset line for a tiny preset: first an estimate from a sample, then
    # the very command run once (report included); each says which it is, the renders of
    # the preset file it planned, and its seconds against FULL_GOAL_S
    preset = tiny_preset(tmp_path / "tiny_full.toml", [tiny_bricks(tmp_path / "s.toml", size=24)],
                         extra='adaptive = false\nvolume_methods = ["pom"]\nvolume_steps = [2]\n')
    estimate = bench.full_preset_time(str(preset), per_scene=1, keep=tmp_path)
    line = bench.full_preset_line(estimate)
    assert estimate["kind"] == "estimate" and estimate["renders"] == 2
    assert line.startswith("full preset, ESTIMATED: ")
    assert f"2 renders of {preset} from a fresh cache" in line
    assert f"within the goal of {bench.FULL_GOAL_S:g} s" in line
    assert "the report not included" in line
    run = bench.full_preset_time(str(preset), run=True, keep=tmp_path)
    line = bench.full_preset_line(run)
    assert run["kind"] == "run" and run["renders"] == 2 and run["seconds"] > 0
    assert line.startswith("full preset, MEASURED: ") and "report included" in line
    assert "report" in run["seconds_by_stage"]  # the very command: its report was written
    over = bench.full_preset_line({**run, "seconds": bench.FULL_GOAL_S + 100.0})
    assert f"over the goal of {bench.FULL_GOAL_S:g} s by 100 s" in over
