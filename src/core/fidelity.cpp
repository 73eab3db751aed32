// Fidelity statistics of a render against its photo. See pelt/fidelity.hpp and docs/fidelity.md.
#include "pelt/fidelity.hpp"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "pelt/error.hpp"
#include "pelt/orientation.hpp"
#include "pelt/parallel.hpp"
#include "random.hpp"

namespace pelt {

namespace {

constexpr double kPi = 3.14159265358979323846;
double deg(double r) { return r * 180.0 / kPi; }
double rad(double d) { return d * kPi / 180.0; }

struct Lab {
    double L, a, b;
};

// Linear sRGB (D65) -> CIE XYZ -> CIELAB with the D65 white.
Lab to_lab(Rgb c) {
    const double r = c.r, g = c.g, b = c.b;
    const double X = (0.4124 * r + 0.3576 * g + 0.1805 * b) / 0.95047;
    const double Y = 0.2126 * r + 0.7152 * g + 0.0722 * b;
    const double Z = (0.0193 * r + 0.1192 * g + 0.9505 * b) / 1.08883;
    auto f = [](double t) {
        constexpr double d = 6.0 / 29.0;
        return t > d * d * d ? std::cbrt(t) : t / (3.0 * d * d) + 4.0 / 29.0;
    };
    const double fx = f(X), fy = f(Y), fz = f(Z);
    return {116.0 * fy - 16.0, 500.0 * (fx - fy), 200.0 * (fy - fz)};
}

// CIEDE2000 (Sharma, Wu, Dalal 2005, eqs. 1-22), angles in degrees as the paper writes them.
double ciede2000(const Lab& p, const Lab& q) {
    const double c1 = std::hypot(p.a, p.b), c2 = std::hypot(q.a, q.b);
    const double cbar = 0.5 * (c1 + c2), cbar7 = std::pow(cbar, 7.0);
    const double G = 0.5 * (1.0 - std::sqrt(cbar7 / (cbar7 + std::pow(25.0, 7.0))));
    const double a1 = (1.0 + G) * p.a, a2 = (1.0 + G) * q.a;
    const double C1 = std::hypot(a1, p.b), C2 = std::hypot(a2, q.b);
    auto hue = [](double b, double a) {
        if (a == 0 && b == 0) return 0.0;
        double h = deg(std::atan2(b, a));
        return h < 0 ? h + 360.0 : h;
    };
    const double h1 = hue(p.b, a1), h2 = hue(q.b, a2);
    const double dL = q.L - p.L, dC = C2 - C1;
    double dh = 0;
    if (C1 * C2 != 0) {
        dh = h2 - h1;
        if (dh > 180) dh -= 360;
        else if (dh < -180) dh += 360;
    }
    const double dH = 2.0 * std::sqrt(C1 * C2) * std::sin(rad(dh) / 2.0);
    const double Lbar = 0.5 * (p.L + q.L), Cbar = 0.5 * (C1 + C2);
    double hbar = h1 + h2;
    if (C1 * C2 != 0) {
        if (std::fabs(h1 - h2) <= 180) hbar = 0.5 * (h1 + h2);
        else if (h1 + h2 < 360) hbar = 0.5 * (h1 + h2 + 360);
        else hbar = 0.5 * (h1 + h2 - 360);
    }
    const double T = 1.0 - 0.17 * std::cos(rad(hbar - 30)) + 0.24 * std::cos(rad(2 * hbar)) + 0.32 * std::cos(rad(3 * hbar + 6)) -
                     0.20 * std::cos(rad(4 * hbar - 63));
    const double dtheta = 30.0 * std::exp(-std::pow((hbar - 275.0) / 25.0, 2.0));
    const double Cbar7 = std::pow(Cbar, 7.0);
    const double RC = 2.0 * std::sqrt(Cbar7 / (Cbar7 + std::pow(25.0, 7.0)));
    const double SL = 1.0 + 0.015 * (Lbar - 50) * (Lbar - 50) / std::sqrt(20.0 + (Lbar - 50) * (Lbar - 50));
    const double SC = 1.0 + 0.045 * Cbar, SH = 1.0 + 0.015 * Cbar * T;
    const double RT = -std::sin(rad(2.0 * dtheta)) * RC;
    const double l = dL / SL, c = dC / SC, h = dH / SH;
    return std::sqrt(std::max(0.0, l * l + c * c + h * h + RT * c * h));
}

Rgb rgb_at(const Image& im, int x, int y) {
    const float* p = im.pixel(x, y);
    if (im.channels() >= 3) return {p[0], p[1], p[2]};
    return {p[0], p[0], p[0]};
}

double luma_srgb(Rgb c) {
    return 0.2126 * linear_to_srgb(std::clamp(c.r, 0.0f, 1.0f)) + 0.7152 * linear_to_srgb(std::clamp(c.g, 0.0f, 1.0f)) +
           0.0722 * linear_to_srgb(std::clamp(c.b, 0.0f, 1.0f));
}

// Standard deviation over the mask of the image minus its Gaussian blur.
double fine_detail(const cv::Mat& luma, const cv::Mat& mask, float sigma) {
    cv::Mat blur;
    cv::GaussianBlur(luma, blur, cv::Size(0, 0), sigma, sigma, cv::BORDER_REFLECT);
    double s = 0, s2 = 0;
    std::size_t n = 0;
    for (int y = 0; y < luma.rows; ++y)
        for (int x = 0; x < luma.cols; ++x) {
            if (!mask.at<unsigned char>(y, x)) continue;
            const double d = double(luma.at<float>(y, x)) - blur.at<float>(y, x);
            s += d;
            s2 += d * d;
            ++n;
        }
    if (n < 2) return 0;
    const double m = s / double(n);
    return std::sqrt(std::max(0.0, s2 / double(n) - m * m));
}

cv::Mat to_mat(const Image& plane) {
    cv::Mat m(plane.height(), plane.width(), CV_32F);
    for (int y = 0; y < plane.height(); ++y)
        for (int x = 0; x < plane.width(); ++x) m.at<float>(y, x) = plane.at(x, y);
    return m;
}

Image luma_plane(const Image& rgb) {
    Image l(rgb.width(), rgb.height(), 1);
    for (int y = 0; y < rgb.height(); ++y)
        for (int x = 0; x < rgb.width(); ++x) l.at(x, y) = float(luma_srgb(rgb_at(rgb, x, y)));
    return l;
}

// RMS over the mask of CIELAB a* and b* minus their blur: colour that changes from pixel to pixel.
double colour_speckle(const Image& rgb, const cv::Mat& mask, float sigma) {
    const int W = rgb.width(), H = rgb.height();
    cv::Mat a(H, W, CV_32F), b(H, W, CV_32F);
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            const Rgb c = rgb_at(rgb, x, y);
            const Lab l = to_lab({std::clamp(c.r, 0.0f, 1.0f), std::clamp(c.g, 0.0f, 1.0f), std::clamp(c.b, 0.0f, 1.0f)});
            a.at<float>(y, x) = float(l.a);
            b.at<float>(y, x) = float(l.b);
        }
    const double da = fine_detail(a, mask, sigma), db = fine_detail(b, mask, sigma);
    return std::sqrt(0.5 * (da * da + db * db));
}

double masked_mean(const Image& v, const Image& mask) {
    double s = 0;
    std::size_t n = 0;
    for (std::size_t i = 0; i < v.pixel_count(); ++i)
        if (mask.data()[i] > 0.5f) {
            s += v.data()[i];
            ++n;
        }
    return n ? s / double(n) : 0.0;
}

float bilinear(const cv::Mat& m, float x, float y) {
    const int x0 = int(std::floor(x)), y0 = int(std::floor(y));
    const float fx = x - float(x0), fy = y - float(y0);
    const float* r0 = m.ptr<float>(y0);
    const float* r1 = m.ptr<float>(y0 + 1);
    return (r0[x0] * (1 - fx) + r0[x0 + 1] * fx) * (1 - fy) + (r1[x0] * (1 - fx) + r1[x0 + 1] * fx) * fy;
}

}  // namespace

