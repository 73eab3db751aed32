// Hair shading models: Kajiya-Kay + Banks, Marschner 2003, Chiang 2016. See pelt/shading.hpp and
// docs/shading.md. Everything is computed in double internally (the cost is the same as float for
// this scalar code, and d'Eon's lobe with small roughness needs the range), returned as float.
#include "pelt/shading.hpp"

#include <algorithm>
#include <cmath>

namespace pelt {

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kTwoPi = 2.0 * kPi;
constexpr double kDeg = kPi / 180.0;
constexpr double kSqrtTwoPi = 2.50662827463100050242;

// Clamps to [lo, hi]; NaN becomes lo (std::clamp would pass NaN through).
double clampd(double x, double lo, double hi) { return x >= lo ? (x <= hi ? x : hi) : lo; }
double sq(double x) { return x * x; }
double safe_sqrt(double x) { return std::sqrt(std::max(0.0, x)); }
double safe_asin(double x) { return std::asin(clampd(x, -1.0, 1.0)); }

// Non-negative and finite (NaN, infinities and negatives -> 0), capped far above any real value.
float sane(double v) { return (v > 0.0 && v < 1e30) ? float(v) : 0.0f; }
Rgb sane_rgb(double r, double g, double b) { return {sane(r), sane(g), sane(b)}; }

// Unit vector; a zero or non-finite vector becomes `fallback`.
P3 unit_or(P3 a, P3 fallback) {
    const double l = std::sqrt(double(a.x) * a.x + double(a.y) * a.y + double(a.z) * a.z);
    if (!(l > 1e-20) || !std::isfinite(l)) return fallback;
    return a * float(1.0 / l);
}

// Unpolarised Fresnel reflectance of a dielectric interface (index eta inside, 1 outside) for
// incidence cosine cos_i from outside (negative: from inside). Standard Fresnel equations.
double fresnel_dielectric(double cos_i, double eta) {
    cos_i = clampd(cos_i, -1.0, 1.0);
    if (cos_i < 0) {
        eta = 1.0 / eta;
        cos_i = -cos_i;
    }
    const double sin2_t = (1.0 - cos_i * cos_i) / (eta * eta);
    if (sin2_t >= 1.0) return 1.0;  // total internal reflection
    const double cos_t = std::sqrt(1.0 - sin2_t);
    const double r_par = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
    const double r_perp = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
    return 0.5 * (r_par * r_par + r_perp * r_perp);
}

// ---------------------------------------------------------------------------------------------
// Chiang 2016 building blocks.

// log I0(x), the modified Bessel function of the first kind, order 0, by the polynomial
// approximations of Abramowitz & Stegun 9.8.1 (|x| < 3.75) and 9.8.2 (|x| >= 3.75, on
// sqrt(x) e^-x I0(x)); relative error below 2e-7. The log form keeps large arguments finite.
double log_i0(double x) {
    x = std::fabs(x);
    if (x < 3.75) {
        const double t = sq(x / 3.75);
        return std::log(1.0 + t * (3.5156229 + t * (3.0899424 + t * (1.2067492 +
                        t * (0.2659732 + t * (0.0360768 + t * 0.0045813))))));
    }
    const double t = 3.75 / x;
    const double poly = 0.39894228 + t * (0.01328592 + t * (0.00225319 + t * (-0.00157565 +
                        t * (0.00916281 + t * (-0.02057706 + t * (0.02635537 + t * (-0.01647633 +
                        t * 0.00392377)))))));
    return x + std::log(poly / std::sqrt(x));
}

// d'Eon, Francois, Hill, Letteri, Aubry 2011 ("An energy-conserving hair reflectance model",
// EGSR), its longitudinal lobe:
//   M(v) = csch(1/v) / (2v) * exp(-sin(th_i) sin(th_o) / v) * I0(cos(th_i) cos(th_o) / v),
// normalised so that its integral against cos(th_i) d(th_i) is 1. Evaluated as a log with
// csch(1/v) / (2v) = exp(-1/v) / (v (1 - exp(-2/v))), exact for every v (no sinh overflow):
// longitudinal_log_norm(v) is the log of that constant, precomputed per lobe.
double longitudinal_log_norm(double v) { return -1.0 / v - std::log(v) - std::log1p(-std::exp(-2.0 / v)); }
double longitudinal(double cos_i, double cos_o, double sin_i, double sin_o, double inv_v, double log_norm) {
    return std::exp(log_i0(cos_i * cos_o * inv_v) - sin_i * sin_o * inv_v + log_norm);
}

// The logistic distribution of Chiang 2016 section 4.1 (azimuthal roughness) and its CDF; the
// lobes use it trimmed to [-pi, pi] (normalised there) and sample it by inverting that CDF.
double logistic(double x, double s) {
    x = std::fabs(x);
    const double e = std::exp(-x / s);
    return e / (s * sq(1.0 + e));
}
double logistic_cdf(double x, double s) { return 1.0 / (1.0 + std::exp(-x / s)); }

// Exit azimuth of path p (Marschner 2003's azimuthal geometry, as Chiang 2016 uses it): Phi = 2 p gamma_t - 2 gamma_o + p pi.
double exit_azimuth(int p, double gamma_o, double gamma_t) {
    return 2.0 * p * gamma_t - 2.0 * gamma_o + p * kPi;
}

double wrap_pi(double x) { return std::remainder(x, kTwoPi); }  // to [-pi, pi]

}  // namespace

