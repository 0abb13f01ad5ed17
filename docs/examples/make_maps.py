"""Writes the small maps of the example scenes in docs/examples/ (docs/own_maps.md): one
PNG, one EXR, one TIFF elevation model and one NPY, each standing for a kind of map a user
brings. Run from the repository root: ``python docs/examples/make_maps.py``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import tifffile

from study.core.heightfield import save_image
from study.core.paths import MANIFEST

MAPS = Path(__file__).resolve().parent / "maps"


def bumps(n: int = 40) -> np.ndarray:
    """(n, n) height in [0, 1]: three round bumps."""
    y, x = (np.mgrid[0:n, 0:n] + 0.5) / n
    h = sum(a * np.exp(-((x - cx) ** 2 + (y - cy) ** 2) / (2 * s * s))
            for a, cx, cy, s in ((1.0, 0.3, 0.35, 0.1), (0.7, 0.7, 0.6, 0.14),
                                 (0.5, 0.35, 0.78, 0.07)))
    return h / h.max()


def crater(n: int = 40) -> np.ndarray:
    """(n, n) depth in [0, 1]: a bowl with a raised rim."""
    y, x = (np.mgrid[0:n, 0:n] + 0.5) / n
    r = np.hypot(x - 0.5, y - 0.5)
    bowl = np.clip(1.0 - (r / 0.3) ** 2, 0.0, None)
    rim = 0.3 * np.exp(-((r - 0.32) / 0.05) ** 2)
    depth = 0.3 + 0.7 * bowl - rim
    return np.clip(depth, 0.0, 1.0)


def dem(n: int = 48) -> np.ndarray:
    """(n, n) int16 heights in metres, file rows top first: a valley between two ridges,
    1200 .. about 1350 m, with a block of voids (-9999, a sensor's gap)."""
    i, j = np.mgrid[0:n, 0:n]
    x, y = (j + 0.5) / n, (i + 0.5) / n
    valley = 150 * np.abs(np.sin(np.pi * (x + 0.15 * np.sin(2 * np.pi * y))))
    heights = np.rint(1200 + valley + 10 * np.cos(6 * np.pi * y)).astype(np.int16)
    heights[30:34, 8:14] = -9999
    return heights


def groove(n: int = 40) -> np.ndarray:
    """(n, n) float32 depth: a V groove along v, with a strip of NaN (missing samples)."""
    x = (np.arange(n) + 0.5) / n
    depth = np.tile(np.clip(1.0 - np.abs(x - 0.5) / 0.2, 0.0, 1.0), (n, 1)).astype(np.float32)
    depth[12:15, 5:30] = np.nan
    return depth


def main() -> None:
    MAPS.mkdir(exist_ok=True)
    save_image(MAPS / "bumps16.png", bumps(), bits=16)  # heights: the scene inverts
    save_image(MAPS / "crater.exr", crater())
    tifffile.imwrite(MAPS / "valley_dem.tif", dem())
    np.save(MAPS / "groove.npy", groove())
    (MAPS / MANIFEST).unlink(missing_ok=True)  # save_image's list of its products: these
    # maps are the examples' sources, kept in git


if __name__ == "__main__":
    main()
