"""Shader files: loading, a tiny strict preprocessor, and the method-file checks.

Every GLSL program of pom_gl is made of files under ``pom_gl/shaders/`` (read through
:mod:`importlib.resources`, cached) plus, for a user's method, the user's own file. The
preprocessor here is all there is between the files and the GL compiler:

* ``#include "name.glsl"`` is resolved relative to the including file, then relative to
  ``pom_gl/shaders/``; includes nest at most :data:`MAX_INCLUDE_DEPTH` deep and a cycle is
  an error naming the chain. ``#include <method>`` in the frame marks where the method file
  goes.
* ``#line`` is injected around every included file, so a compile error names the right
  file and line: file number ``S`` line ``L`` is compiled as line ``S * LINE_BASE + L``
  (source string ``S``), and :func:`map_log` turns the GL log's locations back into
  ``path:L:col``.
* A ``#define`` override (``defines={"NAME": value}``) replaces the value of an existing
  ``#define NAME``; an override for a name no file defines is an error.

Method files (and the files they include) are also checked and guarded:

* they may not touch a sampler: no ``texture*``/``texelFetch*``/``image*`` built-in, no
  ``sampler*`` type, no identifier starting with ``_pom`` (the frame's private names),
  no ``#version``; heights are read only through the frame's counting ``fetchDepth(uv)``;
* every ``uniform`` they declare is a scalar parameter with a default
  (``uniform int steps = 32;``), which :func:`parse_params` lists;
* every ``for``/``while``/``do`` loop condition is rewritten to ``(cond) && _pom_tick()``,
  a per-fragment iteration budget in the frame, so no method file can hang the GPU.

Comments are blanked (newlines kept) before anything else, so line numbers never move.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.resources
import re
from dataclasses import dataclass, field
from pathlib import Path

MAX_INCLUDE_DEPTH = 8
METHOD_MARKER = "<method>"

# Identifiers a method file may not use: every sampling built-in, every sampler or image
# type, and the frame's private names.
_FORBIDDEN = re.compile(
    r"\b("
    r"texture\w*|texelFetch\w*|textureSize\w*|image(?:Load|Store|Size|Atomic\w*)"
    r"|[iu]?sampler\w*|[iu]?image[123]D\w*|[iu]?imageCube\w*|[iu]?image2DRect|[iu]?imageBuffer"
    r"|_pom\w*"
    r")\b"
)
_UNIFORM = re.compile(r"\buniform\b([^;]*);", re.S)
_PARAM = re.compile(r"^\s*(int|uint|float|bool)\s+([A-Za-z_]\w*)\s*=\s*([^;]+?)\s*$", re.S)
_INCLUDE = re.compile(r'^\s*#\s*include\s+(?:"([^"]+)"|(<method>))\s*$')
_DEFINE = re.compile(r"^(\s*#\s*define\s+)([A-Za-z_]\w*)(\s+.*)?$")
_LOG_LOC = re.compile(r"\b(\d+):(\d+)\((\d+)\)")


class ShaderError(RuntimeError):
    """A shader file cannot be composed (missing include, cycle, bad override)."""


class MethodRefused(ShaderError):
    """A method file breaks the plug-in rules (reads a sampler, uniform without default)."""


class ShaderCompileError(ShaderError):
    """The GL compiler rejected a program; the message names file and line."""


@dataclass(frozen=True)
class SourceFile:
    """One shader file: a display name (path), its text and whether it is built in."""

    name: str
    text: str
    builtin: bool
    path: Path | None = None


@dataclass
class Composed:
    """A composed program source and the map from GLSL source-string numbers to files."""

    source: str
    files: list[SourceFile] = field(default_factory=list)

    def key(self) -> str:
        """Content hash of the final source (program cache key)."""
        return hashlib.sha256(self.source.encode()).hexdigest()


def shader_root():
    """The ``pom_gl/shaders`` folder as an importlib.resources Traversable."""
    return importlib.resources.files("pom_gl") / "shaders"


@functools.cache
def _read_builtin(rel: str) -> str:
    node = shader_root()
    for part in rel.split("/"):
        node = node / part
    if not node.is_file():
        raise FileNotFoundError(rel)
    return node.read_text(encoding="utf-8")


def builtin_path(rel: str) -> Path:
    """A filesystem path for a built-in shader (for messages and cache keys)."""
    return Path(str(shader_root())) / rel


def load_builtin(rel: str) -> SourceFile:
    """A file under ``pom_gl/shaders/`` by its relative name (``"methods/pom.glsl"``)."""
    try:
        text = _read_builtin(rel)
    except FileNotFoundError:
        raise ShaderError(f"no built-in shader file {rel!r} under {builtin_path('')}") from None
    return SourceFile(name=str(builtin_path(rel)), text=text, builtin=True, path=builtin_path(rel))


def load_user(path: str | Path) -> SourceFile:
    """A user's shader file from disk."""
    p = Path(path).expanduser().resolve()
    if not p.is_file():
        raise ShaderError(f"method file {p} does not exist")
    return SourceFile(name=str(p), text=p.read_text(encoding="utf-8"), builtin=False, path=p)


