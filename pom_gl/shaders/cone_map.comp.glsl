#version 450 core
// The relaxed cone map (pom_gl/accel.py relaxed_cone_map), one invocation per texel A.
//
// ratio(A) = min over exit texels q with D(q) < D(A) of |o|_uv / (D(A) - D(q)), capped at
// max_ratio (o = q - a in texels; exit: |o_x| dD_x(q) + |o_y| dD_y(q) > slope * D(q), the
// one-sided differences toward o). Instead of visiting every texel, a depth-first walk of
// a pyramid of exits (pom_gl/accel.py exit_pyramid: per node and quadrant of o, the
// shallowest texel that can be an exit and the least distance |o| at which any of them can
// be one, its reach) visits a node only while it could still undercut the ratio found so
// far: max(|o|_uv, reach / max(W, H)) >= ratio (D(A) - nodeMin) prunes it, and so does a
// node whose farthest texel is within the reach. The child on A's side is walked first, so
// good ratios are found early. The leaf test is the reference's, in the same float32
// operations (`precise`: no fused multiply-add), and |o|_uv is rounded from double, as
// numpy computes it, so the walk returns the reference's minimum (the bounds only prune,
// with a margin for rounding).
//
// Passes, coarse to fine (pom_gl/accel.py CONE_SEED_STRIDES): a pass computes the texels at
// multiples of `stride` and stores, besides the ratio, the exit that gave it (argImg). A
// pass with seedStride > 0 first evaluates, for A, the exits found for the 2 x 2 texels of
// the previous pass (at multiples of seedStride) around A: neighbours mostly share their
// limiting exit, so the walk starts with a ratio at or near A's own and prunes most nodes
// at once (nodes visited per texel on fbm: 176 instead of 370 at 512^2, 260 instead of 707
// at 1024^2, the coarse passes included). A seed is a real candidate of A (the same
// leaf test), so the minimum does not change; texels the previous pass computed are kept.

layout(local_size_x = 8, local_size_y = 8) in;

layout(r32f, binding = 0) uniform readonly image2D depthImg;   // D, (W, H)
layout(rgba32f, binding = 1) uniform readonly image2D diffImg;  // dD +x, -x, +y, -y
layout(r32f, binding = 2) uniform writeonly image2D ratioImg;
uniform sampler2D exitDepth;    // P x P, mip k over 2^k x 2^k texels, one channel per
uniform sampler2D exitReach;    // quadrant of o: min exit depth, min reach (texels, |o|)
uniform int levels;             // mip count: P = 2^(levels - 1)
uniform float maxRatio;
uniform float slope;            // 1: Policarpo's exits (rays from the column's top)
uniform ivec2 origin;           // offset of this dispatch's tile, in this pass's texels
uniform int stride;             // this pass computes texel A = (invocation + origin) * stride
uniform int seedStride;         // the previous pass's stride; 0: no previous pass
// per texel of a pass: its ratio's exit q, x | y << 16; -1: none (ratio = max_ratio)
layout(r32i, binding = 3) uniform iimage2D argImg;

const int STACK = 48;  // 3 per level + 4: maps up to 8192^2

// The candidate ratio of exit q for texel A (the reference's float32 operations), or a
// value above any cap where q is no exit below A.
float candidate(ivec2 a, float dA, ivec2 q, ivec2 size) {
    ivec2 o = q - a;
    vec4 dd = imageLoad(diffImg, q);
    precise float fx = o.x > 0 ? dd.x : dd.y;
    precise float fy = o.y > 0 ? dd.z : dd.w;
    precise float lhs = float(abs(o.x)) * fx;
    precise float rhs = float(abs(o.y)) * fy;
    precise float sum = lhs + rhs;
    float dq = imageLoad(depthImg, q).r;
    precise float rise = dA - dq;
    if (sum > slope * dq && rise > 0.0) {
        // |o|_uv rounded from double, as numpy computes it
        float dist = float(length(dvec2(o) / dvec2(size)));
        precise float cand = dist / rise;
        return cand;
    }
    return 3.0e38;
}

