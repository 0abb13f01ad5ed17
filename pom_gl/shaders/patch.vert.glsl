#version 450 core
// The patch quad: x, y in [-S/2, S/2] on the reference plane z = 0 (docs/conventions.md, The patch).
// Passes the world position of each fragment's entry point to frame.frag.glsl.

uniform mat4 _pom_view_proj;   // projection * view, column vectors
uniform float _pom_patch_size; // S, world units

in vec2 in_corner;             // (+-1, +-1)
out vec3 v_world;

void main() {
    v_world = vec3(in_corner * (0.5 * _pom_patch_size), 0.0);
    gl_Position = _pom_view_proj * vec4(v_world, 1.0);
}
