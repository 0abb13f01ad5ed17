"""Shader files: loading, a tiny strict preprocessor, and the method-file checks.

Every GLSL program of pom_gl is made of files under ``pom_gl/shaders/`` (read through
:mod:`importlib.resources`, cached) plus, for a user's method, the user's own files. The
preprocessor here is all there is between the files and the GL compiler:

* ``#include "name.glsl"`` in a built-in file is resolved relative to that file, then
  relative to ``pom_gl/shaders/``. In a user's file it resolves only to a file inside the
  method file's own folder (after symlinks and ``..``) or to a built-in file; an absolute
  path, or one that leads out of the folder, is refused before anything is read
  (:class:`MethodRefused`). Includes nest at most :data:`MAX_INCLUDE_DEPTH` deep and a
  cycle is an error naming the chain. ``#include <method>`` in the frame marks where the
  method file goes.
* A user's file is read only if it is UTF-8 text without NUL bytes and at most
  :data:`MAX_SOURCE_BYTES` long.
* ``#line`` is injected around every included file, so a compile error names the right
  file and line: file number ``S`` line ``L`` is compiled as line ``S * LINE_BASE + L``
  (source string ``S``), and :func:`map_log` turns the GL log's locations back into
  ``path:L:col``.
* A ``#define`` override (``defines={"NAME": value}``) replaces the value of an existing
  ``#define NAME``; an override for a name no file defines is an error.

Every file is first turned into what the GLSL preprocessor itself would see
(:func:`logical_text`: line endings made ``\\n``, backslash-newline continuations joined,
comments blanked; newlines kept, so line numbers never move), and that text is what the GL
compiler gets. Method files (and the files they include) are then checked and guarded:

* they may not touch a sampler: no ``texture*``/``texelFetch*``/``image*`` built-in, no
  ``sampler*`` type, no identifier starting with ``_pom`` (the frame's private names),
  no ``#version``; heights are read only through the frame's counting ``fetchDepth(uv)``;
* every ``uniform`` they declare is a scalar parameter with a default
  (``uniform int steps = 32;``), which :func:`parse_params` lists;
* every ``for``/``while`` loop condition (the ``while`` of a ``do``-loop too) is rewritten
  to ``(cond) && _pom_tick()``, a per-fragment iteration budget in the frame, so no method
  file can hang the GPU. The rewrite is made on the text, so the checks make the text and
  the preprocessed program agree on every loop: no preprocessor directive may contain a
  loop keyword (no macro names or expands to ``for``/``while``/``do``), a macro body's
  parentheses balance (it cannot break a condition's grouping), the frame's macros
  (``POM_LOOP_BUDGET``, ...) may not be redefined, ``##`` is refused, and every
  ``for``/``while`` is followed by its parenthesized header written out in the file, a
  ``for`` header with its two ``;``.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.resources
import re
from dataclasses import dataclass, field
from pathlib import Path

from pom_gl.glsl_bounds import ExpansionTooLarge, measure_method_side

MAX_INCLUDE_DEPTH = 8
METHOD_MARKER = "<method>"
MAX_SOURCE_BYTES = 256 * 1024  # a user's shader file (method or include) may be this long
LOOP_KEYWORDS = ("for", "while", "do")
# Macros a method defines for the frame to read (``#ifdef METHOD_NORMAL``: the method's own
# shading normal, docs/methods.md); every other macro of a method ends with its text.
METHOD_HOOKS = frozenset({"METHOD_NORMAL"})

# Identifiers a method file may not use: every sampling built-in, every sampler or image
# type, and the frame's private names.
_FORBIDDEN = re.compile(
    r"\b("
    r"texture\w*|texelFetch\w*|textureSize\w*|image(?:Load|Store|Size|Atomic\w*)"
    r"|[iu]?sampler\w*|[iu]?image[123]D\w*|[iu]?imageCube\w*|[iu]?image2DRect|[iu]?imageBuffer"
    r"|_pom\w*"
    r")\b"
)
# The sampling built-ins and the sampler and image types of GLSL 4.5 (and the old
# texture2D family): an identifier of _FORBIDDEN that is none of these merely uses a
# reserved prefix (`textureScale`).
_SAMPLING_BUILTINS = frozenset(
    "texture textureProj textureLod textureOffset textureProjOffset textureLodOffset "
    "textureProjLod textureProjLodOffset textureGrad textureGradOffset textureProjGrad "
    "textureProjGradOffset textureGather textureGatherOffset textureGatherOffsets "
    "textureSize textureQueryLod textureQueryLevels textureSamples texelFetch "
    "texelFetchOffset texture1D texture1DProj texture1DLod texture1DProjLod texture2D "
    "texture2DProj texture2DLod texture2DProjLod texture3D texture3DProj texture3DLod "
    "texture3DProjLod textureCube textureCubeLod imageLoad imageStore imageSize "
    "imageSamples imageAtomicAdd imageAtomicMin imageAtomicMax imageAtomicAnd imageAtomicOr "
    "imageAtomicXor imageAtomicExchange imageAtomicCompSwap".split()
)
_SAMPLER_TYPE = re.compile(
    r"[iu]?(sampler|image)(1D|2D|3D|Cube|2DRect|Buffer|1DArray|2DArray|CubeArray|2DMS"
    r"|2DMSArray)?(Shadow)?"
)
_UNIFORM = re.compile(r"\buniform\b([^;]*);", re.S)
_PARAM = re.compile(r"^\s*(int|uint|float|bool)\s+([A-Za-z_]\w*)\s*=\s*([^;]+?)\s*$", re.S)
_INCLUDE = re.compile(r'^\s*#\s*include\s+(?:"([^"]+)"|(<method>))\s*$')
_DEFINE = re.compile(r"^(\s*#\s*define\s+)([A-Za-z_]\w*)(\s+.*)?$")
_ANY_INCLUDE = re.compile(r"^\s*#\s*include\b")
_DIRECTIVE = re.compile(r"^\s*#")
_MACRO = re.compile(r"^\s*#\s*(define|undef)\s+([A-Za-z_]\w*)(.*)$")
_LOOP_TOKEN = re.compile(r"\b(for|while|do)\b")
_OPEN_PAREN = re.compile(r"\s*\(")
_LOG_LOC = re.compile(r"\b(\d+):(\d+)\((\d+)\)")


class ShaderError(RuntimeError):
    """A shader file cannot be composed (missing include, cycle, bad override)."""


class MethodRefused(ShaderError):
    """A method file breaks the plug-in rules (reads a sampler, uniform without default)."""


def refused(where: str | Path, why: str) -> MethodRefused:
    """The one form of a refusal: ``FILE[:LINE]: method file refused: WHY``."""
    return MethodRefused(f"{where}: method file refused: {why}")


class ShaderCompileError(ShaderError):
    """The GL compiler rejected a program; the message names file and line."""


@dataclass(frozen=True)
class SourceFile:
    """One shader file: a display name (path), its text and whether it is built in.

    ``root``: for a user's file, the folder its quoted includes must stay inside (the
    method file's own folder, inherited by the files it includes)."""

    name: str
    text: str
    builtin: bool
    path: Path | None = None
    root: Path | None = None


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


