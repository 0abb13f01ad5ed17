// Exact hard self-shadowing by a walk of the min-depth pyramid toward the light
//
// Source: the view-ray traversal of A. Tevs, I. Ihrke, H.-P. Seidel, "Maximum Mipmaps for
// Fast, Accurate, and Scalable Dynamic Height Field Rendering", I3D 2008 (methods/
// quadtree.glsl), run the other way: from the visible point up the light ray.
//
// The light ray starts on the surface at the visible point's UV, (uv, d0), d0 = D(uv), as
// shadowMarch's does (shadow.glsl): a point given below the surface, as a sampling method
// may return, is lifted onto it, and one given above it (or at depth 0) lowered onto it;
// the method's depth is not read. It climbs
// toward the light to the reference plane: after climbing tau depth units it is at
// uv + lightTS.xy / lightTS.z * depthScale * tau, depth d0 - tau. It is blocked where the
// surface lies above it by more than shadow_tolerance, anywhere on (0, d0] inside the patch
// (the surface ends at the patch's edges: beyond them nothing blocks). The walk visits the
// min-depth pyramid (fetchMinDepth): a node whose shallowest depth is not above the ray
// where the ray enters it (the ray only rises) cannot block it and is passed over whole,
// climbing a level when the ray leaves its parent; otherwise the walk descends. In a level-0
// cell (fetchCellCorners) the excess of the ray's depth over the bilinear patch is a
// quadratic in tau whose maximum over the cell's stretch of the ray (its ends or its
// vertex) decides. So the answer is exact for the surface function at any light elevation
// (to float32 rounding, which shadow_tolerance absorbs), for about (levels + cells where
// the ray runs close to the surface) fetches. A surface facing away from the light is
// shadowed by its own cell (the excess rises from 0). The walk starts in the visible
// point's cell (one fetch, which also gives D(uv)) and ends once the ray is above the map's
// minimum depth.
// Soft (shadowExactSoft): a disc light of angular radius rho (lightAngularRadius()) is
// sampled by soft_rays exact rays on the truth's lattice (study/core/truth.py,
// cone_directions): ray i at cos(theta_i) = 1 - (1 - cos rho) (i + 1/2) / K (one per ring
// of equal solid angle), azimuth i * golden angle, in the frame around lightTS whose first
// axis is normalize(lightTS x e), e = x unless |lightTS.x| >= 0.9 (then y); visibility is
// the fraction of rays that escape (a ray at or below the horizon, z <= 0, is blocked).
// So it converges to the truth's cone (the same directions at K = the truth's shadow_rays)
// and costs K times a hard shadow.
// On a tiled curved surface the walk ends at the visible point's tile: beyond it nothing
// blocks (the pyramid describes one tile).
// Fetches: one per node visited; at most 2 * POM_MAX_STEPS (then: lit); soft: the sum
// over its rays.
//
// Parameters:
//   shadow_tolerance  0.0001  depth units a blocker must rise above the ray, in [0, 1]
//             (it absorbs float32 rounding)
//   soft_rays  16  exact rays across a soft light's disc (shadowExactSoft), in [1, 64]

#ifndef POM_SHADOW_EXACT_GLSL
#define POM_SHADOW_EXACT_GLSL

uniform float shadow_tolerance = 0.0001;
uniform int soft_rays = 16;

// Per axis, the ray parameter at which p0 + dir t reaches the far side (in the direction of
// travel) of the box [lo, hi]; 1e30 along an axis the ray does not move on. Shared with
// methods/quadtree.glsl (its tiles and nodes).
vec2 rayToFarSides(vec2 p0, vec2 dir, vec2 lo, vec2 hi) {
    vec2 far = vec2(dir.x > 0.0 ? hi.x : lo.x, dir.y > 0.0 ? hi.y : lo.y);
    return vec2(dir.x != 0.0 ? (far.x - p0.x) / dir.x : 1e30,
                dir.y != 0.0 ? (far.y - p0.y) / dir.y : 1e30);
}

// The ray parameter at which the ray leaves the pyramid node `node` of side cellSize.
float nodeExit(vec2 p0, vec2 dir, vec2 node, float cellSize) {
    vec2 t = rayToFarSides(p0, dir, node * cellSize, (node + 1.0) * cellSize);
    return min(t.x, t.y);
}

// After leaving `node` (level cellSize = 2^level) at ray parameter t (the ray is p0 + dir t
// in cell coordinates): 1 if the ray also left the node's parent (climb a level, as in
// Tevs et al.), else 0 (the next node is a sibling). Shared with methods/quadtree.glsl.
int pyramidClimb(vec2 p0, vec2 dir, vec2 nudge, vec2 node, float t, float cellSize) {
    vec2 next = floor((p0 + dir * t + nudge) / cellSize);
    return any(notEqual(floor(next * 0.5), floor(node * 0.5))) ? 1 : 0;
}

// Largest excess (ray depth - D) over the ray's stretch [t0, t1] (climbed depth) in the
// cell with corners c = (c00, c10, c01, c11) at origin `origin` (cell coordinates); the ray
// is p0 + dir * tau, at depth d0 - tau. The excess is g0 + g1 s + g2 s^2, s = tau - t0.
float cellExcess(vec2 p0, vec2 dir, vec2 origin, vec4 c, float d0, float t0, float t1) {
    vec2 f = p0 + dir * t0 - origin;
    float bx = c.y - c.x;
    float by = c.z - c.x;
    float bxy = c.x - c.y - c.z + c.w;
    float g0 = (d0 - t0) - (c.x + bx * f.x + by * f.y + bxy * f.x * f.y);
    float g1 = -1.0 - (bx * dir.x + by * dir.y + bxy * (f.x * dir.y + f.y * dir.x));
    float g2 = -bxy * dir.x * dir.y;
    float len = max(t1 - t0, 0.0);
    float best = max(g0, g0 + len * (g1 + g2 * len));
    if (g2 < 0.0) {
        float s = -g1 / (2.0 * g2);
        if (s > 0.0 && s < len) best = max(best, g0 + s * (g1 + g2 * s));
    }
    return best;
}

