"""What every verb's arguments share: the help formatter, the one-line argument errors
and the argparse types that check ranges where a value is parsed."""

from __future__ import annotations

import argparse
from collections.abc import Callable


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Shows every default, except where the help already says what the default is."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if "(default" in text:
            return text
        return super()._get_help_string(action)


class Parser(argparse.ArgumentParser):
    """An argument error is one ``pom-study: error:`` line (exit 2, as for any usage
    error), not argparse's usage block."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"pom-study: error: {self.prog}: {message} (see {self.prog} --help)\n")


def int_in(lo: int, hi: int | None = None) -> Callable[[str], int]:
    """An argparse type: an integer in [lo, hi] (hi None: no upper bound)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r}: expected an integer") from None
        if value < lo or (hi is not None and value > hi):
            rng = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
            raise argparse.ArgumentTypeError(f"{text}: expected an integer {rng}")
        return value

    parse.__name__ = "integer"
    return parse


def positive_float(text: str) -> float:
    """An argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a number") from None
    if not (value > 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"{text}: expected a finite number > 0")
    return value


def elevation(text: str) -> float:
    """An argparse type: a view elevation in degrees, in (0, 90]."""
    value = positive_float(text)
    if value > 90:
        raise argparse.ArgumentTypeError(f"{text}: expected an elevation in (0, 90] degrees")
    return value


def azimuth(text: str) -> float:
    """An argparse type: a view azimuth in degrees, a finite number in [-360, 360] (a scene's
    ``azimuth``; study.core.scene.VIEW_KEYS)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a number") from None
    if not -360.0 <= value <= 360.0:  # NaN and Inf too
        raise argparse.ArgumentTypeError(f"{text}: expected an azimuth in [-360, 360] degrees")
    return value


def named(what: str) -> Callable[[str], str]:
    """An argparse type: a name or path that is not empty (an empty path is the current
    folder, which once read as ``.: cannot read``); ``what`` says what is expected."""

    def parse(text: str) -> str:
        if not text.strip():
            raise argparse.ArgumentTypeError(f"{text!r}: expected {what}, not an empty name")
        return text

    parse.__name__ = "name"
    return parse


SCENE = named("a scene name (scenes/) or a scene file (FILE.toml)")
PRESET = named("a preset name (scenes/) or a preset file (FILE.toml)")
METHOD = named("a method name or a method file (FILE.glsl)")
VIEW = named("a view name of the scene")
LIGHT = named("a light name of the scene")
