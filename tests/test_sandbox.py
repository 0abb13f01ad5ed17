"""The grader's sandbox: what a user's method file can read, and the loop budget.

A method file is code from someone else (a course assignment). It may read only files of
its own folder and the built-in library, only UTF-8 text under the size cap, and every loop
it can write, through macros, line continuations or includes, runs inside the frame's
per-fragment budget (POM_LOOP_BUDGET = 4096 iterations) or is refused before compiling.
Images are 16 px: each case needs a handful of covered pixels, not a picture.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from patch_views import patch_view

import pom_gl
from pom_gl.glsl import MAX_SOURCE_BYTES, compose, load_builtin, load_user

REPO = Path(__file__).resolve().parent.parent
BUDGET = 4096  # POM_LOOP_BUDGET of frame.frag.glsl
SPIN = 20000   # iterations of the test loops: > BUDGET, so an unguarded loop shows
CANARY = "CANARY_b7e1_outside_secret"

SHADOW = "float shadow(vec2 uv, float d, vec3 l, float s) { return 1.0; }\n"


def method_text(body: str, prelude: str = "") -> str:
    """A method whose parallax() runs ``body`` (with ``float d`` and ``int i`` in scope)."""
    return (f"{prelude}"
            "vec3 parallax(vec2 uv, vec3 viewTS, float depthScale) {\n"
            "    float d = 0.0;\n"
            "    int i = 0;\n"
            f"{body}\n"
            "    return vec3(uv, 0.0 * d);\n"
            "}\n" + SHADOW)


# a loop of SPIN fetches that ends by itself: unguarded it costs SPIN fetches a pixel
SPIN_BODY = f"{{ d += fetchDepth(uv); i += 1; if (i >= {SPIN}) break; }}"


@pytest.fixture(scope="module")
def renderer(gl_context):
    return pom_gl.Renderer(gl_context)


def render(renderer, path: Path):
    hf = renderer.heightfield(np.zeros((4, 4), np.float32))
    return renderer.render(hf, **patch_view(60, 30, 16, 2.0, 40.0, depth_scale=0.1),
                           depth_scale=0.1, method_file=path)


def assert_within_budget(renderer, gl_ctx, path: Path, do_loops: int = 0) -> None:
    """Rendered for real: every covered pixel hit the budget, and no pixel spent more
    fetches than the budget allows: one fetch per iteration in these loops, and a do-loop
    runs its body once more than its condition is checked (``do_loops``: how many)."""
    buf, stats = render(renderer, path)
    cov = buf["coverage"]
    assert cov.any()
    assert buf["fetches_view"][cov].max() <= BUDGET + do_loops
    assert stats["loop_budget_px"] == cov.sum()
    assert gl_ctx.error == "GL_NO_ERROR"


# -- includes ---------------------------------------------------------------------------------


@pytest.fixture
def outside(tmp_path) -> Path:
    """A file outside the method's folder whose text, if ever read, would show in a
    compile error (an undeclared identifier named after the canary)."""
    secret = tmp_path / "secret" / "secret.glsl"
    secret.parent.mkdir()
    secret.write_text(f"float leak() {{ return {CANARY}; }}\n")
    return secret


def escapes(tmp_path: Path, outside: Path) -> dict[str, str]:
    link = tmp_path / "method" / "link.glsl"
    link.parent.mkdir(exist_ok=True)
    link.symlink_to(outside)
    return {"absolute": str(outside), "dotdot": "../secret/secret.glsl",
            "symlink": "link.glsl", "dotdot_missing": "../../nowhere/x.glsl"}


@pytest.mark.parametrize("case", ["absolute", "dotdot", "symlink", "dotdot_missing"])
def test_an_include_outside_the_folder_is_refused_without_its_content(tmp_path, outside, case):
    include = escapes(tmp_path, outside)[case]
    path = tmp_path / "method" / "m.glsl"
    path.write_text(method_text("", prelude=f'// reads outside\n#include "{include}"\n'))
    with pytest.raises(pom_gl.MethodRefused) as exc:
        pom_gl.method_params(path)
    msg = str(exc.value)
    assert msg.startswith(f"{path}:2: method file refused: ")
    assert f'#include "{include}"' in msg and "inside its own folder" in msg
    assert CANARY not in msg and "\n" not in msg
    assert msg.lower().count("method file refused") == 1
    # composing for the renderer refuses the same way, before anything reaches GL
    with pytest.raises(pom_gl.MethodRefused):
        compose(load_builtin("frame.frag.glsl"), method=load_user(path))


def test_includes_inside_the_folder_and_builtins_still_resolve(tmp_path):
    # lib/a.glsl includes ../b.glsl: `..` that stays inside the method's folder is fine,
    # and so is a built-in library file
    (tmp_path / "lib").mkdir()
    (tmp_path / "lib" / "a.glsl").write_text('#include "../b.glsl"\nfloat a() { return b(); }\n')
    (tmp_path / "b.glsl").write_text("uniform int b_steps = 3;\nfloat b() { return 1.0; }\n")
    path = tmp_path / "m.glsl"
    path.write_text(method_text("", '#include "lib/a.glsl"\n#include "shadow.glsl"\n'))
    assert pom_gl.method_params(path) == {"b_steps": 3, "shadow_steps": 0,
                                          "shadow_per_texel": 2.0, "shadow_min_steps": 16,
                                          "shadow_max_steps": 256, "shadow_bias": 0.0,
                                          "shadow_refine_steps": 6}


def test_a_builtin_name_cannot_climb_out_of_the_shader_folder():
    # pom_gl/shaders/../glsl.py exists: a built-in name with `..` must still not reach it
    for name in ("../glsl.py", "methods/../../glsl.py", "/etc/hostname"):
        with pytest.raises(pom_gl.ShaderError, match="no built-in shader file"):
            load_builtin(name)


def test_grade_cli_says_refused_and_shows_nothing_of_the_outside_file(tmp_path, outside):
    path = tmp_path / "method" / "m.glsl"
    path.parent.mkdir()
    path.write_text(method_text("", prelude='#include "../secret/secret.glsl"\n'))
    out = tmp_path / "page"
    proc = subprocess.run(
        [sys.executable, "-m", "study.cli", "grade", str(path), "--json", "--out", str(out),
         "--cache-dir", str(tmp_path / "cache")],
        capture_output=True, text=True, timeout=300, cwd=REPO,
        env={**os.environ, "PYTHONPATH": str(REPO)})
    g = json.loads(proc.stdout)
    assert g["status"] == "refused" and g["total"] == 0
    assert "m.glsl:1: method file refused" in g["messages"][0]
    assert g["messages"][0].lower().count("method file refused") == 1
    page = (out / "index.html").read_text()
    assert "method file refused" in page
    for text in (proc.stdout, proc.stderr, page, (out / "grade.json").read_text()):
        assert CANARY not in text


# -- the loop budget ----------------------------------------------------------------------------


@pytest.mark.parametrize("prelude, body, fragment", [
    # the issue's two macro bypasses
    ("#define LOOP for\n", f"    LOOP(;;) {SPIN_BODY}", "m.glsl:1: .*loop keyword `for`"),
    ("#define W while\n", f"    do {SPIN_BODY} W(true);", "m.glsl:1: .*loop keyword `while`"),
    # a function-like macro that writes the loop, and one that hides a do
    ("#define SPIN(n) for (int k = 0; k < n; k++)\n", f"    SPIN(1) {SPIN_BODY}",
     "m.glsl:1: .*`for`"),
    ("#define D do\n", f"    D {SPIN_BODY} while (true);", "m.glsl:1: .*`do`"),
    # macros that stand for a loop's header or break its condition's grouping
    ("#define EVER (;;)\n", f"    for EVER {SPIN_BODY}", "m.glsl:5: .*`for` must be followed by"),
    ("#define C true) || (true\n", f"    while (C) {SPIN_BODY}", "m.glsl:1: .*do not balance"),
    ("#define SEMI ;\n", f"    for (int k = 0 SEMI true SEMI) {SPIN_BODY}",
     "m.glsl:5: .*a `for` header must have its two `;`"),
    # the frame's budget itself
    ("#undef POM_LOOP_BUDGET\n#define POM_LOOP_BUDGET 100000\n", "",
     "m.glsl:1: .*POM_LOOP_BUDGET"),
])
def test_a_macro_that_hides_a_loop_is_refused(tmp_path, prelude, body, fragment):
    path = tmp_path / "m.glsl"
    path.write_text(method_text(body, prelude))
    with pytest.raises(pom_gl.MethodRefused, match=fragment) as exc:
        pom_gl.method_params(path)
    assert "\n" not in str(exc.value)


def test_a_macro_from_an_included_file_is_refused_there(tmp_path):
    (tmp_path / "loops.glsl").write_text("// helpers\n#define FOREVER for (;;)\n")
    path = tmp_path / "m.glsl"
    path.write_text(method_text(f"    FOREVER {SPIN_BODY}", '#include "loops.glsl"\n'))
    with pytest.raises(pom_gl.MethodRefused, match=r"loops\.glsl:2: .*loop keyword `for`"):
        pom_gl.method_params(path)


@pytest.mark.parametrize("body, do_loops", [
    (f"    wh\\\nile (true) {SPIN_BODY}", 0),      # a continuation inside the keyword
    (f"    while \\\n(true) {SPIN_BODY}", 0),       # between the keyword and its header
    (f"    fo\\\nr (;;) {SPIN_BODY}", 0),           # inside the for keyword
    (f"    do {SPIN_BODY} wh\\\nile (true);", 1),   # the while of a do-loop
])
def test_a_loop_split_by_a_line_continuation_is_guarded(renderer, gl_ctx, tmp_path, body,
                                                        do_loops):
    path = tmp_path / "m.glsl"
    path.write_text(method_text(body))
    assert_within_budget(renderer, gl_ctx, path, do_loops)


def test_a_do_while_loop_is_guarded(renderer, gl_ctx, tmp_path):
    # `do { } while (c);` gets the tick in its while: the body runs once before the first
    # check, so one iteration more than the budget
    path = tmp_path / "m.glsl"
    path.write_text(method_text(f"    do {SPIN_BODY} while (true);"))
    assert_within_budget(renderer, gl_ctx, path, do_loops=1)


def test_a_loop_in_an_included_file_is_guarded(renderer, gl_ctx, tmp_path):
    (tmp_path / "lib").mkdir()
    (tmp_path / "lib" / "spin.glsl").write_text(
        f"float spin(vec2 uv) {{\n    float d = 0.0;\n    int i = 0;\n"
        f"    for (;;) {SPIN_BODY}\n    return d;\n}}\n")
    path = tmp_path / "m.glsl"
    path.write_text(method_text("    d = spin(uv);", '#include "lib/spin.glsl"\n'))
    assert_within_budget(renderer, gl_ctx, path)


def test_a_continuation_cannot_hide_a_private_name(tmp_path):
    # `_po\<newline>m_fetch_count` is `_pom_fetch_count` to the compiler
    path = tmp_path / "m.glsl"
    path.write_text(method_text("    _po\\\nm_fetch_count = 0.0;"))
    with pytest.raises(pom_gl.MethodRefused, match=r"m\.glsl:4: .*private name"):
        pom_gl.method_params(path)


# -- reading files ------------------------------------------------------------------------------


@pytest.mark.parametrize("where", ["method", "include"])
@pytest.mark.parametrize("content, fragment", [
    (b"vec3 parallax(vec2 uv) {\n  // caf\xe9\n}\n", ":2: method file refused: not UTF-8"),
    (b"\x7fELF\x02\x01\x01\x00\x00\x00", ":1: method file refused: a binary file"),
    (b"// x\n" * (MAX_SOURCE_BYTES // 5 + 1),
     f": method file refused: the file is {5 * (MAX_SOURCE_BYTES // 5 + 1)} bytes, over the "
     f"{MAX_SOURCE_BYTES} byte"),
])
def test_unreadable_files_get_one_clear_line(tmp_path, where, content, fragment):
    bad = tmp_path / "bad.glsl"
    bad.write_bytes(content)
    path = bad
    if where == "include":
        path = tmp_path / "m.glsl"
        path.write_text(method_text("", '#include "bad.glsl"\n'))
    with pytest.raises(pom_gl.MethodRefused) as exc:
        pom_gl.method_params(path)
    msg = str(exc.value)
    assert msg.startswith(f"{bad}{fragment}") and "\n" not in msg


# -- the messages ---------------------------------------------------------------------------


def test_a_name_with_the_texture_prefix_is_told_the_prefix_is_reserved(tmp_path):
    path = tmp_path / "m.glsl"
    path.write_text(method_text("    float textureScale = 2.0;"))
    with pytest.raises(pom_gl.MethodRefused) as exc:
        pom_gl.method_params(path)
    msg = str(exc.value)
    assert "m.glsl:4:" in msg and "`textureScale` starts with `texture`" in msg
    assert "reserved" in msg and "reads" not in msg and "height texture" not in msg
    # a real sampling built-in is still told what it does
    path.write_text(method_text("    d = texture(x, uv).r;"))
    with pytest.raises(pom_gl.MethodRefused, match="may not read the height texture"):
        pom_gl.method_params(path)


def test_the_grade_nan_probe_includes_a_copy_of_the_method_folder(tmp_path):
    # the probe wrapper is written in the grader's own temporary folder, so it includes a
    # copy of the method's files (method + its includes, same relative paths), never the
    # user's folder from outside
    from study.gates.grade import write_probe

    (tmp_path / "m" / "lib").mkdir(parents=True)
    (tmp_path / "m" / "lib" / "helper.glsl").write_text("uniform int helper_steps = 5;\n")
    (tmp_path / "m" / "unrelated.glsl").write_text("not included\n")
    path = tmp_path / "m" / "nan_probe.glsl"  # the probe's own name: it must step aside
    path.write_text(method_text("", '#include "lib/helper.glsl"\n'))
    probe = write_probe(path, tmp_path / "grader")
    assert probe.parent == tmp_path / "grader" / "method" and probe.name != "nan_probe.glsl"
    assert (probe.parent / "lib" / "helper.glsl").is_file()
    assert not (probe.parent / "unrelated.glsl").exists()
    assert pom_gl.method_params(probe) == {"helper_steps": 5}
    compose(load_builtin("frame.frag.glsl"), method=load_user(probe))
