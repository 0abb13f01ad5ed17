"""The one cache of pom-study: content-keyed products, atomic writes, checked reads.

Every expensive product (heightfield, mesh, truth buffers, POM buffers, metrics row) is
stored under ``<root>/<kind>/<key[:2]>/<key>.<ext>``, where ``key`` hashes the product's
canonical inputs together with the code that makes it: the package version and the bytes
of the source files involved (shaders included). Change an input or a source file and the
key changes; change nothing and a rerun recomputes nothing.

Writes go to a temporary file ``.<name>.<random>.tmp`` in the same folder and are renamed
into place, so a killed run never leaves a half-written entry. Each entry carries the
sha256 of its payload (an ``__sha256__`` array inside the npz; a small JSON envelope around
a JSON value), and the caller may pass a schema check (``required`` array names, a
``validate`` callable). An entry that does not load, fails its checksum or its schema is a
miss: it is deleted, recomputed and rewritten.

The cache marks its root with a ``.pom-study-cache`` file when it creates it, and a
process that uses the cache holds a shared ``flock`` on that marker. :meth:`Cache.clear`
takes the lock exclusively (refusing while a run holds it), refuses a folder without the
marker, and deletes only files that match its own naming scheme; anything else is kept
and reported. Stray temporaries of killed runs are removed by ``clear`` and when a process
opens the cache while no other holds it.
"""

from __future__ import annotations

import contextlib
import datetime
import fcntl
import hashlib
import io
import json
import math
import os
import re
import tempfile
import threading
from collections import Counter
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pom_gl.methods import file_stamp, unchanged
from study import __version__
from study.core.paths import (
    REPO_ROOT,
    check_writable,
    forget_output,
    in_checkout,
    record_output,
)

# The code every product of the core depends on, as whole folders: a content key hashes
# every .py and .glsl file under them, so a moved, added or edited file can never leave a
# stale entry (the price: an edit anywhere in the core recomputes its products).
CODE_SOURCES = ("study/core", "pom_gl")


def default_root() -> Path:
    """``$POM_STUDY_CACHE`` if set and not blank; else ``.cache/`` in the repository when
    running from a checkout; else (an installed wheel) ``$XDG_CACHE_HOME/pom-study``
    where that is an absolute path (the XDG spec: a relative one is invalid and ignored),
    else ``$HOME/.cache/pom-study`` where HOME is an absolute path. With neither, a
    :class:`CacheError` asks for ``--cache-dir`` or ``POM_STUDY_CACHE`` (an empty HOME
    once made the cache ``/.cache/pom-study``)."""
    env = os.environ.get("POM_STUDY_CACHE", "").strip()
    if env:
        return Path(env)
    if in_checkout():
        return REPO_ROOT / ".cache"
    xdg = os.environ.get("XDG_CACHE_HOME", "").strip()
    if os.path.isabs(xdg):
        return Path(xdg) / "pom-study"
    home = os.environ.get("HOME", "").strip() if "HOME" in os.environ else str(Path.home())
    if os.path.isabs(home):
        return Path(home) / ".cache" / "pom-study"
    raise CacheError(
        f"no cache folder: XDG_CACHE_HOME = {xdg!r} is not an absolute path and HOME = "
        f"{home!r} is not an absolute path; give --cache-dir DIR or set "
        "POM_STUDY_CACHE")


# the entry format: part of every content key, so entries of another format never collide
FORMAT = 2
MARKER = ".pom-study-cache"
MARKER_WHAT = "pom-study cache"
CHECKSUM = "__sha256__"
EXTENSIONS = ("npz", "json")
_KIND = re.compile(r"[a-z][a-z0-9_]*")
_KEY = re.compile(r"[0-9a-f]{32}")
_ENTRY = re.compile(r"(?P<key>[0-9a-f]{32})\.(npz|json)")
_TEMP = re.compile(r"\.(?P<key>[0-9a-f]{32})\.(npz|json)\.[a-z0-9_]+\.tmp")
# the cache's own files at its root: the marker's temporary, and the old variant probe's
# result (caches of this project from before the marker)
_ROOT_FILES = re.compile(r"\.\.pom-study-cache\.[a-z0-9_]+\.tmp|variant_probe(\.json|\.tmp\d+)")


class CacheError(RuntimeError):
    """The cache folder cannot be used: not writable, not a folder, not pom-study's, in use."""


