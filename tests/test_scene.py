"""Scene and preset files: every shipped file loads; bad files give the error they must."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest

from study.core.scene import (
    SCENES_DIR,
    SceneError,
    all_scene_files,
    load_preset,
    load_scene,
)

GOOD = """\
depth_scale = 0.08
[heightfield]
generator = "sine"
resolution = 32
[[views]]
name = "v"
elevation = 45
[[lights]]
name = "sun"
elevation = 30
"""


def write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


@pytest.mark.parametrize("path", all_scene_files(), ids=lambda p: p.stem)
def test_every_scene_file_loads(path: Path) -> None:
    scene = load_scene(path)
    assert scene.views, "a scene has at least one view"
    assert 0 < scene.depth_scale <= 1


@pytest.mark.parametrize("name", ["quick", "full"])
def test_presets_load_with_their_scenes(name: str) -> None:
    preset = load_preset(name)
    scenes = preset.load_scenes()
    assert len(scenes) == len(preset.scenes)
    assert all(s.views for s in scenes)
    if name == "full":
        # the full preset: every scene, >= 6 elevations from 90 down to 5 degrees
        shipped = {p.stem for p in all_scene_files()}
        assert set(preset.scenes) == shipped
        els = preset.view_grid.elevations
        assert len(els) >= 6 and max(els) == 90 and min(els) <= 5
        assert len(preset.view_grid.azimuths) >= 2


def test_good_scene_fills_defaults(tmp_path: Path) -> None:
    scene = load_scene(write(tmp_path, GOOD))
    assert scene.name == "s"
    assert scene.patch_size == 1.0
    assert scene.views[0].fov == 40.0 and scene.views[0].width == 128
    assert scene.lights[0].angular_radius == 0.0
    assert scene.exercises.shadows and not scene.exercises.image_metrics


def test_preset_view_grid_replaces_views_and_resizes(tmp_path: Path) -> None:
    write(tmp_path, GOOD, "one.toml")
    preset = write(tmp_path, f"""\
        kind = "preset"
        scenes = ["{tmp_path / 'one.toml'}"]
        methods = ["pom"]
        resolution = 50
        heightfield_resolution = 16
        [view_grid]
        elevations = [90, 30]
        azimuths = [0, 45]
        width = 100
        height = 80
        """, "p.toml")
    (scene,) = load_preset(preset).load_scenes()
    assert [v.name for v in scene.views] == ["el90_az0", "el90_az45", "el30_az0", "el30_az45"]
    assert (scene.views[0].width, scene.views[0].height) == (50, 40)
    assert scene.heightfield.resolution == 16


@pytest.mark.parametrize("line,fragments", [
    ("distance = 1e300", ["view_grid.distance = 1e+300", "[1e-05, 10000]"]),
    ("distance = 1e-6", ["view_grid.distance = 1e-06", "[1e-05, 10000]"]),
    ("fov = 1e-6", ["view_grid.fov = 1e-06", "[1e-05, 179]"]),
])
def test_preset_view_grid_distance_and_fov_have_the_views_ranges(
        tmp_path: Path, line: str, fragments: list[str]) -> None:
    write(tmp_path, GOOD, "one.toml")
    preset = write(tmp_path, f"""\
        kind = "preset"
        scenes = ["{tmp_path / 'one.toml'}"]
        methods = ["pom"]
        [view_grid]
        elevations = [30]
        {line}
        """, "p.toml")
    with pytest.raises(SceneError) as err:
        load_preset(preset)
    msg = str(err.value)
    assert str(preset) in msg and "\n" not in msg, msg
    for frag in fragments:
        assert frag in msg, msg


# Each bad scene: (id, text replacing or extending GOOD, fragments the message must hold).
BAD_SCENES = [
    ("malformed_toml", "depth_scale = = 1\n", ["malformed TOML"]),
    ("misspelled_key", GOOD.replace("depth_scale", "depht_scale"),
     ["unknown key 'depht_scale'", "did you mean 'depth_scale'"]),
    ("unknown_table_key", GOOD.replace("resolution = 32", "resolutoin = 32"),
     ["heightfield", "'resolutoin'", "did you mean 'resolution'"]),
    ("negative_depth_scale", GOOD.replace("0.08", "-0.1"),
     ["depth_scale = -0.1", "a number in (0, 1]"]),
    ("depth_scale_wrong_type", GOOD.replace("0.08", '"deep"'),
     ['depth_scale = "deep"', "a number"]),
    ("elevation_zero", GOOD.replace("elevation = 45", "elevation = 0"),
     ["views[0].elevation = 0", "(0, 90]"]),
    ("elevation_over_90", GOOD.replace("elevation = 45", "elevation = 95"),
     ["views[0].elevation = 95", "(0, 90]"]),
    ("resolution_zero", GOOD.replace("name = \"v\"", "name = \"v\"\nwidth = 0"),
     ["views[0].width = 0", "an integer in [1, 8192]"]),
    ("resolution_float", GOOD.replace("resolution = 32", "resolution = 32.5"),
     ["heightfield.resolution = 32.5", "an integer"]),
    ("no_views", GOOD.split("[[views]]")[0], ["missing required [[views]]"]),
    ("view_without_name", GOOD.replace('name = "v"\n', ""),
     ["views[0]", "missing required key 'name'"]),
    ("no_heightfield", "depth_scale = 0.1\n[[views]]\nname='v'\nelevation=30\n",
     ["missing required table [heightfield]"]),
    ("two_sources", GOOD.replace('generator = "sine"', 'generator = "sine"\ntexture = "brick"'),
     ["exactly one of generator, file, texture", "got generator, texture"]),
    ("unknown_generator", GOOD.replace('"sine"', '"sinus"'),
     ["heightfield.generator = \"sinus\"", "did you mean 'sine'"]),
    ("missing_file", GOOD.replace('generator = "sine"', 'file = "nope.png"'),
     ["heightfield.file", "no such file"]),
    ("unknown_texture", GOOD.replace('generator = "sine"', 'texture = "marble"'),
     ["heightfield.texture = \"marble\"", "brick, gravel, grass"]),
    ("light_radius_negative", GOOD + "angular_radius = -1\n",
     ["lights[0].angular_radius = -1", "[0, 45]"]),
    ("shadows_without_light", GOOD.split("[[lights]]")[0],
     ["exercises.shadows needs at least one [[lights]]"]),
    ("image_without_light", GOOD.split("[[lights]]")[0] + "[exercises]\nshadows = false\n"
     "image_metrics = true\n", ["exercises.image_metrics needs at least one [[lights]]"]),
    ("soft_without_radius", GOOD + "[exercises]\nsoft_shadows = true\n",
     ["soft_shadows needs a light with angular_radius > 0"]),
    ("albedo_out_of_range", GOOD + "[albedo]\nconstant = [0.5, 1.5, 0.2]\n",
     ["albedo.constant = [0.5, 1.5, 0.2]", "in [0, 1]"]),
    ("duplicate_view", GOOD.replace("[[lights]]", '[[views]]\nname = "v"\nelevation = 20\n[[lights]]'),
     ["views[1].name = \"v\"", "duplicate"]),
    ("bool_as_string", GOOD + '[exercises]\nshadows = "yes"\n',
     ['exercises.shadows = "yes"', "true or false"]),
    ("fov_too_wide", GOOD.replace("elevation = 45", "elevation = 45\nfov = 180"),
     ["views[0].fov = 180", "[1e-05, 179]"]),
    ("fov_too_narrow", GOOD.replace("elevation = 45", "elevation = 45\nfov = 1e-6"),
     ["views[0].fov = 1e-06", "[1e-05, 179]"]),
    ("distance_too_close", GOOD.replace("elevation = 45", "elevation = 45\ndistance = 1e-6"),
     ["views[0].distance = 1e-06", "[1e-05, 10000]"]),
    ("distance_too_far", GOOD.replace("elevation = 45", "elevation = 45\ndistance = 2e4"),
     ["views[0].distance = 20000", "[1e-05, 10000]"]),
    # the [surface] table (docs/curved.md)
    ("surface_unknown_kind", GOOD + '[surface]\nkind = "torus"\n',
     ['surface.kind = "torus"', "'patch', 'cylinder', 'sphere'"]),
    ("surface_misspelled_key", GOOD + '[surface]\nkind = "sphere"\nraduis = 2\n',
     ["surface", "unknown key 'raduis'", "did you mean 'radius'"]),
    ("surface_radius_negative", GOOD + '[surface]\nkind = "sphere"\nradius = -1\n',
     ["surface.radius = -1", "a number in (0, 10000]"]),
    ("surface_radius_string", GOOD + '[surface]\nkind = "cylinder"\nradius = "big"\n',
     ['surface.radius = "big"', "a number"]),
    ("surface_tiling_fraction", GOOD + '[surface]\nkind = "cylinder"\ntiling = [1.5, 1]\n',
     ["surface.tiling = [1.5, 1]", "whole number of tiles around u"]),
    ("surface_tiling_length", GOOD + '[surface]\nkind = "cylinder"\ntiling = [2]\n',
     ["surface.tiling = [2]", "a list of 2"]),
    ("surface_tiling_zero", GOOD + '[surface]\nkind = "sphere"\ntiling = [1, 0]\n',
     ["surface.tiling[1] = 0", "(0, 1024]"]),
    ("surface_segments_too_few", GOOD + '[surface]\nkind = "sphere"\nsegments = [2, 8]\n',
     ["surface.segments = [2, 8]", "at least [3, 2] for a sphere"]),
    ("surface_segments_float", GOOD + '[surface]\nkind = "sphere"\nsegments = [8.5, 8]\n',
     ["surface.segments[0] = 8.5", "an integer"]),
    ("surface_sphere_height", GOOD + '[surface]\nkind = "sphere"\nheight = 2\n',
     ["surface.height = 2", "only a cylinder has a height"]),
    ("surface_patch_radius", GOOD + '[surface]\nradius = 2\n',
     ["surface.radius = 2", "a patch takes no surface parameters"]),
    ("surface_tiled_image", GOOD + '[exercises]\nimage_metrics = true\n[surface]\n'
     'kind = "cylinder"\ntiling = [2, 1]\n',
     ["exercises.image_metrics = true", "expected false on a tiled surface"]),
]


@pytest.mark.parametrize("text,fragments", [(t, f) for _, t, f in BAD_SCENES],
                         ids=[i for i, _, _ in BAD_SCENES])
def test_bad_scene_gives_clear_error(tmp_path: Path, text: str, fragments: list[str]) -> None:
    path = write(tmp_path, text)
    with pytest.raises(SceneError) as err:
        load_scene(path)
    msg = str(err.value)
    assert str(path) in msg, msg
    for frag in fragments:
        assert frag in msg, f"{frag!r} not in {msg!r}"


def test_bad_generator_param_names_key(tmp_path: Path) -> None:
    path = write(tmp_path, GOOD + "")
    text = GOOD.replace("resolution = 32", "resolution = 32\n[heightfield.params]\nfrequncy = 3")
    path.write_text(text)
    with pytest.raises(SceneError) as err:
        load_scene(path)
    assert "frequncy" in str(err.value) and str(path) in str(err.value)


def test_unknown_scene_name_suggests() -> None:
    with pytest.raises(SceneError, match="did you mean 'bricks'"):
        load_scene("brickz")


def test_curved_scene_orbits_its_center_in_units_of_its_size(tmp_path: Path) -> None:
    # distance counts bounding-sphere diameters: a sphere of radius 1.5 is 3 across, so
    # distance 2 puts the eye 6 from its center, at elevation 30 over the equator (z = 0)
    import math

    scene = load_scene(write(tmp_path, GOOD.replace("elevation = 45", "elevation = 30\n"
                                                    "distance = 2") +
                             '[surface]\nkind = "sphere"\nradius = 1.5\ntiling = [2, 1]\n'))
    assert scene.surface.kind == "sphere" and scene.surface.tiling == (2.0, 1.0)
    assert scene.surface.segments_for((32, 16)) == (64, 64)  # 2 quads per texel
    eye = np.asarray(scene.views[0].camera(scene.view_size).eye)
    assert np.linalg.norm(eye) == pytest.approx(6.0)
    assert math.degrees(math.asin(eye[2] / 6.0)) == pytest.approx(30.0)
    assert load_scene(write(tmp_path, GOOD, "p.toml")).surface.kind == "patch"


def test_a_preset_view_grid_keeps_a_curved_scenes_views_at_its_image_size() -> None:
    # the grid's elevations are above the patch plane; a curved scene keeps its own views
    # (their angles to the surface span 0 to 90 deg anyway), rendered at the grid's size
    for name, size in (("quick", 96), ("full", 256)):
        for scene in load_preset(name).load_scenes():
            if not scene.surface.takes_view_grid:
                own = load_scene(scene.name).views
                assert [v.name for v in scene.views] == [v.name for v in own]
                assert all((v.width, v.height) == (size, size) for v in scene.views)


def test_preset_is_not_a_scene() -> None:
    with pytest.raises(SceneError, match="is a preset"):
        load_scene(SCENES_DIR / "quick.toml")