// ---------------------------------------------------------------------------------------------
// Kajiya-Kay and Banks.

float banks_factor(float n_dot_l, float softness) {
    const double x = clampd(n_dot_l, -1.0, 1.0);
    const double w = clampd(softness, 0.0, 1.0);
    if (x >= w) return float(x);
    if (x <= -w) return 0.0f;
    return float(sq(x + w) / (4.0 * w));  // C1 join of 0 and x
}

KajiyaKayParams kajiya_kay_params(const ShadingParams& sp) {
    KajiyaKayParams kk;
    kk.diffuse = sp.diffuse;
    kk.specular = sp.specular;
    kk.exponent = sp.exponent;
    kk.specular_colour = sp.specular_colour;
    kk.secondary = sp.secondary;
    return kk;
}

Rgb kajiya_kay(P3 T, P3 L, P3 V, P3 N_surface, Rgb colour, const KajiyaKayParams& p) {
    T = unit_or(T, {1, 0, 0});
    L = unit_or(L, {0, 0, 1});
    V = unit_or(V, {0, 0, 1});
    const P3 N = unit_or(N_surface, {0, 0, 1});
    // Kajiya & Kay 1989 section 4.3, written with L and V both
    // pointing away from the hair: with a, b the angles of L and V from T,
    // sin(a) sin(b) - cos(a) cos(b) = -cos(a + b), which is 1 on the mirror cone a + b = pi.
    const double tl = clampd(dot(T, L), -1.0, 1.0), tv = clampd(dot(T, V), -1.0, 1.0);
    const double sl = safe_sqrt(1.0 - tl * tl), sv = safe_sqrt(1.0 - tv * tv);
    const double cos_ab = tl * tv - sl * sv;  // cos(a + b)
    const double sin_ab = sl * tv + tl * sv;  // sin(a + b)
    const double diffuse = std::max(0.0f, p.diffuse) * sl;
    const double spec = std::max(0.0f, p.specular) *
                        std::pow(clampd(-cos_ab, 0.0, 1.0), std::max(0.0f, p.exponent));
    // Second highlight (the TRT-like one of Marschner 2003, shifted toward the tip and tinted):
    // cos(a + b - pi + 2 shift) = -cos(a + b) cos(2 shift) + sin(a + b) sin(2 shift).
    const double s2 = 2.0 * double(p.secondary_shift);
    const double spec2 = std::max(0.0f, p.secondary) *
                         std::pow(clampd(-cos_ab * std::cos(s2) + sin_ab * std::sin(s2), 0.0, 1.0),
                                  std::max(0.0f, p.secondary_exponent));
    // Banks 1994: the surface's Lambert term as self-shadowing, multiplying everything.
    const double banks = banks_factor(dot(N, L), p.banks_softness);
    const Rgb& sc = p.specular_colour;
    return sane_rgb(banks * (diffuse * colour.r + spec * sc.r + spec2 * colour.r),
                    banks * (diffuse * colour.g + spec * sc.g + spec2 * colour.g),
                    banks * (diffuse * colour.b + spec * sc.b + spec2 * colour.b));
}

// ---------------------------------------------------------------------------------------------
// Frames and absorption.

