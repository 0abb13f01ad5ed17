"""Property-based tests (hypothesis) over random views, maps, depth scales and step counts.

* the GLSL march matches its numpy twin, :mod:`pom_gl.reference`, pixel by pixel (up to the
  few pixels where float rounding flips a comparison);
* no method returns NaN or Inf in any buffer, and uncovered pixels stay 0;
* a method's UV error never exceeds the ray's footprint on the patch: the visible point lies
  on the segment from the entry point (depth 0) to where the ray reaches depth 1, and so
  does the exact hit, so they are never farther apart than that segment is long.

Examples are derandomized (the same ones on every run) and few, so the file runs in well
under a minute; hypothesis still shrinks a failure to a small map and a plain view.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import pom_gl
from pom_gl import reference as ref
from study.experiments import stress

pytestmark = pytest.mark.usefixtures("gl_ctx")

SETTINGS = settings(max_examples=60, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow,
                                           HealthCheck.function_scoped_fixture])
SEARCHING = ["steep", "pom", "relief", "secant", "contact"]


@pytest.fixture(scope="module")
def renderer(gl_context):
    return pom_gl.Renderer(gl_context)


@st.composite
def depth_maps(draw) -> np.ndarray:
    """(H, W) float32 depth in [0, 1], 1..24 texels a side: noise, smooth, constant, stairs
    along u, one-texel spikes, or 8-bit quantized smooth."""
    kind = draw(st.sampled_from(["noise", "smooth", "constant", "stairs", "spikes", "quantized"]))
    h = draw(st.integers(1, 24))
    w = draw(st.integers(1, 24))
    rng = np.random.default_rng(draw(st.integers(0, 2**16)))
    if kind == "noise":
        d = rng.random((h, w))
    elif kind == "smooth" or kind == "quantized":
        d = stress.smooth_map(h, w, seed=int(rng.integers(1 << 16)))
        if kind == "quantized":
            d = np.rint(d * 255) / 255
    elif kind == "constant":
        d = np.full((h, w), draw(st.floats(0.0, 1.0)))
    elif kind == "stairs":
        levels = draw(st.integers(2, 6))
        d = np.broadcast_to((np.arange(w) * levels // max(w, 1)) / (levels - 1), (h, w))
        d = np.clip(d, 0, 1)
    else:
        d = np.ones((h, w))
        d[rng.random((h, w)) < 0.15] = draw(st.floats(0.0, 0.6))
    return np.ascontiguousarray(d, dtype=np.float32)


views = st.tuples(st.floats(2.0, 90.0), st.floats(0.0, 360.0))  # elevation, azimuth
depth_scales = st.floats(0.005, 0.4)
step_counts = st.integers(1, 64)


def render_args(elevation: float, azimuth: float, depth_scale: float,
                map_shape: tuple[int, int] | None = None) -> tuple:
    """(case, view arguments, the twin's rays on the patch of a map of ``map_shape``)."""
    case = stress.Case("property", "random", elevation, azimuth, depth_scale=depth_scale,
                       size=24)
    args = stress.fit_view(case)
    return case, args, stress.geometry(case, args, map_shape)


@SETTINGS
@given(depth=depth_maps(), view=views, depth_scale=depth_scales, steps=step_counts,
       method=st.sampled_from(SEARCHING), refine=st.integers(0, 6))
def test_gl_march_matches_the_numpy_reference(renderer, depth, view, depth_scale, steps,
                                              method, refine):
    # reference.march repeats march.glsl's float32 operations in the same order on the same
    # entry points, so the two agree to rounding; where rounding flips a comparison
    # (hi <= d) the two searches part for that pixel, which happens for a few at most.
    params = {"steps": steps}
    if method == "relief":
        params["binary_steps"] = refine
    elif method == "secant":
        params["secant_steps"] = refine
    elif method == "contact":
        refine = max(1, refine)
        params["refine_steps"] = refine
    case, args, geo = render_args(*view, depth_scale, depth.shape)
    buf, _ = renderer.render(renderer.heightfield(depth), **args, depth_scale=depth_scale,
                             method=method, params=params)
    r = ref.march(depth, geo.uv0, geo.view_ts, depth_scale, method, steps, refine)
    want = r["covered"] & geo.inside
    n = max(1, int(geo.inside.sum()))
    assert (want != buf["coverage"]).sum() <= 2 + 0.02 * n
    both = want & buf["coverage"]
    err = np.abs(buf["uv"] - r["uv"]).max(axis=-1)[both]
    assert (err > 1e-4).sum() <= 2 + 0.02 * n, float(err.max())
    agree = both & (np.abs(buf["uv"] - r["uv"]).max(axis=-1) <= 1e-4)
    assert (buf["fetches_view"][agree] != r["fetches"][agree]).sum() <= 2 + 0.02 * n


@SETTINGS
@given(depth=depth_maps(), view=views, depth_scale=depth_scales, steps=step_counts,
       light=st.tuples(st.floats(0.5, 90.0), st.floats(0.0, 360.0)),
       soft=st.booleans())
def test_no_method_returns_nan(renderer, depth, view, depth_scale, steps, light, soft):
    from study.core.camera import direction_from_angles

    case, args, geo = render_args(*view, depth_scale, depth.shape)
    hf = renderer.heightfield(depth)
    for method, (n, params) in _every_method(steps):
        buf, stats = renderer.render(
            hf, **args, depth_scale=depth_scale, method=method, params=params,
            light_dir=direction_from_angles(*light), irradiance=2.0,
            shadows="soft" if soft else "hard", light_angular_radius=2.0 if soft else 0.0)
        row = stress.check_render(buf, stats, case, geo, depth.shape, None)
        assert row["nonfinite_px"] == 0, (method, n)
        assert row["uncovered_nonzero_px"] == 0, (method, n)
        assert row["uv_outside_px"] == 0, (method, n)
        assert np.all((buf["visibility"] >= 0) & (buf["visibility"] <= 1)), method


def _every_method(steps: int):
    for method in pom_gl.list_methods():
        for n, params in stress.jobs_of(method, (steps,)):
            yield method, (n, params)


@SETTINGS
@given(depth=depth_maps(), view=views, depth_scale=depth_scales, steps=step_counts)
def test_uv_error_never_exceeds_the_footprint(renderer, depth, view, depth_scale, steps):
    # Every method returns a point of the ray's footprint segment [uv0, uv0 - delta]
    # (delta = viewTS.xy / viewTS.z * depth_scale, the UV offset at depth 1): the searches a
    # ray point at depth d in [0, 1], parallax mapping the point at depth D(uv0), offset
    # limiting a shift along the same direction no longer than delta * D, the baselines
    # uv0 itself. The exact hit is a ray point at depth <= 1 too, so the UV error is at most
    # |delta| (in texels: the footprint), within float rounding.
    case, args, geo = render_args(*view, depth_scale, depth.shape)
    hf = renderer.heightfield(depth)
    exact = ref.exact_hit(depth, geo.uv0[geo.inside], geo.view_ts[geo.inside], depth_scale)
    shape = depth.shape
    foot = stress._texels(geo.delta, shape)
    for method, (n, params) in _every_method(steps):
        buf, stats = renderer.render(hf, **args, depth_scale=depth_scale, method=method,
                                     params=params)
        row = stress.check_render(buf, stats, case, geo, shape, None)
        assert row["off_ray_px"] == 0, (method, n, row["off_ray_max"])
        cov = buf["coverage"][geo.inside]
        err = stress._texels(buf["uv"][geo.inside].astype(np.float64) - exact["uv"], shape)
        tol = 0.02 + 1e-5 * foot[geo.inside]
        assert np.all(err[cov] <= foot[geo.inside][cov] + tol[cov]), (method, n)
