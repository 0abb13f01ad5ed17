"""The displaced mesh (study.core.mesh): grid layout, displacement, normals, floor, cache."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest

from study.core.cache import Cache
from study.core.mesh import (
    DisplacedMesh,
    MeshError,
    bilinear_depth,
    build_mesh,
    check_mesh,
    grid_axis,
    measure_floor,
)


def random_depth(h: int, w: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).random((h, w)).astype(np.float32)


def test_bilinear_depth_is_texel_exact_clamped_and_linear_between():
    d = random_depth(5, 7)
    h, w = d.shape
    i, j = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    # texel centers return the texel
    np.testing.assert_allclose(bilinear_depth(d, (j + 0.5) / w, (i + 0.5) / h), d, atol=1e-12)
    # clamp-to-edge: outside the outer texel centers the value stays the edge texel's
    np.testing.assert_allclose(bilinear_depth(d, np.zeros(h), (np.arange(h) + 0.5) / h), d[:, 0])
    np.testing.assert_allclose(bilinear_depth(d, np.full(h, 1.7), (np.arange(h) + 0.5) / h),
                               d[:, -1])
    # halfway between two texel centers along u: their mean
    mid = bilinear_depth(d, np.array([2.0 / w]), np.array([0.5 / h]))
    assert mid[0] == pytest.approx((float(d[0, 1]) + float(d[0, 2])) / 2, abs=1e-12)


def test_grid_spans_the_patch_with_vertices_on_texel_centers_and_border():
    d = random_depth(5, 7, seed=3)
    depth_scale, size = 0.07, 2.0
    m = build_mesh(d, depth_scale, size)
    h, w = d.shape
    assert m.vertex_count == (w + 2) * (h + 2)
    assert m.face_count == 2 * (w + 1) * (h + 1)
    v = m.vertices.astype(np.float64)
    # square texels: the long side (W = 7) is S, the short one S * 5/7
    sx, sy = size, size * h / w
    assert v[:, 0].min() == -sx / 2 and v[:, 0].max() == sx / 2
    np.testing.assert_allclose([v[:, 1].min(), v[:, 1].max()], [-sy / 2, sy / 2], atol=1e-7)
    # per-vertex uv is the position's (u, v) = (x/Sx + 1/2, y/Sy + 1/2)
    np.testing.assert_allclose(m.uv[:, 0], v[:, 0] / sx + 0.5, atol=1e-6)
    np.testing.assert_allclose(m.uv[:, 1], v[:, 1] / sy + 0.5, atol=1e-6)
    # the interior vertices (texel centers) carry z = -depth_scale * S * D[i, j]
    grid = v.reshape(h + 2, w + 2, 3)
    np.testing.assert_allclose(grid[1:-1, 1:-1, 2], -depth_scale * size * d, atol=1e-7)
    centers_x = ((np.arange(w) + 0.5) / w - 0.5) * size
    np.testing.assert_allclose(grid[1:-1, 1:-1, 0], np.broadcast_to(centers_x, (h, w)), atol=1e-7)
    # the border repeats the edge texels (clamp-to-edge)
    np.testing.assert_allclose(grid[0, 1:-1, 2], grid[1, 1:-1, 2])
    np.testing.assert_allclose(grid[1:-1, -1, 2], grid[1:-1, -2, 2])


def test_faces_are_counter_clockwise_from_above_and_normals_point_up():
    m = build_mesh(random_depth(9, 9, seed=1), 0.1)
    v = m.vertices.astype(np.float64)
    f = m.faces.astype(np.int64)
    face_n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    assert (face_n[:, 2] > 0).all()
    np.testing.assert_allclose(np.linalg.norm(m.normals, axis=1), 1.0, atol=1e-5)
    assert (m.normals[:, 2] > 0).all()


def test_flat_map_has_vertical_normals():
    m = build_mesh(np.full((6, 6), 0.4, np.float32), 0.1)
    np.testing.assert_allclose(m.normals, np.tile([0.0, 0.0, 1.0], (m.vertex_count, 1)),
                               atol=1e-6)


@pytest.mark.parametrize("refine", [1, 2, 4])
def test_floor_is_the_bilinear_twist_over_four_refine_squared(refine):
    # A bilinear cell f = A + B s + C r + E s r cut along its (0,0)-(1,1) diagonal: along
    # the diagonal s = r the triangles give the chord A + (B + C + E) s, the surface
    # A + (B + C) s + E s^2, so the gap is E s (1 - s), largest (|E| / 4) at the cell
    # center; elsewhere in each triangle it is smaller. Refining by r splits each cell into
    # r x r bilinear sub-cells whose twist is E / r^2, so the floor is max|E| / (4 r^2).
    d = random_depth(8, 8, seed=2)
    twist = np.abs(d[:-1, :-1] - d[:-1, 1:] - d[1:, :-1] + d[1:, 1:]).max()
    m = build_mesh(d, 0.1, refine=refine)
    assert m.stats["floor_max"] == pytest.approx(twist / 4 / refine**2, rel=1e-5, abs=1e-6)
    assert 0 < m.stats["floor_mean"] < m.stats["floor_max"]
    assert m.vertex_count == (7 * refine + 3) ** 2


def test_planar_map_has_no_floor():
    # a map linear in u and v is bilinear with zero twist: triangles represent it exactly
    h, w = 6, 10
    i, j = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    d = (0.05 * j + 0.03 * i).astype(np.float32)
    m = build_mesh(d, 0.1)
    assert m.stats["floor_max"] < 1e-5


def test_measure_floor_sees_a_displaced_vertex():
    d = np.zeros((4, 4), np.float32)
    m = build_mesh(d, 0.1)
    v = m.vertices.copy()
    v[7, 2] -= 0.1 * 0.25  # push one vertex 0.25 depth units down
    floor = measure_floor(v, m.faces, d, 0.1)
    assert floor["floor_max"] == pytest.approx(0.25, rel=1e-5)


def test_grid_axis():
    np.testing.assert_allclose(grid_axis(4, 1), [0, 0.125, 0.375, 0.625, 0.875, 1])
    np.testing.assert_allclose(grid_axis(2, 2), [0, 0.25, 0.5, 0.75, 1])
    np.testing.assert_allclose(grid_axis(1, 4), [0, 0.5, 1])


def test_simplification_keeps_the_bound_and_saves_faces_on_flat_regions():
    # a step: two flat halves and one ramp between texel centers 15 and 16
    d = np.zeros((32, 32), np.float32)
    d[:, 16:] = 1.0
    full = build_mesh(d, 0.1)
    simple = build_mesh(d, 0.1, max_error=0.01)
    assert simple.face_count < full.face_count / 5
    assert simple.stats["simplify"]["hausdorff_max"] <= 0.01
    assert simple.stats["floor_max"] <= 0.01
    v = simple.vertices
    assert v[:, 0].min() == -0.5 and v[:, 0].max() == 0.5  # the outline is kept
    assert v[:, 1].min() == -0.5 and v[:, 1].max() == 0.5
    np.testing.assert_allclose(simple.uv[:, 0], v[:, 0] + 0.5, atol=1e-6)


def test_bad_inputs_are_refused():
    with pytest.raises(MeshError):
        build_mesh(np.zeros((4, 4, 1), np.float32), 0.1)
    with pytest.raises(MeshError):
        build_mesh(np.zeros((4, 4), np.float32), 0.1, refine=3)
    with pytest.raises(MeshError):
        build_mesh(np.full((4, 4), np.nan, np.float32), 0.1)
    with pytest.raises(MeshError):
        build_mesh(np.zeros((4, 4), np.float32), 0.0)


def _entry(cache: Cache) -> list:
    return sorted((cache.root / "mesh").rglob("*.npz"))


def test_mesh_cache_hit_and_key_changes(tmp_path):
    cache = Cache(tmp_path)
    d = random_depth(8, 8)
    a = build_mesh(d, 0.1, cache=cache)
    b = build_mesh(d, 0.1, cache=cache)
    assert (cache.misses["mesh"], cache.hits["mesh"]) == (1, 1)
    assert a.stats["key"] == b.stats["key"]
    np.testing.assert_array_equal(a.vertices, b.vertices)
    c = build_mesh(d, 0.12, cache=cache)
    assert c.stats["key"] != a.stats["key"]
    assert len(_entry(cache)) == 2


def test_corrupt_cached_mesh_is_rebuilt_not_used(tmp_path):
    cache = Cache(tmp_path)
    d = random_depth(8, 8)
    good = build_mesh(d, 0.1, cache=cache)
    (path,) = _entry(cache)

    # 1. an unreadable file (truncated bytes)
    path.write_bytes(path.read_bytes()[:200])
    again = build_mesh(d, 0.1, cache=cache)
    assert cache.misses["mesh"] == 2 and cache.hits["mesh"] == 0
    np.testing.assert_array_equal(again.vertices, good.vertices)

    # 2. a readable npz whose arrays were altered: caught by the checksum
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["vertices"] = arrays["vertices"].copy()
    arrays["vertices"][5, 2] += 0.01
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    path.write_bytes(buf.getvalue())
    again = build_mesh(d, 0.1, cache=cache)
    assert cache.misses["mesh"] == 3 and cache.hits["mesh"] == 0
    np.testing.assert_array_equal(again.vertices, good.vertices)

    # the rebuilt entry is sound and now used
    build_mesh(d, 0.1, cache=cache)
    assert cache.hits["mesh"] == 1
    with np.load(path) as z:
        stats = json.loads(str(z["stats_json"]))
        check_mesh({k: z[k] for k in ("vertices", "faces", "uv", "normals")}, stats)


def test_check_mesh_refuses_out_of_range_faces():
    m = build_mesh(np.zeros((3, 3), np.float32), 0.1)
    bad = DisplacedMesh(m.vertices, m.faces + np.uint32(1000), m.uv, m.normals)
    with pytest.raises(MeshError):
        check_mesh({k: getattr(bad, k) for k in ("vertices", "faces", "uv", "normals")})
