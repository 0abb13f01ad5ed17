// Normal mapping (baseline)
//
// Source: J. Cohen, M. Olano, D. Manocha, "Appearance-Preserving Simplification",
// SIGGRAPH 1998; P. Cignoni et al., "A general method for preserving attribute values on
// simplified meshes", IEEE Visualization 1998.
//
// The visible point is the entry point (no parallax); the shading normal is read from a
// normal map baked from the heightfield (unit normals at texel centers by the same central
// differences, for this render's depth_scale), filtered bilinearly and renormalized; it
// differs from bump mapping only in where the derivative is taken and what is filtered.
// No self-shadowing. The normal-map read is not a height fetch.
//
// Parameters: none.
// Main parameter: none

#define METHOD_NORMAL

vec3 parallax(vec2 uv, vec3 viewTS, float depthScale) {
    return vec3(uv, 0.0);
}

vec3 methodNormal(vec2 uv, float depthScale) {
    return normalMapNormal(uv);
}

float shadow(vec2 uv, float depth, vec3 lightTS, float depthScale) {
    return 1.0;
}
