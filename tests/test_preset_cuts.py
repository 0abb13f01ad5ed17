"""A preset's lists cut to what the report reads: the rows that remain are the same rows.

The full preset sweeps the volume mode and the curved scenes only at the step counts their
report sections show (docs/scaling.md). A render's row depends on its setting, method,
parameters and entry, never on which other renders the preset lists, so a cut run's rows
are the uncut run's rows, value for value; here both run from a fresh cache each."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pandas as pd

from study.core.cache import Cache
from study.core.scene import load_preset
from study.experiments import sweep

# the columns a rerun may change: frame times and where the row was made
VOLATILE = ["wall_ms", "gpu_ms", *sweep.PROVENANCE_COLUMNS]
IDENTITY = ["scene", "view", "light", "method", "entry", "steps"]


def _scenes(folder: Path) -> list[Path]:
    (folder / "patch.toml").write_text(textwrap.dedent("""\
        depth_scale = 0.08
        [heightfield]
        generator = "bricks"
        resolution = 16
        seed = 1
        [exercises]
        shadows = true
        [[views]]
        name = "low"
        elevation = 20
        azimuth = 30
        width = 40
        height = 40
        [[lights]]
        name = "sun"
        elevation = 40
        azimuth = 200
        """))
    (folder / "cyl.toml").write_text(textwrap.dedent("""\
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
        width = 40
        height = 40
        """))
    return [folder / "patch.toml", folder / "cyl.toml"]


def _preset(folder: Path, scenes: list[Path], volume_steps: list[int],
            curved_steps: list[int]) -> Path:
    path = folder / f"p_{len(volume_steps)}.toml"
    path.write_text(textwrap.dedent(f"""\
        kind = "preset"
        scenes = [{', '.join(f'"{s}"' for s in scenes)}]
        methods = ["pom"]
        steps = [4, 8]
        adaptive = false
        truth_spp = 2
        shadow_rays = 2
        curved_methods = ["pom"]
        curved_steps = {curved_steps}
        volume_methods = ["pom"]
        volume_steps = {volume_steps}
        """))
    return path


def _rows(preset: Path, tmp_path: Path, name: str) -> pd.DataFrame:
    plan = sweep.build_plan(load_preset(preset))
    rows, _ = sweep.run_plan(plan, Cache(tmp_path / f"cache_{name}"), tmp_path / name,
                             progress=False, write_images=False)
    df = sweep.to_frame(rows).drop(columns=VOLATILE)
    return df.set_index(IDENTITY).sort_index()


def test_a_cut_preset_keeps_the_uncut_runs_rows_value_for_value(tmp_path):
    scenes = _scenes(tmp_path)
    uncut = _rows(_preset(tmp_path, scenes, [4, 8], [4, 8]), tmp_path, "uncut")
    cut = _rows(_preset(tmp_path, scenes, [8], [8]), tmp_path, "cut")
    # what was cut: the volume mode's and the curved scene's 4 steps (pom and pom_curved)
    gone = uncut.index.difference(cut.index)
    assert sorted((m, e, int(s)) for _, _, _, m, e, s in gone) == [
        ("pom", "quad", 4), ("pom", "volume", 4), ("pom_curved", "quad", 4)]
    assert cut.index.isin(uncut.index).all()
    assert len(cut) == len(uncut) - 3
    pd.testing.assert_frame_equal(cut, uncut.loc[cut.index])


def test_volume_default_counts_render_a_count_only_for_the_methods_it_is_the_default_of(
        tmp_path):
    # relief's own default is 16 steps, pom's is its adaptive count: with 16 among the
    # volume_default_counts relief's default is its "relief 16 volume" row, as when 16 is in
    # volume_steps, and pom renders no 16-step volume row (nothing reads it) but its default
    scenes = _scenes(tmp_path)
    path = tmp_path / "defaults.toml"

    def plan(extra: str) -> list[str]:
        path.write_text(textwrap.dedent(f"""\
            kind = "preset"
            scenes = ["{scenes[0]}"]
            methods = ["pom", "relief"]
            steps = [4]
            volume_methods = ["pom", "relief"]
            """) + extra)
        return [j.label for _, jobs in sweep.build_plan(load_preset(path)).groups
                for j in jobs if j.entry == "volume"]

    listed = plan("volume_steps = [16, 256]\n")
    cut = plan("volume_steps = [256]\nvolume_default_counts = [16]\n")
    assert sorted(listed) == ["pom 16 volume", "pom 256 volume", "pom default volume",
                              "relief 16 volume", "relief 256 volume"]
    assert sorted(cut) == ["pom 256 volume", "pom default volume", "relief 16 volume",
                           "relief 256 volume"]
    # without the key relief's default is a render of its own, a row of another name
    assert "relief default volume" in plan("volume_steps = [256]\n")
