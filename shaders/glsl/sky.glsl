// The sky, seen along a world-space direction: one function for the sky pass and for mirrors,
// so a mirror shows exactly the sky behind it. Linear radiance, before tone mapping.
// The procedural branch and the probe lookup are ported to C++ in common/raytrace (sky.h, the
// one CPU copy: the ray-traced reference and the tests use it); change both together.
#include "frame.glsl"

layout(binding = 1) uniform sampler2D uProbeMap; // lat-long, row 0 = zenith

const float kPi = 3.14159265358979;
// The disk is much brighter than the sky so it saturates after tone mapping, as a sun should.
const float kSunDiskIntensity = 12.0;

// x^200 by squaring (x^128 x^64 x^8: nine products) for x in [0, 1]: pow() is a log2 and an
// exp2 polynomial on llvmpipe, for every sky pixel; the two agree to float rounding (a few
// ulps of a glow that is at most 0.35 of the sun's colour).
float pow200(float x) {
    float x2 = x * x;
    float x4 = x2 * x2;
    float x8 = x4 * x4;
    float x16 = x8 * x8;
    float x32 = x16 * x16;
    float x64 = x32 * x32;
    return x64 * x64 * x64 * x8;
}

vec3 proceduralSky(vec3 dir) {
    float y = dir.y;
    vec3 color;
    if (y >= 0.0) {
        // sqrt: the horizon band stays thin and the blue builds up quickly above it.
        color = mix(SKY_HORIZON, SKY_ZENITH, sqrt(y));
    } else {
        // The ground takes over within ~15 degrees below the horizon.
        color = mix(SKY_HORIZON, SKY_GROUND, clamp(-y * 4.0, 0.0, 1.0));
    }
    float c = dot(dir, SUN_DIRECTION);
    // Soft glow around the sun (smooth, so CPU ports match) plus the disk, antialiased over a
    // thin band inside its rim.
    color += SUN_COLOR * (0.35 * pow200(max(c, 0.0)));
    color += SUN_COLOR * (kSunDiskIntensity * smoothstep(uSunColor.w, SUN_COS_RADIUS, c));
    return color;
}

vec3 probeSky(vec3 dir) {
    // Longitude 0 looks down -Z (the default camera direction), growing towards +X.
    float phi = atan(dir.x, -dir.z) + uProbe.y;
    float u = phi / (2.0 * kPi) + 0.5;
    float v = acos(clamp(dir.y, -1.0, 1.0)) / kPi;
    // Explicit LOD: atan's wrap at the back would give huge derivatives and a seam of blur.
    return textureLod(uProbeMap, vec2(u, v), 0.0).rgb * uProbe.x;
}

// The sky kind is a compile-time variant (SKY_PROBE defined: the probe), not a uniform branch:
// a shader carrying both paid for both.
vec3 skyRadiance(vec3 dir) {
    dir = normalize(dir);
#if defined(SKY_PROBE)
    return probeSky(dir);
#else
    return proceduralSky(dir);
#endif
}
