"""Scoring: each rubric line's points from the measured views (log or linear between its
two thresholds, zero where NaN or an endless loop gates it), and the :class:`Grade`."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from study.gates.grade.measure import ViewMeasure
from study.gates.grade.rubric import (
    DEEP_FULL,
    FETCH_BUDGET,
    FETCH_ZERO,
    FLAT_SCENE,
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


def log_score(value: float, full_at: float, zero_at: float) -> float:
    """1 at or below ``full_at``, 0 at or above ``zero_at``, log-linear between."""
    if not math.isfinite(value):
        return 0.0
    if value <= full_at:
        return 1.0
    if value >= zero_at or zero_at <= full_at:
        return 0.0
    return math.log(zero_at / value) / math.log(zero_at / full_at)


def linear_score(value: float, full_at: float, zero_at: float) -> float:
    """1 at ``full_at``, 0 at ``zero_at`` (either order), linear between, clamped."""
    if not math.isfinite(value):
        return 0.0
    if full_at == zero_at:
        return 1.0 if value == full_at else 0.0
    return float(min(1.0, max(0.0, (value - zero_at) / (full_at - zero_at))))


@dataclass
class CriterionResult:
    """One rubric line as graded: points, the numbers, and what the feedback says. ``defects``
    are the names of the :data:`DEFECTS` classes found that this line's symptoms name."""

    name: str
    title: str
    points: float
    max_points: float
    explanation: str
    thresholds: str
    measured: dict[str, Any] = field(default_factory=dict)
    symptoms: list[str] = field(default_factory=list)
    views: list[str] = field(default_factory=list)
    zeroed: str | None = None
    defects: list[str] = field(default_factory=list)


def _views_of(c: Criterion, views: list[ViewMeasure]) -> list[ViewMeasure]:
    scenes = (FLAT_SCENE,) if c.name == "flat" else RELIEF_SCENES
    return [v for v in views if v.scene in scenes and v.view in c.views]


def _r(x: float | None, nd: int = 3) -> float | None:
    return None if x is None else float(round(x, nd))


def pct(x: float) -> str:
    return f"{100 * x:.1f}%"


def _where(items: list[tuple[str, int]]) -> str:
    total = sum(n for _, n in items)
    shown = ", ".join(f"{lbl}: {n}" for lbl, n in items[:3])
    more = f", ... ({len(items)} views)" if len(items) > 3 else ""
    return f"{total} px ({shown}{more})"


def _gate(c: Criterion, vs: list[ViewMeasure]) -> str | None:
    """Why a criterion is zero whatever its numbers: NaN or a loop that did not end."""
    reasons = []
    nan = [(v.label, v.nan_px) for v in vs if v.nan_px]
    if nan:
        reasons.append(f"parallax() returned NaN or Inf at {_where(nan)}")
    if c.name == "shadow":
        snan = [(v.label, v.shadow_nan_px) for v in vs if v.shadow_nan_px]
        if snan:
            reasons.append(f"shadow() returned NaN or Inf at {_where(snan)}")
    loops = [(v.label, v.loop_budget_px) for v in vs if v.loop_budget_px]
    if loops:
        reasons.append(f"a loop {loop_where(vs)} did not end at {_where(loops)}; pom_gl "
                       "stopped it after POM_LOOP_BUDGET = 4096 iterations")
    return "; ".join(reasons) or None


def loop_where(vs: list[ViewMeasure]) -> str:
    """Which function's loop ran out of the budget: parallax() (the frame notes it before
    shadow() runs), shadow(), or both, on different pixels."""
    light = sum(v.loop_budget_shadow_px for v in vs)
    view = sum(v.loop_budget_px for v in vs) - light
    return ("in parallax() and in shadow()" if view and light else
            "in shadow()" if light else "in parallax()")


def _unmeasured(res: CriterionResult, why: str) -> float:
    """Zero points for a criterion measured on no pixels, and the line that says why: no
    pixel is no evidence, so it earns nothing (a method that discards every fragment once
    got the full shadow and cost points, whose errors over no pixels were 0)."""
    res.zeroed = f"measured on no pixels: {why}"
    res.symptoms.append(f"Zero points: {res.zeroed}.")
    return 0.0


def score_flat(c: Criterion, vs: list[ViewMeasure], res: CriterionResult) -> float:
    """The mean per-pixel flat score (:func:`flat_pixel_score`); full from 0.999."""
    fracs = [v.flat_unchanged if v.flat_unchanged is not None else 0.0 for v in vs]
    frac = float(np.mean(fracs)) if fracs else 0.0
    res.measured = {"unchanged": {v.label: _r(v.flat_unchanged, 4) for v in vs},
                    "uv_move_max_texels": {v.label: _r(v.flat_uv_max, 4) for v in vs},
                    "uv_move_median_texels": {v.label: _r(v.flat_uv_median, 4) for v in vs},
                    "along_ray_median": {v.label: _r(v.flat_along_ray, 4) for v in vs},
                    "depth_returned_max": {v.label: _r(v.flat_depth_max, 4) for v in vs},
                    "coverage_changed_px": {v.label: v.flat_coverage_diff_px for v in vs}}
    return 1.0 if frac >= 0.999 else frac


