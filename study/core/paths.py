"""Where pom-study writes: names that become path components, and output folders.

pom-study writes only under the folders the user chose (``--results``, ``--report-dir``,
``--out``, the cache). Two things keep it there:

* a name from a scene or preset file (scene, view, light, preset) becomes one path
  component of an output path, so :func:`check_name` refuses anything that is not a plain
  component: empty, ``.``/``..``, a separator, a leading dot or dash, control characters,
  over :data:`MAX_NAME` characters;
* :func:`output_dir` checks an output folder before any work starts: a path that names a
  file, or a folder that cannot be created or written, is one clear error up front, so a
  run never fails halfway with a half-written table.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
from pathlib import Path

from study.core.errors import UsageError

REPO_ROOT = Path(__file__).resolve().parents[2]  # study/core/paths.py -> the checkout
MAX_NAME = 64
_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.+-]*")


def in_checkout() -> bool:
    """True when pom-study runs from a checkout (its ``pyproject.toml`` beside the
    package), False from an installed wheel (the package in site-packages)."""
    return (REPO_ROOT / "pyproject.toml").is_file()


class OutputError(ValueError):
    """An output folder or a name that would become a path is not usable."""


def check_name(value: str, where: str) -> str:
    """``value`` if it is a safe single path component, else :class:`OutputError`.

    Allowed: letters, digits, ``_ . + -``, starting with a letter, digit or ``_``, at most
    :data:`MAX_NAME` characters (so ``el45_az-30`` and ``bricks_v2`` pass; ``/tmp/x``,
    ``../x``, ``a/b``, ``""`` and ``.hidden`` do not)."""
    if (not isinstance(value, str) or not _NAME.fullmatch(value) or len(value) > MAX_NAME
            or value in (".", "..")):
        raise OutputError(
            f"{where} = {value!r}: expected a plain name (letters, digits, _ . + -, not "
            f"starting with . or -, at most {MAX_NAME} characters): it becomes a folder or "
            "file name under the output folder")
    return value


def output_dir(path: str | Path, option: str) -> Path:
    """``path`` (given as ``option``) if pom-study can write a folder there, else one clear
    :class:`OutputError`: a file (or under one), a folder that cannot be written; an empty
    path is wrong in itself, a :class:`~study.core.errors.UsageError` (exit 2). Nothing is
    created: the writers make the folder when they write into it, so a run refused later
    leaves no empty folders behind."""
    if str(path).strip() == "":
        raise UsageError(f"{option} '': expected a folder name (an empty path would write "
                         "into the current folder)")
    p = Path(path)
    for q in (p, *p.parents):
        if q.is_symlink() and not q.exists():  # a write there fails, after all the work
            raise OutputError(f"{option} {p}: {q} is a symbolic link to "
                              f"{os.readlink(q)}, which does not exist")
    existing = next(q for q in (p, *p.parents, Path(".")) if q.exists() or q == Path("."))
    if not existing.is_dir():
        raise OutputError(f"{option} {p}: {existing} is a file, not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise OutputError(f"{option} {p}: cannot create or write it: {existing} is not "
                          f"writable ({os.strerror(errno.EACCES)})")
    return p


# -- what a command may replace ----------------------------------------------------------
#
# A command never writes over a file it reads (its scene, map, albedo, preset, method file
# and the files that includes), nor over a file it did not make. Its proof that it made a
# file is the folder's manifest, ``.pom-study-outputs``: every product written into a
# folder adds its name there, so a rerun into the same folder replaces its own products
# and nothing else. The checkout's own generated folders, ``results/`` and ``report/``
# (DESIGN.md: generated, never edited by hand), are pom-study's as they are.

MANIFEST = ".pom-study-outputs"
MANIFEST_WHAT = "pom-study outputs"

_INPUTS: dict[str, str] = {}  # resolved path -> the path as the user gave it


def reading(*paths: str | Path) -> None:
    """Note input files of this command: no product may be written over one of them."""
    for p in paths:
        _INPUTS.setdefault(os.path.realpath(p), str(p))


def forget_inputs() -> None:
    """A new command starts (the CLI calls this first): no inputs read yet."""
    _INPUTS.clear()


def _manifest_names(folder: Path) -> set[str]:
    try:
        import json

        data = json.loads((folder / MANIFEST).read_text())
    except (OSError, ValueError):
        return set()
    if not isinstance(data, dict) or data.get("what") != MANIFEST_WHAT:
        return set()
    return {f for f in data.get("files", []) if isinstance(f, str)}


def _generated_folders() -> tuple[Path, ...]:
    if not in_checkout():
        return ()
    return tuple(Path(os.path.realpath(REPO_ROOT / d)) for d in ("results", "report"))


def made_here(path: str | Path) -> bool:
    """True when pom-study wrote ``path``: its folder's manifest lists it, or it lies in
    the checkout's own ``results/`` or ``report/``."""
    real = Path(os.path.realpath(path))
    if real.name in _manifest_names(real.parent):
        return True
    return any(real.is_relative_to(g) for g in _generated_folders())


