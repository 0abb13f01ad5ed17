"""The numerical stress test: every parallax method at the edges of its inputs.

``pom-study stress`` renders every method of :func:`pom_gl.list_methods` (each method with
a main step parameter at every step count of its case) over families of cases that push one
input at a time to its edge:

==============  ===========================================================================
``angles``      elevations from 90 down to 0.5 degrees (view.z -> 0) at azimuths around the
                circle, the light down to 0.5 degrees too
``depth``       depth_scale from 0.001 to 0.5
``steps``       step counts 1 to 4096 (past POM_MAX_STEPS = 1024: the clamp) on smooth,
                8-bit, 16-bit, float, stair and one-texel-spike maps
``maps``        maps of 1x1, 2x2, non-square 16x48 and 3x5, up to 4096^2 (few, small images)
``uv_offset``   the same view with the UVs translated to 1e3 and 1e5 (tiled surfaces far
                from the UV origin: float32 precision)
``precision``   R16F heights and RGBA16F render targets against float32, and a world large
                enough that eye distances pass the largest half float (65504)
==============  ===========================================================================

Every render is checked for (a row's ``problems`` names each failure):

* ``nonfinite``: any NaN or Inf in any buffer or in the returned ray depth;
* ``uncovered_nonzero``: an uncovered pixel that is not 0 in every buffer (docs/conventions.md);
* ``uv_outside``: a covered pixel whose UV lies outside the patch [0, 1]^2: the method left
  the patch and the frame did not discard it;
* ``discarded``: an uncovered pixel whose whole footprint (below) lies inside the patch, by
  ``INSIDE_MARGIN``: any answer on the ray stays on the patch there, so the frame discarded
  the method's answer because it was NaN, Inf or off the patch (a method that returns NaN
  everywhere covers nothing, and no check of covered pixels sees it);
* ``off_ray``: a covered pixel whose UV is not on the ray's footprint, the segment from the
  entry point (depth 0) to where the ray reaches depth 1, ``uv0 - viewTS.xy / viewTS.z *
  depth_scale``, farther than a stated tolerance (every built-in method returns a point of
  that segment: the searches and parallax mapping a point of the ray, offset limiting a
  shorter shift along it, the baselines the entry point);
* ``error_grows``: for a method with a main step parameter, the mean UV error against the
  exact hit (:func:`pom_gl.reference.exact_hit`, float64) over the pixels every step count
  of that case covers grows with the step count by more than ``GROWTH_REL`` x + ``GROWTH_ABS``
  texels over the best error at fewer steps;
* ``drift``: a translated (``uv_offset``) or f16-target render differs from its f32,
  untranslated twin by more than its tolerance (p95 over pixels both cover).

The exact hit is computed where the dense search it once was (4 samples per texel of the
longest footprint, at most ``EXACT_MAX_SAMPLES``) was affordable, so the same cases are
checked (it is exact per cell now); elsewhere the error columns are empty
and only the other checks apply. ``--quick`` runs a subset (under a minute on 2 cores; the
test suite runs it); the full run takes a few minutes.

Writes ``<out>/stress.csv`` (one row per render, columns in :data:`COLUMNS`) and
``<out>/run.json`` (options, counts, failures, seconds), atomically; ``pom-study report``
adds a section from the table when it exists. Exit status 0 when every row passes, 3 when
any check fails, 1 for an error in the inputs.
"""

from __future__ import annotations

import json
import math
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from study.core.cache import atomic_path, write_text_atomic

EXIT_FAILED = 3
GROWTH_REL = 0.25        # error_grows: allowed relative rise over the best at fewer steps
GROWTH_ABS = 0.02        # ... plus this many texels
OFF_RAY_TEXELS = 0.02    # off_ray: distance from the footprint segment, texels (+ rounding)
DRIFT_TEXELS = 0.02      # drift: p95 UV difference to the twin render, texels (+ f16 rounding)
EXACT_MIN_SAMPLES = 4096  # 4 x POM_MAX_STEPS: finer than any method's linear search
EXACT_MAX_SAMPLES = 20000
EXACT_MAX_WORK = 6e7     # rays x samples of one exact_hit call
AUX_BUDGET_S = 30.0      # seconds an accelerated method's auxiliary map may take to build
AUX_IN_PROCESS = 128 * 128  # maps up to this many texels build their aux maps in-process
LIGHT = (20.0, 200.0)    # elevation, azimuth of the light of most cases (degrees)
F16_EPS = 2.0 ** -11     # half-float spacing in [1, 2) / 2: its rounding bound in [0, 1]
INSIDE_MARGIN = 1e-3     # discarded: the footprint this far (UV) inside the patch's edges

COLUMNS = (
    "family", "case", "map", "map_h", "map_w", "elevation", "azimuth", "depth_scale",
    "uv_offset", "heights", "targets", "patch_size", "width", "height", "method", "steps",
    "covered_px", "nonfinite_px", "uncovered_nonzero_px", "uv_outside_px", "discarded_px",
    "off_ray_px", "off_ray_max", "footprint_max", "reference", "uv_err_mean", "uv_err_p95", "uv_err_max",
    "uv_err_common", "coverage_mismatch_px", "drift_p95", "drift_max", "fetches_max",
    "loop_budget_px", "wall_ms", "ok", "problems", "note",
)


# -- maps ---------------------------------------------------------------------------------


