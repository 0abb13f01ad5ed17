"""Products on demand (study/experiments/products.py): the images and extra tables the
report reads are made after the table, for what its sections name, and nothing else."""

from __future__ import annotations

import re
import textwrap
from pathlib import Path

import pandas as pd
import pytest

from study.cli import main as cli_main
from tests.tiny_scenes import tiny_bricks

TIMING = ["wall_ms", "gpu_ms", "git_commit"]
# figures that draw the wall frame time (noisy, never equal between two runs)
TIMED_FIGURES = {"error_vs_cost.png"}


@pytest.fixture()
def tiny_volume(tmp_path: Path) -> Path:
    tiny_bricks(tmp_path / "tiny_bricks.toml", size=64, image=True)
    preset = tmp_path / "tinyvol.toml"
    preset.write_text(textwrap.dedent(f"""\
        kind = "preset"
        scenes = ["{tmp_path / 'tiny_bricks.toml'}"]
        methods = ["pom"]
        steps = [2, 8]
        truth_spp = 4
        shadow_rays = 4
        volume_methods = ["pom"]
        volume_steps = [8]
        """))
    return preset


def _run(preset: Path, root: Path, *extra: str) -> int:
    return cli_main(["run", "--preset", str(preset), "--results", str(root / "results"),
                     "--report-dir", str(root / "report"), "--cache-dir", str(root / "cache"),
                     *extra])


def _pngs(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*.png"))}


@pytest.mark.slow
def test_a_run_without_every_strip_gives_the_same_table_and_the_same_report(
        tiny_volume, tmp_path, capsys):
    # A: every computed render's strip written beside its row (--images, as every run did
    # before); B: only what the report's sections name, made after the table. Separate
    # caches: B renders everything itself.
    assert _run(tiny_volume, tmp_path / "a", "--images") == 0
    assert _run(tiny_volume, tmp_path / "b") == 0
    out = capsys.readouterr().out
    ra, rb = (tmp_path / k / "results" / "tinyvol" for k in ("a", "b"))
    ta, tb = (pd.read_parquet(r / "results.parquet").drop(columns=TIMING) for r in (ra, rb))
    pd.testing.assert_frame_equal(ta, tb, check_exact=True)
    # A wrote a strip per render (pom 2, 8, default; pom 8 volume and default volume);
    # B only the volume section's two, byte for byte A's
    strips_a, strips_b = _pngs(ra / "images"), _pngs(rb / "images")
    assert len(strips_a) == len(ta) == 5
    assert sorted(strips_b) == ["tiny_bricks/oblique__sun/pom_8.png",
                                "tiny_bricks/oblique__sun/pom_8_volume.png"]
    assert all(strips_b[k] == strips_a[k] for k in strips_b)
    # the report: the same figures, byte for byte (but the wall time's), the same findings
    fa, fb = (_pngs(tmp_path / k / "report" / "figures") for k in ("a", "b"))
    assert sorted(fa) == sorted(fb)
    assert {"volume_strips.png", "strip_occlusion.png", "strip_shadow.png"} <= set(fa)
    assert {k for k in fa if fa[k] != fb[k]} <= TIMED_FIGURES
    md_a, md_b = ((tmp_path / k / "report" / "index.md").read_text() for k in ("a", "b"))
    normal = re.compile(r"\*\*What a method's own normal costs\*\*.*")
    assert normal.search(md_a) and normal.search(md_a).group() == normal.search(md_b).group()
    assert "products the report reads: 0 from cache, 6 made" in out  # 2 + 3 + 1


@pytest.mark.slow
def test_a_warm_rerun_serves_the_products_and_writes_none(tiny_volume, tmp_path, capsys):
    assert _run(tiny_volume, tmp_path) == 0
    made = {p: p.stat().st_mtime_ns for p in (tmp_path / "results").rglob("*")
            if p.is_file() and not p.name.startswith(".")
            and ("products" in p.parts or "images" in p.parts)}
    assert len(made) == 6
    capsys.readouterr()
    assert _run(tiny_volume, tmp_path) == 0
    assert "products the report reads: 6 from cache, 0 made" in capsys.readouterr().out
    assert {p: p.stat().st_mtime_ns for p in made} == made
    # `pom-study report` alone makes what is missing, for the run's plan: a deleted file
    # from the cache, one the cache lost too rendered again
    import shutil

    strip = next(p for p in made if p.name == "strip_occlusion.npz")
    made_bytes = strip.read_bytes()
    strip.unlink()
    shutil.rmtree(tmp_path / "cache" / "product_rows")
    assert cli_main(["report", "--preset", str(tiny_volume), "--results",
                     str(tmp_path / "results"), "--report-dir", str(tmp_path / "report"),
                     "--cache-dir", str(tmp_path / "cache")]) == 0
    assert "5 from cache, 1 made" in capsys.readouterr().out
    assert strip.read_bytes() == made_bytes


def test_the_report_renders_nothing_itself():
    # the sections read the products the run made; no report module draws or traces
    root = Path(__file__).resolve().parent.parent / "study" / "report"
    calls = re.compile(r"\b(render_pom|truth_of|draw_on|render_truth|renderer)\(")
    found = [f"{p.relative_to(root)}: {m.group()}" for p in sorted(root.rglob("*.py"))
             for m in calls.finditer(p.read_text())]
    assert found == []
