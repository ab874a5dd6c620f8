#version 450 core
// Widens the nearest-texel marks to everything a GL_LINEAR seamless lookup can read: a bilinear
// footprint lies within one texel of the nearest texel, and across an edge it reads the
// neighbour face, so a texel is in the region if any texel of its 3x3 neighbourhood (wrapped
// across faces) is marked. Runs over one face's marked bounds only. Also flags the k x k blocks
// that contain region texels, for the block granularities.
#include "cube.glsl"

layout(local_size_x = 8, local_size_y = 8) in;
layout(binding = 1, r8ui) uniform readonly uimage2DArray uMarks;
layout(binding = 2, r8ui) uniform writeonly uimage2DArray uRegion;
layout(binding = 3, r32ui) uniform uimage2DArray uBlocks;
layout(std430, binding = 1) buffer Counts {
    uint uRegionTexels[6];
    uint uRegionBlocks[6];
};
layout(location = 0) uniform int uFace;
layout(location = 1) uniform int uSize;
layout(location = 2) uniform ivec4 uRect; // x0, y0, x1, y1 inclusive
layout(location = 3) uniform int uBlockSize; // 0: no block flags

void main() {
    ivec2 t = uRect.xy + ivec2(gl_GlobalInvocationID.xy);
    if (any(greaterThan(t, uRect.zw))) {
        return;
    }
    bool marked = false;
    for (int dy = -1; dy <= 1 && !marked; ++dy) {
        for (int dx = -1; dx <= 1 && !marked; ++dx) {
            ivec3 q = cubeWrapTexel(uFace, t + ivec2(dx, dy), uSize);
            marked = imageLoad(uMarks, q).r != 0u;
        }
    }
    if (!marked) {
        return;
    }
    imageStore(uRegion, ivec3(t, uFace), uvec4(1u));
    atomicAdd(uRegionTexels[uFace], 1u);
    if (uBlockSize > 0) {
        ivec3 b = ivec3(t / uBlockSize, uFace);
        if (imageAtomicExchange(uBlocks, b, 1u) == 0u) {
            atomicAdd(uRegionBlocks[uFace], 1u);
        }
    }
}
