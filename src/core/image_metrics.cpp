#include "pelt/image_metrics.hpp"

#include <opencv2/imgproc.hpp>
#include <opencv2/quality/qualityssim.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <new>
#include <vector>

#include "pelt/error.hpp"
#include "pelt/parallel.hpp"

namespace pelt {

namespace {

// Working memory per pixel at each metric's peak, beyond the two pictures and the map (the growth
// of the peak resident size from a 1 to a 4 megapixel pair: 122 bytes a pixel for FLIP, 73 for
// SSIM in bands, 40 of each the pictures and the map), with a margin.
constexpr std::uint64_t kFlipBytesPerPixel = 96;
constexpr std::uint64_t kSsimBytesPerPixel = 48;

// Runs OpenCV work, turning its failure to allocate (an assertion "u != 0" in Mat::create, or
// StsNoMem) into std::bad_alloc, which the commands report as "out of memory", and any other
// OpenCV error into a ProcessingError naming the metric.
template <class F>
auto with_opencv(const char* metric, F&& work) {
    try {
        return work();
    } catch (const cv::Exception& e) {
        if (e.code == cv::Error::StsNoMem || e.err == "u != 0") throw std::bad_alloc();
        throw ProcessingError(std::string(metric) + ": OpenCV failed: " + e.err);
    }
}

constexpr double kPi = 3.14159265358979323846;

// Linear sRGB (D65) to CIE XYZ and back (IEC 61966-2-1's matrix).
constexpr double kToXyz[3][3] = {{0.4124, 0.3576, 0.1805}, {0.2126, 0.7152, 0.0722}, {0.0193, 0.1192, 0.9505}};
constexpr double kFromXyz[3][3] = {{3.2406, -1.5372, -0.4986}, {-0.9689, 1.8758, 0.0415}, {0.0557, -0.2040, 1.0570}};
constexpr double kWhite[3] = {0.9505, 1.0, 1.0890};  // XYZ of linear RGB (1, 1, 1)

void check_pair(const Image& a, const Image& b, const char* what) {
    if (a.empty() || !a.same_size(b) || a.channels() < 3 || b.channels() < 3)
        throw UsageError(std::string(what) + ": the two images must be colour images of one size");
}

// The colour of pixel i in linear RGB, [0, 1]: an alpha channel is composited over black (the
// colour is premultiplied already).
std::array<double, 3> linear_rgb(const Image& im, std::size_t i) {
    const float* p = im.data() + i * std::size_t(im.channels());
    std::array<double, 3> c;
    for (int k = 0; k < 3; ++k) c[std::size_t(k)] = std::clamp(std::isfinite(p[k]) ? double(p[k]) : 0.0, 0.0, 1.0);
    return c;
}

std::array<double, 3> mat3(const double m[3][3], const std::array<double, 3>& v) {
    return {m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2], m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
            m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2]};
}

// FLIP's opponent space YyCxCz: CIELAB without its cube root (Yy = 116 Y/Yn - 16,
// Cx = 500 (X/Xn - Y/Yn), Cz = 200 (Y/Yn - Z/Zn)), so that filtering in it is linear in light.
std::array<double, 3> xyz_to_ycxcz(const std::array<double, 3>& x) {
    const double xn = x[0] / kWhite[0], yn = x[1] / kWhite[1], zn = x[2] / kWhite[2];
    return {116.0 * yn - 16.0, 500.0 * (xn - yn), 200.0 * (yn - zn)};
}
std::array<double, 3> ycxcz_to_xyz(const std::array<double, 3>& c) {
    const double yn = (c[0] + 16.0) / 116.0;
    return {(c[1] / 500.0 + yn) * kWhite[0], yn * kWhite[1], (yn - c[2] / 200.0) * kWhite[2]};
}

