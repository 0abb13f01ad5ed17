"""Grading a parallax method against the truth: ``pom-study grade FILE.glsl``.

A user's method (the plug-in interface of ``docs/methods.md``, ``docs/assignment.md``), or a
built-in by name, is rendered with its default parameters on a fixed suite, the scenes
``scenes/suites/grade_*.toml`` (a flat map; bricks, sine waves and stairs seen from
above, at 45 degrees and at 15 degrees, lit by a low hard light), and compared with the
ray-traced truth of every view. Each criterion of :data:`RUBRIC` turns measured numbers
into points between two stated thresholds; the total is out of 100.

Where points are lost, :func:`diagnose` names the cause from the table :data:`DEFECTS`, one
row per class of defect (its name, the criteria that carry it, the words that name it, what
it measures and its test); docs/assignment.md lists them.

Everything is judged from the truth and the camera alone, never from the shader's text:
the entry point of every pixel (where its ray meets the reference plane, from the camera)
and the truth's visible point give the true parallax shift, the truth's depth there, its
coverage and its shadows. From these, and from whether the returned point lies on the
surface (hit.z against D(hit.xy)) and on its own view ray, the grader also names the
*cause* of a lost criterion (an offset not divided by viewTS.z, a stale depth, a march that
stops before the deepest layers, a step count that does not grow at grazing views, a
shadow that never darkens ...), because those are the defects engines have shipped.

A file that does not compile, is refused (it reads a sampler, misses a function), loops
without end (pom_gl stops every loop after ``POM_LOOP_BUDGET`` iterations and counts the
pixels) or returns NaN (found by rendering it a second time through a small wrapper that
turns NaN into a visible point) gets a clear message and zero on the criteria it fails;
the grader itself never crashes or hangs on it.

Outputs: a text table (or ``--json``), and an HTML page with the user's images beside the
truth and the error maps, each criterion explained with its numbers and thresholds.

The package holds one module per concern, and imports go one way, each module importing only
those before it here: ``rubric`` (the criteria, thresholds and the suite's scenes),
``measure`` (the numbers of one view), ``score`` (points per criterion, the :class:`Grade`),
``defects`` (:data:`DEFECTS`, :func:`diagnose`, the advice), ``probe`` (the NaN probe),
``page`` (the HTML page, the text, the error line, the default folder) and ``suite``
(:func:`grade`, the suite, the includes, ``main``). This module re-exports their public names.
"""

from __future__ import annotations

from study.gates.grade.defects import (
    ADVICE,
    COARSE_LAYER,
    DEFECTS,
    LAYER_ERROR,
    STALE_TOL,
    Defect,
    Evidence,
    diagnose,
)
from study.gates.grade.measure import (
    LAYER_PROBE_DEPTHS,
    ViewMeasure,
    flat_pixel_score,
    march_layers,
    measure_view,
    shadow_masks,
)
from study.gates.grade.page import (
    CSS,
    default_out,
    error_line,
    format_text,
    gradescope_results,
    includes_line,
    render_html,
)
from study.gates.grade.probe import (
    PROBE_TEMPLATE,
    write_probe,
)
from study.gates.grade.rubric import (
    DEEP_DEPTH,
    DEEP_FULL,
    DEEP_TOL,
    FETCH_BUDGET,
    FETCH_ZERO,
    FLAT_DEPTH_TOL,
    FLAT_DEPTH_ZERO,
    FLAT_SCENE,
    FLAT_UV_TOL,
    FLAT_UV_ZERO,
    MAX_TOTAL,
    MIN_COVERAGE,
    RELIEF_SCENES,
    RUBRIC,
    SHADOW_FULL,
    SHADOW_ZERO,
    SIL_FULL,
    UV_FULL_P95,
    Criterion,
)
from study.gates.grade.score import (
    SCORERS,
    CriterionResult,
    Grade,
    linear_score,
    log_score,
    score_cost,
    score_depth,
    score_flat,
    score_parallax,
    score_rubric,
    score_shadow,
    score_silhouette,
)
from study.gates.grade.suite import (
    SUITE_DIR,
    TRUTH_OPTIONS,
    GradeRequest,
    builtin_methods_refusal,
    grade,
    included_files,
    main,
    resolve_method,
    score_criteria,
    suite_settings,
)

__all__ = ["ADVICE", "COARSE_LAYER", "CSS", "Criterion", "CriterionResult", "DEEP_DEPTH",
           "DEEP_FULL", "DEEP_TOL", "DEFECTS", "Defect", "Evidence", "FETCH_BUDGET", "FETCH_ZERO",
           "FLAT_DEPTH_TOL", "FLAT_DEPTH_ZERO", "FLAT_SCENE", "FLAT_UV_TOL", "FLAT_UV_ZERO",
           "Grade", "GradeRequest", "LAYER_ERROR", "LAYER_PROBE_DEPTHS", "MAX_TOTAL", "MIN_COVERAGE",
           "PROBE_TEMPLATE", "RELIEF_SCENES", "RUBRIC", "SCORERS", "SHADOW_FULL", "SHADOW_ZERO",
           "SIL_FULL", "STALE_TOL", "SUITE_DIR", "TRUTH_OPTIONS", "UV_FULL_P95", "ViewMeasure",
           "builtin_methods_refusal", "default_out", "diagnose", "error_line", "flat_pixel_score",
           "format_text", "grade", "gradescope_results", "included_files", "includes_line", "linear_score", "log_score",
           "main", "march_layers", "measure_view", "render_html", "resolve_method", "score_cost",
           "score_criteria", "score_depth", "score_flat", "score_parallax", "score_rubric",
           "score_shadow", "score_silhouette", "shadow_masks", "suite_settings", "write_probe"]
