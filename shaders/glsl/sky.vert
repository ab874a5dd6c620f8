#version 450 core
// One triangle covering the viewport, at depth 1.0 exactly (z = w): drawn after the opaque pass
// with depth test LEQUAL, it fills only pixels still at the cleared depth. The fragment shader
// unprojects each pixel.
noperspective out vec2 vNdc;

void main() {
    vec2 p = vec2(float((gl_VertexID & 1) << 2) - 1.0, float((gl_VertexID & 2) << 1) - 1.0);
    vNdc = p;
    gl_Position = vec4(p, 1.0, 1.0);
}
