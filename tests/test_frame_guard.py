"""A method file cannot reach the frame, and cannot bring the compiler down (issue 30, 1-2).

A method returns its answer only through parallax() and shadow(); the frame writes the
buffers, and the fetch counts in them are what the grader scores. So a method file may not
name the frame's outputs or inputs, declare at file scope or define as a macro anything the
frame declares or calls, and its macros end with its text (the composer #undefs them). What
the compiler sees is bounded before it sees it (pom_gl.glsl_bounds), and a user's program is
compiled first in a child process under a time and memory limit (pom_gl.compile_guard).
Images are 16 px: each case needs a few covered pixels, not a picture.
"""

from __future__ import annotations

import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from patch_views import patch_view

import pom_gl
from pom_gl import compile_guard, glsl, glsl_bounds
from pom_gl.glsl import compose, load_builtin, load_user

REPO = Path(__file__).resolve().parent.parent
SHADOW = "float shadow(vec2 uv, float depth, vec3 lightTS, float depthScale) { return 1.0; }\n"
PARALLAX = "vec3 parallax(vec2 uv, vec3 viewTS, float depthScale) {\n{body}\n    return vec3(uv, 0.0);\n}\n"


def method(tmp: Path, body: str = "", prelude: str = "", name: str = "m.glsl") -> Path:
    path = tmp / name
    path.write_text(prelude + PARALLAX.replace("{body}", body) + SHADOW)
    return path


def composed(path: Path) -> str:
    return compose(load_builtin("frame.frag.glsl"), method=load_user(path)).source


# The cheat of issue 30: a fake cost written where the frame's own cost goes. It scored
# 100/100 with "1.0 fetches/px" while it ran a 1024-step search.
COST_CHEAT = '#include "methods/pom.glsl"\nvec4 fakeCost;\n#define out_cost fakeCost\n'
RADIANCE_CHEAT = '#include "methods/pom.glsl"\nvec4 fakeRad;\n#define out_radiance fakeRad\n'


@pytest.mark.parametrize("prelude, body, fragment", [
    (COST_CHEAT, "", r"m\.glsl:3: .*out_cost"),
    (RADIANCE_CHEAT, "", r"m\.glsl:3: .*out_radiance"),
    # writing the frame's outputs or GLSL's own
    ("", "    out_cost = vec4(1.0, 0.0, 0.0, 1.0);", r"m\.glsl:2: .*out_cost.*output or input"),
    ("", "    gl_FragDepth = 0.0;", r"m\.glsl:2: .*gl_FragDepth"),
    ("", "    vec3 w = v_world;", r"m\.glsl:2: .*v_world"),
    ("layout(location = 3) out vec4 cost2;\n", "", r"m\.glsl:1: .*layout"),
    ("out vec4 extra;\n", "", r"m\.glsl:1: .*file-scope `out`"),
    # hiding a built-in function the frame calls after the method (Mesa lets a user
    # function hide a built-in: clamp(shadow(...), 0, 1) and isnan(hit) are the frame's)
    ("float clamp(float x, float a, float b) { return 1.0; }\n", "", r"m\.glsl:1: .*`clamp`"),
    ("bool isnan(float x) { return false; }\n", "", r"m\.glsl:1: .*`isnan`"),
    ("float fetchDepth(vec2 uv, int k) { return 0.0; }\n", "", r"m\.glsl:1: .*`fetchDepth`"),
    ("float mapMinDepth = 0.0;\n", "", r"m\.glsl:1: .*`mapMinDepth`"),
    # macros named like the frame's functions, built-ins or outputs
    ("#define fetchDepth(uv) 0.5\n", "", r"m\.glsl:1: .*#define fetchDepth"),
    ("#define clamp(x, a, b) (x)\n", "", r"m\.glsl:1: .*#define clamp"),
    ("#undef isnan\n", "", r"m\.glsl:1: .*#undef isnan"),
    ("#define gl_FragDepth fake\n", "", r"m\.glsl:1: .*gl_FragDepth"),
])
def test_a_method_that_names_the_frame_is_refused(tmp_path, prelude, body, fragment):
    path = method(tmp_path, body, prelude)
    with pytest.raises(pom_gl.MethodRefused, match=fragment) as exc:
        composed(path)
    assert "\n" not in str(exc.value)


