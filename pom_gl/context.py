"""The one GL context of the process: headless EGL, OpenGL 4.5 core."""

from __future__ import annotations

import moderngl

_CONTEXT: moderngl.Context | None = None


def get_context() -> moderngl.Context:
    """The process-wide moderngl context (created on first call, then reused).

    ``moderngl.create_context(standalone=True, backend='egl', require=450)``: on this
    project's CI that is Mesa llvmpipe; on a machine with a GPU, the GPU's EGL driver.
    """
    global _CONTEXT
    if _CONTEXT is None:
        _CONTEXT = moderngl.create_context(standalone=True, backend="egl", require=450)
    return _CONTEXT


def gl_renderer() -> str:
    """``GL_RENDERER`` of the context, e.g. ``'llvmpipe (LLVM 15.0.6, 256 bits)'``."""
    return str(get_context().info["GL_RENDERER"])


def timer_queries_meaningful() -> bool:
    """False on software rasterizers, where GL timer queries measure nothing useful
    (measured: about 1 ms on llvmpipe for 16 or 1024 steps)."""
    name = gl_renderer().lower()
    return not any(s in name for s in ("llvmpipe", "softpipe", "swrast", "lavapipe"))
