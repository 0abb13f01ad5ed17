"""The defect classes: :data:`DEFECTS`, one row per class of defect the grader can name,
their tests, :func:`diagnose` (which names them where points were lost) and the advice
on a lost line that no class explains."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from study.gates.grade.measure import ViewMeasure, march_steps
from study.gates.grade.rubric import (
    FETCH_BUDGET,
    FLAT_DEPTH_TOL,
    FLAT_SCENE,
    FLAT_UV_TOL,
    RELIEF_SCENES,
    RUBRIC,
)
from study.gates.grade.score import CriterionResult, pct

# One home: each class of defect the grader can name is one row of DEFECTS, with the rubric
# lines whose feedback carries it, the words that name it there (unique to the class), what
# it measures (docs/assignment.md repeats these) and its test. A test reads the measured
# views only and returns the feedback sentence, with its numbers, or None.

STALE_TOL = 0.005           # depth units: a returned point this far off the surface (median)
LAYER_ERROR = 0.25          # an error "of the size of a layer": p95 >= this x a layer's span
COARSE_LAYER = 2.0          # texels: a layer of the view march spanning more is coarse
GROWTH_MIN = 0.5            # an adaptive count growing by less than this part of its range
                            # toward 15 degrees is pinned (_grows_too_little)
TRIP_CAP_MARGIN = 0.05      # depth units: a view reaches this much deeper than a short one


@dataclass
class Evidence:
    """What a defect test reads: the measured views, the criteria as scored (fraction of
    their points, by name) and the method's declared parameters."""

    views: list[ViewMeasure]
    scores: dict[str, float]
    params: dict[str, Any]
    target: str | None = None  # the rubric line a test's sentence will go to

    def target_views(self, vs: list[ViewMeasure]) -> list[ViewMeasure]:
        """Those of ``vs`` that the target line scores (all of them where none do), so a
        sentence quotes the numbers of the line it stands under."""
        names = next((c.views for c in RUBRIC if c.name == self.target), ())
        return [v for v in vs if v.view in names] or vs

    def relief(self, *names: str) -> list[ViewMeasure]:
        return [v for v in self.views if v.scene in RELIEF_SCENES
                and (not names or v.view in names)]

    def flat(self) -> list[ViewMeasure]:
        return [v for v in self.views if v.scene == FLAT_SCENE]

    def ratio(self, view: str) -> float | None:
        """The median shift ratio of the relief views named ``view``."""
        r = [v.shift_ratio for v in self.relief(view) if v.shift_ratio is not None]
        return float(np.median(r)) if r else None


@dataclass(frozen=True)
class Defect:
    """One class of defect: ``test`` returns the feedback sentence (containing ``words``) or
    None; the sentence goes to the first of ``criteria`` that lost points (none lost: the
    defect costs nothing and is not named). ``unless``: classes (earlier rows) that, when
    found, explain this one's evidence away."""

    name: str
    criteria: tuple[str, ...]
    words: str
    measures: str
    test: Callable[[Evidence], str | None]
    unless: tuple[str, ...] = ()


def _t_depth_as_height(e: Evidence) -> str | None:
    fl = [v for v in e.flat() if v.flat_depth_median is not None]
    if not fl or max(v.flat_depth_median for v in fl) < 0.5:
        return None
    d = max(v.flat_depth_median for v in fl)
    uv = max(v.flat_uv_median or 0.0 for v in fl)
    return (f"On the flat map (depth 0 everywhere) parallax() returns depth {d:.2f} (median) "
            f"and moves the UV {uv:.1f} texels: the depth read as a height (1 - D), so the "
            "flat top is taken for the bottom of the volume. The map stores depth: 0 is the "
            "top (docs/assignment.md).")


def _t_half_layer(e: Evidence) -> str | None:
    fl = [v for v in e.flat() if v.flat_uv_median is not None and v.flat_along_ray is not None]
    if not fl or any(v.flat_depth_median > FLAT_DEPTH_TOL for v in fl):
        return None
    if not all(v.flat_uv_median > FLAT_UV_TOL and 0.0 < v.flat_along_ray < 0.25 for v in fl):
        return None
    parts = ", ".join(f"{v.flat_uv_median:.2f} texels at {v.elevation:g} degrees "
                      f"({v.flat_along_ray:.3f} depth units along the ray, half a layer of "
                      f"{0.5 / v.flat_along_ray:.0f})" for v in fl)
    return (f"On the flat map the depth returned is 0 but the UV moves along the view ray: "
            f"{parts}. The search starts half a layer along the ray from the entry point "
            "(its first UV sample at uv - 0.5 * delta / n while its depth starts at 0): the "
            "UV and the depth of every sample are out of step by half a layer.")


