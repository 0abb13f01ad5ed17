"""The one camera model of pom-study.

A :class:`Camera` is a pinhole: eye, target, up, vertical field of view and a film of
``width x height`` pixels. Primary rays go through pixel centers; every image it describes
has row 0 at the **top**. From it come

* the OpenGL matrices (:meth:`Camera.view_matrix`, :meth:`Camera.projection_matrix`),
  right-handed, camera looking down -z, clip z in [-1, 1];
* Mitsuba's ``perspective`` sensor (:meth:`Camera.mitsuba_sensor`, ``fov_axis = "y"``,
  ``to_world`` from look-at, box filter);
* the primary rays themselves in numpy (:meth:`Camera.primary_rays`), used by the truth, so
  distances are measured from the eye, not from a near plane.

Scene views are given as elevation (degrees above the patch plane, 90 = straight down),
azimuth (degrees about +z, 0 = looking from +x), distance (in patch sizes) and fov:
:meth:`Camera.from_orbit` turns those into a camera aimed at the patch center.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def _normalize(v: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(v))
    if n == 0.0 or not math.isfinite(n):
        raise ValueError(f"cannot normalize vector {v!r}")
    return v / n


def direction_from_angles(elevation_deg: float, azimuth_deg: float) -> np.ndarray:
    """Unit vector at ``elevation`` above the z = 0 plane and ``azimuth`` about +z.

    (3,) float64. Used for the eye offset of a view and for the direction toward a light.
    """
    el = math.radians(elevation_deg)
    az = math.radians(azimuth_deg)
    return np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])


@dataclass(frozen=True)
class Camera:
    """A pinhole camera. Positions in world units, ``fov_y_deg`` the full vertical angle."""

    eye: tuple[float, float, float]
    target: tuple[float, float, float]
    up: tuple[float, float, float]
    fov_y_deg: float
    width: int
    height: int

    def __post_init__(self) -> None:
        if not (0.0 < self.fov_y_deg < 180.0):
            raise ValueError(f"fov_y_deg must be in (0, 180), got {self.fov_y_deg}")
        if self.width < 1 or self.height < 1:
            raise ValueError(f"film must be at least 1x1 pixels, got {self.width}x{self.height}")
        fwd = np.subtract(self.target, self.eye)
        if np.linalg.norm(fwd) == 0.0:
            raise ValueError("eye and target coincide")
        if np.linalg.norm(np.cross(fwd, self.up)) < 1e-12 * np.linalg.norm(fwd):
            raise ValueError(f"up {self.up} is parallel to the view direction")

    @classmethod
    def from_orbit(
        cls,
        elevation_deg: float,
        azimuth_deg: float,
        distance: float,
        fov_y_deg: float,
        width: int,
        height: int,
        patch_size: float = 1.0,
        target: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> Camera:
        """A camera on a sphere around ``target``; ``distance`` in patch sizes.

        Up is the direction of increasing elevation (the projection of +z onto the image
        plane), which stays defined straight overhead: at elevation 90 image-up points away
        from the azimuth, so the orbit is continuous through the pole.
        """
        offset = direction_from_angles(elevation_deg, azimuth_deg) * distance * patch_size
        eye = np.asarray(target, dtype=np.float64) + offset
        el = math.radians(elevation_deg)
        az = math.radians(azimuth_deg)
        up = (-math.sin(el) * math.cos(az), -math.sin(el) * math.sin(az), math.cos(el))
        return cls(
            eye=tuple(float(c) for c in eye),
            target=tuple(float(c) for c in target),
            up=tuple(float(c) for c in up),
            fov_y_deg=float(fov_y_deg),
            width=int(width),
            height=int(height),
        )

    # -- frame -------------------------------------------------------------------------

    @property
    def aspect(self) -> float:
        return self.width / self.height

    def basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(right, up, forward) orthonormal world vectors, each (3,) float64."""
        forward = _normalize(np.subtract(self.target, self.eye).astype(np.float64))
        right = _normalize(np.cross(forward, self.up))
        up = np.cross(right, forward)
        return right, up, forward

    # -- OpenGL ------------------------------------------------------------------------

    def view_matrix(self) -> np.ndarray:
        """World to eye space, (4, 4) float64, column vectors (``M @ p``)."""
        right, up, forward = self.basis()
        eye = np.asarray(self.eye, dtype=np.float64)
        m = np.eye(4)
        m[0, :3], m[1, :3], m[2, :3] = right, up, -forward
        m[:3, 3] = -m[:3, :3] @ eye
        return m

    def projection_matrix(self, near: float, far: float) -> np.ndarray:
        """OpenGL perspective projection, (4, 4) float64, clip z in [-1, 1]."""
        if not (0.0 < near < far):
            raise ValueError(f"need 0 < near < far, got near={near}, far={far}")
        f = 1.0 / math.tan(math.radians(self.fov_y_deg) / 2.0)
        m = np.zeros((4, 4))
        m[0, 0] = f / self.aspect
        m[1, 1] = f
        m[2, 2] = (far + near) / (near - far)
        m[2, 3] = 2.0 * far * near / (near - far)
        m[3, 2] = -1.0
        return m

    def near_far(
        self,
        center: tuple[float, float, float],
        radius: float,
        box: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None,
    ) -> tuple[float, float]:
        """Clip planes that enclose a bounding sphere (``center``, ``radius``, world units).

        ``near`` is the sphere's near side. Where the eye is near or inside the sphere, it
        is :meth:`depth_floor` of ``box`` (the (lo, hi) corners of a box that holds all the
        geometry), so a camera close to the surface keeps everything it sees in front of
        the near plane at any world scale; without a box (or with the eye inside it) it is
        ``far * 1e-4``. Both are relative to the scene, never an absolute length.
        """
        dist = float(np.linalg.norm(np.subtract(center, self.eye)))
        far = dist + radius * 1.05
        floor = 0.0 if box is None else self.depth_floor(*box)
        near = max(dist - radius * 1.05, floor if floor > 0.0 else far * 1e-4)
        return near, far

    def depth_floor(self, lo: tuple[float, float, float], hi: tuple[float, float, float]
                    ) -> float:
        """A lower bound on the eye-space depth (distance along the view axis) of every
        point of the box [lo, hi] inside the view frustum, world units: the eye's distance
        to the box times the cosine of the frustum's half-diagonal angle, halved for margin.
        0 when the eye is inside the box."""
        eye = np.asarray(self.eye, dtype=np.float64)
        gap = np.maximum(np.maximum(np.subtract(lo, eye), np.subtract(eye, hi)), 0.0)
        tan_half = math.tan(math.radians(self.fov_y_deg) / 2.0)
        cos_diag = 1.0 / math.sqrt(1.0 + tan_half**2 * (1.0 + self.aspect**2))
        return 0.5 * float(np.linalg.norm(gap)) * cos_diag

    def patch_matrices(self, depth_scale: float, patch_size: float = 1.0
                       ) -> tuple[np.ndarray, np.ndarray]:
        """(view, projection) for drawing the patch: clip planes around the bounding sphere of
        its height volume (x, y in [-S/2, S/2], z in [-depth_scale * S, 0]); a camera close
        to the patch gets its near plane from the volume's box (:meth:`near_far`). S is the
        patch's long side, so the box holds the patch of a non-square map too."""
        half = 0.5 * patch_size
        radius = patch_size * math.sqrt(0.5 + depth_scale**2)
        box = ((-half, -half, -depth_scale * patch_size), (half, half, 0.0))
        near, far = self.near_far((0.0, 0.0, -0.5 * depth_scale * patch_size), radius, box)
        return self.view_matrix(), self.projection_matrix(near, far)

    def scaled(self, factor: float) -> Camera:
        """The same view of a world scaled by ``factor`` (eye and target times it)."""
        return Camera(
            eye=tuple(float(c) * factor for c in self.eye),
            target=tuple(float(c) * factor for c in self.target),
            up=self.up, fov_y_deg=self.fov_y_deg, width=self.width, height=self.height,
        )

    # -- rays --------------------------------------------------------------------------

    def primary_rays(self) -> tuple[np.ndarray, np.ndarray]:
        """Rays through pixel centers: origins (H, W, 3) and unit directions (H, W, 3).

        float64, row 0 at the top of the image, column 0 at the left.
        """
        right, up, forward = self.basis()
        tan_half = math.tan(math.radians(self.fov_y_deg) / 2.0)
        cols = (np.arange(self.width) + 0.5) / self.width * 2.0 - 1.0
        rows = 1.0 - (np.arange(self.height) + 0.5) / self.height * 2.0
        x = cols[None, :, None] * tan_half * self.aspect
        y = rows[:, None, None] * tan_half
        d = forward[None, None, :] + x * right[None, None, :] + y * up[None, None, :]
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        o = np.broadcast_to(np.asarray(self.eye, dtype=np.float64), d.shape).copy()
        return o, d

    # -- Mitsuba -----------------------------------------------------------------------

    def mitsuba_sensor(self, mi, spp: int = 1, seed: int = 0,
                       clip: tuple[float, float] | None = None) -> dict:
        """Mitsuba ``perspective`` sensor dict (``fov_axis = "y"``, box filter).

        ``mi`` is the mitsuba module with a variant set (see :mod:`study.core.variant`).
        ``clip``: (near, far) clip distances in world units (:meth:`near_far`); by default
        1e-4 and 1e4 times the eye's distance to the target (relative, as everything here).
        """
        dist = float(np.linalg.norm(np.subtract(self.target, self.eye)))
        near, far = clip if clip is not None else (1e-4 * dist, 1e4 * dist)
        return {
            "type": "perspective",
            "fov_axis": "y",
            "fov": float(self.fov_y_deg),
            "near_clip": float(near),
            "far_clip": float(far),
            "to_world": mi.ScalarTransform4f().look_at(
                origin=list(self.eye), target=list(self.target), up=list(self.up)
            ),
            "sampler": {"type": "independent", "sample_count": int(spp), "seed": int(seed)},
            "film": {
                "type": "hdrfilm",
                "width": int(self.width),
                "height": int(self.height),
                "rfilter": {"type": "box"},
                "pixel_format": "rgb",
            },
        }

    def to_json(self) -> dict:
        """The sidecar's camera fields (docs/conventions.md): eye, target, up, fov_y_deg, width, height."""
        return {
            "eye": list(self.eye),
            "target": list(self.target),
            "up": list(self.up),
            "fov_y_deg": self.fov_y_deg,
            "width": self.width,
            "height": self.height,
        }
