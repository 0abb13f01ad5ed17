// Self-shadowing from the visible point toward the light (included by the parallax
// methods' shadow()). Heights only through fetchDepth; every fetch counts as a light fetch.
//
// Hard: Brawley & Tatarchuk 2004 / Policarpo et al. 2005: march the light ray from the
// surface at the visible point's UV, (uv, D(uv)) (one fetch), up to the reference plane;
// the point is shadowed if any sample finds the surface above the ray by more than the
// bias, shadow_bias / n depth units (n the sample count below). Beyond the patch's edges
// nothing blocks (the ray is followed to where it leaves [0, 1]^2, as shadowExact and the
// truth do; clamp to edge would make the border a wall).
// Soft: after Tatarchuk 2006 (section 5, "soft shadows"): the penumbra is estimated from
// the same samples, from the largest blocker height above the light ray relative to its
// distance from the point (Tatarchuk weights blocker heights by inverse distance with a
// hand-tuned factor). Here that ratio is turned into the blocker's angle above the light
// direction, alpha_max, and visibility is the part of a disc light of the given angular
// radius rho that lies above a straight horizon at alpha_max:
//     x = clamp(alpha_max / rho, -1, 1),  V = (acos(x) - x * sqrt(1 - x^2)) / pi.
// So rho -> 0 gives the hard result (without the soft/hard bias difference).
//
// Samples: n per point, at climbed depth t_k = depth * (k + 0.5) / n, k = 0..n-1 (none at
// the start point, none at the top where nothing can occlude); the ray point there is
// uv + lightTS.xy / lightTS.z * depthScale * t_k at depth depth - t_k. By default n follows
// the light ray's length in texels, like tune's texels form for the view: the ray climbs
// from the point to the reference plane across
//     texels = |lightTS.xy / lightTS.z * depthScale * depth * (W, H)|
// texels (per axis, so a non-square map counts each axis in its own texels), and
//     n = clamp(ceil(shadow_per_texel * texels), shadow_min_steps, shadow_max_steps),
// two samples per texel crossed by default, so no blocker a texel wide is stepped over. A
// hard shadow's edge is off by about half a sample spacing (plus the bias's band where
// shadow_bias > 0), falling as 1 / shadow_per_texel (tools/shadow_defaults.py;
// docs/methods.md gives the table). shadow_steps > 0 fixes n instead (the study's sweeps:
// shadow_steps = steps). A hard shadow then looks between the samples for a crest the
// march stepped over (shadowCrest): around the best rising sample, only where a sample
// came within a spacing of a blocker, and between the start and the first sample where the
// ground rises toward the light there (a bump beside the point can rise and fall unseen
// by any sample: gravel at 512), each at most shadow_refine_steps more fetches.
// Fetches: 1 + n (+ up to 2 shadow_refine_steps, hard), fewer on an early exit (hard: the
// first blocker; soft: fully occluded; both: the light ray above the map's minimum depth
// or out of the patch).
// A point on the reference plane (D(uv) <= 0) is lit after that one fetch: nothing lies
// above it; on a constant map every point is lit with no fetch. The method's returned
// depth is not used (the surface at uv is).
//
// Parameters:
//   shadow_steps      0    fixed sample count along the light ray (hard and soft); 0 = per
//                          texel crossed (above), in [0, POM_MAX_STEPS]
//   shadow_per_texel  2.0  samples per texel the light ray crosses (shadow_steps 0), in
//                          [0.01, 64]
//   shadow_min_steps  16   fewest samples per point (shadow_steps 0), in [1, POM_MAX_STEPS]
//   shadow_max_steps  256  most samples per point, the cap (shadow_steps 0), in
//                          [1, POM_MAX_STEPS]
//   shadow_refine_steps 6  hard shadows: fetches of a golden-section search for the crest
//                          between the samples (shadowCrest, below), in [0, 32]; 0 = off
//   shadow_bias       0.0  how far a blocker must rise above the ray to count, in units of
//                          1/n of the depth range (bias = shadow_bias / n depth units), in
//                          [0, 1]
//
// Why the light ray starts on the surface, and the bias is 0 by default: the bias used to
// absorb the visible point's own error (a view march leaves its point up to a layer below
// the surface: acne without a bias), and at 0.5 / n it also hid every blocker that rises
// less than that above the ray, a band at every shadow edge: on grade_stairs/moderate
// relief's point was 1e-4 below the surface and 140 pixels (4.46%) were lit because the
// wall's crest rose 0.0078 above the ray against a bias of 0.0156 (n = 32). The point's
// depth error is now removed where it arises, by starting at D(uv); the samples read the
// same surface function, so there is nothing left for a bias to absorb but rounding, and
// 0 measured best (tools/shadow_defaults.py: relief's worst view 4.46% -> 0.78% at
// shadow_bias 0, 1.03% at 0.02; no false shadows on the built-ins, docs/methods.md). The
// rule (shadow_bias / n) is kept for a method or a GPU that needs one. A point above the
// surface (POM's chord, relief's bracket midpoint) is lowered onto it too: from there
// the ray missed blockers that graze it (gravel at 512: 0.94% -> 0.82% for relief).

