#version 450 core
// Region identification (paper steps 1-2), GPU half. Two variants:
//   (default)       identify first, at the tile's full rate: the mirrors' depth pass, drawn
//                   after the opaque objects with depth test LEQUAL (as their shading), also
//                   writes each fragment's nearest cube texel and mirror slot (region.glsl,
//                   packed in one integer); the last fragment at the front-most depth, the
//                   one the shading keeps, is what stays. The node reads them back and marks the texels,
//                   widened to the bilinear footprint, on the CPU (env_map.cpp).
//   SAMPLE_RADIUS   the reduced-rate guess: drawn into a framebuffer 1/step of the tile's size
//                   each way, every fragment stands for a step x step block of tile pixels and
//                   adds, above the slot's 8 bits, how many texels (8 bits along s, 8
//                   along t) the lookups of that block may lie from its own (see below).
//                   The guess needs no proof: the mirror's shading checks every lookup and
//                   repairs a miss.
//   ENV_MIPMAP      (default variant only) the map has a mip chain: each fragment writes
//                   the unpacked pair (RG32UI, as SAMPLE_RADIUS) and, in bits 27-31 of the
//                   slot word, the coarsest level its trilinear lookup may read: from the
//                   sampler's own LOD (textureQueryLod on the mirror's map, the same quads and
//                   derivatives as the shading's texture()), the largest of its 2x2 quad's
//                   lanes; the CPU marks that level's 3x3 texels, which hold both levels' 2x2
//                   footprints (env_map.cpp, markMipRegion).
// A plain colour write of one or two integers is the cheapest thing a CPU rasteriser can do per
// fragment: the image load/store marking it replaces cost more than generating a small map.
#include "region.glsl"
#include "mirror.glsl"
#include "surface.glsl"

in vec3 vRelPos;
in vec3 vNormal;
in vec2 vUv;
in vec3 vCheckerPos;

#if defined(SAMPLE_RADIUS) || defined(ENV_MIPMAP)
layout(location = 1) out uvec2 outTexel; // RG32UI
#else
layout(location = 1) out uint outTexel; // R32UI
#endif
#if defined(ENV_MIPMAP)
layout(binding = 3) uniform samplerCube uEnvMap; // the mirror's map: its size and levels
// Margin on the LOD: the query and the lookup may round it differently (llvmpipe computes both
// in the same code, so this only guards a driver that does not); a level too coarse only marks
// more texels.
const float kLodMargin = 1.0 / 64.0;
#endif

void main() {
    vec3 v, n;
    float dist;
    surfaceFrame(vRelPos, vNormal, v, n, dist);
    vec3 r = mirrorReflection(v, n);
#if defined(SAMPLE_RADIUS) || defined(ENV_MIPMAP)
    outTexel = regionTexel(r);
#else
    outTexel = regionTexelPacked(r);
#endif
#if defined(ENV_MIPMAP) && !defined(SAMPLE_RADIUS)
    // Magnified (LOD <= 0): level 0 alone; else levels floor(lod) and floor(lod) + 1, clamped
    // to the chain on the CPU.
    float lod = textureQueryLod(uEnvMap, r).y;
    // The quad's largest: the lookup may take one LOD per 2x2 quad, from any of its lanes
    // (llvmpipe does, helper lanes past a silhouette or the frame's edge included).
    lod = max(lod, lod - dFdxFine(lod));
    lod = max(lod, lod + dFdxFine(lod));
    lod = max(lod, lod - dFdyFine(lod));
    lod = max(lod, lod + dFdyFine(lod));
    uint level = lod <= -kLodMargin ? 0u : uint(clamp(floor(lod + kLodMargin) + 1.0, 1.0, 31.0));
    outTexel.y |= level << 27;
#endif
#if defined(SAMPLE_RADIUS)
    // The lookup's change to the next sample in x and y (quad differences, one pixel of the
    // low-rate frame apart), in the face's texels: the block's own lookups lie within about
    // half of each of the sample's (no proof: curvature and silhouettes may reach further, and
    // the shading's verification repairs what they miss): the reach along the face's s and t.
    int face;
    vec2 st;
    cubeSelect(r, face, st);
    vec2 reach = 0.5 * (abs(dFdx(st)) + abs(dFdy(st))) * float(uEnvSize);
    float faceChange = abs(dFdx(float(face))) + abs(dFdy(float(face)));
    // Where the view ray meets this face's plane, and its spread over the block, for a
    // silhouette (below); outside the branch, where the quad's differences are defined.
    vec2 viewSt;
    bool viewOnPlane = cubeFacePlane(face, -v, viewSt);
    vec2 viewSpread = 0.5 * (abs(dFdx(viewSt)) + abs(dFdy(viewSt))) * float(uEnvSize);
    bool wild = !all(lessThan(reach, vec2(255.0)));
    if (faceChange > 0.0 || wild) {
        // The quad spans a face edge (its differences mean nothing), NaN or huge (a helper
        // pixel past a silhouette): the angle's bound, at most (1 + u^2 + v^2) res / 2 texels
        // per radian (the gnomonic map's radial stretch).
        vec3 a = abs(r);
        float ma = max(a.x, max(a.y, a.z));
        float spread = 0.5 * (length(dFdx(r)) + length(dFdy(r)));
        float texels = spread < 1e3 ? spread * dot(a, a) / (ma * ma) * 0.5 * float(uEnvSize)
                                    : 255.0;
        reach = vec2(min(texels, 255.0));
        // Past a silhouette the block's lookups run from this one towards the grazing ray's,
        // the view ray itself (r = -v where n is perpendicular to v), along a great circle,
        // which a gnomonic face maps to a straight segment: on this face it ends at the view
        // ray's point or where it leaves the face. The block's inner half may reach as far
        // again, and the view ray moves over the block: twice the segment plus that spread,
        // instead of a bound that covers most of the face (no proof; misses are repaired).
        if ((wild || texels >= 255.0) && viewOnPlane) {
            vec2 rim = 2.0 * abs(clamp(viewSt, 0.0, 1.0) - st) * float(uEnvSize) +
                       min(viewSpread, vec2(255.0)) + 1.0;
            reach = min(reach, rim);
        }
    }
    uvec2 box = uvec2(ceil(reach));
    outTexel.y |= (box.x << 8) | (box.y << 16);
#endif
}
