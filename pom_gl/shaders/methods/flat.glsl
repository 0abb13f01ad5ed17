// Flat texturing (baseline)
//
// Source: none; plain texture mapping of the reference polygon (Catmull 1974).
//
// The visible point is the entry point on the reference plane: no parallax, no self-
// shadowing, the geometric normal +z. Every parallax method must equal this on a flat
// (all-zero) depth map.
//
// Parameters: none.
// Main parameter: none

#define METHOD_NORMAL

vec3 parallax(vec2 uv, vec3 viewTS, float depthScale) {
    return vec3(uv, 0.0);
}

vec3 methodNormal(vec2 uv, float depthScale) {
    return vec3(0.0, 0.0, 1.0);
}

float shadow(vec2 uv, float depth, vec3 lightTS, float depthScale) {
    return 1.0;
}
