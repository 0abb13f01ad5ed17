"""The sweep end to end on a tiny preset: table, report, cache, resume."""

from __future__ import annotations

import json
import re
import textwrap
from pathlib import Path

import pandas as pd
import pytest

from study.cli import main as cli_main
from study.core.cache import Cache
from study.core.metrics import METRIC_COLUMNS
from study.core.scene import load_preset
from study.experiments import products, sweep

TIMING = ["wall_ms", "gpu_ms", "git_commit"]


@pytest.fixture()
def tiny(tmp_path: Path) -> Path:
    (tmp_path / "tiny_bricks.toml").write_text(textwrap.dedent("""\
        depth_scale = 0.08
        [heightfield]
        generator = "bricks"
        resolution = 32
        seed = 1
        [albedo]
        checker = 4
        [exercises]
        shadows = true
        image_metrics = true
        [[views]]
        name = "oblique"
        elevation = 35
        azimuth = 30
        width = 64
        height = 64
        [[lights]]
        name = "sun"
        elevation = 40
        azimuth = 200
        """))
    preset = tmp_path / "tiny.toml"
    preset.write_text(textwrap.dedent(f"""\
        kind = "preset"
        scenes = ["{tmp_path / 'tiny_bricks.toml'}"]
        methods = ["pom", "relief"]
        steps = [2, 8]
        truth_spp = 4
        shadow_rays = 4
        """))
    return preset


def run_cli(preset: Path, tmp_path: Path, *extra: str) -> int:
    return cli_main(["run", "--preset", str(preset), "--results", str(tmp_path / "results"),
                     "--report-dir", str(tmp_path / "report"), "--cache-dir",
                     str(tmp_path / "cache"), *extra])


def test_steps_none_means_no_step_count_and_the_default_has_its_own_value():
    # flat has no main step parameter (None); pom's own default (adaptive 8..50) is
    # pom_gl.DEFAULT_STEPS; the results table's steps is empty for both (params tell them
    # apart) and the swept count for the rest
    import pom_gl

    flat = sweep.jobs_for("flat", (2, 8), True, True)
    pom = sweep.jobs_for("pom", (2, 8), True, True)
    assert [(j.steps, j.table_steps, j.params) for j in flat] == [(None, None, ())]
    assert [(j.label, j.steps, j.table_steps) for j in pom] == [
        ("pom 2", 2, 2), ("pom 8", 8, 8), ("pom default", pom_gl.DEFAULT_STEPS, None)]
    assert pom[-1].params == () and dict(pom[0].params) == {"steps": 2, "shadow_steps": 2}
    # relief's default (16) is a count, but one the sweep does not set: its own default too
    assert sweep.jobs_for("relief", (16,), True, False)[-1].steps == 16
    assert sweep.jobs_for("relief", (8,), True, False)[-1].steps == pom_gl.DEFAULT_STEPS