def _t_flat_offset(e: Evidence) -> str | None:
    if e.scores.get("flat", 1.0) >= 0.999:
        return None
    fl = e.flat()
    uv = max((v.flat_uv_max or 0.0) for v in fl)
    dmax = max((v.flat_depth_max or 0.0) for v in fl)
    cov = sum(v.flat_coverage_diff_px for v in fl)
    return (f"On the flat map (depth 0 everywhere) the UV moves by up to {uv:.2f} texels, the "
            f"returned depth reaches {dmax:.2f} and {cov} px change coverage: where D = 0 a "
            "method must return the entry point itself at depth 0; is there an offset that "
            "does not scale with D?")


def _t_uv_sign(e: Evidence) -> str | None:
    r = [x for x in (e.ratio("moderate"), e.ratio("grazing")) if x is not None]
    if not r or max(r) > -0.3:
        return None
    return (f"The parallax shift points the wrong way: x{r[0]:.2f} of the truth's (median "
            "over the pixels that move). The ray marches the wrong way in UV: the point at "
            "depth d is uv0 - viewTS.xy / viewTS.z * depthScale * d (viewTS points toward "
            "the eye).")


def _t_no_divide_z(e: Evidence) -> str | None:
    r_mod, r_graz = e.ratio("moderate"), e.ratio("grazing")
    if r_mod is None or r_graz is None or not (r_graz < 0.8 and r_graz < r_mod - 0.1):
        return None
    return (f"The parallax shift shrinks toward grazing views: x{r_mod:.2f} of the truth's at "
            f"45 degrees, x{r_graz:.2f} at 15 degrees. A shift that shrinks with the view "
            "angle like viewTS.z (sin 45 = 0.71, sin 15 = 0.26) is the signature of an offset "
            "not divided by viewTS.z: the ray must move viewTS.xy / viewTS.z * depthScale in "
            "UV per unit of depth.")


def _t_no_parallax(e: Evidence) -> str | None:
    r = [x for x in (e.ratio("moderate"), e.ratio("grazing")) if x is not None]
    if not r or max(abs(x) for x in r) >= 0.05:
        return None
    return ("There is no parallax shift at all: the visible point is the entry point, "
            "wherever the truth's moves.")


def _t_first_layer(e: Evidence) -> str | None:
    vs = [v for v in e.relief() if v.fetches_view_max is not None
          and v.deepest_returned is not None]
    if not vs or any(v.fetches_view_max > 3 for v in vs):
        return None
    deepest = max(v.deepest_returned for v in vs)
    if not 0.0 < deepest <= 0.2:
        return None
    f = max(v.fetches_view_max for v in vs)
    return (f"The view march stops after its first layer: at most {f:.0f} fetches per pixel "
            f"and no returned depth below {deepest:.2f}, wherever the truth's visible point "
            "lies. Is a break or return outside the test for the surface?")


def _t_march_short(e: Evidence) -> str | None:
    vs = [v for v in e.relief() if v.deepest_returned is not None
          and v.deepest_truth is not None]
    short = [v for v in vs if v.deepest_returned < v.deepest_truth - 0.1]
    if not short:
        return None
    by = ", ".join(f"{v.deepest_returned:.2f} at {v.label} (truth {v.deepest_truth:.2f})"
                   for v in short[:4])
    # a trip cap: at a view with fewer layers the march goes deeper than it goes at any short
    # view, judged by the deepest point the truth needs there (each reached view returns
    # within 0.1 of its own) with a margin; layers that do not span 0..1 stop at one depth
    # at every view, and a view whose truth is shallow "reaches" it no deeper than that
    reached = [v for v in vs if v not in short]
    if reached and max(v.deepest_returned for v in short) + TRIP_CAP_MARGIN < max(
            min(v.deepest_returned, v.deepest_truth) for v in reached):
        why = ("it reaches the bottom at some views and not at others, where the march has "
               "more layers: a loop trip cap (a fixed iteration limit) below the layer count")
    else:
        why = "its layers do not span depths 0 to 1"
    return (f"The march stops before the deepest layers of the height volume: the deepest "
            f"point parallax() returns is {by}; {why}.")