def _default_root_or_none() -> Path | None:
    try:
        return default_root()
    except CacheError:
        return None


# read when a Cache is made without a root (tests may set it); None where there is no
# usable default (a Cache without a root then says why)
DEFAULT_ROOT = _default_root_or_none()


@dataclass(frozen=True)
class Canonical:
    """A value already in the canonical form of :func:`canonical`: a key over it hashes it
    as it is, without walking it again (a setting shared by a group's many rows)."""

    value: Any


def canonical(value: Any) -> Canonical:
    """``value`` walked once into its canonical form; ``hash_inputs`` gives the same hash
    for a value and for its :class:`Canonical`, wherever it sits in the inputs."""
    return value if isinstance(value, Canonical) else Canonical(_canonical(value))


def _canonical(value: Any) -> Any:
    """A JSON-able, order-independent form of ``value`` for hashing."""
    if isinstance(value, Canonical):
        return value.value
    if is_dataclass(value) and not isinstance(value, type):
        return {"__dataclass__": type(value).__name__, **_canonical(_key_fields(value))}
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


KEY = "key"  # a dataclass field's metadata: how a cache key sees it (KEY_SKIP, or a function)
KEY_SKIP = "skip"


def _key_fields(value: Any) -> Any:
    """``dataclasses.asdict(value)``, but each field as its metadata's :data:`KEY` says: left
    out (``KEY_SKIP``: where a scene file lies, which its content key must not depend on) or
    passed through a function (a file's path reduced to what its bytes' hash does not say)."""
    if not (is_dataclass(value) and not isinstance(value, type)):
        if isinstance(value, (list, tuple)):
            return type(value)(_key_fields(v) for v in value) if isinstance(value, list) \
                else tuple(_key_fields(v) for v in value)
        if isinstance(value, dict):
            return {k: _key_fields(v) for k, v in value.items()}
        return value
    out = {}
    for f in fields(value):
        how = f.metadata.get(KEY)
        if how == KEY_SKIP:
            continue
        v = getattr(value, f.name)
        out[f.name] = _key_fields(how(v) if callable(how) else v)
    return out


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
            out.extend(_folder_files(path))
        elif path.exists():
            out.append(path)
        else:
            raise FileNotFoundError(f"cache key source {path} does not exist")
    return out


# Per process: a folder's listing (kept while none of its folders' mtime_ns moved: adding,
# removing or renaming a file changes its folder's), a file's digest (kept while its size
# and mtime_ns stay), a code hash (kept while every folder and file it read stays). So a
# source is read and hashed once per process, and an edit in the same process is noticed.
_FOLDERS: dict[str, tuple[tuple[tuple[str, int], ...], tuple[Path, ...]]] = {}
_FILE_HASHES: dict[tuple[str, int, int], str] = {}
_CODE_HASHES: dict[tuple[str, ...], tuple[tuple[tuple[str, int, int], ...], str]] = {}
DIGESTS: Counter[str] = Counter()  # files read and hashed, per process (tests count them)


def _folder_files(folder: Path) -> tuple[Path, ...]:
    memo = _FOLDERS.get(str(folder))
    if memo is not None and unchanged(memo[0]):
        return memo[1]
    entries = list(folder.rglob("*"))  # what rglob walks: the folder and every sub-folder
    dirs = [str(folder), *(str(q) for q in entries if q.is_dir() and not q.is_symlink())]
    stamps = tuple((d, *file_stamp(d)) for d in dirs)
    files = tuple(sorted(q for q in entries if q.suffix in (".py", ".glsl")))
    _FOLDERS[str(folder)] = (stamps, files)
    return files


def _file_digest(f: Path, size: int, mtime_ns: int) -> str:
    memo = (str(f), size, mtime_ns)
    digest = _FILE_HASHES.get(memo)
    if digest is None:
        digest = hashlib.sha256(f.read_bytes()).hexdigest()
        DIGESTS[str(f)] += 1
        _FILE_HASHES[memo] = digest
    return digest


