// Specular-highlight detection for the depth stage. See pelt/highlights.hpp.
#include "pelt/highlights.hpp"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "fastmath.hpp"
#include "pelt/error.hpp"
#include "pelt/parallel.hpp"

namespace pelt {

namespace {
inline float smoothstep(float a, float b, float x) {
    const float t = std::clamp((x - a) / (b - a), 0.0f, 1.0f);
    return t * t * (3.0f - 2.0f * t);
}
}  // namespace

namespace {

// Running minimum over a window of 2r + 1 samples (van Herk / Gil-Werman: three comparisons per
// sample whatever r). `in` holds n contiguous samples, `out` n samples spaced `stride` apart;
// samples beyond the line are ignored.
void min_line(const float* in, float* out, int n, std::size_t stride, int r, std::vector<float>& g,
              std::vector<float>& h) {
    const int block = 2 * r + 1;
    const int padded = ((n + 2 * r) / block + 1) * block;
    g.assign(std::size_t(padded), std::numeric_limits<float>::infinity());
    h.assign(std::size_t(padded), std::numeric_limits<float>::infinity());
    auto at = [&](int i) {  // sample i - r of the line, +inf outside
        const int k = i - r;
        return (k >= 0 && k < n) ? in[k] : std::numeric_limits<float>::infinity();
    };
    for (int b = 0; b < padded; b += block) {
        g[std::size_t(b)] = at(b);
        for (int i = b + 1; i < b + block; ++i) g[std::size_t(i)] = std::min(g[std::size_t(i) - 1], at(i));
        h[std::size_t(b + block - 1)] = at(b + block - 1);
        for (int i = b + block - 2; i >= b; --i) h[std::size_t(i)] = std::min(h[std::size_t(i) + 1], at(i));
    }
    // Window of output x covers padded indices [x, x + 2r].
    for (int x = 0; x < n; ++x) out[std::size_t(x) * stride] = std::min(h[std::size_t(x)], g[std::size_t(x + 2 * r)]);
}

// Erosion (minimum) with a (2r + 1)^2 square, in place, rows then columns; parallel, exact.
void erode_square(Image& img, int r) {
    const int W = img.width(), H = img.height();
    parallel_ranges(std::size_t(H), 16, [&](std::size_t yb, std::size_t ye, std::size_t) {
        std::vector<float> g, h, line(static_cast<std::size_t>(W));
        for (int y = int(yb); y < int(ye); ++y) {
            std::copy(img.row(y), img.row(y) + W, line.begin());
            min_line(line.data(), img.row(y), W, 1, r, g, h);
        }
    });
    parallel_ranges(std::size_t(W), 16, [&](std::size_t xb, std::size_t xe, std::size_t) {
        std::vector<float> g, h, line(static_cast<std::size_t>(H));
        for (int x = int(xb); x < int(xe); ++x) {
            for (int y = 0; y < H; ++y) line[std::size_t(y)] = img.at(x, y);
            min_line(line.data(), &img.at(x, 0), H, std::size_t(W), r, g, h);
        }
    });
}

}  // namespace

Image highlight_confidence(const Image& lum, const Image* matte, const HighlightSettings& s) {
    if (lum.channels() != 1) throw UsageError("highlight detection needs a 1-channel luminance image");
    if (matte && !matte->same_size(lum)) throw UsageError("highlight detection: matte size differs");
    if (!(s.ratio_full > s.ratio_start) || !(s.ratio_start > 0.0f))
        throw UsageError("highlight detection: ratio_full must exceed ratio_start > 0");
    const int W = lum.width(), H = lum.height();
    Image conf(W, H, 1, 1.0f);
    if (lum.empty()) return conf;

    // Local reference: masked Gaussian of log luminance, computed on a box-downsampled copy whose
    // pixels are a quarter of the sigma (the Gaussian hides the box). Each coarse row is summed by
    // one task from its f image rows: parallel and in a fixed order.
    const float sigma_px = std::max(1.0f, s.scale_pct * 0.01f * float(W));
    const int f = std::max(1, int(std::floor(sigma_px / 4.0f)));
    const int w = (W + f - 1) / f, h = (H + f - 1) / f;
    cv::Mat num(h, w, CV_32F, cv::Scalar(0)), den(h, w, CV_32F, cv::Scalar(0));
    std::vector<double> log_sums(std::size_t(h), 0.0), weight_sums(std::size_t(h), 0.0);
    for_each_chunk(std::size_t(h), [&](std::size_t cy) {
        float* nr = num.ptr<float>(int(cy));
        float* dr = den.ptr<float>(int(cy));
        double ls = 0, ws = 0;
        for (int y = int(cy) * f; y < std::min(H, int(cy + 1) * f); ++y) {
            const float* l = lum.row(y);
            const float* m = matte ? matte->row(y) : nullptr;
            for (int x = 0; x < W; ++x) {
                const float wt = m ? m[x] : 1.0f;
                const float v = fastmath::finite_or_zero(l[x]);
                const float lg = wt * fastmath::log(0.5f * (v + std::fabs(v)) + 1e-4f);
                nr[x / f] += lg;
                dr[x / f] += wt;
                ls += lg;
                ws += wt;
            }
        }
        log_sums[cy] = ls;
        weight_sums[cy] = ws;
    });
    double log_sum = 0, weight_sum = 0;
    for (int cy = 0; cy < h; ++cy) {
        log_sum += log_sums[std::size_t(cy)];
        weight_sum += weight_sums[std::size_t(cy)];
    }
    if (weight_sum <= 0) return conf;
    const float average = float(std::exp(log_sum / weight_sum));
    const double sd = double(sigma_px) / f;
    cv::GaussianBlur(num, num, cv::Size(0, 0), sd, sd, cv::BORDER_CONSTANT);
    cv::GaussianBlur(den, den, cv::Size(0, 0), sd, sd, cv::BORDER_CONSTANT);

    parallel_ranges(std::size_t(H), 16, [&](std::size_t yb, std::size_t ye, std::size_t) {
        for (int y = int(yb); y < int(ye); ++y) {
            float* c = conf.row(y);
            const float* l = lum.row(y);
            const float v = std::clamp((float(y) + 0.5f) / float(f) - 0.5f, 0.0f, float(h - 1));
            const int y0 = int(v), y1 = std::min(y0 + 1, h - 1);
            const float fv = v - float(y0);
            for (int x = 0; x < W; ++x) {
                // Bilinear look-up at the pixel centre in the coarse grid.
                const float u = std::clamp((float(x) + 0.5f) / float(f) - 0.5f, 0.0f, float(w - 1));
                const int x0 = int(u), x1 = std::min(x0 + 1, w - 1);
                const float fu = u - float(x0);
                auto bil = [&](const cv::Mat& m) {
                    return (1 - fv) * ((1 - fu) * m.at<float>(y0, x0) + fu * m.at<float>(y0, x1)) +
                           fv * ((1 - fu) * m.at<float>(y1, x0) + fu * m.at<float>(y1, x1));
                };
                const float d = bil(den);
                if (!(d > 1e-6f)) continue;
                const float ref = fastmath::exp(bil(num) / d);
                const float lv = fastmath::finite_or_zero(l[x]);
                const float lp = 0.5f * (lv + std::fabs(lv)) + 1e-4f;
                const float bright = smoothstep(s.min_over_average, s.min_over_average * 1.5f, lp / average);
                c[x] = 1.0f - smoothstep(s.ratio_start, s.ratio_full, lp / ref) * bright;
            }
        }
    });
    const int grow = int(std::lround(s.grow_pct * 0.01f * float(W)));
    if (grow > 0) erode_square(conf, grow);
    return conf;
}

}  // namespace pelt
