// Curved POM: the view ray marched against a surface that bends away from the tangent plane
//
// Source: after M. M. Oliveira, F. Policarpo, "An Efficient Representation for Surface
// Details", UFRGS Technical Report RP-351, 2005 (relief mapping of curved surfaces, with a
// per-vertex quadric), simplified: the quadric is the base surface's normal curvatures
// along T and B (surfaceCurvature(), 0 on the flat patch), and the search is POM's.
//
// Below the tangent plane at the entry point the base surface falls away by
// (k_u x_u^2 + k_v x_v^2) / 2 (x: world offset along T, B), so a ray point at tangent-plane
// depth s (uv(s) = uv0 - delta * s) lies at depth h(s) = s - beta s^2 below the curved
// surface, beta = (c.x delta.x^2 + c.y delta.y^2) / (2 depthScale), c = surfaceCurvature()
// in UV units. The ray meets the surface at the first s with D(uv(s)) <= h(s); it reaches
// the bottom of the volume (h = 1) at s = 2 / (1 + sqrt(1 - 4 beta)), or, if 4 beta > 1,
// never, and leaves the volume through the top again at s = 1 / beta: such a ray that
// misses the relief is discarded (a curved silhouette, which plain POM never makes).
// Linear search of `steps` samples over [0, s_end] (the entry sample fetched), then the
// segment intersection of f(s) = D(uv(s)) - h(s). The returned depth is s (the frame puts
// the point on the straight ray); the shadow march starts from h at the hit.
// Fetches: i_hit + 1 <= steps + 1. Shadows: shadow.glsl, from the hit's depth h, along the
// tangent plane (the light ray is not bent).
// Not in the registry (methods/): the flat sweep does not run it; load it by path
// (pom_gl.curved_method_path()).
//
// Parameters:
//   steps  32  samples along the view ray
// Main parameter: steps

#include "shadow.glsl"

uniform int steps = 32;

float curvedHitDepth = 0.0;  // h at the last hit, for shadow()

vec3 parallax(vec2 uv, vec3 viewTS, float depthScale) {
    vec2 delta = viewTS.xy / viewTS.z * depthScale;
    vec2 c = surfaceCurvature();
    float beta = 0.5 * (c.x * delta.x * delta.x + c.y * delta.y * delta.y)
               / max(depthScale, 1e-12);
    bool exits = 4.0 * beta > 1.0;
    float sEnd = exits ? 1.0 / beta : 2.0 / (1.0 + sqrt(1.0 - 4.0 * beta));
    int n = clampSteps(lodSteps(steps));
    float sPrev = 0.0;
    float fPrev = fetchDepth(uv);  // h(0) = 0
    if (fPrev <= 0.0) {
        curvedHitDepth = 0.0;
        return vec3(uv, 0.0);
    }
    for (int i = 1; i <= n; ++i) {
        float s = sEnd * float(i) / float(n);
        float f = fetchDepth(uv - delta * s) - (s - beta * s * s);
        if (f <= 0.0) {
            float w = fPrev / (fPrev - f);
            float sHit = sPrev + w * (s - sPrev);
            curvedHitDepth = clamp(sHit - beta * sHit * sHit, 0.0, 1.0);
            return vec3(uv - delta * sHit, sHit);
        }
        sPrev = s;
        fPrev = f;
    }
    // no hit: the ray left the volume through the top (exits), or the loop budget ran out
    return vec3(-1.0, -1.0, 0.0);
}

float shadow(vec2 uv, float depth, vec3 lightTS, float depthScale) {
    return shadowMarch(uv, curvedHitDepth, lightTS, depthScale);
}