def code_hash(paths: Iterable[str | Path]) -> str:
    """Hash of the package version and the bytes of the given source files/folders."""
    paths = tuple(paths)
    memo_key = tuple(map(str, paths))
    memo = _CODE_HASHES.get(memo_key)
    if memo is not None and unchanged(memo[0]):
        return memo[1]
    folders = [REPO_ROOT / p if not Path(p).is_absolute() else Path(p) for p in paths]
    folder_stamps = [(str(f), *file_stamp(str(f))) for f in folders]  # before their listings
    h = hashlib.sha256(f"pom-study {__version__}".encode())
    stamps = []
    for f in source_files(*paths):
        size, mtime_ns = file_stamp(str(f))  # before the read: an edit after it is noticed
        stamps.append((str(f), size, mtime_ns))
        digest = _file_digest(f, size, mtime_ns)
        rel = f.relative_to(REPO_ROOT) if f.is_relative_to(REPO_ROOT) else f
        h.update(f"{rel}:{digest}\n".encode())
    for folder in folders:
        if folder.is_dir():
            stamps.extend(_FOLDERS[str(folder)][0])
    _CODE_HASHES[memo_key] = ((*folder_stamps, *stamps), h.hexdigest())
    return h.hexdigest()


def content_key(kind: str, inputs: Any, sources: Iterable[str | Path]) -> str:
    """The content key of a product: its kind, canonical inputs and code."""
    return key_with_code(kind, inputs, code_hash(sources))


def key_with_code(kind: str, inputs: Any, code: str) -> str:
    """:func:`content_key` with the code's hash (:func:`code_hash` of its sources) given:
    many keys of the same code (a sweep group's rows) check its files once."""
    return hashlib.sha256(
        f"{kind}\nformat {FORMAT}\n{hash_inputs(inputs)}\n{code}".encode()).hexdigest()[:32]


_UMASK = os.umask(0)
os.umask(_UMASK)


@contextlib.contextmanager
def atomic_path(path: Path, product: bool = True):
    """Yield a temporary path beside ``path``; rename it into place on success.

    On any error the temporary file is removed and nothing is left at ``path``. A
    ``product`` (anything but the cache's own files and the few files a command exists to
    rewrite, the check baseline) is first checked by :func:`study.core.paths.check_writable`
    (not an input of the command, not a file pom-study did not write) and then recorded
    in its folder's manifest.
    """
    path = Path(path)
    if product:
        check_writable(path)
    try:
        with _MADE_LOCK:  # no other thread's failed write removes the folders meanwhile
            _MADE.update(p for p in path.parents if not p.exists())
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp",
                                       dir=path.parent)
        os.close(fd)
    except OSError as exc:
        _remove_empty(path)
        raise CacheError(f"cannot write to {path.parent}: {exc.strerror or exc}") from exc
    listed = False  # this write added its name to the folder's manifest
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; products are for everyone
        if product:  # listed first: a kill before the rename leaves no unprovable product
            listed = record_output(path)
        os.replace(tmp, path)
    except OSError as exc:
        _undo_write(tmp, path, listed)
        raise CacheError(f"cannot write {path}: {exc.strerror or exc}") from exc
    except BaseException:
        _undo_write(tmp, path, listed)
        raise


def _undo_write(tmp: str, path: Path, listed: bool) -> None:
    """After a failed write: no temporary file, no manifest entry this write added for a
    file that is not there, no empty folder it made."""
    with contextlib.suppress(OSError):
        os.unlink(tmp)
    if listed and not path.exists():
        with contextlib.suppress(OSError):
            forget_output(path)
    _remove_empty(path)


# Folders this process's writes created: a failed write removes those above it that are
# empty, innermost first, also where another thread's write made them (the sweep writes
# strips from several threads), so a full disk leaves no empty output folder behind.
_MADE: set[Path] = set()
_MADE_LOCK = threading.Lock()


def _remove_empty(path: Path) -> None:
    with _MADE_LOCK:
        for folder in path.parents:
            if folder not in _MADE:
                continue
            try:
                folder.rmdir()
            except OSError:
                break  # not empty (or gone): the folders above hold it
            _MADE.discard(folder)


def write_bytes_atomic(path: Path, data: bytes, product: bool = True) -> None:
    with atomic_path(path, product) as tmp:
        tmp.write_bytes(data)


def write_text_atomic(path: Path, text: str, product: bool = True) -> None:
    write_bytes_atomic(path, text.encode(), product)


# -- checksums and schema checks ---------------------------------------------------------


class BadEntry(ValueError):
    """A cache entry that loads but is not what its kind stores (raised by schema checks)."""