def _moving(e: Evidence) -> list[ViewMeasure]:
    return [v for v in e.relief("moderate", "grazing") if v.surface_gap is not None
            and v.ray_gap is not None and v.ray_surface_gap_abs is not None]


def _t_stale_depth(e: Evidence) -> str | None:
    vs = _moving(e)
    stale = [v for v in vs if v.surface_gap_abs > STALE_TOL
             and v.ray_surface_gap_abs < 0.3 * v.surface_gap_abs]
    if not vs or len(stale) * 2 <= len(vs):
        return None
    gap = float(np.median([v.surface_gap for v in stale]))
    return (f"A stale depth: the UV you return is where the view ray meets the surface, but "
            f"the depth returned with it is not D at that UV (hit.z - D(hit.xy) = {gap:+.3f} "
            f"median, on {len(stale)} of {len(vs)} views): the depth of a layer, not of the "
            "refined point. Return the ray depth of the refined point; the light march starts "
            "from it.")


def _t_no_refinement(e: Evidence) -> str | None:
    vs = _moving(e)
    below = [v for v in vs if v.surface_gap > 0.2 / march_steps(v)
             and abs(v.ray_gap) < 0.3 * v.surface_gap and v.uv_p95 is not None
             and v.layer_texels and v.uv_p95 >= LAYER_ERROR * v.layer_texels]
    if not vs or len(below) * 2 <= len(vs):
        return None
    v = max(e.target_views(below), key=lambda x: x.uv_p95)
    n = march_steps(v)
    return (f"The hit is not refined between the layers: the returned point lies on the view "
            f"ray but below the surface (hit.z - D(hit.xy) = {v.surface_gap:.3f} median at "
            f"{v.label}, {v.surface_gap * n:.1f} of a layer of 1/{n:.0f}), "
            f"and the UV error (p95 {v.uv_p95:.2f} texels) is of the size of a layer's span "
            f"({v.layer_texels:.2f} texels). Refine between the last sample above the "
            "surface and the first below (POM's segment intersection, a binary or secant "
            "search).")


def _declared_range(e: Evidence) -> tuple[int, int] | None:
    """(min_steps, max_steps) where the method declares both, min below max."""
    lo, hi = e.params.get("min_steps"), e.params.get("max_steps")
    if isinstance(lo, int) and isinstance(hi, int) and not isinstance(lo, bool) and hi > lo:
        return lo, hi
    return None


def _grows_too_little(e: Evidence, n_top: float, n_graz: float, elevation: float) -> bool:
    """The layer count does not grow toward grazing views. With a declared range: under
    GROWTH_MIN of the growth Tatarchuk's mix(max_steps, min_steps, viewTS.z) gives from
    the top's count to the grazing view's (an adaptive count pinned near its minimum still
    grows by a layer or two, more than 1.25 x a count of 5); without one: at most 1.25 x."""
    declared = _declared_range(e)
    if declared is not None:
        lo, hi = declared
        expected = hi + (lo - hi) * math.sin(math.radians(elevation))
        if expected > n_top + 1.0:
            return (n_graz - n_top) / (expected - n_top) < GROWTH_MIN
    return n_graz <= 1.25 * n_top


def _fixed_count(e: Evidence) -> tuple[float, float, float] | None:
    """(steps looking straight down, most steps at 15 degrees, median layer span there in
    texels) when the step count does not grow toward grazing views (:func:`_grows_too_little`;
    the counts are the measured layers, :func:`march_steps`, without the fetches before the
    loop and in a refinement) and the grazing error is of the size of a layer; else None."""
    tops = [march_steps(v) for v in e.relief("top") if v.fetches_view_max is not None]
    graz = [v for v in e.relief("grazing") if v.fetches_view_max is not None
            and v.layer_texels is not None and v.uv_p95 is not None]
    if not tops or not graz:
        return None
    n_top, n_graz = max(tops), max(march_steps(v) for v in graz)
    layer = float(np.median([v.layer_texels for v in graz]))
    big = max(v.uv_p95 / v.layer_texels for v in graz)
    elevation = max(v.elevation for v in graz)
    if n_graz < 2 or not _grows_too_little(e, n_top, n_graz, elevation) \
            or layer <= COARSE_LAYER or big < LAYER_ERROR:
        return None
    return n_top, n_graz, layer


