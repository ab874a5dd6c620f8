// The region pass's per-fragment output, shared by region_texel.frag and the mirror's shading
// (verify after shading): the cube texel nearest the lookup along `r` and the mirror's slot.
// regionTexel (the reduced-rate guess, RG32UI: the slot's word also carries the reach) packs the
// texel as x | y << 13 | face << 26 (13 bits hold a coordinate of a face of at most 8192
// texels). regionTexelPacked (identify first and the verification, R32UI: half the bytes to
// write, read back and scan of every mirror pixel) packs x | y << b | face << 2b | slot << 2b+3,
// b = the bits a coordinate needs (regionCoordBits; EnvProbe::texelBits on the CPU). The slot
// is 0 in the cleared background.
// The shader's face selection may differ from the sampler's by a rounding step at a texel or
// face boundary; the CPU's 3x3 widening covers the bilinear footprint either way.
#include "cube.glsl"

layout(location = 12) uniform uint uMirrorSlot; // which mirror: its probe's slot (1, 2, ...)
layout(location = 13) uniform int uEnvSize;     // cube face size in texels

int regionCoordBits() {
    return findMSB(uEnvSize - 1) + 1; // findMSB(0) is -1: a 1-texel face needs no bits
}

uint regionTexelPacked(vec3 r) {
    int face;
    vec2 st;
    cubeSelect(r, face, st);
    ivec2 t = clamp(ivec2(floor(st * float(uEnvSize))), ivec2(0), ivec2(uEnvSize - 1));
    int b = regionCoordBits();
    return uint(t.x) | (uint(t.y) << b) | (uint(face) << (2 * b)) | (uMirrorSlot << (2 * b + 3));
}

uvec2 regionTexel(vec3 r) {
    int face;
    vec2 st;
    cubeSelect(r, face, st);
    ivec2 t = clamp(ivec2(floor(st * float(uEnvSize))), ivec2(0), ivec2(uEnvSize - 1));
    return uvec2(uint(t.x) | (uint(t.y) << 13) | (uint(face) << 26), uMirrorSlot);
}
