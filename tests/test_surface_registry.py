"""A new surface is one file: a module that defines a :class:`study.core.surfaces.Parametric`
subclass with a ``kind`` registers it, and scene loading, its key checks, its tessellation,
its frame and its truth mesh all come from that one file (docs/architecture.md).

The torus below is written to a temporary folder (the package's own folder is the
registry of the built-in kinds; a test does not write into the source tree) and imported
from there, which runs the same registration a module in ``study/core/surfaces/`` does.
"""

from __future__ import annotations

import importlib.util
import math
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from study.core import surfaces
from study.core.scene import SceneError, load_scene

TORUS = '''
"""A torus about +z: tube radius r (``radius``), center-line radius R (``major``).
phi = 2 pi a around +z, theta = 2 pi b around the tube (0 at the outer equator):
P = ((R + r cos theta) cos phi, (R + r cos theta) sin phi, r sin theta)."""
import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from study.core.schema import Field, SceneError, fmt_value
from study.core.surfaces.base import Parametric, grid_faces


@dataclass(frozen=True)
class Torus(Parametric):
    major: float = 2.0

    kind = "torus"
    min_segments: ClassVar[tuple[int, int]] = (3, 3)
    keys: ClassVar[dict] = {**Parametric.keys,
                            "major": Field("float", 2.0, lo=0.0, lo_open=True, hi=1e4)}

    @classmethod
    def from_table(cls, values, raw, where):
        torus = super().from_table(values, raw, where)
        if torus.major <= torus.radius:
            raise SceneError(f"{where}: surface.major = {fmt_value(raw.get('major', 2.0))}: "
                             f"expected more than radius ({torus.radius:g}; the tube would "
                             "cross itself)")
        return torus

    def view_size(self, patch_size):
        return 2.0 * (self.major + self.radius)

    def grid(self, aa, bb, cp, sp, n_a, n_b):
        r, big = self.radius, self.major
        theta = 2.0 * math.pi * bb
        ct, st = np.cos(theta), np.sin(theta)
        ct[bb == 1.0], st[bb == 1.0] = 1.0, 0.0  # the b seam's copies are identical
        ring = big + r * ct
        return {"vertices": np.stack([ring * cp, ring * sp, r * st], axis=1),
                "bitangents": np.stack([-st * cp, -st * sp, ct], axis=1),
                "da": 2.0 * math.pi * ring, "db": np.full(aa.size, 2.0 * math.pi * r),
                "faces": grid_faces(n_a, n_b, False, False),
                "curvature": np.stack([ct / ring, np.full(aa.size, 1.0 / r)], axis=1),
                "height": 2.0 * r}

    def frame(self, tess, a, b):
        phi, theta = 2.0 * math.pi * a, 2.0 * math.pi * b
        ct = np.cos(theta)
        normal = np.stack([ct * np.cos(phi), ct * np.sin(phi), np.sin(theta)], axis=-1)
        return (normal, 2.0 * math.pi * (self.major + self.radius * ct),
                np.full(a.shape, 2.0 * math.pi * self.radius))

    def inward(self, c):
        # n = (p - R (x, y, 0) / rho) / r; c is K / r
        big = repr(self.major)
        rho = "sqrt(x*x+y*y)"
        return (f"x-(x-{big}*x/{rho})*q*{c}", f"y-(y-{big}*y/{rho})*q*{c}", f"z-z*q*{c}")
'''

SCENE = """\
depth_scale = 0.08
[heightfield]
generator = "sine"
resolution = 16
[[views]]
name = "v"
elevation = 30
distance = 2
[exercises]
shadows = false
[surface]
"""


def scene_file(tmp_path: Path, surface: str, name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(SCENE + textwrap.dedent(surface))
    return p


@pytest.fixture
def torus(tmp_path: Path):
    """The torus module, imported from a file of its own; unregistered afterwards."""
    path = tmp_path / "torus.py"
    path.write_text(TORUS)
    spec = importlib.util.spec_from_file_location("pom_test_torus", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    try:
        spec.loader.exec_module(module)
        yield module.Torus
    finally:
        surfaces.unregister("torus")
        sys.modules.pop(spec.name, None)


def test_an_unknown_kind_is_refused_naming_the_known_kinds(tmp_path: Path) -> None:
    path = scene_file(tmp_path, 'kind = "torus"\n')
    with pytest.raises(SceneError) as err:
        load_scene(path)
    msg = str(err.value)
    for frag in (str(path), 'surface.kind = "torus"', "'patch', 'cylinder', 'sphere'"):
        assert frag in msg, msg


def test_a_new_surface_is_one_file(tmp_path: Path, torus) -> None:
    assert surfaces.known_kinds() == ("patch", "cylinder", "sphere", "torus")
    scene = load_scene(scene_file(tmp_path, 'kind = "torus"\nradius = 0.5\nmajor = 2\n'))
    assert type(scene.surface) is torus and scene.surface.major == 2.0
    # distance 2 counts bounding-sphere diameters, 2 (R + r) = 5: the eye is 10 away
    eye = np.asarray(scene.views[0].camera(scene.view_size).eye)
    assert np.linalg.norm(eye) == pytest.approx(10.0)

    tess = scene.surface.tessellate((16, 16))  # two quads per texel: 32 x 32
    assert tess.kind == "torus" and tess.faces.shape == (2 * 32 * 32, 3)
    # the frame the base class builds from the file's grid: N = T x B is the tube's
    # outward normal, (P - R (cos phi, sin phi, 0)) / r
    phi = 2.0 * math.pi * tess.params[:, 0]
    center = 2.0 * np.stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)], axis=1)
    np.testing.assert_allclose(tess.normals, (tess.vertices - center) / 0.5, atol=1e-12)
    normal, _ = surfaces.frame_at(tess, tess.uv)
    np.testing.assert_allclose(normal, tess.normals, atol=1e-12)

    # the truth mesh: a constant depth of 1 moves every vertex inward by depth_scale *
    # depth_unit (depth unit 2 pi r: |dP/db| / tile_v), so the tube's radius shrinks by it
    depth = np.ones((16, 16), np.float32)
    mesh = surfaces.displace_surface(tess, depth, 0.05)
    assert tess.depth_unit == pytest.approx(2.0 * math.pi * 0.5)
    moved = mesh.vertices.astype(np.float64)
    ring = np.hypot(moved[:, 0], moved[:, 1]) - 2.0
    tube = np.hypot(ring, moved[:, 2])
    np.testing.assert_allclose(tube, 0.5 - 0.05 * tess.depth_unit, atol=1e-5)


