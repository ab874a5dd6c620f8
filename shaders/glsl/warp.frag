#version 450 core
// The PA99's job on the GPU: each projector pixel fetches its colour from the rendered tile at
// the position the warp table gives, scaled by the table's confidence; off-screen pixels (NaN or
// infinite coordinates, confidence 0) go black. Filtering and the confidence scale work in
// linear light, as light adds up on the screen (and as calibration::warpOnCpu does): uTile is
// an sRGB view of the tile, so the sampler decodes each texel before the bilinear weights
// apply; the result is encoded again for the projector.
//
// COLOUR (display::ColourCorrection, only when it is not the identity): in the same pass, the
// linear colour goes through the projector's gamut matrix, its blend (alpha) and black lift
// (beta) maps, then its inverse transfer curve (TRANSFER; else the sRGB encode), and is
// dithered before the 8-bit framebuffer rounds it, so that the blend ramps show no 8-bit steps.
//
// MESH (warp_mesh = N): the entry comes interpolated from warp_mesh.vert's vertices instead of
// the per-pixel table; the colour maps stay per pixel.
#include "output.glsl"

layout(binding = 0) uniform sampler2D uTile; // the rendered tile through an SRGB8_ALPHA8 view
#ifdef MESH
layout(location = 0) in vec3 vWarp;
#else
layout(binding = 1) uniform sampler2D uLut; // rgba32f: u, v (top-left origin), confidence
#endif
#ifdef COLOUR
layout(binding = 2) uniform sampler2D uBlend; // rg32f: alpha, beta; rows as uLut's
layout(location = 0) uniform mat3 uMatrix;    // target gamut -> this projector's primaries
#ifdef TRANSFER
layout(binding = 3) uniform sampler2D uTransfer; // rgba32f, N x 1: drive value per channel
#endif
#endif
layout(location = 0) out vec4 outColor;

#ifdef COLOUR
#ifdef TRANSFER
// Linear interpolation between entries at i / (N - 1), as display::driveOf does; fetched, not
// filtered, so the weights have float precision whatever the driver's filter precision.
float transferOf(float l, int channel) {
    int n = textureSize(uTransfer, 0).x;
    float x = clamp(l, 0.0, 1.0) * float(n - 1);
    int i = min(int(x), n - 2);
    float f = x - float(i);
    return mix(texelFetch(uTransfer, ivec2(i, 0), 0)[channel],
               texelFetch(uTransfer, ivec2(i + 1, 0), 0)[channel], f);
}
#endif

// 4x4 Bayer threshold in (-0.5, 0.5) of an output step: ordered dithering, the same pattern
// every frame, so a still image does not shimmer.
float bayer4(ivec2 p) {
    const float m[16] = float[16](0.0, 8.0, 2.0, 10.0, 12.0, 4.0, 14.0, 6.0, 3.0, 11.0, 1.0, 9.0,
                                  15.0, 7.0, 13.0, 5.0);
    return (m[(p.y & 3) * 4 + (p.x & 3)] + 0.5) / 16.0 - 0.5;
}
#endif

void main() {
    // gl_FragCoord's rows run bottom-up; the table's top-down, like the tile image.
    ivec2 p = ivec2(gl_FragCoord.xy);
#ifdef MESH
    vec3 w = vWarp;
#else
    ivec2 size = textureSize(uLut, 0);
    ivec2 q = ivec2(p.x, size.y - 1 - p.y);
    vec3 w = texelFetch(uLut, q, 0).rgb;
#endif
    if (any(isnan(w.xy)) || any(isinf(w.xy)) || !(w.z > 0.0)) {
        outColor = vec4(0.0, 0.0, 0.0, 1.0);
        return;
    }
    vec3 linear = texture(uTile, vec2(w.x, 1.0 - w.y)).rgb * clamp(w.z, 0.0, 1.0);
#ifdef COLOUR
#ifdef MESH
    ivec2 q = ivec2(p.x, textureSize(uBlend, 0).y - 1 - p.y);
#endif
    vec2 ab = texelFetch(uBlend, q, 0).rg;
    vec3 l = clamp(uMatrix * linear, 0.0, 1.0) * ab.x * (1.0 - ab.y) + ab.y;
#ifdef TRANSFER
    vec3 drive = vec3(transferOf(l.r, 0), transferOf(l.g, 1), transferOf(l.b, 2));
#else
    vec3 drive = encodeSrgb(l);
#endif
    outColor = vec4(clamp(drive + bayer4(p) / 255.0, 0.0, 1.0), 1.0);
#else
    outColor = vec4(encodeSrgb(linear), 1.0);
#endif
}
