#version 450 core
// Region identification, step 2 of the paper: every tile pixel whose front surface is this
// mirror marks the cube texel its reflection vector falls in (nearest texel; the dilate pass
// widens it to the bilinear footprint). Per-face marked bounds go to `uBounds` so later passes
// touch only the rectangle that matters; border texels also extend the neighbour face's bounds,
// because dilation crosses the edge.
#include "cube.glsl"

layout(local_size_x = 8, local_size_y = 8) in;
layout(binding = 0, rgba32f) uniform readonly image2D uReflections; // xyz = r, w = mirror slot+1
layout(binding = 1, r8ui) uniform writeonly uimage2DArray uMarks;
layout(std430, binding = 0) buffer Bounds {
    // per face: minX, minY, maxX, maxY, nearest-texel marks
    uint uBounds[6 * 5];
};
layout(location = 0) uniform int uSlot; // mirror slot + 1
layout(location = 1) uniform int uSize; // cube face size in texels

void extend(ivec3 t) {
    atomicMin(uBounds[t.z * 5 + 0], uint(t.x));
    atomicMin(uBounds[t.z * 5 + 1], uint(t.y));
    atomicMax(uBounds[t.z * 5 + 2], uint(t.x));
    atomicMax(uBounds[t.z * 5 + 3], uint(t.y));
}

void main() {
    ivec2 p = ivec2(gl_GlobalInvocationID.xy);
    if (any(greaterThanEqual(p, imageSize(uReflections)))) {
        return;
    }
    vec4 r = imageLoad(uReflections, p);
    if (int(r.w + 0.5) != uSlot) {
        return;
    }
    int face;
    vec2 st;
    cubeSelect(r.xyz, face, st);
    ivec2 t = clamp(ivec2(floor(st * float(uSize))), ivec2(0), ivec2(uSize - 1));
    imageStore(uMarks, ivec3(t, face), uvec4(1u));
    atomicAdd(uBounds[face * 5 + 4], 1u);
    extend(ivec3(t, face));
    if (t.x == 0 || t.y == 0 || t.x == uSize - 1 || t.y == uSize - 1) {
        for (int dy = -1; dy <= 1; ++dy) {
            for (int dx = -1; dx <= 1; ++dx) {
                ivec2 q = t + ivec2(dx, dy);
                if (any(lessThan(q, ivec2(0))) || any(greaterThanEqual(q, ivec2(uSize)))) {
                    ivec3 w = cubeWrapTexel(face, q, uSize);
                    extend(w);
                    atomicAdd(uBounds[w.z * 5 + 4], 1u);
                }
            }
        }
    }
}