def _pinned(e: Evidence) -> bool:
    """A count that does not grow and sits at the declared min_steps (within a layer, or a
    quarter of it: the measured count is good to about a layer)."""
    declared = _declared_range(e)
    found = _fixed_count(e)
    return (found is not None and declared is not None
            and abs(found[0] - declared[0]) <= max(1.0, 0.25 * declared[0]))


def _t_pinned_steps(e: Evidence) -> str | None:
    if not _pinned(e):
        return None
    n_top, n_graz, layer = _fixed_count(e)
    return (f"The view march takes about {n_top:.0f} steps at every angle ({n_graz:.0f} at 15 "
            f"degrees), its min_steps = {e.params['min_steps']} although max_steps = "
            f"{e.params['max_steps']}: the step count is pinned at its minimum. At 15 degrees "
            f"a layer then spans about {layer:.1f} texels along the ray and the march steps "
            "over features; the count should grow toward grazing views (Tatarchuk 2006: "
            "mix(max_steps, min_steps, viewTS.z)).")


def _t_fixed_steps(e: Evidence) -> str | None:
    found = _fixed_count(e)
    if found is None or _pinned(e):
        return None
    n_top, n_graz, layer = found
    return (f"The view march is fixed at about {n_top:.0f} steps at every angle ({n_graz:.0f} "
            f"at 15 degrees): there a layer spans about {layer:.1f} texels along the ray, and "
            "the error is of that size. Let the step count grow toward grazing views "
            "(Tatarchuk 2006: mix(max_steps, min_steps, viewTS.z)).")


def _t_no_march(e: Evidence) -> str | None:
    graz = [v for v in e.relief("grazing") if v.fetches_view_max is not None]
    if not graz or max(v.fetches_view_max for v in graz) > 2:
        return None
    most = max(v.fetches_view_max for v in graz)
    fetches = ("No height fetch" if most == 0 else
               f"At most {most:.0f} height fetch{'es' if most > 1 else ''}")
    return (f"{fetches} per pixel on the view ray: the method does not march, so it "
            "cannot find where the ray meets the surface; occlusion is missed and the error "
            "grows at grazing views.")


def _t_coarse(e: Evidence) -> str | None:
    graz = [v for v in e.relief("grazing") if v.layer_texels is not None
            and v.uv_p95 is not None]
    coarse = [v for v in graz if v.layer_texels > COARSE_LAYER
              and v.uv_p95 >= LAYER_ERROR * v.layer_texels]
    if not coarse:
        return None
    v = max(coarse, key=lambda x: x.uv_p95)
    return (f"At 15 degrees a layer of the view march spans about {v.layer_texels:.1f} texels "
            f"along the ray and the error is of that size (p95 {v.uv_p95:.2f} texels at "
            f"{v.label}): the march is too coarse to resolve the relief; take more steps at "
            "grazing views.")


def _t_shift_short(e: Evidence) -> str | None:
    r = e.ratio("grazing")
    if r is None or not 0.05 <= r < 0.85:
        return None
    return f"The parallax shift is too short: x{r:.2f} of the truth's (median over the pixels " \
           "that move)."


def _t_overshoot(e: Evidence) -> str | None:
    r = e.ratio("grazing")
    if r is None or r <= 1.2:
        return None
    return (f"The parallax shift overshoots: x{r:.2f} of the truth's. The UV moves too far "
            "along the view ray, as single-step parallax mapping does wherever the depth "
            "changes along the ray.")


def _shadow_views(e: Evidence) -> list[ViewMeasure]:
    names = next(c.views for c in RUBRIC if c.name == "shadow")
    return e.relief(*names)


def _light_fetches(vs: list[ViewMeasure]) -> float:
    f = [v.fetches_light_mean for v in vs if v.fetches_light_mean is not None]
    return float(np.mean(f)) if f else 0.0