HairFrame HairFrame::from(P3 T, P3 V) {
    HairFrame fr;
    fr.x = unit_or(T, {1, 0, 0});
    P3 zp = V - fr.x * dot(V, fr.x);
    if (!(length(zp) > 1e-6f) || !std::isfinite(length(zp))) {  // V parallel to T (or zero)
        const P3 other = std::fabs(fr.x.x) < 0.9f ? P3{1, 0, 0} : P3{0, 1, 0};
        zp = cross(fr.x, other);
    }
    fr.z = unit_or(zp, {0, 0, 1});
    fr.y = cross(fr.z, fr.x);
    return fr;
}

Rgb chiang_sigma_a_from_colour(Rgb colour, float beta_n) {
    // Chiang 2016 section 4.2: sigma_a = (ln(c) / (5.969 - 0.215 bn + 2.532 bn^2 - 10.73 bn^3
    // + 5.574 bn^4 + 0.245 bn^5))^2, fitted so that c is the albedo of multiple scattering.
    const double bn = clampd(beta_n, 0.0, 1.0);
    const double d = 5.969 + bn * (-0.215 + bn * (2.532 + bn * (-10.73 + bn * (5.574 + bn * 0.245))));
    auto one = [&](float c) { return float(sq(std::log(clampd(c, 1e-4, 1.0)) / d)); };
    return {one(colour.r), one(colour.g), one(colour.b)};
}

Rgb chiang_sigma_a_from_pigment(float eumelanin, float pheomelanin) {
    const double e = clampd(eumelanin, 0.0, 1e6), ph = clampd(pheomelanin, 0.0, 1e6);
    return {float(e * 0.419 + ph * 0.187), float(e * 0.697 + ph * 0.4), float(e * 1.37 + ph * 1.05)};
}

// ---------------------------------------------------------------------------------------------
// Marschner et al. 2003.

namespace {

// Fresnel with Bravais' effective indices (Marschner 2003, the reduction to the normal plane): the perpendicular
// polarisation sees eta_perp (eta'), the parallel one eta_par (eta''); gamma is the angle of
// incidence in the normal plane.
double fresnel_bravais(double eta_perp, double eta_par, double gamma) {
    const double c = std::fabs(std::cos(gamma)), s = std::sin(gamma);
    double rs = 1.0, rp = 1.0;
    const double st_s = s / eta_perp;
    if (std::fabs(st_s) < 1.0) {
        const double ct = std::sqrt(1.0 - st_s * st_s);
        rs = sq((c - eta_perp * ct) / (c + eta_perp * ct));
    }
    const double st_p = s / eta_par;
    if (std::fabs(st_p) < 1.0) {
        const double ct = std::sqrt(1.0 - st_p * st_p);
        rp = sq((eta_par * c - ct) / (eta_par * c + ct));
    }
    return clampd(0.5 * (rs + rp), 0.0, 1.0);
}

double gaussian(double x, double sigma) { return std::exp(-0.5 * sq(x / sigma)) / (sigma * kSqrtTwoPi); }

// A Gaussian in azimuth wrapped onto the circle (normalised over one period). For sigma up to
// 90 degrees the copies two periods away are below 2e-8 of the peak and are left out.
double wrapped_gaussian(double x, double sigma) {
    x = wrap_pi(x);
    const double k = -0.5 / (sigma * sigma);
    const double sum = std::exp(k * x * x) + std::exp(k * sq(x - kTwoPi)) + std::exp(k * sq(x + kTwoPi));
    return sum / (sigma * kSqrtTwoPi);
}

// cos(theta_d) is clamped from below: the paper's 1 / cos^2(theta_d) (its projected-solid-angle
// factor) would otherwise grow without bound for V = T, L = -T. 0.1 caps the factor at 100.
constexpr double kMinCosThetaD = 0.1;

}  // namespace