namespace {

// The median over a grid of patches inside `mask` of the shift at which a patch of the strands'
// band (the luma smoothed over strand_grain_sigma less its blur of detail_sigma: the grain and the
// shading out) decorrelates below 0.5 from itself, shifted along the strands' axis or across it,
// in steps of `step` px up to `max_px` (a patch still correlated there, or running off the
// picture, counts as what it reached).
double median_decorrelation(const Image& luma, const Image& axis, const Image& mask, const FidelityOptions& o, bool across,
                            float step_px, float max_px) {
    const int W = luma.width(), H = luma.height(), r = o.strand_patch / 2;
    const int steps = std::max(1, int(std::lround(max_px / step_px)));
    cv::Mat l = to_mat(luma), fine, blur;
    cv::GaussianBlur(l, fine, cv::Size(0, 0), o.strand_grain_sigma, o.strand_grain_sigma, cv::BORDER_REFLECT);
    cv::GaussianBlur(l, blur, cv::Size(0, 0), o.detail_sigma, o.detail_sigma, cv::BORDER_REFLECT);
    const cv::Mat hp = fine - blur;
    std::vector<std::pair<int, int>> pts;
    for (int y = r; y < H - r; y += o.strand_step)
        for (int x = r; x < W - r; x += o.strand_step)
            if (mask.at(x, y) > 0.5f) pts.emplace_back(x, y);
    std::vector<float> len(pts.size(), -1.0f);
    parallel_ranges(pts.size(), 64, [&](std::size_t i0, std::size_t i1, std::size_t) {
        const int n = 2 * r + 1;
        std::vector<float> a(std::size_t(n) * n), b(a.size());
        for (std::size_t i = i0; i < i1; ++i) {
            const auto [x, y] = pts[i];
            float dx = axis.at(x, y, 0), dy = axis.at(x, y, 1);
            if (across) std::swap(dx, dy), dx = -dx;
            double ma = 0;
            for (int v = -r, k = 0; v <= r; ++v)
                for (int u = -r; u <= r; ++u, ++k) ma += a[std::size_t(k)] = hp.at<float>(y + v, x + u);
            ma /= double(a.size());
            double va = 0;
            for (float& t : a) va += (t - ma) * (t - ma);
            if (va < 1e-10) continue;  // a flat patch: nothing to follow
            float prev = 1.0f, found = float(steps) * step_px;
            for (int k = 1; k <= steps; ++k) {
                const float d = float(k) * step_px;
                const float cx = float(x) + dx * d, cy = float(y) + dy * d;
                if (cx - float(r) < 0 || cy - float(r) < 0 || cx + float(r) >= float(W - 1) || cy + float(r) >= float(H - 1)) {
                    found = float(k - 1) * step_px;  // ran off the picture still correlated: at least this long
                    break;
                }
                double mb = 0;
                for (int v = -r, q = 0; v <= r; ++v)
                    for (int u = -r; u <= r; ++u, ++q) mb += b[std::size_t(q)] = bilinear(hp, cx + float(u), cy + float(v));
                mb /= double(b.size());
                double vb = 0, ab = 0;
                for (std::size_t q = 0; q < b.size(); ++q) {
                    vb += (b[q] - mb) * (b[q] - mb);
                    ab += (a[q] - ma) * (b[q] - mb);
                }
                const float corr = vb > 1e-12 ? float(ab / std::sqrt(va * vb)) : 0.0f;
                if (corr < 0.5f) {
                    // Where the correlation crossed 0.5, between this shift and the last.
                    found = (float(k - 1) + (prev - 0.5f) / std::max(1e-6f, prev - corr)) * step_px;
                    break;
                }
                prev = corr;
            }
            len[i] = found;
        }
    });
    std::vector<float> kept;
    for (float v : len)
        if (v >= 0.0f) kept.push_back(v);
    if (kept.empty()) return 0.0;
    std::nth_element(kept.begin(), kept.begin() + std::ptrdiff_t(kept.size() / 2), kept.end());
    return kept[kept.size() / 2];
}

void check_strand_inputs(const Image& luma, const Image& axis, const Image& mask, const FidelityOptions& o, const char* what) {
    if (!luma.same_size(axis) || !luma.same_size(mask) || luma.channels() != 1 || axis.channels() != 2)
        throw UsageError(std::string(what) + ": the luma, the axis and the mask must have one size");
    if (o.strand_patch < 3 || o.strand_max_px < 2 || o.strand_step < 1) throw UsageError(std::string(what) + ": patch >= 3, max >= 2, step >= 1");
}

}  // namespace

