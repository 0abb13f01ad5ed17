"""The fast relaxed cone map (GL compute, pom_gl/shaders/cone_map.comp.glsl) is the
reference's map (numpy, pom_gl/accel.py relaxed_cone_map_reference): a speed-only change.

The walk prunes with bounds and evaluates the reference's float32 leaf test, so the maps
must be equal bit for bit; each case is small (the reference takes minutes at 512^2)."""

from __future__ import annotations

import numpy as np
import pytest

from pom_gl import accel
from pom_gl.context import get_context


def _maps() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(7)
    y, x = np.mgrid[0:40, 0:40] / 40.0
    stairs = np.floor(x * 6) / 6                                  # rises toward -x only
    mound = np.minimum(np.floor(np.abs(x - 0.5) * 12) / 6, 1.0)  # stairs down both ways
    return {
        "noise_24": rng.random((24, 24)).astype(np.float32),
        "noise_9x31": rng.random((9, 31)).astype(np.float32),  # non-square, not 2^k
        "row_1x17": rng.random((1, 17)).astype(np.float32),
        "smooth_40": (0.5 + 0.5 * np.sin(7 * x) * np.cos(5 * y)).astype(np.float32),
        "stairs_40": stairs.astype(np.float32),
        "mound_40": np.rot90(mound).copy().astype(np.float32),
        "pits_33": np.where(rng.random((33, 33)) < 0.05, 1.0, 0.2).astype(np.float32),
        "8bit_32": (np.round(rng.random((32, 32)) * 255) / 255).astype(np.float32),
    }


@pytest.mark.parametrize("name", sorted(_maps()))
def test_fast_cone_map_equals_reference(name):
    depth = _maps()[name]
    ctx = get_context()
    assert ctx.error == "GL_NO_ERROR"
    fast = accel.relaxed_cone_map(depth)
    assert ctx.error == "GL_NO_ERROR"
    ref = accel.relaxed_cone_map_reference(depth)
    assert fast.dtype == np.float32 and fast.shape == depth.shape
    # a monotone staircase has no exit below any texel (its cones stay at the cap)
    assert (ref < 1.0).any() != (name == "stairs_40"), "the case does not test what it says"
    np.testing.assert_array_equal(fast, ref)


def test_fast_cone_map_equals_reference_with_a_cap():
    # the periodic map's cap (1/3) and a constant map (no exits: every ratio the cap)
    depth = _maps()["smooth_40"]
    np.testing.assert_array_equal(accel.relaxed_cone_map(depth, max_ratio=1 / 3),
                                  accel.relaxed_cone_map_reference(depth, max_ratio=1 / 3))
    flat = np.full((5, 7), 0.4, np.float32)
    np.testing.assert_array_equal(accel.relaxed_cone_map(flat), np.ones((5, 7), np.float32))


@pytest.mark.parametrize("name", ["noise_24", "smooth_40", "mound_40"])
def test_fast_cone_map_equals_reference_for_exits_at_any_depth(name):
    # slope 0: every point where the surface falls away is an exit (conservative_cone_map)
    depth = _maps()[name]
    np.testing.assert_array_equal(accel.relaxed_cone_map(depth, slope=0.0),
                                  accel.relaxed_cone_map_reference(depth, slope=0.0))


def _bench_map(name: str, resolution: int) -> np.ndarray:
    """A map of the bench's cone map timing (study.experiments.bench CONE_TIME_MAPS)."""
    from study.core.heightfield import TEXTURES, make_heightfield
    from study.core.scene import load_scene

    if name in TEXTURES:
        return make_heightfield(texture=name, resolution=resolution)
    hf = load_scene(name).heightfield
    return make_heightfield(generator=hf.generator, resolution=resolution, seed=hf.seed,
                            params=hf.params_dict(), invert=hf.invert)


@pytest.mark.parametrize("name,resolution", [("gravel", 256), ("fbm", 128), ("fbm", 200)])
def test_fast_cone_map_equals_reference_on_the_bench_maps(name, resolution):
    # a photograph and the slowest generator, large enough for every seeding pass (16, 8,
    # 4 texels apart) to run and, at 200, to end inside a coarse cell at the far edges
    depth = _bench_map(name, resolution)
    fast = accel.relaxed_cone_map(depth)
    ref = accel.relaxed_cone_map_reference(depth)
    assert (ref < 1.0).mean() > 0.9
    np.testing.assert_array_equal(fast.view(np.uint32), ref.view(np.uint32))


def test_seeds_change_the_time_not_the_map():
    # 384^2 fbm, too slow for the reference here: the seeded passes against one full walk per
    # texel without seeds (the walk that equals the reference above), bit for bit
    depth = _bench_map("fbm", 384)
    seeded = accel._cone_map_gl(depth, 1.0)
    plain = accel._cone_map_gl(depth, 1.0, seed_strides=())
    assert accel.CONE_SEED_STRIDES and (plain < 1.0).mean() > 0.9
    np.testing.assert_array_equal(seeded.view(np.uint32), plain.view(np.uint32))


def test_cell_min_bounds_the_bilinear_fetch():
    # the bilinear fetch of the filtered map anywhere in a cell is <= each corner's ratio
    cone = np.random.default_rng(3).random((6, 9)).astype(np.float32)
    low = accel.cell_min(cone)
    for i in range(5):
        for j in range(8):
            corners = cone[i:i + 2, j:j + 2]
            for fy, fx in ((0.5, 0.5), (0.1, 0.9), (1.0, 0.0)):
                lo = low[i:i + 2, j:j + 2]
                fetch = ((1 - fy) * ((1 - fx) * lo[0, 0] + fx * lo[0, 1])
                         + fy * ((1 - fx) * lo[1, 0] + fx * lo[1, 1]))
                assert fetch <= corners.min() + 1e-7


def test_exit_pyramid_bounds_every_texel():
    # a node's (depth, reach) is <= every texel's below it, per quadrant
    depth = _maps()["noise_9x31"]
    levels = accel.exit_pyramid(depth)
    assert levels[0][0].shape == (32, 32, 4) and levels[-1][0].shape == (1, 1, 4)
    d0, r0 = levels[0]
    for k, (dk, rk) in enumerate(levels):
        s = 1 << k
        up_d = d0.reshape(dk.shape[0], s, dk.shape[1], s, 4).min(axis=(1, 3))
        up_r = r0.reshape(dk.shape[0], s, dk.shape[1], s, 4).min(axis=(1, 3))
        np.testing.assert_array_equal(dk, up_d)
        np.testing.assert_array_equal(rk, up_r)


def test_cone_map_refuses_what_it_cannot_build():
    with pytest.raises(ValueError, match=r"must be \(H, W\), got shape \(2, 2, 2\)"):
        accel.relaxed_cone_map(np.zeros((2, 2, 2), np.float32))
    with pytest.raises(ValueError, match="at most 8192 texels a side"):
        accel.relaxed_cone_map(np.zeros((1, 8193), np.float32))
