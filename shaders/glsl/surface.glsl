// View vector and shading normal of a surface fragment. One function for the shading pass and
// the region pass, so both compute the same reflection vector.
void surfaceFrame(vec3 relPos, vec3 normal, out vec3 v, out vec3 n, out float dist) {
    vec3 toEye = -relPos;
    dist = length(toEye);
    v = dist > 0.0 ? toEye / dist : vec3(0.0, 0.0, 1.0);

    // Geometric normal of the triangle, turned towards the viewer. It is the fallback for a
    // degenerate (zero) shading normal and decides which side of the surface we see, so OBJs
    // with inconsistent winding or normals light correctly from both sides (no culling).
    vec3 ng = cross(dFdx(relPos), dFdy(relPos));
    float ngLen = length(ng);
    ng = ngLen > 1e-20 ? ng / ngLen : v; // zero area: only the view vector is left
    if (dot(ng, v) < 0.0) {
        ng = -ng;
    }
    float nLen = length(normal);
    n = nLen > 1e-8 ? normal / nLen : ng;
    if (dot(n, ng) < 0.0) {
        n = -n;
    }
}
