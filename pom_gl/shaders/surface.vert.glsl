#version 450 core
// A curved base surface (study/surfaces.py, docs/curved.md): per-vertex world position,
// tangent frame (T = dP/du normalized, B, N = T x B outward), texture coordinate and the
// world length of one UV unit along T and along B. Feeds frame.frag.glsl composed with
// POM_SURFACE 1 (its main is surface_main.glsl).

uniform mat4 _pom_view_proj;   // projection * view, column vectors

in vec3 in_position;
in vec3 in_normal;
in vec3 in_tangent;
in vec2 in_uv;
in vec2 in_uv_scale;           // world length of one UV unit along u and along v
in vec2 in_curvature;          // normal curvature along T and along B, 1 / world (convex > 0)

out vec3 v_world;              // the entry point on the base surface
out vec3 v_normal;
out vec3 v_tangent;
out vec2 v_uv;
out vec2 v_uv_scale;
out vec2 v_curvature;

void main() {
    v_world = in_position;
    v_normal = in_normal;
    v_tangent = in_tangent;
    v_uv = in_uv;
    v_uv_scale = in_uv_scale;
    v_curvature = in_curvature;
    gl_Position = _pom_view_proj * vec4(in_position, 1.0);
}
