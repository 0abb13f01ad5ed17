"""The method registry: the folder ``pom_gl/shaders/methods/`` (one ``.glsl`` file each).

A method is named by its file stem (``"pom"``) or given as a path to a user's file. Its
parameters are the scalar uniforms with defaults in the file and in the files it
includes (``shadow.glsl`` adds ``shadow_steps`` and ``shadow_bias``).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pom_gl.glsl import (
    ShaderError,
    SourceFile,
    defines_side_entry,
    load_builtin,
    load_user,
    method_tree,
    parse_params,
    shader_root,
)

FRAME_FILES = ("patch.vert.glsl", "frame.frag.glsl", "surface.vert.glsl", "surface_main.glsl",
               "volume.vert.glsl")


@dataclass(frozen=True)
class MethodInfo:
    """What a method file declares.

    ``params``: name -> default, in declaration order; ``main_param``: the parameter the
    study sweeps as ``steps`` (None where the method has none); ``sources``: every file the
    composed program reads, frame included, and ``accel.py`` (for cache keys);
    ``side_entry``: the method defines the side-entry parallax (docs/methods.md, Side entry),
    so the volume mode draws the box's sides for it.
    """

    name: str
    path: Path
    title: str
    doc: str
    params: dict[str, int | float | bool]
    own_params: tuple[str, ...]
    main_param: str | None
    sources: tuple[Path, ...]
    ranges: dict[str, tuple[float, float]] | None = None
    side_entry: bool = False

    def range_of(self, name: str) -> tuple[float, float] | None:
        """The inclusive range a parameter takes (:func:`param_ranges`), or None."""
        return (self.ranges or {}).get(name)


def curved_method_path(name: str = "pom_curved") -> Path:
    """The path of a curvature-aware method (``shaders/curved/NAME.glsl``), outside the
    registry (the flat sweep does not run it): give it to ``Renderer.render_surface`` as
    ``method``."""
    from pom_gl.glsl import builtin_path

    path = builtin_path(f"curved/{name}.glsl")
    if not path.is_file():
        raise ShaderError(f"no curved method {name!r} ({path})")
    return path


def list_methods() -> list[str]:
    """Names of the built-in methods (file stems of ``shaders/methods/*.glsl``), sorted."""
    folder = shader_root() / "methods"
    return sorted(p.name[: -len(".glsl")] for p in folder.iterdir() if p.name.endswith(".glsl"))


def is_method_path(name_or_path: str | Path) -> bool:
    s = str(name_or_path)
    return isinstance(name_or_path, Path) or "/" in s or s.endswith(".glsl")


def load_method(name_or_path: str | Path) -> SourceFile:
    """The method's source file: a built-in by name, or a user's file by path."""
    if is_method_path(name_or_path):
        return load_user(name_or_path)
    name = str(name_or_path)
    if name not in list_methods():
        raise ShaderError(f"unknown method {name!r}; built-in methods: {list_methods()} "
                          "(or pass the path of a .glsl method file)")
    return load_builtin(f"methods/{name}.glsl")


def _header(text: str) -> str:
    lines = []
    for line in text.splitlines():
        if line.startswith("//"):
            lines.append(line[2:].removeprefix(" "))
        elif line.strip() == "" and not lines:
            continue
        else:
            break
    return "\n".join(lines).strip()


# Per process: a method's parsed info, kept while every file it reads (and each one's
# folder, where an include is looked up) keeps its size and mtime_ns; so a method file is
# parsed once per process, and an edit (or a new file an include now finds) is noticed.
_INFOS: dict[str, tuple[tuple[tuple[str, int, int], ...], MethodInfo]] = {}
PARSES: dict[str, int] = {}  # method files parsed, per process (tests count them)


def _stamps(info: MethodInfo) -> tuple[tuple[str, int, int], ...]:
    paths = [*map(str, info.sources), *sorted({str(p.parent) for p in info.sources})]
    return tuple((p, *file_stamp(p)) for p in paths)


def file_stamp(path: str) -> tuple[int, int]:
    """(size, mtime_ns) of a file or folder; (-1, -1) where there is none. The per-process
    memos (this module's parsed methods, study's code hashes) are kept while these stay."""
    try:
        st = os.stat(path)
    except OSError:
        return (-1, -1)
    return (st.st_size, st.st_mtime_ns)


def unchanged(stamps) -> bool:
    """Whether every ``(path, size, mtime_ns)`` of ``stamps`` still has that stamp."""
    return all(file_stamp(p) == (size, mtime_ns) for p, size, mtime_ns in stamps)


def method_info(name_or_path: str | Path) -> MethodInfo:
    """Parse a method file (built-in name or path): header, parameters, sources. Parsed
    once per process while its files stay as they were (each call gets its own copy)."""
    key = _memo_key(name_or_path)
    memo = _INFOS.get(key)
    if memo is None or not unchanged(memo[0]):
        info = _parse_method(name_or_path)
        PARSES[key] = PARSES.get(key, 0) + 1
        memo = (_stamps(info), info)
        _INFOS[key] = memo
    info = memo[1]
    return dataclasses.replace(info, params=dict(info.params),
                               ranges=None if info.ranges is None else dict(info.ranges))


def _memo_key(name_or_path: str | Path) -> str:
    return (str(Path(name_or_path).expanduser().resolve()) if is_method_path(name_or_path)
            else f"builtin:{name_or_path}")


def method_version(name_or_path: str | Path) -> tuple[str, tuple[tuple[str, int, int], ...]]:
    """The method's file as of now: its name and the size and mtime_ns of every file its
    program reads (and their folders). Equal versions compose to the same program."""
    return method_snapshot(name_or_path)[1]


def method_snapshot(name_or_path: str | Path
                    ) -> tuple[MethodInfo, tuple[str, tuple[tuple[str, int, int], ...]]]:
    """(:func:`method_info`, :func:`method_version`) from one look at the files: a draw
    reads both, and each look stats every file the method reads."""
    info = method_info(name_or_path)  # parsed again where a file changed
    key = _memo_key(name_or_path)
    return info, (key, _INFOS[key][0])


def _parse_method(name_or_path: str | Path) -> MethodInfo:
    src = load_method(name_or_path)
    tree = method_tree(src)  # also runs the method checks (MethodRefused)
    params: dict[str, int | float | bool] = {}
    declared_in: dict[str, str] = {}  # parameter -> the file that declares it
    own: tuple[str, ...] = ()
    for k, (f, stripped) in enumerate(tree):
        p = parse_params(stripped, f.name)
        if k == 0:
            own = tuple(p)
        for name, value in p.items():
            if name in params:
                raise ShaderError(f"{f.name}: parameter {name!r} declared twice")
            params[name] = value
            declared_in[name] = f.name
    doc = _header(src.text)
    title = doc.splitlines()[0] if doc else src.path.stem if src.path else ""
    m = re.search(r"^Main parameter:\s*(\w+)", doc, re.M)
    main = m.group(1) if m and m.group(1) != "none" else None
    if main is not None and main not in params:
        raise ShaderError(f"{src.name}: main parameter {main!r} is not a parameter")
    frame = tuple(load_builtin(f).path for f in FRAME_FILES)
    # accel.py makes the auxiliary maps (min-depth pyramid, cone map) the frame can bind
    frame += (Path(__file__).with_name("accel.py"),)
    sources = tuple(f.path for f, _ in tree if f.path is not None) + frame
    ranges = param_ranges(params, [_header(f.text) for f, _ in tree])
    _check_defaults(params, ranges, declared_in)
    return MethodInfo(
        name=src.path.stem if is_method_path(name_or_path) else str(name_or_path),
        path=src.path,
        title=title,
        doc=doc,
        params=params,
        own_params=own,
        main_param=main,
        sources=sources,
        ranges=ranges,
        side_entry=defines_side_entry([t for _, t in tree]),
    )


def method_params(name_or_path: str | Path) -> dict[str, int | float | bool]:
    """A method's parameters and their defaults (name -> default)."""
    return dict(method_info(name_or_path).params)


# -- parameter values --------------------------------------------------------------------

@functools.cache
def pom_max_steps() -> int:
    """``POM_MAX_STEPS`` of the frame (``frame.frag.glsl``): every step count is clamped to
    [1, POM_MAX_STEPS] there, so a larger one would run as this many."""
    text = load_builtin("frame.frag.glsl").text
    m = re.search(r"^\s*#\s*define\s+POM_MAX_STEPS\s+(\d+)", text, re.M)
    if m is None:
        raise ShaderError("frame.frag.glsl does not #define POM_MAX_STEPS")
    return int(m.group(1))


_RANGE = re.compile(r"\[\s*([-+\w.]+)\s*,\s*([-+\w.]+)\s*\]")


def _bound(text: str) -> float:
    return float(pom_max_steps()) if text == "POM_MAX_STEPS" else float(text)


def param_ranges(params: dict[str, int | float | bool], headers: list[str]
                 ) -> dict[str, tuple[float, float]]:
    """The inclusive range of each parameter.

    Declared in a file's header, on the parameter's line of its ``Parameters:`` block, as
    ``[lo, hi]`` (numbers or ``POM_MAX_STEPS``), e.g. ``binary_steps  6  halvings (clamped to
    [0, 32])``. An undeclared integer named ``steps`` or ``*_steps`` is a step count: [1,
    POM_MAX_STEPS], or [0, POM_MAX_STEPS] where its default is 0 (0 = adaptive)."""
    ranges: dict[str, tuple[float, float]] = {}
    for doc in headers:
        entries: dict[str, str] = {}  # parameter -> its line and the indented ones after it
        current = None
        for line in doc.splitlines():
            words = line.split()
            if len(words) >= 2 and words[0] in params:
                current = words[0]
                entries.setdefault(current, "")
                entries[current] += " " + line
            elif current and words and line.startswith("   ") and words[0] not in params:
                entries[current] += " " + line  # a continuation line of its description
            else:
                current = None
        for name, text in entries.items():
            m = _RANGE.search(text)
            if m and name not in ranges:
                try:
                    ranges[name] = (_bound(m.group(1)), _bound(m.group(2)))
                except ValueError:
                    pass
    for name, default in params.items():
        if name in ranges or isinstance(default, bool) or not isinstance(default, int):
            continue
        if name == "steps" or name.endswith("_steps"):
            ranges[name] = (0.0 if default == 0 else 1.0, float(pom_max_steps()))
    return ranges


def _shown(bound: float) -> int | float:
    return int(bound) if float(bound).is_integer() else bound


def _check_defaults(params: dict[str, int | float | bool], ranges: dict[str, tuple[float, float]],
                    declared_in: dict[str, str]) -> None:
    """Refuse a default outside its parameter's range, and ``min_steps > max_steps`` by
    default, as a given value is refused (:func:`check_params`): a row records the default
    where no value is given, so the default must be what the shader runs."""
    for name, default in params.items():
        bounds = ranges.get(name)
        if bounds is not None and not isinstance(default, bool) and \
                not bounds[0] <= default <= bounds[1]:
            raise ParamError(f"{declared_in[name]}: parameter {name!r} has default {default!r}: "
                             f"expected a default in [{_shown(bounds[0])}, {_shown(bounds[1])}] "
                             "(the shader clamps it there, so another value would run than "
                             "the one recorded)")
    if "min_steps" in params and "max_steps" in params and \
            params["min_steps"] > params["max_steps"]:
        raise ParamError(f"{declared_in['min_steps']}: defaults min_steps = "
                         f"{params['min_steps']} > max_steps = {params['max_steps']}: expected "
                         "min_steps <= max_steps")


class ParamError(ShaderError):
    """A method parameter value is not one the method takes (name, type or range)."""


def coerce_param(method: str, name: str, default: Any, value: Any) -> int | float | bool:
    """``value`` as the type of the parameter's default; refuse a lossy conversion and an
    integer that a GL ``int`` cannot hold."""
    what = {bool: "true or false", int: "an integer"}.get(type(default), "a finite number")
    bad = ParamError(f"method {method!r}: parameter {name!r} = {value!r}: expected {what}")
    if isinstance(default, bool):
        if isinstance(value, bool) or (not isinstance(value, float) and value in (0, 1)):
            return bool(value)
        raise bad
    if isinstance(value, bool):
        raise bad
    try:
        f = float(value)
    except (TypeError, ValueError, OverflowError):
        raise bad from None
    if not math.isfinite(f):
        raise bad
    if isinstance(default, int):
        if not f.is_integer():
            raise bad
        if not -2**31 <= f < 2**31:
            raise ParamError(f"method {method!r}: parameter {name!r} = {value!r}: expected an "
                             "integer a GL int holds, in [-2147483648, 2147483647]")
        return int(f)
    return f


# A method's own default step count, as a value of its own: not a count (POM's and the
# quadtree's default, steps = 0, adapts to the view angle), and not "no step count" (None:
# a method without a main step parameter). step_params gives it the method's defaults.
DEFAULT_STEPS = "default"


def step_params(method: str | Path | MethodInfo, steps: int | str,
                shadow_steps: bool = False) -> dict[str, int]:
    """The one recipe from a step count to a method's parameters: ``{main_param: steps}``,
    with ``shadow_steps = steps`` too where ``shadow_steps`` is asked for and the method
    declares it (the light march as fine as the view march, as every sweep of the study
    runs it). ``{}`` for a method with no main step parameter, and for
    :data:`DEFAULT_STEPS` (every parameter at its default)."""
    info = method if isinstance(method, MethodInfo) else method_info(method)
    if info.main_param is None or steps == DEFAULT_STEPS:
        return {}
    params = {info.main_param: int(steps)}
    if shadow_steps and "shadow_steps" in info.params:
        params["shadow_steps"] = int(steps)
    return params


def resolve_params(info: MethodInfo, params: dict[str, Any] | None,
                   where: str = "") -> dict[str, Any]:
    """Every parameter of ``info``, ``params`` overriding its defaults: each name known,
    each value of its default's type (:func:`coerce_param`). Ranges are
    :func:`check_params`'s. ``where`` prefixes a message."""
    prefix = f"{where}: " if where else ""
    resolved = dict(info.params)
    for name, value in (params or {}).items():
        if name not in resolved:
            raise ParamError(f"{prefix}method {info.name!r} has no parameter {name!r}; its "
                             f"parameters: {', '.join(resolved) or 'none'}")
        try:
            resolved[name] = coerce_param(info.name, name, resolved[name], value)
        except ParamError as exc:
            raise ParamError(prefix + str(exc)) from None
    return resolved


def check_params(info: MethodInfo, params: dict[str, Any], where: str = "") -> dict[str, Any]:
    """Every parameter of ``info`` (defaults overridden by ``params``), each checked: a known
    name, the right type, inside its range (:func:`param_ranges`), and ``min_steps <=
    max_steps`` where both exist. So what a row or sidecar records is what the shader runs.
    ``where`` prefixes the message (``"--param"``, a preset file)."""
    prefix = f"{where}: " if where else ""
    resolved = resolve_params(info, params, where)
    for name, value in params.items():
        bounds = info.range_of(name)
        v = resolved[name]
        if bounds is not None and not bounds[0] <= v <= bounds[1]:
            lo, hi = (_shown(b) for b in bounds)
            raise ParamError(f"{prefix}method {info.name!r}: parameter {name!r} = {value!r}: "
                             f"expected a value in [{lo}, {hi}] (the shader clamps it there, "
                             "so another value would run as a different one than recorded)")
    if "min_steps" in resolved and "max_steps" in resolved and \
            resolved["min_steps"] > resolved["max_steps"]:
        raise ParamError(f"{prefix}method {info.name!r}: min_steps = {resolved['min_steps']} > "
                         f"max_steps = {resolved['max_steps']}: expected min_steps <= max_steps")
    return resolved