def arrays_digest(arrays: dict[str, np.ndarray]) -> str:
    """sha256 of named arrays: names, dtypes, shapes and bytes, in name order."""
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}\0{a.dtype.str}\0{a.shape}\0".encode())
        h.update(a.reshape(-1).view(np.uint8))
    return h.hexdigest()


def json_digest(value: Any) -> str:
    """sha256 of the canonical JSON text of ``value`` (sorted keys, no spaces)."""
    text = json.dumps(value, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def require_keys(value: Any, keys: Iterable[str], what: str) -> dict[str, Any]:
    """``value`` as a dict holding every key of ``keys``, else :class:`BadEntry`."""
    if not isinstance(value, dict):
        raise BadEntry(f"{what}: expected an object, got {type(value).__name__}")
    missing = [k for k in keys if k not in value]
    if missing:
        raise BadEntry(f"{what}: missing {', '.join(missing)}")
    return value


def require_numbers(value: dict[str, Any], keys: Iterable[str], what: str) -> None:
    """Each of ``keys`` in ``value`` is a number, None, or the strings inf/-inf/nan
    (how rows store non-finite values), else :class:`BadEntry`."""
    for k in keys:
        v = value.get(k)
        if v is None or (isinstance(v, (int, float)) and not isinstance(v, bool)):
            continue
        if v in ("inf", "-inf", "nan", "NaN"):
            continue
        raise BadEntry(f"{what}: {k} = {v!r} is not a number")


def require_array(arrays: dict[str, np.ndarray], name: str, ndim: int, what: str,
                  dtype: Any = None) -> np.ndarray:
    """``arrays[name]`` with ``ndim`` dimensions (and ``dtype``) and finite, else BadEntry."""
    a = arrays.get(name)
    if a is None or a.ndim != ndim or (dtype is not None and a.dtype != dtype):
        got = "nothing" if a is None else f"{a.dtype} of shape {a.shape}"
        raise BadEntry(f"{what}: {name} must be a {ndim}-D {dtype or ''} array, got {got}")
    if a.dtype.kind == "f" and not np.isfinite(a).all():
        raise BadEntry(f"{what}: {name} holds NaN or inf")
    return a


# -- the folder: marker, naming scheme, lock ---------------------------------------------


def is_entry(rel: Path) -> bool:
    """Does ``rel`` (relative to a cache root) match the cache's own naming scheme: an entry
    ``<kind>/<key[:2]>/<key>.<ext>``, one of its temporaries ``.<key>.<ext>.<random>.tmp``
    beside it, or a file of this project's caches from before the marker?"""
    parts = rel.parts
    if len(parts) == 1:
        return _ROOT_FILES.fullmatch(parts[0]) is not None
    if len(parts) != 3 or not _KIND.fullmatch(parts[0]):
        return False
    m = _ENTRY.fullmatch(parts[2]) or _TEMP.fullmatch(parts[2])
    return m is not None and m.group("key")[:2] == parts[1]


def _is_temp(rel: Path) -> bool:
    return rel.name.endswith(".tmp") and is_entry(rel)


@dataclass
class Cleared:
    """What :meth:`Cache.clear` did: files removed, and files kept (not cache entries)."""

    removed: int = 0
    kept: list[Path] = field(default_factory=list)


class Cache:
    """Content-keyed store. ``enabled=False`` (``--no-cache``) computes everything afresh
    and stores nothing. ``hits`` and ``misses`` count lookups per kind for the run log.

    The folder is opened on the first lookup or write (not when the object is made): a
    missing folder is created with its marker on the first write; an existing one must
    carry the marker or hold nothing but cache entries (then it is adopted: the marker is
    written). While open, this object holds a shared lock on the marker; :meth:`close`
    (or the end of the process) lets it go.
    """

    def __init__(self, root: str | Path | None = None, enabled: bool = True) -> None:
        self.root = Path(root) if root not in (None, "") else (
            DEFAULT_ROOT if DEFAULT_ROOT is not None else default_root())
        self.enabled = enabled
        self.hits: Counter[str] = Counter()
        self.misses: Counter[str] = Counter()
        self._lock_fd: int | None = None

    def key(self, kind: str, inputs: Any, sources: Iterable[str | Path]) -> str:
        return content_key(kind, inputs, sources)

    def path(self, kind: str, key: str, ext: str) -> Path:
        if not _KIND.fullmatch(kind) or not _KEY.fullmatch(key) or ext not in EXTENSIONS:
            raise ValueError(f"not a cache entry name: kind {kind!r}, key {key!r}, ext {ext!r} "
                             f"(expected [a-z][a-z0-9_]*, 32 hex digits, one of {EXTENSIONS})")
        return self.root / kind / key[:2] / f"{key}.{ext}"

    def has(self, kind: str, key: str, ext: str = "npz") -> bool:
        return self.enabled and self._open(create=False) and self.path(kind, key, ext).exists()

    def require_writable(self) -> None:
        """Refuse (CacheError) a cache this process cannot write, before any work: a sweep
        that renders into a read-only cache would fail at its first row, after writing
        images and before its table. A disabled cache passes."""
        if not self.enabled:
            return
        self._open(create=True)
        try:
            fd, probe = tempfile.mkstemp(prefix=f"{MARKER}.", suffix=".tmp", dir=self.root)
        except OSError as exc:
            raise CacheError(f"cannot write to the cache {self.root}: "
                             f"{exc.strerror or exc}") from exc
        os.close(fd)
        os.unlink(probe)

    # -- the folder --------------------------------------------------------------------

    @property
    def marker(self) -> Path:
        return self.root / MARKER

    def _not_a_folder(self) -> CacheError:
        return CacheError(f"cannot write to the cache folder {self.root}: it is a file, "
                          "not a folder")

    def _marked(self) -> bool:
        try:
            return json.loads(self.marker.read_text()).get("what") == MARKER_WHAT
        except (OSError, ValueError, AttributeError):
            return False

    def _write_marker(self) -> None:
        text = json.dumps({"what": MARKER_WHAT, "format": FORMAT, "version": __version__,
                           "created": datetime.datetime.now(datetime.UTC).isoformat(
                               timespec="seconds")}, indent=1)
        write_text_atomic(self.marker, text + "\n", product=False)

    def _files(self) -> Iterator[Path]:
        """Every file under the root except the marker, as paths relative to the root."""
        for dirpath, dirnames, filenames in os.walk(self.root):
            dirnames.sort()
            base = Path(dirpath).relative_to(self.root)
            for name in sorted(filenames):
                rel = base / name
                if rel != Path(MARKER):
                    yield rel

    def foreign_files(self) -> list[Path]:
        """Files under the root that are not cache entries (relative to the root)."""
        if not self.root.is_dir():
            return []
        return [rel for rel in self._files() if not is_entry(rel)]

    def _refuse_if_foreign(self, doing: str) -> None:
        """A folder without the marker may be adopted only if it holds nothing but cache
        entries; else one line naming the folder and a file that is not ours."""
        for rel in self._files():
            if not is_entry(rel):
                raise CacheError(
                    f"{doing} {self.root}: it is not a pom-study cache (no {MARKER} marker, "
                    f"and it holds files that are not cache entries, e.g. {rel}); choose a "
                    "new or empty folder, or one pom-study made")

    def _open(self, create: bool) -> bool:
        """Open the folder for lookups (``create``: and writes). False when there is no
        folder yet and ``create`` is not asked. Holds a shared lock until :meth:`close`."""
        if self._lock_fd is not None:
            return True
        if self.root.exists() and not self.root.is_dir():
            raise self._not_a_folder()
        if not self.root.exists():
            if not create:
                return False
            try:
                self.root.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise CacheError(f"cannot write to {self.root}: {exc.strerror or exc}") from exc
            self._write_marker()
        elif not self._marked():
            self._refuse_if_foreign("cannot use")
            try:
                self._write_marker()  # adopt a folder of cache entries (or an empty one)
            except CacheError:
                if create:
                    raise
                return True  # a read-only, unmarked cache of ours: read it, unlocked
        try:
            fd = os.open(self.marker, os.O_RDONLY)
        except OSError as exc:
            raise CacheError(f"cannot open {self.marker}: {exc.strerror or exc}") from exc
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fcntl.flock(fd, fcntl.LOCK_SH)  # others use it (or a clear runs: wait for it)
        else:  # no other process uses this cache: its temporaries are strays of a kill
            self._remove_temporaries()
            fcntl.flock(fd, fcntl.LOCK_SH)
        self._lock_fd = fd
        return True

    def _remove_temporaries(self) -> int:
        """Remove the strays of a killed run: entries' temporaries (written only under the
        lock). The marker's are not touched here: another process opening a new folder
        writes its marker before it takes the lock (``cache clear`` removes a stray one)."""
        n = 0
        for dirpath, _, filenames in os.walk(self.root):
            for name in filenames:  # only a .tmp name is looked at (a cache has many files)
                if not name.endswith(".tmp") or name.startswith(f".{MARKER}."):
                    continue
                rel = Path(dirpath).relative_to(self.root) / name
                if _is_temp(rel):
                    with contextlib.suppress(OSError):
                        (self.root / rel).unlink()
                        n += 1
        return n

    def close(self) -> None:
        """Let go of the folder's lock (reopened on the next lookup)."""
        if self._lock_fd is not None:
            with contextlib.suppress(OSError):
                os.close(self._lock_fd)
            self._lock_fd = None

    def __enter__(self) -> Cache:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        with contextlib.suppress(Exception):  # at interpreter exit, os may be gone
            self.close()

    def _discard(self, path: Path) -> None:
        with contextlib.suppress(OSError):
            path.unlink()

    # -- arrays ------------------------------------------------------------------------

    def load_arrays(self, kind: str, key: str, required: Iterable[str] = (),
                    validate: Callable[[dict[str, np.ndarray]], Any] | None = None
                    ) -> dict[str, np.ndarray] | None:
        """The arrays stored under ``key``, or None. An entry that does not load, fails
        its checksum, lacks one of ``required`` or fails ``validate`` (which raises
        ValueError, TypeError or KeyError) is deleted and None returned."""
        if not self.enabled or not self._open(create=False):
            return None
        path = self.path(kind, key, "npz")
        if not path.exists():
            return None
        try:
            with np.load(path, allow_pickle=False) as data:
                found = {name: data[name] for name in data.files}
        except Exception:  # noqa: BLE001 - any failure to read means: rebuild
            self._discard(path)
            return None
        stored = found.pop(CHECKSUM, None)
        try:
            if stored is None or str(stored) != arrays_digest(found):
                raise BadEntry("checksum")
            missing = [n for n in required if n not in found]
            if missing:
                raise BadEntry(f"missing {missing}")
            if validate is not None:
                validate(found)
        except (ValueError, TypeError, KeyError, IndexError):
            self._discard(path)
            return None
        return found

    def save_arrays(self, kind: str, key: str, arrays: dict[str, np.ndarray]) -> None:
        if not self.enabled:
            return
        if CHECKSUM in arrays:
            raise ValueError(f"{CHECKSUM} is the cache's own array name")
        path = self.path(kind, key, "npz")
        self._open(create=True)
        buf = io.BytesIO()
        np.savez(buf, **arrays, **{CHECKSUM: np.array(arrays_digest(arrays))})
        write_bytes_atomic(path, buf.getvalue(), product=False)

    def arrays(
        self,
        kind: str,
        inputs: Any,
        sources: Iterable[str | Path],
        compute: Callable[[], dict[str, np.ndarray]],
        required: Iterable[str] = (),
        validate: Callable[[dict[str, np.ndarray]], Any] | None = None,
    ) -> dict[str, np.ndarray]:
        """Load the arrays for (kind, inputs, sources) or compute and store them."""
        key = self.key(kind, inputs, sources)
        found = self.load_arrays(kind, key, required, validate)
        if found is not None:
            self.hits[kind] += 1
            return found
        self.misses[kind] += 1
        value = compute()
        self.save_arrays(kind, key, value)
        return value

    # -- JSON --------------------------------------------------------------------------

    def load_json(self, kind: str, key: str, validate: Callable[[Any], Any] | None = None
                  ) -> Any | None:
        """The value stored under ``key``, or None. An entry that does not parse, is not
        this cache's envelope, fails its checksum or ``validate`` is deleted (None)."""
        if not self.enabled or not self._open(create=False):
            return None
        path = self.path(kind, key, "json")
        if not path.exists():
            return None
        try:
            envelope = json.loads(path.read_text())
            require_keys(envelope, ("format", "kind", "sha256", "value"), str(path))
            if envelope["format"] != FORMAT or envelope["kind"] != kind:
                raise BadEntry("another format or kind")
            value = envelope["value"]
            if envelope["sha256"] != json_digest(value):
                raise BadEntry("checksum")
            if validate is not None:
                validate(value)
        except (OSError, ValueError, TypeError, KeyError, IndexError):
            self._discard(path)
            return None
        return value

    def save_json(self, kind: str, key: str, value: Any) -> None:
        if not self.enabled:
            return
        path = self.path(kind, key, "json")
        self._open(create=True)
        envelope = {"format": FORMAT, "kind": kind, "sha256": json_digest(value), "value": value}
        write_text_atomic(path, json.dumps(envelope, indent=1, sort_keys=True), product=False)

    def json(
        self, kind: str, inputs: Any, sources: Iterable[str | Path], compute: Callable[[], Any],
        validate: Callable[[Any], Any] | None = None,
    ) -> Any:
        key = self.key(kind, inputs, sources)
        found = self.load_json(kind, key, validate)
        if found is not None:
            self.hits[kind] += 1
            return found
        self.misses[kind] += 1
        value = compute()
        self.save_json(kind, key, value)
        return value

    # -- housekeeping ------------------------------------------------------------------

    def info(self) -> dict[str, dict[str, int]]:
        """Entry count and bytes per kind (files that match the naming scheme only)."""
        if self.root.exists() and not self.root.is_dir():
            raise CacheError(f"cache folder {self.root} is a file, not a folder")
        out: dict[str, dict[str, int]] = {}
        if not self.root.exists():
            return out
        for rel in self._files():
            if len(rel.parts) == 3 and is_entry(rel) and not _is_temp(rel):
                v = out.setdefault(rel.parts[0], {"entries": 0, "bytes": 0})
                v["entries"] += 1
                v["bytes"] += (self.root / rel).stat().st_size
        return dict(sorted(out.items()))

    def clear(self) -> Cleared:
        """Delete every entry, temporaries included, and the kind folders left empty; keep
        the marker and any file that is not a cache entry (listed in the result).

        Refuses (CacheError) a file, a folder without the marker that holds other files, a
        cache a running process holds, and a folder whose entries cannot be deleted.
        """
        done = Cleared()
        if not self.root.exists():
            return done
        if not self.root.is_dir():
            raise CacheError(f"cannot clear {self.root}: it is a file, not a cache folder")
        if not self._marked():
            self._refuse_if_foreign("refusing to clear")
            try:
                self._write_marker()  # adopt a folder of cache entries
            except CacheError as exc:
                raise CacheError(f"cannot clear {self.root}: {exc}") from None
        fd = self._lock_fd if self._lock_fd is not None else os.open(self.marker, os.O_RDONLY)
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise CacheError(
                    f"cannot clear {self.root}: a pom-study process is using it (it holds "
                    f"the lock on {self.marker}); wait for it to finish, then clear") from None
            self._delete_entries(done)
        finally:
            if fd == self._lock_fd:
                fcntl.flock(fd, fcntl.LOCK_SH)
            else:
                os.close(fd)
        return done

    def _delete_entries(self, done: Cleared) -> None:
        entries = []
        for rel in self._files():
            (entries if is_entry(rel) else done.kept).append(rel)
        for rel in entries:
            try:
                (self.root / rel).unlink()
            except FileNotFoundError:
                continue
            except OSError as exc:
                raise CacheError(
                    f"cannot clear {self.root}: cannot delete {rel}: {exc.strerror or exc} "
                    f"({done.removed} of {len(entries)} entries removed)") from exc
            done.removed += 1
        for kind_dir in sorted(p for p in self.root.iterdir() if p.is_dir()):
            if not _KIND.fullmatch(kind_dir.name):
                continue
            for sub in sorted(p for p in kind_dir.iterdir() if p.is_dir()):
                if re.fullmatch(r"[0-9a-f]{2}", sub.name):
                    with contextlib.suppress(OSError):
                        sub.rmdir()  # only if empty
            with contextlib.suppress(OSError):
                kind_dir.rmdir()

    def summary(self) -> str:
        kinds = sorted(set(self.hits) | set(self.misses))
        parts = [f"{k}: {self.hits[k]} cached, {self.misses[k]} computed" for k in kinds]
        return "cache: " + ("; ".join(parts) if parts else "no lookups")
