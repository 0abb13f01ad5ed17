"""One camera model: GL matrices, Mitsuba's sensor and numpy rays see the same pixels."""

from __future__ import annotations

import math

import numpy as np
import pytest

from study.core.camera import Camera
from study.core.variant import mitsuba

# A large triangle, deliberately not aligned with anything, so that no edge passes exactly
# through a pixel center (which would make the answer depend on tie-breaking rules).
TRIANGLE = np.array(
    [[-0.83, -0.61, 0.013], [0.91, -0.37, -0.021], [-0.12, 0.88, 0.007]], dtype=np.float64
)
CAMERAS = [
    Camera.from_orbit(52.0, 33.0, 2.1, 41.0, 160, 96),  # non-square, oblique
    Camera.from_orbit(90.0, 17.0, 1.7, 55.0, 97, 131),  # straight down, odd sizes
    Camera.from_orbit(14.0, 201.0, 2.6, 35.0, 128, 72),  # grazing, from the other side
]


_KEEP: list = []


def gl_coverage(cam: Camera) -> np.ndarray:
    """Rasterize TRIANGLE with GL using the camera's matrices; (H, W) bool, row 0 top."""
    from pom_gl import get_context

    ctx = get_context()
    assert ctx.error == "GL_NO_ERROR"
    prog = ctx.program(
        vertex_shader="#version 450\nin vec3 p; uniform mat4 mvp;"
        "void main(){ gl_Position = mvp * vec4(p, 1.0); }",
        fragment_shader="#version 450\nout float c; void main(){ c = 1.0; }",
    )
    near, far = cam.near_far((0.0, 0.0, 0.0), 1.5)
    mvp = cam.projection_matrix(near, far) @ cam.view_matrix()
    prog["mvp"].write(mvp.T.astype("f4").tobytes())  # GL reads column-major
    vbo = ctx.buffer(TRIANGLE.astype("f4").tobytes())
    vao = ctx.vertex_array(prog, [(vbo, "3f", "p")])
    fbo = ctx.framebuffer(color_attachments=[ctx.texture((cam.width, cam.height), 1, dtype="f4")])
    fbo.use()
    ctx.disable(ctx.CULL_FACE)
    fbo.clear(0.0)
    vao.render()
    data = np.frombuffer(fbo.read(components=1, dtype="f4"), dtype="f4")
    img = data.reshape(cam.height, cam.width)[::-1]  # GL row 0 is the bottom: flip once
    # The framebuffer stays alive: moderngl restores the last bound framebuffer when it
    # creates the next one, and a released one there is GL_INVALID_OPERATION.
    _KEEP.append(fbo)
    for obj in (vao, vbo, prog):
        obj.release()
    assert ctx.error == "GL_NO_ERROR"
    return img > 0.5


def mitsuba_scene(mi):
    mesh = mi.Mesh("tri", vertex_count=3, face_count=1)
    params = mi.traverse(mesh)
    params["vertex_positions"] = mi.Float(TRIANGLE.astype(np.float32).ravel())
    params["faces"] = mi.UInt32(np.array([0, 1, 2], dtype=np.uint32))
    params.update()
    return mi.load_dict({"type": "scene", "tri": mesh})


