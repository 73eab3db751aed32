// The fur's maps over the picture, made from the groom before a render: the undercoat under the
// layers that ask for one, and the density of hair layers the dual fit's factors follow.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "pelt/groom.hpp"
#include "pelt/image.hpp"
#include "pelt/render.hpp"
#include "render/ray_scene.hpp"

namespace pelt::rendering {

// The dual fit's bins (pelt/render.hpp): the number of hair layers over a pixel (fur_density) at
// 2^(b - 2), interpolated linearly in log2.
constexpr int kDualBins = kDualScaleBins;
struct DualBin {
    int lo;   // the bin below, 0 .. kDualBins - 2
    float t;  // the weight of lo + 1
};
inline DualBin density_bin(const Image& density, float x, float y) {
    const int ix = std::clamp(int(x), 0, density.width() - 1), iy = std::clamp(int(y), 0, density.height() - 1);
    const float u = std::clamp(std::log2(std::max(density.at(ix, iy), 1e-6f)) + 2.0f, 0.0f, float(kDualBins - 1));
    const int lo = std::min(int(u), kDualBins - 2);
    return {lo, u - float(lo)};
}

// The undercoat: a mostly diffuse surface in the local fur colour under the fur of the layers that
// ask for one, so sparse fur still reads as fur. Each hair adds its projected area (width x length)
// and its mean colour at its root's pixel; both are blurred (three box passes of radius 2 px, about
// a Gaussian of 2 px); the undercoat covers the surface fully where hair covers a quarter of it
// (coverage = 4 x blurred hair area per pixel, clamped to 1).
struct Undercoat {
    Image colour;    // RGB in 4 channels: linear colour, coverage in alpha
    bool any = false;
};

Undercoat make_undercoat(const Groom& g, int W, int H, const std::vector<std::uint8_t>& wanted, const RayScene* held);

// The number of hair layers over each pixel: each cubic segment's projected area (its two end
// widths times its projected length) added at its midpoint's pixel, box-blurred three times over
// 2 px. What the dual fit's factors follow (dense fur keeps more of its scattered light).
Image fur_density(const Groom& g, int W, int H, const RayScene* held);

}  // namespace pelt::rendering
