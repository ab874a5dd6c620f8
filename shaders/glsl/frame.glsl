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
