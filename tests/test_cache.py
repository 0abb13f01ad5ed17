"""The content-keyed cache: keys move with inputs and code, writes are atomic, reads are
checked, and `cache clear` deletes only what the cache can prove is its own."""

from __future__ import annotations

import errno
import io
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from tiny_scenes import SINE_16, tiny_bricks

from study.cli import main as cli_main
from study.core import cache as cache_mod
from study.core import drive, variant
from study.core.cache import (
    CHECKSUM,
    MARKER,
    Cache,
    CacheError,
    arrays_digest,
    atomic_path,
    content_key,
)
from study.core.scene import load_scene
from study.experiments import sweep

REPO = Path(__file__).resolve().parent.parent


def test_key_changes_with_inputs_and_sources_only(tmp_path) -> None:
    src = tmp_path / "maker.py"
    src.write_text("x = 1\n")
    inputs = {"res": 64, "seed": 1, "depth": np.zeros((4, 4), np.float32)}
    k1 = content_key("mesh", inputs, [src])
    # the same inputs in another order, recomputed: the same key
    assert content_key("mesh", dict(reversed(list(inputs.items()))), [src]) == k1
    # an input changes: a new key
    assert content_key("mesh", {**inputs, "seed": 2}, [src]) != k1
    assert content_key("mesh", {**inputs, "depth": np.ones((4, 4), np.float32)}, [src]) != k1
    # a source file changes: a new key; restored: the old key
    src.write_text("x = 2\n")
    k2 = content_key("mesh", inputs, [src])
    assert k2 != k1
    src.write_text("x = 1\n")
    os.utime(src, ns=(1, 1))  # a new mtime must not matter, only bytes
    assert content_key("mesh", inputs, [src]) == k1
    # another kind: another key
    assert content_key("truth", inputs, [src]) != k1


def test_arrays_roundtrip_and_hits(tmp_path) -> None:
    cache = Cache(tmp_path)
    calls = []

    def compute():
        calls.append(1)
        return {"a": np.arange(5, dtype=np.float32)}

    a = cache.arrays("thing", {"n": 5}, [], compute)
    b = cache.arrays("thing", {"n": 5}, [], compute)
    assert len(calls) == 1 and np.array_equal(a["a"], b["a"])
    assert cache.hits["thing"] == 1 and cache.misses["thing"] == 1
    assert cache.info()["thing"]["entries"] == 1
    assert cache.clear().removed == 1 and cache.info() == {}


def test_corrupt_entry_is_rebuilt(tmp_path) -> None:
    cache = Cache(tmp_path)
    key = cache.key("thing", {"n": 1}, [])
    cache.save_arrays("thing", key, {"a": np.ones(3)})
    cache.path("thing", key, "npz").write_bytes(b"garbage")
    assert cache.load_arrays("thing", key) is None
    assert not cache.path("thing", key, "npz").exists()


def test_no_cache_stores_nothing(tmp_path) -> None:
    cache = Cache(tmp_path, enabled=False)
    cache.arrays("thing", {}, [], lambda: {"a": np.ones(1)})
    cache.arrays("thing", {}, [], lambda: {"a": np.ones(1)})
    assert cache.misses["thing"] == 2 and not tmp_path.joinpath("thing").exists()


def test_atomic_write_leaves_nothing_on_failure(tmp_path) -> None:
    target = tmp_path / "out.bin"
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_bytes(b"half")
        raise RuntimeError("killed mid-write")
    assert list(tmp_path.iterdir()) == []


def test_unwritable_cache_is_a_clear_error(tmp_path) -> None:
    if os.geteuid() == 0:
        # root ignores permission bits; a file where the folder must be fails the same way
        blocker = tmp_path / "ro"
        blocker.write_text("")
        cache = Cache(blocker)
    else:
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        cache = Cache(ro)
    with pytest.raises(CacheError, match="cannot write"):
        cache.save_arrays("thing", "ab" * 16, {"a": np.ones(1)})


# -- clear deletes only its own entries -----------------------------------------------------


def _decoy(tmp_path: Path) -> Path:
    decoy = tmp_path / "decoy"
    (decoy / "x").mkdir(parents=True)
    (decoy / "x" / "ch1.tex").write_text("thesis\n")
    return decoy


