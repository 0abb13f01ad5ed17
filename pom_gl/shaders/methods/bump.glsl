// Bump mapping (baseline)
//
// Source: J. F. Blinn, "Simulation of Wrinkled Surfaces", SIGGRAPH 1978.
//
// The visible point is the entry point (no parallax); the shading normal is perturbed by
// the height gradient, here the frame's central differences of the surface function one
// texel apart at the entry UV (heightNormal, consistent with depth_scale). No self-
// shadowing. The four gradient taps are not counted as fetches (they are not a ray).
//
// Parameters: none.
// Main parameter: none

vec3 parallax(vec2 uv, vec3 viewTS, float depthScale) {
    return vec3(uv, 0.0);
}

float shadow(vec2 uv, float depth, vec3 lightTS, float depthScale) {
    return 1.0;
}