def smooth_map(height: int, width: int | None = None, seed: int = 3) -> np.ndarray:
    """A smooth random depth map in [0, 1] ((H, W) float32): random texels, a 3x3 box
    blur, rescaled to the full range (the test suite's ``bumpy_map``)."""
    width = height if width is None else width
    rng = np.random.default_rng(seed)
    d = rng.random((height, width))
    pad = np.pad(d, 1, mode="edge")
    d = sum(pad[i:i + height, j:j + width] for i in range(3) for j in range(3)) / 9.0
    span = d.max() - d.min()
    d = (d - d.min()) / span if span > 0 else np.zeros_like(d)
    return d.astype(np.float32)


def detailed_map(resolution: int, seed: int = 5) -> np.ndarray:
    """A large map with texel-level detail: a 64^2 smooth map upsampled bilinearly plus
    +-0.05 texel noise, clipped to [0, 1]. ((R, R) float32)."""
    base = smooth_map(64, seed=seed).astype(np.float64)
    x = (np.arange(resolution) + 0.5) / resolution * 64 - 0.5
    i0 = np.clip(np.floor(x).astype(int), 0, 63)
    i1 = np.clip(i0 + 1, 0, 63)
    f = np.clip(x - np.floor(x), 0, 1)
    rows = base[i0] * (1 - f)[:, None] + base[i1] * f[:, None]
    up = rows[:, i0] * (1 - f)[None, :] + rows[:, i1] * f[None, :]
    up = up.astype(np.float32)
    up += (np.random.default_rng(seed).random(up.shape, dtype=np.float32) - 0.5) * 0.1
    return np.clip(up, 0.0, 1.0, out=up)


def _through_file(depth: np.ndarray, suffix: str, bits: int, folder: Path) -> np.ndarray:
    """``depth`` written with :func:`study.core.heightfield.save_image` and read back with
    :func:`~study.core.heightfield.load_image`: what the study samples for such a file."""
    from study.core.heightfield import load_image, save_image

    path = folder / f"map_{bits}{suffix}"
    save_image(path, depth, bits=bits)
    return load_image(path)


def _generator(name: str, resolution: int, **params: Any) -> np.ndarray:
    from study.core.heightfield import GENERATORS

    return GENERATORS[name](resolution, seed=1, **params)


MAP_BUILDERS: dict[str, Callable[[Path], np.ndarray]] = {
    "smooth64": lambda tmp: smooth_map(64),
    "png8_64": lambda tmp: _through_file(smooth_map(64), ".png", 8, tmp),
    "png16_64": lambda tmp: _through_file(smooth_map(64), ".png", 16, tmp),
    "exr64": lambda tmp: _through_file(smooth_map(64), ".exr", 32, tmp),
    "stairs64": lambda tmp: _generator("stairs", 64),
    "spikes64": lambda tmp: _generator("spikes", 64, count=64),
    "const1x1": lambda tmp: np.full((1, 1), 0.5, np.float32),
    "checker2x2": lambda tmp: np.array([[0.0, 1.0], [1.0, 0.25]], np.float32),
    "rect3x5": lambda tmp: smooth_map(3, 5, seed=8),
    "rect16x48": lambda tmp: smooth_map(16, 48, seed=9),
    "flat64": lambda tmp: np.zeros((64, 64), np.float32),
    "detail256": lambda tmp: detailed_map(256),
    "detail1024": lambda tmp: detailed_map(1024),
    "detail4096": lambda tmp: detailed_map(4096),
}


class MapStore:
    """Builds each named map once per run (files go to a temporary folder)."""

    def __init__(self) -> None:
        self._maps: dict[str, np.ndarray] = {}
        self._tmp = tempfile.TemporaryDirectory(prefix="pom_stress_")

    def __call__(self, name: str) -> np.ndarray:
        if name not in self._maps:
            self._maps[name] = MAP_BUILDERS[name](Path(self._tmp.name))
        return self._maps[name]

    def close(self) -> None:
        self._maps.clear()
        self._tmp.cleanup()


# -- cases --------------------------------------------------------------------------------


@dataclass(frozen=True)
class Case:
    """One view of one map; every method renders it (at every step count in ``steps``)."""

    family: str
    map: str
    elevation: float
    azimuth: float = 30.0
    depth_scale: float = 0.1
    steps: tuple[int, ...] = (1, 16, 256)
    size: int = 24                 # image height in pixels (width follows the patch)
    uv_offset: float = 0.0         # added to u and v (tiled UVs far from the origin)
    heights: str = "f32"           # height texture precision
    targets: str = "f32"           # render-target precision
    patch_size: float = 1.0
    distance: float = 2.0          # eye distance in patch sizes
    light_elevation: float = LIGHT[0]
    shadows: str = "hard"

    @property
    def name(self) -> str:
        parts = [self.family, self.map, f"el{self.elevation:g}", f"az{self.azimuth:g}",
                 f"ds{self.depth_scale:g}"]
        if self.uv_offset:
            parts.append(f"off{self.uv_offset:g}")
        if self.heights != "f32":
            parts.append(f"h{self.heights}")
        if self.targets != "f32":
            parts.append(f"t{self.targets}")
        if self.patch_size != 1.0:
            parts.append(f"S{self.patch_size:g}")
        if self.distance != 2.0:
            parts.append(f"dist{self.distance:g}")
        if self.light_elevation != LIGHT[0]:
            parts.append(f"light{self.light_elevation:g}")
        return "/".join(parts)

    def twin(self) -> Case | None:
        """The untranslated float32-target case this one must agree with (drift)."""
        if self.uv_offset == 0.0 and self.targets == "f32":
            return None
        return replace(self, uv_offset=0.0, targets="f32")