def test_clear_refuses_a_folder_it_did_not_make(tmp_path, capsys) -> None:
    decoy = _decoy(tmp_path)
    assert cli_main(["cache", "clear", "--cache-dir", str(decoy)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("pom-study: error: refusing to clear")
    assert str(decoy) in err and MARKER in err and "x/ch1.tex" in err
    assert (decoy / "x" / "ch1.tex").read_text() == "thesis\n"
    # nor will a run write its products into it
    with pytest.raises(CacheError, match="not a pom-study cache"):
        Cache(decoy).save_json("row", "ab" * 16, {})
    assert sorted(p.name for p in decoy.rglob("*")) == ["ch1.tex", "x"]


def test_clear_refuses_the_decoy_through_a_real_process(tmp_path) -> None:
    decoy = _decoy(tmp_path)
    proc = subprocess.run([sys.executable, "-m", "study.cli", "cache", "clear", "--cache-dir",
                           str(decoy)], capture_output=True, text=True, timeout=120, cwd=REPO)
    assert proc.returncode == 1 and "Traceback" not in proc.stderr
    assert proc.stderr.count("\n") == 1 and "refusing to clear" in proc.stderr
    assert (decoy / "x" / "ch1.tex").read_text() == "thesis\n"


def test_clear_keeps_what_is_not_an_entry_and_says_so(tmp_path, capsys) -> None:
    root = tmp_path / "c"
    cache = Cache(root)
    cache.arrays("thing", {"n": 1}, [], lambda: {"a": np.ones(2)})
    cache.json("row", {"n": 1}, [], lambda: {"x": 1})
    cache.close()
    assert json.loads((root / MARKER).read_text())["what"] == "pom-study cache"
    (root / "notes.txt").write_text("mine\n")
    (root / "row" / "mine.json").write_text("{}")
    assert cli_main(["cache", "clear", "--cache-dir", str(root)]) == 0
    out = capsys.readouterr().out
    assert "removed 2 files" in out and "kept 2 files that are not cache entries" in out
    left = sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file())
    assert left == [MARKER, "notes.txt", "row/mine.json"]
    assert not (root / "thing").exists()


def test_an_unmarked_cache_of_entries_only_is_adopted(tmp_path) -> None:
    # a cache of this project from before the marker: every file matches the scheme
    root = tmp_path / "old"
    cache = Cache(root)
    cache.arrays("thing", {"n": 1}, [], lambda: {"a": np.ones(2)})
    cache.close()
    (root / MARKER).unlink()
    (root / "variant_probe.json").write_text("{}")  # the old probe's file
    done = Cache(root).clear()
    assert done.removed == 2 and not done.kept and (root / MARKER).exists()


@pytest.mark.parametrize("value", ["", "  "])
def test_an_empty_cache_variable_means_unset(value: str) -> None:
    code = "from study.core import cache; print(cache.DEFAULT_ROOT, cache.Cache().root)"
    env = dict(os.environ, POM_STUDY_CACHE=value)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, timeout=60, cwd=REPO).stdout.split()
    assert out == [str(REPO / ".cache")] * 2


