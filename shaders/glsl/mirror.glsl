// The mirror's reflection vector, computed by one function for the region pass (which marks the
// texels it will sample) and the shading pass (which samples them): bit-identical inputs and
// code make the two passes agree exactly, which the 0-differing-pixels test relies on.
vec3 mirrorReflection(vec3 v, vec3 n) {
    return reflect(-v, n);
}
