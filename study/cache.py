"""The one cache of pom-study: content-keyed products, atomic writes.

Every expensive product (heightfield, mesh, truth buffers, POM buffers, metrics row) is
stored under ``<root>/<kind>/<key[:2]>/<key>.<ext>``, where ``key`` hashes the product's
canonical inputs together with the code that makes it: the package version and the bytes
of the source files involved (shaders included). Change an input or a source file and the
key changes; change nothing and a rerun recomputes nothing.

Writes go to a temporary file in the same folder and are renamed into place, so a killed
run never leaves a half-written entry. A file that fails to load is treated as a miss,
deleted and rebuilt.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import math
import os
import shutil
import tempfile
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np

from study import __version__

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_ROOT = Path(os.environ.get("POM_STUDY_CACHE", REPO_ROOT / ".cache"))


class CacheError(RuntimeError):
    """The cache folder cannot be written (permissions, disk full, ...)."""


def _canonical(value: Any) -> Any:
    """A JSON-able, order-independent form of ``value`` for hashing."""
    if is_dataclass(value) and not isinstance(value, type):
        return {"__dataclass__": type(value).__name__, **_canonical(asdict(value))}
    if isinstance(value, dict):
        return {str(k): _canonical(v) for k, v in sorted(value.items(), key=lambda kv: str(kv[0]))}
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    if isinstance(value, np.ndarray):
        arr = np.ascontiguousarray(value)
        return {
            "__ndarray__": hashlib.sha256(arr.tobytes()).hexdigest(),
            "dtype": str(arr.dtype),
            "shape": list(arr.shape),
        }
    if isinstance(value, np.generic):
        return _canonical(value.item())
    if isinstance(value, float):
        if math.isnan(value) or math.isinf(value):
            return repr(value)
        return float(repr(value))
    if isinstance(value, Path):
        return str(value)
    if value is None or isinstance(value, (bool, int, str)):
        return value
    raise TypeError(f"cannot hash a {type(value).__name__} into a cache key: {value!r}")


def hash_inputs(inputs: Any) -> str:
    """sha256 of the canonical JSON of ``inputs``."""
    text = json.dumps(_canonical(inputs), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def source_files(*paths: str | Path) -> list[Path]:
    """Expand repo-relative files and folders (``*.py``, ``*.glsl``) into a sorted list."""
    out: list[Path] = []
    for p in paths:
        path = Path(p)
        if not path.is_absolute():
            path = REPO_ROOT / path
        if path.is_dir():
            out.extend(sorted(q for q in path.rglob("*") if q.suffix in (".py", ".glsl")))
        elif path.exists():
            out.append(path)
        else:
            raise FileNotFoundError(f"cache key source {path} does not exist")
    return out


_FILE_HASHES: dict[tuple[str, int, int], str] = {}


def code_hash(paths: Iterable[str | Path]) -> str:
    """Hash of the package version and the bytes of the given source files/folders."""
    h = hashlib.sha256(f"pom-study {__version__}".encode())
    for f in source_files(*paths):
        st = f.stat()
        memo = (str(f), st.st_size, st.st_mtime_ns)
        digest = _FILE_HASHES.get(memo)
        if digest is None:
            digest = hashlib.sha256(f.read_bytes()).hexdigest()
            _FILE_HASHES[memo] = digest
        rel = f.relative_to(REPO_ROOT) if f.is_relative_to(REPO_ROOT) else f
        h.update(f"{rel}:{digest}\n".encode())
    return h.hexdigest()


def content_key(kind: str, inputs: Any, sources: Iterable[str | Path]) -> str:
    """The content key of a product: its kind, canonical inputs and code."""
    return hashlib.sha256(
        f"{kind}\n{hash_inputs(inputs)}\n{code_hash(sources)}".encode()
    ).hexdigest()[:32]


_UMASK = os.umask(0)
os.umask(_UMASK)


@contextlib.contextmanager
def atomic_path(path: Path):
    """Yield a temporary path beside ``path``; rename it into place on success.

    On any error the temporary file is removed and nothing is left at ``path``.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        os.close(fd)
    except OSError as exc:
        raise CacheError(f"cannot write to {path.parent}: {exc.strerror or exc}") from exc
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; products are for everyone
        os.replace(tmp, path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise CacheError(f"cannot write {path}: {exc.strerror or exc}") from exc
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def write_bytes_atomic(path: Path, data: bytes) -> None:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def write_text_atomic(path: Path, text: str) -> None:
    write_bytes_atomic(path, text.encode())


class Cache:
    """Content-keyed store. ``enabled=False`` (``--no-cache``) computes everything afresh
    and stores nothing. ``hits`` and ``misses`` count lookups per kind for the run log."""

    def __init__(self, root: str | Path | None = None, enabled: bool = True) -> None:
        self.root = Path(root) if root is not None else DEFAULT_ROOT
        self.enabled = enabled
        self.hits: Counter[str] = Counter()
        self.misses: Counter[str] = Counter()

    def key(self, kind: str, inputs: Any, sources: Iterable[str | Path]) -> str:
        return content_key(kind, inputs, sources)

    def path(self, kind: str, key: str, ext: str) -> Path:
        return self.root / kind / key[:2] / f"{key}.{ext}"

    def has(self, kind: str, key: str, ext: str = "npz") -> bool:
        return self.enabled and self.path(kind, key, ext).exists()

    # -- arrays ------------------------------------------------------------------------

    def load_arrays(self, kind: str, key: str) -> dict[str, np.ndarray] | None:
        """The arrays stored under ``key``, or None (a corrupt entry is deleted)."""
        if not self.enabled:
            return None
        path = self.path(kind, key, "npz")
        if not path.exists():
            return None
        try:
            with np.load(path, allow_pickle=False) as data:
                return {name: data[name] for name in data.files}
        except Exception:  # noqa: BLE001 - any failure to read means: rebuild
            with contextlib.suppress(OSError):
                path.unlink()
            return None

    def save_arrays(self, kind: str, key: str, arrays: dict[str, np.ndarray]) -> None:
        if not self.enabled:
            return
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        write_bytes_atomic(self.path(kind, key, "npz"), buf.getvalue())

    def arrays(
        self,
        kind: str,
        inputs: Any,
        sources: Iterable[str | Path],
        compute: Callable[[], dict[str, np.ndarray]],
    ) -> dict[str, np.ndarray]:
        """Load the arrays for (kind, inputs, sources) or compute and store them."""
        key = self.key(kind, inputs, sources)
        found = self.load_arrays(kind, key)
        if found is not None:
            self.hits[kind] += 1
            return found
        self.misses[kind] += 1
        value = compute()
        self.save_arrays(kind, key, value)
        return value

    # -- JSON --------------------------------------------------------------------------

    def load_json(self, kind: str, key: str) -> Any | None:
        if not self.enabled:
            return None
        path = self.path(kind, key, "json")
        if not path.exists():
            return None
        try:
            return json.loads(path.read_text())
        except (OSError, ValueError):
            with contextlib.suppress(OSError):
                path.unlink()
            return None

    def save_json(self, kind: str, key: str, value: Any) -> None:
        if not self.enabled:
            return
        write_text_atomic(self.path(kind, key, "json"), json.dumps(value, indent=1, sort_keys=True))

    def json(
        self, kind: str, inputs: Any, sources: Iterable[str | Path], compute: Callable[[], Any]
    ) -> Any:
        key = self.key(kind, inputs, sources)
        found = self.load_json(kind, key)
        if found is not None:
            self.hits[kind] += 1
            return found
        self.misses[kind] += 1
        value = compute()
        self.save_json(kind, key, value)
        return value

    # -- housekeeping ------------------------------------------------------------------

    def info(self) -> dict[str, dict[str, int]]:
        """Entry count and bytes per kind."""
        out: dict[str, dict[str, int]] = {}
        if not self.root.exists():
            return out
        for kind_dir in sorted(p for p in self.root.iterdir() if p.is_dir()):
            files = [f for f in kind_dir.rglob("*") if f.is_file() and not f.name.startswith(".")]
            out[kind_dir.name] = {
                "entries": len(files),
                "bytes": sum(f.stat().st_size for f in files),
            }
        return out

    def clear(self) -> int:
        """Delete every entry; returns the number of files removed."""
        if not self.root.exists():
            return 0
        count = sum(1 for f in self.root.rglob("*") if f.is_file())
        shutil.rmtree(self.root)
        return count

    def summary(self) -> str:
        kinds = sorted(set(self.hits) | set(self.misses))
        parts = [f"{k}: {self.hits[k]} cached, {self.misses[k]} computed" for k in kinds]
        return "cache: " + ("; ".join(parts) if parts else "no lookups")