MarschnerLobes marschner_lobes(P3 T, P3 L, P3 V, float h_in, Rgb colour, const MarschnerParams& p) {
    const HairFrame fr = HairFrame::from(T, V);
    L = unit_or(L, {0, 0, 1});
    V = unit_or(V, {0, 0, 1});
    const P3 wi = fr.to_local(L), wo = fr.to_local(V);
    // Marschner 2003's notation: longitudinal angles from the normal plane, positive
    // toward the tip; half and difference angles theta_h = (theta_i + theta_o) / 2,
    // theta_d = (theta_o - theta_i) / 2; relative azimuth phi = phi_i - phi_o.
    const double sin_i = clampd(wi.x, -1.0, 1.0), sin_o = clampd(wo.x, -1.0, 1.0);
    const double th_i = std::asin(sin_i), th_o = std::asin(sin_o);
    const double th_h = 0.5 * (th_i + th_o), th_d = 0.5 * (th_o - th_i);
    const double cos_i = std::cos(th_i);
    const double phi = std::atan2(double(wi.z), double(wi.y)) - std::atan2(double(wo.z), double(wo.y));
    const double cos_d = std::max(std::cos(th_d), kMinCosThetaD), sin_d = std::sin(th_d);

    // Bravais indices for the projection into the normal plane (Marschner 2003, evaluated at
    // theta_d as its model does): eta' = sqrt(eta^2 - sin^2) / cos, eta'' = eta^2 cos / sqrt(eta^2 - sin^2).
    const double eta = std::max(1.0001, double(p.eta));
    const double root = std::sqrt(eta * eta - sin_d * sin_d);
    const double eta1 = root / cos_d, eta2 = eta * eta * cos_d / root;

    // Near-field: h picks the path (gamma_i = asin h, gamma_t = asin(h / eta')).
    const double h = clampd(h_in, -1.0, 1.0);
    const double gamma_i = std::asin(h), gamma_t = safe_asin(h / eta1);
    const double f_in = fresnel_bravais(eta1, eta2, gamma_i);
    const double f_inner = fresnel_bravais(1.0 / eta1, 1.0 / eta2, gamma_t);
    // Absorption along the chord 2 cos(gamma_t), lengthened by 1 / cos(theta_t) for the inclined
    // path (Marschner 2003: sigma_a' = sigma_a / cos(theta_t)). sigma_a per unit radius.
    const double cos_t = safe_sqrt(1.0 - sq(sin_d / eta));
    const double path = 2.0 * std::cos(gamma_t) / std::max(cos_t, 1e-6);
    const Rgb sa = chiang_sigma_a_from_colour(colour, p.colour_beta_n);
    const double tr[3] = {std::exp(-sa.r * path), std::exp(-sa.g * path), std::exp(-sa.b * path)};

    // Longitudinal lobes M_p (Marschner 2003, section 4.2): unit-area Gaussians in theta_h
    // with alpha_TT = -alpha_R / 2, alpha_TRT = -3 alpha_R / 2, beta_TT = beta_R / 2,
    // beta_TRT = 2 beta_R.
    const double a_r = double(p.alpha_r_deg) * kDeg;
    const double b_r = std::max(0.1, double(p.beta_r_deg)) * kDeg;
    const double m_r = gaussian(th_h - a_r, b_r);
    const double m_tt = gaussian(th_h + 0.5 * a_r, 0.5 * b_r);
    const double m_trt = gaussian(th_h + 1.5 * a_r, 2.0 * b_r);

    // Azimuthal terms N_p: attenuation A(p, h) = Fresnel and absorption of the path,
    // spread about the path's exit azimuth Phi(p, h) by azimuthal_width (in place of the far-field
    // integral over h, which the renderer's samples across the ribbon perform).
    const double w = clampd(p.azimuthal_width_deg, 0.5, 90.0) * kDeg;
    const double n_r = wrapped_gaussian(phi - exit_azimuth(0, gamma_i, gamma_t), w);
    const double n_tt = wrapped_gaussian(phi - exit_azimuth(1, gamma_i, gamma_t), w);
    const double n_trt = wrapped_gaussian(phi - exit_azimuth(2, gamma_i, gamma_t), w);

    // S = sum_p M_p N_p / cos^2(theta_d) (the model's scattering function), times cos(theta_i).
    const double k = cos_i / (cos_d * cos_d);
    const double r = k * m_r * n_r * f_in * std::max(0.0f, p.r);
    const double tt0 = k * m_tt * n_tt * sq(1.0 - f_in) * std::max(0.0f, p.tt);
    const double trt0 = k * m_trt * n_trt * sq(1.0 - f_in) * f_inner * std::max(0.0f, p.trt);
    MarschnerLobes out;
    out.r = sane_rgb(r, r, r);
    out.tt = sane_rgb(tt0 * tr[0], tt0 * tr[1], tt0 * tr[2]);
    out.trt = sane_rgb(trt0 * tr[0] * tr[0], trt0 * tr[1] * tr[1], trt0 * tr[2] * tr[2]);
    return out;
}

