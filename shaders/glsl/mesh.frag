#version 450 core
#include "sky.glsl"
#include "output.glsl"
#include "mirror.glsl"
#include "surface.glsl"

in vec3 vRelPos;
in vec3 vNormal;
in vec2 vUv;
in vec3 vCheckerPos;

layout(location = 4) uniform int uMaterialType; // 0 diffuse, 1 checker, 2 mirror
layout(location = 5) uniform vec3 uColor;
layout(location = 6) uniform vec3 uColor2;
layout(location = 7) uniform float uCheckerScale; // squares per metre
layout(location = 8) uniform int uHasTexture;
layout(binding = 2) uniform sampler2D uDiffuseMap; // sRGB texture, sampled linear
layout(binding = 3) uniform samplerCube uEnvMap;   // this mirror's environment (linear)
// 0: display colour; 1: depth pre-pass of the region pass (nothing shaded); 2: linear radiance
// (rendering an environment map).
layout(location = 9) uniform int uMode;
layout(location = 10) uniform int uMirrorSlot; // 1-based slot of this mirror's map, 0: none
layout(location = 11) uniform int uEnvCost;    // extra work per fragment in mode 2

layout(location = 0) out vec4 outColor;

// Fraction of colour 2 in a box-filtered checker (squares of size 1 in `p`) over a footprint
// `w` squares wide: antialiased without screen-space derivatives, so a tile and the whole-wall
// render (whose 2x2 pixel quads are aligned differently) shade a pixel identically.
float checkerFiltered(vec2 p, float w) {
    vec2 a = abs(fract((p - 0.5 * w) * 0.5) - 0.5);
    vec2 b = abs(fract((p + 0.5 * w) * 0.5) - 0.5);
    vec2 i = 2.0 * (a - b) / w;
    return 0.5 - 0.5 * i.x * i.y;
}

void main() {
    if (uMode == 1) {
        // Depth pre-pass of the region pass: nothing to shade.
        outColor = vec4(0.0);
        return;
    }
    vec3 v, n;
    float dist;
    surfaceFrame(vRelPos, vNormal, v, n, dist);

    vec3 sunDir = uSunDirection.xyz;
    vec3 color;
    if (uMaterialType == 2) {
        vec3 r = mirrorReflection(v, n);
        // With a dynamic map, the scene around the mirror; without one (mirrors seen inside
        // another mirror's map) the sky: one bounce.
        color = uColor * (uMirrorSlot > 0 ? textureLod(uEnvMap, r, 0.0).rgb : skyRadiance(r));
    } else {
        vec3 albedo = uColor;
        if (uMaterialType == 1) {
            // Footprint of one pixel on the surface, in squares, widened at grazing angles.
            float w = dist * uPixel.x * uCheckerScale / max(abs(dot(n, v)), 0.05);
            float t = checkerFiltered(vCheckerPos.xz * uCheckerScale, max(w, 1e-3));
            albedo = mix(uColor, uColor2, t);
        }
        if (uHasTexture != 0) {
            albedo *= texture(uDiffuseMap, vUv).rgb;
        }
        float lambert = max(dot(n, sunDir), 0.0);
        // Hemispherical ambient: the sky above, the ground below.
        vec3 ambient = mix(uGround.rgb, uZenith.rgb, 0.5 + 0.5 * n.y);
        color = albedo * (uSunColor.rgb * lambert + 0.6 * ambient);
    }
    if (uMode == 2) {
        color = extraShaderWork(color, vRelPos, uEnvCost);
    }
    outColor = uMode == 2 ? vec4(max(color, 0.0), 1.0) : displayColor(color);
}
