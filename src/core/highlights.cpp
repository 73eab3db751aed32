// Specular-highlight detection for the depth stage. See pelt/highlights.hpp.
#include "pelt/highlights.hpp"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "fastmath.hpp"
#include "pelt/depth.hpp"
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

const char* to_string(HighlightMethod m) { return m == HighlightMethod::Colour ? "colour" : "local"; }

DiffuseSplit diffuse_luminance(const Image& rgba, const Image* matte) {
    if (rgba.channels() < 3) throw UsageError("colour highlight separation needs an RGB(A) image");
    if (matte && !matte->same_size(rgba)) throw UsageError("colour highlight separation: matte size differs");
    const int W = rgba.width(), H = rgba.height();
    const int C = rgba.channels();
    DiffuseSplit out;
    out.luminance = Image(W, H, 1, 0.0f);
    auto inside = [&](int x, int y) { return !matte || matte->at(x, y) >= 0.5f; };
    auto lum = [](float r, float g, float b) { return 0.2126f * r + 0.7152f * g + 0.0722f * b; };
    // The object's colour. Under the dichromatic model every pixel's chromaticity lies between
    // the diffuse colour's and the light's (white): the highlight only desaturates. So the
    // diffuse colour is the most saturated end, taken robustly: the median chromaticity of the
    // tenth of the region's pixels that are most saturated.
    // (On a grid of at most about a million samples: the colour is a statistic of the region.)
    const int step = std::max(1, int(std::ceil(std::sqrt(double(W) * double(H) / 1e6))));
    std::array<std::vector<float>, 3> all;
    std::vector<float> sat;
    for (int y = 0; y < H; y += step)
        for (int x = 0; x < W; x += step)
            if (inside(x, y)) {
                const float* p = rgba.row(y) + std::size_t(x) * C;
                const float r = fastmath::finite_or_zero(p[0]), g = fastmath::finite_or_zero(p[1]), b = fastmath::finite_or_zero(p[2]);
                const float sum = r + g + b;
                if (!(sum > 1e-6f) || r < 0.0f || g < 0.0f || b < 0.0f) continue;
                all[0].push_back(r / sum);
                all[1].push_back(g / sum);
                all[2].push_back(b / sum);
                sat.push_back(1.0f - 3.0f * std::min({r, g, b}) / sum);
            }
    auto plain = [&]() {
        out.luminance = luminance(rgba);
        return out;
    };
    if (sat.empty()) return plain();
    std::vector<float> sorted = sat;
    const std::size_t at = std::min(sorted.size() - 1, sorted.size() * 9 / 10);
    std::nth_element(sorted.begin(), sorted.begin() + std::ptrdiff_t(at), sorted.end());
    const float sat_cut = sorted[at];
    std::array<std::vector<float>, 3> chroma;
    for (std::size_t i = 0; i < sat.size(); ++i)
        if (sat[i] >= sat_cut)
            for (int k = 0; k < 3; ++k) chroma[std::size_t(k)].push_back(all[std::size_t(k)][i]);
    float total = 0;
    for (int k = 0; k < 3; ++k) {
        std::vector<float>& v = chroma[std::size_t(k)];
        std::nth_element(v.begin(), v.begin() + std::ptrdiff_t(v.size() / 2), v.end());
        out.colour[std::size_t(k)] = std::max(0.0f, v[v.size() / 2]);
        total += out.colour[std::size_t(k)];
    }
    if (!(total > 0.0f)) return plain();
    for (float& c : out.colour) c /= total;
    out.saturation = 1.0f - 3.0f * std::min({out.colour[0], out.colour[1], out.colour[2]});
    if (out.saturation < kMinSaturation) return plain();
    out.separated = true;
    // Each pixel I = d A + s w, w = (1, 1, 1) / 3 (the light's colour, white balanced): least
    // squares over the three channels, d and s not negative. Its diffuse luminance is d lum(A).
    const float a0 = out.colour[0], a1 = out.colour[1], a2 = out.colour[2];
    const float w = 1.0f / 3.0f;
    const float aa = a0 * a0 + a1 * a1 + a2 * a2, aw = w * (a0 + a1 + a2), ww = 3.0f * w * w;
    const float det = aa * ww - aw * aw;  // > 0: A is not grey
    const float lum_a = lum(a0, a1, a2);
    std::vector<double> spec_rows(std::size_t(H), 0.0), light_rows(std::size_t(H), 0.0), res_rows(std::size_t(H), 0.0),
        norm_rows(std::size_t(H), 0.0);
    parallel_ranges(std::size_t(H), 16, [&](std::size_t yb, std::size_t ye, std::size_t) {
        for (int y = int(yb); y < int(ye); ++y) {
            const float* p = rgba.row(y);
            float* o = out.luminance.row(y);
            double spec = 0, light = 0, res = 0, norm = 0;
            for (int x = 0; x < W; ++x, p += C) {
                const float r = fastmath::finite_or_zero(p[0]), g = fastmath::finite_or_zero(p[1]), b = fastmath::finite_or_zero(p[2]);
                const float ai = a0 * r + a1 * g + a2 * b, wi = w * (r + g + b);
                float d = (ww * ai - aw * wi) / det, sp = (aa * wi - aw * ai) / det;
                if (sp < 0.0f) {
                    sp = 0.0f;
                    d = ai / aa;
                }
                d = std::max(0.0f, d);
                o[x] = d * lum_a;
                if (inside(x, y)) {
                    spec += double(sp);
                    light += double(r + g + b);
                    const float er = r - d * a0 - sp * w, eg = g - d * a1 - sp * w, eb = b - d * a2 - sp * w;
                    res += double(er * er + eg * eg + eb * eb);
                    norm += double(r * r + g * g + b * b);
                }
            }
            spec_rows[std::size_t(y)] = spec;
            light_rows[std::size_t(y)] = light;
            res_rows[std::size_t(y)] = res;
            norm_rows[std::size_t(y)] = norm;
        }
    });
    double spec = 0, light = 0, res = 0, norm = 0;
    for (int y = 0; y < H; ++y) {
        spec += spec_rows[std::size_t(y)];
        light += light_rows[std::size_t(y)];
        res += res_rows[std::size_t(y)];
        norm += norm_rows[std::size_t(y)];
    }
    out.specular_share = light > 0 ? spec / light : 0.0;
    out.residual = norm > 0 ? float(std::sqrt(res / norm)) : 0.0f;
    if (out.residual > kMaxResidual) {  // not one colour and white: the model does not hold here
        out.separated = false;
        out.specular_share = 0;
        out.luminance = luminance(rgba);
    }
    return out;
}

}  // namespace pelt
