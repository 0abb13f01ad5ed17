"""The content-keyed cache: keys move with inputs and code, writes are atomic."""

from __future__ import annotations

import os

import numpy as np
import pytest

from study.cache import Cache, CacheError, atomic_path, content_key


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
    assert cache.clear() == 1 and cache.info() == {}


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
