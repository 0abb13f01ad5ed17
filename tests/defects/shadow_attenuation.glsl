// Defective POM: a shadow whose attenuation can never be positive
//
// Source: a defect engines have shipped (pom-study grader corpus; issue 26).
// Defect class: shadow_never_dark
//
// Parallax occlusion mapping (pom.glsl) with a light march whose occlusion test is right
// (the surface above the light ray: h < rayDepth) but whose attenuation is computed with
// the difference the wrong way round, clamp((h - rayDepth) * 8, 0, 1): negative wherever
// the test succeeds, so clamped to 0, and 1 - 0 = 1. The march finds its blockers and
// costs its fetches; nothing it multiplies can darken.
//
// Parameters:
//   steps         0   fixed step count; 0 = adaptive between min_steps and max_steps
//   min_steps     8   adaptive step count looking straight down
//   max_steps     50  adaptive step count at grazing view
//   light_steps   16  samples along the light ray
// Main parameter: steps

#include "march.glsl"

uniform int steps = 0;
uniform int min_steps = 8;
uniform int max_steps = 50;
uniform int light_steps = 16;

vec3 parallax(vec2 uv, vec3 viewTS, float depthScale) {
    int n = steps > 0 ? steps : int(mix(float(max_steps), float(min_steps), viewTS.z));
    vec2 delta = rayDelta(viewTS, depthScale);
    RayBracket r = linearSearch(uv, delta, clampSteps(n));
    return rayPoint(uv, delta, segmentIntersection(r));
}

float shadow(vec2 uv, float depth, vec3 lightTS, float depthScale) {
    int n = clampSteps(light_steps);
    vec2 delta = lightTS.xy / lightTS.z * depthScale;
    float visibility = 1.0;
    for (int k = 0; k < n; ++k) {
        float t = depth * (float(k) + 0.5) / float(n);
        float h = fetchDepth(uv + delta * t);
        float rayDepth = depth - t;
        if (h < rayDepth - 0.5 / float(n)) {  // the test succeeds where a blocker is
            float attenuation = clamp((h - rayDepth) * 8.0, 0.0, 1.0);  // BUG: rayDepth - h
            visibility = min(visibility, 1.0 - attenuation);
        }
    }
    return visibility;
}
