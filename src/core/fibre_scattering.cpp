// Dual scattering (Zinke et al. 2008). See pelt/fibre_scattering.hpp and docs/shading.md.
#include "pelt/fibre_scattering.hpp"

#include <algorithm>
#include <cmath>

#include "pelt/error.hpp"
#include "pelt/parallel.hpp"

namespace pelt {

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kTwoPi = 2.0 * kPi;
constexpr float kMaxSin = 0.96f;
constexpr float kMaxAlbedo = 0.98f;

double sq(double x) { return x * x; }


float node_sin(int i) { return -kMaxSin + 2.0f * kMaxSin * float(i) / float(FibreTable::kAngles - 1); }
float node_colour(int k) {
    const float s = float(k) / float(FibreTable::kColours - 1);
    return s * s;
}

// A normal density of the given variance at x (variance floored so a sharp lobe stays finite).
double normal(double x, double var) {
    var = std::max(var, 1e-4);
    return std::exp(-0.5 * x * x / var) / std::sqrt(kTwoPi * var);
}

}  // namespace

Scattering scattering_from_name(const std::string& name) {
    if (name == "single") return Scattering::Single;
    if (name == "dual") return Scattering::Dual;
    if (name == "path") return Scattering::Path;
    throw UsageError("unknown scattering mode '" + name + "' (single, dual or path)");
}

// Zinke 2008 section 4.2: from the forward and backward averages, the average back-scattering of
// the fur around a point, summing the paths that scatter back once (A_1, eq. 12) and three times
// (A_3, eq. 13) with any even number of forward scatterings between. Zinke's sums start at two
// forward scatterings (a_f^2 / (1 - a_f^2)); in fur, whose hairs stand apart, light also reaches the
// neighbour below and comes back through the gaps unscattered, so the sums here start at none:
//   A_b = a_b / (1 - a_f^2) + a_b^3 / (1 - a_f^2)^3
// (matched against the path-traced bounces on the example scenes, docs/shading.md),
//   Delta_b = alpha_b (1 - 2 a_b^2 / (1 - a_f^2)^2) + alpha_f (2 (1 - a_f^2)^2 + 4 a_f^2 a_b^2) / (1 - a_f^2)^3   (eq. 16),
//   sigma_b = (1 + d_b a_f^2) (a_b sqrt(2 beta_f^2 + beta_b^2) + a_b^3 sqrt(2 beta_f^2 + 3 beta_b^2))
//             / (a_b + a_b^3 (2 beta_f + 3 beta_b))                                               (eq. 17).
FibreTable::Entry FibreTable::derive(Entry e) {
    const double total = double(e.a_f) + e.a_b;
    if (total > kMaxAlbedo) {
        e.energy_scale = float(kMaxAlbedo / total);
        e.a_f *= e.energy_scale;
        e.a_b *= e.energy_scale;
    }
    const double af = e.a_f, ab = e.a_b, af2 = af * af, ab2 = ab * ab;
    const double one = std::max(1e-3, 1.0 - af2);
    e.A_b = float(ab / one + ab2 * ab / (one * one * one));
    e.delta_b = float(e.alpha_b * (1.0 - 2.0 * ab2 / (one * one)) + e.alpha_f * (2.0 * one * one + 4.0 * af2 * ab2) / (one * one * one));
    const double bf = std::sqrt(std::max(0.0f, e.beta2_f)), bb = std::sqrt(std::max(0.0f, e.beta2_b));
    const double num = (1.0 + kBackDensity * af2) *
                       (ab * std::sqrt(2.0 * sq(bf) + sq(bb)) + ab2 * ab * std::sqrt(2.0 * sq(bf) + 3.0 * sq(bb)));
    const double den = ab + ab2 * ab * (2.0 * bf + 3.0 * bb);
    e.sigma2_b = den > 1e-9 ? float(sq(num / den)) : float(sq(bb));
    return e;
}

