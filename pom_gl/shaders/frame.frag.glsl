#version 450 core
// The common frame of every parallax method (docs/methods.md).
//
// Per fragment of the patch quad: entry point on z = 0 -> method's parallax() -> discard if
// the UV left [0,1]^2 -> normal (surfaceNormal: the exact normal of the surface function
// at the hit) -> method's shadow() -> Lambertian shading -> buffers.
// (Composed with POM_SURFACE 1, main is surface_main.glsl instead: a curved base mesh with a
// per-vertex frame; docs/curved.md.)
// Tangent frame = world axes (tangent +x, bitangent +y, normal +z). The patch of a W x H
// map spans Sx x Sy world units, S = max(Sx, Sy) the long side (pom_gl/patch.py): u = x/Sx
// + 1/2, v = y/Sy + 1/2, depth d at z = -depthScale * S * d. A method works in UV units of
// the long side: a ray from entry uv with unit viewTS reaches depth d at
//     uv - viewTS.xy / viewTS.z * depthScale * d,
// which holds when a world direction w is given as m = (w.x S/Sx, w.y S/Sy, w.z), normalized
// (_pom_to_method), and a method's normal n is the world normal normalize(n.x S/Sx,
// n.y S/Sy, n.z) (_pom_to_world_normal). On a square map S/Sx = S/Sy = 1 and both are the
// identity: tangent-space vectors are world vectors, as before non-square maps.
//
// The public API a method may use: fetchDepth, heightTexelSize, surfaceNormal,
// surfaceGradient, heightNormal, normalMapNormal, lodSteps, clampSteps, shadowMode,
// lightAngularRadius, POM_MAX_STEPS; for early exits and the accelerated methods
// mapMinDepth, mapMaxDepth, cellCoord, minPyramidTop, fetchMinDepth, fetchCellCorners,
// fetchConeDepth, tileOf, surfaceContinues.
// Everything named _pom* is private to the frame.

#define POM_MAX_STEPS 1024      // every step count is clamped to [1, POM_MAX_STEPS]
#define POM_LOOP_BUDGET 4096    // loop iterations per fragment, all loops of the method
#define POM_PI 3.14159265358979
#define POM_SURFACE 0           // 1: a curved base surface (surface.vert.glsl, surface_main.glsl)
#define POM_VOLUME_SIDE 0       // 1: the sides of the height volume's box (volume.vert.glsl)
#define POM_METHOD_SIDE_ENTRY 0 // 1: the method defines parallax(uv, viewTS, depthScale, entryDepth)

in vec3 v_world;
#if POM_VOLUME_SIDE
flat in vec3 v_side_normal;         // the side's outward normal (+-x or +-y)
#endif

layout(location = 0) out vec4 out_uv_t_cov;   // u, v, t, coverage
layout(location = 1) out vec4 out_normal_vis; // nx, ny, nz, visibility
layout(location = 2) out vec4 out_radiance;   // R, G, B, loop budget exhausted (0, 1 view, 2 light)
layout(location = 3) out vec4 out_cost;       // fetches_view, fetches_light, ray depth, 1

uniform sampler2D _pom_height;      // R32F or R16F depth D, LINEAR, CLAMP_TO_EDGE, no mips
uniform sampler2D _pom_albedo;      // RGB albedo, LINEAR, CLAMP_TO_EDGE
uniform sampler2D _pom_normal_map;  // baked unit normals for this depth_scale (normal_map)
uniform vec2 _pom_height_size;      // (W, H) texels
uniform mat4 _pom_view_proj;
uniform vec3 _pom_eye;              // world
uniform float _pom_patch_size;      // S, the patch's long side
uniform vec2 _pom_patch_extent;     // (Sx, Sy): the patch's world width and height
uniform vec2 _pom_patch_scale;      // (S / Sx, S / Sy): exactly (1, 1) on a square map
uniform float _pom_depth_scale;     // depth of the height volume in UV units
uniform vec3 _pom_light_dir;        // unit, world, toward the light
uniform float _pom_irradiance;      // E
uniform float _pom_light_radius;    // angular radius, radians
uniform int _pom_shadow_mode;       // 0 none, 1 hard, 2 soft
uniform float _pom_lod_distance;    // <= 0: LOD off
uniform vec2 _pom_uv_offset;        // method UV of the patch's uv (0, 0); 0 = off (tiled UVs)
uniform float _pom_depth_min;       // min and max of the depth map (early exits)
uniform float _pom_depth_max;
uniform sampler2D _pom_min_pyramid; // R32F min-depth pyramid, one mip level per level (quadtree)
uniform int _pom_pyramid_top;       // its last level (1 x 1)
uniform sampler2D _pom_cone_map;    // RG32F (depth D, relaxed cone ratio), LINEAR, CLAMP_TO_EDGE
#if POM_SURFACE
uniform vec2 _pom_uv_max;           // the surface's UV range is [0, _pom_uv_max]
uniform int _pom_wrap_u;            // 1: u is periodic (period _pom_uv_max.x); 0: discard
#endif