double strand_length(const Image& luma, const Image& axis, const Image& mask, const FidelityOptions& o) {
    check_strand_inputs(luma, axis, mask, o, "strand length");
    return median_decorrelation(luma, axis, mask, o, false, 1.0f, float(o.strand_max_px));
}

double strand_width(const Image& luma, const Image& axis, const Image& mask, const FidelityOptions& o) {
    check_strand_inputs(luma, axis, mask, o, "strand width");
    return median_decorrelation(luma, axis, mask, o, true, 0.25f, 8.0f);
}

namespace {

// One picture's strands over a mask: its luma, the tensor's axis and coherence, and the
// statistics fidelity() and strand_stats() report.
struct PictureStrands {
    Image luma, axis, coherence;
    StrandStats stats;
};

PictureStrands picture_strands(const Image& rgb, const Image& mask, const cv::Mat& mask8, const FidelityOptions& o) {
    PictureStrands p;
    p.luma = luma_plane(rgb);
    p.stats.speckle = colour_speckle(rgb, mask8, o.detail_sigma);
    structure_tensor_axis(p.luma, 0.0f, o.tensor_sigma, p.axis, p.coherence, &mask);
    p.stats.coherence = masked_mean(p.coherence, mask);
    p.stats.strand_px = strand_length(p.luma, p.axis, mask, o);
    p.stats.width_px = strand_width(p.luma, p.axis, mask, o);
    return p;
}

}  // namespace

