// My parallax method (course assignment starter)
//
// Source: your name, course, year.
//
// Describe in one paragraph what your method does: how it walks the view ray through the
// height volume, how it finds the intersection, what it costs, and how shadow() decides
// whether a point sees the light. As given, this file is plain texturing with no shadows:
// it compiles and grades 20 of 100, and the grader names what is missing: no_parallax,
// no_march, shadow_none (docs/assignment.md).
//
// Parameters:
//   steps         16  layers of the view-ray march (clamped to [1, POM_MAX_STEPS])
//   shadow_steps  16  samples along the light ray
// Main parameter: steps

// Parameters are uniforms with a literal default; `pom-study grade` renders your defaults.
uniform int steps = 16;
uniform int shadow_steps = 16;

// Conventions (docs/conventions.md, docs/methods.md):
//  - fetchDepth(uv) returns the DEPTH D in [0, 1] of the surface at uv: 0 is the reference
//    plane (the polygon), 1 the deepest point. It is the only way to read heights, and it
//    counts every fetch (the cost criterion).
//  - viewTS: unit tangent-space direction from the entry point toward the eye (z > 0).
//    A ray entering at uv reaches depth d at  uv - viewTS.xy / viewTS.z * depthScale * d.
//  - clampSteps(n) clamps a step count to [1, POM_MAX_STEPS].

// Returns the UV of the visible point (xy) and the ray's depth there in [0, 1] (z).
// The frame discards the fragment when the UV leaves [0, 1]^2 (silhouettes).
vec3 parallax(vec2 uv, vec3 viewTS, float depthScale) {
    // TODO: march the ray in clampSteps(steps) layers of depth, find the first layer where
    // fetchDepth(...) <= d, and refine the intersection between the last sample above the
    // surface and the first below.
    return vec3(uv, 0.0);
}

// lightTS: unit tangent-space direction toward the light (z > 0). Returns visibility in
// [0, 1]: 1 lit, 0 in shadow. Called only where the surface faces the light.
float shadow(vec2 uv, float depth, vec3 lightTS, float depthScale) {
    // TODO: walk from the visible point (uv, depth) toward the light, up to the reference
    // plane, in clampSteps(shadow_steps) samples; the point is in shadow if the surface
    // there is above the light ray (its depth smaller than the ray's).
    return 1.0;
}
