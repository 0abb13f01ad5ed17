// Secant refinement
//
// Source: E. Risser, M. Shah, S. Pattanaik, "Faster Relief Mapping Using the Secant
// Method", Journal of Graphics Tools 12(3), 2007.
//
// Linear search along the view ray to bracket the first intersection (march.glsl,
// linearSearch), then `secant_steps` secant iterations inside the bracket (secantRefine):
// each fetches the height at the secant root of the current bracket and keeps the half
// whose ends still straddle the surface; the visible point is the secant root of the final
// bracket. With secant_steps = 0 this is POM with `steps` fixed steps.
// Fetches: i_hit + 1 + secant_steps (none after a hit at the entry point).
// Shadows: shadow.glsl.
//
// Parameters:
//   steps         16  linear search steps (clamped to [1, POM_MAX_STEPS])
//   secant_steps  16  secant iterations (clamped to [0, 32]). 16, not the paper's few: the
//                     hit on a wall's top edge (a kink of the height profile, where the
//                     secant converges slowly) leaves the point past the edge, facing the
//                     light where the truth's point on the wall faces away; 4 left
//                     grade_bricks at 15 degrees 2.63% wrong in its hard shadows, 16 0.44%
//                     (tools/shadow_defaults.py, docs/methods.md), at 37 fetches a pixel on
//                     the grade suite instead of 26
// Main parameter: steps

#include "march.glsl"
#include "shadow.glsl"

uniform int steps = 16;
uniform int secant_steps = 16;

vec3 parallax(vec2 uv, vec3 viewTS, float depthScale, float entryDepth) {
    vec2 delta = rayDelta(viewTS, depthScale);
    RayBracket r = linearSearchFrom(uv, delta, clampSteps(lodSteps(steps)), entryDepth);
    if (!(r.dBelow > r.dAbove)) return rayPoint(uv, delta, r.dBelow);
    float d = secantRefine(r, uv, delta, clamp(secant_steps, 0, 32));
    return rayPoint(uv, delta, d);
}

float shadow(vec2 uv, float depth, vec3 lightTS, float depthScale) {
    return shadowMarch(uv, depth, lightTS, depthScale);
}
