// Where a pixel's camera samples go and how many it takes: the tent filter's importance sampling,
// the progressive order of a stratified grid, the adaptive budget (RenderOptions::noise_threshold),
// and PixelSampler, which puts them together for a render.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numeric>

#include "pelt/render.hpp"
#include "random.hpp"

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

// A render's camera samples: how many a pixel takes (its budget), each sample's random stream
// (a pure function of the seed, the pixel and the sample's number, so a region draws what the
// whole picture draws), its place in the pixel, and where its stratified light pick falls.
class PixelSampler {
public:
    PixelSampler(const RenderOptions& opt, int width)
        : spp_(opt.samples_per_pixel), strata_(std::max(1, int(std::floor(std::sqrt(double(spp_)))))),
          pow2_grid_((strata_ & (strata_ - 1)) == 0),
          // Adaptive sampling in the shared-sample (splatting) render only: the calibration's
          // lattice and the per-sample shadows keep spp.
          budget_(spp_, opt.share_samples && opt.pixel_step == 1 ? opt.noise_threshold : 0.0f, pow2_grid_ && strata_ * strata_ == spp_),
          progressive_(budget_.adaptive() && pow2_grid_), seed_(opt.seed), width_(width) {
        // A multiplier coprime with spp: s -> s * light_perm mod spp permutes the light strata, so
        // they do not line up with the rows of the pixel strata.
        light_perm_ = std::uint64_t(std::max(1, int(0.618 * spp_))) | 1u;
        while (std::gcd(light_perm_, std::uint64_t(spp_)) != 1) light_perm_ += 2;
    }

    int spp() const { return spp_; }
    const SampleBudget& budget() const { return budget_; }

    // Pixel (x, y)'s rotation of its samples' light strata.
    float rotation(int x, int y) const {
        return float(mix64(mix64(seed_ ^ 0x6c69676874ull) ^ (std::uint64_t(y) * std::uint64_t(width_) + std::uint64_t(x))) >> 40) *
               (1.0f / 16777216.0f);
    }
    // Sample s of pixel (x, y)'s random numbers.
    Rng rng(int x, int y, int s) const {
        return Rng(mix64(seed_) ^ mix64((std::uint64_t(y) * std::uint64_t(width_) + std::uint64_t(x)) * std::uint64_t(kMaxSamplesPerPixel) + std::uint64_t(s)));
    }
    // Sample s's place in [0, 1)^2: stratified in a strata x strata grid (extra samples random).
    // Adaptive, in the order of progressive_cell (every prefix of a power-of-two grid spread over
    // the pixel), and the samples past spp stratified again, spp at a time.
    void place(Rng& rng, int s, float& ux, float& uy) const {
        ux = rng.uniform(), uy = rng.uniform();
        const int cells = strata_ * strata_;
        int c = s < cells ? s : budget_.adaptive() && s >= spp_ ? (s - spp_) % spp_ : -1;
        if (c >= cells) c = -1;
        if (c >= 0) {
            int cx = c % strata_, cy = c / strata_;
            if (progressive_) progressive_cell(c, strata_, cx, cy);
            ux = (float(cx) + ux) / float(strata_);
            uy = (float(cy) + uy) / float(strata_);
        }
    }
    // Sample s's light pick in [0, 1): stratified over the pixel's samples (a permuted stratum per
    // sample, jittered by u, turned by the pixel's rotation and, with `half`, by half a turn more),
    // so the samples share the lights out instead of clumping on one.
    float light_pick(int s, float u, float rotation, bool half = false) const {
        float v = (float((std::uint64_t(s) * light_perm_) % std::uint64_t(spp_)) + u) / float(spp_) + rotation;
        if (half) v += 0.5f;
        return v - std::floor(v);
    }

private:
    int spp_, strata_;
    bool pow2_grid_;  // progressive_cell's grids
    SampleBudget budget_;
    bool progressive_;
    std::uint64_t seed_;
    int width_;
    std::uint64_t light_perm_ = 1;
};

}  // namespace pelt::rendering