// ---- the one fetch counter ---------------------------------------------------------------
float _pom_fetch_count = 0.0;   // reset by main() before parallax() and before shadow()
int _pom_ticks = 0;             // loop iterations spent in this fragment
float _pom_entry_distance = 1.0;

// Methods work in the UV space of a surface whose patch starts at _pom_uv_offset (0 unless
// tiled UVs are stressed); every frame function that samples a texture maps back here.
vec2 _pom_patch_uv(vec2 uv) { return uv - _pom_uv_offset; }

// Where the map is sampled for a (patch) UV. The patch: the UV itself (clamp to edge). A
// curved surface: the tile-local UV, uv mod 1 with a positive whole number mapped to 1
// (study.core.surfaces.tile_local, what the truth mesh samples), so each tile clamps to its own
// edges, and a ray that crosses the seam (u < 0 or u > tile_u, a whole number) samples
// the map where the surface continues; the auxiliary maps are read the same way.
vec2 _pom_tile_local(vec2 uv) {
#if POM_SURFACE
    return mix(uv - floor(uv), uv - ceil(uv) + 1.0, greaterThan(uv, vec2(0.0)));
#else
    return uv;
#endif
}

// The tiles of a curved surface, for methods that walk one tile's cells (quadtree): the
// whole-number offset of the tile a UV lies in, so that uv - tileOf(uv) is its tile-local
// UV (always 0 on the patch), and whether the surface goes on at a UV: the patch ends at its
// edges; a curved surface covers [0, uv_max] and, where u wraps, goes on around its seam.
vec2 tileOf(vec2 uv) {
    vec2 p = _pom_patch_uv(uv);
    return p - _pom_tile_local(p);
}
bool surfaceContinues(vec2 uv) {
#if POM_SURFACE
    vec2 p = _pom_patch_uv(uv);
    bool inU = _pom_wrap_u != 0 || (p.x >= 0.0 && p.x <= _pom_uv_max.x);
    return inU && p.y >= 0.0 && p.y <= _pom_uv_max.y;
#else
    return false;
#endif
}

// Loop guard: the preprocessor appends `&& _pom_tick()` to every loop condition of a
// method file, so all loops of a fragment together run at most POM_LOOP_BUDGET times.
bool _pom_tick() {
    _pom_ticks += 1;
    return _pom_ticks <= POM_LOOP_BUDGET;
}

// The surface function D(uv): bilinear on texel centers, clamp to edge. Counts one fetch.
float fetchDepth(vec2 uv) {
    _pom_fetch_count += 1.0;
    return textureLod(_pom_height, _pom_tile_local(_pom_patch_uv(uv)), 0.0).r;
}

vec2 heightTexelSize() { return 1.0 / _pom_height_size; }

// A smoothed normal from the heightfield by central differences one texel apart (for a
// method that wants it as its METHOD_NORMAL; the frame's own is surfaceNormal); the
// tangent-space normal of z = -ds*D(u, v) in UV units is normalize(ds*dD/du, ds*dD/dv, 1)
// (the world normal on a square patch; the frame maps it to the world, see the header).
// These four taps are not ray fetches and are not counted.
vec3 heightNormal(vec2 uv, float depthScale) {
    vec2 h = heightTexelSize();
    uv = _pom_patch_uv(uv);
    float du = textureLod(_pom_height, _pom_tile_local(uv + vec2(h.x, 0.0)), 0.0).r
             - textureLod(_pom_height, _pom_tile_local(uv - vec2(h.x, 0.0)), 0.0).r;
    float dv = textureLod(_pom_height, _pom_tile_local(uv + vec2(0.0, h.y)), 0.0).r
             - textureLod(_pom_height, _pom_tile_local(uv - vec2(0.0, h.y)), 0.0).r;
    vec2 grad = vec2(du / (2.0 * h.x), dv / (2.0 * h.y));
    return normalize(vec3(depthScale * grad, 1.0));
}

