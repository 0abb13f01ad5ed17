"""The tiny scenes the tests share: a 16^2 sine scene (the bad-input table's, the cache's
corrupt-entry cases) and the bricks scene the end-to-end tests run (a killed run, corrupt
cache rows, the bench): a 32^2 bricks map with hard shadows, one view and one sun."""

from __future__ import annotations

from pathlib import Path

# 16 x 16 sine map, one 16 px view `v` at 45 deg, one light `sun` at 30 deg
SINE_16 = """\
depth_scale = 0.08
[heightfield]
generator = "sine"
resolution = 16
[[views]]
name = "v"
elevation = 45
width = 16
height = 16
[[lights]]
name = "sun"
elevation = 30
"""


def tiny_bricks(path: Path, elevation: float = 35, size: int | None = 48,
                image: bool = False) -> Path:
    """Write the scene to ``path`` (view ``oblique`` at ``elevation``, azimuth 30, ``size``
    px square, or the default size where None; light ``sun`` at 40 deg, azimuth 200; with
    ``image``, a 4 x 4 checker albedo and the shaded-image metrics, FLIP and PSNR)."""
    film = "" if size is None else f"width = {size}\nheight = {size}\n"
    albedo = "[albedo]\nchecker = 4\n" if image else ""
    metrics = "image_metrics = true\n" if image else ""
    path.write_text(
        'depth_scale = 0.08\n[heightfield]\ngenerator = "bricks"\nresolution = 32\nseed = 1\n'
        f"{albedo}[exercises]\nshadows = true\n{metrics}"
        f'[[views]]\nname = "oblique"\nelevation = {elevation}\nazimuth = 30\n{film}'
        '[[lights]]\nname = "sun"\nelevation = 40\nazimuth = 200\n')
    return path


def tiny_preset(path: Path, scenes: list[Path], methods: tuple[str, ...] = ("pom",),
                steps: tuple[int, ...] = (2,), extra: str = "") -> Path:
    """Write a preset of ``scenes`` (scene files) to ``path``: ``methods`` at ``steps``, the
    tests' cheap truth (2 samples a pixel, 2 shadow rays), then ``extra`` (TOML lines: more
    keys, a ``[view_grid]``)."""
    def quoted(items) -> str:
        return ", ".join(f'"{i}"' for i in items)

    path.write_text(f'kind = "preset"\nscenes = [{quoted(scenes)}]\n'
                    f"methods = [{quoted(methods)}]\nsteps = {list(steps)}\ntruth_spp = 2\n"
                    f"shadow_rays = 2\n{extra}")
    return path
