"""The rubric: its criteria, their points and thresholds, and the suite's scenes they
are measured on (docs/assignment.md repeats them)."""

from __future__ import annotations

from dataclasses import dataclass

FLAT_SCENE = "grade_flat"
RELIEF_SCENES = ("grade_bricks", "grade_sine", "grade_stairs")

# thresholds, in one place (docs/assignment.md repeats them)
FLAT_UV_TOL = 0.01          # texels: "unchanged" on the flat map
FLAT_DEPTH_TOL = 0.01       # depth units
FLAT_UV_ZERO = 1.0          # texels: a pixel of the flat map moved this far scores 0 ...
FLAT_DEPTH_ZERO = 0.25      # ... or returned this deep (log-linear from the tolerances)
UV_FULL_P95 = 0.05          # texels: full points at or below this p95 UV error
MIN_COVERAGE = 0.5          # a view covering less of the truth's surface scores 0
DEEP_DEPTH = 0.75           # a visible point this deep is a "deep feature"
DEEP_TOL = 0.05             # depth units: a deep pixel is reached within this
DEEP_FULL = 0.95            # fraction of deep pixels reached for full points
SIL_FULL = 0.01             # in-patch silhouette error for full points
# wrong shadow pixels per truth-shadowed pixel, per view, full points: set at 0.30 when the
# correct built-ins' worst view was 0.232 (grade_stairs/moderate, the bias band of the light
# march of before) with a margin of one column of that view's pixels (0.065: the stairs'
# edges flip a column at a time); with the light march from the surface their worst is
# 0.0009 (steep 0.029), so they keep full marks by a wide margin. A march that steps over a
# third of a view's shadows (0.333, the fixed 16 samples of before) is above it.
SHADOW_FULL = 0.30
SHADOW_ZERO = 1.0           # ... zero points (what a shadow that never darkens scores)
FETCH_BUDGET = 64.0         # fetches per pixel (view + light), full points
FETCH_ZERO = 256.0          # ... zero points


@dataclass(frozen=True)
class Criterion:
    """One line of the rubric: ``views`` are the view names it is measured on."""

    name: str
    title: str
    points: float
    views: tuple[str, ...]
    explanation: str
    thresholds: str


RUBRIC: tuple[Criterion, ...] = (
    Criterion(
        "flat", "Flat map unchanged", 10, ("moderate", "grazing"),
        "On a map of depth 0 everywhere there is no relief: every parallax method must give "
        "exactly plain texturing (the entry point's UV, depth 0, the same coverage). A method "
        "that moves anything here has a convention wrong (depth read as height, a constant "
        "offset).",
        f"per pixel: 0 where the coverage differs from that of plain texturing, else the lower "
        f"of two log scales, the UV's move (full at {FLAT_UV_TOL} texel, zero at "
        f"{FLAT_UV_ZERO:g}) and the returned depth (full at {FLAT_DEPTH_TOL}, zero at "
        f"{FLAT_DEPTH_ZERO}); points in proportion to the mean, full from 99.9%",
    ),
    Criterion(
        "parallax_moderate", "Parallax error at a moderate view (45 degrees)", 20,
        ("moderate",),
        "Where the visible point lies on the surface: the 95th percentile of the UV distance "
        "between your visible point and the truth's, in texels, over the pixels both cover, "
        "on bricks, sine waves and stairs seen at 45 degrees. Scored on a log scale per view "
        "and averaged.",
        f"per view: full at p95 <= {UV_FULL_P95} texel, zero at the p95 error of no parallax "
        "at all (plain texturing) on that view, log-linear between",
    ),
    Criterion(
        "parallax_grazing", "Parallax error at a grazing view (15 degrees)", 20, ("grazing",),
        "The same measure at 15 degrees, where the ray crosses many texels per unit of depth: "
        "an offset of the wrong length, a coarse march or one that does not add steps toward "
        "grazing angles shows here first.",
        f"per view: full at p95 <= {UV_FULL_P95} texel, zero at the p95 error of no parallax, "
        "log-linear between",
    ),
    Criterion(
        "depth", "Depth reached on deep features", 15, ("top", "moderate"),
        f"Pixels whose true visible point is deeper than {DEEP_DEPTH} (mortar grooves, the "
        "lower stairs, wave troughs), seen from above and at 45 degrees: the depth your "
        f"parallax() returns must be within {DEEP_TOL} of the truth's. A march that cannot "
        "reach the bottom of the height volume fails here.",
        f"points in proportion to the deep pixels reached; full at {DEEP_FULL:.0%}",
    ),
    Criterion(
        "silhouette", "Silhouette clipping", 10, ("moderate", "grazing"),
        "Inside the patch's outline, rays that leave the height volume through its sides see "
        "nothing: the frame discards a fragment whose returned UV leaves [0,1]^2. Measured as "
        "1 - IoU of your coverage and the truth's over the pixels the patch quad covers (what "
        "no quad-based method can cover, outside it, is not counted).",
        f"full at <= {SIL_FULL}, zero at the error of plain texturing (no clipping at all), "
        "linear between",
    ),
    Criterion(
        "shadow", "Self-shadowing", 15, ("top", "moderate"),
        "A low hard light casts shadows into grooves and down the stairs. Over the pixels "
        "whose visible point you find within a texel and that face the light in both your "
        "normal and the truth's: missed shadows plus false shadows, per pixel the truth shows "
        "in cast shadow, per view; the points are the views' mean, so one view whose shadows "
        "are a third wrong loses points whatever the others do. A method without "
        "self-shadowing (shadow() returns 1) scores zero.",
        f"per view: full at <= {SHADOW_FULL} wrong pixels per truth-shadowed pixel, zero at "
        f">= {SHADOW_ZERO}, linear between; the mean of the views",
    ),
    Criterion(
        "cost", "Cost within the fetch budget", 10, ("top", "moderate", "grazing"),
        "Height fetches per covered pixel, view ray plus light ray (fetchDepth calls, counted "
        "exactly by the frame), averaged over the relief views. A loop that never ends is "
        "stopped by pom_gl's loop budget and scores zero.",
        f"full at <= {FETCH_BUDGET:g} fetches per pixel, zero at >= {FETCH_ZERO:g}, linear "
        "between",
    ),
)
MAX_TOTAL = sum(c.points for c in RUBRIC)
