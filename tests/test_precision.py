"""Float precision at the edges `pom-study stress` found (docs/stability.md).

Each test failed before its fix; the comment gives the numbers it failed with.
"""

from __future__ import annotations

import numpy as np
import pytest
from patch_views import patch_view

import pom_gl

pytestmark = pytest.mark.usefixtures("gl_ctx")
DS = 0.1


@pytest.fixture(scope="module")
def renderer(gl_context):
    return pom_gl.Renderer(gl_context)


def smooth_map(n: int = 64, seed: int = 3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    d = rng.random((n, n))
    pad = np.pad(d, 1, mode="edge")
    d = sum(pad[i:i + n, j:j + n] for i in range(3) for j in range(3)) / 9.0
    return ((d - d.min()) / (d.max() - d.min())).astype(np.float32)


def view_args(size: int = 48, patch_size: float = 1.0, distance: float = 2.0,
              fov: float = 40.0) -> dict:
    return patch_view(40.0, 25.0, size, distance, fov, depth_scale=DS, patch_size=patch_size)


@pytest.mark.parametrize("offset", [1e3 + 0.37, 1e5 + 0.37, -1e5 - 0.37])
def test_uvs_far_from_the_origin_render_like_uvs_at_the_origin(renderer, offset):
    # A surface tiled far from the UV origin hands the method UVs near 1e5, where float32
    # resolves only 1/128: the march (uv0 - delta * d) and the fetch (uv - offset) each
    # round by up to half that, a quarter texel of a 64-texel map. The frame samples the
    # height function at uv - offset, so shifting the offset by whole units changes
    # nothing; the renderer now hands the GPU only the offset's fraction (float64 floor),
    # and the render must equal the untranslated one to rounding. Before that fix this
    # failed: at 1e3 pom (8 steps) was off by p99 0.008, max 0.057 texel; at +-1e5 coverage
    # differed on 4 pixels (and in the stress table UVs by p95 0.63, max 3.6 texels, eye
    # distances by 4 %).
    hf = renderer.heightfield(smooth_map())
    args = view_args()
    for method in ("pom", "relief", "parallax"):
        kw = dict(depth_scale=DS, method=method, **args)
        if method != "parallax":
            kw["params"] = {"steps": 8}
        base, _ = renderer.render(hf, **kw)
        moved, stats = renderer.render(hf, **kw, uv_offset=(offset, offset))
        assert stats["uv_offset"] == (offset, offset)
        both = base["coverage"] & moved["coverage"]
        assert both.sum() > 200 and (base["coverage"] != moved["coverage"]).sum() <= 2
        diff = np.abs(moved["uv"][both] - base["uv"][both]).max(axis=-1) * 64
        assert np.percentile(diff, 99) < 1e-3, (method, float(diff.max()))
        np.testing.assert_allclose(moved["t"][both], base["t"][both], rtol=1e-5)


def test_uv_offset_is_a_translation_of_the_method_uvs(renderer, tmp_path):
    # What the method sees: a method returning its entry UV shows uv0 + fraction(offset)
    # through the frame's uv - offset mapping as the plain patch UV (flat texturing).
    hf = renderer.heightfield(smooth_map(16))
    args = view_args(size=32)
    flat, _ = renderer.render(hf, **args, depth_scale=DS, method="flat")
    moved, _ = renderer.render(hf, **args, depth_scale=DS, method="flat", uv_offset=(3.25, -7.5))
    np.testing.assert_array_equal(flat["coverage"], moved["coverage"])
    np.testing.assert_allclose(moved["uv"], flat["uv"], atol=3e-7)
    with pytest.raises(ValueError, match="uv_offset must be finite"):
        renderer.render(hf, **args, depth_scale=DS, method="flat", uv_offset=(np.nan, 0.0))


def test_half_float_targets_keep_eye_distances_of_a_large_world(renderer):
    # RGBA16F targets hold at most 65504. A 1000-unit patch seen from 100 patch sizes has
    # eye distances near 1e5: stored as world units they saturated (llvmpipe clamps to
    # 65504, 35 % short, the relative error this test measured before the fix; the GL spec
    # also allows Inf). The frame now stores t in patch sizes (t / S, about 100 here) and
    # the renderer scales it back by S, so only half-float rounding is left: one step,
    # relative 2^-10 (GL does not promise round-to-nearest; llvmpipe is off by 6.3e-4).
    hf = renderer.heightfield(smooth_map())
    args = view_args(patch_size=1000.0, distance=100.0, fov=0.8)
    kw = dict(depth_scale=DS, patch_size=1000.0, method="pom", params={"steps": 16}, **args)
    full, _ = renderer.render(hf, **kw)
    half, stats = renderer.render(hf, **kw, targets="f16")
    assert stats["targets"] == "f16"
    both = full["coverage"] & half["coverage"]
    assert both.sum() > 200
    assert np.isfinite(half["t"]).all() and full["t"][both].min() > 65504
    rel = np.abs(half["t"][both] - full["t"][both]) / full["t"][both]
    assert rel.max() <= 2.0 ** -10, float(rel.max())
    # f16 UVs in [0, 1] are off by at most one step, 2^-11 (0.03 texel of this map)
    duv = np.abs(half["uv"][both] - full["uv"][both]).max(axis=-1)
    assert duv.max() <= 2.0 ** -11
    with pytest.raises(ValueError, match="targets must be one of"):
        renderer.render(hf, **kw, targets="f8")