@pytest.mark.parametrize("verb", ["info", "clear"])
def test_info_and_clear_on_a_file_are_one_line(tmp_path, capsys, verb: str) -> None:
    f = tmp_path / "f.txt"
    f.write_text("not a folder\n")
    assert cli_main(["cache", verb, "--cache-dir", str(f)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(f) in err and "is a file" in err
    assert f.read_text() == "not a folder\n"


def test_clear_while_a_run_holds_the_cache_is_refused(tmp_path, capsys) -> None:
    root = tmp_path / "c"
    running = Cache(root)  # as a run does: it holds a shared lock once it used the cache
    running.json("row", {"n": 1}, [], lambda: {"x": 1})
    assert cli_main(["cache", "clear", "--cache-dir", str(root)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is using it" in err and str(root) in err
    assert running.load_json("row", running.key("row", {"n": 1}, [])) == {"x": 1}
    running.close()
    assert cli_main(["cache", "clear", "--cache-dir", str(root)]) == 0
    assert not (root / "row").exists()


def test_clear_on_a_read_only_cache_is_one_line(tmp_path, capsys, monkeypatch) -> None:
    root = tmp_path / "c"
    with Cache(root) as c:
        c.json("row", {"n": 1}, [], lambda: {"x": 1})

    def read_only(path, *a, **k):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(path))

    monkeypatch.setattr(os, "unlink", read_only)
    assert cli_main(["cache", "clear", "--cache-dir", str(root)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot clear" in err and "Read-only file system" in err


def test_stray_temporaries_are_removed_when_no_run_holds_the_cache(tmp_path) -> None:
    root = tmp_path / "c"
    first = Cache(root)
    key = first.key("row", {"n": 1}, [])
    first.json("row", {"n": 1}, [], lambda: {"x": 1})
    stray = root / "row" / key[:2] / f".{key}.json.k1ll3d_9.tmp"  # a kill -9 mid-write
    stray.write_text('{"half')
    theirs = root / ".notes.tmp"  # not a name the cache makes
    theirs.write_text("mine\n")
    second = Cache(root)
    assert second.load_json("row", key) == {"x": 1}
    assert stray.exists()  # `first` still holds the cache: the file may be its write
    second.close()
    first.close()
    third = Cache(root)
    assert third.load_json("row", key) == {"x": 1}
    assert not stray.exists() and theirs.exists()


def test_a_marker_being_written_by_another_process_is_left_alone(tmp_path) -> None:
    # Two processes open a new cache folder at once (the dask workers): the second may take
    # the lock while the first is still writing its marker, before the first locks. The
    # marker's temporary must survive the second's sweep of stray temporaries (it once
    # did not, and the first process failed with "cannot write .pom-study-cache").
    root = tmp_path / "c"
    Cache(root).json("row", {"n": 1}, [], lambda: {"x": 1})
    in_flight = root / f".{cache_mod.MARKER}.w0rk3r.tmp"
    in_flight.write_text("{}")
    opened = Cache(root)
    assert opened.load_json("row", opened.key("row", {"n": 1}, [])) == {"x": 1}
    assert in_flight.exists()
    opened.close()
    assert Cache(root).clear().removed >= 1 and not in_flight.exists()  # clear removes it


# -- a parsed-but-wrong entry is a miss ------------------------------------------------------


def _row() -> dict:
    cols = sweep.IDENTITY_COLUMNS + sweep.metrics.METRIC_COLUMNS + sweep.PROVENANCE_COLUMNS
    row = {c: 0.25 for c in cols}
    row.update(scene="s", view="v", method="pom", params="{}", light=None, surface="patch",
               entry="quad")
    return row


@pytest.mark.parametrize("corrupt", ["{}", "[1, 2]", "digit", "envelope_of_empty"])
def test_a_wrong_row_entry_is_recomputed(tmp_path, corrupt: str) -> None:
    cache = Cache(tmp_path / "c")
    calls = []

    def compute():
        calls.append(1)
        return _row()

    fresh = cache.json("row", {"n": 1}, [], compute, validate=sweep.check_row)
    path = cache.path("row", cache.key("row", {"n": 1}, []), "json")
    text = path.read_text()
    if corrupt == "digit":
        assert '"uv_err_mean": 0.25' in text
        path.write_text(text.replace('"uv_err_mean": 0.25', '"uv_err_mean": 0.35'))
    elif corrupt == "envelope_of_empty":  # a sound checksum around a value that is no row
        env = json.loads(text)
        env.update(value={}, sha256=cache_mod.json_digest({}))
        path.write_text(json.dumps(env))
    else:
        path.write_text(corrupt)
    again = cache.json("row", {"n": 1}, [], compute, validate=sweep.check_row)
    assert len(calls) == 2 and again == fresh
    assert cache.json("row", {"n": 1}, [], compute, validate=sweep.check_row) == fresh
    assert len(calls) == 2  # the rewritten entry is sound and used


SCENE = SINE_16


def _npz(arrays: dict) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


@pytest.mark.parametrize("corrupt", ["no_array", "truncated", "digit", "no_checksum"])
def test_a_wrong_heightfield_entry_is_recomputed(tmp_path, corrupt: str) -> None:
    (tmp_path / "s.toml").write_text(SCENE)
    scene = load_scene(tmp_path / "s.toml")
    keep = [Cache(tmp_path / "c")]  # each lookup on its own Cache (drive memoizes per cache)
    fresh = drive.depth_map(scene, keep[0])
    (path,) = (tmp_path / "c" / "heightfield").rglob("*.npz")
    if corrupt == "no_array":  # a sound checksum, but not the array the kind stores
        other = {"something": np.ones(3, np.float32)}
        path.write_bytes(_npz({**other, CHECKSUM: np.array(arrays_digest(other))}))
    elif corrupt == "truncated":
        path.write_bytes(path.read_bytes()[:300])
    else:
        with np.load(path) as z:
            arrays = {k: z[k] for k in z.files}
        if corrupt == "digit":
            arrays["heightfield"] = arrays["heightfield"].copy()
            arrays["heightfield"][3, 4] += 0.001
        else:
            del arrays[CHECKSUM]
        path.write_bytes(_npz(arrays))
    keep.append(Cache(tmp_path / "c"))
    again = drive.depth_map(scene, keep[1])
    assert keep[1].misses["heightfield"] == 1 and keep[1].hits["heightfield"] == 0
    np.testing.assert_array_equal(again, fresh)
    keep.append(Cache(tmp_path / "c"))
    np.testing.assert_array_equal(drive.depth_map(scene, keep[2]), fresh)
    assert keep[2].hits["heightfield"] == 1


def _tiny(tmp: Path) -> Path:
    tiny_bricks(tmp / "tiny.toml", size=32)
    preset = tmp / "tiny_cache.toml"
    preset.write_text(textwrap.dedent(f"""\
        kind = "preset"
        scenes = ["{tmp / 'tiny.toml'}"]
        methods = ["pom"]
        steps = [4, 8, 16]
        adaptive = false
        truth_spp = 2
        shadow_rays = 2
        """))
    return preset


def _run(preset: Path, cache: Path, results: Path) -> str:
    proc = subprocess.run(
        [sys.executable, "-m", "study.cli", "run", "--preset", str(preset), "--results",
         str(results), "--cache-dir", str(cache), "--no-report"],
        capture_output=True, text=True, timeout=600, cwd=preset.parent,
        env=dict(os.environ, PYTHONPATH=str(REPO)))  # this tree's code, from another folder
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr
    return proc.stdout


@pytest.mark.slow
def test_a_run_over_corrupt_rows_recomputes_them_to_the_same_table(tmp_path) -> None:
    preset = _tiny(tmp_path)
    cache, results = tmp_path / "cache", tmp_path / "results"
    _run(preset, cache, results)
    table = results / "tiny_cache" / "results.csv"
    first = pd.read_csv(table).drop(columns=["wall_ms", "gpu_ms", "git_commit"])
    rows = sorted((cache / "row").rglob("*.json"))
    assert len(rows) == 3
    rows[0].write_text("{}")
    rows[1].write_text("[1, 2]")
    text = rows[2].read_text()
    digit = text.index('"uv_err_mean": ') + len('"uv_err_mean": ') + 3
    rows[2].write_text(text[:digit] + str((int(text[digit]) + 1) % 10) + text[digit + 1:])
    # the group's rows stored whole are served first: corrupt, they fall back to the rows
    (group,) = sorted((cache / "group_rows").rglob("*.json"))
    group.write_text(group.read_text().replace('"uv_err_mean": ', '"uv_err_mean": 1', 1))
    out = _run(preset, cache, results)
    assert "renders done: 3, rows from cache: 0" in out
    again = pd.read_csv(table).drop(columns=["wall_ms", "gpu_ms", "git_commit"])
    pd.testing.assert_frame_equal(first, again)
    assert "renders done: 0, rows from cache: 3" in _run(preset, cache, results)
    assert not (tmp_path / ".cache").exists()  # the variant probe went to --cache-dir
    assert list((cache / "variant").rglob("*.json"))


# -- the variant probe's result lives in the chosen cache ------------------------------------


def test_the_variant_probe_is_kept_in_the_chosen_cache_only(tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(variant, "llvm_candidates", lambda: [])
    monkeypatch.setattr(variant, "_cuda_present", lambda: False)
    monkeypatch.delenv("POM_STUDY_VARIANT", raising=False)
    monkeypatch.setattr(cache_mod, "DEFAULT_ROOT", tmp_path / "default")
    monkeypatch.chdir(tmp_path)
    chosen = Cache(tmp_path / "chosen")
    assert variant.select_variant(cache=chosen).name == "scalar_rgb"
    assert len(list((tmp_path / "chosen" / "variant").rglob("*.json"))) == 1
    assert variant.select_variant(cache=Cache(enabled=False)).name == "scalar_rgb"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["chosen"]  # no ./.cache, no default
    # a second process reads it back (probing nothing): the cached reason says so
    assert variant.select_variant(cache=chosen).reason.startswith("fallback")


def test_an_image_edited_in_place_is_a_new_input(tmp_path) -> None:
    # A scene's heightfield file is keyed by its bytes, not its path: after the file is
    # overwritten (same path, same size) the depth map and every row are new, not a cached
    # old one's (the rows' keys once held the path only).
    from study.core import drive
    from study.core.scene import load_scene

    scene_file = tmp_path / "s.toml"
    scene_file.write_text(SINE_16.replace('generator = "sine"', 'file = "h.npy"'))
    cache = Cache(tmp_path / "c")
    maps, rows = [], []
    for fill in (0.25, 0.75):
        np.save(tmp_path / "h.npy", np.linspace(0, fill, 256, dtype=np.float32).reshape(16, 16))
        scene = load_scene(scene_file)
        maps.append(drive.depth_map(scene, cache))
        setting = drive.Setting(scene, scene.views[0], None)
        job = sweep.Job("pom", (("steps", 8),), 8, "pom 8")
        rows.append(sweep.row_key(cache, setting, job))
    assert maps[0].max() == pytest.approx(0.25) and maps[1].max() == pytest.approx(0.75)
    assert rows[0] != rows[1]
