// Parallax mapping
//
// Source: T. Kaneko, T. Takahei, M. Inami, N. Kawakami, Y. Yanagida, T. Maeda, S. Tachi,
// "Detailed Shape Representation with Parallax Mapping", ICAT 2001.
//
// One fetch at the entry point gives the depth D there; the UV is shifted along the view
// ray as if the surface were flat at that depth: uv - viewTS.xy / viewTS.z * depthScale * D.
// Exact on a constant-depth map, wrong wherever the depth changes along the ray; at grazing
// angles the 1 / viewTS.z factor makes the shift large (Welsh's offset limiting drops it).
// The returned point lies on the view ray at depth D. Shadows: shadow.glsl.
//
// Parameters: none of its own (shadow_steps, shadow_bias from shadow.glsl).
// Main parameter: none

#include "shadow.glsl"

vec3 parallax(vec2 uv, vec3 viewTS, float depthScale) {
    float D = fetchDepth(uv);
    vec2 delta = viewTS.xy / viewTS.z * depthScale;
    return vec3(uv - delta * D, D);
}

float shadow(vec2 uv, float depth, vec3 lightTS, float depthScale) {
    return shadowMarch(uv, depth, lightTS, depthScale);
}
