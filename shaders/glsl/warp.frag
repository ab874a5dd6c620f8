#version 450 core
// The PA99's job on the GPU: each projector pixel fetches its colour from the rendered tile at
// the position the warp table gives, scaled by the table's confidence; off-screen pixels (NaN
// or confidence 0) go black.
layout(binding = 0) uniform sampler2D uTile; // the rendered tile, display-encoded
layout(binding = 1) uniform sampler2D uLut;  // rgb32f: u, v (top-left origin), confidence
layout(location = 0) out vec4 outColor;

void main() {
    // gl_FragCoord's rows run bottom-up; the table's top-down, like the tile image.
    ivec2 size = textureSize(uLut, 0);
    ivec2 p = ivec2(gl_FragCoord.xy);
    vec3 w = texelFetch(uLut, ivec2(p.x, size.y - 1 - p.y), 0).rgb;
    if (isnan(w.x) || isnan(w.y) || !(w.z > 0.0)) {
        outColor = vec4(0.0, 0.0, 0.0, 1.0);
        return;
    }
    vec3 c = texture(uTile, vec2(w.x, 1.0 - w.y)).rgb;
    outColor = vec4(c * clamp(w.z, 0.0, 1.0), 1.0);
}
