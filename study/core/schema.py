"""The strict checks of the data files: one allowed key (:class:`Field`), a value and a
table checked against it, and the one error they raise (:class:`SceneError`, naming the
file, the key, the value and what is allowed). The scene's tables and each surface's keys
(:mod:`study.core.surfaces`) are declared with it."""

from __future__ import annotations

import difflib
from dataclasses import dataclass
from typing import Any

import numpy as np


class SceneError(ValueError):
    """A scene or preset file is malformed; the message names file, key, value and what is
    allowed."""


@dataclass(frozen=True)
class Field:
    """One allowed key: its type, default, range and doc (``lo``/``hi`` inclusive unless
    ``lo_open``/``hi_open``)."""

    kind: str  # "float", "int", "bool", "str", "rgb", "list[int]", "list[float]", "list[str]"
    default: Any = None
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple[str, ...] = ()
    required: bool = False

    def allowed(self) -> str:
        what = {
            "float": "a number",
            "int": "an integer",
            "bool": "true or false",
            "str": "a string",
            "rgb": "a list of 3 numbers in [0, 1]",
            "list[int]": "a list of integers",
            "list[float]": "a list of numbers",
            "list[str]": "a list of strings",
        }[self.kind]
        if self.choices:
            what += " out of " + ", ".join(repr(c) for c in self.choices)
        if self.lo is not None or self.hi is not None:
            lo = "-inf" if self.lo is None else f"{self.lo:g}"
            hi = "inf" if self.hi is None else f"{self.hi:g}"
            what += f" in {'(' if self.lo_open else '['}{lo}, {hi}{')' if self.hi_open else ']'}"
        return what


def fmt_value(value: Any) -> str:
    return repr(value) if not isinstance(value, str) else f'"{value}"'


def check_value(f: Field, value: Any, where: str) -> Any:
    def bad() -> SceneError:
        return SceneError(f"{where} = {fmt_value(value)}: expected {f.allowed()}")

    def number(v: Any, integer: bool) -> float | int:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise bad()
        if integer and not isinstance(v, int):
            raise bad()
        if isinstance(v, float) and not np.isfinite(v):
            raise bad()
        if f.lo is not None and (v < f.lo or (f.lo_open and v == f.lo)):
            raise bad()
        if f.hi is not None and (v > f.hi or (f.hi_open and v == f.hi)):
            raise bad()
        return v

    if f.kind == "float":
        return float(number(value, integer=False))
    if f.kind == "int":
        return int(number(value, integer=True))
    if f.kind == "bool":
        if not isinstance(value, bool):
            raise bad()
        return value
    if f.kind == "str":
        if not isinstance(value, str) or (f.choices and value not in f.choices):
            raise bad()
        return value
    if f.kind == "rgb":
        if not (isinstance(value, list) and len(value) == 3):
            raise bad()
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and 0 <= v <= 1
                   for v in value):
            raise bad()
        return tuple(float(v) for v in value)
    if f.kind.startswith("list["):
        if not isinstance(value, list) or not value:
            raise SceneError(f"{where} = {fmt_value(value)}: expected a non-empty {f.allowed()[2:]}")
        inner = Field(f.kind[5:-1], lo=f.lo, hi=f.hi, lo_open=f.lo_open, hi_open=f.hi_open,
                      choices=f.choices)
        return tuple(check_value(inner, v, f"{where}[{i}]") for i, v in enumerate(value))
    raise AssertionError(f.kind)


def check_table(
    table: Any, schema: dict[str, Field], where: str, extra: tuple[str, ...] = ()
) -> dict[str, Any]:
    """Validate a TOML table against ``schema``: unknown keys (with a suggestion), missing
    required keys, types and ranges. Keys in ``extra`` pass through unchecked."""
    if not isinstance(table, dict):
        raise SceneError(f"{where}: expected a table, got {fmt_value(table)}")
    out: dict[str, Any] = {}
    for key, value in table.items():
        if key in extra:
            out[key] = value
            continue
        if key not in schema:
            valid = sorted([*schema, *extra])
            near = difflib.get_close_matches(key, valid, n=1, cutoff=0.6)
            hint = f" (did you mean '{near[0]}'?)" if near else ""
            raise SceneError(
                f"{where}: unknown key '{key}'{hint}; allowed keys: {', '.join(valid)}"
            )
        sep = "." if ": " in where else ": "
        out[key] = check_value(schema[key], value, f"{where}{sep}{key}")
    for key, f in schema.items():
        if key not in out:
            if f.required:
                raise SceneError(f"{where}: missing required key '{key}' ({f.allowed()})")
            out[key] = f.default
    return out


__all__ = ["Field", "SceneError", "check_table", "check_value", "fmt_value"]