def check_writable(path: str | Path, option: str | None = None) -> None:
    """:class:`OutputError` unless a product may be written at ``path``: it must not be
    (after symlinks) a file this command reads, and where something is there already,
    pom-study must have written it (:func:`made_here`)."""
    path = Path(path)
    where = f"{option} {path.parent}: " if option else ""
    real = os.path.realpath(path)
    if real in _INPUTS:
        raise OutputError(
            f"{where}writing {path} would replace {_INPUTS[real]}, a file this command "
            "reads; choose another output folder")
    if (path.exists() or path.is_symlink()) and not made_here(path):
        what = "a folder" if path.is_dir() else "a file pom-study did not write"
        raise OutputError(
            f"{where}{path} is {what} (it is not in that folder's {MANIFEST}); pom-study "
            "replaces only its own products: move it or choose another output folder")


def check_outputs(folder: str | Path, names: list[str], option: str) -> None:
    """Before any work: every product ``folder/name`` may be written
    (:func:`check_writable`)."""
    for name in names:
        check_writable(Path(folder) / name, option)


def record_output(path: str | Path) -> bool:
    """Add ``path``'s name to its folder's manifest (under a lock on the folder, written
    atomically) before the product is renamed into place, so that no kill between the two
    leaves a product pom-study cannot prove it wrote (a name listed for a file not there
    yet is harmless). True when this call added the name (:func:`forget_output` takes it
    back where the write then fails)."""
    return _update_manifest(Path(path), add=True)


def forget_output(path: str | Path) -> None:
    """Take ``path``'s name out of its folder's manifest (a write that failed after
    :func:`record_output` added it); an empty manifest is removed."""
    _update_manifest(Path(path), add=False)


def _update_manifest(path: Path, add: bool) -> bool:
    import fcntl
    import json
    import tempfile

    folder = path.parent
    real = Path(os.path.realpath(folder))
    if path.name == MANIFEST or any(real.is_relative_to(g) for g in _generated_folders()):
        return False  # the checkout's results/ and report/ are pom-study's whole: no manifest
    fd = os.open(folder, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        names = _manifest_names(folder)
        if (path.name in names) == add:
            return False
        names = names | {path.name} if add else names - {path.name}
        if not names:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(folder / MANIFEST)
            return True
        text = json.dumps({"what": MANIFEST_WHAT, "files": sorted(names)}, indent=1) + "\n"
        tmp_fd, tmp = tempfile.mkstemp(prefix=f".{MANIFEST}.", suffix=".tmp", dir=folder)
        try:
            with os.fdopen(tmp_fd, "w") as f:
                f.write(text)
            os.chmod(tmp, 0o644)
            os.replace(tmp, folder / MANIFEST)
        except BaseException:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
            raise
        return True
    finally:
        os.close(fd)
