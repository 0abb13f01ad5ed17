// Defective POM: the light ray starts at the view march's last sample, with no bias
//
// Source: a defect engines have shipped (pom-study grader corpus; issue 26).
// Defect class: shadow_acne
//
// Parallax occlusion mapping (pom.glsl) whose returned point is right (the segment
// intersection, UV and depth), but whose light march starts where the view march stopped,
// at its first sample under the surface (up to a layer below it), and counts any surface
// above the light ray as a blocker (no bias). From inside the relief the surface shadows
// itself: dark pixels where the truth is lit.
//
// Parameters:
//   steps         0   fixed step count; 0 = adaptive between min_steps and max_steps
//   min_steps     8   adaptive step count looking straight down
//   max_steps     50  adaptive step count at grazing view
//   light_steps   32  samples along the light ray
// Main parameter: steps

#include "march.glsl"

uniform int steps = 0;
uniform int min_steps = 8;
uniform int max_steps = 50;
uniform int light_steps = 32;

float lastSampleDepth = 0.0;  // the view march's first sample under the surface

vec3 parallax(vec2 uv, vec3 viewTS, float depthScale) {
    int n = steps > 0 ? steps : int(mix(float(max_steps), float(min_steps), viewTS.z));
    vec2 delta = rayDelta(viewTS, depthScale);
    RayBracket r = linearSearch(uv, delta, clampSteps(n));
    lastSampleDepth = r.dBelow;
    return rayPoint(uv, delta, segmentIntersection(r));
}

float shadow(vec2 uv, float depth, vec3 lightTS, float depthScale) {
    float d = max(depth, lastSampleDepth);  // BUG: the march's sample, not the surface
    int n = clampSteps(light_steps);
    vec2 delta = lightTS.xy / lightTS.z * depthScale;
    for (int k = 1; k <= n; ++k) {
        float t = d * float(k) / float(n);
        if (fetchDepth(uv + delta * t) < d - t) return 0.0;  // BUG: no bias
    }
    return 1.0;
}
