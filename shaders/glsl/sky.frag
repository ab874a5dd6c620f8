#version 450 core
#include "sky.glsl"
#include "output.glsl"

noperspective in vec2 vNdc;
layout(location = 0) uniform int uLinear;  // 1: linear radiance (environment maps)
layout(location = 1) uniform int uEnvCost; // extra work per fragment when uLinear
layout(location = 0) out vec4 outColor;

void main() {
    // A point on the far plane, relative to the eye, in world orientation: its direction is the
    // view ray whatever the frustum's asymmetry.
    vec4 p = uInvViewProjRot * vec4(vNdc, 1.0, 1.0);
    vec3 radiance = skyRadiance(p.xyz / p.w);
    if (uLinear == 1) {
        radiance = extraShaderWork(radiance, p.xyz, uEnvCost);
    }
    outColor = uLinear == 1 ? vec4(radiance, 1.0) : displayColor(radiance);
}