def _t_shadow_none(e: Evidence) -> str | None:
    vs = _shadow_views(e)
    shadowed = sum(v.shadowed_px for v in vs)
    if not shadowed or sum(v.shadow_dark_px for v in vs) or _light_fetches(vs) > 0:
        return None
    return (f"No self-shadowing: shadow() returns 1 without a single light fetch, so none of "
            f"the {shadowed} pixels the truth shows in cast shadow is dark. March the light "
            "ray from the visible point toward the light (docs/assignment.md).")


def _t_shadow_never_dark(e: Evidence) -> str | None:
    vs = _shadow_views(e)
    shadowed = sum(v.shadowed_px for v in vs)
    if not shadowed or sum(v.shadow_dark_px for v in vs) or _light_fetches(vs) <= 0:
        return None
    return (f"shadow() marches the light ray but never darkens: {_light_fetches(vs):.1f} "
            f"light fetches per pixel, and none of the {shadowed} pixels the truth shows in "
            "cast shadow is dark. Whatever its occlusion test finds, the visibility it returns "
            "stays 1: either the test never succeeds (compare the light ray's depth with the "
            "surface's, both in [0, 1]) or what it yields cannot darken (an attenuation that "
            "is never positive, a factor of 1 - 0); return 0, or less than 1, where a "
            "blocker is found.")


def _t_light_sign(e: Evidence) -> str | None:
    vs = _shadow_views(e)
    shadowed = sum(v.shadowed_px for v in vs)
    mirror = sum(v.shadow_mirror_only_px for v in vs)
    truth = sum(v.shadow_truth_only_px for v in vs)
    if not shadowed or mirror < 0.2 * shadowed or mirror < 2 * truth:
        return None
    return (f"The light march looks for blockers away from the light: {mirror} of your dark "
            f"pixels are shadows of the mirrored light (its direction's xy negated) and not of "
            f"the real one, against {truth} that only the real light explains. The light ray "
            "climbs toward the light: uv + lightTS.xy / lightTS.z * depthScale * t.")


def _worst_view(vs: list[ViewMeasure], count: Callable[[ViewMeasure], int], share: float
                ) -> tuple[ViewMeasure, float] | None:
    """The view whose ``count`` per pixel the truth shows in cast shadow there is largest,
    with that ratio, where it is over ``share``: judged per view, like the shadow score, so
    a view whose shadows are a third wrong is not hidden by views that are right."""
    ratios = [(v, count(v) / v.shadowed_px) for v in vs if v.shadowed_px]
    worst = max(ratios, key=lambda r: r[1], default=None)
    return worst if worst is not None and worst[1] > share else None


def _t_shadow_missed(e: Evidence) -> str | None:
    worst = _worst_view(_shadow_views(e), lambda v: v.shadow_missed_px, 0.3)
    if worst is None:
        return None
    v, share = worst
    return (f"{pct(share)} of the cast shadows at {v.label} are missed ({v.shadow_missed_px} "
            f"of the {v.shadowed_px} pixels the truth shows in cast shadow there are lit; "
            f"the exact shadow ray from your own visible point is blocked at "
            f"{v.shadow_missed_own_px} of them): the light march does not find the blockers "
            "(too few steps, or it skips them).")


def _t_shadow_acne(e: Evidence) -> str | None:
    worst = _worst_view(_shadow_views(e), lambda v: v.shadow_false_px, 0.3)
    if worst is None:
        return None
    v, share = worst
    return (f"{v.shadow_false_px} px at {v.label} are dark where the truth is lit ({share:.2f} "
            "per truth-shadowed pixel there): shadow acne. The light march starts below the "
            "surface (a view march that returns the first sample under it): start it on the "
            "surface at the returned UV, at depth D(uv), as the built-in shadow march does.")


def _silhouette(e: Evidence) -> tuple[int, int, int]:
    vs = e.relief(*next(c.views for c in RUBRIC if c.name == "silhouette"))
    return (sum(v.sil_false_px for v in vs), sum(v.sil_holes_in_px for v in vs),
            sum(v.sil_union_in_px for v in vs))


def _t_sil_kept(e: Evidence) -> str | None:
    false_px, _, union = _silhouette(e)
    if not union or false_px <= 0.005 * union:
        return None
    return (f"{false_px} px are kept where the truth sees nothing: there the ray leaves the "
            "height volume through the patch's side, and the returned UV should lie outside "
            "[0,1]^2 (the frame then discards the fragment). A shift that is too short near "
            "the edges keeps them.")


