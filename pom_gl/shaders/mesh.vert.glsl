#version 450 core
// GL displacement reference: a triangle mesh drawn as real geometry (world coordinates).

uniform mat4 _pom_view_proj;

in vec3 in_position;
in vec2 in_uv;
in vec3 in_normal;

out vec3 g_world;
out vec2 g_uv;
out vec3 g_normal;

void main() {
    g_world = in_position;
    g_uv = in_uv;
    g_normal = in_normal;
    gl_Position = _pom_view_proj * vec4(in_position, 1.0);
}
