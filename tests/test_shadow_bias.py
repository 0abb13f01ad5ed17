"""shadow.glsl's light march (a bias of shadow_bias / n depth units, 0 by default): the hard-shadow
disagreement with the truth converges to the measured shadow floor as shadow_steps grows,
and a short march still has no acne. Real GL and Mitsuba on the quick preset's sine scene
(its three view elevations, the sun), at 64 px.
"""

from __future__ import annotations

from dataclasses import replace

import pytest

from study.core import drive
from study.core.cache import Cache
from study.core.scene import load_preset
from study.experiments.sweep import select_scenes


@pytest.fixture(scope="module")
def sine(tmp_path_factory):
    """(setting, truth, floor) per hard-light setting of the quick preset's sine, 64 px."""
    scene = select_scenes(load_preset("quick"), ["sine"])[0]
    scene = replace(scene, views=tuple(replace(v, width=64, height=64) for v in scene.views))
    cache = Cache(tmp_path_factory.mktemp("cache"))
    out = []
    for setting in drive.settings_of(scene, truth_spp=4, shadow_rays=4, mesh_refine=2):
        truth = drive.truth_of(setting, cache)
        floor = drive.reference_floor(setting, cache, truth)["shadow_floor_disagree"]
        out.append((setting, truth, floor))
    return cache, out


def disagree(cache, setting, truth, method: str, n: int, **params) -> float:
    bufs, _ = drive.render_pom(setting, method, {"steps": n, "shadow_steps": n, **params},
                               cache)
    return drive.score(setting, truth, bufs, cache, image=False)["shadow_disagree"]


@pytest.mark.usefixtures("gl_ctx")
@pytest.mark.parametrize("method", ["pom", "relief", "steep"])  # steep: from the surface
def test_hard_shadow_reaches_the_floor_at_256_steps(sine, method):
    # Issue 14's goal: within the floor + 0.5% of the compared pixels. Measured here 0.00,
    # 0.14, 0.00% against floors of 0.21, 0.28, 0.26%. The fixed bias of 0.01 depth units
    # it replaces gave 0.80, 0.93, 0.44%: it hides every blocker grazing the light ray by
    # less than 0.01, at any step count (el90 and el45 fail the bound).
    cache, settings = sine
    for setting, truth, floor in settings:
        d = disagree(cache, setting, truth, method, 256)
        assert d <= floor + 0.005, (setting.label(), d, floor)


@pytest.mark.usefixtures("gl_ctx")
def test_a_short_march_has_no_acne(sine):
    # The light ray starts on the surface at the visible point's UV (shadow.glsl), so a view
    # march of 16 steps, whose point can lie a layer below the surface, needs no bias: with
    # shadow_bias 0 under 1% of the pixels disagree (measured 0.00 to 0.30%). Started at
    # the point itself, without a bias, sine at elevation 20 measured 25% for pom (acne),
    # so the bound is one acne would break.
    cache, settings = sine
    for setting, truth, _ in settings:
        for method in ("pom", "relief"):  # steep's own error is its view march's layers
            d = disagree(cache, setting, truth, method, 16, shadow_bias=0.0)
            assert d < 0.01, (setting.label(), method, d)


@pytest.mark.usefixtures("gl_ctx")
def test_the_default_count_finds_more_of_the_stairs_shadows(tmp_path):
    # Issue 26: 16 fixed light samples stepped over a third of grade_stairs/top's shadows
    # (6.21% of the compared pixels; the walls' shadows are 5.5 texels long per stair and
    # the samples 1.7 texels apart at the bottom). Two per texel crossed, with the search
    # for a crest between them, halved it (3.11%: the rest was the bias band of 0.5 / n,
    # docs/methods.md); from the surface, with no bias, none is left (0.00%), and no
    # false shadow appears.
    from study.core.scene import SCENES_DIR, load_scene

    scene = load_scene(SCENES_DIR / "suites" / "grade_stairs.toml")
    cache = Cache(tmp_path / "cache")
    setting = next(s for s in drive.settings_of(scene, truth_spp=4, shadow_rays=4,
                                                mesh_refine=2) if s.view.name == "top")
    truth = drive.truth_of(setting, cache)

    def measured(params):
        bufs, _ = drive.render_pom(setting, "relief", params, cache)
        m = drive.score(setting, truth, bufs, cache, image=False)
        false = ((bufs["visibility"] < 0.5) & (truth.buffers["visibility"] > 0.5)
                 & bufs["coverage"] & truth.buffers["coverage"]).sum()
        return m["shadow_disagree"], int(false)

    old, _ = measured({"shadow_steps": 16, "shadow_refine_steps": 0, "shadow_bias": 0.5})
    new, false = measured({})
    assert old > 0.05 and new <= 0.005, (old, new)
    assert false == 0, false
