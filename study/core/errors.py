"""The one rule of ``pom-study``'s exit status for bad input (docs/stability.md).

A command-line value wrong in itself, wherever it is checked, is a :class:`UsageError`:
its type, its range, a name outside its allowed set (a method, a parameter, a family, a
target key, a suite method), an empty output path, options that cannot go together.
``study.cli.guarded`` exits 2 for it, as argparse does for the errors it checks itself.
An error that depends on files, the disk, the environment or a file's contents (a bad
scene file, a method file that does not compile or is refused, a cache that cannot be
written, a scheduler that does not answer) stays another error: exit 1.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator


class UsageError(ValueError):
    """A command-line value wrong in itself: one ``pom-study: error:`` line, exit 2."""


@contextlib.contextmanager
def as_usage(*kinds: type[BaseException], prefix: str = "") -> Iterator[None]:
    """Inside, an error of ``kinds`` (default ValueError) is re-raised as a
    :class:`UsageError` with the same message (``prefix`` before it): for a check the
    command line shares with a file (a parameter's range, a plain name), called on a value
    the user typed."""
    caught = kinds or (ValueError,)
    try:
        yield
    except UsageError:
        raise
    except caught as exc:
        raise UsageError(prefix + str(exc)) from None
