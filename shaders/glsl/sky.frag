#version 450 core
// The sky, one program per variant (renderer.cpp): OUTPUT_LINEAR for environment maps (linear
// radiance; else the display colour), ENV_COST (benchmarks' extra work, OUTPUT_LINEAR only),
// SKY_PROBE (sky.glsl: the probe, else the procedural sky).
#include "sky.glsl"
#include "output.glsl"

noperspective in vec3 vDir; // the view ray, eye-relative, world orientation (sky.vert)
layout(location = 1) uniform int uEnvCost; // extra work per fragment (ENV_COST)
layout(location = 0) out vec4 outColor;

void main() {
    vec3 radiance = skyRadiance(vDir);
#if defined(OUTPUT_LINEAR)
#if defined(ENV_COST)
    radiance = extraShaderWork(radiance, vDir, uEnvCost);
#endif
    outColor = vec4(radiance, 1.0);
#else
    outColor = displayColor(radiance);
#endif
}
