#version 450 core
// Buffers of the mesh pass: covered where the nearest fragment shows its upper side.

uniform vec3 _pom_eye;

in vec3 f_world;
in vec2 f_uv;
in vec3 f_normal;
flat in vec3 f_up;

layout(location = 0) out vec4 out_uv_t_cov;   // u, v, t, coverage
layout(location = 1) out vec4 out_normal_vis; // nx, ny, nz, 0
layout(location = 2) out vec4 out_radiance;
layout(location = 3) out vec4 out_cost;

void main() {
    vec3 toEye = _pom_eye - f_world;
    bool upper = dot(toEye, f_up) > 0.0;
    if (upper) {
        out_uv_t_cov = vec4(f_uv, length(toEye), 1.0);
        out_normal_vis = vec4(normalize(f_normal), 0.0);
    } else {
        out_uv_t_cov = vec4(0.0);   // the underside blocks: depth is written, no coverage
        out_normal_vis = vec4(0.0);
    }
    out_radiance = vec4(0.0);
    out_cost = vec4(0.0);
}