StrandStats strand_stats(const Image& rgb, const Image& mask, const FidelityOptions& o) {
    if (!rgb.same_size(mask) || mask.channels() != 1) throw UsageError("strand statistics: the picture and the mask must have one size");
    cv::Mat m(mask.height(), mask.width(), CV_8U);
    for (int y = 0; y < mask.height(); ++y)
        for (int x = 0; x < mask.width(); ++x) m.at<unsigned char>(y, x) = mask.at(x, y) > 0.5f ? 1 : 0;
    return picture_strands(rgb, mask, m, o).stats;
}

double photo_fine_detail(const Image& rgb, const Image* mask, float sigma) {
    if (rgb.empty()) return 0;
    if (mask && (mask->width() != rgb.width() || mask->height() != rgb.height()))
        throw UsageError("photo_fine_detail: the mask must be the picture's size");
    cv::Mat m(rgb.height(), rgb.width(), CV_8U);
    for (int y = 0; y < rgb.height(); ++y)
        for (int x = 0; x < rgb.width(); ++x) m.at<unsigned char>(y, x) = !mask || mask->at(x, y) >= 0.5f ? 1 : 0;
    return fine_detail(to_mat(luma_plane(rgb)), m, sigma);
}

double delta_e_2000(Rgb a, Rgb b) { return ciede2000(to_lab(a), to_lab(b)); }

double dash_strand_length(double length_px, int size) {
    // Dashes of one pixel's width, their brightness uniform in [0.1, 0.7] (sRGB luma), about 30
    // degrees off the x axis with a spread of 0.1 rad, drawn over each other (each covering what
    // lies below by its own coverage) until the picture holds about two layers of them.
    const int n = std::max(32, size);
    Image luma(n, n, 1, 0.3f);
    Rng rng(0x6461736865ull);  // "dashe": a fixed picture per length
    const double L = std::max(0.5, length_px);
    const std::size_t count = std::size_t(2.0 * double(n) * double(n) / L);
    auto normal = [&] {  // Box-Muller
        const double u1 = std::max(1e-12, double(rng.uniform())), u2 = rng.uniform();
        return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * kPi * u2);
    };
    for (std::size_t k = 0; k < count; ++k) {
        const double x0 = -L + (n + 2 * L) * rng.uniform(), y0 = -L + (n + 2 * L) * rng.uniform();
        const float b = 0.1f + 0.6f * rng.uniform();
        const double a = rad(30.0) + 0.1 * normal();
        const double ux = std::cos(a), uy = std::sin(a);
        const int xa = std::max(0, int(std::floor(std::min(x0, x0 + L * ux) - 1))), xb = std::min(n - 1, int(std::ceil(std::max(x0, x0 + L * ux) + 1)));
        const int ya = std::max(0, int(std::floor(std::min(y0, y0 + L * uy) - 1))), yb = std::min(n - 1, int(std::ceil(std::max(y0, y0 + L * uy) + 1)));
        for (int y = ya; y <= yb; ++y)
            for (int x = xa; x <= xb; ++x) {
                // Distance from the pixel's centre to the segment; coverage of a 1 px wide line.
                const double px = x + 0.5 - x0, py = y + 0.5 - y0;
                const double t = std::clamp(px * ux + py * uy, 0.0, L);
                const double d = std::hypot(px - t * ux, py - t * uy);
                const float c = float(std::clamp(1.0 - d, 0.0, 1.0));
                if (c > 0) luma.at(x, y) += (b - luma.at(x, y)) * c;
            }
    }
    const Image mask(n, n, 1, 1.0f);
    Image axis, coherence;
    const FidelityOptions o;
    structure_tensor_axis(luma, 0.0f, o.tensor_sigma, axis, coherence, &mask);
    return strand_length(luma, axis, mask, o);
}

