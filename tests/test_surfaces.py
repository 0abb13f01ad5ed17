"""study.core.surfaces: the cylinder's and the sphere's frame, UVs, seam and texel size."""

from __future__ import annotations

import math

import numpy as np
import pytest

from study.core.surfaces import displace_surface, make_surface, tile_local

SHAPES = [("cylinder", (24, 8)), ("sphere", (24, 12))]


@pytest.mark.parametrize("kind,segments", SHAPES)
def test_tbn_is_orthonormal_right_handed_and_outward_at_every_vertex(kind, segments):
    s = make_surface(kind, radius=1.5, segments=segments, tiling=(2.0, 1.0))
    t, b, n = s.tangents, s.bitangents, s.normals
    for vec in (t, b, n):
        assert np.allclose(np.linalg.norm(vec, axis=1), 1.0, atol=1e-12)
    assert np.abs(np.sum(t * b, axis=1)).max() < 1e-12
    assert np.abs(np.sum(t * n, axis=1)).max() < 1e-12
    assert np.abs(np.sum(b * n, axis=1)).max() < 1e-12
    assert np.allclose(np.cross(t, b), n, atol=1e-12)  # right-handed: T x B = N
    # outward: the normal is the radial direction (cylinder: of the axis; sphere: of the center)
    radial = s.vertices.copy()
    if kind == "cylinder":
        radial[:, 2] = 0.0
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    assert np.allclose(n, radial, atol=1e-12)


@pytest.mark.parametrize("kind,segments", SHAPES)
def test_tangent_follows_dp_du_and_faces_wind_outward(kind, segments):
    # T is dP/da normalized: compare with a finite difference along each row
    s = make_surface(kind, segments=segments)
    n_a = segments[0]
    p = s.vertices.reshape(-1, n_a + 1, 3)
    fd = p[:, 1:] - p[:, :-1]
    mid_t = s.tangents.reshape(-1, n_a + 1, 3)[:, :-1] + s.tangents.reshape(-1, n_a + 1, 3)[:, 1:]
    rows = np.linalg.norm(fd, axis=-1) > 1e-9  # not the poles
    cos = np.sum(fd * mid_t, axis=-1)[rows] / (
        np.linalg.norm(fd, axis=-1)[rows] * np.linalg.norm(mid_t, axis=-1)[rows])
    assert cos.min() > 1 - 1e-9
    # every face: geometric normal points outward (along the vertex normals), none degenerate
    v = s.vertices[s.faces]
    g = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    assert np.linalg.norm(g, axis=1).min() > 1e-9
    assert (np.sum(g * s.normals[s.faces].sum(axis=1), axis=1) > 0).all()


@pytest.mark.parametrize("kind,segments", SHAPES)
def test_uvs_cover_the_tiled_square_and_the_seam_is_at_phi_0(kind, segments):
    tiling = (3.0, 2.0)
    s = make_surface(kind, segments=segments, tiling=tiling)
    assert s.uv.min(axis=0).tolist() == [0.0, 0.0]
    assert s.uv.max(axis=0).tolist() == list(tiling)
    # the seam: u = 0 and u = tile_u are the same points, on the half-plane y = 0, x > 0
    first = s.vertices[s.uv[:, 0] == 0.0]
    last = s.vertices[s.uv[:, 0] == tiling[0]]
    assert np.array_equal(first, last)
    ring = first[np.hypot(first[:, 0], first[:, 1]) > 1e-9]
    assert (ring[:, 1] == 0.0).all() and (ring[:, 0] > 0.0).all()
    # a quarter turn (u = tile_u / 4) lies on +y: phi increases counter-clockwise about +z
    q = s.vertices[np.isclose(s.uv[:, 0], tiling[0] / 4)]
    q = q[np.hypot(q[:, 0], q[:, 1]) > 1e-9]
    assert np.allclose(q[:, 0], 0.0, atol=1e-12) and (q[:, 1] > 0).all()
    # v = 0 is the bottom (z = min), v = tile_v the top
    assert np.allclose(s.vertices[s.uv[:, 1] == 0.0][:, 2], s.vertices[:, 2].min())
    assert np.allclose(s.vertices[s.uv[:, 1] == tiling[1]][:, 2], s.vertices[:, 2].max())


