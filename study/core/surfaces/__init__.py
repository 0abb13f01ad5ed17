"""Base surfaces: one module per kind (patch, cylinder, sphere), one interface
(:class:`Surface`, in :mod:`study.core.surfaces.base`).

The registry is this folder: importing the package imports every module in it, and each
module's surface class registers itself under its ``kind``. A new surface is one new file
here (docs/architecture.md, "Adding things"); :func:`surface_class` and
:func:`parse_surface` refuse an unknown kind, naming the known ones.
"""

from __future__ import annotations

import importlib
import pkgutil

from study.core.surfaces.base import (
    DECISIONS,
    DEFAULT_KIND,
    Parametric,
    Surface,
    Tessellation,
    displace_surface,
    frame_at,
    known_kinds,
    make_surface,
    parse_surface,
    surface_class,
    tile_local,
    unregister,
)

for _module in pkgutil.iter_modules(__path__):
    if _module.name != "base":
        importlib.import_module(f"{__name__}.{_module.name}")

__all__ = ["DECISIONS", "DEFAULT_KIND", "Parametric", "Surface", "Tessellation", "displace_surface",
           "frame_at", "known_kinds", "make_surface", "parse_surface", "surface_class",
           "tile_local", "unregister"]