void main() {
    ivec2 size = imageSize(depthImg);
    ivec2 a = (ivec2(gl_GlobalInvocationID.xy) + origin) * stride;
    if (a.x >= size.x || a.y >= size.y) return;
    if (seedStride > 0 && a % seedStride == ivec2(0)) return;  // the previous pass's
    float dA = imageLoad(depthImg, a).r;
    float best = maxRatio;
    int arg = -1;
    if (seedStride > 0) {
        ivec2 c0 = (a / seedStride) * seedStride;
        for (int j = 0; j < 2; j++) {
            for (int i = 0; i < 2; i++) {
                ivec2 c = c0 + ivec2(i, j) * seedStride;
                if (c.x >= size.x || c.y >= size.y) continue;
                int s = imageLoad(argImg, c).r;
                if (s < 0) continue;
                float cand = candidate(a, dA, ivec2(s & 65535, s >> 16), size);
                if (cand < best) { best = cand; arg = s; }
            }
        }
    }
    // stack of nodes, packed: x | y << 13 | level << 26 (x, y < 8192 at level 0)
    int stack[STACK];
    int top = 0;
    stack[top++] = (levels - 1) << 26;
    float invLong = 1.0 / float(max(size.x, size.y));
    vec2 fsize = vec2(size);
    while (top > 0) {
        int node0 = stack[--top];
        ivec3 n = ivec3(node0 & 8191, (node0 >> 13) & 8191, node0 >> 26);
        int span = 1 << n.z;
        ivec2 lo = n.xy * span;
        ivec2 hi = lo + span - 1;
        // the quadrants of o = q - a this node's texels lie in (o_x = 0: either)
        bvec2 neg = lessThan(lo, a);
        bvec2 pos = greaterThanEqual(hi, a);
        vec4 dq = texelFetch(exitDepth, n.xy, n.z);
        vec4 rq = texelFetch(exitReach, n.xy, n.z);
        vec2 node = vec2(2.0, 1e30);
        if (pos.x && pos.y) node = min(node, vec2(dq.x, rq.x));
        if (neg.x && pos.y) node = min(node, vec2(dq.y, rq.y));
        if (pos.x && neg.y) node = min(node, vec2(dq.z, rq.z));
        if (neg.x && neg.y) node = min(node, vec2(dq.w, rq.w));
        float headroom = dA - node.x;
        if (!(headroom > 0.0)) continue;
        ivec2 far = max(abs(lo - a), abs(hi - a));
        if (length(vec2(far)) * 1.0001 <= node.y) continue;  // every texel too near to exit
        ivec2 gap = max(max(lo - a, a - hi), ivec2(0));
        // a lower bound of |o|_uv over the node (float, shrunk: it only prunes)
        float near = max(length(vec2(gap) / fsize) * 0.9999, node.y * invLong);
        if (near >= best * headroom * 1.0001) continue;  // margin: float rounding
        if (n.z == 0) {
            if (n.xy == a) continue;
            float cand = candidate(a, dA, n.xy, size);
            if (cand < best) { best = cand; arg = n.x | (n.y << 16); }
            continue;
        }
        // children: the one on a's side of the node's middle is walked first, the
        // opposite one last (pushed first)
        int half_ = span >> 1;
        ivec2 side = ivec2(greaterThanEqual(a, lo + half_));  // a's side, 0 or 1 per axis
        int l = (n.z - 1) << 26;
        ivec2 c0 = n.xy * 2;
        ivec2 c;
        c = c0 + (1 - side); stack[top++] = c.x | (c.y << 13) | l;
        c = c0 + ivec2(side.x, 1 - side.y); stack[top++] = c.x | (c.y << 13) | l;
        c = c0 + ivec2(1 - side.x, side.y); stack[top++] = c.x | (c.y << 13) | l;
        c = c0 + side; stack[top++] = c.x | (c.y << 13) | l;
    }
    imageStore(ratioImg, a, vec4(best));
    imageStore(argImg, a, ivec4(arg));
}