def test_texel_size_cylinder_constant_sphere_shrinks_with_cos_latitude():
    # cylinder R = 1, height 2 pi: with a 64 x 32 map and tiling (2, 1), one texel is
    # 2 pi / (2 * 64) along u and 2 pi / 32 along v, everywhere
    cyl = make_surface("cylinder", radius=1.0, segments=(16, 4), tiling=(2.0, 1.0),
                       height=2 * math.pi)
    ts = cyl.texel_size((32, 64))
    assert np.allclose(ts[:, 0], 2 * math.pi / 128) and np.allclose(ts[:, 1], 2 * math.pi / 32)
    assert cyl.depth_unit == pytest.approx(2 * math.pi)
    # sphere: along u 2 pi R cos(theta) / W (0 at the poles), along v pi R / H
    sph = make_surface("sphere", radius=2.0, segments=(16, 8))
    theta = math.pi * (sph.params[:, 1] - 0.5)
    ts = sph.texel_size((32, 64))
    assert np.allclose(ts[:, 0], 2 * math.pi * 2.0 * np.cos(theta) / 64, atol=1e-12)
    assert np.allclose(ts[:, 1], math.pi * 2.0 / 32)
    assert sph.depth_unit == pytest.approx(2 * math.pi)
    # the default cylinder height makes square texels for a square map: 2 pi R tile_v / tile_u
    assert make_surface("cylinder", radius=1.0, tiling=(2.0, 1.0)).height == pytest.approx(math.pi)


def test_bad_parameters_are_refused():
    with pytest.raises(ValueError):
        make_surface("torus")
    with pytest.raises(ValueError):
        make_surface("sphere", segments=(2, 8))
    with pytest.raises(ValueError):
        make_surface("cylinder", radius=0.0)
    with pytest.raises(ValueError):
        make_surface("cylinder", tiling=(0.0, 1.0))


# -- the truth of a curved surface ---------------------------------------------------------


def test_cylinder_with_a_flat_map_the_truth_mesh_is_the_undisplaced_cylinder():
    # D = 0 everywhere: p - n * 0 * K = p, so pymeshlab must hand back the cylinder itself
    # (float32), with its faces, its UVs and (up to the mesh's own normals) its normals
    s = make_surface("cylinder", radius=1.0, segments=(32, 8), tiling=(2.0, 1.0))
    mesh = displace_surface(s, np.zeros((16, 16), np.float32), depth_scale=0.1)
    assert np.array_equal(mesh.vertices, s.vertices.astype(np.float32))
    assert np.array_equal(mesh.faces, s.faces.astype(np.uint32))
    assert np.array_equal(mesh.uv, s.uv.astype(np.float32))
    assert np.abs(mesh.normals - s.normals).max() < 1e-6  # exact: every face is a radial strip


def test_constant_depth_moves_every_vertex_inward_by_depth_scale_times_depth_unit():
    # D = 1: a shell of thickness ds * depth_unit, so radius R - ds * depth_unit everywhere
    # (the cylinder keeps its z; the sphere scales about its center)
    for kind, ds in (("cylinder", 0.05), ("sphere", 0.05)):
        s = make_surface(kind, radius=1.0, segments=(24, 12))
        mesh = displace_surface(s, np.ones((8, 8), np.float32), depth_scale=ds)
        p = mesh.vertices.astype(np.float64)
        r = np.hypot(p[:, 0], p[:, 1]) if kind == "cylinder" else np.linalg.norm(p, axis=1)
        assert np.allclose(r, 1.0 - ds * s.depth_unit, atol=1e-6), kind
        # the displacement is along the surface normal: p - p0 is parallel to -n
        dp = p - s.vertices
        assert np.allclose(dp, -ds * s.depth_unit * s.normals, atol=1e-6), kind