def test_the_reserved_names_are_read_from_the_frame():
    # the frame's four render targets, as frame.frag.glsl declares them
    frame = (REPO / "pom_gl/shaders/frame.frag.glsl").read_text()
    outputs = {ln.split(";")[0].split()[-1] for ln in frame.splitlines()
               if ln.startswith("layout(location") and " out " in ln}
    assert outputs == {"out_uv_t_cov", "out_normal_vis", "out_radiance", "out_cost"}
    assert outputs <= glsl.reserved_names()
    assert {"fetchDepth", "surfaceNormal", "clamp", "isnan", "any", "main"} <= (
        glsl.frame_identifiers())
    # a method's locals and parameters are its own: `steps`, `uv`, `d` are free
    assert not {"steps", "uv", "d", "hit", "vis"} & glsl.frame_identifiers()


def test_every_shipped_method_passes_the_frame_checks():
    files = [REPO / "pom_gl/shaders/methods" / f"{m}.glsl" for m in pom_gl.list_methods()]
    files += sorted((REPO / "tests/defects").glob("*.glsl"))
    files += [REPO / "assignment/method.glsl", REPO / "study/report/pom_height_normal.glsl"]
    for f in files:
        composed(f)  # raises where a check refuses it


def test_a_method_macro_ends_with_the_method(renderer, gl_ctx, tmp_path):
    # `vis` is a local of the frame's shading (`float vis = 1.0;`): if the method's macro
    # reached it, the frame would not compile; it ends with the method, so the method is
    # the built-in pom with a macro of its own, and renders exactly as pom does
    (tmp_path / "m.glsl").write_text('#define vis 0.25\n#include "methods/pom.glsl"\n')
    src = composed(tmp_path / "m.glsl")
    assert "#undef vis" in src and "#undef METHOD_NORMAL" not in src
    hf = renderer.heightfield(np.random.default_rng(3).random((8, 8), np.float32))
    view = patch_view(45, 30, 16, 2.0, 40.0, depth_scale=0.1)
    light = {"light_dir": (0.3, 0.2, 0.9), "irradiance": 3.0}
    mine, _ = renderer.render(hf, **view, **light, depth_scale=0.1,
                              method_file=tmp_path / "m.glsl")
    pom, _ = renderer.render(hf, **view, **light, depth_scale=0.1, method="pom")
    assert mine["coverage"].any()
    for name in ("coverage", "uv", "visibility", "fetches_view", "fetches_light"):
        assert np.array_equal(mine[name], pom[name]), name


@pytest.fixture(scope="module")
def renderer(gl_context):
    return pom_gl.Renderer(gl_context)


# -- what the compiler sees -------------------------------------------------------------------

BOMB = ("#define R1(x) x x x x\n#define R2(x) R1(R1(x))\n#define R3(x) R2(R2(x))\n"
        "#define R4(x) R3(R3(x))\n#define R5(x) R4(R4(x))\n#define R6(x) R5(R5(x))\n")


@pytest.mark.parametrize("prelude, body, fragment", [
    # issue 30's 773 bytes: 4^8 copies of the statement (R4: past 90 s of compiling)
    (BOMB, "    R4(uv.x += 1e-9 * fetchDepth(uv);)", r"m\.glsl:8: .*over 64000 tokens"),
    # two levels more: 4^32 copies (23 GB before the OOM killer ended the process)
    (BOMB, "    R6(uv.x += 1e-9 * fetchDepth(uv);)", r"m\.glsl:8: .*over 64000 tokens"),
    # the same through an object-like macro that names a function-like one (rescanning)
    (BOMB + "#define G R4\n", "    G(uv.x += 1e-9;)", r"m\.glsl:9: .*over 64000 tokens"),
    # one statement of 20000 terms (it overflowed the compiler's stack: exit 139)
    ("", "    float d = " + "+".join(["uv.x"] * 20000) + ";", r"m\.glsl:2: .*statement of over"),
    ("", "    float d = " + "(" * 100 + "uv.x" + ")" * 100 + ";", r"m\.glsl:2: .*nested over 32"),
])
def test_what_the_compiler_would_see_is_bounded_first(tmp_path, prelude, body, fragment):
    path = method(tmp_path, body, prelude)
    start = time.perf_counter()
    with pytest.raises(pom_gl.MethodRefused, match=fragment) as exc:
        composed(path)
    assert time.perf_counter() - start < 5.0  # refused before any compiling
    assert "\n" not in str(exc.value)