def _builtin_parts(rel: str) -> tuple[str, ...] | None:
    """The parts of a built-in name, or None where it is not a plain relative path under
    ``pom_gl/shaders/`` (absolute, ``..``, a backslash)."""
    if not rel or rel.startswith("/") or "\\" in rel:
        return None
    parts = tuple(p for p in rel.split("/") if p not in ("", "."))
    return None if not parts or ".." in parts else parts


@functools.cache
def _read_builtin(rel: str) -> str:
    parts = _builtin_parts(rel)
    if parts is None:
        raise FileNotFoundError(rel)
    node = shader_root()
    for part in parts:
        node = node / part
    if not node.is_file():
        raise FileNotFoundError(rel)
    return node.read_text(encoding="utf-8")


def builtin_name(src: SourceFile) -> str | None:
    """The name of a built-in file under ``pom_gl/shaders/`` (``"methods/relief.glsl"``),
    None for a user's file."""
    if not src.builtin or src.path is None:
        return None
    return src.path.relative_to(builtin_path("")).as_posix()


# The built-in files that are methods (a whole answer), not the library a method may use
BUILTIN_METHOD_FOLDERS = ("methods/", "curved/")


def builtin_path(rel: str) -> Path:
    """A filesystem path for a built-in shader (for messages and cache keys)."""
    return Path(str(shader_root())) / rel