Rgb marschner(P3 T, P3 L, P3 V, float h, Rgb colour, const MarschnerParams& p) {
    const MarschnerLobes l = marschner_lobes(T, L, V, h, colour, p);
    return {l.r.r + l.tt.r + l.trt.r, l.r.g + l.tt.g + l.trt.g, l.r.b + l.tt.b + l.trt.b};
}

// ---------------------------------------------------------------------------------------------
// Chiang et al. 2016.

// What depends on wo only: its angles, the refracted gamma_t, the attenuations A_p (per channel),
// the lobe selection probabilities and the tilted theta_o of each lobe.
struct ChiangHair::Geometry {
    double sin_o, cos_o, phi_o, gamma_t;
    double ap[4][3];
    double lobe_pdf[4];
    double sin_p[4], cos_p[4];  // theta_o' per lobe (the residual untilted)
    double exit_phi[3];         // Phi(p, h)
};

ChiangHair::ChiangHair(const ChiangParams& p, float h) {
    eta_ = std::max(1.0001, std::isfinite(p.eta) ? double(p.eta) : 1.55);
    // Chiang 2016 section 4.1: roughness mapping
    //   v = (0.726 bm + 0.812 bm^2 + 3.7 bm^20)^2, v_TT = v / 4, v_TRT = v_residual = 4 v,
    //   s = sqrt(pi / 8) (0.265 bn + 1.194 bn^2 + 5.372 bn^22).
    const double bm = clampd(p.beta_m, 0.01, 1.0), bn = clampd(p.beta_n, 0.01, 1.0);
    const double v = sq(0.726 * bm + 0.812 * bm * bm + 3.7 * std::pow(bm, 20));
    v_[0] = v;
    v_[1] = 0.25 * v;
    v_[2] = 4.0 * v;
    v_[3] = 4.0 * v;
    for (int i = 0; i < 4; ++i) {
        inv_v_[i] = 1.0 / v_[i];
        log_norm_[i] = longitudinal_log_norm(v_[i]);
    }
    s_ = std::sqrt(kPi / 8.0) * (0.265 * bn + 1.194 * bn * bn + 5.372 * std::pow(bn, 22));
    cdf_lo_ = logistic_cdf(-kPi, s_);
    cdf_span_ = logistic_cdf(kPi, s_) - cdf_lo_;
    // Cuticle tilt (Chiang 2016, after Marschner 2003): theta_o is rotated per lobe so
    // that the lobe's peak, at theta_i = -theta_o', moves by -2 alpha (R, toward the root), +alpha
    // (TT) and +4 alpha (TRT): theta_o' = theta_o + 2 alpha, theta_o - alpha, theta_o - 4 alpha.
    // (pbrt-v4 rotates by the opposite angles in a frame whose x is the curve's dp/du; with x from
    // root to tip, as here, these signs put R toward the root as Marschner measured, alpha_R < 0.)
    const double a = clampd(p.alpha_deg, -90.0, 90.0) * kDeg;
    const double tilt[3] = {2.0 * a, -a, -4.0 * a};
    for (int i = 0; i < 3; ++i) {
        sin_tilt_[i] = std::sin(tilt[i]);
        cos_tilt_[i] = std::cos(tilt[i]);
    }
    const float sa[3] = {p.sigma_a.r, p.sigma_a.g, p.sigma_a.b};
    for (int c = 0; c < 3; ++c) sigma_a_[c] = clampd(sa[c], 0.0, 1e6);
    set_h(h);
}

void ChiangHair::set_h(float h) {
    h_ = clampd(h, -1.0, 1.0);
    gamma_o_ = std::asin(h_);
}

ChiangHair ChiangHair::with_h(float h) const {
    ChiangHair c = *this;
    c.set_h(h);
    return c;
}