def _t_sil_holes(e: Evidence) -> str | None:
    _, holes, union = _silhouette(e)
    if not union or holes <= 0.005 * union:
        return None
    return (f"{holes} px inside the patch are discarded where the truth sees the surface: the "
            "returned UV left [0,1]^2 (a shift too long) or was not a number.")


def _t_over_budget(e: Evidence) -> str | None:
    vs = e.relief(*next(c.views for c in RUBRIC if c.name == "cost"))
    f = [v.fetches_mean for v in vs if v.fetches_mean is not None]
    mean = float(np.mean(f)) if f else 0.0
    if mean <= FETCH_BUDGET:
        return None
    return (f"{mean:.1f} height fetches per pixel on average, over the budget of "
            f"{FETCH_BUDGET:g}: fewer linear steps with a refinement (secant or binary) reach "
            "the same accuracy for less.")


_CONVENTION = ("depth_as_height", "half_layer_start", "uv_sign_flip")
_MARCH = ("no_parallax", "first_layer", "march_short")
_SHIFT = (*_CONVENTION, "no_divide_z", *_MARCH)

DEFECTS: tuple[Defect, ...] = (
    Defect("depth_as_height", ("flat",), "depth read as a height",
           "flat map: the median depth returned is 0.5 or more (a flat top taken for the "
           "bottom)", _t_depth_as_height),
    Defect("half_layer_start", ("flat",), "starts half a layer along the ray",
           "flat map: depth 0 returned, the UV moved along the view ray by less than a "
           "quarter of the ray's depth (half a layer: 0.5 / n)", _t_half_layer,
           unless=("depth_as_height",)),
    Defect("flat_offset", ("flat",), "an offset that does not scale with D",
           "flat map: anything else that changes (coverage, UV, depth)", _t_flat_offset,
           unless=("depth_as_height", "half_layer_start")),
    Defect("uv_sign_flip", ("parallax_moderate", "parallax_grazing"), "marches the wrong way",
           "relief views at 45 and 15 degrees: the median ratio of your shift to the truth's "
           "(projected on it) is below -0.3", _t_uv_sign, unless=("depth_as_height",)),
    Defect("no_parallax", ("parallax_moderate", "parallax_grazing"), "no parallax shift at all",
           "shift ratio within 0.05 of 0 at 45 and 15 degrees", _t_no_parallax,
           unless=_CONVENTION),
    Defect("first_layer", ("depth", "parallax_moderate", "parallax_grazing"),
           "stops after its first layer",
           "every relief view: at most 3 view fetches per pixel, returned depths all in "
           "(0, 0.2]", _t_first_layer, unless=(*_CONVENTION, "no_parallax")),
    Defect("march_short", ("depth", "parallax_grazing", "parallax_moderate"),
           "stops before the deepest layers",
           "per relief view: the deepest depth returned is over 0.1 above the truth's deepest "
           "visible point (a trip cap when it reaches the bottom at other views)",
           _t_march_short, unless=(*_CONVENTION, "no_parallax", "first_layer")),
    Defect("no_divide_z", ("parallax_grazing", "parallax_moderate"), "not divided by viewTS.z",
           "shift ratio at 15 degrees under 0.8 and 0.1 below the ratio at 45 degrees",
           _t_no_divide_z, unless=(*_CONVENTION, *_MARCH)),
    Defect("stale_depth", ("depth", "shadow", "parallax_moderate", "parallax_grazing"),
           "a stale depth",
           "views at 45 and 15 degrees: median |hit.z - D(hit.xy)| over 0.005 while the ray "
           "depth of hit.xy (where the ray is at that UV) is within 0.3 of that of "
           "D(hit.xy): the UV is on the surface, the depth is not", _t_stale_depth,
           unless=_SHIFT),
    Defect("no_refinement", ("parallax_moderate", "parallax_grazing", "depth"),
           "not refined between the layers",
           "views at 45 and 15 degrees: the returned point on its view ray but below the "
           "surface by over 0.2 of a layer (median hit.z - D(hit.xy)), and the p95 UV error "
           f"at least {LAYER_ERROR} of a layer's span", _t_no_refinement, unless=_SHIFT),
    Defect("pinned_steps", ("parallax_grazing",), "pinned at its minimum",
           "the most view fetches at 15 degrees at most 1.25 x those looking straight down, a "
           f"layer over {COARSE_LAYER:g} texels there, the p95 error at least {LAYER_ERROR} of "
           "it, and that count is the declared min_steps (under max_steps)", _t_pinned_steps,
           unless=_SHIFT),
    Defect("fixed_steps", ("parallax_grazing",), "fixed at about",
           "as pinned_steps, with a count that is not a declared min_steps", _t_fixed_steps,
           unless=(*_SHIFT, "pinned_steps")),
    Defect("no_march", ("parallax_grazing",), "does not march",
           "at most 2 view fetches per pixel at 15 degrees", _t_no_march,
           unless=("first_layer",)),
    Defect("coarse_layers", ("parallax_grazing",), "too coarse",
           f"at 15 degrees a layer over {COARSE_LAYER:g} texels and a p95 error of at least "
           f"{LAYER_ERROR} of it, the count growing toward grazing views", _t_coarse,
           unless=(*_SHIFT, "no_refinement", "pinned_steps", "fixed_steps", "no_march")),
    Defect("shift_short", ("parallax_grazing", "parallax_moderate"),
           "the parallax shift is too short",
           "shift ratio at 15 degrees in [0.05, 0.85)", _t_shift_short,
           unless=(*_SHIFT, "no_march")),
    Defect("overshoot", ("parallax_grazing", "parallax_moderate"), "overshoots",
           "shift ratio at 15 degrees over 1.2", _t_overshoot, unless=_SHIFT),
    Defect("shadow_none", ("shadow",), "no self-shadowing",
           "no pixel dark where the truth has cast shadows, and no light fetch",
           _t_shadow_none),
    Defect("shadow_never_dark", ("shadow",), "marches the light ray but never darkens",
           "no pixel dark where the truth has cast shadows, though light fetches are spent",
           _t_shadow_never_dark),
    Defect("light_sign", ("shadow",), "away from the light",
           "your dark pixels that only the mirrored light's exact shadows explain: at least "
           "0.2 per truth-shadowed pixel and twice those only the real light explains",
           _t_light_sign, unless=_SHIFT),
    Defect("shadow_missed", ("shadow",), "cast shadows are missed",
           "per view: over 30% of the truth's cast-shadow pixels lit (the view named)",
           _t_shadow_missed,
           unless=(*_SHIFT, "light_sign", "shadow_none", "shadow_never_dark")),
    Defect("shadow_acne", ("shadow",), "shadow acne",
           "per view: dark pixels where the truth is lit, over 0.3 per truth-shadowed pixel "
           "(the view named)",
           _t_shadow_acne, unless=(*_SHIFT, "stale_depth", "light_sign")),
    Defect("silhouette_kept", ("silhouette",), "kept where the truth sees nothing",
           "pixels you cover and the truth does not, inside the quad: over 0.5% of the union",
           _t_sil_kept, unless=(*_SHIFT, "no_march", "shift_short")),
    Defect("silhouette_holes", ("silhouette",), "discarded where the truth sees the surface",
           "pixels the truth covers inside the quad and you do not: over 0.5% of the union",
           _t_sil_holes, unless=(*_SHIFT, "overshoot")),
    Defect("over_budget", ("cost",), "over the budget",
           f"mean fetches per covered pixel over {FETCH_BUDGET:g}", _t_over_budget),
)


