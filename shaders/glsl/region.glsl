// The region pass's per-fragment output, shared by region_texel.frag (identify first) and the
// mirror's shading (verify after shading): the cube texel nearest the lookup along `r` and the
// mirror's slot, packed as x | y << 13 | face << 26 (faces are at most 4096 texels, so 13 bits
// hold a coordinate; the CPU unpacks with shifts). The slot is 0 in the cleared background.
// The shader's face selection may differ from the sampler's by a rounding step at a texel or
// face boundary; the CPU's 3x3 widening covers the bilinear footprint either way.
#include "cube.glsl"

layout(location = 12) uniform uint uMirrorSlot; // which mirror: its probe's slot (1, 2, ...)
layout(location = 13) uniform int uEnvSize;     // cube face size in texels

uvec2 regionTexel(vec3 r) {
    int face;
    vec2 st;
    cubeSelect(r, face, st);
    ivec2 t = clamp(ivec2(floor(st * float(uEnvSize))), ivec2(0), ivec2(uEnvSize - 1));
    return uvec2(uint(t.x) | (uint(t.y) << 13) | (uint(face) << 26), uMirrorSlot);
}
