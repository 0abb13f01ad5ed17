"""The volume mode of the patch renderer (issue 15): rays that enter the height volume's box
through a side (``Renderer.render(volume=True)``, docs/methods.md, Side entry).

The flat quad only sees rays that cross the reference plane inside the patch; a ray that
enters the box through a side and meets the relief from above is a hole of the flat mode
and covered in the truth. These tests render small images with real moderngl and Mitsuba.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from patch_views import TWIN_SEARCHES, patch_view

import pom_gl
from pom_gl import reference as ref
from study.core import truth
from study.core.camera import Camera

pytestmark = pytest.mark.usefixtures("gl_ctx")

DS = 0.1
SIZE = 64
SIDE_METHODS = ("steep", "pom", "relief", "secant", "contact", "quadtree", "relaxed_cone")


@pytest.fixture(scope="module")
def renderer(gl_context):
    return pom_gl.Renderer(gl_context)


def deep_base_map(n: int = 32) -> np.ndarray:
    """A floor at depth 0.8 with a block rising to depth 0.2 in the middle, and a ridge
    (depth 0.1) along part of the +x edge: rays that enter that side under the ridge pass
    under the open surface (no coverage), the others see the floor through the side."""
    d = np.full((n, n), 0.8, np.float32)
    d[n // 3: 2 * n // 3, n // 3: 2 * n // 3] = 0.2
    d[: n // 4, -3:] = 0.1
    return d


def _truth_coverage(depth: np.ndarray, elevation: float, azimuth: float) -> np.ndarray:
    cam = Camera.from_orbit(elevation, azimuth, 2.0, 40.0, SIZE, SIZE)
    return truth.render_truth(depth, cam, None, truth.TruthOptions(
        DS, radiance=False)).buffers["coverage"]


@pytest.mark.parametrize("method,params", [("pom", {"steps": 256}), ("quadtree", {}),
                                           ("relief", {"steps": 64})])
def test_a_side_view_of_a_deep_base_map_sees_the_floor_through_the_side(renderer, method,
                                                                         params):
    # Seen at 6 deg from +x (azimuth 10), most of what the truth covers lies behind the
    # +x side: rays that enter it above the floor and hit the floor or the block's wall.
    # The flat quad misses them all; the volume mode must cover what the truth covers, to
    # a few pixels along the box's edges where rounding decides.
    depth = deep_base_map()
    hf = renderer.heightfield(depth)
    view = patch_view(6.0, 10.0, SIZE, depth_scale=DS)
    gt = _truth_coverage(depth, 6.0, 10.0)
    quad, _ = renderer.render(hf, **view, depth_scale=DS, method=method, params=params)
    vol, stats = renderer.render(hf, **view, depth_scale=DS, method=method, params=params,
                                 volume=True)
    assert stats["entry"] == "volume"
    assert gt.sum() > 250
    holes_quad = int((gt & ~quad["coverage"]).sum())
    assert holes_quad > 0.3 * gt.sum(), holes_quad           # the flat mode's silhouette
    mismatch = int((gt != vol["coverage"]).sum())
    assert mismatch <= 4, mismatch
    through_side = vol["coverage"] & ~quad["coverage"]
    ray_depth = stats["ray_depth"][through_side]
    # the floor (0.8) seen through the side, and the block's wall (0.2 .. 0.8)
    assert (np.abs(ray_depth - 0.8) < 0.01).sum() > 100
    assert ray_depth.min() > 0.0


@pytest.mark.parametrize("method", SIDE_METHODS)
def test_a_ray_entering_a_side_above_the_relief_and_leaving_the_far_side_is_discarded(
        renderer, method):
    # A constant floor at depth c = 0.9 under a volume 0.1 deep (S = 1), seen at 3 deg: a
    # ray descends tan(3 deg) * 1 / 0.1 = 0.52 depth units across the patch, so one that
    # enters the near side above c - 0.52 and crosses the whole patch leaves through the
    # far side with nothing hit. Such rays (found in float64 from the box geometry) must be
    # discarded, in the truth too; the rest of the side rays see the floor.
    c = 0.9
    depth = np.full((16, 16), c, np.float32)
    elevation, azimuth = 3.0, 0.0
    view = patch_view(elevation, azimuth, SIZE, depth_scale=DS)
    uv0, vts, d0, inside = ref.volume_entry_points(view["view"], view["proj"], view["eye"],
                                                   SIZE, SIZE, DS, c)
    delta = vts[..., :2] / vts[..., 2:3] * DS
    # the depth where the ray leaves the patch's footprint: the first side it crosses
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(delta > 0, uv0 / delta, np.where(delta < 0, (uv0 - 1) / delta, np.inf))
    d_leave = t.min(axis=-1)
    leaves = inside & (d0 > 0) & (d_leave < c - 0.02)
    sees = inside & (d0 > 0) & (d_leave > c + 0.02)
    assert leaves.sum() > 50 and sees.sum() > 50, (leaves.sum(), sees.sum())
    vol, _ = renderer.render(renderer.heightfield(depth), **view, depth_scale=DS,
                             method=method, volume=True)
    assert not vol["coverage"][leaves].any()
    assert vol["coverage"][sees].all()
    gt = _truth_coverage(depth, elevation, azimuth)
    assert not gt[leaves].any() and gt[sees].all()


@pytest.mark.parametrize("method,params,refine", TWIN_SEARCHES)
def test_the_numpy_twin_agrees_with_gl_on_side_entry(renderer, method, params, refine):
    # reference.volume_entry_points casts the pixel rays into the box (float64, entry on
    # the side's plane) and reference.march with entry_depth repeats linearSearchFrom's
    # float32 steps; GL takes the entry from the interpolated side position, so UVs agree
    # to rounding and a handful of pixels may flip a comparison.
    rng = np.random.default_rng(3)
    d = rng.random((24, 24))
    pad = np.pad(d, 1, mode="edge")
    d = sum(pad[i:i + 24, j:j + 24] for i in range(3) for j in range(3)) / 9.0
    d = (0.2 + 0.8 * (d - d.min()) / (d.max() - d.min())).astype(np.float32)
    view = patch_view(8.0, 25.0, SIZE, depth_scale=DS)
    vol, _ = renderer.render(renderer.heightfield(d), **view, depth_scale=DS, method=method,
                             params=params, volume=True)
    uv0, vts, d0, inside = ref.volume_entry_points(view["view"], view["proj"], view["eye"],
                                                   SIZE, SIZE, DS, float(d.max()))
    r = ref.march(d, uv0, vts, DS, method, params["steps"], refine, entry_depth=d0)
    want = r["covered"] & inside
    side = want & (d0 > 0)
    assert side.sum() > 150, side.sum()
    assert (want != vol["coverage"]).sum() <= 4
    both = side & vol["coverage"]
    err = np.abs(vol["uv"] - r["uv"]).max(axis=-1)[both]
    assert (err > 1e-4).mean() < 0.02, err.max()
    assert (vol["fetches_view"][both] != r["fetches"][both]).mean() < 0.02


def test_top_face_rays_are_the_flat_quads_exactly(renderer):
    # The volume mode draws the top with the flat program and the sides after it: a pixel
    # the flat quad covers enters through the top (a ray enters a convex box once), so every
    # buffer there must be bit-identical, for every method.
    rng = np.random.default_rng(7)
    d = rng.random((16, 16)).astype(np.float32)
    hf = renderer.heightfield(d)
    view = patch_view(12.0, 40.0, 48, depth_scale=DS)
    for method in pom_gl.list_methods():
        quad, _ = renderer.render(hf, **view, depth_scale=DS, method=method)
        vol, _ = renderer.render(hf, **view, depth_scale=DS, method=method, volume=True)
        top = quad["coverage"]
        for name in quad:
            assert np.array_equal(quad[name][top], vol[name][top]), (method, name)
        assert vol["coverage"].sum() >= top.sum()


def test_a_method_file_of_todays_interface_is_drawn_on_the_top_only(renderer, tmp_path):
    # A method file with the three-argument parallax (written before side entry) still
    # composes and renders; the volume mode draws no sides for it. The same search with the
    # four-argument parallax declares side entry and gets the sides.
    old = tmp_path / "old_pom.glsl"
    old.write_text(
        '#include "march.glsl"\nuniform int steps = 32;\n'
        "vec3 parallax(vec2 uv, vec3 viewTS, float depthScale) {\n"
        "    vec2 delta = rayDelta(viewTS, depthScale);\n"
        "    return rayPoint(uv, delta, segmentIntersection(linearSearch(uv, delta, steps)));\n"
        "}\nfloat shadow(vec2 uv, float depth, vec3 lightTS, float depthScale) { return 1.0; }\n")
    new = tmp_path / "new_pom.glsl"
    new.write_text(old.read_text()
                   .replace("float depthScale) {\n    vec2",
                            "float depthScale, float entryDepth) {\n    vec2")
                   .replace("linearSearch(uv, delta, steps)",
                            "linearSearchFrom(uv, delta, steps, entryDepth)"))
    assert not pom_gl.method_info(old).side_entry
    assert pom_gl.method_info(new).side_entry
    assert all(pom_gl.method_info(m).side_entry for m in SIDE_METHODS)
    depth = deep_base_map(16)
    hf = renderer.heightfield(depth)
    view = patch_view(6.0, 10.0, 48, depth_scale=DS)
    quad, _ = renderer.render(hf, **view, depth_scale=DS, method_file=old)
    vol_old, s_old = renderer.render(hf, **view, depth_scale=DS, method_file=old, volume=True)
    vol_new, s_new = renderer.render(hf, **view, depth_scale=DS, method_file=new, volume=True)
    assert (s_old["entry"], s_new["entry"]) == ("quad", "volume")
    for name in quad:
        assert np.array_equal(quad[name], vol_old[name]), name
    assert vol_new["coverage"].sum() > 2 * quad["coverage"].sum() + 50


def test_volume_mode_refuses_a_curved_surface(renderer):
    # the box is the patch's; a curved base surface has no volume mode (one clear error)
    tri = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    up = np.tile(np.float32([0, 0, 1]), (3, 1))
    along = np.tile(np.float32([1, 0, 0]), (3, 1))
    with pytest.raises(ValueError, match="curved surface has no volume mode"):
        renderer.render_surface(
            renderer.heightfield(np.zeros((4, 4), np.float32)), tri,
            np.array([[0, 1, 2]]), tri[:, :2], up, along, np.ones((3, 2), np.float32),
            **patch_view(30.0, 0.0, 8, depth_scale=DS), depth_scale=DS, depth_unit=1.0,
            volume=True)


# -- the study: the sweep's volume rows and the report's section ---------------------------


def _tiny_volume_preset(tmp_path: Path, volume_methods: str) -> Path:
    from tiny_scenes import tiny_bricks

    scene = tiny_bricks(tmp_path / "tiny_bricks.toml", elevation=12, size=32)
    preset = tmp_path / "tinyvol.toml"
    preset.write_text(
        f'kind = "preset"\nscenes = ["{scene}"]\nmethods = ["pom", "parallax"]\n'
        f"steps = [8]\nadaptive = false\ntruth_spp = 2\nshadow_rays = 2\n"
        f"volume_methods = {volume_methods}\n")
    return preset


def test_the_sweep_runs_the_volume_mode_beside_the_quad_and_the_report_compares_them(
        tmp_path):
    # volume_methods = ["all"]: every swept method that supports side entry (pom, not
    # parallax) again in the volume mode; the rows say which in `entry`, the volume row has
    # fewer holes at 12 deg, and the report's section compares the two from those rows.
    from study.cli import main as cli_main
    from study.core.scene import load_preset
    from study.experiments import sweep

    preset = _tiny_volume_preset(tmp_path, '["all"]')
    plan = sweep.build_plan(load_preset(preset))
    jobs = plan.groups[0][1]
    assert [(j.label, j.entry) for j in jobs] == [
        ("pom 8", "quad"), ("parallax", "quad"), ("pom 8 volume", "volume")]
    assert cli_main(["run", "--preset", str(preset), "--results", str(tmp_path / "results"),
                     "--report-dir", str(tmp_path / "report"), "--cache-dir",
                     str(tmp_path / "cache")]) == 0
    import pandas as pd

    df = pd.read_parquet(tmp_path / "results" / "tinyvol" / "results.parquet")
    pom = df[df["method"] == "pom"].set_index("entry")
    assert sorted(df["entry"]) == ["quad", "quad", "volume"]
    assert pom.loc["volume", "sil_hole_px"] < pom.loc["quad", "sil_hole_px"] / 4
    md = (tmp_path / "report" / "index.md").read_text()
    section = md.split(" Silhouettes with volume entry\n")[1].split("\n## ")[0].split("\n### ")[0]
    assert "| 12 | pom 8 |" in section and "figures/volume_silhouettes.png" in section
    assert "figures/volume_strips.png" in section
    assert (tmp_path / "report" / "figures" / "volume_strips.png").is_file()


def test_volume_methods_naming_a_method_without_side_entry_is_one_clear_line(tmp_path):
    from study.core.scene import load_preset
    from study.experiments import sweep

    preset = _tiny_volume_preset(tmp_path, '["parallax"]')
    with pytest.raises(ValueError, match=r"tinyvol.toml: volume_methods: 'parallax' does "
                                         r"not support side entry.*methods that do: contact"):
        sweep.build_plan(load_preset(preset))