def diagnose(views: list[ViewMeasure], results: list[CriterionResult],
             params: dict[str, Any]) -> list[str]:
    """The defect classes found, in :data:`DEFECTS` order; each one's sentence is added to
    the first of its criteria that lost points and was not zeroed (NaN, endless loops).
    Where a criterion lost points and no class names why, a note says so (no defect)."""
    by = {r.name: r for r in results}
    e = Evidence(views, {r.name: r.points / r.max_points for r in results}, params)
    found: list[str] = []
    for d in DEFECTS:
        if any(u in found for u in d.unless):
            continue
        where = next((by[c] for c in d.criteria
                      if by[c].points < by[c].max_points and by[c].zeroed is None), None)
        if where is None:
            continue
        e.target = where.name
        sentence = d.test(e)
        if sentence is None:
            continue
        found.append(d.name)
        where.symptoms.append(sentence)
        where.defects.append(d.name)
    for r in results:
        if r.points < r.max_points and r.zeroed is None and not r.symptoms:
            r.symptoms.append(_unexplained(r, results, found, views))
    return found


def _unexplained(r: CriterionResult, results: list[CriterionResult], found: list[str],
                 views: list[ViewMeasure]) -> str:
    """The feedback of a line that lost points no class named on it: a class found on
    another line that can move this one too (its DEFECTS row lists this line), else what
    lowers this line's error, with its own numbers."""
    by_name = {d.name: d for d in DEFECTS}
    for name in found:
        if r.name in by_name[name].criteria:
            holder = next(x for x in results if name in x.defects)
            return (f"No defect is named on this line; {name}, named under "
                    f"\"{holder.title}\", also moves it and may account for these points.")
    vs = [v for v in views if v.label in r.views]
    advice = ADVICE.get(r.name)
    tip = advice(vs) if advice else None
    return ("No defect the grader knows explains the points lost here" +
            (f": {tip}" if tip else "; the numbers below show where the error is."))


