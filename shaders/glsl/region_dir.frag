#version 450 core
// Region identification (paper steps 1-2), GPU half: the mirrors' depth pass, drawn after the
// opaque objects with depth test LESS, also writes each fragment's reflection vector (the one
// its shading will look up) and its mirror's slot; the front-most fragment's values are what
// stay. The node reads these directions back and marks the cube texels on the CPU
// (env_map.cpp). A plain colour write is the cheapest thing a CPU rasteriser can do per
// fragment: the image load/store marking it replaces cost more than generating a small map.
#include "mirror.glsl"
#include "surface.glsl"

in vec3 vRelPos;
in vec3 vNormal;
in vec2 vUv;
in vec3 vCheckerPos;

layout(location = 1) out vec4 outDirection; // attachment 1 of the tile: RGBA32F
layout(location = 12) uniform float uMirrorSlot; // which mirror: its probe's slot (1, 2, ...)

void main() {
    vec3 v, n;
    float dist;
    surfaceFrame(vRelPos, vNormal, v, n, dist);
    // w tells the mirrors apart, and from the cleared background (w = 0).
    outDirection = vec4(mirrorReflection(v, n), uMirrorSlot);
}
