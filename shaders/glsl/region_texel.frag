#version 450 core
// Region identification (paper steps 1-2), GPU half: the mirrors' depth pass, drawn after the
// opaque objects with depth test LESS, also writes for each fragment the cube texel nearest to
// the reflection vector its shading will look up, and its mirror's slot; the front-most
// fragment's values are what stay. The node reads these back and marks the texels, widened to
// the bilinear footprint, on the CPU (env_map.cpp). A plain colour write of two integers is the
// cheapest thing a CPU rasteriser can do per fragment: the image load/store marking it replaces
// cost more than generating a small map.
#include "cube.glsl"
#include "mirror.glsl"
#include "surface.glsl"

in vec3 vRelPos;
in vec3 vNormal;
in vec2 vUv;
in vec3 vCheckerPos;

layout(location = 1) out uvec2 outTexel;         // attachment 1 of the tile: RG32UI
layout(location = 12) uniform uint uMirrorSlot;  // which mirror: its probe's slot (1, 2, ...)
layout(location = 13) uniform int uEnvSize;      // cube face size in texels

void main() {
    vec3 v, n;
    float dist;
    surfaceFrame(vRelPos, vNormal, v, n, dist);
    int face;
    vec2 st;
    // The shader's selection may differ from the sampler's by a rounding step at a texel or
    // face boundary; the 3x3 widening on the CPU covers the bilinear footprint either way.
    cubeSelect(mirrorReflection(v, n), face, st);
    ivec2 t = clamp(ivec2(floor(st * float(uEnvSize))), ivec2(0), ivec2(uEnvSize - 1));
    // x = texel column | row << 13 | face << 26 (faces are at most 4096 texels: 13 bits hold a
    // coordinate with room to spare, and the CPU unpacks with shifts); y = the slot, 0 in the
    // cleared background.
    outTexel = uvec2(uint(t.x) | (uint(t.y) << 13) | (uint(face) << 26), uMirrorSlot);
}