@functools.lru_cache(maxsize=256)
def strip_comments(text: str) -> str:
    """Blank ``//`` and ``/* */`` comments, keeping every newline where it was."""
    out: list[str] = []
    i, n = 0, len(text)
    while i < n:
        if text.startswith("//", i):
            j = text.find("\n", i)
            j = n if j < 0 else j
            out.append(" " * (j - i))
            i = j
        elif text.startswith("/*", i):
            j = text.find("*/", i + 2)
            j = n if j < 0 else j + 2
            out.append("".join(c if c == "\n" else " " for c in text[i:j]))
            i = j
        else:
            out.append(text[i])
            i += 1
    return "".join(out)


def _line_of(text: str, pos: int) -> int:
    return text.count("\n", 0, pos) + 1


def check_method_text(src: SourceFile, stripped: str) -> None:
    """Refuse a method-side file that reads a sampler or breaks the parameter rule."""
    for lineno, line in enumerate(stripped.split("\n"), start=1):
        if _INCLUDE.match(line):
            continue
        if re.match(r"^\s*#\s*version\b", line):
            raise MethodRefused(f"{src.name}:{lineno}: a method file must not contain #version "
                                "(the frame sets it)")
        m = _FORBIDDEN.search(line)
        if m:
            word = m.group(1)
            if word.startswith("_pom"):
                why = f"uses `{word}`, a private name of the frame (names starting with _pom are reserved)"
            else:
                why = (f"uses `{word}`: method files may not read the height texture or any "
                       "sampler directly")
            raise MethodRefused(
                f"{src.name}:{lineno}: method file refused: {why}. Read heights only through "
                "the frame's fetchDepth(uv), which counts every fetch (docs/methods.md)."
            )
        if "##" in line:
            raise MethodRefused(f"{src.name}:{lineno}: token pasting (##) is not allowed in "
                                "method files")
    for m in _UNIFORM.finditer(stripped):
        decl = m.group(1)
        if not _PARAM.match(decl):
            raise MethodRefused(
                f"{src.name}:{_line_of(stripped, m.start())}: method parameters must be scalar "
                f"uniforms with a default, like `uniform int steps = 32;` (got `uniform{decl};`)"
            )


_REQUIRED = {
    "parallax": (re.compile(r"\bvec3\s+parallax\s*\("),
                 "vec3 parallax(vec2 uv, vec3 viewTS, float depthScale)"),
    "shadow": (re.compile(r"\bfloat\s+shadow\s*\("),
               "float shadow(vec2 uv, float depth, vec3 lightTS, float depthScale)"),
}


def check_interface(method: SourceFile, texts: list[str]) -> None:
    """Refuse a method whose files do not define both interface functions."""
    for name, (pattern, signature) in _REQUIRED.items():
        if not any(pattern.search(t) for t in texts):
            raise MethodRefused(f"{method.name}: a method file must define `{signature}` "
                                f"(itself or in a file it includes); no `{name}` found")