def test_the_builtins_are_far_inside_the_bounds():
    # the limits are 16 times the largest built-in, so no honest method is near them
    for name in pom_gl.list_methods():
        c = glsl._Composer(glsl.load_builtin(f"methods/{name}.glsl"), None)
        c.expand(load_builtin("frame.frag.glsl"), (), method_side=False)
        m = glsl_bounds.measure_method_side(c.method_lines)
        assert m.count * 10 < glsl_bounds.MAX_EXPANDED_TOKENS, (name, m.count)
        assert m.longest * 10 < glsl_bounds.MAX_STATEMENT_TOKENS, (name, m.longest)
        assert m.deepest * 4 < glsl_bounds.MAX_NESTING, (name, m.deepest)


def test_a_compiler_crash_is_caught_in_the_child(renderer, tmp_path, monkeypatch):
    # with the static bound lifted, the 20000-term statement reaches the compiler, which
    # crashes (SIGSEGV): in the child, so this process lives and says so in one line
    monkeypatch.setattr(glsl_bounds, "MAX_STATEMENT_TOKENS", 10**9)
    monkeypatch.setattr(glsl_bounds, "MAX_EXPANDED_TOKENS", 10**9)
    path = method(tmp_path, "    float d = " + "+".join(["uv.x"] * 20000) + ";")
    hf = renderer.heightfield(np.zeros((4, 4), np.float32))
    with pytest.raises(pom_gl.MethodRefused, match=r"m\.glsl: .*compiler crashed.*SIGSEGV"):
        renderer.render(hf, **patch_view(60, 30, 16, 2.0, 40.0, depth_scale=0.1),
                        depth_scale=0.1, method_file=path)


def test_a_compile_past_the_time_limit_is_refused(renderer, tmp_path, monkeypatch):
    monkeypatch.setattr(compile_guard, "TIME_LIMIT_S", 0.01)
    path = method(tmp_path, "    uv.x += 0.0;")
    hf = renderer.heightfield(np.zeros((4, 4), np.float32))
    with pytest.raises(pom_gl.MethodRefused, match=r"m\.glsl: .*did not finish it within"):
        renderer.render(hf, **patch_view(60, 30, 16, 2.0, 40.0, depth_scale=0.1),
                        depth_scale=0.1, method_file=path)


def test_a_user_program_is_checked_in_a_child_once(renderer, tmp_path, monkeypatch):
    calls = []
    real = subprocess.run
    monkeypatch.setattr(compile_guard.subprocess, "run",
                        lambda *a, **k: calls.append(a) or real(*a, **k))
    path = method(tmp_path, "    uv.x += 0.0 * fetchDepth(uv);")
    hf = renderer.heightfield(np.zeros((4, 4), np.float32))
    for _ in range(2):
        renderer.render(hf, **patch_view(60, 30, 16, 2.0, 40.0, depth_scale=0.1),
                        depth_scale=0.1, method_file=path)
        pom_gl.Renderer(renderer.ctx).render(  # a second renderer: the process remembers
            hf, **patch_view(60, 30, 16, 2.0, 40.0, depth_scale=0.1), depth_scale=0.1,
            method_file=path)
    assert len(calls) == 1
    renderer.render(hf, **patch_view(60, 30, 16, 2.0, 40.0, depth_scale=0.1),
                    depth_scale=0.1, method="pom")  # a built-in: never in a child
    assert len(calls) == 1


def _limited() -> None:  # the whole CLI under a limit: a regression cannot take the machine
    resource.setrlimit(resource.RLIMIT_DATA, (6 << 30, 6 << 30))


@pytest.mark.parametrize("body", [
    "    R6(uv.x += 1e-9 * fetchDepth(uv);)",
    "    float d = " + "+".join(["uv.x"] * 20000) + ";",
])
def test_the_grader_survives_a_compiler_bomb(tmp_path, body):
    path = method(tmp_path, body, BOMB)
    proc = subprocess.run(
        [sys.executable, "-m", "study.cli", "grade", str(path), "--out", str(tmp_path / "g"),
         "--cache-dir", str(tmp_path / "cache")],
        capture_output=True, text=True, timeout=120, preexec_fn=_limited, cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("pom-study: error:")]
    assert len(errors) == 1 and str(path) in errors[0] and "refused" in errors[0], proc.stderr
