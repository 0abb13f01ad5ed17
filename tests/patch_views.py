"""The patch seen from an orbit, in the form ``pom_gl.Renderer.render`` takes (shared by the
GL tests; the matrices are ``study.core.camera.Camera.patch_matrices``, as the study draws)."""

from __future__ import annotations

import numpy as np

from pom_gl import reference as ref
from study.core.camera import Camera


def patch_view(elevation: float, azimuth: float = 30.0, size: int = 64, distance: float = 2.0,
               fov: float = 40.0, *, depth_scale: float, patch_size: float = 1.0) -> dict:
    """view, proj, eye, width, height of a square ``size`` px view of the patch."""
    cam = Camera.from_orbit(elevation, azimuth, distance, fov, size, size,
                            patch_size=patch_size)
    view, proj = cam.patch_matrices(depth_scale, patch_size)
    return {"view": view, "proj": proj, "eye": np.asarray(cam.eye), "width": size,
            "height": size}


def entry(args: dict, map_shape: tuple[int, int] | None = None):
    """The numpy twin's entry points of the patch's pixels (``ref.entry_points``) for a map
    of ``map_shape`` (H, W; None: square)."""
    return ref.entry_points(args["view"], args["proj"], args["eye"], args["width"],
                            args["height"], map_shape=map_shape)


# The searches the numpy twin (pom_gl.reference.march) repeats, as (method, params, refine
# steps): the GL-against-twin tests of the top face and of side entry run each of them.
TWIN_SEARCHES = [
    ("steep", {"steps": 12}, 0),
    ("pom", {"steps": 12}, 0),
    ("relief", {"steps": 12, "binary_steps": 5}, 5),
    ("secant", {"steps": 12, "secant_steps": 3}, 3),
    ("contact", {"steps": 6, "refine_steps": 4}, 4),
]