def parse_params(stripped: str) -> dict[str, int | float | bool]:
    """Scalar uniforms with defaults in a (comment-stripped) method-side file, in order."""
    params: dict[str, int | float | bool] = {}
    for m in _UNIFORM.finditer(stripped):
        pm = _PARAM.match(m.group(1))
        if not pm:
            continue
        typ, name, value = pm.groups()
        value = value.strip()
        try:
            if typ == "bool":
                if value not in ("true", "false"):
                    raise ValueError(value)
                params[name] = value == "true"
            elif typ in ("int", "uint"):
                params[name] = int(value.rstrip("uU"), 0)
            else:
                params[name] = float(value.rstrip("fF"))
        except ValueError:
            raise MethodRefused(f"default of uniform {name!r} must be a literal, got {value!r}") from None
    return params


def _match_paren(text: str, open_pos: int) -> int:
    """Index of the ``)`` matching the ``(`` at ``open_pos``."""
    depth = 0
    for k in range(open_pos, len(text)):
        c = text[k]
        if c == "(":
            depth += 1
        elif c == ")":
            depth -= 1
            if depth == 0:
                return k
    raise ShaderError("unbalanced parentheses in a loop header")


def _split_top(text: str, sep: str) -> list[str]:
    parts, depth, last = [], 0, 0
    for k, c in enumerate(text):
        if c in "([{":
            depth += 1
        elif c in ")]}":
            depth -= 1
        elif c == sep and depth == 0:
            parts.append(text[last:k])
            last = k + 1
    parts.append(text[last:])
    return parts


@functools.lru_cache(maxsize=256)
def guard_loops(stripped: str) -> str:
    """Rewrite every loop condition to ``(cond) && _pom_tick()`` (newlines untouched)."""
    out, pos = [], 0
    for m in re.finditer(r"\b(for|while)\s*\(", stripped):
        if m.start() < pos:
            continue
        open_pos = m.end() - 1
        close = _match_paren(stripped, open_pos)
        inner = stripped[open_pos + 1 : close]
        if m.group(1) == "for":
            parts = _split_top(inner, ";")
            if len(parts) != 3:
                # not a loop header we understand; leave it to the compiler
                continue
            cond = parts[1] if parts[1].strip() else " true"
            new_inner = f"{parts[0]}; ({cond}) && _pom_tick();{parts[2]}"
        else:
            new_inner = f"({inner}) && _pom_tick()"
        out.append(stripped[pos : open_pos + 1])
        out.append(new_inner)
        pos = close
    out.append(stripped[pos:])
    return "".join(out)


LINE_BASE = 1_000_000  # file k's line L is compiled as line k * LINE_BASE + L


def _line_directive(line: int, sid: int) -> str:
    # The file is encoded in the line number as well as the source-string number: Mesa
    # reports some errors (overload resolution) with source string 0 but the right line.
    return f"#line {sid * LINE_BASE + line} {sid}"


class _Composer:
    def __init__(self, method: SourceFile | None, defines: dict[str, object] | None):
        self.method = method
        self.files: list[SourceFile] = []
        self.index: dict[str, int] = {}
        self.defines = {k: str(v) for k, v in (defines or {}).items()}
        self.defined: set[str] = set()

    def _id(self, src: SourceFile) -> int:
        if src.name not in self.index:
            self.index[src.name] = len(self.files)
            self.files.append(src)
        return self.index[src.name]

    def _resolve(self, name: str, including: SourceFile) -> SourceFile:
        if including.path is not None and not including.builtin:
            cand = (including.path.parent / name).resolve()
            if cand.is_file():
                return load_user(cand)
        if including.builtin and including.path is not None:
            rel_dir = including.path.parent.relative_to(builtin_path(""))
            rel = (rel_dir / name).as_posix()
            rel = rel[2:] if rel.startswith("./") else rel
            try:
                return load_builtin(rel)
            except ShaderError:
                pass
        return load_builtin(name)

    def expand(self, src: SourceFile, chain: tuple[str, ...], method_side: bool) -> list[str]:
        if src.name in chain:
            cycle = " -> ".join([*chain[chain.index(src.name):], src.name])
            raise ShaderError(f"#include cycle: {cycle}")
        if len(chain) > MAX_INCLUDE_DEPTH:
            raise ShaderError(f"#include nested deeper than {MAX_INCLUDE_DEPTH}: "
                              + " -> ".join([*chain, src.name]))
        sid = self._id(src)
        text = strip_comments(src.text)
        if method_side:
            check_method_text(src, text)
            text = guard_loops(text)
        lines = text.split("\n")
        out: list[str] = []
        start = 0
        if not chain:  # root file: keep #version first
            first = lines[0] if lines else ""
            if not re.match(r"^\s*#\s*version\b", first):
                raise ShaderError(f"{src.name}:1: a program's root file must start with #version")
            out.append(first)
            start = 1
        out.append(_line_directive(start + 1, sid))
        for k in range(start, len(lines)):
            line = lines[k]
            m = _INCLUDE.match(line)
            if m:
                if m.group(2):
                    if self.method is None:
                        raise ShaderError(f"{src.name}:{k + 1}: #include <method> without a method")
                    child, child_method_side = self.method, True
                else:
                    try:
                        child = self._resolve(m.group(1), src)
                    except ShaderError as exc:
                        raise ShaderError(f"{src.name}:{k + 1}: cannot #include "
                                          f"{m.group(1)!r}: {exc}") from None
                    child_method_side = method_side
                out.extend(self.expand(child, (*chain, src.name), child_method_side))
                out.append(_line_directive(k + 2, sid))
                continue
            d = _DEFINE.match(line)
            if d:
                self.defined.add(d.group(2))
                if d.group(2) in self.defines:
                    line = f"{d.group(1)}{d.group(2)} {self.defines[d.group(2)]}"
            out.append(line)
        return out


