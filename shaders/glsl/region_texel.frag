#version 450 core
// Region identification (paper steps 1-2), GPU half, when a mirror's region must be found before
// its map is made (its first frame, or forced): the mirrors' depth pass, drawn after the opaque
// objects with depth test LESS, also writes each fragment's nearest cube texel and mirror slot
// (region.glsl); the front-most fragment's values are what stay. The node reads them back and
// marks the texels, widened to the bilinear footprint, on the CPU (env_map.cpp). A plain colour
// write of two integers is the cheapest thing a CPU rasteriser can do per fragment: the image
// load/store marking it replaces cost more than generating a small map.
#include "region.glsl"
#include "mirror.glsl"
#include "surface.glsl"

in vec3 vRelPos;
in vec3 vNormal;
in vec2 vUv;
in vec3 vCheckerPos;

layout(location = 1) out uvec2 outTexel; // attachment 1 of the tile: RG32UI

void main() {
    vec3 v, n;
    float dist;
    surfaceFrame(vRelPos, vNormal, v, n, dist);
    outTexel = regionTexel(mirrorReflection(v, n));
}