// The exact gradient (dD/du, dD/dv) of the surface function at uv, per UV unit: the
// derivative of the bilinear patch of the cell the point lies in. With texel-center
// coordinates s = uv * (W, H) - 1/2 the cell's corners are the texels floor(s) and
// floor(s) + 1, clamped to the map (clamp to edge: in the border half-texel both corners
// along an axis are the same texel, so the gradient along it is 0). A point exactly on a
// cell boundary (s a whole number) belongs to the cell on its +u / +v side (floor), the
// cell cellCoord names. Four texelFetch taps, not ray fetches, not counted.
vec2 surfaceGradient(vec2 uv) {
    vec2 s = _pom_tile_local(_pom_patch_uv(uv)) * _pom_height_size - 0.5;
    vec2 c = floor(s);
    vec2 f = s - c;
    ivec2 top = ivec2(_pom_height_size) - 1;
    ivec2 lo = clamp(ivec2(c), ivec2(0), top);
    ivec2 hi = clamp(ivec2(c) + 1, ivec2(0), top);
    float d00 = texelFetch(_pom_height, lo, 0).r;
    float d10 = texelFetch(_pom_height, ivec2(hi.x, lo.y), 0).r;
    float d01 = texelFetch(_pom_height, ivec2(lo.x, hi.y), 0).r;
    float d11 = texelFetch(_pom_height, hi, 0).r;
    vec2 perTexel = vec2(mix(d10 - d00, d11 - d01, f.y), mix(d01 - d00, d11 - d10, f.x));
    return perTexel * _pom_height_size;
}

// The normal of a visible point: the exact normal of the surface function there,
// normalize(ds * dD/du, ds * dD/dv, 1), in the method's tangent space (UV units of the
// long side; the world normal on a square patch, mapped to the world by the frame on a
// non-square one and by surface_main on a curved surface). The frame uses it
// for the light-facing test and for shading unless the method defines METHOD_NORMAL.
vec3 surfaceNormal(vec2 uv, float depthScale) {
    return normalize(vec3(depthScale * surfaceGradient(uv), 1.0));
}

// The baked normal map (per texel center, same central differences), bilinear, renormalized.
vec3 normalMapNormal(vec2 uv) {
    vec3 n = textureLod(_pom_normal_map, _pom_tile_local(_pom_patch_uv(uv)), 0.0).xyz;
    return normalize(n);
}

int clampSteps(int n) { return clamp(n, 1, POM_MAX_STEPS); }

// LOD: with _pom_lod_distance > 0, step counts fall off as lod_distance / eye distance.
int lodSteps(int steps) {
    if (_pom_lod_distance <= 0.0) return steps;
    float f = min(1.0, _pom_lod_distance / max(_pom_entry_distance, 1e-6));
    return max(1, int(ceil(float(steps) * f)));
}

int shadowMode() { return _pom_shadow_mode; }          // 1 hard, 2 soft
float lightAngularRadius() { return _pom_light_radius; } // radians

// ---- the map's range and the auxiliary maps of the accelerated methods (pom_gl/accel.py) --
// The min and max depth are constants of the map (not fetches): a ray above mapMinDepth()
// cannot meet the surface, and a map with mapMaxDepth() <= mapMinDepth() is a plane.
float mapMinDepth() { return _pom_depth_min; }
float mapMaxDepth() { return _pom_depth_max; }

// Cell coordinates of a UV: s = uv * (W, H) + 1/2. Cell [ci, cj] = floor(s).yx spans the
// bilinear patch between texel centers [ci - 1 .. ci, cj - 1 .. cj] (clamped at the border).
vec2 cellCoord(vec2 uv) { return _pom_patch_uv(uv) * _pom_height_size + 0.5; }

// The min-depth pyramid: the shallowest depth of the surface over a node of 2^level x
// 2^level cells (level 0: one cell); 1 (never blocks) outside the pyramid. Counts one fetch.
int minPyramidTop() { return _pom_pyramid_top; }
float fetchMinDepth(ivec2 node, int level) {
    _pom_fetch_count += 1.0;
    int n = 1 << (_pom_pyramid_top - level);
    if (any(lessThan(node, ivec2(0))) || any(greaterThanEqual(node, ivec2(n)))) return 1.0;
    return texelFetch(_pom_min_pyramid, node, level).r;
}