// CIELAB from XYZ (D65), then the Hunt effect: chroma shrinks with lightness (a, b times L / 100).
std::array<double, 3> hunt_lab(const std::array<double, 3>& x) {
    auto f = [](double t) {
        constexpr double d = 6.0 / 29.0;
        return t > d * d * d ? std::cbrt(t) : t / (3.0 * d * d) + 4.0 / 29.0;
    };
    const double fx = f(x[0] / kWhite[0]), fy = f(x[1] / kWhite[1]), fz = f(x[2] / kWhite[2]);
    const double L = 116.0 * fy - 16.0, a = 500.0 * (fx - fy), b = 200.0 * (fy - fz);
    return {L, 0.01 * L * a, 0.01 * L * b};
}

// HyAB: city-block in lightness, Euclidean in chroma (Abasi et al. 2019).
double hyab(const std::array<double, 3>& p, const std::array<double, 3>& q) {
    return std::abs(p[0] - q[0]) + std::hypot(p[1] - q[1], p[2] - q[2]);
}

// The FLIP paper's constants.
constexpr double kQc = 0.7, kPc = 0.4, kPt = 0.95;   // colour: HyAB exponent, the compression's knee
constexpr double kQf = 0.5, kFeatureWidth = 0.082;   // features: exponent, detector width in degrees
// Contrast sensitivity of each YyCxCz channel as a sum of two Gaussians in the spatial domain:
// a1, b1, a2, b2 (degrees^2) of S(r) = sum a sqrt(pi / b) exp(-pi^2 r^2 / b).
constexpr double kCsf[3][4] = {{1.0, 0.0047, 0.0, 1e-5}, {1.0, 0.0053, 0.0, 1e-5}, {34.1, 0.04, 13.5, 0.025}};

// A plane convolved with a separable kernel (kx along x, ky along y), edges replicated.
cv::Mat separable(const cv::Mat& plane, const std::vector<float>& kx, const std::vector<float>& ky) {
    cv::Mat out;
    cv::sepFilter2D(plane, out, CV_32F, cv::Mat(kx, true), cv::Mat(ky, true), cv::Point(-1, -1), 0.0, cv::BORDER_REPLICATE);
    return out;
}

// The CSF-filtered YyCxCz planes of an image, as Hunt-adjusted CIELAB (3 planes).
std::array<cv::Mat, 3> filtered_lab(const Image& im, double ppd, std::array<cv::Mat, 3>& ycxcz) {
    const int w = im.width(), h = im.height();
    for (cv::Mat& m : ycxcz) m.create(h, w, CV_32F);
    parallel_ranges(std::size_t(h), 16, [&](std::size_t y0, std::size_t y1, std::size_t) {
        for (std::size_t y = y0; y < y1; ++y)
            for (int x = 0; x < w; ++x) {
                const auto c = xyz_to_ycxcz(mat3(kToXyz, linear_rgb(im, y * std::size_t(w) + std::size_t(x))));
                for (int k = 0; k < 3; ++k) ycxcz[std::size_t(k)].at<float>(int(y), x) = float(c[std::size_t(k)]);
            }
    });
    // One radius for every channel, from the widest Gaussian: 3 standard deviations.
    const double bmax = 0.04;
    const int radius = int(std::ceil(3.0 * std::sqrt(bmax / (2.0 * kPi * kPi)) * ppd));
    std::array<cv::Mat, 3> filtered;
    for (int k = 0; k < 3; ++k) {
        // Each Gaussian term is separable; the sum of both is normalised to 1 over the kernel.
        std::vector<std::vector<float>> g(2);
        double total = 0;
        std::array<double, 2> weight{};
        for (int t = 0; t < 2; ++t) {
            const double a = kCsf[k][2 * t], b = kCsf[k][2 * t + 1];
            double s = 0;
            for (int i = -radius; i <= radius; ++i) {
                const double d = double(i) / ppd;  // degrees
                g[std::size_t(t)].push_back(float(std::exp(-kPi * kPi * d * d / b)));
                s += g[std::size_t(t)].back();
            }
            weight[std::size_t(t)] = a * std::sqrt(kPi / b);
            total += weight[std::size_t(t)] * s * s;
        }
        cv::Mat sum = cv::Mat::zeros(h, w, CV_32F);
        for (int t = 0; t < 2; ++t) {
            if (weight[std::size_t(t)] == 0.0) continue;
            sum += separable(ycxcz[std::size_t(k)], g[std::size_t(t)], g[std::size_t(t)]) * (weight[std::size_t(t)] / total);
        }
        filtered[std::size_t(k)] = sum;
    }
    // Back to linear RGB, clamped to what the display shows, then to Hunt-adjusted CIELAB.
    std::array<cv::Mat, 3> lab;
    for (cv::Mat& m : lab) m.create(h, w, CV_32F);
    parallel_ranges(std::size_t(h), 16, [&](std::size_t y0, std::size_t y1, std::size_t) {
        for (std::size_t y = y0; y < y1; ++y)
            for (int x = 0; x < w; ++x) {
                const int yy = int(y);
                auto rgb = mat3(kFromXyz, ycxcz_to_xyz({filtered[0].at<float>(yy, x), filtered[1].at<float>(yy, x), filtered[2].at<float>(yy, x)}));
                for (double& v : rgb) v = std::clamp(v, 0.0, 1.0);
                const auto L = hunt_lab(mat3(kToXyz, rgb));
                for (int k = 0; k < 3; ++k) lab[std::size_t(k)].at<float>(yy, x) = float(L[std::size_t(k)]);
            }
    });
    return lab;
}