ALL_STEPS = (1, 2, 4, 8, 16, 32, 64, 128, 256, 512, 1024, 2048, 4096)
QUICK_STEPS = (1, 4, 16, 64, 256, 1024, 4096)


def plan(quick: bool = False) -> list[Case]:
    """The cases of a full (or ``quick``) run."""
    cases: list[Case] = []
    if quick:
        elevations = (90.0, 30.0, 5.0, 0.5)
        azimuths = (0.0, 135.0, 270.0)
        few = (1, 16, 1024)
    else:
        elevations = (90.0, 60.0, 30.0, 15.0, 5.0, 2.0, 1.0, 0.5)
        azimuths = (0.0, 45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0)
        few = QUICK_STEPS
    # angles: the view (and, at the lowest views, the light) toward the plane
    for el in elevations:
        for k, az in enumerate(azimuths):
            cases.append(Case("angles", "smooth64", el, az, steps=few,
                              shadows="soft" if k % 2 else "hard",
                              light_elevation=0.5 if el <= 1.0 else LIGHT[0]))
    # depth scale
    for ds in ((0.001, 0.02, 0.5) if quick else (0.001, 0.005, 0.02, 0.1, 0.25, 0.5)):
        for el in ((45.0, 5.0) if quick else (60.0, 20.0, 5.0, 1.0)):
            cases.append(Case("depth", "smooth64", el, 30.0, depth_scale=ds, steps=few))
    # steps: convergence on every kind of map
    step_maps = ("smooth64", "png8_64", "png16_64", "stairs64", "spikes64") if quick else (
        "smooth64", "png8_64", "png16_64", "exr64", "stairs64", "spikes64")
    for name in step_maps:
        for el in ((40.0, 10.0) if quick else (70.0, 40.0, 10.0)):
            cases.append(Case("steps", name, el, 25.0,
                              steps=QUICK_STEPS if quick else ALL_STEPS))
    cases.append(Case("steps", "smooth64", 40.0, 25.0, heights="f16",
                      steps=QUICK_STEPS if quick else ALL_STEPS))
    # map sizes, the big ones few and small
    sizes = ("const1x1", "checker2x2", "rect3x5", "rect16x48", "flat64", "detail256")
    if not quick:
        sizes += ("detail1024", "detail4096")
    for name in sizes:
        for el in ((45.0,) if quick or name.startswith("detail4") else (45.0, 5.0)):
            cases.append(Case("maps", name, el, 60.0, steps=few if quick else (1, 32, 1024),
                              size=24 if name != "detail4096" else 16))
    # tiled UVs far from the origin
    offsets = (1e5 + 0.37,) if quick else (1e3 + 0.37, 1e5 + 0.37, -1e5 - 0.37)
    for off in offsets:
        for name, el in (("smooth64", 40.0),) + ((("detail1024", 30.0),) if not quick else ()):
            cases.append(Case("uv_offset", name, el, 25.0, uv_offset=off, steps=(8, 64)))
    # precision: half-float heights and targets, and a world past the half-float range
    prec_maps = ("smooth64",) if quick else ("smooth64", "detail1024")
    for name in prec_maps:
        cases.append(Case("precision", name, 40.0, 25.0, heights="f16", steps=(16, 256)))
        cases.append(Case("precision", name, 40.0, 25.0, targets="f16", steps=(16, 256)))
    cases.append(Case("precision", "smooth64", 40.0, 25.0, targets="f16", steps=(16,),
                      patch_size=1000.0, distance=100.0))
    return cases


# -- geometry -----------------------------------------------------------------------------


def fit_view(case: Case) -> dict[str, Any]:
    """Camera of a case: on the orbit at ``case.distance`` patch sizes, with a vertical field
    of view that just holds the patch (so even at 0.5 degrees the patch fills the image) and
    a film ``size`` high and up to 4 x as wide. Returns the pom_gl view arguments."""
    from study.core.camera import Camera

    s = case.patch_size
    probe = Camera.from_orbit(case.elevation, case.azimuth, case.distance, 40.0, 1, 1,
                              patch_size=s)
    view = probe.view_matrix()
    # the quad on z = 0 is all POM rasterizes: fit it (the volume below adds nothing)
    corners = np.array([[x, y, 0.0, 1.0] for x in (-s / 2, s / 2) for y in (-s / 2, s / 2)])
    cam = corners @ view.T
    depth = -cam[:, 2]
    tan_y = float(np.max(np.abs(cam[:, 1]) / depth)) * 1.08
    tan_x = float(np.max(np.abs(cam[:, 0]) / depth)) * 1.08
    fov = math.degrees(2.0 * math.atan(tan_y))
    fov = min(max(fov, 0.05), 120.0)
    tan_y = math.tan(math.radians(fov) / 2.0)
    height = case.size
    width = int(min(4 * height, max(height, round(height * tan_x / tan_y))))
    camera = Camera.from_orbit(case.elevation, case.azimuth, case.distance, fov, width, height,
                               patch_size=s)
    view, proj = camera.patch_matrices(case.depth_scale, s)
    return {"view": view, "proj": proj,
            "eye": np.asarray(camera.eye), "width": width, "height": height}