ChiangHair::Geometry ChiangHair::geometry(P3 wo) const {
    Geometry g;
    wo = unit_or(wo, {0, 0, 1});
    g.sin_o = clampd(wo.x, -1.0, 1.0);
    g.cos_o = safe_sqrt(1.0 - g.sin_o * g.sin_o);
    g.phi_o = std::atan2(double(wo.z), double(wo.y));
    // Refraction into the fibre (Chiang 2016, after Marschner 2003):
    // longitudinal sin(theta_t) = sin(theta_o) / eta; azimuthal via Bravais' index
    // eta' = sqrt(eta^2 - sin^2(theta_o)) / cos(theta_o): sin(gamma_t) = h / eta'.
    const double sin_t = g.sin_o / eta_, cos_t = safe_sqrt(1.0 - sin_t * sin_t);
    const double eta1 = std::sqrt(eta_ * eta_ - g.sin_o * g.sin_o) / std::max(g.cos_o, 1e-12);
    const double sin_gt = h_ / eta1;
    const double cos_gt = safe_sqrt(1.0 - sin_gt * sin_gt);
    g.gamma_t = safe_asin(sin_gt);
    // Attenuation (Chiang 2016, A_p of Marschner 2003 with d'Eon 2011's residual):
    // fresnel f at cos(theta_o) cos(gamma_o); transmittance of one pass T = exp(-sigma_a 2
    // cos(gamma_t) / cos(theta_t)); A_0 = f, A_1 = (1 - f)^2 T, A_2 = A_1 T f and the residual
    // A_3 = A_2 f T / (1 - T f), the geometric sum of all higher orders, so the A_p sum to 1 when
    // sigma_a = 0.
    const double f = fresnel_dielectric(g.cos_o * safe_sqrt(1.0 - h_ * h_), eta_);
    const double chord = 2.0 * cos_gt / std::max(cos_t, 1e-12);
    for (int c = 0; c < 3; ++c) {
        const double tr = sigma_a_[c] > 0 ? std::exp(-sigma_a_[c] * chord) : 1.0;
        g.ap[0][c] = f;
        g.ap[1][c] = sq(1.0 - f) * tr;
        g.ap[2][c] = g.ap[1][c] * tr * f;
        const double denom = 1.0 - tr * f;
        g.ap[3][c] = denom > 1e-12 ? g.ap[2][c] * f * tr / denom : 0.0;  // f = T = 1 only at grazing: A_3 -> 0
    }
    // Lobe selection probabilities: A_p averaged over the channels, normalised (as pbrt-v4).
    double sum = 0;
    for (int p = 0; p < 4; ++p) {
        g.lobe_pdf[p] = (g.ap[p][0] + g.ap[p][1] + g.ap[p][2]) / 3.0;
        sum += g.lobe_pdf[p];
    }
    for (int p = 0; p < 4; ++p) g.lobe_pdf[p] = sum > 0 ? g.lobe_pdf[p] / sum : 0.25;
    for (int i = 0; i < 3; ++i) {
        g.sin_p[i] = g.sin_o * cos_tilt_[i] + g.cos_o * sin_tilt_[i];           // sin(theta_o + tilt)
        g.cos_p[i] = std::fabs(g.cos_o * cos_tilt_[i] - g.sin_o * sin_tilt_[i]);  // |cos(theta_o + tilt)|
        g.exit_phi[i] = exit_azimuth(i, gamma_o_, g.gamma_t);
    }
    g.sin_p[3] = g.sin_o;
    g.cos_p[3] = g.cos_o;
    return g;
}

void ChiangHair::eval(const Geometry& g, P3 wi, double* f_cos, double* pdf) const {
    wi = unit_or(wi, {0, 0, 1});
    const double sin_i = clampd(wi.x, -1.0, 1.0);
    const double cos_i = safe_sqrt(1.0 - sin_i * sin_i);
    const double phi = std::atan2(double(wi.z), double(wi.y)) - g.phi_o;
    // Chiang 2016's scattering function: f |cos theta_i| = sum_p M_p(theta_i, theta_o') A_p N_p(phi), the
    // residual's azimuth uniform; the pdf is the same sum with A_p replaced by the lobe pdf.
    const double trim = 1.0 / cdf_span_;
    double mn[4];
    for (int p = 0; p < 4; ++p) {
        const double m = longitudinal(cos_i, g.cos_p[p], sin_i, g.sin_p[p], inv_v_[p], log_norm_[p]);
        const double n = p < 3 ? logistic(wrap_pi(phi - g.exit_phi[p]), s_) * trim : 1.0 / kTwoPi;
        mn[p] = m * n;
    }
    double pd = 0;
    for (int c = 0; c < 3; ++c) f_cos[c] = 0;
    for (int p = 0; p < 4; ++p) {
        for (int c = 0; c < 3; ++c) f_cos[c] += mn[p] * g.ap[p][c];
        pd += mn[p] * g.lobe_pdf[p];
    }
    *pdf = pd;
}

