// Depth from luminance: a 2.5D depth map estimated from one photograph, "dark is deep"
// (Khan, Reinhard, Fleming and Buelthoff 2006, as used by "Rendering fur directly into images",
// Computers & Graphics 2010, section 2.1). Each step is its own function; estimate_depth runs them
// in order. Coordinates are pixels; depth is in pixels too (toward the viewer, 0 at the matte edge).
#pragma once


#include <string>

#include "pelt/highlights.hpp"
#include "pelt/image.hpp"
#include "pelt/parallel.hpp"

namespace pelt {

struct DepthSettings {
    float sigmoid_n = 0.73f;             // exponent n of the sigmoid (step 3)
    float sigma_spatial_pct = 1.2f;      // bilateral spatial sigma, percent of image width (step 4)
    float sigma_intensity_pct = 16.8f;   // bilateral range sigma, percent of the sigmoid range [0, 1]
    float multiplier = 0.35f;            // depth relief as a fraction of the object's size (step 7)
    int reshape = 0;                     // times the reshaping curve f is applied (step 6)
    float boundary_pct = 3.0f;           // width of the fall-off to zero at the matte edge, % of width
    bool suppress_highlights = false;    // detect specular highlights and leave them out (highlights.method says how)
    HighlightSettings highlights;

    // Throws UsageError naming the first bad value.
    void validate() const;
};

// Step 1: luminance of linear RGB(A), L = 0.2126 R + 0.7152 G + 0.0722 B (alpha ignored).
Image luminance(const Image& rgba);

// Step 2: the semi-saturation sigma = exp(mean(log(L + 1e-4))) over the pixels, weighted by
// `weights` (optional: the matte, times highlight confidence). Returns 0.5 if no weight at all.
float semi_saturation(const Image& lum, const Image* weights = nullptr);

// Step 3: the sigmoid Ls = L^n / (L^n + sigma^n), in place. Maps [0, inf) to [0, 1).
void apply_sigmoid(Image& lum, float sigma, float n);

// Step 4 is the masked bilateral filter of pelt/bilateral.hpp, in sigmoid space.

// Step 5: the inverse sigmoid D = sigma (Ls / (1 - Ls))^(1/n), in place (capped at 1e30 as Ls -> 1).
void apply_inverse_sigmoid(Image& ls, float sigma, float n);

// Step 6: the reshaping curve f(x) = 4x^3 - 6x^2 + 3x on [0, 1]: f(0) = 0, f(1/2) = 1/2, f(1) = 1,
// slope 3 at both ends. Steepens the silhouette and flattens the middle (a cushion).
inline float reshape_curve(float x) noexcept { return x * (3.0f + x * (-6.0f + 4.0f * x)); }
// Applies f k times to every value of a depth normalised to [0, 1].
void apply_reshape(Image& normalized, int k);

// Step 7 helper: the factor that brings depth to zero at the matte boundary. Inside the region
// (matte >= 0.5) with d the Euclidean distance to the nearest outside pixel and t = min(d / width, 1)
// the factor is sqrt(1 - (1 - t)^2), a circular arc like the silhouette of a round object: zero at
// the edge, one (with zero slope) from `width_px` inwards. Outside the region it is 0.
Image boundary_falloff(const Image& matte, float width_px);

struct DepthTimings {
    double luminance = 0, highlights = 0, sigmoid = 0, bilateral = 0, finish = 0, total = 0;
};

struct DepthResult {
    Image depth;                 // 1 channel, pixels; 0 outside the matte
    float semi_saturation = 0;   // sigma of step 2
    float reference = 0;         // D that maps to depth 1 before the multiplier (99.5th percentile)
    float extent = 0;            // object size in pixels (larger side of the matte's bounding box)
    Image confidence;            // highlight confidence (times the matte) when local suppression was on, else empty
    // Colour suppression (HighlightMethod::Colour): what the split found (its luminance moved
    // into the filter, so empty here).
    DiffuseSplit colour_split;
    DepthTimings timings;
};

// The whole depth stage on a linear RGBA photo. `matte` (optional, 1 channel, photo size) limits
// the region: without one the whole image is the region and no boundary fall-off is applied.
// After the inverse sigmoid, depth is normalised by its 99.5th percentile within the region
// (clamped to 1), reshaped `reshape` times, multiplied by multiplier x extent and by the
// boundary fall-off. Deterministic for any thread count.
// Depth planes that come from files (depth_edits, a project's depth cache) are checked before any
// hair grows on them: every value finite and |z| at most kMaxDepthPerSide times the photo's larger
// side (no estimate comes near: the relief multiplier is at most 100). Returns "" when the plane is
// sound, else what is wrong with it and where.
constexpr double kMaxDepthPerSide = 1000.0;
std::string depth_plane_problem(const Image& z, int photo_width, int photo_height);

DepthResult estimate_depth(const Image& photo, const Image* matte, const DepthSettings& settings = {},
                           const TaskControl* control = nullptr);

}  // namespace pelt
