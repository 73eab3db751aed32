// Depth from luminance (reference: Khan et al. 2006 as used by the fur paper, section 2.1).
// See pelt/depth.hpp for the steps and their definitions.
#include "pelt/depth.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "fastmath.hpp"
#include "pelt/bilateral.hpp"
#include "pelt/error.hpp"

namespace pelt {
namespace {

constexpr std::size_t kRowsPerChunk = 16;  // fixed chunking: results do not depend on thread count
constexpr float kLogEps = 1e-4f;

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

void require(bool ok, const std::string& what) {
    if (!ok) throw UsageError("depth settings: " + what);
}

}  // namespace

void DepthSettings::validate() const {
    require(std::isfinite(sigmoid_n) && sigmoid_n > 0.05f && sigmoid_n <= 10.0f,
            "sigmoid n must be in (0.05, 10], got " + std::to_string(sigmoid_n));
    require(std::isfinite(sigma_spatial_pct) && sigma_spatial_pct > 0.0f && sigma_spatial_pct <= 100.0f,
            "spatial sigma must be in (0, 100] percent of width, got " + std::to_string(sigma_spatial_pct));
    require(std::isfinite(sigma_intensity_pct) && sigma_intensity_pct >= 0.5f && sigma_intensity_pct <= 1000.0f,
            "intensity sigma must be in [0.5, 1000] percent, got " + std::to_string(sigma_intensity_pct));
    require(std::isfinite(multiplier) && multiplier >= 0.0f && multiplier <= 100.0f,
            "depth multiplier must be in [0, 100], got " + std::to_string(multiplier));
    require(reshape >= 0 && reshape <= 32, "reshape count must be in [0, 32], got " + std::to_string(reshape));
    require(std::isfinite(boundary_pct) && boundary_pct >= 0.0f && boundary_pct <= 100.0f,
            "boundary fall-off must be in [0, 100] percent of width, got " + std::to_string(boundary_pct));
    require(std::isfinite(highlights.scale_pct) && highlights.scale_pct > 0.0f && highlights.scale_pct <= 100.0f,
            "highlight scale must be in (0, 100] percent");
    require(std::isfinite(highlights.ratio_start) && std::isfinite(highlights.ratio_full) &&
                highlights.ratio_start > 0.0f && highlights.ratio_full > highlights.ratio_start,
            "highlight ratios must satisfy 0 < start < full");
    require(highlights.method == HighlightMethod::Local || highlights.method == HighlightMethod::Colour,
            "highlight method must be local or colour");
    require(std::isfinite(highlights.grow_pct) && highlights.grow_pct >= 0.0f && highlights.grow_pct <= 10.0f,
            "highlight growth must be in [0, 10] percent");
}

Image luminance(const Image& rgba) {
    const int C = rgba.channels();
    if (C != 1 && C < 3) throw UsageError("luminance needs a grey or RGB(A) image");
    Image lum = Image::uninitialized(rgba.width(), rgba.height(), 1);
    parallel_ranges(std::size_t(rgba.height()), kRowsPerChunk, [&](std::size_t yb, std::size_t ye, std::size_t) {
        for (std::size_t y = yb; y < ye; ++y) {
            const float* p = rgba.row(int(y));
            float* o = lum.row(int(y));
            const int w = rgba.width();
            if (C == 1) {
                for (int x = 0; x < w; ++x) o[x] = p[x];
            } else {
                for (int x = 0; x < w; ++x) {
                    const float* q = p + std::size_t(x) * C;
                    o[x] = luminance_of(q[0], q[1], q[2]);
                }
            }
        }
    });
    return lum;
}

float semi_saturation(const Image& lum, const Image* weights) {
    if (weights && !weights->same_size(lum)) throw UsageError("semi-saturation: weights size differs");
    const std::size_t H = std::size_t(lum.height());
    const std::size_t chunks = (H + kRowsPerChunk - 1) / kRowsPerChunk;
    std::vector<double> sum(chunks, 0.0), wsum(chunks, 0.0);
    parallel_ranges(H, kRowsPerChunk, [&](std::size_t yb, std::size_t ye, std::size_t c) {
        double s = 0, ws = 0;
        const int w = lum.width();
        for (std::size_t y = yb; y < ye; ++y) {
            const float* l = lum.row(int(y));
            const float* m = weights ? weights->row(int(y)) : nullptr;
            // Eight running sums per row (so the loop vectorises), rows summed in double; the
            // order is fixed, so the result does not depend on the thread count.
            float rs[8] = {}, rw[8] = {};
            auto add = [&](int k, float v, float wt) {
                v = fastmath::finite_or_zero(v);
                v = 0.5f * (v + std::fabs(v));  // max(v, 0) without a select
                rs[k] += wt * fastmath::log(v + kLogEps);
                rw[k] += wt;
            };
            int x = 0;
            if (m) {
                for (; x + 8 <= w; x += 8)
                    for (int k = 0; k < 8; ++k) add(k, l[x + k], m[x + k]);
                for (; x < w; ++x) add(0, l[x], m[x]);
            } else {
                for (; x + 8 <= w; x += 8)
                    for (int k = 0; k < 8; ++k) add(k, l[x + k], 1.0f);
                for (; x < w; ++x) add(0, l[x], 1.0f);
            }
            for (int k = 0; k < 8; ++k) {
                s += rs[k];
                ws += rw[k];
            }
        }
        sum[c] = s;
        wsum[c] = ws;
    });
    double s = 0, ws = 0;
    for (std::size_t c = 0; c < chunks; ++c) {
        s += sum[c];
        ws += wsum[c];
    }
    if (!(ws > 0)) return 0.5f;
    return float(std::exp(s / ws));
}

void apply_sigmoid(Image& lum, float sigma, float n) {
    if (!(sigma > 0.0f) || !(n > 0.0f)) throw UsageError("sigmoid: sigma and n must be positive");
    // Ls = L^n / (L^n + sigma^n) = 1 / (1 + exp(n (ln sigma - ln L))).
    const float nls = n * std::log(sigma);
    parallel_ranges(std::size_t(lum.height()), kRowsPerChunk, [&](std::size_t yb, std::size_t ye, std::size_t) {
        const int w = lum.width();
        for (std::size_t y = yb; y < ye; ++y) {
            float* l = lum.row(int(y));
            for (int x = 0; x < w; ++x) {
                const float v = fastmath::finite_or_zero(l[x]);
                const float t = nls - n * fastmath::log(v);  // log clamps at 1e-30: Ls ~ 0
                l[x] = 1.0f / (1.0f + fastmath::exp(t));
            }
        }
    });
}

void apply_inverse_sigmoid(Image& ls, float sigma, float n) {
    if (!(sigma > 0.0f) || !(n > 0.0f)) throw UsageError("inverse sigmoid: sigma and n must be positive");
    const float inv_n = 1.0f / n;
    parallel_ranges(std::size_t(ls.height()), kRowsPerChunk, [&](std::size_t yb, std::size_t ye, std::size_t) {
        const int w = ls.width();
        for (std::size_t y = yb; y < ye; ++y) {
            float* l = ls.row(int(y));
            for (int x = 0; x < w; ++x) {
                // No clamp of Ls: log(|x| + 1e-30) keeps Ls = 0 and Ls = 1 finite, exp saturates,
                // and the result is capped (a cap on the result cannot be folded into a branch).
                const float s = fastmath::finite_or_zero(l[x]);
                const float d = sigma * fastmath::exp(inv_n * (fastmath::log(s) - fastmath::log(1.0f - s)));
                l[x] = d < 1e30f ? d : 1e30f;
            }
        }
    });
}

void apply_reshape(Image& d, int k) {
    if (k < 0) throw UsageError("reshape count must not be negative");
    if (k == 0) return;
    parallel_ranges(d.value_count(), 1 << 16, [&](std::size_t b, std::size_t e, std::size_t) {
        float* p = d.data();
        for (std::size_t i = b; i < e; ++i) {
            float x = std::clamp(p[i], 0.0f, 1.0f);
            for (int j = 0; j < k; ++j) x = reshape_curve(x);
            p[i] = x;
        }
    });
}

namespace {

// Squared Euclidean distance from every pixel to the nearest pixel outside the matte (matte < 0.5),
// exactly, by the separable lower-envelope-of-parabolas transform (Felzenszwalb and Huttenlocher,
// "Distance transforms of sampled functions", 2012). Pixels beyond the image are not outside: the
// frame is no boundary. With no outside pixel at all every value is kFar.
constexpr double kFar = 1e12;  // far beyond any squared distance in an image

void squared_distance_to_outside(const Image& matte, Image& d2) {
    const int W = matte.width(), H = matte.height();
    // Along rows: the squared distance to the nearest outside pixel of the same row (two sweeps).
    parallel_ranges(std::size_t(H), kRowsPerChunk, [&](std::size_t yb, std::size_t ye, std::size_t) {
        for (int y = int(yb); y < int(ye); ++y) {
            const float* m = matte.row(y);
            float* o = d2.row(y);
            double last = -kFar;
            for (int x = 0; x < W; ++x) {
                if (!(m[x] >= 0.5f)) last = x;
                o[x] = float(x - last);
            }
            last = kFar;
            for (int x = W - 1; x >= 0; --x) {
                if (!(m[x] >= 0.5f)) last = x;
                const double d = std::min(double(o[x]), last - x);
                o[x] = d >= 1e9 ? float(kFar) : float(d * d);
            }
        }
    });
    // Along columns: the lower envelope of parabolas (q - p)^2 + f(p), blocks of 16 columns so the
    // strided reads share cache lines.
    constexpr int kBlock = 16;
    parallel_ranges(std::size_t(W), kBlock, [&](std::size_t xb, std::size_t xe, std::size_t) {
        const std::size_t n = static_cast<std::size_t>(H);
        std::vector<double> f(n), z(n + 1);
        std::vector<int> v(n);
        std::vector<float> col(n * kBlock);
        const int nb = int(xe - xb);
        for (int y = 0; y < H; ++y)
            for (int i = 0; i < nb; ++i) col[std::size_t(i) * n + std::size_t(y)] = d2.at(int(xb) + i, y);
        auto meet = [&](int q, int p) {  // where parabolas rooted at q and p intersect
            return ((f[std::size_t(q)] + double(q) * q) - (f[std::size_t(p)] + double(p) * p)) / (2.0 * (q - p));
        };
        for (int i = 0; i < nb; ++i) {
            float* c = &col[std::size_t(i) * n];
            for (std::size_t y = 0; y < n; ++y) f[y] = c[y];
            std::size_t k = 0;
            v[0] = 0;
            z[0] = -std::numeric_limits<double>::infinity();
            z[1] = std::numeric_limits<double>::infinity();
            for (int q = 1; q < H; ++q) {
                double sq = meet(q, v[k]);
                while (sq <= z[k]) sq = meet(q, v[--k]);  // z[0] = -inf ends the loop
                ++k;
                v[k] = q;
                z[k] = sq;
                z[k + 1] = std::numeric_limits<double>::infinity();
            }
            k = 0;
            for (int q = 0; q < H; ++q) {
                while (z[k + 1] < q) ++k;
                const int p = v[k];
                c[q] = float(std::min(kFar, double(q - p) * (q - p) + f[std::size_t(p)]));
            }
        }
        for (int y = 0; y < H; ++y)
            for (int i = 0; i < nb; ++i) d2.at(int(xb) + i, y) = col[std::size_t(i) * n + std::size_t(y)];
    });
}

}  // namespace

Image boundary_falloff(const Image& matte, float width_px) {
    const int W = matte.width(), H = matte.height();
    Image out = Image::uninitialized(W, H, 1);
    if (matte.empty()) return out;
    if (!(width_px > 0.0f)) {
        for (std::size_t i = 0; i < out.pixel_count(); ++i) out.data()[i] = matte.data()[i] >= 0.5f ? 1.0f : 0.0f;
        return out;
    }
    squared_distance_to_outside(matte, out);
    const float inv = 1.0f / width_px;
    parallel_ranges(std::size_t(H), kRowsPerChunk, [&](std::size_t yb, std::size_t ye, std::size_t) {
        for (int y = int(yb); y < int(ye); ++y) {
            float* o = out.row(y);
            for (int x = 0; x < W; ++x) {
                const float t = std::min(std::sqrt(o[x]) * inv, 1.0f);
                const float u = 1.0f - t;
                o[x] = std::sqrt(std::max(0.0f, 1.0f - u * u));
            }
        }
    });
    return out;
}

namespace {

// The bounding box of the matte's pixels (>= 0.5), or of the whole picture without one; x1 < 0:
// the matte holds none.
struct PixelBox {
    int x0, y0, x1, y1;
};
PixelBox matte_box(const Image* matte, int W, int H) {
    int x0 = W, y0 = H, x1 = -1, y1 = -1;
    if (matte) {
        for (int y = 0; y < H; ++y) {
            const float* m = matte->row(y);
            int first = 0, last = W - 1;
            while (first < W && !(m[first] >= 0.5f)) ++first;
            if (first == W) continue;
            while (!(m[last] >= 0.5f)) --last;
            x0 = std::min(x0, first);
            x1 = std::max(x1, last);
            y0 = std::min(y0, y);
            y1 = y;
        }
    } else {
        x0 = y0 = 0;
        x1 = W - 1;
        y1 = H - 1;
    }
    return {x0, y0, x1, y1};
}

// The largest value of d inside the matte (everywhere without one), in fixed chunks of rows.
float masked_max(const Image& filtered, const Image* matte) {
    const int W = filtered.width();
    const std::size_t H_ = std::size_t(filtered.height());
    const std::size_t chunks = (H_ + kRowsPerChunk - 1) / kRowsPerChunk;
    std::vector<float> chunk_max(chunks, 0.0f);
    parallel_ranges(H_, kRowsPerChunk, [&](std::size_t yb, std::size_t ye, std::size_t c) {
        float lane[8] = {};
        for (int y = int(yb); y < int(ye); ++y) {
            const float* d = filtered.row(y);
            const float* m = matte ? matte->row(y) : nullptr;
            int x = 0;
            for (; x + 8 <= W; x += 8)
                for (int k = 0; k < 8; ++k) {
                    const float v = (!m || m[x + k] >= 0.5f) ? d[x + k] : 0.0f;
                    lane[k] = lane[k] > v ? lane[k] : v;
                }
            for (; x < W; ++x)
                if (!m || m[x] >= 0.5f) lane[0] = std::max(lane[0], d[x]);
        }
        chunk_max[c] = *std::max_element(lane, lane + 8);
    });
    return *std::max_element(chunk_max.begin(), chunk_max.end());
}

// The reference depth: the 99.5th percentile of d inside the matte, from a histogram over
// [0, dmax] (integer counts: exact and order-independent).
float reference_depth(const Image& filtered, const Image* matte, float dmax) {
    const int W = filtered.width();
    const std::size_t H_ = std::size_t(filtered.height());
    const std::size_t chunks = (H_ + kRowsPerChunk - 1) / kRowsPerChunk;
    constexpr int kBins = 4096;
    std::vector<std::array<std::uint32_t, kBins>> hist(chunks);
    const float to_bin = float(kBins) / dmax;
    parallel_ranges(H_, kRowsPerChunk, [&](std::size_t yb, std::size_t ye, std::size_t c) {
        auto& h = hist[c];
        h.fill(0);
        for (int y = int(yb); y < int(ye); ++y) {
            const float* d = filtered.row(y);
            const float* m = matte ? matte->row(y) : nullptr;
            for (int x = 0; x < W; ++x) {
                if (m && !(m[x] >= 0.5f)) continue;
                h[std::size_t(std::min(int(d[x] * to_bin), kBins - 1))]++;
            }
        }
    });
    std::vector<std::uint64_t> total(kBins, 0);
    std::uint64_t count = 0;
    for (const auto& h : hist)
        for (int b = 0; b < kBins; ++b) {
            total[std::size_t(b)] += h[std::size_t(b)];
            count += h[std::size_t(b)];
        }
    const double target = 0.995 * double(count);
    double acc = 0;
    float reference = dmax;
    for (int b = 0; b < kBins; ++b) {
        const double next = acc + double(total[std::size_t(b)]);
        if (next >= target) {
            const double frac = total[std::size_t(b)] ? (target - acc) / double(total[std::size_t(b)]) : 1.0;
            reference = float((double(b) + frac) / to_bin);
            break;
        }
        acc = next;
    }
    reference = std::max(reference, dmax * 1e-6f);
    return reference;
}

// Steps 6-7: normalised by the reference, reshaped, scaled by the multiplier times the object's
// extent, falling off at the matte's boundary; in place.
void normalise_and_shape(Image& filtered, const Image* matte, const DepthSettings& s, float extent, float reference) {
    const int W = filtered.width();
    const std::size_t H_ = std::size_t(filtered.height());
    Image falloff;
    if (matte) falloff = boundary_falloff(*matte, s.boundary_pct * 0.01f * float(W));
    const float scale = s.multiplier * extent;
    const float inv_ref = 1.0f / reference;
    const int reshapes = s.reshape;
    parallel_ranges(H_, kRowsPerChunk, [&](std::size_t yb, std::size_t ye, std::size_t) {
        for (int y = int(yb); y < int(ye); ++y) {
            float* d = filtered.row(y);
            const float* f = matte ? falloff.row(y) : nullptr;
            for (int x = 0; x < W; ++x) {
                float v = d[x] * inv_ref;              // >= 0
                v = 0.5f * (v + 1.0f - std::fabs(v - 1.0f));  // min(v, 1) without a select
                for (int k = 0; k < reshapes; ++k) v = reshape_curve(v);
                d[x] = f ? v * scale * f[x] : v * scale;
            }
        }
    });
}

}  // namespace

DepthResult estimate_depth(const Image& photo, const Image* matte, const DepthSettings& s, const TaskControl* control) {
    s.validate();
    if (photo.empty()) throw UsageError("depth: the photo is empty");
    if (matte && (!matte->same_size(photo) || matte->channels() != 1))
        throw UsageError("depth: the matte must be a 1-channel image of the photo's size");
    const int W = photo.width(), H = photo.height();
    const auto t_start = Clock::now();
    DepthResult result;

    // 1. Luminance.
    auto t0 = Clock::now();
    Image work = luminance(photo);
    result.timings.luminance = since(t0);
    check_cancelled(control);
    if (control) control->report(0.1f);

    // Weights for the statistics and the filter: the matte, or with highlight suppression the
    // highlight confidence times the matte (one plane serves as weights and as confidence).
    t0 = Clock::now();
    const Image* weights = matte;
    const bool local_highlights = s.suppress_highlights && s.highlights.method == HighlightMethod::Local;
    if (s.suppress_highlights && s.highlights.method == HighlightMethod::Colour) {
        // The diffuse part's luminance instead of the whole's: broad highlights too are gone.
        result.colour_split = diffuse_luminance(photo, matte);
        work = std::move(result.colour_split.luminance);
        result.colour_split.luminance = Image();
    }
    if (local_highlights) {
        result.confidence = highlight_confidence(work, matte, s.highlights);
        if (matte)
            for (std::size_t i = 0; i < result.confidence.pixel_count(); ++i)
                result.confidence.data()[i] *= matte->data()[i];
        weights = &result.confidence;
    }
    result.timings.highlights = since(t0);
    check_cancelled(control);

    // 2-3. Semi-saturation and sigmoid.
    t0 = Clock::now();
    const float sigma = std::max(semi_saturation(work, weights), 1e-6f);
    result.semi_saturation = sigma;
    apply_sigmoid(work, sigma, s.sigmoid_n);
    result.timings.sigmoid = since(t0);
    check_cancelled(control);
    if (control) control->report(0.25f);

    // 4. Bilateral filter in sigmoid space.
    t0 = Clock::now();
    BilateralParams bp;
    bp.sigma_spatial = s.sigma_spatial_pct * 0.01f * float(W);
    bp.sigma_range = s.sigma_intensity_pct * 0.01f;
    bp.range_min = 0.0f;
    bp.range_max = 1.0f;
    bilateral_filter_in_place(work, weights, bp, local_highlights ? &result.confidence : nullptr, control);
    Image& filtered = work;
    result.timings.bilateral = since(t0);
    check_cancelled(control);
    if (control) control->report(0.8f);

    // 5. Inverse sigmoid.
    t0 = Clock::now();
    apply_inverse_sigmoid(filtered, sigma, s.sigmoid_n);

    // The region: its bounding box (the object's extent) and the maximum of D inside it.
    const PixelBox box = matte_box(matte, W, H);
    const float dmax = masked_max(filtered, matte);
    if (box.x1 < 0 || !(dmax > 0.0f)) {  // empty region or black: flat zero depth
        result.depth = Image(W, H, 1, 0.0f);
        result.timings.finish = since(t0);
        result.timings.total = since(t_start);
        return result;
    }
    result.extent = float(std::max(box.x1 - box.x0 + 1, box.y1 - box.y0 + 1));

    // The reference depth: the 99.5th percentile of D inside the region.
    const float reference = reference_depth(filtered, matte, dmax);
    result.reference = reference;

    // 6-7. Normalise, reshape, scale, fall off at the boundary; in place, then hand over.
    normalise_and_shape(filtered, matte, s, result.extent, reference);
    result.depth = std::move(filtered);
    result.timings.finish = since(t0);
    result.timings.total = since(t_start);
    if (control) control->report(1.0f);
    return result;
}

std::string depth_plane_problem(const Image& z, int w, int h) {
    const double limit = kMaxDepthPerSide * double(std::max(w, h));
    const float* d = z.data();
    for (std::size_t i = 0; i < z.pixel_count() * std::size_t(z.channels()); ++i) {
        const float v = d[i];
        if (std::isfinite(v) && std::fabs(double(v)) <= limit) continue;
        const std::size_t px = i / std::size_t(z.channels());
        const std::string at = " at pixel (" + std::to_string(px % std::size_t(z.width())) + ", " +
                               std::to_string(px / std::size_t(z.width())) + ")";
        if (!std::isfinite(v)) return "holds a value that is not a finite number" + at;
        char buf[160];
        std::snprintf(buf, sizeof buf, "holds a depth of %.4g px%s, far beyond the %.4g px a %d x %d photo allows", double(v),
                      at.c_str(), limit, w, h);
        return buf;
    }
    return {};
}

}  // namespace pelt
