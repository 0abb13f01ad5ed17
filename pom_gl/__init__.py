"""pom_gl: the moderngl parallax-occlusion-mapping renderer of pom-study.

Headless OpenGL 4.5 core (EGL); one context per process. It draws the flat patch quad and
runs a parallax *method* (one GLSL file in ``pom_gl/shaders/methods/``, or a user's file)
in the fragment shader, and returns the buffers (docs/conventions.md) as numpy arrays, row 0 at the top.
It does not import ``study``: it takes matrices, textures and parameters.

Public API::

    get_context() -> moderngl.Context
    list_methods() -> list[str]
    method_params(name_or_path) -> dict[str, int | float | bool]     # name -> default
    method_info(name_or_path) -> MethodInfo   # title, doc, params, main_param, sources
    r = Renderer()
    hf = r.heightfield(depth: (H, W) float32 in [0, 1], albedo: (Ha, Wa, 3) float32 | None)
    buffers, stats = r.render(
        hf, view (4, 4), proj (4, 4), eye (3,), width, height, *,
        depth_scale, patch_size=1.0, method="pom", params=None,
        light_dir=None, irradiance=0.0, light_angular_radius=0.0 (degrees),
        shadows=None | "hard" | "soft", method_file=None, precision="f32" | "f16",
        lod_distance=None)
    # the typed form, what the study calls: objects built once, then drawn
    frame = pom_gl.FrameRequest.of(view, proj, eye, width, height, depth_scale, patch_size)
    light = pom_gl.LightRequest.of(light_dir, irradiance, angular_radius, "hard")
    buffers, stats = r.draw(hf, frame, light, "pom", {"steps": 32},
                            pom_gl.RenderOptions(), pom_gl.QuadGeometry(volume=False))
    buffers, stats = r.render_mesh(vertices (N, 3), faces (M, 3), uv (N, 2),
                                   normals (N, 3), view, proj, eye, width, height)

The patch of a W x H map keeps square texels, ``patch_size`` its long side:
:mod:`pom_gl.patch` (``patch_extent``, ``patch_scale``, ``to_method`` for a light or view
direction given to the numpy twin, ``to_world_normal``); the renderer takes the shape from
the heightfield it draws.

Matrices are float64, column-vector convention (``M @ p``), e.g. ``study.core.camera.Camera``'s
``view_matrix()`` and ``projection_matrix(near, far)``. ``buffers`` is the buffers dict
(``coverage`` bool; ``uv``, ``t``, ``normal``, ``visibility``, ``radiance``,
``fetches_view``, ``fetches_light`` float32; the mesh pass gives the first four);
``stats`` has ``wall_ms`` (render + ``ctx.finish()``), ``gpu_ms`` (GL timer query,
meaningless on llvmpipe: ``gpu_ms_meaningful``), ``gl_renderer``, ``params`` (resolved),
``loop_budget_px`` (pixels whose loops hit the iteration budget; 0 for a sane method) and
``ray_depth`` ((H, W) float32, the depth in [0, 1] the method returned).

Errors: :class:`ShaderCompileError` (names the file and line), :class:`MethodRefused`
(a method file that reads a sampler, a parameter without default, an include outside the
method's folder, a loop hidden from the loop budget, a binary, non-UTF-8 or oversized file),
:class:`ShaderError` (includes, unknown method or parameter).

How a method file plugs in: ``docs/methods.md``. The numpy twin of the linear-search
march: :mod:`pom_gl.reference`. Frame-time ratios: ``python -m pom_gl.bench``.
"""

from pom_gl.context import get_context, gl_renderer, timer_queries_meaningful
from pom_gl.glsl import MethodRefused, ShaderCompileError, ShaderError
from pom_gl.methods import (
    DEFAULT_STEPS,
    MethodInfo,
    ParamError,
    check_params,
    curved_method_path,
    list_methods,
    method_info,
    method_params,
    pom_max_steps,
    step_params,
)
from pom_gl.renderer import (
    FrameRequest,
    Geometry,
    Heightfield,
    LightRequest,
    QuadGeometry,
    Renderer,
    RenderOptions,
    SurfaceGeometry,
    bake_normal_map,
)

__all__ = [
    "FrameRequest",
    "Geometry",
    "Heightfield",
    "LightRequest",
    "QuadGeometry",
    "RenderOptions",
    "SurfaceGeometry",
    "DEFAULT_STEPS",
    "MethodInfo",
    "MethodRefused",
    "ParamError",
    "Renderer",
    "ShaderCompileError",
    "ShaderError",
    "bake_normal_map",
    "check_params",
    "curved_method_path",
    "get_context",
    "gl_renderer",
    "list_methods",
    "method_info",
    "method_params",
    "pom_max_steps",
    "step_params",
    "timer_queries_meaningful",
]