// The edge and point feature magnitudes of a luminance plane in [0, 1]: first and second
// derivatives of a Gaussian of sigma 0.5 x 0.082 degrees.
std::pair<cv::Mat, cv::Mat> features(const cv::Mat& lum, double ppd) {
    const double sd = 0.5 * kFeatureWidth * ppd;
    const int radius = int(std::ceil(3.0 * sd));
    std::vector<float> g, d1, d2;
    for (int i = -radius; i <= radius; ++i) {
        const double x = double(i), e = std::exp(-x * x / (2.0 * sd * sd));
        g.push_back(float(e));
        d1.push_back(float(-x * e));
        d2.push_back(float((x * x / (sd * sd) - 1.0) * e));
    }
    // The smoothing sums to 1; each derivative's positive weights sum to 1 and its negative ones
    // to -1, so a step or a dot of full contrast answers about 1.
    auto normalise = [](std::vector<float>& k, bool split) {
        double pos = 0, neg = 0;
        for (float v : k) (v > 0 ? pos : neg) += v;
        for (float& v : k) {
            if (!split) v = float(v / (pos + neg));
            else v = float(v > 0 ? v / pos : (neg < 0 ? v / -neg : 0.0));
        }
    };
    normalise(g, false);
    normalise(d1, true);
    normalise(d2, true);
    const cv::Mat ex = separable(lum, d1, g), ey = separable(lum, g, d1);
    const cv::Mat px = separable(lum, d2, g), py = separable(lum, g, d2);
    cv::Mat edge, point;
    cv::magnitude(ex, ey, edge);
    cv::magnitude(px, py, point);
    return {edge, point};
}

}  // namespace

static Image flip_map_unguarded(const Image& reference, const Image& test, const FlipOptions& options);
static Image ssim_map_unguarded(const Image& reference, const Image& test, int band_rows);

Image flip_map(const Image& reference, const Image& test, const FlipOptions& options) {
    return with_opencv("FLIP", [&] { return flip_map_unguarded(reference, test, options); });
}

Image ssim_map(const Image& reference, const Image& test, int band_rows) {
    return with_opencv("SSIM", [&] { return ssim_map_unguarded(reference, test, band_rows); });
}