def load_builtin(rel: str) -> SourceFile:
    """A file under ``pom_gl/shaders/`` by its relative name (``"methods/pom.glsl"``); a
    name with ``..`` or an absolute one is no built-in."""
    try:
        text = _read_builtin(rel)
    except FileNotFoundError:
        raise ShaderError(f"no built-in shader file {rel!r} under {builtin_path('')}") from None
    return SourceFile(name=str(builtin_path(rel)), text=text, builtin=True, path=builtin_path(rel))


def _line_of_bytes(data: bytes, pos: int) -> int:
    return data.count(b"\n", 0, pos) + 1


def read_user_text(path: Path) -> str:
    """The text of a user's shader file. Refused (one line naming the file and the limit)
    when it is over :data:`MAX_SOURCE_BYTES`, binary (a NUL byte) or not UTF-8; at most
    ``MAX_SOURCE_BYTES + 1`` bytes are read. A UTF-8 byte-order mark is dropped."""
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_SOURCE_BYTES + 1)
    except OSError as exc:
        raise ShaderError(f"{path}: cannot read the file ({exc.strerror})") from None
    if len(data) > MAX_SOURCE_BYTES:
        raise refused(path, f"the file is {path.stat().st_size} bytes, over the "
                            f"{MAX_SOURCE_BYTES} byte ({MAX_SOURCE_BYTES // 1024} KiB) limit of "
                            "a shader file (MAX_SOURCE_BYTES)")
    nul = data.find(b"\0")
    if nul >= 0:
        raise refused(f"{path}:{_line_of_bytes(data, nul)}",
                      f"a binary file (a NUL byte at byte offset {nul}); a shader file must "
                      "be UTF-8 text")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise refused(f"{path}:{_line_of_bytes(data, exc.start)}",
                      f"not UTF-8 text (an invalid byte at byte offset {exc.start}); a "
                      "shader file must be UTF-8 text") from None
    return text.removeprefix("\ufeff")


def load_user(path: str | Path, root: Path | None = None) -> SourceFile:
    """A user's shader file from disk (symlinks resolved); ``root``: the folder its quoted
    includes must stay inside (default: its own folder)."""
    p = Path(path).expanduser().resolve()
    if not p.exists():
        raise ShaderError(f"method file {p} does not exist")
    if not p.is_file():
        raise ShaderError(f"method file {p} is not a regular file")
    return SourceFile(name=str(p), text=read_user_text(p), builtin=False, path=p,
                      root=root if root is not None else p.parent)


def join_continuations(text: str) -> str:
    """Join backslash-newline continuations, as the GLSL preprocessor does before anything
    else; the removed newlines follow the joined line, so later lines keep their numbers."""
    if "\\\n" not in text:
        return text
    out: list[str] = []
    joined: list[str] = []
    for line in text.split("\n"):
        if line.endswith("\\"):
            joined.append(line[:-1])
            continue
        out.append("".join(joined) + line)
        out.extend([""] * len(joined))
        joined = []
    if joined:  # a continuation at the very end of the file
        out.append("".join(joined))
        out.extend([""] * (len(joined) - 1))
    return "\n".join(out)


@functools.lru_cache(maxsize=256)
def logical_text(text: str) -> str:
    """What the GLSL preprocessor sees of a file, line for line: ``\\r\\n`` and ``\\r``
    made ``\\n``, continuations joined (:func:`join_continuations`), comments blanked
    (:func:`strip_comments`). This text, not the file, is what the GL compiler gets."""
    if "\r" in text:
        text = text.replace("\r\n", "\n").replace("\r", "\n")
    return strip_comments(join_continuations(text))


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


@functools.cache
def frame_macros() -> frozenset[str]:
    """The macros the frame defines (``POM_LOOP_BUDGET``, ...): no method file may redefine
    or undefine them."""
    text = logical_text(_read_builtin("frame.frag.glsl"))
    return frozenset(m.group(2) for m in map(_MACRO.match, text.split("\n")) if m)