// The four corner depths of a level-0 cell, (c00, c10, c01, c11) with c_xy at
// (s, t) = (cj + x, ci + y): one textureGather of the height texture, clamped to edge.
// Counts one fetch (one texture instruction, like a bilinear fetch of the same 4 texels).
vec4 fetchCellCorners(ivec2 cell) {
    _pom_fetch_count += 1.0;
    vec4 g = textureGather(_pom_height, vec2(cell) / _pom_height_size, 0);
    return vec4(g.w, g.z, g.x, g.y);
}

// (D(uv), relaxed cone ratio at uv): one bilinear fetch of the cone map. Counts one fetch.
vec2 fetchConeDepth(vec2 uv) {
    _pom_fetch_count += 1.0;
    return textureLod(_pom_cone_map, _pom_tile_local(_pom_patch_uv(uv)), 0.0).rg;
}

// ---- the base surface's curvature (curved surfaces only; docs/curved.md) ----------------
// (c_u, c_v) = (k_u Su^2, k_v Sv^2) / Sd: the normal curvatures along T and B in UV units,
// so that the surface lies (c_u du^2 + c_v dv^2) / 2 depth units (times 1 / depthScale)
// below the tangent plane at a UV offset (du, dv). 0 on the flat patch.
vec2 _pom_curvature = vec2(0.0);
vec2 surfaceCurvature() { return _pom_curvature; }

// ---- the method --------------------------------------------------------------------------
#include <method>

// The method's view search. A method that supports side entry (docs/methods.md, Side entry)
// defines the four-argument parallax: the ray is the same (it reaches depth d at
// uv - viewTS.xy / viewTS.z * depthScale * d) but the search starts at entryDepth, where the
// ray enters the height volume's box (0 on the top face). A file with the three-argument
// interface only is called on the top face (the renderer draws no sides for it).
vec3 _pom_parallax(vec2 uv, vec3 viewTS, float ds, float entryDepth) {
#if POM_METHOD_SIDE_ENTRY
    return parallax(uv, viewTS, ds, entryDepth);
#else
    return parallax(uv, viewTS, ds);
#endif
}

// ---- the shared end of both mains --------------------------------------------------------
// Light visibility (no march where the surface faces away from the light or the light is
// below the tangent plane), Lambertian shading and the four render targets. ``n`` is the
// world normal; ``lightTS`` the light direction in the method's tangent space; ``t`` the
// eye distance (written in patch sizes: eye distances of large worlds stay inside half-float
// range, 65504, with RGBA16F targets; the renderer scales it back by S).
void _pom_shade_and_write(vec2 uv, vec2 uvHit, float d, vec3 n, vec3 lightTS, float ds,
                          float t, float fetchesView) {
    float ndotl = dot(n, _pom_light_dir);
    float vis = 1.0;
    float fetchesLight = 0.0;
    bool viewOverBudget = _pom_ticks > POM_LOOP_BUDGET;  // before shadow() runs its loops
    if (_pom_shadow_mode != 0) {
        if (ndotl <= 0.0 || lightTS.z <= 0.0) {
            vis = 0.0;  // faces away from the light: no march
        } else {
            _pom_fetch_count = 0.0;
            vis = clamp(shadow(uvHit, d, lightTS, ds), 0.0, 1.0);
            fetchesLight = _pom_fetch_count;
            if (isnan(vis)) vis = 0.0;
        }
    }
    vec3 albedo = textureLod(_pom_albedo, _pom_tile_local(uv), 0.0).rgb;
    vec3 radiance = albedo / POM_PI * _pom_irradiance * max(ndotl, 0.0) * vis;
    out_uv_t_cov = vec4(uv, t / _pom_patch_size, 1.0);
    out_normal_vis = vec4(n, vis);
    // alpha: the loop budget ran out in parallax() (1), in shadow() (2), or not (0)
    out_radiance = vec4(radiance, viewOverBudget ? 1.0 : (_pom_ticks > POM_LOOP_BUDGET ? 2.0 : 0.0));
    out_cost = vec4(fetchesView, fetchesLight, d, 1.0);
}

// ---- main --------------------------------------------------------------------------------
#if POM_SURFACE
#include "surface_main.glsl"
#else
// A world direction (unit) as the method's tangent-space direction on the patch, and a
// method's normal as the world normal (the header's frame); the identity on a square map.
bool _pom_square() { return _pom_patch_scale == vec2(1.0); }
vec3 _pom_to_method(vec3 w) {
    if (_pom_square()) return w;
    vec3 m = vec3(w.xy * _pom_patch_scale, w.z);
    return m / length(m);
}
vec3 _pom_to_world_normal(vec3 n) {
    if (_pom_square()) return n;
    return normalize(vec3(n.xy * _pom_patch_scale, n.z));
}

