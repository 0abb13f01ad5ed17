// POM with the one-texel central-difference normal (report-only, not a built-in)
//
// The built-in pom (methods/pom.glsl, same march, same shadow) with METHOD_NORMAL set to
// the frame's heightNormal: the normal the frame used before it took the surface's own
// (surfaceNormal, the analytic gradient of the bilinear patch). The report renders both on
// the preset's hard-light settings to show what that choice of normal costs
// (study/report/sections/findings.py, method_normal_cost).
//
// Parameters: those of pom.glsl and shadow.glsl.
// Main parameter: steps

#include "methods/pom.glsl"

#define METHOD_NORMAL
vec3 methodNormal(vec2 uv, float depthScale) {
    return heightNormal(uv, depthScale);
}