# The frame's files (the fragment stage around a method): every identifier they use is the
# frame's, and so are their inputs and outputs.
FRAME_FRAGMENT_FILES = ("frame.frag.glsl", "surface_main.glsl")
# The interface a method defines for the frame to call (docs/methods.md).
INTERFACE_NAMES = frozenset({"parallax", "shadow", "methodNormal"})
# Fragment outputs GLSL itself declares: a method may write none of them.
_BUILTIN_OUTPUTS = frozenset({"gl_FragDepth", "gl_SampleMask", "gl_FragColor", "gl_FragData"})
_IDENT = re.compile(r"[A-Za-z_]\w*")
_STAGE_IO = re.compile(r"^\s*(?:layout\s*\([^)]*\)\s*)?(?:(?:flat|smooth|noperspective)\s+)?"
                       r"(?:in|out)\s+\w+\s+([A-Za-z_]\w*)\s*;", re.M)
# Storage qualifiers a method file may not use at file scope (the frame's inputs, outputs).
_STORAGE = ("in", "out", "inout", "buffer", "shared")
# A token of GLSL for the declaration scan (identifiers, numbers, punctuation).
_SCAN_TOKEN = re.compile(r"[A-Za-z_]\w*|\.?\d[\w.]*|\S")


_CALL = re.compile(r"\b([A-Za-z_]\w*)\s*\(")


@functools.cache
def frame_identifiers() -> frozenset[str]:
    """The names the frame's fragment files declare at file scope (functions, globals,
    uniforms, inputs, outputs) or call (their own functions, GLSL's built-in functions and
    constructors): a method may call the frame's public functions, but may not declare
    anything at file scope, or define a macro, by one of these names. (A method's local
    variables and parameters may take any name: they cannot reach the frame.)"""
    names: set[str] = set()
    for rel in FRAME_FRAGMENT_FILES:
        text = logical_text(_read_builtin(rel))
        names.update(name for name, _ in _file_scope_declarations(text))
        names.update(_CALL.findall("\n".join(
            "" if _DIRECTIVE.match(ln) else ln for ln in text.split("\n"))))
    return frozenset(names - set(_STORAGE))


@functools.cache
def reserved_names() -> frozenset[str]:
    """The names a method file may not even mention: the frame's inputs and outputs (its
    render targets, which carry the fetch counts the grader scores) and GLSL's own fragment
    outputs. Names starting with ``_pom`` (the frame's counters, samplers and uniforms) are
    refused by :data:`_FORBIDDEN`."""
    names = set(_BUILTIN_OUTPUTS)
    for rel in FRAME_FRAGMENT_FILES:
        names.update(_STAGE_IO.findall(logical_text(_read_builtin(rel))))
    return frozenset(names)


def _file_scope_declarations(stripped: str):
    """(name, offset) of each name declared at file scope of a :func:`logical_text`
    (functions, variables, structs): an identifier after a type or qualifier word, at brace
    and paren depth 0, followed by ``(``, ``=``, ``;``, ``,``, ``[`` or ``{``.
    Preprocessor lines are skipped."""
    text = "\n".join("" if _DIRECTIVE.match(ln) else ln for ln in stripped.split("\n"))
    braces = parens = 0
    prev = ""
    for m in _SCAN_TOKEN.finditer(text):
        tok = m.group(0)
        if tok == "{":
            braces += 1
        elif tok == "}":
            braces -= 1
        elif tok == "(":
            parens += 1
        elif tok == ")":
            parens -= 1
        if braces == 0 and parens == 0 and _IDENT.fullmatch(tok):
            if tok in _STORAGE:  # a storage qualifier at file scope: yielded to be refused
                yield tok, m.start()
            elif _IDENT.fullmatch(prev):
                nxt = _SCAN_TOKEN.match(text, _skip_space(text, m.end()))
                if nxt and nxt.group(0) in ("(", "=", ";", ",", "[", "{"):
                    yield tok, m.start()
        prev = tok


def _skip_space(text: str, pos: int) -> int:
    while pos < len(text) and text[pos].isspace():
        pos += 1
    return pos