StrandScale estimate_strand_scale(const Image& rgb, const Image* mask) {
    if (mask && (!rgb.same_size(*mask) || mask->channels() != 1)) throw UsageError("strand scale: the photo and the mask must have one size");
    StrandScale out;
    const Image all = mask ? Image() : Image(rgb.width(), rgb.height(), 1, 1.0f);
    const Image& m = mask ? *mask : all;
    std::size_t inside = 0;
    for (std::size_t i = 0; i < m.pixel_count(); ++i) inside += m.data()[i] > 0.5f;
    if (inside < 400) return out;
    FidelityOptions o;
    o.strand_step = std::max(o.strand_step, int(std::ceil(std::sqrt(double(inside) / 20000.0))));
    const Image luma = luma_plane(rgb);
    Image axis, coherence;
    structure_tensor_axis(luma, 0.0f, o.tensor_sigma, axis, coherence, &m);
    out.strand_px = strand_length(luma, axis, m, o);
    out.width_px = strand_width(luma, axis, m, o);
    // The table: dashes of these lengths, measured once per process.
    static const std::vector<std::pair<double, double>> table = [] {
        std::vector<std::pair<double, double>> t;
        for (double L : {1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0, 11.0, 16.0, 24.0, 32.0, 48.0}) t.emplace_back(dash_strand_length(L), L);
        for (std::size_t i = 1; i < t.size(); ++i) t[i].first = std::max(t[i].first, t[i - 1].first + 1e-6);
        return t;
    }();
    const double s = out.strand_px;
    if (s <= table.front().first) out.dash_px = table.front().second;
    else if (s >= table.back().first) out.dash_px = table.back().second;
    else
        for (std::size_t i = 1; i < table.size(); ++i)
            if (s <= table[i].first) {
                const double f = (s - table[i - 1].first) / (table[i].first - table[i - 1].first);
                out.dash_px = table[i - 1].second + f * (table[i].second - table[i - 1].second);
                break;
            }
    return out;
}

namespace {

// The strands inside (mask: 1 there): colour speckle, coherence, direction and length, each
// picture on its own axis, and the render's luma (for the Monte Carlo noise).
Image strand_statistics(FidelityStats& st, const Image& photo, const Image& render, const cv::Mat& inside, const FidelityOptions& o) {
    const int W = photo.width(), H = photo.height();
    Image mask(W, H, 1, 0.0f);
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) mask.at(x, y) = inside.at<unsigned char>(y, x) ? 1.0f : 0.0f;
    const PictureStrands ps = picture_strands(photo, mask, inside, o), rs = picture_strands(render, mask, inside, o);
    const Image &lr = rs.luma, &axis_p = ps.axis, &coh_p = ps.coherence, &axis_r = rs.axis, &coh_r = rs.coherence;
    // A statistic of the photo and of the render, and their ratio (0 where the photo's is 0).
    auto both = [](double p, double r, double& photo_v, double& render_v, double& ratio) {
        photo_v = p;
        render_v = r;
        ratio = photo_v > 0 ? render_v / photo_v : 0;
    };
    both(ps.stats.speckle, rs.stats.speckle, st.photo_speckle, st.render_speckle, st.speckle_ratio);
    both(ps.stats.coherence, rs.stats.coherence, st.photo_coherence, st.render_coherence, st.coherence_ratio);
    double wsum = 0, asum = 0;
    for (std::size_t i = 0; i < mask.pixel_count(); ++i) {
        if (mask.data()[i] <= 0.5f) continue;
        const double w = double(coh_p.data()[i]) * coh_r.data()[i];
        const double d = std::fabs(double(axis_p.data()[2 * i]) * axis_r.data()[2 * i] + double(axis_p.data()[2 * i + 1]) * axis_r.data()[2 * i + 1]);
        asum += w * deg(std::acos(std::min(1.0, d)));
        wsum += w;
    }
    st.direction_error_deg = wsum > 0 ? asum / wsum : 0;
    both(ps.stats.strand_px, rs.stats.strand_px, st.photo_strand_px, st.render_strand_px, st.strand_ratio);
    both(ps.stats.width_px, rs.stats.width_px, st.photo_width_px, st.render_width_px, st.width_ratio);
    return lr;
}

