// Per-frame data shared by every pass (std140 uniform block, binding 0). Mirrors
// renderer.cpp's FrameBlock; keep the two in step.
layout(std140, binding = 0) uniform Frame {
    // inverse(projection * viewRotation), computed in double: clip space -> eye-relative world
    // direction. Rotation only, so it holds for any off-axis frustum and any eye position.
    mat4 uInvViewProjRot;
    vec4 uZenith;       // rgb linear
    vec4 uHorizon;      // rgb linear
    vec4 uGround;       // rgb linear
    vec4 uSunDirection; // xyz towards the sun (unit), w = cos(sun angular radius)
    vec4 uSunColor;     // rgb linear, w = cos(radius + antialiasing band)
    vec4 uProbe;        // x = exposure, y = rotation (radians), z = 1 when a probe is bound
    vec4 uPixel;        // x = angular size of one pixel at the view centre (radians)
};

// The scene's sky and sun colours and the sun's direction never change while a scene is loaded,
// so the renderer compiles them into its programs (SKY_ZENITH ... as vec3 literals, the same
// floats the block holds): on llvmpipe every uniform-block read is a load per fragment, a
// literal folds into the arithmetic. Without the defines the block is read as before.
#ifndef SKY_ZENITH
#define SKY_ZENITH uZenith.rgb
#endif
#ifndef SKY_HORIZON
#define SKY_HORIZON uHorizon.rgb
#endif
#ifndef SKY_GROUND
#define SKY_GROUND uGround.rgb
#endif
#ifndef SUN_DIRECTION
#define SUN_DIRECTION uSunDirection.xyz
#endif
#ifndef SUN_COLOR
#define SUN_COLOR uSunColor.rgb
#endif
#ifndef SUN_COS_RADIUS
#define SUN_COS_RADIUS uSunDirection.w
#endif

// Stand-in for an expensive environment shader (benchmarks): `iterations` rounds of arithmetic
// whose result is folded in far below half-float resolution, so the image does not change but
// the compiler cannot drop the work.
vec3 extraShaderWork(vec3 color, vec3 seed, int iterations) {
    float acc = 0.0;
    for (int i = 0; i < iterations; ++i) {
        acc += sin(float(i) * 0.37 + dot(seed, vec3(1.3, 2.1, 0.7)) + acc * 1e-3);
    }
    return color + vec3(acc * 1e-30);
}