@pytest.mark.slow
def test_tiny_sweep_writes_table_and_report_and_reruns_from_cache(tiny, tmp_path, capsys):
    assert run_cli(tiny, tmp_path) == 0
    out_dir = tmp_path / "results" / "tiny"
    df = pd.read_parquet(out_dir / "results.parquet")
    # pom: steps 2, 8 and its own adaptive default (steps = 0 is not in the list); relief:
    # 2 and 8 (its default, 16, is not swept... and is added as "default")
    assert set(zip(df["method"], df["steps"].astype("float").fillna(-1), strict=True)) == {
        ("pom", 2), ("pom", 8), ("pom", -1), ("relief", 2), ("relief", 8), ("relief", -1)}
    assert list(df.columns) == list(sweep.COLUMNS)
    assert df["uv_err_p95"].notna().all() and df["flip_mean"].notna().all()
    assert (df["mitsuba_variant"] != "").all() and df["gl_renderer"].notna().all()
    # more steps, less error: POM at 8 steps beats POM at 2 on this bricks view
    pom = df[df["method"] == "pom"].set_index("steps")
    assert pom.loc[8, "uv_err_mean"] < pom.loc[2, "uv_err_mean"]
    assert (out_dir / "results.csv").exists() and (out_dir / "floor.csv").exists()
    # the products the report reads, not an image a render: no volume rows, so no strips;
    # the error-kind figures pictures and the normal cost renders (a hard light)
    assert not (out_dir / "images").exists()
    assert {p.name for p in (out_dir / "products").iterdir()} >= {"strip_occlusion.npz",
                                                                   "normal_cost.csv"}
    md = (tmp_path / "report" / "index.md").read_text()
    assert "Steps needed" in md and "figures/error_vs_steps_occlusion.png" in md
    assert (tmp_path / "report" / "index.html").exists()
    # the floor measures the truth against the exact reference, after and before the
    # exact refinement, and the report's floor section shows it
    floor = pd.read_csv(out_dir / "floor.csv")
    assert (floor["truth_hit_uv_max"] < 1e-3).all() and floor["mesh_hit_uv_max"].notna().all()
    assert "The truth against the exact surface" in md
    for fig in ("error_vs_steps_occlusion", "error_vs_steps_silhouette", "error_vs_steps_shadow",
                "error_vs_cost", "error_vs_elevation"):
        assert (tmp_path / "report" / "figures" / f"{fig}.png").stat().st_size > 1000

    # a rerun with nothing changed renders nothing and computes no truth
    first = capsys.readouterr().out
    assert "renders done: 6" in first
    assert run_cli(tiny, tmp_path, "--no-report") == 0
    second = capsys.readouterr().out
    assert "renders done: 0, rows from cache: 6, truths computed: 0" in second
    run = json.loads((out_dir / "run.json").read_text())
    assert run["renders_done"] == 0 and run["rows_from_cache"] == 6
    again = pd.read_parquet(out_dir / "results.parquet")
    pd.testing.assert_frame_equal(df, again)


@pytest.mark.slow
def test_a_new_report_figure_is_one_section_module_plus_one_list_entry(tiny, tmp_path,
                                                                        monkeypatch):
    # docs/architecture.md, "Adding things": a section's write(doc, report) reads the
    # Report context's tables, draws its figure through style.savefig, and is one more
    # entry of build.SECTIONS; nothing else changes
    import matplotlib.pyplot as plt

    from study.report import build
    from study.report.document import Doc, Report, step_methods
    from study.report.style import savefig

    def write(doc: Doc, report: Report) -> None:
        doc.h(2, "Fetches per method")
        means = report.df.groupby("method")["fetches_mean"].mean()
        fig, ax = plt.subplots()
        ax.bar(list(means.index), means.to_numpy())
        path = report.figures / "fetches_per_method.png"
        savefig(fig, path)
        doc.figure(report.rel(path), "Mean fetches per pixel per method.", report.command)
        doc.p(f"Methods with steps: {', '.join(step_methods(report.df))}.")

    monkeypatch.setattr(build, "SECTIONS", (*build.SECTIONS, write))
    assert run_cli(tiny, tmp_path) == 0
    md = (tmp_path / "report" / "index.md").read_text()
    # numbered after the last of the page's own sections (Reproduction)
    assert md.index("Reproduction") < md.index("## 7 Fetches per method")
    assert "figures/fetches_per_method.png" in md and "Methods with steps: pom, relief." in md
    assert "Made by `pom-study report --preset tiny`" in md
    assert ("<h2 id='7-fetches-per-method'>7 Fetches per method</h2>"
            in (tmp_path / "report" / "index.html").read_text())
    assert (tmp_path / "report" / "figures" / "fetches_per_method.png").stat().st_size > 1000