static Image flip_map_unguarded(const Image& reference, const Image& test, const FlipOptions& options) {
    check_pair(reference, test, "FLIP");
    if (!(options.pixels_per_degree >= 1.0 && options.pixels_per_degree <= 1000.0))
        throw UsageError("FLIP: pixels per degree must be in [1, 1000]");
    const double ppd = options.pixels_per_degree;
    const int w = reference.width(), h = reference.height();
    std::array<cv::Mat, 3> yr, yt;
    const std::array<cv::Mat, 3> lr = filtered_lab(reference, ppd, yr), lt = filtered_lab(test, ppd, yt);
    // Features on the unfiltered achromatic channel, as luminance in [0, 1].
    cv::Mat lum_r = (yr[0] + 16.0) / 116.0, lum_t = (yt[0] + 16.0) / 116.0;
    // Plain names, not structured bindings: the rows' lambda below captures them (clang 14, which
    // builds the fuzz targets, cannot capture a structured binding).
    const std::pair<cv::Mat, cv::Mat> fr = features(lum_r, ppd), ft = features(lum_t, ppd);
    const cv::Mat &edge_r = fr.first, &point_r = fr.second, &edge_t = ft.first, &point_t = ft.second;
    // The colour error's scale: the HyAB distance between (Hunt-adjusted) green and blue, the
    // largest two displayable colours are apart.
    const double cmax = std::pow(hyab(hunt_lab(mat3(kToXyz, {0, 1, 0})), hunt_lab(mat3(kToXyz, {0, 0, 1}))), kQc);
    const double knee = kPc * cmax;
    Image out(w, h, 1);
    parallel_ranges(std::size_t(h), 16, [&](std::size_t y0, std::size_t y1, std::size_t) {
        for (std::size_t y = y0; y < y1; ++y)
            for (int x = 0; x < w; ++x) {
                const int yy = int(y);
                const double e = std::pow(hyab({lr[0].at<float>(yy, x), lr[1].at<float>(yy, x), lr[2].at<float>(yy, x)},
                                               {lt[0].at<float>(yy, x), lt[1].at<float>(yy, x), lt[2].at<float>(yy, x)}),
                                          kQc);
                // Compressed: small differences spread over [0, p_t], the rest into [p_t, 1].
                const double colour = e < knee ? kPt / knee * e : kPt + (e - knee) / (cmax - knee) * (1.0 - kPt);
                const double fe = std::abs(edge_r.at<float>(yy, x) - edge_t.at<float>(yy, x));
                const double fp = std::abs(point_r.at<float>(yy, x) - point_t.at<float>(yy, x));
                const double feature = std::pow(std::min(1.0, std::max(fe, fp) / std::sqrt(2.0)), kQf);
                // FLIP = colour error ^ (1 - feature error).
                out.at(x, yy) = float(std::clamp(std::pow(std::clamp(colour, 0.0, 1.0), 1.0 - feature), 0.0, 1.0));
            }
    });
    return out;
}

std::uint64_t metric_memory_bytes(std::uint64_t pixels, bool flip, bool ssim) {
    // Per pixel: the two pictures as read (RGBA floats, 16 bytes each), the map and its summary,
    // and the metric's working planes at their peak (FLIP: the Lab and YCxCz planes of both and
    // the feature filters; SSIM: a band's OpenCV means, variances and covariance, and the map).
    // The metrics run one after the other, each freeing its planes: the larger one is the peak.
    const std::uint64_t per_pixel = 2 * 16 + 8 + std::max(flip ? kFlipBytesPerPixel : 0, ssim ? kSsimBytesPerPixel : 0);
    return pixels * per_pixel;
}