def check_frame_names(src: SourceFile, stripped: str) -> None:
    """Refuse a method-side file that could reach the frame by name: one that mentions the
    frame's outputs or inputs (:func:`reserved_names`), writes a ``layout`` or declares a
    shader input or output, or declares at file scope a function or variable named like
    anything of the frame (:func:`frame_identifiers`: its counters, its public functions,
    the built-in functions it calls after the method), other than the interface itself."""
    for lineno, line in enumerate(stripped.split("\n"), start=1):
        if _DIRECTIVE.match(line):
            continue
        for word in _IDENT.findall(line):
            if word in reserved_names():
                raise refused(f"{src.name}:{lineno}", f"uses `{word}`, an output or input of "
                              "the frame: a method returns its answer only through parallax() "
                              "and shadow(), and the frame writes the buffers (docs/methods.md)")
            if word == "layout":
                raise refused(f"{src.name}:{lineno}", "a method file may not write `layout`: "
                              "the frame declares the shader's inputs and outputs")
    for name, pos in _file_scope_declarations(stripped):
        where = f"{src.name}:{_line_of(stripped, pos)}"
        if name in _STORAGE:
            raise refused(where, f"a file-scope `{name}` declaration: a method file may not "
                                 "declare shader inputs, outputs or buffers (the frame does)")
        if name in frame_identifiers() and name not in INTERFACE_NAMES:
            raise refused(where, f"declares `{name}`, a name of the frame (a function, "
                                 "variable or built-in function the frame uses): a method may "
                                 "call the frame's functions but may not declare or redefine "
                                 "them; rename it (docs/methods.md)")


def _forbidden_why(word: str) -> str:
    if word.startswith("_pom"):
        return (f"uses `{word}`, a private name of the frame (names starting with _pom are "
                "reserved)")
    if word in _SAMPLING_BUILTINS or _SAMPLER_TYPE.fullmatch(word):
        return (f"uses `{word}`: method files may not read the height texture or any sampler "
                "directly. Read heights only through the frame's fetchDepth(uv), which counts "
                "every fetch (docs/methods.md)")
    prefix = next(p for p in ("texture", "texelFetch", "isampler", "usampler", "sampler",
                              "iimage", "uimage", "image") if word.startswith(p))
    return (f"the name `{word}` starts with `{prefix}`, a prefix reserved in method files for "
            "GLSL's sampling built-ins and sampler types; rename it (docs/methods.md)")


def _balanced(text: str) -> bool:
    depth = 0
    for c in text:
        depth += (c == "(") - (c == ")")
        if depth < 0:
            return False
    return depth == 0


def _check_directive(src: SourceFile, lineno: int, line: str) -> None:
    """The rules for one preprocessor line of a method-side file."""
    where = f"{src.name}:{lineno}"
    if re.match(r"^\s*#\s*version\b", line):
        raise refused(where, "a method file must not contain #version (the frame sets it)")
    if _ANY_INCLUDE.match(line) and not _INCLUDE.match(line):
        raise refused(where, 'the only include a method file may write is #include "name.glsl"')
    if _INCLUDE.match(line):
        return
    kw = _LOOP_TOKEN.search(line)
    if kw:
        raise refused(where, f"a preprocessor line may not contain the loop keyword "
                             f"`{kw.group(1)}`: no macro may name or hide a loop, which the "
                             "loop budget must see written out (docs/methods.md)")
    m = _MACRO.match(line)
    if m and m.group(2) in frame_macros():
        raise refused(where, f"#{m.group(1)} {m.group(2)}: the frame's macros "
                             f"({', '.join(sorted(frame_macros()))}) may not be redefined")
    if m and m.group(2) not in METHOD_HOOKS | INTERFACE_NAMES and (
            m.group(2) in frame_identifiers() or m.group(2) in reserved_names()):
        raise refused(where, f"#{m.group(1)} {m.group(2)}: `{m.group(2)}` is a name of the "
                             "frame (its outputs, counters, functions, or a built-in it "
                             "calls); a method file may not redefine it")
    if m and m.group(1) == "define" and not _balanced(m.group(3)):
        raise refused(where, f"the parentheses of macro {m.group(2)} do not balance: a macro "
                             "may not break the grouping of a loop condition")


