"""The wheel ships what a checkout has: every package, and the top-level scenes/ folder as the
package data ``study.scenes`` (pyproject.toml names each package, since scenes/ lives outside
``study/``). ``tools/wheel_smoke.sh`` builds and installs the wheel and runs it; this test is
its fast half, reading the configuration against the tree."""

from __future__ import annotations

import fnmatch
import tomllib
from pathlib import Path

from setuptools import find_namespace_packages

from study.core import paths

ROOT = Path(__file__).resolve().parent.parent
CONFIG = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
MAPPED = {"study.scenes": "scenes", "study.scenes.suites": "scenes/suites"}


def test_every_package_of_the_tree_is_in_pyproject():
    found = set(find_namespace_packages(str(ROOT), include=["study*", "pom_gl*"])) | set(MAPPED)
    listed = set(CONFIG["packages"])
    assert listed == found, (f"left out of pyproject.toml's packages: {sorted(found - listed)}; "
                             f"listed but not in the tree: {sorted(listed - found)}")
    assert CONFIG["package-dir"] == MAPPED


def test_every_scene_file_is_package_data():
    shipped = []
    for package, folder in MAPPED.items():
        for pattern in CONFIG["package-data"][package]:
            shipped += [p for p in (ROOT / folder).iterdir()
                        if p.is_file() and fnmatch.fnmatch(p.name, pattern)]
    scene_files = [p for p in (ROOT / "scenes").rglob("*") if p.is_file()]
    assert scene_files and sorted(shipped) == sorted(scene_files)


def test_the_scenes_are_at_the_top_of_a_checkout():
    # the one home of the scenes' folder; in a checkout it is scenes/ beside study/
    assert paths.SCENES_DIR == ROOT / "scenes"
    assert (paths.SCENES_DIR / "quick.toml").is_file()
    assert (paths.SCENES_DIR / "suites" / "check_bricks.toml").is_file()
    assert not (ROOT / "study" / "data" / "scenes").exists()
