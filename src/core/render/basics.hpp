// What every part of the renderer shares: the geometry masks, colour arithmetic on Rgb, and the
// rays Embree traces (the camera is orthographic along -z; see render.cpp).
#pragma once

#include <embree3/rtcore.h>

#include <cstdint>

#include "pelt/bezier.hpp"
#include "pelt/document.hpp"
#include "pelt/shading.hpp"

namespace pelt::rendering {

constexpr unsigned kHairMask = 1u, kSurfaceMask = 2u;
constexpr float kMaxOutputSample = 65504.0f;  // the largest half float

inline float luminance(Rgb c) { return luminance_of(c.r, c.g, c.b); }
inline Rgb operator*(Rgb a, Rgb b) { return {a.r * b.r, a.g * b.g, a.b * b.b}; }
inline Rgb operator*(Rgb a, float s) { return {a.r * s, a.g * s, a.b * s}; }
inline Rgb operator+(Rgb a, Rgb b) { return {a.r + b.r, a.g + b.g, a.b + b.b}; }

// The groom's packed 8-bit sRGB colours, linear.
inline Rgb unpack(std::uint32_t c) { return unpack_colour(c); }

// A ray from `o` along `d` over (tnear, tfar), seeing the geometry in `mask`.
inline RTCRay make_ray(P3 o, P3 d, float tnear, float tfar, unsigned mask) {
    RTCRay ray;
    ray.org_x = o.x;
    ray.org_y = o.y;
    ray.org_z = o.z;
    ray.dir_x = d.x;
    ray.dir_y = d.y;
    ray.dir_z = d.z;
    ray.tnear = tnear;
    ray.tfar = tfar;
    ray.time = 0;
    ray.mask = mask;
    ray.id = 0;
    ray.flags = 0;
    return ray;
}

// A primary ray straight down at image point (x, y) from above everything, with no hit yet.
inline RTCRayHit down_ray(float x, float y, float top, float tnear, float tfar) {
    RTCRayHit rh;
    rh.ray = make_ray({x, y, top}, {0, 0, -1}, tnear, tfar, kHairMask);
    rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
    rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
    return rh;
}

}  // namespace pelt::rendering