def _parallax_view_scores(vs: list[ViewMeasure], res: CriterionResult) -> dict[str, float]:
    """Each view's score, by label: log-scaled from UV_FULL_P95 down to the error plain
    texturing would make; 0 where the method covers under MIN_COVERAGE of the patch."""
    scores = {}
    for v in vs:
        if v.coverage < MIN_COVERAGE or v.uv_p95 is None:
            scores[v.label] = 0.0
            res.symptoms.append(f"At {v.label} your method covers only {pct(v.coverage)} of "
                                "the surface the truth sees through the patch: the view "
                                "scores 0.")
            continue
        scores[v.label] = log_score(v.uv_p95, UV_FULL_P95, v.no_parallax_p95 or 0.0)
    return scores


def score_parallax(c: Criterion, vs: list[ViewMeasure], res: CriterionResult) -> float:
    scores = _parallax_view_scores(vs, res)
    res.measured = {
        "uv_err_p95_texels": {v.label: _r(v.uv_p95) for v in vs},
        "uv_err_mean_texels": {v.label: _r(v.uv_mean) for v in vs},
        "full_at_texels": UV_FULL_P95,
        "zero_at_texels": {v.label: _r(v.no_parallax_p95) for v in vs},
        "shift_ratio": {v.label: _r(v.shift_ratio) for v in vs},
        "layer_texels": {v.label: _r(v.layer_texels) for v in vs},
        "view_fetches_max": {v.label: _r(v.fetches_view_max, 1) for v in vs},
        "march_layers": {v.label: _r(v.layers, 1) for v in vs},
        "hit_below_surface": {v.label: _r(v.surface_gap, 4) for v in vs},
        "uv_ahead_of_depth": {v.label: _r(v.ray_gap, 4) for v in vs},
        "coverage": {v.label: _r(v.coverage) for v in vs},
        "view_scores": {k: _r(s) for k, s in scores.items()},
    }
    return float(np.mean(list(scores.values()))) if scores else 0.0


def score_depth(c: Criterion, vs: list[ViewMeasure], res: CriterionResult) -> float:
    deep = sum(v.deep_px for v in vs)
    reached = sum(v.deep_reached for v in vs)
    frac = reached / deep if deep else 1.0
    returned = [v.deepest_returned for v in vs if v.deepest_returned is not None]
    truth = [v.deepest_truth for v in vs if v.deepest_truth is not None]
    res.measured = {
        "deep_px": {v.label: v.deep_px for v in vs},
        "reached_px": {v.label: v.deep_reached for v in vs},
        "reached": _r(frac, 4),
        "deepest_returned": _r(max(returned)) if returned else None,
        "deepest_truth": _r(max(truth)) if truth else None,
        "full_at": DEEP_FULL,
    }
    if not deep:
        return _unmeasured(res, "the truth sees no deep pixel in these views")
    return min(1.0, frac / DEEP_FULL)


def score_silhouette(c: Criterion, vs: list[ViewMeasure], res: CriterionResult) -> float:
    false_px = sum(v.sil_false_px for v in vs)
    holes = sum(v.sil_holes_in_px for v in vs)
    union = sum(v.sil_union_in_px for v in vs)
    err = (false_px + holes) / union if union else 0.0
    zero = sum(v.quad_false_px for v in vs) / max(sum(v.quad_union_px for v in vs), 1)
    res.measured = {
        "false_surface_px": {v.label: v.sil_false_px for v in vs},
        "holes_in_patch_px": {v.label: v.sil_holes_in_px for v in vs},
        "error_in_patch": _r(err, 4),
        "full_at": SIL_FULL,
        "zero_at": _r(zero, 4),
        "sil_1miou": {v.label: _r(v.metrics.get("sil_1miou"), 4) for v in vs},
    }
    if not union:
        return _unmeasured(res, "neither your method nor the truth covers a pixel of the patch")
    return linear_score(err, SIL_FULL, zero) if zero > SIL_FULL else float(err <= SIL_FULL)


def shadow_view_errors(vs: list[ViewMeasure]) -> dict[str, float]:
    """Each view's shadow error, by label: (missed + false) pixels per pixel the truth shows
    in cast shadow there; views where the truth shows none are left out."""
    return {v.label: (v.shadow_missed_px + v.shadow_false_px) / v.shadowed_px
            for v in vs if v.shadowed_px}


