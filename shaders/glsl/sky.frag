#version 450 core
#include "sky.glsl"
#include "output.glsl"

noperspective in vec2 vNdc;
layout(location = 0) out vec4 outColor;

void main() {
    // A point on the far plane, relative to the eye, in world orientation: its direction is the
    // view ray whatever the frustum's asymmetry.
    vec4 p = uInvViewProjRot * vec4(vNdc, 1.0, 1.0);
    outColor = displayColor(skyRadiance(p.xyz / p.w));
}
