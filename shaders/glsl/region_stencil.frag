#version 450 core
// Paper step 2's stencil: texels outside the region are discarded, the rest write stencil 1.
// The discard is fine here (this shader is trivial); the expensive environment shader that runs
// next has no discard, so its early stencil test skips every texel outside the region.
layout(binding = 2, r8ui) uniform readonly uimage2DArray uRegion;
layout(binding = 3, r32ui) uniform readonly uimage2DArray uBlocks;
layout(location = 0) uniform int uFace;
layout(location = 1) uniform int uBlockSize; // 0: per texel
layout(location = 0) out vec4 outColor;

void main() {
    ivec2 t = ivec2(gl_FragCoord.xy);
    uint on = uBlockSize > 0 ? imageLoad(uBlocks, ivec3(t / uBlockSize, uFace)).r
                             : imageLoad(uRegion, ivec3(t, uFace)).r;
    if (on == 0u) {
        discard;
    }
    outColor = vec4(0.0);
}
