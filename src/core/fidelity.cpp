// Fidelity statistics of a render against its photo. See pelt/fidelity.hpp and docs/fidelity.md.
#include "pelt/fidelity.hpp"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "pelt/error.hpp"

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

}  // namespace

double delta_e_2000(Rgb a, Rgb b) { return ciede2000(to_lab(a), to_lab(b)); }

FidelityStats fidelity(const Image& photo, const Image& render, const Image& matte, const FidelityOptions& o) {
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
    }
    if (st.far_pixels > 0) st.far_changed = double(far_changed) / double(st.far_pixels);
    if (st.halo_pixels > 0) {
        st.halo_luminance_ratio = halo_p > 0 ? halo_r / halo_p : 1.0;
        st.halo_colour_shift = shift / double(st.halo_pixels);
        // Local standard deviation of the luminance ratio over the halo's own pixels (5 x 5).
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
        st.halo_speckle = sum / double(st.halo_pixels);
    }
    return st;
}

}  // namespace pelt
