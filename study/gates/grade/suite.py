"""Orchestration: the suite's settings, the method resolved and checked (its includes,
``--no-builtin-methods``), rendered and measured on every view with the NaN probe,
scored and diagnosed, the page written; and the verb's ``main``."""

from __future__ import annotations

import json
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from study.core import drive
from study.core.cache import Cache, write_text_atomic
from study.core.paths import SCENES_DIR
from study.core.scene import load_scene
from study.gates.grade.defects import diagnose
from study.gates.grade.measure import ViewMeasure, march_layers, measure_view
from study.gates.grade.page import (
    default_out,
    error_line,
    format_text,
    gradescope_results,
    render_html,
    view_images,
)
from study.gates.grade.probe import write_probe
from study.gates.grade.rubric import FLAT_SCENE, MAX_TOTAL, RELIEF_SCENES
from study.gates.grade.score import CriterionResult, Grade, loop_where, score_rubric, zero_grade

SUITE_DIR = SCENES_DIR / "suites"
TRUTH_OPTIONS = {"truth_spp": 4, "shadow_rays": 4, "mesh_refine": 2}


def suite_settings() -> list[drive.Setting]:
    """The grading views, flat map first: one setting per (scene, view)."""
    out = []
    for name in (FLAT_SCENE, *RELIEF_SCENES):
        scene = load_scene(SUITE_DIR / f"{name}.toml")
        out.extend(drive.settings_of(scene, **TRUTH_OPTIONS))
    return out


def score_criteria(views: list[ViewMeasure],
                   params: dict[str, Any] | None = None) -> list[CriterionResult]:
    """Every rubric line scored (:func:`~study.gates.grade.score.score_rubric`), then the
    defect classes that explain the lost points (:func:`diagnose`; ``params`` are the
    method's declared parameter defaults)."""
    out = score_rubric(views)
    diagnose(views, out, params or {})
    return out


def resolve_method(name_or_path: str | Path) -> tuple[str, Path | None]:
    """(what to render, the file) for a built-in name or a path; FileNotFoundError for a
    path that does not exist."""
    import pom_gl

    s = str(name_or_path)
    if s in pom_gl.list_methods():
        return s, pom_gl.method_info(s).path
    p = Path(s).expanduser()
    if not p.is_file():
        raise FileNotFoundError(f"{p}: no such method file (and not a built-in method: "
                                f"{', '.join(pom_gl.list_methods())})")
    return str(p.resolve()), p.resolve()


def _provenance() -> dict[str, Any]:
    from study.gates.check import provenance

    return provenance()