@pytest.mark.slow
def test_interrupted_sweep_resumes_to_the_same_table(tiny, tmp_path):
    preset = load_preset(tiny)
    plan = sweep.build_plan(preset)

    class Stop(Exception):
        pass

    def stop_after_3(n: int) -> None:
        if n == 3:
            raise Stop

    cache = Cache(tmp_path / "cache_a")
    with pytest.raises(Stop):
        sweep.run_plan(plan, cache, tmp_path / "a", progress=False, on_row=stop_after_3)
    resumed_rows, stats = sweep.run_plan(plan, Cache(tmp_path / "cache_a"), tmp_path / "a",
                                         progress=False)
    assert stats.renders == 3 and stats.rows_cached == 3  # only the missing half rendered
    fresh_rows, _ = sweep.run_plan(plan, Cache(tmp_path / "cache_b"), tmp_path / "b",
                                   progress=False)
    resumed = sweep.to_frame(resumed_rows).drop(columns=TIMING)
    fresh = sweep.to_frame(fresh_rows).drop(columns=TIMING)
    pd.testing.assert_frame_equal(resumed, fresh)
    assert set(METRIC_COLUMNS) - set(TIMING) <= set(resumed.columns)


def test_dry_run_prints_plan_without_rendering(tiny, tmp_path, capsys):
    assert run_cli(tiny, tmp_path, "--dry-run") == 0
    out = capsys.readouterr().out
    assert "1 settings, 6 renders" in out and "0 of 6 rows cached" in out
    assert not (tmp_path / "results").exists()


def test_unknown_method_is_named(tiny, tmp_path, capsys):
    assert run_cli(tiny, tmp_path, "--methods", "pomm", "--dry-run") == 2  # an option's value
    assert "unknown method 'pomm'" in capsys.readouterr().err


@pytest.mark.slow
def test_dask_local_cluster_gives_the_same_table(tmp_path):
    # Two settings (two views), so both workers get a task; each worker process opens its
    # own GL context and Mitsuba scene. The table must equal the in-process one.
    (tmp_path / "two_views.toml").write_text(textwrap.dedent("""\
        depth_scale = 0.08
        [heightfield]
        generator = "sine"
        resolution = 32
        [exercises]
        shadows = true
        [[views]]
        name = "a"
        elevation = 50
        width = 48
        height = 48
        [[views]]
        name = "b"
        elevation = 25
        azimuth = 120
        width = 48
        height = 48
        [[lights]]
        name = "sun"
        elevation = 40
        """))
    preset_path = tmp_path / "p.toml"
    preset_path.write_text(textwrap.dedent(f"""\
        kind = "preset"
        scenes = ["{tmp_path / 'two_views.toml'}"]
        methods = ["pom", "steep"]
        steps = [4, 16]
        """))
    plan = sweep.build_plan(load_preset(preset_path))
    local, _ = sweep.run_plan(plan, Cache(tmp_path / "c1"), tmp_path / "r1", progress=False,
                              write_images=False)
    cache = Cache(tmp_path / "c2")
    distributed, stats = sweep.run_plan(plan, cache, tmp_path / "r2", progress=False,
                                        write_images=False, workers=2)
    assert stats.renders == len(local) and cache.misses["row"] == len(local)
    pd.testing.assert_frame_equal(sweep.to_frame(local).drop(columns=TIMING),
                                  sweep.to_frame(distributed).drop(columns=TIMING))


