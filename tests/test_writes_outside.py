"""Where pom-study writes (issue 30, items 3 and 4), beyond the bad-input table.

``tests/test_bad_inputs.py`` (``writes_cases``) holds the refusals as command lines; these
are the cases that are not one refused command: the cache's default folder under odd
environments, reruns into the same folder, a symlinked output folder, the write-time guard
and the dependencies' own caches (docs/stability.md, What pom-study promises).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from tiny_scenes import SINE_16

from study.cli import main as cli_main
from study.core import cache as cache_mod
from study.core import paths
from study.core.cache import CacheError, write_text_atomic

REPO = Path(__file__).resolve().parents[1]


def _installed(monkeypatch: pytest.MonkeyPatch, **env: str) -> None:
    monkeypatch.setattr(cache_mod, "in_checkout", lambda: False)
    for k in ("POM_STUDY_CACHE", "XDG_CACHE_HOME", "HOME"):
        monkeypatch.delenv(k, raising=False)
    for k, v in env.items():
        monkeypatch.setenv(k, v)


def test_a_relative_xdg_cache_home_is_ignored(tmp_path, monkeypatch) -> None:
    # the XDG base directory spec: a relative path is invalid and must be ignored, so the
    # cache falls back to $HOME/.cache (it was once rel/cache/pom-study under the cwd)
    _installed(monkeypatch, XDG_CACHE_HOME="rel/cache", HOME=str(tmp_path))
    assert cache_mod.default_root() == tmp_path / ".cache" / "pom-study"
    _installed(monkeypatch, XDG_CACHE_HOME=str(tmp_path / "xdg"), HOME=str(tmp_path))
    assert cache_mod.default_root() == tmp_path / "xdg" / "pom-study"


@pytest.mark.parametrize("home", ["", "relative/home"])
def test_no_usable_home_is_refused_not_slash_cache(tmp_path, monkeypatch, home: str) -> None:
    # HOME="" once made the cache /.cache/pom-study
    _installed(monkeypatch, HOME=home)
    with pytest.raises(CacheError, match="no cache folder.*--cache-dir"):
        cache_mod.default_root()
    monkeypatch.setenv("POM_STUDY_CACHE", str(tmp_path / "c"))  # the way out it names
    assert cache_mod.default_root() == tmp_path / "c"


def test_check_update_writes_a_baseline_outside_the_package(tmp_path, monkeypatch) -> None:
    from study.gates import check

    _installed(monkeypatch)
    with pytest.raises(ValueError, match="inside the installed package"):
        check.refuse_installed_baseline(check.DEFAULT_BASELINE)
    check.refuse_installed_baseline(tmp_path / "check.json")  # an explicit file outside: ok
    monkeypatch.setattr(cache_mod, "in_checkout", lambda: True)
    check.refuse_installed_baseline(check.DEFAULT_BASELINE)  # a checkout updates its own


def _render(scene: Path, out: Path, cache: Path) -> int:
    return cli_main(["render", str(scene), "--out", str(out), "--cache-dir", str(cache)])


def test_a_rerun_replaces_its_own_products_and_nothing_else(tmp_path, capsys) -> None:
    scene = tmp_path / "s.toml"
    scene.write_text(SINE_16)
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine\n")  # a user's file beside the products
    assert _render(scene, out, tmp_path / "cache") == 0
    assert _render(scene, out, tmp_path / "cache") == 0, capsys.readouterr().err
    listed = paths._manifest_names(out)
    assert listed == {"pom.exr", "pom.json", "depth.npy", "pom.png"}
    assert (out / "notes.txt").read_text() == "mine\n"


def test_an_output_folder_linked_to_the_scene_folder_is_refused(tmp_path, capsys) -> None:
    # the map is scenes/depth.npy; --out link, a symlink to scenes/, would write
    # link/depth.npy: the same file after symlinks
    scenes = tmp_path / "scenes"
    scenes.mkdir()
    np.save(scenes / "depth.npy", np.full((4, 4), 0.5, np.float32))
    (scenes / "s.toml").write_text(SINE_16.replace('generator = "sine"', 'file = "depth.npy"'))
    (tmp_path / "link").symlink_to(scenes)
    before = (scenes / "depth.npy").read_bytes()
    code = _render(scenes / "s.toml", tmp_path / "link", tmp_path / "cache")
    err = capsys.readouterr().err
    assert code == 1 and "would replace" in err and "a file this command reads" in err, err
    assert (scenes / "depth.npy").read_bytes() == before
    assert sorted(p.name for p in scenes.iterdir()) == ["depth.npy", "s.toml"]


def test_the_write_guard_holds_where_no_verb_checked(tmp_path) -> None:
    # the up-front checks name a verb's fixed files; every product also passes the guard
    # in atomic_path, so a file named after a scene or a view cannot replace an input
    mine = tmp_path / "a.txt"
    mine.write_text("input\n")
    paths.forget_inputs()
    paths.reading(mine)
    try:
        with pytest.raises(paths.OutputError, match="a file this command reads"):
            write_text_atomic(mine, "product\n")
    finally:
        paths.forget_inputs()
    with pytest.raises(paths.OutputError, match="did not write"):
        write_text_atomic(mine, "product\n")  # not an input now, but still not ours
    assert mine.read_text() == "input\n"
    write_text_atomic(tmp_path / "b.txt", "product\n")
    write_text_atomic(tmp_path / "b.txt", "again\n")  # its own product: replaced
    assert paths._manifest_names(tmp_path) == {"b.txt"}


def test_the_dependencies_caches_follow_their_variables(tmp_path) -> None:
    # docs/stability.md: drjit keeps compiled kernels in ~/.drjit and matplotlib its font
    # cache in ~/.cache/matplotlib (and makes ~/.config/matplotlib); DRJIT_CACHE_DIR and
    # MPLCONFIGDIR move them, and pom-study passes its environment to its subprocesses
    # (the Mitsuba variant probe), so with both set a truth and a figure leave HOME empty
    home = tmp_path / "home"
    home.mkdir()
    (tmp_path / "s.toml").write_text(SINE_16)
    env = {k: v for k, v in os.environ.items()
           if k not in ("MPLCONFIGDIR", "DRJIT_CACHE_DIR", "XDG_CACHE_HOME", "XDG_CONFIG_HOME")}
    env.update(HOME=str(home), DRJIT_CACHE_DIR=str(tmp_path / "drjit"),
               MPLCONFIGDIR=str(tmp_path / "mpl"), PYTHONPATH=str(REPO))
    code = ("import sys; from study.cli import main; "
            "sys.exit(main(['truth', 's.toml', '--out', 'out', '--cache-dir', 'cache']))")
    run = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    fig = ("import matplotlib; matplotlib.use('Agg'); import matplotlib.pyplot as plt; "
           "f = plt.figure(); plt.text(0, 0, 'x'); f.savefig('f.png')")
    run = subprocess.run([sys.executable, "-c", fig], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert list(home.iterdir()) == []
    assert any((tmp_path / "mpl").iterdir())


def test_a_product_is_listed_before_it_is_renamed_into_place(tmp_path, monkeypatch) -> None:
    # a run killed between the rename and the manifest once left a product it could not
    # prove it wrote, and the resumed run refused it (test_a_run_killed_mid_sweep_... failed
    # about one run in two): the name is now listed first
    out = tmp_path / "out"
    real_replace = os.replace
    seen = []

    def replace(src, dst):  # os.replace: the product's rename and the manifest's own
        if Path(dst).name == "a.txt":
            seen.append(Path(dst).name in paths._manifest_names(Path(dst).parent))
        return real_replace(src, dst)

    monkeypatch.setattr(cache_mod.os, "replace", replace)
    write_text_atomic(out / "a.txt", "one\n")
    assert seen == [True]
    write_text_atomic(out / "a.txt", "two\n")  # a rerun replaces its own product
    assert (out / "a.txt").read_text() == "two\n"


def test_a_failed_write_takes_its_manifest_entry_back(tmp_path, monkeypatch) -> None:
    out = tmp_path / "out"

    real_replace = os.replace

    def full_disk(src, dst):
        if Path(dst).name == "a.txt":
            raise OSError(28, "No space left on device")
        return real_replace(src, dst)

    monkeypatch.setattr(cache_mod.os, "replace", full_disk)
    with pytest.raises(CacheError, match="No space left"):
        write_text_atomic(out / "a.txt", "one\n")
    assert not out.exists()  # no file, no manifest, no folder it made
