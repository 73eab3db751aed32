// The edge-preserving smoothing of the depth stage: a masked bilateral filter.
#pragma once

#include "pelt/image.hpp"
#include "pelt/parallel.hpp"

namespace pelt {

struct BilateralParams {
    float sigma_spatial = 4.0f;  // Gaussian spatial sigma, pixels
    float sigma_range = 0.1f;    // Gaussian range sigma, in value units
    float range_min = 0.0f;      // values are clamped to [range_min, range_max] for the range axis
    float range_max = 1.0f;
};

// Bilateral filter of a 1-channel image by a bilateral grid (Chen, Paris and Durand 2007):
// values are splatted (trilinearly) into a coarse 3D grid over (x, y, value), the grid is blurred
// with a separable Gaussian and sliced back (trilinearly). Grid cells are half a sigma, and
// splat, blur and slice together give a kernel of the requested sigma. The cost per pixel does not
// depend on sigma_spatial.
//
// Masked as normalised convolution: `weights` (optional, same size, >= 0) scales each pixel's
// contribution, so pixels of weight 0 (outside a matte) never bleed in.
//
// `confidence` (optional, [0, 1]) blends each output pixel between the bilateral result (1) and a
// plain spatial normalised convolution of the weighted values (0), for pixels whose own value
// should be ignored (specular highlights): such holes are filled from their surroundings, and holes
// wider than the spatial kernel from further out (push-pull over the grid).
//
// Deterministic: identical output for any thread count.
Image bilateral_grid(const Image& values, const Image* weights, const BilateralParams& params,
                     const Image* confidence = nullptr, const TaskControl* control = nullptr);

// Exact, brute-force masked bilateral filter over a (2 ceil(3 sigma) + 1)^2 window. O(N sigma^2):
// the reference the grid is tested against, and the filter used for tiny sigmas.
Image bilateral_exact(const Image& values, const Image* weights, const BilateralParams& params,
                      const Image* confidence = nullptr);

// The filter the depth stage uses: the exact one for sigma_spatial below 1.5 px (at most 11x11
// taps, where a grid finer than the pixels would be wasteful), the grid otherwise.
Image bilateral_filter(const Image& values, const Image* weights, const BilateralParams& params,
                       const Image* confidence = nullptr, const TaskControl* control = nullptr);

// The same, in place: `values` becomes the filtered image (the grid needs no second plane).
void bilateral_filter_in_place(Image& values, const Image* weights, const BilateralParams& params,
                               const Image* confidence = nullptr, const TaskControl* control = nullptr);

// Peak signal-to-noise ratio in dB of `test` against `reference`, for a peak of `peak`, over the
// pixels where `mask` (optional) is >= 0.5. Returns +infinity for identical images.
double psnr(const Image& reference, const Image& test, float peak = 1.0f, const Image* mask = nullptr);

}  // namespace pelt
