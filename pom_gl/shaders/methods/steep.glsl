// Steep parallax mapping
//
// Source: M. McGuire, M. McGuire, "Steep Parallax Mapping", I3D 2005 poster.
//
// Linear search along the view ray in `steps` equal depth layers (march.glsl,
// linearSearch); the visible point is the first sample at or below the surface, with no
// refinement, so the depth is quantized to 1 / steps and the image shows layers.
// Fetches: i_hit + 1 <= steps + 1. Shadows: shadow.glsl, which starts on the surface at
// the returned UV, not at the layer below it.
//
// Parameters:
//   steps  32  depth layers of the linear search (clamped to [1, POM_MAX_STEPS])
// Main parameter: steps

#include "march.glsl"
#include "shadow.glsl"

uniform int steps = 32;

vec3 parallax(vec2 uv, vec3 viewTS, float depthScale, float entryDepth) {
    vec2 delta = rayDelta(viewTS, depthScale);
    RayBracket r = linearSearchFrom(uv, delta, clampSteps(lodSteps(steps)), entryDepth);
    return rayPoint(uv, delta, r.dBelow);
}

float shadow(vec2 uv, float depth, vec3 lightTS, float depthScale) {
    // The returned depth is the layer at or below the surface (up to 1 / steps deep);
    // shadowMarch starts on the surface at the returned UV, not there.
    return shadowMarch(uv, depth, lightTS, depthScale);
}
