"""Memory a request needs, estimated before anything is allocated.

A view of 8192 x 8192 pixels crashes llvmpipe (SIGSEGV, no message) and a truth mesh of an
8192^2 map aborts inside Mitsuba (``std::bad_alloc``): neither can be caught once it
starts. So the renderers' entry points (:func:`study.core.drive.render_pom`,
:func:`study.core.drive.truth_of`, the sweep's plan) estimate first and refuse, with the
estimate, what would not fit in the memory this machine has available.

The constants are peak resident memory measured here (``/usr/bin/time -f %M``) on
``pom-study render`` / ``truth`` of a 16^2 map at 1024^2 and 2048^2 pixels and of 256^2 and
512^2 maps at 16^2 pixels, rounded up: the slope between two sizes, so the process's fixed
cost (libraries, about 200 MB) is :data:`BASE_BYTES`.
"""

from __future__ import annotations

import os

GL_BYTES_PER_PIXEL = 256        # measured 233: 1024^2 -> 412 MB, 2048^2 -> 1138 MB
TRUTH_BYTES_PER_PIXEL = 400     # measured 340: 512^2 -> 292 MB, 1024^2 -> 557 MB
TRUTH_BYTES_PER_TRIANGLE = 320  # measured 270: 131k triangles -> 333 MB, 526k -> 439 MB
BASE_BYTES = 400 * 2**20


class MemoryBudgetError(ValueError):
    """A request would need more memory than is available."""


def available_bytes() -> int:
    """Memory available to this process now (``MemAvailable`` of /proc/meminfo, else the
    physical memory)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def _gib(n: float) -> str:
    return f"{n / 2**30:.1f} GiB"


def require(nbytes: float, what: str) -> None:
    """Refuse ``what`` when its estimate ``nbytes`` (plus :data:`BASE_BYTES`) exceeds the
    available memory."""
    have = available_bytes()
    need = nbytes + BASE_BYTES
    if need > have:
        raise MemoryBudgetError(f"{what} needs about {_gib(need)} of memory (estimated before "
                                f"allocating); this machine has {_gib(have)} available: "
                                "make it smaller")


def gl_render_bytes(width: int, height: int) -> float:
    """Estimated peak bytes of one pom_gl render of ``width x height`` pixels."""
    return GL_BYTES_PER_PIXEL * width * height


def truth_bytes(width: int, height: int, triangles: int) -> float:
    """Estimated peak bytes of one truth render: the mesh (built by pymeshlab, then a
    Mitsuba BVH) and the per-pixel ray buffers."""
    return TRUTH_BYTES_PER_PIXEL * width * height + TRUTH_BYTES_PER_TRIANGLE * triangles


def patch_triangles(depth_shape: tuple[int, int], refine: int) -> int:
    """Triangles of the truth mesh of a patch (study.core.mesh.grid_mesh: ``(n - 1) * refine + 3``
    vertices along each axis)."""
    h, w = depth_shape
    return 2 * ((w - 1) * refine + 2) * ((h - 1) * refine + 2)
