#version 450 core
// Stencil set-up for one cube face (paper step 2's stencil), fused with the widening of the
// marks: a texel is in the region if any texel of its 3x3 neighbourhood (wrapped across face
// edges) was marked, because a GL_LINEAR seamless lookup reads within one texel of the nearest
// one, and across an edge it reads the neighbour face. Texels outside the region are discarded,
// the rest write stencil 1 (an occlusion query around this draw counts them). The discard is
// fine here, this shader is trivial; the expensive environment shader that runs next has no
// discard, so its early stencil test skips every texel outside the region.
#include "cube.glsl"

layout(binding = 1, r8ui) uniform readonly uimage2DArray uMarks;
layout(binding = 2, r8ui) uniform readonly uimage2DArray uCoarse; // 16x16 cells touched
layout(binding = 3, r8ui) uniform readonly uimage2DArray uBlocks;
layout(location = 0) uniform int uFace;
layout(location = 1) uniform int uBlockSize; // 0: per texel
layout(location = 2) uniform int uSize;
layout(location = 0) out vec4 outColor;

void main() {
    ivec2 t = ivec2(gl_FragCoord.xy);
    bool on = false;
    if (uBlockSize > 0) {
        on = imageLoad(uBlocks, ivec3(t / uBlockSize, uFace)).r != 0u;
    } else if (imageLoad(uCoarse, ivec3(t / 16, uFace)).r != 0u) {
        // (A cell without a flag holds no texel of the widened region: one load decides.)
        // The texel itself first: inside the region most texels are marked directly.
        on = imageLoad(uMarks, ivec3(t, uFace)).r != 0u;
        bool inner = all(greaterThan(t, ivec2(0))) && all(lessThan(t, ivec2(uSize - 1)));
        for (int dy = -1; dy <= 1 && !on; ++dy) {
            for (int dx = -1; dx <= 1 && !on; ++dx) {
                ivec3 q = inner ? ivec3(t + ivec2(dx, dy), uFace)
                                : cubeWrapTexel(uFace, t + ivec2(dx, dy), uSize);
                on = imageLoad(uMarks, q).r != 0u;
            }
        }
    }
    if (!on) {
        discard;
    }
    outColor = vec4(0.0);
}
