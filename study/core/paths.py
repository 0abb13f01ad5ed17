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

import errno
import os
import re
from pathlib import Path

MAX_NAME = 64
_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.+-]*")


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
    :class:`OutputError`: empty, a file (or under one), a folder that cannot be written.
    Nothing is created: the writers make the folder when they write into it, so a run
    refused later leaves no empty folders behind."""
    if str(path).strip() == "":
        raise OutputError(f"{option} '': expected a folder name (an empty path would write "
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
