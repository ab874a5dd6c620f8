#version 450 core
// The warp table as a coarse mesh (RenderSettings::warpMesh, display::warpMesh): each vertex
// carries its table entry, which the rasteriser interpolates linearly across the triangle for
// warp.frag's MESH variant: no per-pixel table fetch.
layout(location = 0) in vec2 aPosition; // clip space
layout(location = 1) in vec3 aWarp;     // u, v (top-left origin), confidence
layout(location = 0) out vec3 vWarp;

void main() {
    vWarp = aWarp;
    gl_Position = vec4(aPosition, 0.0, 1.0);
}