// The Monte Carlo noise inside: the std of the render's luma minus the second render's, over sqrt 2.
void monte_carlo_noise(FidelityStats& st, const Image& lr, const Image& second, const cv::Mat& inside) {
    const int W = lr.width(), H = lr.height();
    double s1 = 0, s2 = 0;
    std::size_t n = 0;
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            if (!inside.at<unsigned char>(y, x)) continue;
            const double d = double(lr.at(x, y)) - luma_srgb(rgb_at(second, x, y));
            s1 += d;
            s2 += d * d;
            ++n;
        }
    const double m = s1 / double(n);
    st.has_noise = true;
    st.noise = std::sqrt(std::max(0.0, s2 / double(n) - m * m)) / std::sqrt(2.0);
    st.noise_ratio = st.photo_detail > 0 ? st.noise / st.photo_detail : 0;
}

// The local standard deviation of the luminance ratio over the halo's own pixels (5 x 5), averaged.
double halo_speckle(const cv::Mat& halo, const cv::Mat& ratio, std::size_t halo_pixels) {
    const int W = halo.cols, H = halo.rows;
    cv::Mat m, q, q2;
    halo.convertTo(m, CV_32F);
    cv::Mat rq = ratio.mul(m), rq2 = ratio.mul(ratio).mul(m);
    cv::boxFilter(m, m, -1, cv::Size(5, 5), cv::Point(-1, -1), false);
    cv::boxFilter(rq, q, -1, cv::Size(5, 5), cv::Point(-1, -1), false);
    cv::boxFilter(rq2, q2, -1, cv::Size(5, 5), cv::Point(-1, -1), false);
    double sum = 0;
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            if (!halo.at<unsigned char>(y, x)) continue;
            const double n = m.at<float>(y, x);
            const double mean = q.at<float>(y, x) / n, var = q2.at<float>(y, x) / n - mean * mean;
            sum += std::sqrt(std::max(0.0, var));
        }
    return sum / double(halo_pixels);
}

}  // namespace

