#version 450 core
// Region identification (paper steps 1-2), GPU half. Two variants:
//   (default)       identify first, at the tile's full rate: the mirrors' depth pass, drawn
//                   after the opaque objects with depth test LESS, also writes each fragment's
//                   nearest cube texel and mirror slot (region.glsl); the front-most fragment's
//                   values are what stay. The node reads them back and marks the texels,
//                   widened to the bilinear footprint, on the CPU (env_map.cpp).
//   SAMPLE_RADIUS   the reduced-rate guess: drawn into a framebuffer 1/step of the tile's size
//                   each way, every fragment stands for a step x step block of tile pixels and
//                   adds, above the slot's 8 bits, how many texels the lookups of that block
//                   may lie from its own (see below). The guess needs no proof: the mirror's
//                   shading checks every lookup and repairs a miss.
// A plain colour write of two integers is the cheapest thing a CPU rasteriser can do per
// fragment: the image load/store marking it replaces cost more than generating a small map.
#include "region.glsl"
#include "mirror.glsl"
#include "surface.glsl"

in vec3 vRelPos;
in vec3 vNormal;
in vec2 vUv;
in vec3 vCheckerPos;

layout(location = 1) out uvec2 outTexel; // RG32UI

void main() {
    vec3 v, n;
    float dist;
    surfaceFrame(vRelPos, vNormal, v, n, dist);
    vec3 r = mirrorReflection(v, n);
    outTexel = regionTexel(r);
#if defined(SAMPLE_RADIUS)
    // The lookup's change to the next sample in x and y (quad differences, one pixel of the
    // low-rate frame apart): the block's own lookups lie within about half of each of the
    // sample's (no proof: curvature and silhouettes may reach further, and the shading's
    // verification repairs what they miss). Texels per radian at face
    // coordinates (u, v) are at most (1 + u^2 + v^2) res / 2 (the gnomonic map's radial
    // stretch).
    vec3 a = abs(r);
    float ma = max(a.x, max(a.y, a.z));
    float stretch = dot(a, a) / (ma * ma);
    float spread = 0.5 * (length(dFdx(r)) + length(dFdy(r)));
    // NaN or huge (a helper pixel past a silhouette): the largest radius.
    float texels = spread < 1e3 ? min(spread * stretch * 0.5 * float(uEnvSize), 255.0) : 255.0;
    outTexel.y |= uint(ceil(texels)) << 8;
#endif
}
