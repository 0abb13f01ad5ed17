"""The method registry: the folder ``pom_gl/shaders/methods/`` (one ``.glsl`` file each).

A method is named by its file stem (``"pom"``) or given as a path to a user's file. Its
parameters are the scalar uniforms with defaults in the file and in the files it
includes (``shadow.glsl`` adds ``shadow_steps`` and ``shadow_bias``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from pom_gl.glsl import (
    ShaderError,
    SourceFile,
    load_builtin,
    load_user,
    method_tree,
    parse_params,
    shader_root,
)

FRAME_FILES = ("patch.vert.glsl", "frame.frag.glsl", "surface.vert.glsl", "surface_main.glsl")


@dataclass(frozen=True)
class MethodInfo:
    """What a method file declares.

    ``params``: name -> default, in declaration order; ``main_param``: the parameter the
    study sweeps as ``steps`` (None where the method has none); ``sources``: every file the
    composed program reads, frame included, and ``accel.py`` (for cache keys).
    """

    name: str
    path: Path
    title: str
    doc: str
    params: dict[str, int | float | bool]
    own_params: tuple[str, ...]
    main_param: str | None
    sources: tuple[Path, ...]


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


def method_info(name_or_path: str | Path) -> MethodInfo:
    """Parse a method file (built-in name or path): header, parameters, sources."""
    src = load_method(name_or_path)
    tree = method_tree(src)  # also runs the method checks (MethodRefused)
    params: dict[str, int | float | bool] = {}
    own: tuple[str, ...] = ()
    for k, (f, stripped) in enumerate(tree):
        p = parse_params(stripped, f.name)
        if k == 0:
            own = tuple(p)
        for name, value in p.items():
            if name in params:
                raise ShaderError(f"{f.name}: parameter {name!r} declared twice")
            params[name] = value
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
    return MethodInfo(
        name=src.path.stem if is_method_path(name_or_path) else str(name_or_path),
        path=src.path,
        title=title,
        doc=doc,
        params=params,
        own_params=own,
        main_param=main,
        sources=sources,
    )


def method_params(name_or_path: str | Path) -> dict[str, int | float | bool]:
    """A method's parameters and their defaults (name -> default)."""
    return dict(method_info(name_or_path).params)