def check_method_text(src: SourceFile, stripped: str) -> None:
    """Refuse a method-side file (its :func:`logical_text`) that reads a sampler, breaks the
    parameter rule, or could hide a loop from the loop budget (:func:`guard_loops`)."""
    for lineno, line in enumerate(stripped.split("\n"), start=1):
        if _DIRECTIVE.match(line):
            _check_directive(src, lineno, line)
            if _INCLUDE.match(line):
                continue
        m = _FORBIDDEN.search(line)
        if m:
            raise refused(f"{src.name}:{lineno}", _forbidden_why(m.group(1)))
        if "##" in line:
            raise refused(f"{src.name}:{lineno}", "token pasting (##) is not allowed in "
                                                 "method files")
    for m in _UNIFORM.finditer(stripped):
        decl = m.group(1)
        if not _PARAM.match(decl):
            raise refused(
                f"{src.name}:{_line_of(stripped, m.start())}", "method parameters must be "
                f"scalar uniforms with a default, like `uniform int steps = 32;` (got "
                f"`uniform{decl};`)"
            )
    check_frame_names(src, stripped)
    guard_loops(stripped, src.name)  # refuses a loop it cannot guard


_REQUIRED = {
    "parallax": (re.compile(r"\b\w+\s+parallax\s*\("),
                 "vec3 parallax(vec2 uv, vec3 viewTS, float depthScale)"),
    "shadow": (re.compile(r"\b\w+\s+shadow\s*\("),
               "float shadow(vec2 uv, float depth, vec3 lightTS, float depthScale)"),
}


# The side-entry interface (docs/methods.md, Side entry): the four-argument parallax. A
# method that defines it is composed with POM_METHOD_SIDE_ENTRY 1 and is drawn on the sides
# of the height volume's box too; one with only the three-argument parallax, on the top.
SIDE_ENTRY_SIGNATURE = "vec3 parallax(vec2 uv, vec3 viewTS, float depthScale, float entryDepth)"
_QUAL = r"(?:(?:in|const|highp|mediump|lowp)\s+)*"
_SIDE_ENTRY = re.compile(
    rf"\bvec3\s+parallax\s*\(\s*{_QUAL}vec2\s+\w+\s*,\s*{_QUAL}vec3\s+\w+\s*,"
    rf"\s*{_QUAL}float\s+\w+\s*,\s*{_QUAL}float\s+\w+\s*\)\s*\{{")


def defines_side_entry(texts: list[str]) -> bool:
    """Whether a method's files (their :func:`logical_text`) define the side-entry
    parallax, :data:`SIDE_ENTRY_SIGNATURE` (a definition, not a prototype)."""
    return any(_SIDE_ENTRY.search(t) for t in texts)


# The parameter types the frame calls each interface function with (any one list).
_SIGNATURES = {
    "parallax": (("vec2", "vec3", "float"), ("vec2", "vec3", "float", "float")),
    "shadow": (("vec2", "float", "vec3", "float"),),
}
_REQUIRED_RETURN = {"parallax": "vec3", "shadow": "float"}
_DEFINITION = re.compile(r"\b(\w+)\s+(parallax|shadow)\s*\(([^()]*)\)\s*\{")
_PARAM_QUALIFIERS = frozenset("in const highp mediump lowp".split())


def _param_types(params: str) -> tuple[str, ...]:
    """``"in vec2 uv, const float d"`` -> ``("vec2", "float")``."""
    types = []
    for p in params.split(","):
        words = [w for w in p.split() if w not in _PARAM_QUALIFIERS]
        if words and words != ["void"]:
            types.append(words[0])
    return tuple(types)


def check_interface(method: SourceFile, tree: list[tuple[SourceFile, str]]) -> None:
    """Refuse a method whose files (``tree``: each with its :func:`logical_text`) do not
    define both interface functions with the signature the frame calls, before the
    compiler answers with an error inside the frame's file."""
    texts = [t for _, t in tree]
    for name, (pattern, signature) in _REQUIRED.items():
        if not any(pattern.search(t) for t in texts):
            raise refused(method.name, f"a method file must define `{signature}` (itself "
                                       f"or in a file it includes); no `{name}` found")
        found = [(src, text, m) for src, text in tree for m in _DEFINITION.finditer(text)
                 if m.group(2) == name]
        if any(m.group(1) == _REQUIRED_RETURN[name] and _param_types(m.group(3))
               in _SIGNATURES[name] for _, _, m in found):
            continue
        if not found:
            raise refused(method.name, f"`{name}` is declared but never defined (with a body); "
                                       f"a method file must define `{signature}`")
        src, text, m = found[0]
        got = f"{m.group(1)} {name}({', '.join(_param_types(m.group(3)))})"
        expected = signature if name == "shadow" else f"{signature} (or, for side entry, " \
            f"{SIDE_ENTRY_SIGNATURE})"
        raise refused(f"{src.name}:{_line_of(text, m.start())}",
                      f"`{name}` is defined as `{got}`, but the frame calls `{expected}`: "
                      "the return type and the parameter types must be these "
                      "(docs/methods.md)")



