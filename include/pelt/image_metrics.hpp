// Perceptual image differences for evaluations (docs/evaluation.md): FLIP and SSIM, per pixel,
// and their summaries over a mask.
#pragma once

#include <cstdint>

#include <cstddef>

#include "pelt/image.hpp"

namespace pelt {

// FLIP (Andersson, Nilsson, Akenine-Moller, Oskarsson, Astrom and Fairchild, "FLIP: A Difference
// Evaluator for Alternating Images", HPG 2020), its LDR form: the images in linear RGB (an alpha
// channel is composited over black), clamped to [0, 1]; per pixel a difference in [0, 1].
struct FlipOptions {
    double pixels_per_degree = 67.0;  // the paper's default: a 0.7 m viewing distance from a 24" 4K screen
};
// Both images of one size (3 or 4 channels); 1 channel out.
Image flip_map(const Image& reference, const Image& test, const FlipOptions& options = {});

// SSIM (Wang, Bovik, Sheikh and Simoncelli 2004) by OpenCV's quality module (cv::quality::QualitySSIM,
// an 11 x 11 Gaussian window of sigma 1.5), on the images' sRGB-encoded values: per pixel the mean
// over the colour channels. 1 channel out, 1 where the images agree.
// Computed in bands of `band_rows` rows (each with its neighbours' rows around it), which give
// exactly the map of the whole picture in a fraction of its memory.
Image ssim_map(const Image& reference, const Image& test, int band_rows = 256);

// The peak memory, in bytes, of flip_map and / or ssim_map (and their summaries) over two pictures
// of `pixels` pixels, the pictures themselves included: what a command checks against its memory
// budget before it reads them (measured: docs/file-format.md, "Outputs of pelt-cli").
std::uint64_t metric_memory_bytes(std::uint64_t pixels, bool flip, bool ssim);

// A per-pixel map summarised over the pixels where `mask` (1 channel, the map's size) is at least
// 0.5, or every pixel without one.
struct MapSummary {
    std::size_t pixels = 0;
    double mean = 0;
    double over_0_05 = 0, over_0_1 = 0, over_0_25 = 0;  // shares of those pixels above each value
};
MapSummary summarize_map(const Image& map, const Image* mask = nullptr);

// A difference map in [0, 1] as a colour picture (linear RGBA) for looking at: black through
// purple, red and orange to pale yellow, as FLIP's own pictures are coloured.
Image difference_picture(const Image& map);

}  // namespace pelt
