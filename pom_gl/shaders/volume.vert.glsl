#version 450 core
// The sides of the height volume's box (Renderer.render with volume=True; docs/methods.md,
// Side entry): four quads on the patch's edges x = +-Sx/2, y = +-Sy/2, from the reference
// plane z = 0 down to the map's deepest point, z = -depth_scale * S * max(D) (S the long
// side). The top face is the patch
// quad of patch.vert.glsl, drawn by the flat program. Passes each fragment's world position
// (its entry point on the side) and the side's outward normal to frame.frag.glsl.

uniform mat4 _pom_view_proj;   // projection * view, column vectors

in vec3 in_position;           // world
in vec3 in_normal;             // the side's outward normal, world
out vec3 v_world;
flat out vec3 v_side_normal;

void main() {
    v_world = in_position;
    v_side_normal = in_normal;
    gl_Position = _pom_view_proj * vec4(in_position, 1.0);
}