FibreTable FibreTable::integrate(const FibreShader& f) {
    FibreTable t;
    t.e_.resize(std::size_t(kAngles) * kColours);
    // The scattered direction V on a grid uniform in (sin theta_V, phi) (equal solid angles), the
    // offset h at midpoints across the fibre; the light L at azimuth 0, so V is forward when
    // |phi| > pi/2 (the light passes through the fibre) and backward otherwise.
    constexpr int kS = 32, kPhi = 32, kH = 8;
    const double d_omega = (2.0 / kS) * (kTwoPi / kPhi);
    parallel_ranges(std::size_t(kAngles), 1, [&](std::size_t b, std::size_t e, std::size_t) {
        for (std::size_t i = b; i < e; ++i) {
            const float sl = node_sin(int(i));
            const P3 T{1, 0, 0}, L{sl, std::sqrt(1.0f - sl * sl), 0.0f};
            const double th_l = std::asin(double(sl));
            for (int k0 = 0; k0 < kColours; k0 += 3) {
                const Rgb c{node_colour(k0), node_colour(std::min(k0 + 1, kColours - 1)), node_colour(std::min(k0 + 2, kColours - 1))};
                double w[2][3] = {}, m1[2][3] = {}, m2[2][3] = {};
                for (int hh = 0; hh < kH; ++hh) {
                    const float h = -1.0f + (float(hh) + 0.5f) * 2.0f / float(kH);
                    for (int a = 0; a < kS; ++a) {
                        const double sv = -1.0 + (a + 0.5) * 2.0 / kS, cv = std::sqrt(1.0 - sv * sv);
                        const double th_h = 0.5 * (th_l + std::asin(sv));
                        for (int p = 0; p < kPhi; ++p) {
                            const double phi = -kPi + (p + 0.5) * kTwoPi / kPhi;
                            const P3 V{float(sv), float(cv * std::cos(phi)), float(cv * std::sin(phi))};
                            const int hemi = std::fabs(phi) > 0.5 * kPi ? 0 : 1;  // 0 forward, 1 backward
                            const Rgb v = f(T, L, V, h, c);
                            const double vals[3] = {v.r, v.g, v.b};
                            for (int ch = 0; ch < 3; ++ch) {
                                const double x = vals[ch] * d_omega / kH;
                                w[hemi][ch] += x;
                                m1[hemi][ch] += x * th_h;
                                m2[hemi][ch] += x * th_h * th_h;
                            }
                        }
                    }
                }
                for (int ch = 0; ch < 3 && k0 + ch < kColours; ++ch) {
                    Entry en;
                    double mean[2], var[2];
                    for (int hemi = 0; hemi < 2; ++hemi) {
                        mean[hemi] = w[hemi][ch] > 1e-12 ? m1[hemi][ch] / w[hemi][ch] : 0.0;
                        var[hemi] = w[hemi][ch] > 1e-12 ? std::max(0.0, m2[hemi][ch] / w[hemi][ch] - sq(mean[hemi])) : 0.01;
                    }
                    en.a_f = float(w[0][ch]);
                    en.a_b = float(w[1][ch]);
                    en.alpha_f = float(mean[0]);
                    en.alpha_b = float(mean[1]);
                    en.beta2_f = float(var[0]);
                    en.beta2_b = float(var[1]);
                    t.e_[i * kColours + std::size_t(k0 + ch)] = derive(en);
                }
            }
        }
    });
    return t;
}

FibreTable FibreTable::diffuse(float albedo, float spread_rad) {
    FibreTable t;
    t.e_.resize(std::size_t(kAngles) * kColours);
    const float a = std::clamp(albedo, 0.0f, 1.0f);
    for (int i = 0; i < kAngles; ++i)
        for (int k = 0; k < kColours; ++k) {
            Entry e;
            e.a_f = e.a_b = 0.5f * a * node_colour(k);
            e.beta2_f = e.beta2_b = spread_rad * spread_rad;
            t.e_[std::size_t(i) * kColours + std::size_t(k)] = derive(e);
        }
    return t;
}