def parse_params(stripped: str, where: str = "method file") -> dict[str, int | float | bool]:
    """Scalar uniforms with defaults in a method-side file's :func:`logical_text`, in order;
    ``where`` (the file's name) is for messages."""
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
            raise refused(f"{where}:{_line_of(stripped, m.start())}",
                          f"the default of uniform {name!r} must be a literal, got "
                          f"{value!r}") from None
    return params


def _match_paren(text: str, open_pos: int) -> int | None:
    """Index of the ``)`` matching the ``(`` at ``open_pos`` (None: unbalanced)."""
    depth = 0
    for k in range(open_pos, len(text)):
        c = text[k]
        if c == "(":
            depth += 1
        elif c == ")":
            depth -= 1
            if depth == 0:
                return k
    return None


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
def guard_loops(stripped: str, name: str = "method file") -> str:
    """Rewrite every loop condition of a method-side :func:`logical_text` to
    ``(cond) && _pom_tick()`` (newlines untouched): ``for (a; c; b)`` to
    ``for (a; (c) && _pom_tick(); b)`` (an empty ``c`` is ``true``), ``while (c)``, also
    the one closing ``do { } while (c);``, to ``while ((c) && _pom_tick())``.

    A loop whose header is not written out in the file (``for`` or ``while`` not followed
    by ``(``, unbalanced parentheses, a ``for`` header without its two ``;``) is refused:
    ``name`` names the file in the message."""
    out, pos = [], 0
    for m in _LOOP_TOKEN.finditer(stripped):
        keyword = m.group(1)
        if m.start() < pos or keyword == "do":  # `do`: its `while` carries the condition
            continue
        where = f"{name}:{_line_of(stripped, m.start())}"
        header = _OPEN_PAREN.match(stripped, m.end())
        if header is None:
            raise refused(where, f"`{keyword}` must be followed by its `(...)` written out in "
                                 "the file, so that the loop budget can guard it (a macro "
                                 "may not stand for a loop's header)")
        open_pos = header.end() - 1
        close = _match_paren(stripped, open_pos)
        if close is None:
            raise refused(where, f"unbalanced parentheses in the `{keyword}` header")
        inner = stripped[open_pos + 1 : close]
        if keyword == "for":
            parts = _split_top(inner, ";")
            if len(parts) != 3:
                raise refused(where, "a `for` header must have its two `;` written out in "
                                     "the file: `for (init; condition; step)`")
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


def resolve_user_include(name: str, including: SourceFile, where: str) -> SourceFile:
    """The file of ``#include "name"`` in a user's file (``where``: its ``file:line``): a
    file inside the method's folder (``including.root``, after resolving symlinks and
    ``..``) or a built-in file. An absolute path, or one that leads outside the folder,
    is refused before anything is read, whether or not such a file exists: nothing of an
    outside file can reach a message, a compile log or a page."""
    root = including.root if including.root is not None else including.path.parent
    allowed = (f"a method file may include only files inside its own folder {root} or "
               "built-in files of pom_gl/shaders/ (march.glsl, shadow.glsl, ...)")
    if Path(name).is_absolute():
        raise refused(where, f'#include "{name}" is an absolute path; {allowed}')
    try:
        cand = (including.path.parent / name).resolve()
    except (OSError, RuntimeError):  # a symlink loop
        raise refused(where, f'#include "{name}" cannot be resolved (a symlink loop); '
                             f"{allowed}") from None
    if not cand.is_relative_to(root):
        raise refused(where, f'#include "{name}" leads outside the method\'s folder '
                             f"(through .. or a symlink); {allowed}")
    if cand.is_file():
        return load_user(cand, root=root)
    try:
        return load_builtin(name)
    except ShaderError:
        raise ShaderError(f'{where}: cannot #include "{name}": no file {cand} and no '
                          f"built-in shader file {name!r} under {builtin_path('')}") from None