class _ZeroGrade(Exception):
    """A method that scores zero during the suite: its status and the message to show."""

    def __init__(self, status: str, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message


def _render_or_zero(setting: drive.Setting, method: str,
                    cache: Cache) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """(buffers, stats) of the method on one setting; _ZeroGrade where it does not compile,
    is refused or cannot be rendered."""
    import pom_gl

    try:
        return drive.render_pom(setting, method, {}, cache)
    except pom_gl.ShaderCompileError as exc:
        raise _ZeroGrade("does not compile", f"Does not compile:\n{exc}") from exc
    except pom_gl.MethodRefused as exc:
        raise _ZeroGrade("refused", str(exc)) from exc
    except pom_gl.ShaderError as exc:
        raise _ZeroGrade("refused", f"Cannot be rendered: {exc}") from exc


def _measure_suite(method: str, path: Path | None, cache: Cache, images: bool
                   ) -> tuple[list[ViewMeasure], dict[str, dict[str, np.ndarray]], list[str]]:
    """(views, image strips by label when ``images``, messages): the method rendered and
    measured on every setting of the suite, with the NaN probe and, on the flat map, plain
    texturing beside it. _ZeroGrade where a render fails."""
    import pom_gl

    views: list[ViewMeasure] = []
    strips: dict[str, dict[str, np.ndarray]] = {}
    messages: list[str] = []
    with tempfile.TemporaryDirectory(prefix="pom-grade-") as tmp:
        probe_file = write_probe(path, Path(tmp)) if path is not None else None
        if probe_file is None:
            messages.append("NaN probe skipped: the file's name cannot be #included.")
        for setting in suite_settings():
            truth = drive.truth_of(setting, cache)
            bufs, stats = _render_or_zero(setting, method, cache)
            probe = None
            if probe_file is not None:
                try:
                    probe, _ = drive.render_pom(setting, str(probe_file), {}, cache)
                except pom_gl.ShaderError as exc:
                    messages.append(f"NaN probe failed to build ({exc}); NaN not checked.")
                    probe_file = None
            plain = None
            if setting.scene.name == FLAT_SCENE:
                plain, _ = drive.render_pom(setting, "flat", {}, cache)
            layers = march_layers(setting, method, cache) \
                if setting.scene.name in RELIEF_SCENES else None
            vm = measure_view(setting, cache, truth, bufs, stats, probe, plain, layers)
            views.append(vm)
            if images:
                strips[vm.label] = view_images(setting, cache, truth, bufs)
    return views, strips, messages


def _suite_messages(views: list[ViewMeasure]) -> list[str]:
    """The page's messages on NaN, Inf and loops that did not end, summed over the views."""
    messages = []
    nan = sum(v.nan_px for v in views)
    if nan:
        messages.append(f"parallax() returned NaN or Inf at {nan} pixels (those fragments are "
                        "discarded): every criterion measured on such a view scores zero.")
    snan = sum(v.shadow_nan_px for v in views)
    if snan:
        messages.append(f"shadow() returned NaN or Inf at {snan} pixels.")
    loops = sum(v.loop_budget_px for v in views)
    if loops:
        messages.append(f"A loop {loop_where(views)} did not end at {loops} pixels: pom_gl "
                        "stopped it after "
                        "POM_LOOP_BUDGET = 4096 iterations. Every loop must advance toward "
                        "its exit; every criterion measured on such a view scores zero.")
    return messages


def included_files(method: str) -> dict[str, list[str]]:
    """What a method includes (after the method checks): ``builtin``, the built-in files by
    name (``methods/relief.glsl``, ``march.glsl``), and ``own``, the file's own includes by
    path relative to its folder. A built-in graded by name lists what it includes."""
    from pom_gl.glsl import builtin_name, method_tree
    from pom_gl.methods import load_method

    src = load_method(method)
    builtin, own = [], []
    for f, _ in method_tree(src)[1:]:
        name = builtin_name(f)
        if name is not None:
            builtin.append(name)
        elif f.path is not None and src.root is not None:
            own.append(f.path.relative_to(src.root).as_posix())
    return {"builtin": builtin, "own": own}


def builtin_methods_refusal(file: str, includes: dict[str, list[str]]) -> str | None:
    """The message that refuses a file including a built-in method, under
    ``--no-builtin-methods`` (a course's setting); None where it includes none."""
    from pom_gl.glsl import BUILTIN_METHOD_FOLDERS

    methods = [n for n in includes.get("builtin", []) if n.startswith(BUILTIN_METHOD_FOLDERS)]
    if not methods:
        return None
    return (f"{file}: method file refused: it includes the built-in method "
            f"{', '.join(methods)}, and this grade does not allow built-in methods "
            "(--no-builtin-methods): write the method yourself; the library files "
            "(march.glsl, shadow.glsl, ...) may still be included")


def grade(name_or_path: str | Path, cache: Cache, out_dir: Path | None = None,
          builtin_methods: bool = True) -> Grade:
    """Grade one method (a built-in name or a .glsl path) on the fixed suite; with
    ``out_dir``, also write the feedback page, its images and ``grade.json`` there. With
    ``builtin_methods`` False (a course's ``--no-builtin-methods``), a file that includes a
    built-in method (``methods/*.glsl``) is refused with zero points."""
    import pom_gl

    t0 = time.perf_counter()
    method, path = resolve_method(name_or_path)
    shown = str(name_or_path)
    name = Path(method).stem if path is not None and method not in pom_gl.list_methods() \
        else method
    try:
        pom_gl.method_info(method)
        includes = included_files(method)
    except pom_gl.MethodRefused as exc:  # its message says "method file refused" once
        g = zero_grade(shown, name, "refused", str(exc))
        return _finish(g, out_dir, t0)
    except pom_gl.ShaderError as exc:
        g = zero_grade(shown, name, "refused", f"Method file cannot be composed: {exc}")
        return _finish(g, out_dir, t0)
    refusal = None if builtin_methods else builtin_methods_refusal(shown, includes)
    if refusal is not None:
        g = zero_grade(shown, name, "refused", refusal)
        g.includes = includes
        return _finish(g, out_dir, t0)

    try:
        views, strips, messages = _measure_suite(method, path, cache, out_dir is not None)
    except _ZeroGrade as z:
        return _finish(zero_grade(shown, name, z.status, z.message), out_dir, t0)
    criteria = score_criteria(views, dict(pom_gl.method_info(method).params))
    messages += _suite_messages(views)
    g = Grade(file=shown, method=name, status="graded",
              total=round(sum(c.points for c in criteria), 1), max_total=MAX_TOTAL,
              criteria=criteria, messages=messages, views=views,
              defects=[d for c in criteria for d in c.defects], includes=includes)
    return _finish(g, out_dir, t0, strips)


def _finish(g: Grade, out_dir: Path | None, t0: float,
            strips: dict[str, dict[str, np.ndarray]] | None = None) -> Grade:
    g.provenance = _provenance()
    if out_dir is not None:
        from study.core import buffers as buffers_mod

        out_dir = Path(out_dir)
        for v in g.views:
            for kind, img in (strips or {}).get(v.label, {}).items():
                rel = f"images/{v.scene}__{v.view}_{kind}.png"
                buffers_mod.save_png(out_dir / rel, img)
                v.images[kind] = rel
        page = out_dir / "index.html"
        g.page = str(page)
        g.seconds = time.perf_counter() - t0
        write_text_atomic(page, render_html(g))
        write_text_atomic(out_dir / "grade.json", json.dumps(g.to_json(), indent=1) + "\n")
    g.seconds = time.perf_counter() - t0
    return g


@dataclass(frozen=True)
class GradeRequest:
    """What ``pom-study grade`` grades (study/cli/grade.py fills every field): ``file`` a
    .glsl file or a built-in name, ``out`` the page's folder (None: :func:`default_out`),
    ``no_builtin_methods`` refuse a file that includes one, ``format`` what is printed
    (``text``: the table; ``json``: the grade as JSON; ``gradescope``: also write
    ``results.json`` in Gradescope's format beside the page, :func:`gradescope_results`);
    ``cache_dir`` (None: the default) and ``no_cache``."""

    file: str
    out: str | None
    no_builtin_methods: bool
    format: str
    cache_dir: str | None
    no_cache: bool


def main(request: GradeRequest) -> int:
    """``pom-study grade``: the grade printed and its page written; exit 1 where the method
    was refused or failed (its zero grade is written too)."""
    from study.core.paths import check_outputs, output_dir

    cache = Cache(request.cache_dir, enabled=not request.no_cache)
    out_dir = output_dir(request.out if request.out is not None else default_out(request.file), "--out")
    outputs = ["index.html", "grade.json"] + (["results.json"]
                                              if request.format == "gradescope" else [])
    check_outputs(out_dir, outputs, "--out")
    g = grade(request.file, cache, out_dir, builtin_methods=not request.no_builtin_methods)
    if request.format == "json":
        print(json.dumps(g.to_json(), indent=1))
    elif request.format == "gradescope":
        results = out_dir / "results.json"
        write_text_atomic(results, json.dumps(gradescope_results(g), indent=1) + "\n")
        print(f"{g.file}: {g.status}, {g.total:g} / {g.max_total:g}; Gradescope results: "
              f"{results}")
    else:
        print(format_text(g))
        print(f"feedback page: {g.page} ({g.seconds:.1f} s)")
    if g.status != "graded":  # the grade (0 points, the page) is written; the exit says why
        print(f"pom-study: error: {error_line(g)}", file=sys.stderr)
        return 1
    return 0