def test_the_map_is_sampled_at_the_tile_local_uv():
    # a map whose depth is u (bilinear on texel centers, so exactly u between the first
    # and last texel centers): with tiling 2, the vertex at u = 1.5 (tile-local 0.5) is
    # moved by 0.5 * K, the one at u = 0.75 by 0.75 * K, and the one at u = 1 (the end of
    # tile 0 -> local 1) by the edge value, the last texel's (w - 0.5) / w
    w = 8
    depth = np.tile((np.arange(w) + 0.5) / w, (2, 1)).astype(np.float32)
    s = make_surface("cylinder", radius=1.0, segments=(8, 2), tiling=(2.0, 1.0))
    mesh = displace_surface(s, depth, depth_scale=0.01)
    k = 0.01 * s.depth_unit
    r = np.hypot(mesh.vertices[:, 0], mesh.vertices[:, 1]).astype(np.float64)
    moved = (1.0 - r) / k
    assert np.allclose(moved[np.isclose(s.uv[:, 0], 1.5)], 0.5, atol=1e-5)
    assert np.allclose(moved[np.isclose(s.uv[:, 0], 0.75)], 0.75, atol=1e-5)
    assert np.allclose(moved[np.isclose(s.uv[:, 0], 1.0)], (w - 0.5) / w, atol=1e-5)
    assert np.allclose(tile_local(np.array([0.0, 0.25, 1.0, 1.5, 2.0])),
                       [0.0, 0.25, 1.0, 0.5, 1.0])


def _disc_radius_px(coverage: np.ndarray) -> float:
    """The radius of a covered disc from its area: count = pi r^2 (pixel centers)."""
    return math.sqrt(coverage.sum() / math.pi)


def test_displaced_sphere_outline_shrinks_by_the_expected_number_of_pixels():
    # A sphere of radius r seen from distance L (eye to center) has a silhouette cone of
    # half-angle asin(r / L); on a film of H pixels with vertical fov f it is a disc of
    # radius tan(asin(r / L)) / tan(f / 2) * H / 2 pixels. The truth of a constant map
    # D = 1 is the sphere of radius R - ds * depth_unit (depth_unit = pi R), so its outline
    # is that disc for the smaller r. R = 1, L = 4, f = 40 deg, H = 64, ds = 0.05: 22.7 px
    # for the smooth sphere, 18.9 px displaced, 3.8 px inward all around. The mesh is
    # inscribed in the sphere (96 x 48 quads: 1 - cos(pi / 96) = 5e-4 of R, 0.01 px), and the
    # area estimate of a disc's radius is good to a few hundredths of a pixel at this size.
    from study.core.camera import Camera
    from study.core.truth import TruthOptions, render_truth

    cam = Camera(eye=(4.0, 0.0, 0.0), target=(0.0, 0.0, 0.0), up=(0.0, 0.0, 1.0),
                 fov_y_deg=40.0, width=64, height=64)
    s = make_surface("sphere", radius=1.0, segments=(96, 48))
    ds = 0.05

    def expected_px(r: float) -> float:
        return math.tan(math.asin(r / 4.0)) / math.tan(math.radians(20.0)) * 32.0

    radii = {}
    for name, d in (("smooth", 0.0), ("displaced", 1.0)):
        depth = np.full((8, 8), d, np.float32)
        mesh = displace_surface(s, depth, ds)
        truth = render_truth(depth, cam, None, TruthOptions(ds, mesh=mesh, radiance=False))
        radii[name] = _disc_radius_px(truth.buffers["coverage"])
    r_disp = 1.0 - ds * s.depth_unit
    assert radii["smooth"] == pytest.approx(expected_px(1.0), abs=0.15)
    assert radii["displaced"] == pytest.approx(expected_px(r_disp), abs=0.15)
    shrink = radii["smooth"] - radii["displaced"]
    assert shrink == pytest.approx(expected_px(1.0) - expected_px(r_disp), abs=0.2)
    assert shrink > 3.5