FibreTable::Entry FibreTable::at(float sin_theta, float c) const {
    const float u = (std::clamp(sin_theta, -kMaxSin, kMaxSin) + kMaxSin) / (2.0f * kMaxSin) * float(kAngles - 1);
    const float v = std::sqrt(std::clamp(c, 0.0f, 1.0f)) * float(kColours - 1);
    const int i = std::min(int(u), kAngles - 2), k = std::min(int(v), kColours - 2);
    const float fu = u - float(i), fv = v - float(k);
    const Entry& e00 = e_[std::size_t(i) * kColours + std::size_t(k)];
    const Entry& e01 = e_[std::size_t(i) * kColours + std::size_t(k + 1)];
    const Entry& e10 = e_[std::size_t(i + 1) * kColours + std::size_t(k)];
    const Entry& e11 = e_[std::size_t(i + 1) * kColours + std::size_t(k + 1)];
    auto lerp = [&](float Entry::*m) {
        const float a = e00.*m + (e01.*m - e00.*m) * fv, b = e10.*m + (e11.*m - e10.*m) * fv;
        return a + (b - a) * fu;
    };
    Entry o;
    for (float Entry::*m : {&Entry::a_f, &Entry::a_b, &Entry::alpha_f, &Entry::alpha_b, &Entry::beta2_f, &Entry::beta2_b,
                            &Entry::A_b, &Entry::delta_b, &Entry::sigma2_b, &Entry::energy_scale})
        o.*m = lerp(m);
    return o;
}

Rgb dual_scattering(const FibreTable& table, P3 T, P3 L, P3 V, Rgb colour, float fibres, float direct) {
    const float tl = length(T), ll = length(L), vl = length(V);
    if (!(tl > 0) || !(ll > 0) || !(vl > 0)) return {0, 0, 0};
    const double sin_l = std::clamp(double(dot(T, L)) / (double(tl) * ll), -1.0, 1.0);
    const double sin_v = std::clamp(double(dot(T, V)) / (double(tl) * vl), -1.0, 1.0);
    const double th_l = std::asin(sin_l), th_v = std::asin(sin_v);
    // The scattered light's density in theta_V: a lobe of mean alpha and variance beta^2 in
    // theta_h = (theta_L + theta_V) / 2 has mean 2 alpha - theta_L and variance 4 beta^2 in theta_V;
    // uniform in azimuth, per unit solid angle (dividing by 2 pi cos theta_V) it integrates to 1.
    const double inv_solid = 1.0 / (kTwoPi * std::max(0.2, std::sqrt(1.0 - sin_v * sin_v)));
    auto lobe = [&](double mean, double var) { return normal(th_v - (2.0 * mean - th_l), 4.0 * var) * inv_solid; };
    const double n = std::clamp(double(fibres), 0.0, double(kMaxFibresCounted));
    const double d = std::clamp(double(direct), 0.0, 1.0);
    const float cs[3] = {colour.r, colour.g, colour.b};
    double out[3];
    for (int ch = 0; ch < 3; ++ch) {
        const FibreTable::Entry e = table.at(float(sin_l), cs[ch]);
        double v = d * kBackDensity * e.A_b * lobe(e.delta_b, e.sigma2_b);
        if (d < 1.0) {
            // Global multiple scattering (Zinke 2008 eqs. 6-8): transmittance d_f a_f^n, forward
            // spread sigma_f^2 = n beta_f^2.
            const double sf2 = n * e.beta2_f;
            const double tf = kForwardDensity * std::pow(std::max(0.0f, e.a_f), n);
            const double scatter = e.a_f * lobe(e.alpha_f, e.beta2_f + sf2) + e.a_b * lobe(e.alpha_b, e.beta2_b + sf2);
            v += (1.0 - d) * tf * (scatter + kBackDensity * e.A_b * lobe(e.delta_b, e.sigma2_b + sf2));
        }
        out[ch] = std::isfinite(v) && v > 0 ? v : 0.0;
    }
    return {float(out[0]), float(out[1]), float(out[2])};
}

}  // namespace pelt
