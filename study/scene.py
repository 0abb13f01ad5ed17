"""Scenes: TOML files in ``scenes/`` loaded into frozen dataclasses with strict validation.

(The loader and validation follow below the dataclasses.)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from study.camera import Camera, direction_from_angles


@dataclass(frozen=True)
class HeightfieldSpec:
    """Where the depth map comes from: exactly one of a generator, a file or a named
    photographed texture (scikit-image's ``brick``, ``gravel``, ``grass``)."""

    generator: str | None = None
    file: Path | None = None
    texture: str | None = None
    resolution: int = 256
    seed: int = 0
    params: tuple[tuple[str, Any], ...] = ()
    invert: bool = False

    def params_dict(self) -> dict[str, Any]:
        return dict(self.params)


@dataclass(frozen=True)
class AlbedoSpec:
    """Albedo: a constant RGB, a checkerboard (``checker`` squares per side), an image file,
    or a photographed texture; linear RGB in [0, 1]."""

    constant: tuple[float, float, float] | None = (0.8, 0.8, 0.8)
    checker: int | None = None
    file: Path | None = None
    texture: str | None = None


@dataclass(frozen=True)
class View:
    """A camera on an orbit around the patch center."""

    name: str
    elevation: float
    azimuth: float = 0.0
    distance: float = 2.0
    fov: float = 40.0
    width: int = 128
    height: int = 128

    def camera(self, patch_size: float = 1.0) -> Camera:
        return Camera.from_orbit(
            self.elevation, self.azimuth, self.distance, self.fov, self.width, self.height,
            patch_size=patch_size,
        )


@dataclass(frozen=True)
class Light:
    """Directional light. ``elevation``/``azimuth`` give the direction *toward* the light;
    ``angular_radius`` in degrees (0 = hard shadows); ``irradiance`` E."""

    name: str
    elevation: float
    azimuth: float = 0.0
    irradiance: float = 3.0
    angular_radius: float = 0.0

    def direction(self) -> np.ndarray:
        """(3,) float64 unit vector toward the light."""
        return direction_from_angles(self.elevation, self.azimuth)

    def to_json(self) -> dict:
        return {
            "name": self.name,
            "direction": [float(c) for c in self.direction()],
            "irradiance": self.irradiance,
            "angular_radius_deg": self.angular_radius,
        }


@dataclass(frozen=True)
class Exercises:
    """What a scene exercises; what it does not declare is not computed."""

    shadows: bool = True
    soft_shadows: bool = False
    image_metrics: bool = False


@dataclass(frozen=True)
class Scene:
    name: str
    path: Path
    heightfield: HeightfieldSpec
    depth_scale: float = 0.08
    patch_size: float = 1.0
    albedo: AlbedoSpec = field(default_factory=AlbedoSpec)
    views: tuple[View, ...] = ()
    lights: tuple[Light, ...] = ()
    exercises: Exercises = field(default_factory=Exercises)
    description: str = ""
