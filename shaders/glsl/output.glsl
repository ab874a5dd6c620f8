// Linear radiance -> sRGB-encoded display value. Done in the shader (not with an sRGB
// framebuffer) so the stored bytes are the same on every driver and readbacks need no decode.

// Identity below the knee, then an exponential shoulder that reaches 1 asymptotically and is
// C1 at the knee: scene colours authored in [0, 0.8] come out as authored, highlights and the
// sun roll off instead of clipping hue.
vec3 toneMap(vec3 c) {
    const float knee = 0.8;
    vec3 over = max(c - knee, 0.0);
    vec3 shoulder = knee + (1.0 - knee) * (1.0 - exp(-over / (1.0 - knee)));
    return mix(c, shoulder, step(knee, c));
}

vec3 encodeSrgb(vec3 c) {
    c = clamp(c, 0.0, 1.0);
    vec3 lo = c * 12.92;
    vec3 hi = 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055;
    return mix(lo, hi, step(0.0031308, c));
}

vec4 displayColor(vec3 linear) {
    // Non-finite input (a bug upstream) shows as magenta rather than black, which could pass for
    // a shadow.
    if (any(isnan(linear)) || any(isinf(linear))) {
        return vec4(1.0, 0.0, 1.0, 1.0);
    }
    return vec4(encodeSrgb(toneMap(max(linear, 0.0))), 1.0);
}