@pytest.fixture()
def tiny_curved(tmp_path: Path) -> Path:
    """A patch scene and a tiled cylinder with a periodic map in one preset."""
    (tmp_path / "tiny_patch.toml").write_text(textwrap.dedent("""\
        depth_scale = 0.08
        [heightfield]
        generator = "sine"
        resolution = 16
        [exercises]
        shadows = false
        [[views]]
        name = "oblique"
        elevation = 40
        width = 48
        height = 48
        """))
    (tmp_path / "tiny_cylinder.toml").write_text(textwrap.dedent("""\
        depth_scale = 0.04
        [surface]
        kind = "cylinder"
        tiling = [2, 1]
        [heightfield]
        generator = "sine"
        resolution = 16
        [heightfield.params]
        frequency = 2
        crossed = true
        [exercises]
        shadows = false
        [[views]]
        name = "seam"
        elevation = 15
        azimuth = 0
        width = 64
        height = 64
        """))
    preset = tmp_path / "tinyc.toml"
    preset.write_text(textwrap.dedent(f"""\
        kind = "preset"
        scenes = ["{tmp_path / 'tiny_patch.toml'}", "{tmp_path / 'tiny_cylinder.toml'}"]
        methods = ["pom"]
        steps = [8]
        adaptive = false
        curved_methods = ["pom", "quadtree"]
        curved_steps = [4, 16]
        """))
    return preset


@pytest.mark.slow
def test_curved_scenes_sweep_into_the_same_table_with_angles_and_report(
        tiny_curved, tmp_path, capsys):
    # The patch scene runs pom 8 only; the cylinder runs the curved list at its steps (pom,
    # quadtree, which walks from tile to tile), plus pom_curved (always on curved scenes,
    # never on the patch).
    assert run_cli(tiny_curved, tmp_path) == 0
    out_dir = tmp_path / "results" / "tinyc"
    df = pd.read_parquet(out_dir / "results.parquet")
    assert list(df.columns) == list(sweep.COLUMNS)
    got = set(zip(df["scene"], df["surface"], df["method"], df["steps"], strict=True))
    assert got == {("tiny_patch", "patch", "pom", 8), ("tiny_cylinder", "cylinder", "pom", 4),
                   ("tiny_cylinder", "cylinder", "pom", 16),
                   ("tiny_cylinder", "cylinder", "pom_curved", 4),
                   ("tiny_cylinder", "cylinder", "pom_curved", 16),
                   ("tiny_cylinder", "cylinder", "quadtree", 4),
                   ("tiny_cylinder", "cylinder", "quadtree", 16)}
    curved = df[df["surface"] == "cylinder"]
    assert curved["uv_err_world_mean"].notna().all() and curved["uv_err_world_p95"].notna().all()
    assert df.loc[df["surface"] == "patch", "uv_err_world_mean"].isna().all()
    # the seam faces the eye: no band of holes along it (a few at the rims at most)
    assert (curved["sil_hole_px"] <= 8).all(), curved["sil_hole_px"].tolist()
    angles = pd.read_parquet(out_dir / "angles.parquet")
    assert list(angles.columns) == list(sweep.ANGLE_COLUMNS)
    assert len(angles) == 6 * 6 and (out_dir / "angles.csv").exists()  # 6 renders x 6 bins
    # every truth pixel in one bin, every hole too; the flat patch beside each bin
    for _, g in angles.groupby(["method", "steps"]):
        row = curved[(curved["method"] == g["method"].iloc[0])
                     & (curved["steps"] == g["steps"].iloc[0])].iloc[0]
        assert g["hole_px"].sum() == row["sil_hole_px"]
        assert g["flat_uv_err_mean"].notna().all()
    md = (tmp_path / "report" / "index.md").read_text()
    assert re.search(r"^## \d+ Curved surfaces$", md, re.M) and "flat-tangent-plane assumption" in md
    for fig in ("curved_silhouette_vs_angle", "curved_parallax_vs_angle"):
        assert f"figures/{fig}.png" in md
        assert (tmp_path / "report" / "figures" / f"{fig}.png").stat().st_size > 1000
    # a warm rerun renders nothing, and writes the same tables
    assert run_cli(tiny_curved, tmp_path, "--no-report") == 0
    assert "renders done: 0, rows from cache: 7, truths computed: 0" in capsys.readouterr().out
    pd.testing.assert_frame_equal(angles, pd.read_parquet(out_dir / "angles.parquet"))


