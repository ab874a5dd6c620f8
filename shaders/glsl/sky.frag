#version 450 core
// The sky, one program per variant (renderer.cpp): OUTPUT_LINEAR for environment maps (linear
// radiance; else the display colour), ENV_COST (benchmarks' extra work, OUTPUT_LINEAR only),
// SKY_PROBE (sky.glsl: the probe, else the procedural sky).
#include "sky.glsl"
#include "output.glsl"

noperspective in vec2 vNdc;
layout(location = 1) uniform int uEnvCost; // extra work per fragment (ENV_COST)
layout(location = 0) out vec4 outColor;

void main() {
    // A point on the far plane, relative to the eye, in world orientation: its direction is the
    // view ray whatever the frustum's asymmetry.
    vec4 p = uInvViewProjRot * vec4(vNdc, 1.0, 1.0);
    vec3 radiance = skyRadiance(p.xyz / p.w);
#if defined(OUTPUT_LINEAR)
#if defined(ENV_COST)
    radiance = extraShaderWork(radiance, p.xyz, uEnvCost);
#endif
    outColor = vec4(radiance, 1.0);
#else
    outColor = displayColor(radiance);
#endif
}