static Image ssim_map_unguarded(const Image& reference, const Image& test, int band_rows) {
    check_pair(reference, test, "SSIM");
    if (band_rows < 1) throw UsageError("SSIM: a band needs at least one row");
    const int w = reference.width(), h = reference.height();
    // OpenCV's SSIM works on whole three-channel float planes (its means, variances and covariance:
    // some 400 bytes a pixel). In bands of rows, each with kSsimApron rows of its neighbours above
    // and below (more than the 11 x 11 Gaussian window's reach of 5), every row of the map is the
    // one the whole picture gives, in a fraction of the memory.
    constexpr int kSsimApron = 8;
    // OpenCV's SSIM constants are those of 8-bit values: the sRGB codes, as floats.
    auto codes = [&](const Image& im, int y0, int y1) {
        cv::Mat m(y1 - y0, w, CV_32FC3);
        for (int y = y0; y < y1; ++y)
            for (int x = 0; x < w; ++x) {
                const auto c = linear_rgb(im, std::size_t(y) * std::size_t(w) + std::size_t(x));
                m.at<cv::Vec3f>(y - y0, x) = {255.0f * linear_to_srgb(float(c[0])), 255.0f * linear_to_srgb(float(c[1])),
                                              255.0f * linear_to_srgb(float(c[2]))};
            }
        return m;
    };
    Image out(w, h, 1);
    for (int b0 = 0; b0 < h; b0 += band_rows) {
        const int b1 = std::min(h, b0 + band_rows);
        const int y0 = std::max(0, b0 - kSsimApron), y1 = std::min(h, b1 + kSsimApron);
        cv::Mat quality;
        cv::quality::QualitySSIM::compute(codes(reference, y0, y1), codes(test, y0, y1), quality);
        cv::Mat q32;
        quality.convertTo(q32, CV_MAKETYPE(CV_32F, quality.channels()));
        const int qc = q32.channels();
        if (q32.rows != y1 - y0 || q32.cols != w || qc < 3) throw ProcessingError("SSIM: OpenCV's quality map is not the pictures' size");
        for (int y = b0; y < b1; ++y) {
            const float* row = q32.ptr<float>(y - y0);
            for (int x = 0; x < w; ++x) out.at(x, y) = (row[x * qc] + row[x * qc + 1] + row[x * qc + 2]) / 3.0f;  // the colour channels
        }
    }
    return out;
}

MapSummary summarize_map(const Image& map, const Image* mask) {
    if (map.empty() || map.channels() != 1) throw UsageError("summarize_map: a one-channel map is needed");
    if (mask && (!mask->same_size(map) || mask->channels() != 1)) throw UsageError("summarize_map: the mask must be the map's size");
    MapSummary s;
    double sum = 0;
    std::size_t a = 0, b = 0, c = 0;
    for (std::size_t i = 0; i < map.pixel_count(); ++i) {
        if (mask && !(mask->data()[i] >= 0.5f)) continue;
        const double v = map.data()[i];
        ++s.pixels;
        sum += v;
        a += v > 0.05;
        b += v > 0.1;
        c += v > 0.25;
    }
    if (s.pixels) {
        const double n = double(s.pixels);
        s.mean = sum / n;
        s.over_0_05 = double(a) / n;
        s.over_0_1 = double(b) / n;
        s.over_0_25 = double(c) / n;
    }
    return s;
}

Image difference_picture(const Image& map) {
    // Stops of the colour ramp (sRGB), evenly spaced over [0, 1].
    static const float stops[6][3] = {{0.00f, 0.00f, 0.02f}, {0.23f, 0.06f, 0.44f}, {0.55f, 0.16f, 0.51f},
                                      {0.87f, 0.29f, 0.38f}, {0.99f, 0.62f, 0.42f}, {0.99f, 0.99f, 0.75f}};
    Image out(map.width(), map.height(), 4);
    for (std::size_t i = 0; i < map.pixel_count(); ++i) {
        const float v = std::clamp(std::isfinite(map.data()[i]) ? map.data()[i] : 0.0f, 0.0f, 1.0f) * 5.0f;
        const int k = std::min(4, int(v));
        const float t = v - float(k);
        float* p = out.data() + i * 4;
        for (int c = 0; c < 3; ++c) p[c] = srgb_to_linear(stops[k][c] + (stops[k + 1][c] - stops[k][c]) * t);
        p[3] = 1.0f;
    }
    return out;
}

}  // namespace pelt
