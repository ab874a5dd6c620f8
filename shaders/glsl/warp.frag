#version 450 core
// The PA99's job on the GPU: each projector pixel fetches its colour from the rendered tile at
// the position the warp table gives, scaled by the table's confidence; off-screen pixels (NaN or
// infinite coordinates, confidence 0) go black. Filtering and the confidence scale work in
// linear light, as light adds up on the screen (and as calibration::warpOnCpu does): uTile is
// an sRGB view of the tile, so the sampler decodes each texel before the bilinear weights
// apply; the result is encoded again for the projector.
#include "output.glsl"

layout(binding = 0) uniform sampler2D uTile; // the rendered tile through an SRGB8_ALPHA8 view
layout(binding = 1) uniform sampler2D uLut;  // rgba32f: u, v (top-left origin), confidence
layout(location = 0) out vec4 outColor;

void main() {
    // gl_FragCoord's rows run bottom-up; the table's top-down, like the tile image.
    ivec2 size = textureSize(uLut, 0);
    ivec2 p = ivec2(gl_FragCoord.xy);
    vec3 w = texelFetch(uLut, ivec2(p.x, size.y - 1 - p.y), 0).rgb;
    if (any(isnan(w.xy)) || any(isinf(w.xy)) || !(w.z > 0.0)) {
        outColor = vec4(0.0, 0.0, 0.0, 1.0);
        return;
    }
    vec3 linear = texture(uTile, vec2(w.x, 1.0 - w.y)).rgb;
    outColor = vec4(encodeSrgb(linear * clamp(w.z, 0.0, 1.0)), 1.0);
}
