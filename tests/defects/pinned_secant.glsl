// Defective secant march: the step count stays near its minimum, behind fixed fetches
//
// Source: a defect engines have shipped (pom-study grader corpus; issue 26).
// Defect class: pinned_steps
//
// An engine's parallax shader: two fetches before its loop (the entry point and the first
// layer, for a derivative test), a linear search of n layers, then up to three secant
// steps between the last two samples. Its step count should go from min_steps (5) head-on
// to max_steps (15) at grazing views, but is mixed by the cosine of the half angle between
// the view and the normal instead of by viewTS.z: 5 looking straight down and at most 7 at
// 15 degrees, each layer there spanning many texels. Its most view fetches (up to 7 + 2 +
// 3) hide the pinned count: a layer estimate from them counts the fixed fetches too.
//
// Parameters:
//   steps      0   fixed step count; 0 = adaptive between min_steps and max_steps
//   min_steps  5   adaptive step count looking straight down
//   max_steps  15  adaptive step count at grazing view
// Main parameter: steps

#include "shadow.glsl"

uniform int steps = 0;
uniform int min_steps = 5;
uniform int max_steps = 15;

vec3 parallax(vec2 uv, vec3 viewTS, float depthScale) {
    // BUG: the half vector's cosine, not viewTS.z: should be mix(max, min, viewTS.z)
    float c = normalize(viewTS + vec3(0.0, 0.0, 1.0)).z;
    int n = clampSteps(steps > 0 ? steps : int(mix(float(max_steps), float(min_steps), c)));
    vec2 delta = viewTS.xy / viewTS.z * depthScale;
    float layer = 1.0 / float(n);
    float h0 = fetchDepth(uv);
    float h1 = fetchDepth(uv - delta * layer);
    if (h0 <= 0.0) return vec3(uv, 0.0);
    float dPrev = 0.0;
    float hPrev = h0;
    float dHit = 1.0;
    float hHit = h1;
    for (int i = 1; i <= n; ++i) {
        float d = float(i) * layer;
        float h = i == 1 ? h1 : fetchDepth(uv - delta * d);
        if (h <= d) {
            dHit = d;
            hHit = h;
            break;
        }
        dPrev = d;
        hPrev = h;
    }
    if (hHit > dHit) return vec3(uv - delta * dHit, dHit);
    for (int k = 0; k < 3; ++k) {  // secant steps between (dPrev, hPrev) and (dHit, hHit)
        float fA = hPrev - dPrev;
        float fB = hHit - dHit;
        float d = dPrev + fA / max(fA - fB, 1e-6) * (dHit - dPrev);
        float h = fetchDepth(uv - delta * d);
        if (h <= d) {
            dHit = d;
            hHit = h;
        } else {
            dPrev = d;
            hPrev = h;
        }
    }
    float fA = hPrev - dPrev;
    float fB = hHit - dHit;
    float d = dPrev + fA / max(fA - fB, 1e-6) * (dHit - dPrev);
    return vec3(uv - delta * d, d);
}

float shadow(vec2 uv, float depth, vec3 lightTS, float depthScale) {
    return shadowMarch(uv, depth, lightTS, depthScale);
}
