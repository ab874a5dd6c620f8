#version 450 core
// Region identification (paper step 2) in the fragment stage: each visible fragment of the
// mirror marks the cube texel its reflection vector falls in. The mirror is drawn with depth
// test EQUAL against a depth pre-pass of the whole scene, and early fragment tests are forced:
// with image stores a shader would otherwise run (and mark) before the depth test, so hidden
// mirror pixels would mark too. One or two stores per fragment; widening the marks to the
// bilinear footprint happens once per cube texel in the stencil set-up, not per fragment.
layout(early_fragment_tests) in;
#include "cube.glsl"
#include "mirror.glsl"
#include "surface.glsl"

in vec3 vRelPos;
in vec3 vNormal;
in vec2 vUv;
in vec3 vCheckerPos;

layout(binding = 1, r8ui) uniform uimage2DArray uMarks;  // res x res x 6
layout(binding = 2, r8ui) uniform uimage2DArray uCoarse; // res/16 x res/16 x 6
layout(binding = 3, r8ui) uniform uimage2DArray uBlocks; // res/k x res/k x 6
layout(location = 20) uniform int uSize;
layout(location = 21) uniform int uBlockSize; // 0: texel granularity

const int kCoarse = 16; // texels per bounds cell (see env_map.cpp)

// Neighbouring pixels mostly hit the same texel: a load is cheaper than a store on llvmpipe,
// so a store happens only for a texel not marked yet. (Racing fragments may both store 1:
// harmless.)
void markOnce(ivec3 p, int which) {
    if (which == 0) {
        if (imageLoad(uMarks, p).r == 0u) {
            imageStore(uMarks, p, uvec4(1u));
        }
    } else if (which == 1) {
        if (imageLoad(uCoarse, p).r == 0u) {
            imageStore(uCoarse, p, uvec4(1u));
        }
    } else if (imageLoad(uBlocks, p).r == 0u) {
        imageStore(uBlocks, p, uvec4(1u));
    }
}

void flagCells(ivec3 t) {
    markOnce(ivec3(t.xy / kCoarse, t.z), 1);
    if (uBlockSize > 0) {
        markOnce(ivec3(t.xy / uBlockSize, t.z), 2);
    }
}

void main() {
    vec3 v, n;
    float dist;
    surfaceFrame(vRelPos, vNormal, v, n, dist);
    int face;
    vec2 st;
    cubeSelect(mirrorReflection(v, n), face, st);
    ivec2 t = clamp(ivec2(floor(st * float(uSize))), ivec2(0), ivec2(uSize - 1));
    markOnce(ivec3(t, face), 0);
    // The 3x3 neighbourhood the dilation will add touches at most the cells of its four
    // corners (cells are at least 8 texels wide), wrapped across face edges where it leaves
    // the face. Only fragments near a cell border pay for more than one store.
    ivec2 cell = t / kCoarse;
    ivec2 lo = (t - 1) / kCoarse, hi = (t + 1) / kCoarse;
    bool inner = all(greaterThan(t, ivec2(0))) && all(lessThan(t, ivec2(uSize - 1)));
    bool oneCell = inner && lo == cell && hi == cell;
    if (uBlockSize > 0) {
        oneCell = oneCell && (t - 1) / uBlockSize == t / uBlockSize &&
                  (t + 1) / uBlockSize == t / uBlockSize;
    }
    if (oneCell) {
        flagCells(ivec3(t, face));
        return;
    }
    flagCells(ivec3(t, face));
    for (int dy = -1; dy <= 1; dy += 2) {
        for (int dx = -1; dx <= 1; dx += 2) {
            flagCells(cubeWrapTexel(face, t + ivec2(dx, dy), uSize));
        }
    }
    // Edge midpoints too: across a face edge the wrapped strip can turn a corner.
    flagCells(cubeWrapTexel(face, t + ivec2(-1, 0), uSize));
    flagCells(cubeWrapTexel(face, t + ivec2(1, 0), uSize));
    flagCells(cubeWrapTexel(face, t + ivec2(0, -1), uSize));
    flagCells(cubeWrapTexel(face, t + ivec2(0, 1), uSize));
}
