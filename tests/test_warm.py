"""A warm rerun: each method file parsed and each source hashed once per process (an edit
still noticed), and a figure redrawn only when the rows it draws or its code changed."""

from __future__ import annotations

import os
import textwrap
from pathlib import Path

import pandas as pd
import pytest

import pom_gl
from pom_gl import methods as methods_mod
from study.cli import main as cli_main
from study.core import cache as cache_mod
from tests.tiny_scenes import tiny_bricks, tiny_preset


def _touch_edit(path: Path, text: str) -> None:
    """Write ``text`` and move the mtime on (a same-second edit must still be noticed)."""
    st = path.stat()
    path.write_text(text)
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))


def test_a_method_file_is_parsed_once_and_an_edit_is_noticed(tmp_path: Path) -> None:
    src = pom_gl.method_info("pom").path.read_text()
    mine = tmp_path / "mine.glsl"
    mine.write_text(src)
    key = str(mine.resolve())
    assert pom_gl.method_info(mine).params["steps"] == pom_gl.method_info("pom").params["steps"]
    for _ in range(5):
        info = pom_gl.method_info(mine)
    assert methods_mod.PARSES[key] == 1
    info.params["steps"] = -1  # each call gets its own copy
    assert pom_gl.method_info(mine).params["steps"] != -1
    # the default of `steps` changed in the file: parsed again, the new default seen
    default = pom_gl.method_info("pom").params["steps"]
    edited = src.replace(f"uniform int steps = {default};", f"uniform int steps = {default + 5};")
    assert edited != src
    _touch_edit(mine, edited)
    assert pom_gl.method_info(mine).params["steps"] == default + 5
    assert methods_mod.PARSES[key] == 2


def test_a_source_is_hashed_once_and_an_edit_or_a_new_file_is_noticed(tmp_path: Path) -> None:
    folder = tmp_path / "src"
    (folder / "sub").mkdir(parents=True)
    a = folder / "sub" / "a.py"
    a.write_text("x = 1\n")
    first = cache_mod.code_hash([folder])
    for _ in range(5):
        assert cache_mod.code_hash([folder]) == first
    assert cache_mod.DIGESTS[str(a)] == 1
    _touch_edit(a, "x = 2\n")  # same size, other bytes
    second = cache_mod.code_hash([folder])
    assert second != first and cache_mod.DIGESTS[str(a)] == 2
    (folder / "sub" / "b.glsl").write_text("// new\n")  # a new file in a sub-folder
    assert cache_mod.code_hash([folder]) not in (first, second)


@pytest.fixture()
def tiny(tmp_path: Path) -> Path:
    scene = tiny_bricks(tmp_path / "tiny_bricks.toml", size=32)
    preset = tmp_path / "tiny.toml"
    preset.write_text(textwrap.dedent(f"""\
        kind = "preset"
        scenes = ["{scene}"]
        methods = ["pom", "relief"]
        steps = [2, 8]
        truth_spp = 4
        shadow_rays = 4
        """))
    return preset


def _args(verb: str, preset: Path, tmp_path: Path, report: str = "report") -> list[str]:
    return [verb, "--preset", str(preset), "--results", str(tmp_path / "results"),
            "--report-dir", str(tmp_path / report), "--cache-dir", str(tmp_path / "cache")]


def _figures(report: Path) -> dict[str, tuple[bytes, int]]:
    return {p.name: (p.read_bytes(), p.stat().st_mtime_ns)
            for p in sorted((report / "figures").glob("*.png"))}