// What both patch passes (the top quad and the volume's sides) do with a method's hit:
// discard it where the ray left the patch (silhouettes), else shade and write it, with
// gl_FragDepth at the hit (pixel depth offset).
void _pom_write_hit(vec3 hit, float S, float ds, float fetchesView) {
    vec2 uvHit = hit.xy;             // method UV space
    vec2 uv = _pom_patch_uv(uvHit);  // patch UV
    if (any(lessThan(uv, vec2(0.0))) || any(greaterThan(uv, vec2(1.0)))) discard;
    float d = clamp(hit.z, 0.0, 1.0);

#ifdef METHOD_NORMAL
    vec3 n = _pom_to_world_normal(methodNormal(uvHit, ds));
#else
    vec3 n = _pom_to_world_normal(surfaceNormal(uvHit, ds));
#endif

    // the marched point, its distance from the eye and its depth
    vec3 P = vec3((uv - 0.5) * _pom_patch_extent, -ds * S * d);
    float t = length(P - _pom_eye);
    vec4 clip = _pom_view_proj * vec4(P, 1.0);
    gl_FragDepth = clamp(0.5 * clip.z / clip.w + 0.5, 0.0, 1.0);

    _pom_shade_and_write(uv, uvHit, d, n, _pom_to_method(_pom_light_dir), ds, t, fetchesView);
}

#if POM_VOLUME_SIDE
// A fragment on a side of the height volume's box (Renderer.render(volume=True)): the ray
// enters at depth d0 > 0 on the patch's edge. The method searches from there; a ray that
// leaves the box without a hit is discarded (its UV leaves [0, 1]^2), and so is one whose
// entry point is at or below the surface (hit depth <= d0): it passes under the open
// surface, whose first hit is then on the underside (docs/conventions.md). gl_FragDepth is
// the hit's, so where faces overlap the nearest hit wins.
void main() {
    _pom_fetch_count = 0.0;
    _pom_ticks = 0;
    float S = _pom_patch_size;
    float ds = _pom_depth_scale;
    vec3 toEye = _pom_eye - v_world;
    if (!(dot(toEye, v_side_normal) > 0.0)) discard;  // a side seen from inside the box
    _pom_entry_distance = length(toEye);
    vec3 viewTS = _pom_to_method(toEye / _pom_entry_distance);
    if (!(viewTS.z > 0.0)) discard;  // a ray going up: it can only meet the underside
    vec2 uvEntry = v_world.xy / _pom_patch_extent + 0.5;
    // on the patch's edge exactly (the interpolated position rounds off it)
    if (v_side_normal.x != 0.0) uvEntry.x = v_side_normal.x > 0.0 ? 1.0 : 0.0;
    else uvEntry.y = v_side_normal.y > 0.0 ? 1.0 : 0.0;
    float d0 = ds > 0.0 ? clamp(-v_world.z / (ds * S), 0.0, 1.0) : 0.0;
    if (!(d0 > 0.0)) discard;        // the top edge: the top face's rays
    vec2 delta = viewTS.xy / viewTS.z * ds;
    vec2 uv0 = uvEntry + delta * d0 + _pom_uv_offset;  // where the ray is at depth 0

    vec3 hit = _pom_parallax(uv0, viewTS, ds, d0);
    float fetchesView = _pom_fetch_count;
    if (any(isnan(hit)) || any(isinf(hit))) discard;
    if (!(hit.z > d0)) discard;      // entered at or below the surface: the underside
    _pom_write_hit(hit, S, ds, fetchesView);
}
#else
void main() {
    _pom_fetch_count = 0.0;
    _pom_ticks = 0;
    float S = _pom_patch_size;
    float ds = _pom_depth_scale;
    vec2 uv0 = v_world.xy / _pom_patch_extent + 0.5 + _pom_uv_offset;
    vec3 toEye = _pom_eye - v_world;
    _pom_entry_distance = length(toEye);
    vec3 viewTS = _pom_to_method(toEye / _pom_entry_distance);
    if (!(viewTS.z > 0.0)) discard;  // the quad seen from below: the underside, no coverage

    vec3 hit = _pom_parallax(uv0, viewTS, ds, 0.0);
    float fetchesView = _pom_fetch_count;
    if (any(isnan(hit)) || any(isinf(hit))) discard;
    _pom_write_hit(hit, S, ds, fetchesView);
}
#endif  // POM_VOLUME_SIDE
#endif  // POM_SURFACE