FidelityStats fidelity(const Image& photo, const Image& render, const Image& matte, const FidelityOptions& o, const Image* second) {
    if (second && !second->same_size(render)) throw UsageError("compare: the second render must have the render's size");
    if (!photo.same_size(render) || !photo.same_size(matte) || matte.channels() != 1)
        throw UsageError("compare: the photo, the render and the matte must have the same size");
    const int W = photo.width(), H = photo.height();
    cv::Mat in(H, W, CV_8U), out(H, W, CV_8U);
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            const bool m = matte.at(x, y) >= 0.5f;
            in.at<unsigned char>(y, x) = m ? 255 : 0;
            out.at<unsigned char>(y, x) = m ? 0 : 255;
        }
    // Distances to the matte's outside (for pixels inside) and to the matte (for pixels outside).
    cv::Mat d_in, d_out;
    cv::distanceTransform(in, d_in, cv::DIST_L2, cv::DIST_MASK_PRECISE);
    cv::distanceTransform(out, d_out, cv::DIST_L2, cv::DIST_MASK_PRECISE);

    FidelityStats st;
    cv::Mat inside(H, W, CV_8U, cv::Scalar(0)), halo(H, W, CV_8U, cv::Scalar(0));
    cv::Mat luma_p(H, W, CV_32F), luma_r(H, W, CV_32F), ratio(H, W, CV_32F, cv::Scalar(0));
    double sp[3] = {0, 0, 0}, sr[3] = {0, 0, 0};
    double halo_p = 0, halo_r = 0, shift = 0;
    std::size_t far_changed = 0;
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            const Rgb p = rgb_at(photo, x, y), r = rgb_at(render, x, y);
            luma_p.at<float>(y, x) = float(luma_srgb(p));
            luma_r.at<float>(y, x) = float(luma_srgb(r));
            const bool in_matte = in.at<unsigned char>(y, x) != 0;
            if (in_matte && d_in.at<float>(y, x) > float(o.erode_px)) {
                inside.at<unsigned char>(y, x) = 1;
                ++st.inside_pixels;
                sp[0] += p.r, sp[1] += p.g, sp[2] += p.b;
                sr[0] += r.r, sr[1] += r.g, sr[2] += r.b;
            }
            if (in_matte) continue;
            const float d = d_out.at<float>(y, x);
            if (d <= float(o.halo_px)) {
                halo.at<unsigned char>(y, x) = 1;
                ++st.halo_pixels;
                const double lp = luminance_of(p.r, p.g, p.b), lr = luminance_of(r.r, r.g, r.b);
                halo_p += lp;
                halo_r += lr;
                const float k = lp > 1e-5 ? float(lr / lp) : 1.0f;
                ratio.at<float>(y, x) = k;
                shift += delta_e_2000({p.r * k, p.g * k, p.b * k}, r);
            }
            if (d > float(o.far_px)) {
                ++st.far_pixels;
                const float pc[3] = {p.r, p.g, p.b}, rc[3] = {r.r, r.g, r.b};
                for (int c = 0; c < 3; ++c)
                    if (std::fabs(linear_to_srgb(std::clamp(pc[c], 0.0f, 1.0f)) - linear_to_srgb(std::clamp(rc[c], 0.0f, 1.0f))) >
                        o.changed_threshold) {
                        ++far_changed;
                        break;
                    }
            }
        }
    if (st.inside_pixels > 0) {
        const double n = double(st.inside_pixels);
        st.photo_mean = {float(sp[0] / n), float(sp[1] / n), float(sp[2] / n)};
        st.render_mean = {float(sr[0] / n), float(sr[1] / n), float(sr[2] / n)};
        st.photo_luminance = luminance_of(st.photo_mean.r, st.photo_mean.g, st.photo_mean.b);
        st.render_luminance = luminance_of(st.render_mean.r, st.render_mean.g, st.render_mean.b);
        st.luminance_ratio = st.photo_luminance > 0 ? st.render_luminance / st.photo_luminance : 0;
        auto chroma = [](Rgb c, double* r, double* g) {
            const double s = double(c.r) + c.g + c.b;
            *r = s > 0 ? c.r / s : 1.0 / 3.0;
            *g = s > 0 ? c.g / s : 1.0 / 3.0;
        };
        double pr, pg, rr, rg;
        chroma(st.photo_mean, &pr, &pg);
        chroma(st.render_mean, &rr, &rg);
        st.chromaticity_delta = std::hypot(rr - pr, rg - pg);
        st.photo_detail = fine_detail(luma_p, inside, o.detail_sigma);
        st.render_detail = fine_detail(luma_r, inside, o.detail_sigma);
        st.detail_ratio = st.photo_detail > 0 ? st.render_detail / st.photo_detail : 0;
        const Image lr = strand_statistics(st, photo, render, inside, o);
        if (second) monte_carlo_noise(st, lr, *second, inside);
    }

    if (st.far_pixels > 0) st.far_changed = double(far_changed) / double(st.far_pixels);
    if (st.halo_pixels > 0) {
        st.halo_luminance_ratio = halo_p > 0 ? halo_r / halo_p : 1.0;
        st.halo_colour_shift = shift / double(st.halo_pixels);
        st.halo_speckle = halo_speckle(halo, ratio, st.halo_pixels);
    }
    return st;
}

}  // namespace pelt