def compose(root: SourceFile, method: SourceFile | None = None,
            defines: dict[str, object] | None = None) -> Composed:
    """Expand ``root`` (a frame file) with its includes and, at ``#include <method>``, the
    method file; returns the source and the file table for :func:`map_log`."""
    c = _Composer(method, defines)
    lines = c.expand(root, (), method_side=False)
    unknown = set(c.defines) - c.defined
    if unknown:
        raise ShaderError(f"unknown #define override(s) {sorted(unknown)}; the files define "
                          f"{sorted(c.defined)}")
    return Composed(source="\n".join(lines) + "\n", files=c.files)


def method_tree(method: SourceFile) -> list[tuple[SourceFile, str]]:
    """The method file and every file it includes (depth first), each with its stripped
    text, after the method checks. Used to list parameters."""
    seen: list[tuple[SourceFile, str]] = []
    c = _Composer(method, None)

    def walk(src: SourceFile, chain: tuple[str, ...]) -> None:
        if src.name in chain:
            raise ShaderError("#include cycle: " + " -> ".join([*chain, src.name]))
        if len(chain) > MAX_INCLUDE_DEPTH:
            raise ShaderError(f"#include nested deeper than {MAX_INCLUDE_DEPTH}: "
                              + " -> ".join([*chain, src.name]))
        text = strip_comments(src.text)
        check_method_text(src, text)
        if all(s.name != src.name for s, _ in seen):
            seen.append((src, text))
        for k, line in enumerate(text.split("\n")):
            m = _INCLUDE.match(line)
            if m and m.group(1):
                try:
                    child = c._resolve(m.group(1), src)
                except ShaderError as exc:
                    raise ShaderError(f"{src.name}:{k + 1}: cannot #include {m.group(1)!r}: "
                                      f"{exc}") from None
                walk(child, (*chain, src.name))

    walk(method, ())
    check_interface(method, [t for _, t in seen])
    return seen


def map_log(log: str, files: list[SourceFile], max_errors: int = 8) -> str:
    """Rewrite ``S:L(C)`` locations of a GL info log into ``path:L:C``; keep the error
    lines (not warnings, not overload candidate lists), at most ``max_errors``."""

    def repl(m: re.Match) -> str:
        _, line, col = (int(g) for g in m.groups())
        sid, line = divmod(line, LINE_BASE)
        if sid < len(files):
            return f"{files[sid].name}:{line}:{col}"
        return m.group(0)

    lines = [ln for ln in log.splitlines() if "error" in ln and not re.search(r"error:\s{2,}", ln)]
    lines = [ln for ln in lines if _LOG_LOC.search(ln)] or [ln for ln in log.splitlines() if ln]
    more = len(lines) - max_errors
    out = [_LOG_LOC.sub(repl, ln) for ln in lines[:max_errors]]
    if more > 0:
        out.append(f"... and {more} more")
    return "\n".join(out)