def mitsuba_sensor_coverage(cam: Camera) -> np.ndarray:
    """Cast one ray per pixel center through Mitsuba's own perspective sensor."""
    mi = mitsuba()
    scene = mitsuba_scene(mi)
    sensor = mi.load_dict(cam.mitsuba_sensor(mi))
    idx = np.arange(cam.width * cam.height)
    pos_x = ((idx % cam.width) + 0.5) / cam.width
    pos_y = ((idx // cam.width) + 0.5) / cam.height
    hits = np.zeros(idx.size, dtype=bool)
    if mi.variant().startswith("scalar"):
        for k in range(idx.size):
            ray, _ = sensor.sample_ray(0.0, 0.5, mi.Point2f(pos_x[k], pos_y[k]), mi.Point2f(0.5))
            hits[k] = bool(scene.ray_test(ray))
    else:
        pos = mi.Point2f(mi.Float(pos_x.astype(np.float32)), mi.Float(pos_y.astype(np.float32)))
        ray, _ = sensor.sample_ray(mi.Float(0.0), mi.Float(0.5), pos, mi.Point2f(0.5, 0.5))
        hits = np.asarray(scene.ray_test(ray), dtype=bool)
    return hits.reshape(cam.height, cam.width)


def numpy_ray_coverage(cam: Camera) -> np.ndarray:
    """Moller-Trumbore against the camera's own numpy primary rays."""
    o, d = cam.primary_rays()
    v0, v1, v2 = TRIANGLE
    e1, e2 = v1 - v0, v2 - v0
    p = np.cross(d, e2)
    det = p @ e1
    s = o - v0
    u = np.einsum("hwc,hwc->hw", s, p) / det
    q = np.cross(s, e1)
    v = np.einsum("hwc,hwc->hw", d, q) / det
    t = (q @ e2) / det
    return (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)


@pytest.mark.parametrize("cam", CAMERAS, ids=["oblique_160x96", "top_97x131", "grazing_128x72"])
def test_gl_and_mitsuba_cover_the_same_pixels(cam: Camera) -> None:
    gl = gl_coverage(cam)
    mi_cov = mitsuba_sensor_coverage(cam)
    rays = numpy_ray_coverage(cam)
    assert 0.05 < gl.mean() < 0.95, "the triangle must cover part of the image"
    assert int((gl != mi_cov).sum()) == 0
    assert int((gl != rays).sum()) == 0


def test_orbit_geometry() -> None:
    # elevation 30, azimuth 0, distance 2: the eye sits on +x at height 2*sin(30) = 1
    cam = Camera.from_orbit(30.0, 0.0, 2.0, 40.0, 64, 64)
    assert np.allclose(cam.eye, (2 * math.cos(math.radians(30)), 0.0, 1.0))
    right, up, forward = cam.basis()
    assert np.allclose([right @ up, up @ forward, right @ forward], 0.0, atol=1e-12)
    assert up[2] > 0  # image-up has a positive z component: the patch is upright
    # straight down, the orbit stays defined and continuous in azimuth
    top = Camera.from_orbit(90.0, 0.0, 2.0, 40.0, 64, 64)
    assert np.allclose(top.basis()[2], (0.0, 0.0, -1.0))
    # the view matrix sends the eye to the origin and the target onto -z
    vm = cam.view_matrix()
    assert np.allclose(vm @ np.array([*cam.eye, 1.0]), [0, 0, 0, 1])
    tgt = vm @ np.array([0.0, 0.0, 0.0, 1.0])
    assert np.allclose(tgt[:2], 0.0) and tgt[2] == pytest.approx(-2.0)


def test_center_ray_points_at_target() -> None:
    # With an odd film the middle pixel center lies exactly on the optical axis.
    cam = Camera.from_orbit(40.0, 70.0, 3.0, 50.0, 33, 21)
    _, d = cam.primary_rays()
    assert np.allclose(d[10, 16], cam.basis()[2], atol=1e-12)
    # row 0 is the top of the image: its rays point more "up" than the bottom row's
    up = cam.basis()[1]
    assert d[0, 16] @ up > 0 > d[-1, 16] @ up


@pytest.mark.parametrize("elevation", [90.0, 30.0, 3.0])
def test_patch_matrices_keep_the_height_volume_inside_the_clip_planes(elevation) -> None:
    # Every corner of the height volume (x, y = +-S/2, z = 0 or -depth_scale * S) must land
    # strictly between the near and far planes, or GL would clip relief that the truth sees.
    s, ds = 2.0, 0.3
    cam = Camera.from_orbit(elevation, 40.0, 1.5, 45.0, 64, 48, patch_size=s)
    view, proj = cam.patch_matrices(ds, s)
    corners = np.array([[x, y, z, 1.0] for x in (-s / 2, s / 2) for y in (-s / 2, s / 2)
                        for z in (0.0, -ds * s)])
    clip = corners @ (proj @ view).T
    ndc_z = clip[:, 2] / clip[:, 3]
    assert np.all(clip[:, 3] > 0) and np.all(np.abs(ndc_z) < 1.0)


@pytest.mark.parametrize("elevation", [90.0, 30.0, 3.0])
@pytest.mark.parametrize("patch_size", [1e-3, 1e4])
def test_a_camera_close_to_the_patch_keeps_all_it_sees_beyond_the_near_plane(
        elevation, patch_size) -> None:
    # An eye 1e-5 patch sizes above the patch center (inside the volume's bounding sphere):
    # every point of the volume that a pixel-center ray can reach lies at z <= 0, so at
    # least the eye's height from it, and its eye-space depth is at least that times the
    # cosine of the ray's angle to the view axis. The near plane must lie in front of all of
    # them (the old floor, far * 1e-4, cut all of such a view), at any world scale.
    ds = 0.1
    cam = Camera.from_orbit(elevation, 40.0, 1e-5, 40.0, 48, 32, patch_size=patch_size)
    _, proj = cam.patch_matrices(ds, patch_size)
    near = proj[2, 3] / (proj[2, 2] - 1.0)  # from m22 = (f + n) / (n - f), m23 = 2 f n / (n - f)
    o, d = cam.primary_rays()
    down = d[..., 2] < 0
    t_plane = -o[..., 2][down] / d[..., 2][down]  # the nearest any volume point can be
    depth = t_plane * (d[down] @ cam.basis()[2])
    assert down.any() and 0 < near < depth.min()
    assert near > 0.1 * depth.min()  # and not needlessly small (depth-buffer precision)