Rgb ChiangHair::f_cos(P3 wo, P3 wi) const {
    double fc[3], pd;
    eval(geometry(wo), wi, fc, &pd);
    return sane_rgb(fc[0], fc[1], fc[2]);
}

namespace {
double cos_theta_clamped(P3 w) {  // cos theta of a local direction, >= 1e-4 (for dividing f_cos)
    const P3 u = unit_or(w, {0, 0, 1});
    return std::max(1e-4, safe_sqrt(1.0 - sq(clampd(u.x, -1.0, 1.0))));
}
}  // namespace

Rgb ChiangHair::f(P3 wo, P3 wi) const {
    double fc[3], pd;
    eval(geometry(wo), wi, fc, &pd);
    const double ci = cos_theta_clamped(wi);
    return sane_rgb(fc[0] / ci, fc[1] / ci, fc[2] / ci);
}

float ChiangHair::pdf(P3 wo, P3 wi) const {
    double fc[3], pd;
    eval(geometry(wo), wi, fc, &pd);
    return sane(pd);
}

ChiangHair::Sample ChiangHair::sample(P3 wo, float u0, float u1, float u2, float u3) const {
    const Geometry g = geometry(wo);
    constexpr double kBelowOne = 0.99999999999999989;
    // Pick the lobe with u0.
    double u = clampd(u0, 0.0, kBelowOne);
    int p = 0;
    while (p < 3 && u >= g.lobe_pdf[p]) {
        u -= g.lobe_pdf[p];
        ++p;
    }
    // Sample d'Eon's lobe exactly (as pbrt-v4 does for Chiang 2016): it is the
    // latitude marginal of a von Mises-Fisher lobe of concentration 1/v about theta = -theta_o'.
    // Draw the vMF's cosine to its axis, cos = 1 + v ln(u1 + (1 - u1) e^(-2/v)), and a uniform
    // angle about the axis, then read off the latitude.
    const double v = v_[p];
    const double a = clampd(u1, 1e-12, 1.0);
    const double cos_t = clampd(1.0 + v * std::log(a + (1.0 - a) * std::exp(-2.0 / v)), -1.0, 1.0);
    const double sin_t = safe_sqrt(1.0 - cos_t * cos_t);
    const double cos_phi = std::cos(kTwoPi * clampd(u2, 0.0, kBelowOne));
    const double sin_i = clampd(-cos_t * g.sin_p[p] + sin_t * cos_phi * g.cos_p[p], -1.0, 1.0);
    const double cos_i = safe_sqrt(1.0 - sin_i * sin_i);
    // Sample the azimuth: the trimmed logistic about Phi(p) by its inverse CDF (Chiang 2016
    // section 4.1), uniform for the residual.
    const double u3d = clampd(u3, 0.0, kBelowOne);
    double dphi;
    if (p < 3) {
        const double x = -s_ * std::log(1.0 / (u3d * cdf_span_ + cdf_lo_) - 1.0);
        dphi = g.exit_phi[p] + clampd(x, -kPi, kPi);
    } else {
        dphi = kTwoPi * u3d;
    }
    const double phi_i = g.phi_o + dphi;
    Sample out;
    out.wi = unit_or(P3{float(sin_i), float(cos_i * std::cos(phi_i)), float(cos_i * std::sin(phi_i))}, {1, 0, 0});
    double fc[3], pd;
    eval(g, out.wi, fc, &pd);  // f and pdf of the direction as returned (rounded to float)
    out.pdf = sane(pd);
    if (!(out.pdf > 0)) {
        out.pdf = 0;
        out.f = {0, 0, 0};
        out.weight = {0, 0, 0};
        return out;
    }
    const double ci = cos_theta_clamped(out.wi);
    out.f = sane_rgb(fc[0] / ci, fc[1] / ci, fc[2] / ci);
    out.weight = sane_rgb(fc[0] / pd, fc[1] / pd, fc[2] / pd);
    return out;
}

Rgb ChiangHair::shade(P3 T, P3 L, P3 V) const {
    const HairFrame fr = HairFrame::from(T, V);
    return f_cos(fr.to_local(unit_or(V, fr.z)), fr.to_local(unit_or(L, {0, 0, 1})));
}

Rgb chiang_shade(P3 T, P3 L, P3 V, float h, const ChiangParams& p) { return ChiangHair(p, h).shade(T, L, V); }

}  // namespace pelt
