// How closely a render of fur painted into a photo reproduces the photo (pelt-cli compare,
// docs/fidelity.md): brightness and colour inside the fur, fine detail, what changed outside it, and the fur's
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
    float tensor_sigma = 4.0f;  // px: the structure tensor's window for coherence and direction
    int strand_patch = 9;       // px: the side of the patch whose decorrelation along the strands gives their length
    int strand_max_px = 96;     // px: the longest strand length measured (a patch still correlated there counts as this)
    int strand_step = 3;        // px: the grid the strand length is sampled on
    float strand_grain_sigma = 1.0f;  // px: the luma's grain smoothed away before the strands are followed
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
    // The strands, inside, on sRGB luma:
    double photo_speckle = 0, render_speckle = 0;      // RMS of CIELAB a* and b* minus their blur (detail_sigma)
    double speckle_ratio = 0;                          // render / photo
    double photo_coherence = 0, render_coherence = 0;  // mean structure-tensor coherence (window tensor_sigma)
    double coherence_ratio = 0;
    double direction_error_deg = 0;                    // mean angle between the two axes, weighted by both coherences
    double photo_strand_px = 0, render_strand_px = 0;  // median shift along the strands at which a patch of
                                                       // band-passed luma (strand_grain_sigma to detail_sigma)
                                                       // decorrelates below 0.5
    double strand_ratio = 0;
    double photo_width_px = 0, render_width_px = 0;    // the same across the strands (strand_width)
    double width_ratio = 0;
    // With a second render that differs only in its render seed: the Monte Carlo noise, the std
    // over the fur of the two renders' sRGB luma difference over sqrt 2, and that over photo_detail.
    bool has_noise = false;
    double noise = 0, noise_ratio = 0;
};

// `photo` and `render`: linear RGB(A) of the same size; `matte`: one channel, that size; `second`
// (optional): the render again with another render seed, for the noise.
FidelityStats fidelity(const Image& photo, const Image& render, const Image& matte, const FidelityOptions& options = {},
                       const Image* second = nullptr);

// The strands' statistics of one picture over a mask (one channel, 1 inside): what fidelity()
// reports for the photo and the render. `axis` and `coherence` as structure_tensor_axis gives them.
struct StrandStats {
    double speckle = 0, coherence = 0, strand_px = 0, width_px = 0;
};
StrandStats strand_stats(const Image& rgb, const Image& mask, const FidelityOptions& options = {});

// The median decorrelation length along the strands (see FidelityStats::photo_strand_px) of a
// one-channel luma over `mask`, given the strands' axis (2 channels).
double strand_length(const Image& luma, const Image& axis, const Image& mask, const FidelityOptions& options = {});
// The same across the strands, in quarter-pixel steps up to 8 px: the strands' visible width
// (FidelityStats::photo_width_px).
double strand_width(const Image& luma, const Image& axis, const Image& mask, const FidelityOptions& options = {});

// The visible length of the strands a photo shows over a mask: its strand
// length (strand_length, the photo_strand_px of compare) turned into the length of the dashes that
// measure the same, through a table built by the same code on pictures of random dashes of known
// lengths (overlapping, one pixel wide, of random brightness, near one direction). `dash_px` is 0
// where the mask holds too few pixels to say (under 400). Sampled on a grid coarse enough for
// at most about 20 000 patches, so a large photo costs what a small one does.
struct StrandScale {
    double strand_px = 0;  // the photo's strand length as compare measures it
    double dash_px = 0;    // the length of dashes that measure the same
    double width_px = 0;   // the photo's strand width as compare measures it (strand_width)
};
StrandScale estimate_strand_scale(const Image& rgb, const Image* mask = nullptr);

// The strand length (as strand_length measures it) of random dashes of `length_px` on a picture
// of `size` x `size`: the table estimate_strand_scale inverts.
double dash_strand_length(double length_px, int size = 192);

// The fine detail compare reports (FidelityStats::photo_detail): the standard deviation of a
// picture's sRGB luma minus its Gaussian blur of `sigma`, over where `mask` is at least 0.5 (null:
// everywhere); 0 over fewer than 2 pixels. What the renderer's adaptive sampling measures its
// noise against (RenderOptions::noise_share).
double photo_fine_detail(const Image& rgb, const Image* mask = nullptr, float sigma = 2.0f);

// CIEDE2000 colour difference (Sharma, Wu, Dalal 2005) of two linear sRGB colours (D65 white = 1).
double delta_e_2000(Rgb a, Rgb b);

}  // namespace pelt
