// How closely a render of fur painted into a photo reproduces the photo (pelt-cli compare, issue 12's
// numbers): brightness and colour inside the fur, fine detail, what changed outside it, and the fur's
// shadow on the photo around it. Every statistic is computed in a fixed, documented way so renders
// can be compared across versions (docs/fidelity.md).
#pragma once

#include <cstddef>

#include "pelt/document.hpp"
#include "pelt/image.hpp"

namespace pelt {

struct FidelityOptions {
    int erode_px = 7;       // "inside the fur": the matte (>= 0.5) eroded by this many pixels
    int halo_px = 30;       // the shadow halo: outside the matte, within this distance of it
    int far_px = 80;        // "far from the fur": farther than this from the matte
    float detail_sigma = 2.0f;  // px: fine detail is luminance minus its Gaussian blur of this sigma
    float changed_threshold = 0.5f / 255.0f;  // sRGB: a pixel differing by more in any channel changed
};

struct FidelityStats {
    std::size_t inside_pixels = 0, halo_pixels = 0, far_pixels = 0;
    Rgb photo_mean, render_mean;       // linear, inside
    double photo_luminance = 0, render_luminance = 0;
    double luminance_ratio = 0;        // render / photo, inside
    double chromaticity_delta = 0;     // |(r, g) - (r, g)| of the mean colours, r = R / (R + G + B)
    double photo_detail = 0, render_detail = 0;
    double detail_ratio = 0;           // std of sRGB luminance minus its blur, inside: render / photo
    double far_changed = 0;            // share of the far pixels that changed
    double halo_luminance_ratio = 1;   // render / photo luminance in the halo (below 1: darkened)
    double halo_speckle = 0;           // mean local (5 x 5) std of that ratio, per pixel, in the halo
    double halo_colour_shift = 0;      // mean CIEDE2000 between the render and the photo darkened to
                                       // the render's luminance, in the halo: 0 when only darkened
};

// `photo` and `render`: linear RGB(A) of the same size; `matte`: one channel, that size.
FidelityStats fidelity(const Image& photo, const Image& render, const Image& matte, const FidelityOptions& options = {});

// CIEDE2000 colour difference (Sharma, Wu, Dalal 2005) of two linear sRGB colours (D65 white = 1).
double delta_e_2000(Rgb a, Rgb b);

}  // namespace pelt
