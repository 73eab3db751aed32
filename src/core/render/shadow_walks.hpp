// Shadow rays through the fur: stochastic (a 0/1 sample of the transmittance) and smooth walks
// (the transmittance itself, and for dual scattering the fibres the light crosses), summed so
// that the result does not depend on the order Embree reports the hits in.
#pragma once

#include <cstdint>

#include "pelt/bezier.hpp"
#include "pelt/image.hpp"
#include "render/ray_scene.hpp"

namespace pelt::rendering {

constexpr double kDepthUnit = 1.0 / 65536.0;

// What reaches a point from a direction through the hair: the share arriving unscattered, the
// expected number of fibres crossed, and whether an opaque body (the surface) is in the way.
struct ShadowWalk {
    float direct = 1.0f;
    float fibres = 0.0f;
    bool opaque = false;
};
ShadowWalk shadow_walk(const RayScene& rs, P3 o, P3 d, unsigned mask, float tnear, const Image* outline = nullptr);

// Transmittance from `o` toward `d` through the geometry in `mask`: smooth (smooth_shadow_filter),
// or with `stochastic` a 0/1 visibility whose expectation is the transmittance (shadow_filter).
float transmittance(const RayScene& rs, P3 o, P3 d, unsigned mask, float tnear, std::uint64_t seed, bool stochastic,
                    const Image* outline = nullptr);

// What lies between a point of the fur and a light: the share of the light arriving unscattered,
// the fibres it passes on the way (dual: for forward scattering) and how much of it the body does
// not block (0 or 1 traced; in between where fibre_shadows interpolates).
struct Occlusion {
    float direct = 1.0f;
    float fibres = 0.0f;
    float lit = 1.0f;
};

// Shadow walk or smooth transmittance (single scattering) from `o` toward a light.
Occlusion trace_occlusion(const RayScene& rs, P3 o, P3 d, bool counting, float tnear);

// The share of a light that reaches the photo's surface at `o` past the fur: the transmittance
// (single scattering; `seed` and `stochastic` as transmittance()), or (dual and path) what
// arrives unscattered plus what the hairs in the way scatter on (a grey fibre: the shadow
// darkens, its hue is the photo's). With `outline` (the smooth walks only), the hairs over the
// photo's own animal are not in the way (SmoothShadowContext::outline). Counting, the walk ends
// dark, a share of 0, where both terms are under 1/2048 and so the share under 1/1024: past an
// optical depth of ln 2048 and past 6.05 fibres (0.7 x 0.3^6.05 < 1/2048); under a dense pelt
// that is a third of the way to kMaxFibresCounted, where a walk would otherwise end.
float photo_light_share(const RayScene& rs, P3 o, P3 d, bool counting, std::uint64_t seed, bool stochastic,
                        const Image* outline = nullptr);

}  // namespace pelt::rendering