def _advice_parallax(vs: list[ViewMeasure]) -> str | None:
    worst = max((v for v in vs if v.uv_p95 is not None), key=lambda v: v.uv_p95, default=None)
    if worst is None:
        return None
    layer = (f" with {march_steps(worst):.0f} layers of {worst.layer_texels:.2f} texels each"
             if worst.layer_texels is not None else "")
    return (f"the p95 error is {worst.uv_p95:.2f} texels at {worst.label}{layer}. More "
            "layers at grazing views, or a refinement between the last sample above the "
            "surface and the first below (secant or binary), lowers it.")


def _advice_shadow(vs: list[ViewMeasure]) -> str | None:
    """The view whose cast shadows are most wrong (missed plus false, per pixel the truth
    shows in cast shadow there), named, and where its wrong pixels come from: the light
    march itself (the exact shadow ray from your own visible point agrees with the truth)
    or your visible point (that ray agrees with you: the view march's point is not the
    truth's)."""
    ratios = [(v, (v.shadow_missed_px + v.shadow_false_px) / v.shadowed_px)
              for v in vs if v.shadowed_px]
    v = max(ratios, key=lambda r: r[1], default=(None, 0.0))[0]
    if v is None or not (v.shadow_missed_px or v.shadow_false_px):
        return None
    if v.shadow_false_px > v.shadow_missed_px:
        own, rest = v.shadow_false_own_px, v.shadow_false_px - v.shadow_false_own_px
        head = (f"at {v.label} {v.shadow_false_px} px are dark where the truth is lit, against "
                f"{v.shadow_missed_px} shadowed pixels missed: false shadows dominate there")
        mine = (f"{own} of them your light march darkens though the exact shadow ray from "
                "your own visible point escapes: start the light ray on the surface at the "
                "returned UV, at depth D(uv)")
        other = f"{rest} are dark by the exact shadow ray from your own visible point too: "
    else:
        own, rest = v.shadow_missed_own_px, v.shadow_missed_px - v.shadow_missed_own_px
        head = (f"at {v.label} {v.shadow_missed_px} of the {v.shadowed_px} pixels the truth "
                "shows in cast shadow are lit")
        mine = (f"{own} of them your light march misses though the exact shadow ray from "
                "your own visible point is blocked: more light-march samples (about one per "
                "texel the light ray crosses) find thin blockers")
        other = f"{rest} are lit by the exact shadow ray from your own visible point too: "
    parts = ([mine] if own else []) + ([other + _VISIBLE_POINT] if rest else [])
    return f"{head}. " + "; ".join(parts) + "."


_VISIBLE_POINT = ("your visible point is not the truth's (within a texel of it, but where "
                  "the light's answer differs: on a wall's top facet instead of the wall, "
                  "say), an error of the view march that more view steps or a refinement "
                  "between the layers lowers")


def _advice_depth(vs: list[ViewMeasure]) -> str | None:
    deep = sum(v.deep_px for v in vs)
    if not deep:
        return None
    return (f"{deep - sum(v.deep_reached for v in vs)} of {deep} deep pixels are not "
            "reached within 0.05: the march must span depths 0 to 1 and refine its hit.")


ADVICE: dict[str, Callable[[list[ViewMeasure]], str | None]] = {
    "parallax_moderate": _advice_parallax, "parallax_grazing": _advice_parallax,
    "shadow": _advice_shadow, "depth": _advice_depth,
}
