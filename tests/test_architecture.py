"""The layers of ``study/`` and the direction of imports (docs/architecture.md).

Every import in every module is read from its syntax tree, lazy ones inside functions
included: a module may import its own layer or a lower one, never a higher one; the module
graph has no cycle; no module reaches a private (``_name``) of another; ``pom_gl`` never
imports ``study``. A new module lands in a layer by the folder it is in. The grader's package
imports its own modules in one stated order. No function in ``study`` or ``pom_gl`` is over
60 lines (its AST span, docstring included) unless a comment at its definition says why.
"""

from __future__ import annotations

import ast
import re
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
# lowest first: a layer may import the layers before it and itself
LAYERS = ("core", "experiments", "gates", "report", "cli")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules(package: str) -> dict[str, Path]:
    return {module_name(p): p for p in sorted((ROOT / package).rglob("*.py"))
            if "data" not in p.relative_to(ROOT).parts}


STUDY = modules("study")


def imports(path: Path) -> list[tuple[str, list[str], int]]:
    """(module, imported names, line) of every import in the file."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [(a.name, [], node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append((node.module, [a.name for a in node.names], node.lineno))
    return out


def targets(module: str, names: list[str]) -> list[str]:
    """The study modules an import statement loads: ``from study.core import drive`` loads
    study.core.drive; ``from study.core.cache import Cache`` loads study.core.cache."""
    found = [f"{module}.{n}" for n in names if f"{module}.{n}" in STUDY]
    return found or ([module] if module in STUDY else [])


def layer(module: str) -> int:
    parts = module.split(".")
    if len(parts) < 2:
        return -1  # study/__init__.py: the version only
    assert parts[1] in LAYERS, f"{module}: not in a layer folder ({', '.join(LAYERS)})"
    return LAYERS.index(parts[1])


def graph() -> dict[str, set[str]]:
    return {m: {t for mod, names, _ in imports(p) for t in targets(mod, names)} - {m}
            for m, p in STUDY.items()}


def test_every_module_is_in_a_layer():
    for m in STUDY:
        layer(m)


def test_no_module_imports_a_higher_layer():
    upward = []
    for m, p in STUDY.items():
        for mod, names, line in imports(p):
            for t in targets(mod, names):
                if layer(t) > layer(m):
                    upward.append(f"{p.relative_to(ROOT)}:{line}: {m} imports {t}")
    assert not upward, "\n".join(upward)


def test_the_module_graph_has_no_cycle():
    g = graph()
    state: dict[str, int] = {}  # 1: on the path, 2: done

    def visit(m: str, path: list[str]) -> None:
        state[m] = 1
        for t in sorted(g[m]):
            if state.get(t) == 1:
                cycle = path[path.index(t):] + [t]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if t not in state:
                visit(t, [*path, t])
        state[m] = 2

    for m in sorted(g):
        if m not in state:
            visit(m, [m])


def test_no_private_name_crosses_modules():
    crossing = []
    for p in STUDY.values():
        tree = ast.parse(p.read_text())
        bound = {}  # local name -> study module it refers to
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                for a in node.names:
                    full = f"{node.module}.{a.name}"
                    if full in STUDY:
                        bound[a.asname or a.name] = full
                    elif node.module in STUDY and a.name.startswith("_") \
                            and not a.name.startswith("__"):
                        crossing.append(f"{p.relative_to(ROOT)}:{node.lineno}: "
                                        f"from {node.module} import {a.name}")
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and \
                    node.value.id in bound and node.attr.startswith("_") and \
                    not node.attr.startswith("__"):
                crossing.append(f"{p.relative_to(ROOT)}:{node.lineno}: "
                                f"{bound[node.value.id]}.{node.attr}")
    assert not crossing, "\n".join(crossing)


def test_pom_gl_does_not_import_study():
    for m, p in modules("pom_gl").items():
        for mod, _, line in imports(p):
            assert not mod.startswith("study"), f"{p.relative_to(ROOT)}:{line}: {m} imports {mod}"


def test_the_rule_catches_an_upward_import(tmp_path: Path):
    # the check itself can fail: a core module importing the report is an upward import
    fake = tmp_path / "x.py"
    fake.write_text("def f():\n    from study.report import document\n")
    [(mod, names, _)] = imports(fake)
    assert [layer(t) for t in targets(mod, names)] == [LAYERS.index("report")]
    assert layer("study.core.cache") < LAYERS.index("report")


# -- typed seams (docs/architecture.md, Seams) ----------------------------------------------

KEYWORD_ENTRIES = ("render", "render_surface")  # pom_gl.Renderer's keyword forms


def keyword_renders(path: Path) -> list[int]:
    """Lines of ``x.render(...)`` / ``x.render_surface(...)`` calls, Renderer's keyword
    forms (Mitsuba's ``mi.render`` aside): the study builds the typed requests and calls
    ``Renderer.draw``."""
    lines = []
    for node in ast.walk(ast.parse(path.read_text())):
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                and node.func.attr in KEYWORD_ENTRIES
                and not (isinstance(node.func.value, ast.Name) and node.func.value.id == "mi")):
            lines.append(node.lineno)
    return lines


def test_the_study_draws_with_typed_requests():
    found = [f"{p.relative_to(ROOT)}:{line}" for p in STUDY.values()
             for line in keyword_renders(p)]
    assert not found, f"keyword calls of Renderer.render from study/ (use drive.requests and " \
                      f"Renderer.draw): {found}"


def test_the_keyword_render_rule_can_fail(tmp_path: Path):
    fake = tmp_path / "x.py"
    fake.write_text("def f(r, hf, mi, scene):\n    mi.render(scene)\n"
                    "    return r.render(hf, depth_scale=0.1)\n")
    assert keyword_renders(fake) == [3]


# study/gates/grade/: its modules, each importing only those before it (docs/architecture.md);
# the package's __init__ (the face) comes after them all
GRADE = "study.gates.grade"
GRADE_ORDER = ("rubric", "measure", "score", "defects", "probe", "page", "suite")


def test_the_grade_package_is_in_the_gates_layer_and_imports_in_its_order():
    inside = {m for m in STUDY if m.startswith(GRADE + ".")}
    assert inside == {f"{GRADE}.{n}" for n in GRADE_ORDER}, \
        "a new module of the grade package takes its place in GRADE_ORDER"
    assert {layer(m) for m in (*inside, GRADE)} == {LAYERS.index("gates")}
    rank = {f"{GRADE}.{n}": i for i, n in enumerate(GRADE_ORDER)} | {GRADE: len(GRADE_ORDER)}
    g = graph()
    back = [f"{m} imports {t}" for m in rank for t in sorted(g[m])
            if t in rank and rank[t] >= rank[m]]
    assert not back, "\n".join(back)


MAX_FUNCTION_LINES = 60
OVER_MARK = re.compile(r"#.*\bover 60 lines\b", re.IGNORECASE)
# The functions that were over 60 lines with no comment saying why when this test came
# (issue 28), by file and qualified name. The list only shrinks: a new long function needs a
# "# Over 60 lines ..." comment at its definition (or to be split), and one listed here that is
# split or marked leaves the list (test_the_list_of_long_functions_is_not_stale).
LONG_UNMARKED = frozenset({
    "study/experiments/bench.py::print_summary",
    "study/experiments/bench.py::run_bench",
    "study/experiments/sweep.py::main",
    "study/experiments/sweep.py::run_group",
})


def functions(path: Path) -> list[tuple[str, int, int, bool]]:
    """(qualified name, line, lines, marked) of every function in the file, methods and
    nested ones included. Lines: from the ``def`` to its last line (decorators not counted,
    the docstring counted). Marked: an ``over 60 lines`` comment in the comment block right
    above the definition (above its decorators) or on its signature's lines."""
    text = path.read_text()
    lines = text.splitlines()
    out = []

    def marked(node: ast.FunctionDef | ast.AsyncFunctionDef) -> bool:
        above = min([node.lineno, *(d.lineno for d in node.decorator_list)]) - 2
        while above >= 0 and lines[above].lstrip().startswith("#"):
            if OVER_MARK.search(lines[above]):
                return True
            above -= 1
        signature = lines[node.lineno - 1:max(node.body[0].lineno - 1, node.lineno)]
        return any(OVER_MARK.search(line) for line in signature)

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                name = prefix + child.name
                out.append((name, child.lineno, child.end_lineno - child.lineno + 1,
                            marked(child)))
                visit(child, name + ".")
            elif isinstance(child, ast.ClassDef):
                visit(child, prefix + child.name + ".")
            else:
                visit(child, prefix)

    visit(ast.parse(text), "")
    return out


def long_unmarked() -> dict[str, str]:
    """``file::name`` -> ``file:line: name (n lines)`` of every function of study/ and pom_gl/
    over MAX_FUNCTION_LINES without the comment."""
    found = {}
    for p in [*STUDY.values(), *modules("pom_gl").values()]:
        rel = p.relative_to(ROOT).as_posix()
        for name, line, n, ok in functions(p):
            if n > MAX_FUNCTION_LINES and not ok:
                found[f"{rel}::{name}"] = f"{rel}:{line}: {name} ({n} lines)"
    return found


def test_no_function_is_over_60_lines_without_a_comment_saying_why():
    new = sorted(v for k, v in long_unmarked().items() if k not in LONG_UNMARKED)
    assert not new, ("over 60 lines with no '# Over 60 lines ...' comment at the definition "
                     "saying why (or split it):\n" + "\n".join(new))


def test_the_list_of_long_functions_is_not_stale():
    gone = sorted(LONG_UNMARKED - set(long_unmarked()))
    assert not gone, ("now 60 lines or fewer, marked, renamed or removed: take them out of "
                      "LONG_UNMARKED:\n" + "\n".join(gone))


def test_the_length_rule_can_fail(tmp_path: Path):
    body = "".join(f"    x{i} = {i}\n" for i in range(60))  # with its def: 61 lines
    fake = tmp_path / "long.py"
    fake.write_text("class C:\n    def long(self):\n" + textwrap.indent(body, "    ")
                    + "\n# Over 60 lines: on purpose, to show the mark\n@staticmethod\n"
                    + "def marked():\n" + body + "\ndef short():\n    pass\n")
    got = {name: (n, ok) for name, _, n, ok in functions(fake)}
    assert got == {"C.long": (61, False), "marked": (61, True), "short": (2, False)}, got


# -- the command line's namespace stops at cli/ (parameters are consumed once) ---------------

# Module entries of their own (``python -m study.core.metrics --docs``, ``python -m
# study.core.truth --bench``): developer tools that parse their own argv inside their main, not
# verbs of pom-study; their namespace reaches no other function. The list only shrinks.
ARGPARSE_MAINS = frozenset({"study/core/metrics.py", "study/core/truth.py"})


def namespace_reads(path: Path) -> dict[str, str]:
    """``file::name`` -> ``file:line: ...`` of every ``argparse`` import, and of every
    function with a parameter named ``args`` that reads it as a namespace (``args.X``,
    ``getattr(args, ...)``, ``vars(args)``): the verb's cli module turns argparse into a typed
    request, and what is below it takes the request."""
    rel = path.relative_to(ROOT).as_posix() if path.is_relative_to(ROOT) else path.name
    tree = ast.parse(path.read_text())
    found = {}
    for node in ast.walk(tree):
        if (isinstance(node, ast.Import) and any(a.name == "argparse" for a in node.names)) \
                or (isinstance(node, ast.ImportFrom) and node.module == "argparse"):
            found[f"{rel}::import argparse"] = f"{rel}:{node.lineno}: imports argparse"

    def is_args(node: ast.AST) -> bool:
        return isinstance(node, ast.Name) and node.id == "args"

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                name = prefix + child.name
                a = child.args
                if "args" in {p.arg for p in (*a.posonlyargs, *a.args, *a.kwonlyargs)}:
                    reads = [n.lineno for n in ast.walk(child)
                             if (isinstance(n, ast.Attribute) and is_args(n.value)) or (
                                 isinstance(n, ast.Call) and isinstance(n.func, ast.Name)
                                 and n.func.id in ("getattr", "hasattr", "vars")
                                 and n.args and is_args(n.args[0]))]
                    if reads:
                        found[f"{rel}::{name}"] = (f"{rel}:{min(reads)}: {name} reads its "
                                                   "parameter args as a namespace")
                visit(child, name + ".")
            elif isinstance(child, ast.ClassDef):
                visit(child, prefix + child.name + ".")
            else:
                visit(child, prefix)

    visit(tree, "")
    return found


def namespace_readers() -> dict[str, str]:
    found = {}
    for m, p in STUDY.items():
        rel = p.relative_to(ROOT).as_posix()
        if m.startswith("study.cli") or rel in ARGPARSE_MAINS:
            continue
        found |= namespace_reads(p)
    return found


def test_no_argparse_namespace_below_cli():
    found = sorted(namespace_readers().values())
    assert not found, ("the argparse namespace reaches below study/cli/ (its verb's module "
                       "builds a typed request, and the layer below takes that):\n"
                       + "\n".join(found))


def test_the_list_of_argparse_mains_is_not_stale():
    gone = sorted(f for f in ARGPARSE_MAINS
                  if f"{f}::import argparse" not in namespace_reads(ROOT / f))
    assert not gone, "no longer import argparse: take them out of ARGPARSE_MAINS: " + str(gone)


def test_the_namespace_rule_can_fail(tmp_path: Path):
    fake = tmp_path / "x.py"
    fake.write_text("import argparse\n\n\ndef main(args):\n    return args.out\n\n\n"
                    "class C:\n    def go(self, args):\n        return getattr(args, 'n', 1)\n\n\n"
                    "def fine(request, args=()):\n    return request.out, len(args)\n\n\n"
                    "def also_fine(case, args: dict):\n    return args['view']\n")
    assert sorted(namespace_reads(fake)) == ["x.py::C.go", "x.py::import argparse",
                                             "x.py::main"]


# -- the surface is asked, not branched on (docs/architecture.md, Adding things) -------------

SURFACES = ROOT / "study" / "core" / "surfaces"


def curved_reads(path: Path) -> list[int]:
    """Lines of every ``x.curved`` read (or ``getattr(x, "curved")``): what a surface kind
    decides is a method or attribute of :class:`study.core.surfaces.Surface` named for the
    decision (``has_volume``, ``scored_by_view_angle``, ...), asked by its callers; a flag
    saying "curved" stays inside study/core/surfaces/. The module ``study.core.curved`` named
    by its dotted path is not a read."""
    def dotted_study(node: ast.AST) -> bool:
        while isinstance(node, ast.Attribute):
            node = node.value
        return isinstance(node, ast.Name) and node.id == "study"

    lines = []
    for node in ast.walk(ast.parse(path.read_text())):
        if (isinstance(node, ast.Attribute) and node.attr == "curved"
                and not dotted_study(node.value)):
            lines.append(node.lineno)
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
              and node.func.id in ("getattr", "hasattr") and len(node.args) >= 2
              and isinstance(node.args[1], ast.Constant) and node.args[1].value == "curved"):
            lines.append(node.lineno)
    return sorted(lines)


def curved_branches() -> list[str]:
    files = [*STUDY.values(), *modules("pom_gl").values(), *sorted((ROOT / "tools").glob("*.py"))]
    return [f"{p.relative_to(ROOT)}:{line}" for p in files if not p.is_relative_to(SURFACES)
            for line in curved_reads(p)]


def test_no_curved_branch_outside_the_surfaces():
    found = curved_branches()
    assert not found, ("a `.curved` read outside study/core/surfaces/ (ask the surface what it "
                       "decides: a method or attribute of Surface named for it):\n"
                       + "\n".join(found))


def test_the_curved_rule_can_fail(tmp_path: Path):
    fake = tmp_path / "x.py"
    fake.write_text("import study.core.curved\n\n\n"
                    "def f(scene, setting):\n"
                    "    if scene.surface.curved:\n"
                    "        return study.core.curved.ANGLE_BINS\n"
                    "    return getattr(setting, 'curved', False) or scene.surface.has_volume\n")
    assert curved_reads(fake) == [5, 7]