class _Composer:
    def __init__(self, method: SourceFile | None, defines: dict[str, object] | None):
        self.method = method
        self.files: list[SourceFile] = []
        self.index: dict[str, int] = {}
        self.defines = {k: str(v) for k, v in (defines or {}).items()}
        self.defined: set[str] = set()
        self.method_lines: list[tuple[str, int, str]] = []  # the method side, in order
        self.method_macros: list[str] = []  # macros the method side defines, in order

    def _id(self, src: SourceFile) -> int:
        if src.name not in self.index:
            self.index[src.name] = len(self.files)
            self.files.append(src)
        return self.index[src.name]

    def _resolve(self, name: str, including: SourceFile, lineno: int) -> SourceFile:
        """The file of ``#include "name"`` on line ``lineno`` of ``including``."""
        where = f"{including.name}:{lineno}"
        if including.builtin or including.path is None:
            # a built-in includes built-ins: next to itself, then from pom_gl/shaders/
            if including.path is not None:
                rel_dir = including.path.parent.relative_to(builtin_path(""))
                rel = (rel_dir / name).as_posix()
                rel = rel[2:] if rel.startswith("./") else rel
                try:
                    return load_builtin(rel)
                except ShaderError:
                    pass
            try:
                return load_builtin(name)
            except ShaderError as exc:
                raise ShaderError(f"{where}: cannot #include {name!r}: {exc}") from None
        return resolve_user_include(name, including, where)

    def expand(self, src: SourceFile, chain: tuple[str, ...], method_side: bool) -> list[str]:
        if src.name in chain:
            cycle = " -> ".join([*chain[chain.index(src.name):], src.name])
            raise ShaderError(f"#include cycle: {cycle}")
        if len(chain) > MAX_INCLUDE_DEPTH:
            raise ShaderError(f"#include nested deeper than {MAX_INCLUDE_DEPTH}: "
                              + " -> ".join([*chain, src.name]))
        sid = self._id(src)
        text = logical_text(src.text)
        if method_side:
            check_method_text(src, text)
            text = guard_loops(text, src.name)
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
                    child = self._resolve(m.group(1), src, k + 1)
                    child_method_side = method_side
                out.extend(self.expand(child, (*chain, src.name), child_method_side))
                if m.group(2):
                    out.extend(self._end_of_method())
                out.append(_line_directive(k + 2, sid))
                continue
            d = _DEFINE.match(line)
            if d:
                self.defined.add(d.group(2))
                if d.group(2) in self.defines:
                    line = f"{d.group(1)}{d.group(2)} {self.defines[d.group(2)]}"
                if method_side:
                    self.method_macros.append(d.group(2))
            if method_side:
                self.method_lines.append((src.name, k + 1, line))
            out.append(line)
        return out

    def _end_of_method(self) -> list[str]:
        """What follows the method's text in the frame: an ``#undef`` of every macro the
        method side defined except the frame's documented hooks (:data:`METHOD_HOOKS`), so
        no macro of a method file reaches the frame's code after it (its outputs, its fetch
        counters, the built-in functions it calls)."""
        names = dict.fromkeys(n for n in self.method_macros if n not in METHOD_HOOKS)
        return [f"#undef {n}" for n in names]


def compose(root: SourceFile, method: SourceFile | None = None,
            defines: dict[str, object] | None = None) -> Composed:
    """Expand ``root`` (a frame file) with its includes and, at ``#include <method>``, the
    method file; returns the source and the file table for :func:`map_log`."""
    c = _Composer(method, defines)
    lines = c.expand(root, (), method_side=False)
    if c.method_lines:
        try:
            measure_method_side(c.method_lines)
        except ExpansionTooLarge as exc:
            raise refused(exc.where, exc.why) from None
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
        text = logical_text(src.text)
        check_method_text(src, text)
        if all(s.name != src.name for s, _ in seen):
            seen.append((src, text))
        for k, line in enumerate(text.split("\n")):
            m = _INCLUDE.match(line)
            if m and m.group(1):
                walk(c._resolve(m.group(1), src, k + 1), (*chain, src.name))

    walk(method, ())
    check_interface(method, seen)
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