def test_render_and_truth_verbs_draw_a_curved_scene_as_its_surface(tmp_path, monkeypatch):
    # `pom-study render` and `truth` on the shipped sphere: both draw the sphere (the truth
    # traces its displaced mesh, not the patch), so their coverage masks agree up to the
    # outline's relief (a ring one or two pixels wide: well under 10% of the disc)
    from study.core.buffers import load

    monkeypatch.setenv("POM_STUDY_CACHE", str(tmp_path / "cache"))
    for verb, extra in (("render", ["--method", "pom", "--param", "steps=16"]),
                        ("truth", ["--spp", "1"])):
        assert cli_main([verb, "sphere", "--view", "seam", "--out", str(tmp_path / verb),
                         "--cache-dir", str(tmp_path / "cache"), *extra]) == 0
    pom, meta = load(tmp_path / "render" / "pom.exr")
    truth, tmeta = load(tmp_path / "truth" / "truth.exr")
    assert meta["surface"] == "sphere" and tmeta["mesh"]["surface"] == "sphere"
    covered = int(truth["coverage"].sum())
    assert covered > 2000  # 96 px, a sphere of radius about 34 px
    assert int((pom["coverage"] != truth["coverage"]).sum()) < 0.1 * covered


def test_the_bench_and_other_verbs_take_patch_scenes_only():
    # the quick preset holds curved scenes; select_scenes leaves them to the sweep (the
    # bench's fetch ratios are the patch's)
    from study.experiments.bench import bench_settings

    preset = load_preset("quick")
    assert any(s.surface.sweep_only for s in sweep.select_scenes(preset, curved=True))
    settings = bench_settings(preset, None, 32)
    assert settings and not any(s.scene.surface.sweep_only for s in settings)
    with pytest.raises(ValueError, match="cylinder: a curved surface"):
        sweep.select_scenes(preset, ["cylinder"])


def test_any_scene_file_runs_with_a_presets_settings(tmp_path: Path, monkeypatch) -> None:
    # `run --scenes FILE.toml`: a scene outside the preset, with the preset's view grid
    # (quick: elevations 90, 45, 20 at 96 px) and map size (128), beside a preset scene
    from study.core.scene import load_preset
    from study.experiments.sweep import select_scenes

    (tmp_path / "mine.toml").write_text(
        'name = "mine"\ndepth_scale = 0.05\n[heightfield]\ngenerator = "sine"\n'
        "resolution = 16\n[exercises]\nshadows = false\n[[views]]\nname = \"v\"\nelevation = 60\n")
    monkeypatch.chdir(tmp_path)
    chosen = select_scenes(load_preset("quick"), ["bricks", "mine.toml"])
    assert [s.name for s in chosen] == ["bricks", "mine"]
    mine = chosen[1]
    assert [v.elevation for v in mine.views] == [90, 45, 20]
    assert {(v.width, v.height) for v in mine.views} == {(96, 96)}
    assert mine.heightfield.resolution == 128


def test_a_presets_scene_paths_are_relative_to_the_preset(tmp_path: Path, monkeypatch) -> None:
    from study.core.scene import load_preset

    (tmp_path / "scenes").mkdir()
    (tmp_path / "scenes" / "s.toml").write_text(
        'depth_scale = 0.05\n[heightfield]\ngenerator = "sine"\nresolution = 16\n'
        '[exercises]\nshadows = false\n[[views]]\nname = "v"\nelevation = 60\n')
    (tmp_path / "presets").mkdir()
    (tmp_path / "presets" / "p.toml").write_text(
        'kind = "preset"\nscenes = ["../scenes/s.toml", "bricks"]\nmethods = ["pom"]\n')
    monkeypatch.chdir(tmp_path / "scenes")  # any other folder: the paths do not move
    preset = load_preset(tmp_path / "presets" / "p.toml")
    assert [s.name for s in preset.load_scenes()] == ["s", "bricks"]


