// HairHit: a point on a hair as the shading reads it (tangent, position, root normal, colour
// along the hair, layer), from a segment and a ray's hit.
#pragma once

#include <embree3/rtcore.h>

#include "pelt/groom.hpp"
#include "render/basics.hpp"
#include "render/ray_scene.hpp"

namespace pelt::rendering {

// What a ray hit on a hair: the hair's tangent there, the point, the root's surface normal, the
// offset across the ribbon (h), the colour at that point of the hair and its layer.
struct HairHit {
    P3 T, P, N;
    float h = 0;
    unsigned seg = 0;  // the segment hit, and where along it (0 to 1)
    float u = 0;
    Rgb colour;
    float sheen = 1.0f;  // Groom::sheen
    std::uint16_t layer = 0;
};

// The point at parameter u of segment seg, offset h across its ribbon.
inline HairHit hair_point(const RayScene& rs, const Groom& groom, unsigned seg, float u, float h_offset) {
    const std::uint32_t h = rs.seg_hair[seg];
    Cubic cu;
    for (int k = 0; k < 4; ++k) {
        const HairPoint& q = rs.vertex(rs.index[seg] + std::uint32_t(k));
        cu.b[k] = {q.x, q.y, q.z};
    }
    HairHit hit;
    hit.T = normalize(cu.derivative(u));
    hit.P = cu.eval(u);
    hit.N = groom.root_normal(h);
    hit.h = h_offset;
    hit.seg = seg;
    hit.u = u;
    const float along = (float(rs.seg_index[seg]) + u) / float(groom.segments[h]);
    const Rgb rc = unpack(groom.root_colour[h]), tc = unpack(groom.tip_colour[h]);
    hit.colour = rc + (tc + rc * -1.0f) * along;
    hit.sheen = groom.sheen(h);
    hit.layer = groom.layer[h];
    return hit;
}

inline HairHit hair_hit(const RayScene& rs, const Groom& groom, const RTCRayHit& rh) {
    return hair_point(rs, groom, rh.hit.primID, rh.hit.u, rh.hit.v);
}

}  // namespace pelt::rendering
