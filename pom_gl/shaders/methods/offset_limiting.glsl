// Parallax mapping with offset limiting
//
// Source: T. Welsh, "Parallax Mapping with Offset Limiting: A Per-Pixel Approximation of
// Uneven Surfaces", Infiscape Corporation, 2004.
//
// Kaneko's parallax mapping without the division by viewTS.z: the UV shift is
// viewTS.xy * depthScale * D, never longer than depthScale * D, so the texture no longer
// swims at grazing angles (and the parallax there is too small). The returned point
// (shifted UV, depth D) is not on the view ray in general. Shadows: shadow.glsl.
//
// Parameters: none of its own (shadow_steps, shadow_bias from shadow.glsl).
// Main parameter: none

#include "shadow.glsl"

vec3 parallax(vec2 uv, vec3 viewTS, float depthScale) {
    float D = fetchDepth(uv);
    return vec3(uv - viewTS.xy * depthScale * D, D);
}

float shadow(vec2 uv, float depth, vec3 lightTS, float depthScale) {
    return shadowMarch(uv, depth, lightTS, depthScale);
}
