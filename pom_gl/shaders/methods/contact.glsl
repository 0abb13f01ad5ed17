// Contact refinement
//
// Source: no single paper; a refinement used in game-engine POM implementations (often
// called "contact refinement parallax mapping"). Implemented as issue 3 of this project
// specifies it.
//
// Linear search along the view ray (march.glsl, linearSearch), then a second, finer linear
// pass of `refine_steps` steps from the last sample above the surface to the first below
// (contactRefine), then POM's segment intersection on the finer bracket. The effective
// step is 1 / (steps * refine_steps) near the hit at the cost of steps + refine_steps.
// Fetches: i_hit + 1 + j_hit <= steps + 1 + refine_steps. Shadows: shadow.glsl.
//
// Parameters:
//   steps         16  first-pass linear search steps (clamped to [1, POM_MAX_STEPS])
//   refine_steps  40  second-pass steps inside the bracket (clamped to [1, POM_MAX_STEPS]).
//                     40, not the engines' usual 8: the segment intersection across a
//                     wall's top edge leaves the point past it, facing the light where the
//                     truth's point on the wall faces away; 8 left grade_bricks at 15
//                     degrees 2.02% wrong in its hard shadows, 32 0.53%, 40 0.44%
//                     (tools/shadow_defaults.py, docs/methods.md), at 43 fetches a pixel on
//                     the grade suite instead of 26
// Main parameter: steps

#include "march.glsl"
#include "shadow.glsl"

uniform int steps = 16;
uniform int refine_steps = 40;

vec3 parallax(vec2 uv, vec3 viewTS, float depthScale, float entryDepth) {
    vec2 delta = rayDelta(viewTS, depthScale);
    RayBracket r = linearSearchFrom(uv, delta, clampSteps(lodSteps(steps)), entryDepth);
    float d = contactRefine(r, uv, delta, clampSteps(refine_steps));
    return rayPoint(uv, delta, d);
}

float shadow(vec2 uv, float depth, vec3 lightTS, float depthScale) {
    return shadowMarch(uv, depth, lightTS, depthScale);
}