def test_error_strip_has_the_pixels_matplotlib_writes_for_its_float_panels(tiny, tmp_path):
    """The strip is quantized panel by panel, the UV error and the silhouette through
    tables of their colors; the pixels must be those of ``matplotlib.image.imsave`` of the
    float strip (truth | method | magma of UV error / 4 texels | silhouette colors), which
    is what the strips were before."""
    import io

    import matplotlib.image
    import numpy as np
    import PIL.Image

    from study.core import buffers, drive, metrics
    from study.core.scene import load_scene

    scene = load_scene(tmp_path / "tiny_bricks.toml")
    setting = drive.settings_of(scene, truth_spp=4, shadow_rays=4)[0]
    cache = Cache(tmp_path / "cache")
    truth = drive.truth_of(setting, cache)
    shape = drive.depth_map(scene, cache).shape
    for steps in (1, 4):  # a coarse march: UV errors over the whole magma range
        bufs, _ = drive.render_pom(setting, "pom", {"steps": steps}, cache)
        exposure = buffers.exposure(truth.buffers)
        errs = metrics.error_images(truth.buffers, bufs, shape)
        assert errs["uv_err"].max() > 0.2
        floats = np.concatenate([
            buffers.picture(truth.buffers, exposure=exposure),
            buffers.picture(bufs, exposure=exposure),
            matplotlib.colormaps["magma"](np.clip(errs["uv_err"] / 4.0, 0, 1))[..., :3],
            metrics.SILHOUETTE_COLORS[errs["silhouette"].astype(int)]], axis=1)
        png = io.BytesIO()
        matplotlib.image.imsave(png, floats, format="png")
        expected = np.asarray(PIL.Image.open(png).convert("RGBA"))
        strip = sweep.error_strip(truth.buffers, bufs, shape)
        assert strip.dtype == np.uint8 and strip.shape == expected.shape
        np.testing.assert_array_equal(strip, expected)
        shared = sweep.error_strip(truth.buffers, bufs, shape,
                                   sweep.truth_picture_of(truth.buffers))
        np.testing.assert_array_equal(shared, expected)
        written = buffers.save_png(tmp_path / f"s{steps}.png", strip)
        np.testing.assert_array_equal(np.asarray(PIL.Image.open(written)), expected)


def test_the_strips_uv_error_panel_has_the_float_strips_colors_for_every_value():
    """matplotlib's uint8 magma table gives every UV error of the panel's range (the
    boundaries k / 256 of 4 texels and their float32 neighbours included) the pixel that
    quantizing its float colors (the strips before) gave."""
    import matplotlib
    import numpy as np

    from study.core import buffers

    k = np.arange(257, dtype=np.float32) / np.float32(256)
    x = np.concatenate([np.linspace(-0.5, 1.5, 200001, dtype=np.float32), k,
                        np.nextafter(k, np.float32(-1)), np.nextafter(k, np.float32(2))])
    uv_err = (x * np.float32(4))[None, :]  # (1, N) texels
    floats = matplotlib.colormaps["magma"](np.clip(uv_err / 4.0, 0, 1))[..., :3]
    np.testing.assert_array_equal(products.uv_error_panel(uv_err), buffers.rgba8(floats))


def test_report_numbers_are_never_printed_in_exponent_form_above_one():
    """Large counts and seconds print as integers (a table cell "2.36e+03 holes" read as
    2.36 in review); small values keep three significant digits."""
    from study.report.document import fmt

    assert fmt(2357.3) == "2357" and fmt(1668.8) == "1669" and fmt(-1234.5) == "-1234"
    assert fmt(123.456) == "123" and fmt(0.000156) == "0.000156" and fmt(1.15e-05) == "1.15e-05"
    assert fmt(None) == "n/a" and fmt(float("nan")) == "n/a" and fmt(0) == "0"
    assert fmt(float("inf")) == "inf"
