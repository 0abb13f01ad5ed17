#version 450 core
// The patch quad: x in [-Sx/2, Sx/2], y in [-Sy/2, Sy/2] on the reference plane z = 0
// (docs/conventions.md, Patch geometry; a square map: Sx = Sy = S).
// Passes the world position of each fragment's entry point to frame.frag.glsl.

uniform mat4 _pom_view_proj;   // projection * view, column vectors
uniform vec2 _pom_patch_extent; // (Sx, Sy), world units

in vec2 in_corner;             // (+-1, +-1)
out vec3 v_world;

void main() {
    v_world = vec3(in_corner * (0.5 * _pom_patch_extent), 0.0);
    gl_Position = _pom_view_proj * vec4(v_world, 1.0);
}
