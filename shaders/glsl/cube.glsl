// Cube-map face selection and its inverse, per the OpenGL 4.5 spec section 8.13 (major axis,
// sc/tc table). Used by the region passes; the shading pass uses the sampler's own selection,
// and the marks are dilated by one texel across face edges so the two may disagree at ties and
// rounding boundaries without losing a texel (see renderer-node/src/env_map.cpp).
// Faces are numbered as GL_TEXTURE_CUBE_MAP_POSITIVE_X + face: +X -X +Y -Y +Z -Z.

void cubeSelect(vec3 r, out int face, out vec2 st) {
    vec3 a = abs(r);
    float sc, tc, ma;
    // Mesa's tie order (measured in tests/CubeMapGLTest.cpp): Z wins ties, then Y over X.
    if (a.z >= a.x && a.z >= a.y) {
        face = r.z >= 0.0 ? 4 : 5;
        ma = a.z;
        sc = r.z >= 0.0 ? r.x : -r.x;
        tc = -r.y;
    } else if (a.x > a.y) {
        face = r.x >= 0.0 ? 0 : 1;
        ma = a.x;
        sc = r.x >= 0.0 ? -r.z : r.z;
        tc = -r.y;
    } else {
        face = r.y >= 0.0 ? 2 : 3;
        ma = a.y;
        sc = r.x;
        tc = r.y >= 0.0 ? r.z : -r.z;
    }
    // ma == 0 only for the zero vector, which the mark pass never passes in.
    st = 0.5 * (vec2(sc, tc) / ma + 1.0);
}

// Direction through face coordinates (s, t); s, t may lie outside [0, 1] (the face's plane
// extended), which is how a texel just past an edge finds its neighbour face.
vec3 cubeDirection(int face, vec2 st) {
    vec2 c = 2.0 * st - 1.0;
    if (face == 0) return vec3(1.0, -c.y, -c.x);
    if (face == 1) return vec3(-1.0, -c.y, c.x);
    if (face == 2) return vec3(c.x, 1.0, c.y);
    if (face == 3) return vec3(c.x, -1.0, -c.y);
    if (face == 4) return vec3(c.x, -c.y, 1.0);
    return vec3(-c.x, -c.y, -1.0);
}

// Inverse of cubeDirection: where the ray along `r` meets `face`'s plane, in face coordinates
// (outside [0, 1] past the face's edges). False where the ray runs parallel to or away from
// the plane (no point on that side).
bool cubeFacePlane(int face, vec3 r, out vec2 st) {
    float m;
    vec2 c;
    if (face == 0) { m = r.x; c = vec2(-r.z, -r.y); }
    else if (face == 1) { m = -r.x; c = vec2(r.z, -r.y); }
    else if (face == 2) { m = r.y; c = vec2(r.x, r.z); }
    else if (face == 3) { m = -r.y; c = vec2(r.x, -r.z); }
    else if (face == 4) { m = r.z; c = vec2(r.x, -r.y); }
    else { m = -r.z; c = vec2(-r.x, -r.y); }
    st = m > 0.0 ? 0.5 * (c / m + 1.0) : vec2(0.5);
    return m > 0.0;
}

// Texel (x, y) of `face`, where x or y may be one past an edge: the texel it stands for.
ivec3 cubeWrapTexel(int face, ivec2 xy, int size) {
    if (all(greaterThanEqual(xy, ivec2(0))) && all(lessThan(xy, ivec2(size)))) {
        return ivec3(xy, face);
    }
    vec3 dir = cubeDirection(face, (vec2(xy) + 0.5) / float(size));
    int f;
    vec2 st;
    cubeSelect(dir, f, st);
    ivec2 t = clamp(ivec2(floor(st * float(size))), ivec2(0), ivec2(size - 1));
    return ivec3(t, f);
}