@pytest.mark.slow
def test_a_warm_rerun_parses_nothing_and_redraws_only_changed_figures(tiny, tmp_path,
                                                                      monkeypatch):
    import matplotlib.figure

    drawn: list[str] = []
    savefig = matplotlib.figure.Figure.savefig

    def counting_savefig(self, fname, *args, **kwargs):
        drawn.append(str(fname))
        return savefig(self, fname, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", counting_savefig)
    assert cli_main(_args("run", tiny, tmp_path)) == 0
    assert drawn, "a cold run draws its figures"
    cold = _figures(tmp_path / "report")
    assert {"error_vs_steps_occlusion.png", "error_vs_steps_shadow.png", "error_vs_cost.png",
            "error_vs_elevation.png"} <= set(cold)
    parses, digests, drawn[:] = dict(methods_mod.PARSES), dict(cache_mod.DIGESTS), []

    # warm, same process: every row re-keyed without parsing or hashing a file again, and
    # no figure drawn or even rewritten
    assert cli_main(_args("run", tiny, tmp_path)) == 0
    assert methods_mod.PARSES == parses and dict(cache_mod.DIGESTS) == digests
    assert drawn == [] and _figures(tmp_path / "report") == cold

    # a changed input (one row's p95 error, what error_vs_cost draws): that figure is
    # redrawn, and what the cache serves is byte for byte what drawing gives
    table = tmp_path / "results" / "tiny" / "results.parquet"
    df = pd.read_parquet(table)
    df.loc[df["method"] == "relief", "uv_err_p95"] *= 3.0
    df.to_parquet(table)
    assert cli_main(_args("report", tiny, tmp_path)) == 0
    assert any(Path(p).name.startswith(".error_vs_cost.png") for p in drawn)
    changed = _figures(tmp_path / "report")
    assert changed["error_vs_cost.png"][0] != cold["error_vs_cost.png"][0]
    assert cli_main([*_args("report", tiny, tmp_path, "fresh"), "--no-cache"]) == 0
    fresh = tmp_path / "fresh"
    assert {k: v[0] for k, v in _figures(fresh).items()} == {k: v[0] for k, v in
                                                              changed.items()}
    assert (fresh / "index.md").read_text() == (tmp_path / "report" / "index.md").read_text()


def test_the_full_preset_estimate_scales_a_sample_by_settings_per_scene(tmp_path):
    from study.experiments.bench import full_preset_time

    scene = tiny_bricks(tmp_path / "s.toml", size=24)  # its view replaced by the grid
    preset = tiny_preset(tmp_path / "two.toml", [scene], extra=textwrap.dedent("""\
        [view_grid]
        elevations = [30, 60, 80]
        azimuths = [0]
        width = 24
        height = 24
        """))
    est = full_preset_time(str(preset), per_scene=2, keep=tmp_path)
    assert est["kind"] == "estimate" and est["renders"] == 6 and est["renders_sampled"] == 4
    (row,) = est["scenes"]  # 3 settings: the first, one other sampled, one estimated
    assert row["settings"] == 3 and row["sampled"] == 2
    assert row["estimate_s"] == pytest.approx(row["first_s"] + 2 * row["other_s"], abs=0.02)
    assert est["seconds"] == pytest.approx(row["estimate_s"] + est["plan_s"], abs=0.1)
    # the stages are scaled the same way: GL and metrics ran, and no strips, as in a run
    # (the report's products are made after the table, for what it shows)
    by_stage = est["seconds_by_stage"]
    assert {"gl", "metrics", "truth"} <= set(by_stage) and "images" not in by_stage
    assert all(v >= 0 for v in by_stage.values()) and by_stage["gl"] > 0


def test_scoring_beside_the_gl_thread_gives_the_serial_rows(tiny, tmp_path, monkeypatch):
    # rows scored on threads while the next job renders: the same table, value for value,
    # as scoring each render in turn; the error strips the same pixels
    from study.core.scene import load_preset
    from study.experiments import sweep

    scene = tmp_path / "tiny_bricks.toml"  # with shaded images: FLIP and PSNR scored too
    scene.write_text(scene.read_text().replace(
        "[exercises]\nshadows = true\n",
        "[albedo]\nchecker = 4\n[exercises]\nshadows = true\nimage_metrics = true\n"))
    plan = sweep.build_plan(load_preset(tiny))
    tables = {}
    for threads in (0, 2):
        monkeypatch.setattr(sweep, "SCORE_THREADS", threads)
        rows, stats = sweep.run_plan(plan, cache_mod.Cache(tmp_path / f"c{threads}"),
                                     tmp_path / f"r{threads}", progress=False)
        assert stats.renders == len(rows) == 6
        tables[threads] = sweep.to_frame(rows).drop(columns=["wall_ms", "gpu_ms"])
    assert tables[0]["flip_mean"].notna().all()
    pd.testing.assert_frame_equal(tables[0], tables[2], check_exact=True)
    import numpy as np
    from PIL import Image

    strips = sorted((tmp_path / "r0" / "images").rglob("*.png"))
    assert len(strips) == 6
    for p in strips:
        other = tmp_path / "r2" / p.relative_to(tmp_path / "r0")
        assert np.array_equal(np.asarray(Image.open(p)), np.asarray(Image.open(other)))


def test_flip_of_a_pair_seen_before_is_the_same_and_not_shared():
    import numpy as np

    from study.core import metrics

    rng = np.random.default_rng(3)
    ref = rng.random((24, 24, 3), dtype=np.float32)
    test = np.clip(ref + 0.1 * rng.standard_normal(ref.shape).astype(np.float32), 0, 1)
    err1, mean1 = metrics.flip(ref, test)
    err1[:] = -1.0  # the caller's map is its own
    err2, mean2 = metrics.flip(ref.copy(), test.copy())
    assert mean1 == mean2 and (err2 >= 0).all()
    other = metrics.flip(ref, np.clip(test + 0.05, 0, 1))[1]
    assert other != mean1


DRAWN: list[str] = []


def fig_dots(df, out: Path) -> Path:
    """A small figure of a table's two columns (the figure cache's test)."""
    import matplotlib.pyplot as plt

    from study.report.style import savefig

    DRAWN.append("dots")
    fig, ax = plt.subplots(figsize=(2, 2))
    ax.plot(df["x"], df["y"], "o")
    path = out / "dots.png"
    savefig(fig, path)
    return path


def test_a_cached_figure_is_redrawn_on_new_rows_and_a_bad_entry_is_a_miss(tmp_path):
    import numpy as np

    from study.report.style import cached_figure, use_agg

    use_agg()
    cache, out = cache_mod.Cache(tmp_path / "cache"), tmp_path / "figs"
    df = pd.DataFrame({"x": [1.0, 2.0], "y": [3.0, 4.0]})
    DRAWN.clear()
    first = cached_figure(cache, fig_dots, df, out).read_bytes()
    assert cached_figure(cache, fig_dots, df.copy(), out).read_bytes() == first
    assert DRAWN == ["dots"]  # the same rows: served, not drawn
    df.loc[1, "y"] = 5.0
    assert cached_figure(cache, fig_dots, df, out).read_bytes() != first
    assert DRAWN == ["dots", "dots"]
    # an entry that names a file outside the figures folder is no figure: drawn again
    (entry,) = [p for p in (tmp_path / "cache" / "figure").rglob("*.npz")
                if cache.load_arrays("figure", p.stem)["png"].tobytes() != first]
    png = cache.load_arrays("figure", entry.stem)["png"]
    cache.save_arrays("figure", entry.stem, {"png": png, "name": np.array("../evil.png")})
    assert cached_figure(cache, fig_dots, df, out) == out / "dots.png"
    assert DRAWN == ["dots", "dots", "dots"] and not (tmp_path / "evil.png").exists()


def test_the_bench_times_the_warm_rerun_with_and_without_its_tables(tmp_path, monkeypatch):
    # the warm rerun is timed in both states a user meets: a fresh clone (no results/bench)
    # and a checkout where the bench has run (its tables copied into <results>/bench/, so
    # the report remakes its performance section from them); each a median of WARM_RUNS
    from study.experiments import bench

    monkeypatch.setattr(bench, "WARM_RUNS", 3)
    preset = tiny_preset(tmp_path / "one.toml", [tiny_bricks(tmp_path / "s.toml", size=24)])
    tables = Path(__file__).resolve().parents[1] / "report" / "data" / "bench"  # real ones
    runs = bench.study_timing(str(preset), keep=tmp_path, bench_dir=tables)
    assert [r["run"] for r in runs] == ["cold", "warm", "warm with bench"]
    cold, warm, with_bench = runs
    assert cold["renders_done"] > 0 and cold["rows_from_cache"] == 0
    for r in (warm, with_bench):
        assert r["renders_done"] == 0 and len(r["walls_s"]) == 3
        assert r["wall_s"] == sorted(r["walls_s"])[1]  # the median
    (folder,) = [p for p in tmp_path.glob("pom-bench-*") if p.is_dir()]
    assert (folder / "results" / "bench" / "bench.csv").read_text() == (
        tables / "bench.csv").read_text()
    (tmp_path / "x").mkdir()
    assert len(bench.study_timing(str(preset), keep=tmp_path / "x", bench_dir=None)) == 2