@dataclass
class Geometry:
    """Per-pixel rays of a case (float64, (H, W, ...)): entry UV, unit direction toward the
    eye, whether the ray meets the patch, the footprint (UV offset at depth 1)."""

    uv0: np.ndarray
    view_ts: np.ndarray
    inside: np.ndarray
    delta: np.ndarray


def geometry(case: Case, args: dict[str, Any],
             map_shape: tuple[int, int] | None = None) -> Geometry:
    """The rays of ``case`` on the patch of a map of ``map_shape`` (H, W; None: square)."""
    from pom_gl import reference as ref

    uv0, vts, inside = ref.entry_points(args["view"], args["proj"], args["eye"],
                                        args["width"], args["height"], case.patch_size,
                                        map_shape)
    with np.errstate(divide="ignore", invalid="ignore"):
        delta = vts[..., :2] / vts[..., 2:3] * case.depth_scale
    delta = np.where(inside[..., None], delta, 0.0)
    return Geometry(uv0, vts, inside, delta)


def exact_reference(depth: np.ndarray, case: Case, geo: Geometry) -> dict | None:
    """:func:`pom_gl.reference.exact_hit` (exact per cell) of every ray that meets the
    patch; None where the dense search it replaced (4 samples per texel of the longest
    footprint, at least EXACT_MIN_SAMPLES) was over the budget, so the same cases as before
    are checked."""
    from pom_gl import reference as ref

    h, w = depth.shape
    idx = np.nonzero(geo.inside)
    if idx[0].size == 0:
        return None
    foot = np.abs(geo.delta[idx]) * np.array([w, h])
    samples = max(EXACT_MIN_SAMPLES, int(math.ceil(4.0 * float(foot.max(axis=-1).max()))))
    if samples > EXACT_MAX_SAMPLES or samples * idx[0].size > EXACT_MAX_WORK:
        return None
    hit = ref.exact_hit(depth, geo.uv0[idx], geo.view_ts[idx], case.depth_scale)
    uv = np.zeros(geo.uv0.shape)
    covered = np.zeros(geo.inside.shape, bool)
    uv[idx] = hit["uv"]
    covered[idx] = hit["covered"]
    return {"uv": uv, "covered": covered}


# -- auxiliary maps of accelerated methods, time-boxed -------------------------------------


def _build_child(conn, kind: str, depth: np.ndarray) -> None:
    from pom_gl import accel

    conn.send(accel.build(kind, depth))
    conn.close()


def build_with_budget(kind: str, depth: np.ndarray, budget_s: float) -> tuple[Any, float]:
    """``pom_gl.accel.build(kind, depth)`` in a child process, killed after ``budget_s``.
    Returns (the map or None when it ran out of time, seconds spent)."""
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_build_child, args=(child, kind, depth), daemon=True)
    t0 = time.perf_counter()
    proc.start()
    child.close()
    try:
        value = parent.recv() if parent.poll(budget_s) else None
    except EOFError:  # the child died (out of memory, ...)
        value = None
    finally:
        if proc.is_alive():
            proc.terminate()
        proc.join(5)
        parent.close()
    return value, time.perf_counter() - t0


class AuxMaps:
    """Builds the auxiliary maps (min pyramid, cone map) an accelerated method reads, once
    per map, with a time budget: a precompute that does not finish in ``budget_s`` is
    recorded and the method is skipped on that map (a row says so) instead of stalling the
    run. Small maps are left to the renderer, which builds them on first use."""

    def __init__(self, budget_s: float = AUX_BUDGET_S) -> None:
        self.budget_s = budget_s
        self.too_slow: dict[tuple[str, str, str], float] = {}
        self.seconds: dict[tuple[str, str, str], float] = {}

    def prepare(self, renderer, hf, method: str, precision: str, map_name: str) -> str | None:
        """None when the method can render on ``hf``; else why it is skipped."""
        for kind in renderer.aux_kinds(method):
            # the renderer's own cache names (Renderer._aux): kind, or kind_<precision>
            name = kind if precision == "f32" else f"{kind}_{precision}"
            key = (map_name, kind, precision)
            if key in self.too_slow:
                return (f"skipped: the {kind} of {map_name} ({hf.shape[0]}x{hf.shape[1]}) did "
                        f"not build within {self.too_slow[key]:.0f} s")
            if name in hf.aux or hf.depth.size <= AUX_IN_PROCESS:
                continue
            depth = hf.depth if precision == "f32" else \
                hf.depth.astype(np.float16).astype(np.float32)
            value, spent = build_with_budget(kind, depth, self.budget_s)
            self.seconds[key] = spent
            if value is None:
                self.too_slow[key] = self.budget_s
                return self.prepare(renderer, hf, method, precision, map_name)
            hf.aux[name] = value
        return None


# -- one render ---------------------------------------------------------------------------

FLOAT_BUFFERS = ("uv", "t", "normal", "visibility", "radiance", "fetches_view",
                 "fetches_light")


