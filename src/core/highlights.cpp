// Specular-highlight detection for the depth stage. See pelt/highlights.hpp.
#include "pelt/highlights.hpp"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>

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

Image highlight_confidence(const Image& lum, const Image* matte, const HighlightSettings& s) {
    if (lum.channels() != 1) throw UsageError("highlight detection needs a 1-channel luminance image");
    if (matte && !matte->same_size(lum)) throw UsageError("highlight detection: matte size differs");
    if (!(s.ratio_full > s.ratio_start) || !(s.ratio_start > 0.0f))
        throw UsageError("highlight detection: ratio_full must exceed ratio_start > 0");
    const int W = lum.width(), H = lum.height();
    Image conf(W, H, 1, 1.0f);
    if (lum.empty()) return conf;

    // Local reference: masked Gaussian of log luminance, computed on a box-downsampled copy whose
    // pixels are a quarter of the sigma (the Gaussian hides the box).
    const float sigma_px = std::max(1.0f, s.scale_pct * 0.01f * float(W));
    const int f = std::max(1, int(std::floor(sigma_px / 4.0f)));
    const int w = (W + f - 1) / f, h = (H + f - 1) / f;
    cv::Mat num(h, w, CV_32F, cv::Scalar(0)), den(h, w, CV_32F, cv::Scalar(0));
    double log_sum = 0, weight_sum = 0;
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            const float m = matte ? matte->at(x, y) : 1.0f;
            if (!(m > 0.0f)) continue;
            const float l = fastmath::log(std::max(lum.at(x, y), 0.0f) + 1e-4f);
            num.at<float>(y / f, x / f) += m * l;
            den.at<float>(y / f, x / f) += m;
            log_sum += double(m) * l;
            weight_sum += m;
        }
    if (weight_sum <= 0) return conf;
    const float average = float(std::exp(log_sum / weight_sum));
    const double sd = double(sigma_px) / f;
    cv::GaussianBlur(num, num, cv::Size(0, 0), sd, sd, cv::BORDER_CONSTANT);
    cv::GaussianBlur(den, den, cv::Size(0, 0), sd, sd, cv::BORDER_CONSTANT);

    cv::Mat c(H, W, CV_32F, conf.data());
    parallel_ranges(std::size_t(H), 16, [&](std::size_t yb, std::size_t ye, std::size_t) {
        for (int y = int(yb); y < int(ye); ++y)
            for (int x = 0; x < W; ++x) {
                // Bilinear look-up at the pixel centre in the coarse grid.
                const float u = std::clamp((float(x) + 0.5f) / float(f) - 0.5f, 0.0f, float(w - 1));
                const float v = std::clamp((float(y) + 0.5f) / float(f) - 0.5f, 0.0f, float(h - 1));
                const int x0 = int(u), y0 = int(v), x1 = std::min(x0 + 1, w - 1), y1 = std::min(y0 + 1, h - 1);
                const float fu = u - float(x0), fv = v - float(y0);
                auto bil = [&](const cv::Mat& m) {
                    return (1 - fv) * ((1 - fu) * m.at<float>(y0, x0) + fu * m.at<float>(y0, x1)) +
                           fv * ((1 - fu) * m.at<float>(y1, x0) + fu * m.at<float>(y1, x1));
                };
                const float d = bil(den);
                if (!(d > 1e-6f)) continue;
                const float ref = fastmath::exp(bil(num) / d);
                const float l = std::max(lum.at(x, y), 0.0f) + 1e-4f;
                const float ratio = l / ref;
                const float bright = smoothstep(s.min_over_average, s.min_over_average * 1.5f, l / average);
                c.at<float>(y, x) = 1.0f - smoothstep(s.ratio_start, s.ratio_full, ratio) * bright;
            }
    });
    const int grow = int(std::lround(s.grow_pct * 0.01f * float(W)));
    if (grow > 0) {
        const cv::Mat k = cv::getStructuringElement(cv::MORPH_RECT, cv::Size(2 * grow + 1, 2 * grow + 1));
        cv::erode(c, c, k, cv::Point(-1, -1), 1, cv::BORDER_REPLICATE);
    }
    return conf;
}

}  // namespace pelt
