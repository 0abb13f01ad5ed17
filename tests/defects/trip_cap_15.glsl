// Defective relief march: a loop capped at 15 trips
//
// Source: a defect engines have shipped (pom-study grader corpus; issue 26).
// Defect class: march_short
//
// Relief mapping (relief.glsl) with Tatarchuk's adaptive layer count (8 to 50 by the view
// angle) and a linear search written with a constant bound of 15 trips, as for a compiler
// that wants constant loop bounds. Head-on 8 layers reach depth 1; at 45 degrees (about 20
// layers) the search stops at about 0.75, at 15 degrees (about 39) at 0.38, and where the
// ray has not met the surface by then the last sample is returned.
//
// Parameters:
//   steps         0   fixed step count; 0 = adaptive between min_steps and max_steps
//   min_steps     8   adaptive step count looking straight down
//   max_steps     50  adaptive step count at grazing view
//   binary_steps  5   binary search halvings
// Main parameter: steps

#include "shadow.glsl"

uniform int steps = 0;
uniform int min_steps = 8;
uniform int max_steps = 50;
uniform int binary_steps = 5;

vec3 parallax(vec2 uv, vec3 viewTS, float depthScale) {
    int n = clampSteps(steps > 0 ? steps : int(mix(float(max_steps), float(min_steps), viewTS.z)));
    vec2 delta = viewTS.xy / viewTS.z * depthScale;
    float layer = 1.0 / float(n);
    if (fetchDepth(uv) <= 0.0) return vec3(uv, 0.0);
    float dAbove = 0.0;
    float dBelow = -1.0;
    for (int i = 1; i < 16; ++i) {  // BUG: a trip cap of 15; should be i <= n
        float d = float(min(i, n)) * layer;
        if (fetchDepth(uv - delta * d) <= d) {
            dBelow = d;
            break;
        }
        dAbove = d;
        if (i >= n) break;
    }
    if (dBelow < 0.0) return vec3(uv - delta * dAbove, dAbove);
    for (int k = 0; k < binary_steps; ++k) {
        float d = 0.5 * (dAbove + dBelow);
        if (fetchDepth(uv - delta * d) <= d) dBelow = d; else dAbove = d;
    }
    float d = 0.5 * (dAbove + dBelow);
    return vec3(uv - delta * d, d);
}

float shadow(vec2 uv, float depth, vec3 lightTS, float depthScale) {
    return shadowMarch(uv, depth, lightTS, depthScale);
}
