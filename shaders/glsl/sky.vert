#version 450 core
// One triangle covering the viewport, at depth 1.0 exactly (z = w): drawn after the opaque pass
// with depth test LEQUAL, it fills only pixels still at the cleared depth.
//
// The view ray is unprojected here, per vertex, not per pixel: a point on the far plane
// (uInvViewProjRot * (ndc, 1, 1)) has a w that depends on the depth alone, so its xyz / w is
// affine in ndc and interpolating it without perspective gives each pixel's ray (to float
// rounding). On llvmpipe the per-pixel matrix product and divide cost about a third of the
// sky pass.
#include "frame.glsl"

noperspective out vec3 vDir;

void main() {
    vec2 p = vec2(float((gl_VertexID & 1) << 2) - 1.0, float((gl_VertexID & 2) << 1) - 1.0);
    vec4 far = uInvViewProjRot * vec4(p, 1.0, 1.0);
    vDir = far.xyz / far.w;
    gl_Position = vec4(p, 1.0, 1.0);
}
