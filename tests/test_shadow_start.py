"""Where the light march starts (shadow.glsl, shadow_exact.glsl): on the surface at the
visible point's UV, D(uv), whatever depth the method returns. Checked with real moderngl
renders against the exact shadow ray cast from each render's own visible point
(drive.shadow_own_disagree), so no Mitsuba truth is needed: the light march's own error.

The grade suites are lit from the side away from the camera (views at azimuth 30, the light
at 210), as the study's scenes mostly are: the walls the camera sees face away from the
light and are dark whatever the march does, so a march that starts below the surface
(acne) is hidden there. Lit from the camera's side those walls face the light, and acne
shows.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from study.core import drive
from study.core.cache import Cache
from study.core.paths import SCENES_DIR
from study.core.scene import Light, load_scene

BUILTINS = ("pom", "relief", "contact", "secant", "steep", "quadtree", "relaxed_cone")
ACNE = Path(__file__).parent / "defects" / "shadow_acne.glsl"


@pytest.fixture(scope="module")
def front_lit(tmp_path_factory):
    """The grade suite's bricks (128^2, grooves at depth 1) at 64 px, its moderate and
    grazing views (azimuth 30), lit from the camera's side: elevation 30, azimuth 30."""
    scene = load_scene(SCENES_DIR / "suites" / "grade_bricks.toml")
    views = tuple(replace(v, width=64, height=64) for v in scene.views
                  if v.name in ("moderate", "grazing"))
    scene = replace(scene, views=views, lights=(Light("front", 30.0, 30.0),))
    cache = Cache(tmp_path_factory.mktemp("cache"))
    return cache, scene, drive.settings_of(scene, truth_spp=4, shadow_rays=4, mesh_refine=2)


def own(cache, scene, setting, method) -> dict:
    bufs, _ = drive.render_pom(setting, method, {}, cache)
    return drive.shadow_own_disagree(drive.depth_map(scene, cache), scene.depth_scale,
                                     setting.light.direction(), bufs)


@pytest.mark.usefixtures("gl_ctx")
def test_front_light_gives_the_builtins_no_false_shadow(front_lit):
    # The march starts at D(uv), so a view march's point a layer below the wall (steep's, a
    # short pom's) does not shadow itself. Measured: no false-shadow pixel for any
    # built-in on either view (own_acne 0.00%; own at most 0.19%, 1 of 523 px missed by
    # contact, secant and relaxed_cone at grazing); the mutant below breaks the bound, 0.2%
    # of the pixels facing the light, 300 times over.
    cache, scene, settings = front_lit
    for setting in settings:
        for method in BUILTINS:
            o = own(cache, scene, setting, method)
            assert o["own_px"] > 500, (setting.label(), method, o)
            assert o["own_acne"] <= 0.002, (setting.label(), method, o)
            assert o["own"] <= 0.005, (setting.label(), method, o)


@pytest.mark.usefixtures("gl_ctx")
def test_front_light_shows_a_march_that_starts_below_the_surface(front_lit):
    # tests/defects/shadow_acne.glsl starts its light march at the view march's first
    # sample under the surface, as the built-in march did before it started at D(uv): lit
    # from the camera's side the walls it lands on face the light and shadow themselves.
    # Measured: own_acne 58.8% (moderate) and 66.3% (grazing) of the facing pixels; the
    # bound is 1%.
    cache, scene, settings = front_lit
    for setting in settings:
        assert own(cache, scene, setting, ACNE)["own_acne"] > 0.01, setting.label()


@pytest.mark.usefixtures("gl_ctx")
def test_a_point_returned_at_depth_0_is_marched_from_the_surface(front_lit, tmp_path):
    # A method that returns its entry point at depth 0 (plain texturing) with the built-in
    # march, seen from above: its shadows must be the surface's at its own UV. shadow.glsl
    # used to return lit for depth 0 without a fetch: measured own 27.5% (every shadow
    # missed) and 11.0% of the covered pixels dark (only those facing away); it now reads
    # D(uv) and marches from there: own 0.52% (9 of 1724 px, points on the grooves' walls
    # that this perspective's entry points land on) and 35.0% dark.
    cache, scene, _ = front_lit
    top = replace(scene, views=tuple(replace(v, name="top", elevation=90.0, azimuth=0.0)
                                     for v in scene.views[:1]),
                  lights=(Light("low", 25.0, 210.0),))
    setting = drive.settings_of(top, truth_spp=4, shadow_rays=4, mesh_refine=2)[0]
    entry = tmp_path / "entry_point.glsl"
    entry.write_text(
        '// Plain texturing with the built-in light march.\n#include "shadow.glsl"\n'
        "vec3 parallax(vec2 uv, vec3 viewTS, float depthScale) { return vec3(uv, 0.0); }\n"
        "float shadow(vec2 uv, float depth, vec3 lightTS, float depthScale) {\n"
        "    return shadowMarch(uv, depth, lightTS, depthScale);\n}\n")
    bufs, _ = drive.render_pom(setting, entry, {}, cache)
    o = drive.shadow_own_disagree(drive.depth_map(scene, cache), scene.depth_scale,
                                  setting.light.direction(), bufs)
    dark = (bufs["visibility"][bufs["coverage"]] < 0.5).mean()
    assert dark > 0.2, dark  # the grooves' cast shadows are found
    assert o["own"] <= 0.01, o