def test_a_new_surfaces_keys_and_rules_are_checked(tmp_path: Path, torus) -> None:
    cases = [
        ('kind = "torus"\nradius = 0.5\nmajor = 0.4\n', ["surface.major = 0.4",
                                                         "more than radius"]),
        ('kind = "torus"\nmajr = 3\n', ["unknown key 'majr'", "did you mean 'major'"]),
        ('kind = "torus"\nsegments = [8, 2]\n', ["at least [3, 3] for a torus"]),
        ('kind = "sphere"\nmajor = 3\n', ["surface.major = 3", "only a torus has a major"]),
        ('major = 3\n', ["a patch takes no surface parameters", 'kind = "torus" to use it']),
    ]
    for i, (table, fragments) in enumerate(cases):
        path = scene_file(tmp_path, table, f"bad{i}.toml")
        with pytest.raises(SceneError) as err:
            load_scene(path)
        msg = str(err.value)
        assert str(path) in msg, msg
        for frag in fragments:
            assert frag in msg, f"{frag!r} not in {msg!r}"


def test_a_kind_is_registered_once(torus) -> None:
    with pytest.raises(ValueError, match="'torus': defined twice"):
        type("Again", (torus,), {"kind": "torus", "__module__": "elsewhere"})


def test_a_new_surface_renders_and_is_traced_through_drive(tmp_path: Path, torus) -> None:
    # the file gives no renderer code: Parametric's render_surface entry draws it and the
    # truth traces its displaced tessellation; both must cover the same torus, seen from
    # 60 deg above its plane (the hole in the middle shows: some pixels are not covered);
    # only outline pixels may differ
    from study.core import drive
    from study.core.cache import Cache

    path = scene_file(tmp_path, 'kind = "torus"\nradius = 0.5\nmajor = 1.5\n'
                      'segments = [48, 16]\n')
    # a thin shell (depth_scale * 2 pi r = 0.016), so the outlines nearly agree
    path.write_text(path.read_text().replace("depth_scale = 0.08", "depth_scale = 0.005"))
    scene = load_scene(path)
    view = scene.views[0].__class__("top", elevation=60.0, distance=1.2, width=32, height=32)
    setting = drive.Setting(scene, view, None, truth_spp=1)
    cache = Cache(tmp_path / "cache")
    bufs, _ = drive.render_pom(setting, "pom", {"steps": 16}, cache)
    truth = drive.truth_of(setting, cache).buffers
    gl, gt = bufs["coverage"].astype(bool), truth["coverage"].astype(bool)
    assert 100 < gt.sum() < gt.size, gt.sum()
    assert (gl & gt).sum() / (gl | gt).sum() > 0.97  # measured 0.99 (7 of 670 px differ)
    m = drive.score(setting, drive.truth_of(setting, cache), bufs, cache)
    assert m["uv_err_world_mean"] is not None


def test_a_surface_says_what_each_decision_is(torus) -> None:
    # the study asks a surface what it decides (docs/architecture.md), never its kind: a
    # Parametric subclass inherits the curved answers, and a kind that leaves one unset is
    # refused when it is defined, naming what to set
    assert {name: getattr(torus, name) for name in surfaces.DECISIONS} == {
        "has_volume": False, "measures_floor": False, "takes_view_grid": False,
        "sweep_only": True, "curved_lists": True, "scored_by_view_angle": True,
        "periodic_u": True}
    patch = surfaces.surface_class("patch")
    assert not patch.sweep_only and patch.has_volume and patch.measures_floor
    assert patch().gl_upload((16, 16), 1) == (0, "")
    with pytest.raises(ValueError, match="'odd': set has_volume, measures_floor"):
        type("Odd", (patch,), {"kind": "odd", "__module__": "elsewhere",
                               "has_volume": None, "measures_floor": None})
    assert "odd" not in surfaces.known_kinds()