#ifndef POM_SHADOW_GLSL
#define POM_SHADOW_GLSL

uniform int shadow_steps = 0;
uniform float shadow_per_texel = 2.0;
uniform int shadow_min_steps = 16;
uniform int shadow_max_steps = 256;
uniform float shadow_bias = 0.0;
uniform int shadow_refine_steps = 6;

// Hard shadows: the light ray's closest approach to the surface between the samples. The
// excess of the surface over the ray, e(t) = (depth - t) - D(uv + delta t) - bias, peaks at
// a blocker's crest (a wall's top edge, a ridge); a crest between two samples that rises
// above the ray is missed by the march and its shadow edge is off by up to a sample
// spacing. Where the best sample (tBest, eBest) is within a spacing `dt` of a blocker
// (eBest > -dt: beside the crest the ray climbs one depth unit per unit of t), a golden-
// section search for the largest e on [tBest - dt, tBest + dt] (never before the start)
// looks for it with `steps` more fetches. Returns 0 if it rises above the ray.
float shadowCrest(vec2 uv, float tEnd, float depth, vec2 delta, float tBest, float eBest,
                  float dt, float bias, int steps) {
    if (steps <= 0 || eBest <= -dt) return 1.0;
    const float g = 0.381966011;  // 1 - 1 / golden ratio
    float a = max(tBest - dt, 0.0);
    float b = min(tBest + dt, tEnd);
    float x1 = a + g * (b - a);
    float x2 = b - g * (b - a);
    float e1 = (depth - x1) - fetchDepth(uv + delta * x1) - bias;
    float e2 = (depth - x2) - fetchDepth(uv + delta * x2) - bias;
    for (int i = 2; i < steps && e1 <= 0.0 && e2 <= 0.0; ++i) {
        if (e1 >= e2) {  // the peak lies in [a, x2]: x1 becomes the upper probe
            b = x2;
            x2 = x1;
            e2 = e1;
            x1 = a + g * (b - a);
            e1 = (depth - x1) - fetchDepth(uv + delta * x1) - bias;
        } else {         // the peak lies in [x1, b]: x2 becomes the lower probe
            a = x1;
            x1 = x2;
            e1 = e2;
            x2 = b - g * (b - a);
            e2 = (depth - x2) - fetchDepth(uv + delta * x2) - bias;
        }
    }
    return e1 > 0.0 || e2 > 0.0 ? 0.0 : 1.0;
}

// The climbed depth at which the light ray from uv (delta: its UV offset per depth unit)
// leaves the surface: the patch's [0, 1]^2, beyond which nothing blocks, as for
// shadowExact and the truth (the surface is open and ends at the patch's edges). A curved
// surface that goes on past its tile's edge (its next tile, or across its seam) is followed
// on (1e30), as before: clamp to edge of each tile reads it there.
float shadowPatchExit(vec2 uv, vec2 delta) {
    vec2 p = uv - tileOf(uv);
    vec2 t = vec2(1e30);
    if (delta.x > 0.0) t.x = (1.0 - p.x) / delta.x; else if (delta.x < 0.0) t.x = -p.x / delta.x;
    if (delta.y > 0.0) t.y = (1.0 - p.y) / delta.y; else if (delta.y < 0.0) t.y = -p.y / delta.y;
    float tExit = max(min(t.x, t.y), 0.0);
    vec2 beyond = uv + delta * tExit + sign(delta) * 1e-4 * heightTexelSize();
    return surfaceContinues(beyond) ? 1e30 : tExit;
}

