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

// The sRGB curve's upper segment 1.055 c^(1/2.4) - 0.055 as a degree-5 polynomial in
// e = c^(1/8) (three square roots, five FMAs): on llvmpipe pow() is a log2 and an exp2
// polynomial each, per channel, and this encode runs for every displayed pixel (mesh, sky)
// and every projector pixel (warp). Fitted minimax over [0.0031308, 1]; evaluated in float it
// is within 1e-4 of an 8-bit step of the exact curve, so it rounds to a different byte for
// about 1 in 60,000 inputs (those within 1e-4 LSB of a rounding boundary) and never by more
// than one step.
vec3 encodeSrgbUpper(vec3 c) {
    vec3 e = sqrt(sqrt(sqrt(c)));
    vec3 p = vec3(-0.0341029237);
    p = p * e + 0.313187303;
    p = p * e + 0.909056042;
    p = p * e - 0.162826153;
    p = p * e + 0.0329005287;
    return p * e - 0.0582149145;
}

vec3 encodeSrgb(vec3 c) {
    c = clamp(c, 0.0, 1.0);
    vec3 lo = c * 12.92;
    vec3 hi = encodeSrgbUpper(c);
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