def _texels(duv: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """|(du W, dv H)| of UV differences (..., 2)."""
    h, w = shape
    return np.hypot(duv[..., 0] * w, duv[..., 1] * h)


def _buffer_masks(bufs: dict[str, np.ndarray], stats: dict[str, Any]
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(nonfinite, uncovered but nonzero, UV outside [0,1]^2 where covered), each (H, W)
    bool, over the float buffers and the returned ray depth."""
    cov = bufs["coverage"]
    nonfinite = np.zeros(cov.shape, bool)
    for name in FLOAT_BUFFERS:
        a = bufs[name]
        bad = ~np.isfinite(a)
        nonfinite |= bad if a.ndim == 2 else bad.any(axis=-1)
    nonfinite |= ~np.isfinite(stats["ray_depth"])
    uncovered_nonzero = np.zeros(cov.shape, bool)
    for name in FLOAT_BUFFERS:
        a = np.nan_to_num(bufs[name], nan=1.0)
        nz = a != 0 if a.ndim == 2 else (a != 0).any(axis=-1)
        uncovered_nonzero |= nz & ~cov
    uv = bufs["uv"].astype(np.float64)
    outside = cov & np.any((uv < -1e-6) | (uv > 1 + 1e-6) | ~np.isfinite(uv), axis=-1)
    return nonfinite, uncovered_nonzero, outside


def _off_ray(uv: np.ndarray, on: np.ndarray, case: Case, geo: Geometry,
             shape: tuple[int, int]) -> tuple[np.ndarray, float, np.ndarray]:
    """(distance in texels from the segment uv0 -> uv0 - delta at each pixel ``on`` the
    footprint, the footprint's longest segment in texels, which distances are off the ray
    beyond the tolerance). uv (H, W, 2) float64, on (H, W) bool."""
    seg = -geo.delta[on]
    rel = uv[on] - geo.uv0[on]
    length2 = np.maximum((seg ** 2).sum(-1), 1e-300)
    t = np.clip((rel * seg).sum(-1) / length2, 0.0, 1.0)
    dist = _texels(rel - t[:, None] * seg, shape)
    foot = _texels(geo.delta[geo.inside], shape)
    foot_max = float(foot.max()) if foot.size else 0.0
    tol = OFF_RAY_TEXELS + 1e-5 * _texels(seg, shape) + (
        2 * F16_EPS * max(shape) if case.targets == "f16" else 0.0)
    return dist, foot_max, dist > tol


def _exact_errors(uv: np.ndarray, cov: np.ndarray, nonfinite: np.ndarray, exact: dict,
                  shape: tuple[int, int]) -> dict[str, Any]:
    """UV error in texels (mean, p95, max) against the exact hit where both cover, and the
    pixels whose coverage differs."""
    both = cov & exact["covered"] & ~nonfinite
    err = _texels(uv[both] - exact["uv"][both], shape)
    return {
        "uv_err_mean": float(err.mean()) if err.size else None,
        "uv_err_p95": float(np.percentile(err, 95)) if err.size else None,
        "uv_err_max": float(err.max()) if err.size else None,
        "coverage_mismatch_px": int((cov != exact["covered"]).sum()),
    }


def _render_problems(row: dict[str, Any]) -> list[str]:
    """One line per failed invariant of a render's row."""
    problems = []
    if row["nonfinite_px"]:
        problems.append(f"nonfinite: {row['nonfinite_px']} px")
    if row["uncovered_nonzero_px"]:
        problems.append(f"uncovered_nonzero: {row['uncovered_nonzero_px']} px")
    if row["uv_outside_px"]:
        problems.append(f"uv_outside: {row['uv_outside_px']} px")
    if row["discarded_px"]:
        problems.append(f"discarded: {row['discarded_px']} px whose footprint is inside the "
                        "patch (the method's answer was NaN, Inf or off the patch)")
    if row["off_ray_px"]:
        problems.append(f"off_ray: {row['off_ray_px']} px, up to {row['off_ray_max']:.3g} texels")
    return problems


def _footprint_inside(geo: Geometry) -> np.ndarray:
    """(H, W) bool: the ray meets the patch and its whole footprint, entry point to depth 1,
    lies inside the patch by ``INSIDE_MARGIN``: every answer on the ray is on the patch."""
    lo, hi = INSIDE_MARGIN, 1.0 - INSIDE_MARGIN
    ends = (geo.uv0, geo.uv0 - geo.delta)
    return geo.inside & np.all([(e >= lo) & (e <= hi) for e in ends], axis=(0, -1))


def check_render(bufs: dict[str, np.ndarray], stats: dict[str, Any], case: Case,
                 geo: Geometry, shape: tuple[int, int], exact: dict | None) -> dict[str, Any]:
    """The per-render checks (everything but error growth and drift)."""
    cov = bufs["coverage"]
    nonfinite, uncovered_nonzero, outside = _buffer_masks(bufs, stats)
    uv = bufs["uv"].astype(np.float64)
    dist, foot_max, off_ray = _off_ray(uv, cov & geo.inside & ~nonfinite, case, geo, shape)
    row: dict[str, Any] = {
        "covered_px": int(cov.sum()),
        "nonfinite_px": int(nonfinite.sum()),
        "uncovered_nonzero_px": int(uncovered_nonzero.sum()),
        "uv_outside_px": int(outside.sum()),
        "discarded_px": int((_footprint_inside(geo) & ~cov).sum()),
        "off_ray_px": int(off_ray.sum()),
        "off_ray_max": float(dist.max()) if dist.size else 0.0,
        "footprint_max": foot_max,
        "reference": "exact" if exact is not None else "none",
        "fetches_max": float(np.nan_to_num(bufs["fetches_view"] + bufs["fetches_light"]).max()),
        "loop_budget_px": int(stats.get("loop_budget_px", 0)),
        "wall_ms": float(stats.get("wall_ms", float("nan"))),
    }
    if exact is not None:
        row.update(_exact_errors(uv, cov, nonfinite, exact, shape))
    row["problems"] = _render_problems(row)
    return row


def _drift(bufs: dict[str, np.ndarray], twin: dict[str, np.ndarray], case: Case,
           shape: tuple[int, int]) -> tuple[float | None, float | None, str | None]:
    """(p95, max) UV difference in texels to the twin render over pixels both cover, and a
    problem when p95 exceeds the tolerance."""
    both = bufs["coverage"] & twin["coverage"]
    if not both.any():
        return None, None, None
    diff = _texels(bufs["uv"][both].astype(np.float64) - twin["uv"][both], shape)
    p95, mx = float(np.percentile(diff, 95)), float(diff.max())
    tol = DRIFT_TEXELS + (2 * F16_EPS * max(shape) if case.targets == "f16" else 0.0)
    mismatch = int((bufs["coverage"] != twin["coverage"]).sum())
    # the eye distance t: relative difference, f16 rounding allowed with f16 targets
    t_rel = np.abs(bufs["t"][both].astype(np.float64) - twin["t"][both]) / np.maximum(
        np.abs(twin["t"][both]), 1e-30)
    t_tol = 2 * F16_EPS if case.targets == "f16" else 1e-4
    problems = []
    if p95 > tol or mismatch > max(2, 0.02 * both.sum()):
        problems.append(f"drift: p95 {p95:.3g} texels (tolerance {tol:.3g}), max {mx:.3g}, "
                        f"coverage differs on {mismatch} px")
    if float(t_rel.max()) > t_tol:
        problems.append(f"drift: eye distance t off by up to {float(t_rel.max()):.3g} "
                        f"(relative, tolerance {t_tol:.3g})")
    return p95, mx, "; ".join(problems) or None


# -- a run --------------------------------------------------------------------------------


def jobs_of(method: str, steps: tuple[int, ...]) -> list[tuple[int | None, dict[str, Any]]]:
    """(main step count or None, params) of every render of ``method`` in a case; the light
    march gets as many steps as the view march (``shadow_steps``), as in the sweep."""
    import pom_gl

    info = pom_gl.method_info(method)
    if info.main_param is None:
        return [(None, {})]
    return [(int(n), pom_gl.step_params(info, n, shadow_steps=True)) for n in steps]


def run_case(renderer, case: Case, maps: MapStore, methods: list[str],
             aux: AuxMaps | None = None) -> list[dict[str, Any]]:
    """Every method of a case: rows with the per-render checks and the common-pixel error
    used by the growth check."""
    import pom_gl
    from study.core.camera import direction_from_angles

    depth = maps(case.map)
    sampled = depth.astype(np.float16).astype(np.float32) if case.heights == "f16" else depth
    hf = renderer.heightfield(depth)
    args = fit_view(case)
    geo = geometry(case, args, depth.shape)
    exact = exact_reference(sampled, case, geo)
    twin = case.twin()
    frame = pom_gl.FrameRequest.of(args["view"], args["proj"], args["eye"], args["width"],
                                   args["height"], case.depth_scale, case.patch_size)
    light = pom_gl.LightRequest.of(direction_from_angles(case.light_elevation, LIGHT[1]), 3.0,
                                   1.0 if case.shadows == "soft" else 0.0, case.shadows)
    offset = (case.uv_offset, case.uv_offset) if case.uv_offset else None
    options = pom_gl.RenderOptions.of(case.heights, uv_offset=offset, targets=case.targets)
    untranslated = pom_gl.RenderOptions.of(case.heights)  # the twin: float32, no offset
    base = {
        "family": case.family, "case": case.name, "map": case.map, "map_h": depth.shape[0],
        "map_w": depth.shape[1], "elevation": case.elevation, "azimuth": case.azimuth,
        "depth_scale": case.depth_scale, "uv_offset": case.uv_offset,
        "heights": case.heights, "targets": case.targets, "patch_size": case.patch_size,
        "width": args["width"], "height": args["height"],
    }
    rows = []
    aux = aux or AuxMaps()
    for method in methods:
        per_method = []
        skip = aux.prepare(renderer, hf, method, case.heights, case.map)
        if skip is not None:
            rows.extend({**base, "method": method, "steps": steps, "problems": [],
                         "note": skip} for steps, _ in jobs_of(method, case.steps))
            continue
        for steps, params in jobs_of(method, case.steps):
            bufs, stats = renderer.draw(hf, frame, light, method, params, options)
            row = {**base, "method": method, "steps": steps,
                   **check_render(bufs, stats, case, geo, depth.shape, exact)}
            if twin is not None:
                tb, _ = renderer.draw(hf, frame, light, method, params, untranslated)
                row["drift_p95"], row["drift_max"], problem = _drift(bufs, tb, case,
                                                                     depth.shape)
                if problem:
                    row["problems"].append(problem)
            per_method.append((row, bufs))
        _common_error(per_method, exact, depth.shape)
        rows.extend(r for r, _ in per_method)
    return rows


def _common_error(per_method: list[tuple[dict, dict]], exact: dict | None,
                  shape: tuple[int, int]) -> None:
    """``uv_err_common``: each step count's mean UV error over the pixels that the exact hit
    and every step count of this method cover (so a step count that covers more pixels
    near the silhouette is not penalised for them)."""
    if exact is None or len(per_method) < 2:
        return
    common = exact["covered"].copy()
    for _, bufs in per_method:
        common &= bufs["coverage"] & np.all(np.isfinite(bufs["uv"]), axis=-1)
    if common.sum() < 8:
        return
    for row, bufs in per_method:
        err = _texels(bufs["uv"][common].astype(np.float64) - exact["uv"][common], shape)
        row["uv_err_common"] = float(err.mean())


def resolving_steps(footprint_texels: float, steps: list[int]) -> int:
    """The fewest swept steps whose linear step is at most one texel of the longest
    footprint (capped at POM_MAX_STEPS = 1024, past which steps are clamped). Below it a
    search samples the map more coarsely than its texels, so thin features are hit or
    missed by luck and the error need not fall monotonically."""
    need = min(max(1.0, footprint_texels), 1024.0)
    fits = [n for n in steps if n >= need]
    return min(fits) if fits else max(steps)


def _grows(e: float, best: float) -> bool:
    return e > best * (1 + GROWTH_REL) + GROWTH_ABS


def check_growth(rows: list[dict[str, Any]]) -> None:
    """Add ``error_grows`` problems, per (case, method) ordered by steps: from the resolving
    step count on (:func:`resolving_steps`), an error above the best at fewer steps by more
    than GROWTH_REL x + GROWTH_ABS texels; and over the whole sweep, the error at the most
    steps above the error at the fewest by as much."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        if r.get("steps") is not None and r.get("uv_err_common") is not None:
            groups.setdefault((r["case"], r["method"]), []).append(r)
    for group in groups.values():
        group.sort(key=lambda r: r["steps"])
        first, last = group[0], group[-1]
        if len(group) > 1 and _grows(last["uv_err_common"], first["uv_err_common"]):
            last["problems"].append(
                f"error_grows: {last['uv_err_common']:.3g} texels at {last['steps']} steps, "
                f"{first['uv_err_common']:.3g} at {first['steps']}")
            continue
        n_res = resolving_steps(first["footprint_max"], [r["steps"] for r in group])
        best, best_n = math.inf, None
        for r in group:
            if r["steps"] < n_res:
                continue
            e = r["uv_err_common"]
            if best_n is not None and _grows(e, best):
                r["problems"].append(f"error_grows: {e:.3g} texels at {r['steps']} steps, "
                                     f"{best:.3g} at {best_n}")
            if e < best:
                best, best_n = e, r["steps"]


def finish_rows(rows: list[dict[str, Any]]) -> None:
    for r in rows:
        r["ok"] = not r["problems"]
        r["problems"] = "; ".join(r["problems"])


def run(quick: bool = False, methods: list[str] | None = None, families: list[str] | None = None,
        progress: bool = True, aux_budget_s: float = AUX_BUDGET_S
        ) -> tuple[list[dict[str, Any]], dict[str, float]]:
    """Render and check every case; returns (rows, seconds by family)."""
    import pom_gl
    from study.core.drive import renderer as shared_renderer

    methods = list(methods or pom_gl.list_methods())
    cases = [c for c in plan(quick) if not families or c.family in families]
    renderer = shared_renderer()
    maps = MapStore()
    aux = AuxMaps(aux_budget_s)
    rows: list[dict[str, Any]] = []
    seconds: dict[str, float] = {}
    try:
        for k, case in enumerate(cases):
            t0 = time.perf_counter()
            rows.extend(run_case(renderer, case, maps, methods, aux))
            seconds[case.family] = seconds.get(case.family, 0.0) + time.perf_counter() - t0
            if progress:
                print(f"\r[{k + 1}/{len(cases)}] {case.name:<60}", end="", file=sys.stderr,
                      flush=True)
    finally:
        maps.close()
        if progress:
            print(file=sys.stderr)
    check_growth(rows)
    finish_rows(rows)
    return rows, seconds


def to_frame(rows: list[dict[str, Any]]):
    import pandas as pd

    df = pd.DataFrame(rows, columns=list(COLUMNS))
    df["steps"] = df["steps"].astype("Int64")
    return df


def write_table(df, out_dir: Path) -> Path:
    path = out_dir / "stress.csv"
    with atomic_path(path) as tmp:
        df.to_csv(tmp, index=False)
    return path


def load_table(out_dir: Path):
    """The stress table of ``out_dir`` (``stress.csv``), or None when there is none."""
    import pandas as pd

    path = Path(out_dir) / "stress.csv"
    if not path.exists():
        return None
    df = pd.read_csv(path)
    for c in ("problems", "note"):
        df[c] = df[c].astype(object).fillna("").astype(str)
    return df


# -- summaries (stdout and the report) ------------------------------------------------------


def skipped_rows(df):
    """Boolean Series: the rows of renders that were skipped (their note says why)."""
    return df["note"].astype(object).fillna("").astype(str).str.startswith("skipped")


def failure_kinds(df) -> dict[str, int]:
    """Rows failing each check: {check name: rows}."""
    out: dict[str, int] = {}
    for text in df.loc[~df["ok"].astype(bool), "problems"]:
        for kind in {p.split(":")[0].strip() for p in str(text).split(";") if p.strip()}:
            out[kind] = out.get(kind, 0) + 1
    return dict(sorted(out.items()))


def summary_table(df) -> tuple[list[str], list[list[Any]]]:
    """Per family: renders, failing renders, cases, methods, worst values of the checks."""
    header = ["family", "renders", "skipped", "failing", "nonfinite px", "uv outside px",
              "off-ray px", "error grows", "drift p95 max (texels)",
              "UV err median at most steps (texels)"]
    out = []
    for fam, g in df.groupby("family", sort=False):
        skipped = int(skipped_rows(g).sum())
        growth = g["problems"].str.contains("error_grows").sum()
        most = g[g["steps"].notna()]
        at_most = None
        if len(most) and most["uv_err_mean"].notna().any():
            top = most.loc[most.groupby(["case", "method"])["steps"].idxmax()]
            at_most = float(top["uv_err_mean"].median())
        out.append([fam, len(g) - skipped, skipped, int((~g["ok"].astype(bool)).sum()),
                    int(g["nonfinite_px"].sum()),
                    int(g["uv_outside_px"].sum()), int(g["off_ray_px"].sum()), int(growth),
                    None if g["drift_p95"].isna().all() else float(g["drift_p95"].max()),
                    at_most])
    return header, out


def summary_lines(df) -> list[str]:
    failing = df[~df["ok"].astype(bool)]
    skipped = df[skipped_rows(df)]
    lines = [f"{len(df) - len(skipped)} renders of {df['method'].nunique()} methods in "
             f"{df['case'].nunique()} cases; {len(failing)} fail"
             + (f"; {len(skipped)} skipped" if len(skipped) else "")]
    for note, g in skipped.groupby("note"):
        lines.append(f"  {', '.join(sorted(g['method'].unique()))} {note} ({len(g)} renders)")
    kinds = failure_kinds(df)
    if kinds:
        lines.append("failing checks: " + ", ".join(f"{k} ({v} renders)" for k, v in kinds.items()))
        for _, r in failing.head(12).iterrows():
            steps = "" if r["steps"] is None or str(r["steps"]) in ("<NA>", "nan") else \
                f" {int(r['steps'])} steps"
            lines.append(f"  {r['case']} {r['method']}{steps}: {r['problems']}")
        if len(failing) > 12:
            lines.append(f"  ... and {len(failing) - 12} more (see stress.csv)")
    return lines


# -- the verb -------------------------------------------------------------------------------


@dataclass(frozen=True)
class StressRequest:
    """What ``pom-study stress`` runs (study/cli/stress.py fills every field): ``quick`` the
    subset of :func:`plan`, ``methods`` names or .glsl files (None: every built-in),
    ``families`` (None: all), ``out`` the folder, ``aux_budget`` seconds an auxiliary map may
    take to build (the cli's default is :data:`AUX_BUDGET_S`), ``no_progress``."""

    quick: bool
    methods: tuple[str, ...] | None
    families: tuple[str, ...] | None
    out: str
    aux_budget: float
    no_progress: bool


def main(request: StressRequest) -> int:
    """``pom-study stress``: stress.csv and run.json; exit :data:`EXIT_FAILED` where a case
    fails its checks."""
    import pom_gl
    from study import __version__
    from study.experiments.sweep import git_commit

    methods = None
    if request.methods:
        from study.experiments.sweep import resolve_methods

        methods = resolve_methods(list(request.methods), "--methods")
    families = list(request.families) if request.families else None
    known = sorted({c.family for c in plan(False)})
    for f in families or ():
        if f not in known:
            from study.core.errors import UsageError

            raise UsageError(f"--families {f}: unknown family; families: {', '.join(known)}")
    from study.core.paths import check_outputs, output_dir

    out_dir = output_dir(request.out, "--out")
    check_outputs(out_dir, ["stress.csv", "run.json"], "--out")
    t0 = time.perf_counter()
    print(f"GL renderer: {pom_gl.gl_renderer()}")
    rows, seconds = run(quick=request.quick, methods=methods, families=families,
                        progress=not request.no_progress, aux_budget_s=request.aux_budget)
    df = to_frame(rows)
    path = write_table(df, out_dir)
    elapsed = time.perf_counter() - t0
    lines = summary_lines(df)
    info = {
        "command": " ".join(["pom-study", *sys.argv[1:]]),
        "quick": bool(request.quick),
        "methods": sorted(df["method"].unique().tolist()),
        "families": sorted(df["family"].unique().tolist()),
        "renders": len(df),
        "failing": int((~df["ok"].astype(bool)).sum()),
        "failing_checks": failure_kinds(df),
        "skipped": int(skipped_rows(df).sum()),
        "tolerances": {"growth_rel": GROWTH_REL, "growth_abs_texels": GROWTH_ABS,
                       "off_ray_texels": OFF_RAY_TEXELS, "drift_texels": DRIFT_TEXELS},
        "seconds_by_family": {k: round(v, 2) for k, v in seconds.items()},
        "seconds_total": round(elapsed, 2),
        "gl_renderer": pom_gl.gl_renderer(),
        "git_commit": git_commit(),
        "package_version": __version__,
        "case_list": [asdict(c) | {"name": c.name} for c in plan(request.quick)
                      if not families or c.family in families],
    }
    write_text_atomic(out_dir / "run.json", json.dumps(info, indent=1, default=str))
    for line in lines:
        print(line)
    print(f"wrote {path} ({len(df)} rows) and {out_dir / 'run.json'} in {elapsed:.1f} s")
    return EXIT_FAILED if info["failing"] else 0
