#version 450 core
// Positions stay camera-relative: the CPU builds every matrix in double with the eye subtracted
// first, so an object 1e5 units from the origin keeps sub-millimetre precision in float.
layout(location = 0) in vec3 aPosition;
layout(location = 1) in vec3 aNormal;
layout(location = 2) in vec2 aUv;

layout(location = 0) uniform mat4 uMvp;           // projection * viewRotation * (model - eye)
layout(location = 1) uniform mat4 uModelRelative; // model with the eye subtracted (world axes)
layout(location = 2) uniform mat3 uNormalMatrix;  // inverse transpose of the model's 3x3
layout(location = 3) uniform vec3 uCheckerOffset; // object origin mod the checker period

// The region pass draws mirrors with another fragment shader and depth test EQUAL against this
// program's depth: positions must come out bit-identical in both programs.
invariant gl_Position;

out vec3 vRelPos;     // eye-relative world position (eye at origin)
out vec3 vNormal;     // world normal, unnormalised
out vec2 vUv;
out vec3 vCheckerPos; // world position mod the checker period, from double-precision offsets

void main() {
    vec4 rel = uModelRelative * vec4(aPosition, 1.0);
    vRelPos = rel.xyz;
    vNormal = uNormalMatrix * aNormal;
    vUv = aUv;
    // Linear part only, plus the object's offset reduced on the CPU: small numbers throughout.
    vCheckerPos = mat3(uModelRelative) * aPosition + uCheckerOffset;
    gl_Position = uMvp * vec4(aPosition, 1.0);
}
