#version 450 core
// Adds each triangle's geometric normal, oriented to z >= 0 (the upper side of a
// heightfield mesh, whatever the winding), as a flat attribute.

layout(triangles) in;
layout(triangle_strip, max_vertices = 3) out;

in vec3 g_world[];
in vec2 g_uv[];
in vec3 g_normal[];

out vec3 f_world;
out vec2 f_uv;
out vec3 f_normal;
flat out vec3 f_up;

void main() {
    vec3 n = cross(g_world[1] - g_world[0], g_world[2] - g_world[0]);
    if (n.z < 0.0) n = -n;
    for (int k = 0; k < 3; ++k) {
        f_world = g_world[k];
        f_uv = g_uv[k];
        f_normal = g_normal[k];
        f_up = n;
        gl_Position = gl_in[k].gl_Position;
        EmitVertex();
    }
    EndPrimitive();
}
