// Where a pixel's camera samples go and how many it takes: the tent filter's importance sampling,
// the progressive order of a stratified grid, and the adaptive budget (RenderOptions::noise_threshold).
#pragma once

#include <algorithm>
#include <cmath>

namespace pelt::rendering {

// The per-sample random streams of a pixel are numbered below this (sample_rng).
constexpr int kMaxSamplesPerPixel = 4096;

// Importance sampling of the tent filter of radius 1: offsets in (-1, 1) with density 1 - |x|.
inline float tent(float u) { return u < 0.5f ? std::sqrt(2.0f * u) - 1.0f : 1.0f - std::sqrt(2.0f - 2.0f * u); }

// Cell c of a strata x strata grid (strata a power of two) in progressive order: c's base-4
// digits, least significant first, pick the 2 x 2 quadrant at each level from the coarsest down,
// each in the order (0,0), (1,1), (0,1), (1,0). So the first 4 samples fall one in each quadrant,
// the first 8 cover every row and column of a 4 x 4 grid, and every prefix of 4^k is a full
// stratification at that level: a pixel that stops early still has spread-out samples.
inline void progressive_cell(int c, int strata, int& cx, int& cy) {
    static constexpr int dx[4] = {0, 1, 0, 1}, dy[4] = {0, 1, 1, 0};
    cx = cy = 0;
    for (int half = strata / 2; half >= 1; half /= 2, c /= 4) {
        cx += dx[c % 4] * half;
        cy += dy[c % 4] * half;
    }
}

// How many camera samples a pixel takes (RenderOptions::noise_threshold). Fixed: spp. Adaptive:
// a first batch of spp / 2 where their order is progressive (else spp), and from its variance as
// many more, up to 4 spp, as bring the standard error of the pixel's mean luminance, in display
// terms (times the sRGB curve's slope at that mean, so a dark pixel's error counts as the eye
// sees it), down to the threshold: samples go where the fur's sub-pixel strands, glints and edges are, not into the
// photo around it or smooth fur. The decision is the pixel's own samples' alone, so it is the same
// whatever the tile, region or thread. (The adaptive sampling of production renderers, as
// Cycles' noise threshold and Arnold's adaptive AA do it.)
class SampleBudget {
public:
    SampleBudget(int spp, float threshold, bool progressive)
        : spp_(std::max(1, spp)), threshold_(threshold), adaptive_(threshold > 0.0f && spp >= 4) {
        first_ = adaptive_ && progressive ? spp_ / 2 : spp_;
        most_ = adaptive_ ? std::min(4 * spp_, kMaxSamplesPerPixel) : spp_;
    }
    bool adaptive() const { return adaptive_; }
    int first() const { return first_; }
    int most() const { return most_; }
    // After the first batch (n samples whose composite luminances sum to `sum`, their squares to
    // `sq`): the pixel's count, as many as bring the standard error of its mean down to the
    // threshold (in steps of the first batch, at least that batch, at most most()).
    int count(int n, double sum, double sq) const {
        if (!adaptive_ || n < 2) return n;
        const double mean = sum / n;
        const double var = std::max(0.0, (sq - sum * mean) / double(n - 1));
        // d/dY of 1.055 Y^(1/2.4): the sRGB curve's slope (not below 1 % luminance).
        const double slope = 0.4396 * std::pow(std::max(mean, 0.01), 1.0 / 2.4 - 1.0);
        const double t = double(threshold_) / slope;
        const double want = var / (t * t);
        if (!(want > double(n))) return n;
        if (!(want < double(most_))) return most_;
        return std::min(most_, int(std::ceil(want / double(first_))) * first_);
    }

private:
    int spp_;
    float threshold_;
    bool adaptive_;
    int first_ = 1, most_ = 1;
};

}  // namespace pelt::rendering