// The sample count of the light ray from a point at `depth` (the Samples rule above).
int shadowSampleCount(float depth, vec3 lightTS, float depthScale) {
    if (shadow_steps > 0) return clampSteps(lodSteps(shadow_steps));
    vec2 texels = lightTS.xy / max(lightTS.z, 1e-6) * depthScale * depth / heightTexelSize();
    float n = ceil(shadow_per_texel * length(texels));
    int lo = clampSteps(shadow_min_steps);
    int hi = max(lo, clampSteps(shadow_max_steps));
    return clampSteps(lodSteps(int(clamp(n, float(lo), float(hi)))));
}

float shadowMarch(vec2 uv, float depth, vec3 lightTS, float depthScale) {
    // The light ray starts on the surface at the visible point's UV (one fetch): a point
    // the view march left below the surface would shadow itself (acne), one above it
    // would miss blockers that graze the ray, and neither is the surface the frame shades
    // there (its normal is taken at uv). shadowExact starts there too. The method's depth
    // is not read: a point returned at depth 0 where D(uv) > 0 (plain texturing's entry
    // point) is the surface at uv as well, and may be in shadow. On a plane (a constant
    // map) no ray from the surface is blocked: lit with no fetch.
    if (mapMaxDepth() <= mapMinDepth()) return 1.0;
    depth = fetchDepth(uv);
    if (depth <= 0.0) return 1.0;
    int n = shadowSampleCount(depth, lightTS, depthScale);
    vec2 delta = lightTS.xy / lightTS.z * depthScale;
    float rho = lightAngularRadius();
    bool soft = shadowMode() == 2 && rho > 0.0;
    float cosEl = sqrt(max(0.0, 1.0 - lightTS.z * lightTS.z));
    float alphaMax = -1e9;
    float bias = shadow_bias / float(n);  // depth units; -> 0 as the march refines
    float tEnd = min(depth, shadowPatchExit(uv, delta));
    float tBest = 0.0;
    float eBest = -1e9;
    float ePrev = 0.0;  // the start, on the surface
    float eFirst = -1e9;
    for (int k = 0; k < n; ++k) {
        float t = depth * (float(k) + 0.5) / float(n);
        if (t > tEnd) break;  // the ray left the patch: nothing blocks beyond its edges
        // Early exit: once the light ray is above the map's minimum depth (plus the bias),
        // no sample from here on can find a blocker (D >= mapMinDepth()). Hard: lit. Soft:
        // the blocker angles of the remaining samples are at most that of a blocker at the
        // minimum depth here, which only falls as t grows; stop once it cannot raise
        // alphaMax (or alphaMax cannot matter, below -rho). The result is unchanged.
        float top = (depth - t) - mapMinDepth() - bias;
        if (top <= 0.0) {
            if (!soft) break;
            float eTop = depthScale * top;
            float alphaTop = atan(eTop * cosEl, depthScale * t / lightTS.z + eTop * lightTS.z);
            if (alphaTop <= max(alphaMax, -rho)) break;
        }
        float h = fetchDepth(uv + delta * t);
        float excess = (depth - t) - h - bias;  // > 0: surface above the light ray
        if (!soft) {
            if (excess > 0.0) return 0.0;
            // a crest: the excess rose into this sample (from the start it only falls
            // over a flat surface, so the first sample is never one)
            if (k > 0 && excess > ePrev && excess > eBest) {
                eBest = excess;
                tBest = t;
            }
            if (k == 0) eFirst = excess;
            ePrev = excess;
        } else {
            // blocker top relative to the point: lightTS * s + (0, 0, ds * excess), s the
            // distance along the light ray (UV units) to the sample
            float s = depthScale * t / lightTS.z;
            float e = depthScale * excess;
            float alpha = atan(e * cosEl, s + e * lightTS.z);
            alphaMax = max(alphaMax, alpha);
            if (alphaMax >= rho) return 0.0;
        }
    }
    if (!soft) {
        // a blocker may also rise and fall between the start (excess 0) and the first
        // sample, at t = dt / 2: look there too where the surface at that sample is higher
        // than at the start (excess above -dt / 2, that of flat ground), so ground that
        // rises toward the light; flat and falling ground costs nothing
        float dt = depth / float(n);
        int m = clamp(shadow_refine_steps, 0, 32);
        if (eFirst + 0.5 * dt > 1e-6
            && shadowCrest(uv, tEnd, depth, delta, 0.5 * dt, eFirst, dt, bias, m) == 0.0)
            return 0.0;
        return shadowCrest(uv, tEnd, depth, delta, tBest, eBest, dt, bias, m);
    }
    float x = clamp(alphaMax / rho, -1.0, 1.0);
    return (acos(x) - x * sqrt(1.0 - x * x)) / POM_PI;
}

#endif