// 1 lit, 0 shadowed (hard). uv in the method's UV space, depth the visible point's.
float shadowExact(vec2 uv, float depth, vec3 lightTS, float depthScale) {
    float tol = clamp(shadow_tolerance, 0.0, 1.0);
    // a plane (the map's range within the tolerance): nothing rises above a ray from it
    if (mapMaxDepth() <= mapMinDepth() + tol) return 1.0;
    vec2 size = 1.0 / heightTexelSize();
    vec2 p0 = cellCoord(uv - tileOf(uv));           // the point in its tile's cells
    vec2 dir = lightTS.xy / lightTS.z * depthScale * size;  // cells per climbed depth unit
    float dirMax = max(abs(dir.x), abs(dir.y));
    // on a boundary, pick the node ahead: a nudge along the ray (not per axis, which would
    // move a ray that runs along a cell edge into the wrong cell)
    vec2 nudge = dirMax > 0.0 ? dir * (1e-3 / dirMax) : vec2(0.0);
    vec2 lo = vec2(0.5);                            // the patch [0, 1]^2 in cell coordinates
    vec2 hi = size + 0.5;
    int top = minPyramidTop();
    // the visible point's cell: D(uv) and the start depth d0
    vec2 cell = floor(p0 + nudge);
    vec4 c = fetchCellCorners(ivec2(cell));
    vec2 f = p0 - cell;
    float dSurf = c.x + (c.y - c.x) * f.x + (c.z - c.x) * f.y
                + (c.x - c.y - c.z + c.w) * f.x * f.y;
    float d0 = dSurf;                               // on the surface (not min(depth, D))
    if (d0 <= mapMinDepth() + tol) return 1.0;      // nothing lies above the ray anywhere
    // the walk ends above the map's minimum (nothing can block from there) or where the ray
    // leaves the patch (the border cells reach half a cell beyond it: not surface)
    vec2 tEdge = rayToFarSides(p0, dir, lo, hi);
    float tauEnd = min(d0 - mapMinDepth() - tol, min(tEdge.x, tEdge.y));
    float tau = 0.0;
    int level = 0;
    bool haveCorners = true;                        // c holds the corners of `cell`
    for (int it = 0; it < 2 * POM_MAX_STEPS; ++it) {
        if (tau >= tauEnd) return 1.0;
        vec2 p = p0 + dir * tau;
        if (any(lessThan(p, lo)) || any(greaterThan(p, hi))) return 1.0;  // left the patch
        float cellSize = float(1 << level);
        vec2 node = floor((p + nudge) / cellSize);
        float tOut = max(min(nodeExit(p0, dir, node, cellSize), tauEnd), tau);
        if (level == 0) {
            if (!haveCorners || any(notEqual(node, cell))) c = fetchCellCorners(ivec2(node));
            haveCorners = false;
            if (cellExcess(p0, dir, node, c, d0, tau, tOut) > tol) return 0.0;
            tau = tOut;
            level = min(level + pyramidClimb(p0, dir, nudge, node, tau, cellSize), top);
        } else {
            float m = fetchMinDepth(ivec2(node), level);
            if (m >= d0 - tau - tol) {              // the ray enters above the node's top
                tau = tOut;
                level = min(level + pyramidClimb(p0, dir, nudge, node, tau, cellSize), top);
            } else {
                level -= 1;
            }
        }
    }
    return 1.0;
}

// Fraction in [0, 1] of soft_rays exact rays across the light's disc that escape (see the
// header); the hard shadow where lightAngularRadius() is 0.
float shadowExactSoft(vec2 uv, float depth, vec3 lightTS, float depthScale) {
    vec3 d = normalize(lightTS);
    float rho = lightAngularRadius();
    if (rho <= 0.0) return d.z > 0.0 ? shadowExact(uv, depth, d, depthScale) : 0.0;
    int k = clamp(soft_rays, 1, 64);
    vec3 a = normalize(cross(d, abs(d.x) < 0.9 ? vec3(1.0, 0.0, 0.0) : vec3(0.0, 1.0, 0.0)));
    vec3 b = cross(d, a);
    float oneMinusCos = 2.0 * sin(0.5 * rho) * sin(0.5 * rho);  // 1 - cos(rho), no cancellation
    const float golden = 2.39996322972865;                     // pi (3 - sqrt 5)
    float lit = 0.0;
    for (int i = 0; i < k; ++i) {
        float oneMinusCosT = oneMinusCos * (float(i) + 0.5) / float(k);
        float cosT = 1.0 - oneMinusCosT;
        float sinT = sqrt(max(0.0, oneMinusCosT * (2.0 - oneMinusCosT)));
        float phi = float(i) * golden;
        vec3 w = normalize(cosT * d + sinT * cos(phi) * a + sinT * sin(phi) * b);
        if (w.z > 0.0) lit += shadowExact(uv, depth, w, depthScale);  // z <= 0: blocked
    }
    return lit / float(k);
}

#endif