def score_shadow(c: Criterion, vs: list[ViewMeasure], res: CriterionResult) -> float:
    """The mean of the views' scores, each linear in its own error (:func:`shadow_view_errors`)
    from SHADOW_FULL to SHADOW_ZERO: a view whose shadows are a third wrong cannot be hidden
    by views that are right (pooled, a third of stairs/top's shadows missed once scored
    full). The symptom names the view that lost the most points."""
    errs = shadow_view_errors(vs)
    scores = {k: linear_score(e, SHADOW_FULL, SHADOW_ZERO) for k, e in errs.items()}
    res.measured = {
        "truth_shadowed_px": {v.label: v.shadowed_px for v in vs},
        "missed_px": {v.label: v.shadow_missed_px for v in vs},
        "false_px": {v.label: v.shadow_false_px for v in vs},
        "dark_only_under_mirrored_light_px": {v.label: v.shadow_mirror_only_px for v in vs},
        "light_fetches_per_px": {v.label: _r(v.fetches_light_mean, 2) for v in vs},
        "wrong_per_shadowed_px": {k: _r(e, 4) for k, e in errs.items()} or None,
        "view_scores": {k: _r(x) for k, x in scores.items()} or None,
        "full_at": SHADOW_FULL,
        "zero_at": SHADOW_ZERO,
        **{k: {v.label: _r(v.metrics.get(k), 4) for v in vs}
           for k in ("shadow_disagree", "shadow_occl_disagree", "shadow_term_disagree")},
    }
    if not scores:
        return _unmeasured(res, "no pixel the truth shows in cast shadow is one your method "
                                "covers, finds within a texel and faces the light at")
    mean = float(np.mean(list(scores.values())))
    worst = min(scores, key=scores.get)
    if scores[worst] < 1.0:
        v = next(v for v in vs if v.label == worst)
        lost = c.points * (1.0 - scores[worst]) / len(scores)
        res.symptoms.append(
            f"Most points lost at {worst}: {v.shadow_missed_px} of the {v.shadowed_px} pixels "
            f"the truth shows in cast shadow are lit and {v.shadow_false_px} are dark where the "
            f"truth is lit ({errs[worst]:.3f} wrong per shadowed pixel, full at "
            f"<= {SHADOW_FULL}): {lost:.1f} of the {c.points:g} points.")
    return mean


def score_cost(c: Criterion, vs: list[ViewMeasure], res: CriterionResult) -> float:
    per_view = [v.fetches_mean for v in vs if v.fetches_mean is not None]
    mean = float(np.mean(per_view)) if per_view else None
    res.measured = {
        "fetches_per_px": _r(mean, 2),
        "fetches_per_px_by_view": {v.label: _r(v.fetches_mean, 2) for v in vs},
        "fetches_max": {v.label: v.metrics.get("fetches_max") for v in vs},
        "full_at": FETCH_BUDGET,
        "zero_at": FETCH_ZERO,
    }
    if not per_view:
        return _unmeasured(res, "your method covers no pixel, so no fetch per covered pixel "
                                "was counted")
    return linear_score(mean, FETCH_BUDGET, FETCH_ZERO)


SCORERS = {"flat": score_flat, "parallax_moderate": score_parallax,
           "parallax_grazing": score_parallax, "depth": score_depth,
           "silhouette": score_silhouette, "shadow": score_shadow, "cost": score_cost}


def score_rubric(views: list[ViewMeasure]) -> list[CriterionResult]:
    """Every rubric line scored, in :data:`RUBRIC` order: a gated line (NaN, an endless
    loop) scores zero whatever its numbers. The defect classes are named after
    (:func:`study.gates.grade.suite.score_criteria`)."""
    out = []
    for c in RUBRIC:
        vs = _views_of(c, views)
        res = CriterionResult(c.name, c.title, 0.0, c.points, c.explanation, c.thresholds,
                              views=[v.label for v in vs])
        s = SCORERS[c.name](c, vs, res)
        gate = _gate(c, vs)
        if gate:
            res.zeroed = gate
            res.symptoms = [f"Zero points: {gate}."]
            s = 0.0
        res.points = round(c.points * s, 1)
        out.append(res)
    return out


@dataclass
class Grade:
    """The result of grading one method file."""

    file: str
    method: str
    status: str                      # "graded", "does not compile", "refused"
    total: float
    max_total: float
    criteria: list[CriterionResult]
    messages: list[str] = field(default_factory=list)
    views: list[ViewMeasure] = field(default_factory=list)
    defects: list[str] = field(default_factory=list)   # DEFECTS classes found, in order
    provenance: dict[str, Any] = field(default_factory=dict)
    page: str | None = None
    seconds: float = 0.0
    # the files the method includes: built-in ones by name ("methods/relief.glsl"), the
    # file's own by path relative to its folder
    includes: dict[str, list[str]] = field(default_factory=dict)

    def criterion(self, name: str) -> CriterionResult:
        return next(c for c in self.criteria if c.name == name)

    def to_json(self) -> dict[str, Any]:
        return _json_safe(asdict(self))


def _json_safe(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None if math.isnan(x) else ("inf" if x > 0 else "-inf")
    if isinstance(x, np.generic):
        return _json_safe(x.item())
    return x


def zero_grade(file: str, method: str, status: str, message: str) -> Grade:
    criteria = [CriterionResult(c.name, c.title, 0.0, c.points, c.explanation, c.thresholds,
                                symptoms=[f"Zero points: {status}."], zeroed=status)
                for c in RUBRIC]
    return Grade(file=file, method=method, status=status, total=0.0, max_total=MAX_TOTAL,
                 criteria=criteria, messages=[message])
