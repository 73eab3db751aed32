// Hair shading models: Kajiya-Kay + Banks, Marschner 2003 and Chiang 2016 (pelt/shading.hpp).
// Tolerances: docs/shading.md says what each bounds. Set PELT_TEST_VERBOSE=1 to print the
// measured integrals (docs/shading.md quotes them).
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include "pelt/shading.hpp"
#include "test_support.hpp"

using namespace pelt;
using pelt::test::Rng;

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;

bool verbose() { return std::getenv("PELT_TEST_VERBOSE") != nullptr; }

struct D3 {
    double c[3] = {0, 0, 0};
    void add(Rgb v, double w = 1.0) {
        c[0] += w * v.r;
        c[1] += w * v.g;
        c[2] += w * v.b;
    }
};

bool finite_nonneg(Rgb c) {
    return std::isfinite(c.r) && std::isfinite(c.g) && std::isfinite(c.b) && c.r >= 0 && c.g >= 0 && c.b >= 0;
}

P3 uniform_sphere(Rng& rng) {
    const double x = 2.0 * rng.uniform() - 1.0, phi = 2.0 * kPi * rng.uniform();
    const double c = std::sqrt(std::max(0.0, 1.0 - x * x));
    return {float(x), float(c * std::cos(phi)), float(c * std::sin(phi))};
}

// Jittered stratified estimate of the integral over the sphere of fn(w), in the hair's local frame:
// strata uniform in w.x = sin(theta) and in phi (both uniform for the uniform sphere measure), so
// narrow longitudinal and azimuthal lobes are resolved.
template <class Fn>
D3 sphere_integral(Fn&& fn, int nx, int nphi, Rng& rng) {
    D3 s;
    const double w = 4.0 * kPi / (double(nx) * nphi);
    for (int i = 0; i < nx; ++i)
        for (int j = 0; j < nphi; ++j) {
            const double x = -1.0 + 2.0 * (i + rng.uniform()) / nx;
            const double phi = 2.0 * kPi * (j + rng.uniform()) / nphi;
            const double c = std::sqrt(std::max(0.0, 1.0 - x * x));
            s.add(fn(P3{float(x), float(c * std::cos(phi)), float(c * std::sin(phi))}), w);
        }
    return s;
}

ChiangParams chiang(float bm, float bn, Rgb sigma_a = {0, 0, 0}) {
    ChiangParams p;
    p.beta_m = bm;
    p.beta_n = bn;
    p.sigma_a = sigma_a;
    return p;
}

// The roughness grid of the furnace tests, each with its own random wo and h.
struct Config {
    float bm, bn, h;
    P3 wo;
};
std::vector<Config> furnace_configs(Rng& rng) {
    std::vector<Config> out;
    for (float bm : {0.1f, 0.3f, 0.6f, 1.0f})
        for (float bn : {0.1f, 0.3f, 0.8f}) out.push_back({bm, bn, float(2.0 * rng.uniform() - 1.0), uniform_sphere(rng)});
    return out;
}

// A world-space direction at longitudinal angle theta (from the normal plane, toward +x = T) and
// azimuth phi about T = +x, measured from +y toward +z (V = +z has phi = pi/2).
P3 dir(double theta, double phi) {
    return {float(std::sin(theta)), float(std::cos(theta) * std::cos(phi)), float(std::cos(theta) * std::sin(phi))};
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Kajiya-Kay and Banks

TEST_CASE("Kajiya-Kay diffuse term is kd times colour times sin(T L)", "[shading]") {
    KajiyaKayParams p;
    p.specular = 0;
    p.secondary = 0;
    const Rgb colour{0.8f, 0.5f, 0.2f};
    Rng rng(11);
    for (int i = 0; i < 200; ++i) {
        const P3 T = uniform_sphere(rng), L = uniform_sphere(rng), V = uniform_sphere(rng);
        const Rgb c = kajiya_kay(T, L, V, L, colour, p);  // N_surface = L: Banks factor 1
        const double s = std::sqrt(std::max(0.0, 1.0 - double(dot(T, L)) * dot(T, L)));
        REQUIRE(c.r == Approx(p.diffuse * colour.r * s).margin(1e-5));
        REQUIRE(c.g == Approx(p.diffuse * colour.g * s).margin(1e-5));
        REQUIRE(c.b == Approx(p.diffuse * colour.b * s).margin(1e-5));
    }
}

TEST_CASE("Kajiya-Kay highlight peaks on the cone of mirror directions", "[shading]") {
    KajiyaKayParams p;
    p.diffuse = 0;
    p.secondary = 0;
    const P3 T = normalize({1.0f, 0.3f, 0.2f}), L = normalize({0.3f, -0.5f, 0.8f});
    // Scan V over a dense sphere (Fibonacci lattice): the brightest V lies on T.V = -T.L.
    const int n = 200000;
    double best = -1, best_tv = 0;
    for (int i = 0; i < n; ++i) {
        const double x = 1.0 - 2.0 * (i + 0.5) / n, phi = i * 2.39996322972865332;
        const double c = std::sqrt(1.0 - x * x);
        const P3 V{float(c * std::cos(phi)), float(c * std::sin(phi)), float(x)};
        const double v = kajiya_kay(T, L, V, L, {1, 1, 1}, p).r;
        if (v > best) {
            best = v;
            best_tv = dot(T, V);
        }
    }
    if (verbose()) std::printf("Kajiya-Kay peak T.V %.4f, -T.L %.4f, value %.4f\n", best_tv, -dot(T, L), best);
    CHECK(best_tv == Approx(-dot(T, L)).margin(0.01));
    CHECK(best == Approx(p.specular).epsilon(0.01));
    // Exactly on the cone the term is ks; on the other cone (T.V = +T.L, V pointing back along
    // the light's side: the wrong sign convention's peak) it is far smaller.
    const P3 perp = normalize(cross(T, {0, 0, 1}));
    const float tl = dot(T, L), sl = std::sqrt(1 - tl * tl);
    const P3 on_cone = T * (-tl) + perp * sl, wrong_cone = T * tl + perp * sl;
    CHECK(kajiya_kay(T, L, on_cone, L, {1, 1, 1}, p).r == Approx(p.specular).epsilon(1e-3));
    CHECK(kajiya_kay(T, L, wrong_cone, L, {1, 1, 1}, p).r < 0.05f * p.specular);
}

TEST_CASE("Kajiya-Kay secondary highlight is tinted and shifted toward the tip", "[shading]") {
    KajiyaKayParams p;
    p.diffuse = 0;
    p.specular = 0;
    p.secondary = 1;
    p.secondary_shift = 0.1f;
    const Rgb colour{0.9f, 0.5f, 0.1f};
    // T = +x; L at angle a from T; V in the same plane at angle b from T. Peak at a + b = pi - 2 shift.
    const double a = 70 * kDeg;
    const P3 T{1, 0, 0}, L{float(std::cos(a)), 0, float(std::sin(a))};
    double best = -1, best_b = 0;
    for (int i = 0; i <= 18000; ++i) {
        const double b = i * 0.01 * kDeg;
        const P3 V{float(std::cos(b)), 0, float(-std::sin(b))};
        const double v = kajiya_kay(T, L, V, L, colour, p).r;
        if (v > best) {
            best = v;
            best_b = b;
        }
    }
    if (verbose())
        std::printf("Kajiya-Kay secondary peak a + b = %.3f deg (pi - 2 shift = %.3f)\n", (a + best_b) / kDeg,
                    180.0 - 2.0 * p.secondary_shift / kDeg);
    CHECK(best_b == Approx(kPi - 2.0 * p.secondary_shift - a).margin(0.05 * kDeg));
    const P3 Vpk{float(std::cos(best_b)), 0, float(-std::sin(best_b))};
    const Rgb c = kajiya_kay(T, L, Vpk, L, colour, p);
    CHECK(c.r == Approx(colour.r).epsilon(1e-3));
    CHECK(c.g == Approx(colour.g).epsilon(1e-3));
    CHECK(c.b == Approx(colour.b).epsilon(1e-3));
}

TEST_CASE("Banks factor darkens hair whose surface faces away from the light", "[shading]") {
    const KajiyaKayParams p;
    const P3 T{1, 0, 0}, L = normalize({0.2f, 0.3f, 0.9f}), V{0, 0, 1};
    const Rgb colour{0.6f, 0.4f, 0.3f};
    const Rgb lit = kajiya_kay(T, L, V, L, colour, p);
    const Rgb away = kajiya_kay(T, L, V, L * -1.0f, colour, p);
    const Rgb turned = kajiya_kay(T, L, V, normalize(L * -0.5f + cross(L, T)), colour, p);  // N.L = -0.45
    CHECK(lit.r > 0.1f);
    CHECK(away.r == 0.0f);
    CHECK(away.g == 0.0f);
    CHECK(away.b == 0.0f);
    CHECK(turned.r == 0.0f);
    // Soft and monotone through the terminator, equal to N.L past the soft zone.
    float prev = -1;
    for (int i = -100; i <= 100; ++i) {
        const float b = banks_factor(i * 0.01f, p.banks_softness);
        CHECK(b >= prev);
        CHECK(b >= 0.0f);
        if (i * 0.01f >= p.banks_softness) CHECK(b == Approx(i * 0.01f));
        if (i * 0.01f <= -p.banks_softness) CHECK(b == 0.0f);
        if (i > -100) CHECK(b - prev < 0.011f);  // no step
        prev = b;
    }
    CHECK(banks_factor(0.5f, 0.0f) == 0.5f);
    CHECK(banks_factor(-0.01f, 0.0f) == 0.0f);
}

// ---------------------------------------------------------------------------------------------
// Marschner

TEST_CASE("Marschner R peak is shifted by alpha_R from the specular cone", "[shading]") {
    for (const float alpha : {-7.5f, -5.0f, 0.0f}) {
        for (const double th_o_deg : {0.0, 20.0, -30.0}) {
            MarschnerParams p;
            p.alpha_r_deg = alpha;
            const P3 T{1, 0, 0};
            const double th_o = th_o_deg * kDeg;
            const P3 V = dir(th_o, kPi / 2);
            // h = 0: R leaves back toward the eye's azimuth, so L shares V's azimuth.
            double best = -1, best_th = 0;
            for (int i = -8000; i <= 8000; ++i) {
                const double th_i = i * 0.01 * kDeg;
                const double r = marschner_lobes(T, dir(th_i, kPi / 2), V, 0.0f, {0.5f, 0.4f, 0.3f}, p).r.r;
                if (r > best) {
                    best = r;
                    best_th = th_i;
                }
            }
            const double th_h = 0.5 * (best_th + th_o);  // 0 on the specular cone
            INFO("alpha_R " << alpha << " theta_o " << th_o_deg << " peak theta_h " << th_h / kDeg);
            if (verbose())
                std::printf("Marschner R alpha_R %+.1f theta_o %+5.1f: peak theta_h %+.2f deg\n", alpha, th_o_deg,
                            th_h / kDeg);
            CHECK(th_h / kDeg == Approx(alpha).margin(0.5));
        }
    }
}

TEST_CASE("Marschner TT is strongest for backlighting", "[shading]") {
    const MarschnerParams p;
    const P3 T{1, 0, 0};
    const Rgb colour{0.9f, 0.7f, 0.5f};
    const double th_o = 10 * kDeg;
    const P3 V = dir(th_o, kPi / 2);
    // Over all light directions, TT is largest with the light behind the hair (phi_i - phi_o = pi
    // for h = 0) and much weaker with the light beside the eye.
    double best = -1, best_phi = 0, best_front = 0;
    for (int j = 0; j < 360; ++j) {
        const double dphi = j * kDeg - kPi;
        for (int i = -80; i <= 80; ++i) {
            const double th_i = i * kDeg;
            const double tt = marschner_lobes(T, dir(th_i, kPi / 2 + dphi), V, 0.0f, colour, p).tt.r;
            if (tt > best) {
                best = tt;
                best_phi = dphi;
            }
            if (std::fabs(dphi) < 30 * kDeg) best_front = std::max(best_front, tt);
        }
    }
    if (verbose())
        std::printf("Marschner TT peak at phi %.1f deg, peak / best within 30 deg of front = %.3g\n",
                    best_phi / kDeg, best / std::max(best_front, 1e-300));
    CHECK(std::fabs(std::remainder(best_phi - kPi, 2 * kPi)) < 2 * kDeg);
    CHECK(best > 100 * best_front);
    // In total too, a backlit light-coloured hair glows more than a frontlit one off the highlights.
    const Rgb back = marschner(T, dir(7.5 * kDeg - th_o, -kPi / 2), V, 0.0f, colour, p);  // TT peak: theta_h = -alpha_R / 2
    const Rgb front_side = marschner(T, dir(7.5 * kDeg - th_o, kPi / 2 + kPi / 3), V, 0.0f, colour, p);
    CHECK(back.r > front_side.r);
}

// ---------------------------------------------------------------------------------------------
// Robustness

TEST_CASE("Shading models return finite values for degenerate input", "[shading]") {
    const P3 T{1, 0, 0};
    const std::vector<P3> dirs = {{1, 0, 0},  {-1, 0, 0}, {0, 0, 1}, {0, 0, -1}, {0, 1, 0},
                                  {0, 0, 0},  {0.6f, 0, 0.8f}, {-0.6f, 0.8f, 0}, {1, 1e-7f, 0}};
    const std::vector<float> hs = {-1.0f, -0.999999f, 0.0f, 0.5f, 0.999999f, 1.0f, 2.0f, -3.0f};
    const std::vector<Rgb> colours = {{0, 0, 0}, {1, 1, 1}, {0.5f, 0.3f, 0.1f}, {2, -1, 0.5f}};
    for (const P3& L : dirs)
        for (const P3& V : dirs) {
            for (const Rgb& c : colours) {
                REQUIRE(finite_nonneg(kajiya_kay(T, L, V, L, c, {})));
                REQUIRE(finite_nonneg(kajiya_kay(L, T, V, V, c, {})));
            }
            for (float h : hs) {
                for (const Rgb& c : colours) REQUIRE(finite_nonneg(marschner(T, L, V, h, c, {})));
                for (const Rgb& sa : {Rgb{0, 0, 0}, Rgb{0.5f, 1, 2}, Rgb{1e4f, 0, 1}}) {
                    for (float bm : {0.0f, 0.3f, 1.0f}) {
                        const ChiangParams p = chiang(bm, bm, sa);
                        REQUIRE(finite_nonneg(chiang_shade(T, L, V, h, p)));
                        const ChiangHair hair(p, h);
                        REQUIRE(finite_nonneg(hair.f(V, L)));
                        REQUIRE(std::isfinite(hair.pdf(V, L)));
                        for (float u : {0.0f, 0.5f, 0.99999994f}) {
                            const ChiangHair::Sample s = hair.sample(V, u, u, 1 - u, u);
                            REQUIRE(std::isfinite(s.pdf));
                            REQUIRE(finite_nonneg(s.f));
                            REQUIRE(finite_nonneg(s.weight));
                            REQUIRE(std::isfinite(s.wi.x + s.wi.y + s.wi.z));
                        }
                    }
                }
            }
        }
    // And at random, with h exactly +-1 every so often.
    Rng rng(3);
    const ChiangHair edge_pos(chiang(0.3f, 0.3f), 1.0f), edge_neg(chiang(0.3f, 0.3f), -1.0f);
    for (int i = 0; i < 20000; ++i) {
        const P3 a = uniform_sphere(rng), b = uniform_sphere(rng), t = uniform_sphere(rng);
        const float h = i % 3 == 0 ? (i % 2 ? 1.0f : -1.0f) : float(2 * rng.uniform() - 1);
        REQUIRE(finite_nonneg(marschner(t, a, b, h, {0.7f, 0.5f, 0.3f}, {})));
        REQUIRE(finite_nonneg(chiang_shade(t, a, b, h, {})));
        const ChiangHair::Sample sp = edge_pos.sample(a, float(rng.uniform()), float(rng.uniform()),
                                                      float(rng.uniform()), float(rng.uniform()));
        const ChiangHair::Sample sn = edge_neg.sample(a, float(rng.uniform()), float(rng.uniform()),
                                                      float(rng.uniform()), float(rng.uniform()));
        REQUIRE((finite_nonneg(sp.weight) && finite_nonneg(sn.weight)));
        REQUIRE((std::isfinite(sp.pdf) && std::isfinite(sn.pdf)));
        REQUIRE(finite_nonneg(edge_pos.f(a, b)));
    }
}

// ---------------------------------------------------------------------------------------------
// Chiang

TEST_CASE("Chiang absorption from colour and pigment", "[shading]") {
    const Rgb z = chiang_sigma_a_from_colour({1, 1, 1}, 0.3f);
    CHECK(z.r == 0.0f);
    const float bn = 0.3f;
    const double d = 5.969 - 0.215 * bn + 2.532 * bn * bn - 10.73 * std::pow(bn, 3) + 5.574 * std::pow(bn, 4) +
                     0.245 * std::pow(bn, 5);
    const Rgb s = chiang_sigma_a_from_colour({0.5f, 0.25f, 0.1f}, bn);
    CHECK(s.r == Approx(std::pow(std::log(0.5) / d, 2)).epsilon(1e-5));
    CHECK(s.g == Approx(std::pow(std::log(0.25) / d, 2)).epsilon(1e-5));
    CHECK(s.b == Approx(std::pow(std::log(0.1) / d, 2)).epsilon(1e-5));
    CHECK(std::isfinite(chiang_sigma_a_from_colour({0, 0, 0}, 0.3f).r));
    const Rgb e = chiang_sigma_a_from_pigment(1.3f, 0.0f);
    CHECK(e.r == Approx(1.3 * 0.419));
    CHECK(e.g == Approx(1.3 * 0.697));
    CHECK(e.b == Approx(1.3 * 1.37));
    const Rgb ph = chiang_sigma_a_from_pigment(0.0f, 2.0f);
    CHECK(ph.r == Approx(2 * 0.187));
    CHECK(ph.g == Approx(2 * 0.4));
    CHECK(ph.b == Approx(2 * 1.05));
    // The default is brown: pigment(1.3, 0).
    const ChiangParams def;
    CHECK(def.sigma_a.r == Approx(e.r).epsilon(1e-3));
    CHECK(def.sigma_a.b == Approx(e.b).epsilon(1e-3));
}

TEST_CASE("Chiang white furnace integrates to one", "[shading]") {
    Rng rng(2016);
    double worst = 0;
    for (const Config& c : furnace_configs(rng)) {
        const ChiangHair hair(chiang(c.bm, c.bn), c.h);
        const D3 e = sphere_integral([&](P3 wi) { return hair.f_cos(c.wo, wi); }, 200, 400, rng);
        INFO("beta_m " << c.bm << " beta_n " << c.bn << " h " << c.h << " integral " << e.c[0]);
        if (verbose())
            std::printf("furnace beta_m %.1f beta_n %.1f h %+.3f theta_o %+6.1f: %.4f\n", c.bm, c.bn, c.h,
                        std::asin(c.wo.x) / kDeg, e.c[0]);
        CHECK(e.c[0] == Approx(1.0).epsilon(0.05));
        CHECK(e.c[1] == Approx(e.c[0]).epsilon(1e-6));
        worst = std::max(worst, std::fabs(e.c[0] - 1.0));
    }
    if (verbose()) std::printf("furnace worst |E - 1| = %.4f\n", worst);
}

TEST_CASE("Chiang sampled furnace and every sample weight are one", "[shading]") {
    Rng rng(7);
    double worst_mean = 0, worst_weight = 0;
    for (const Config& c : furnace_configs(rng)) {
        const ChiangHair hair(chiang(c.bm, c.bn), c.h);
        const int n = 20000;
        double sum = 0;
        for (int i = 0; i < n; ++i) {
            const ChiangHair::Sample s = hair.sample(c.wo, float(rng.uniform()), float(rng.uniform()),
                                                     float(rng.uniform()), float(rng.uniform()));
            REQUIRE(s.pdf > 0);
            const double w = s.weight.r;
            // pbrt's sample weight test: f |cos| / pdf = sum A_p = 1 when sigma_a = 0.
            if (std::fabs(w - 1.0) > 0.01) {
                INFO("beta_m " << c.bm << " beta_n " << c.bn << " h " << c.h << " weight " << w);
                REQUIRE(w == Approx(1.0).epsilon(0.01));
            }
            worst_weight = std::max(worst_weight, std::fabs(w - 1.0));
            sum += w;
        }
        INFO("beta_m " << c.bm << " beta_n " << c.bn);
        CHECK(sum / n == Approx(1.0).epsilon(0.01));
        worst_mean = std::max(worst_mean, std::fabs(sum / n - 1.0));
    }
    if (verbose())
        std::printf("sampled furnace worst |mean - 1| = %.2e, worst |weight - 1| = %.2e\n", worst_mean, worst_weight);
}

TEST_CASE("Chiang pdf integrates to one", "[shading]") {
    Rng rng(99);
    double worst = 0;
    for (const Config& c : furnace_configs(rng)) {
        const ChiangHair hair(chiang(c.bm, c.bn, {0.4f, 0.9f, 2.0f}), c.h);
        const D3 e = sphere_integral([&](P3 wi) { const float p = hair.pdf(c.wo, wi); return Rgb{p, p, p}; },
                                     160, 320, rng);
        INFO("beta_m " << c.bm << " beta_n " << c.bn << " h " << c.h << " integral " << e.c[0]);
        CHECK(e.c[0] == Approx(1.0).epsilon(0.03));
        worst = std::max(worst, std::fabs(e.c[0] - 1.0));
    }
    if (verbose()) std::printf("pdf integral worst |P - 1| = %.4f\n", worst);
}

TEST_CASE("Chiang importance and uniform estimates agree with absorption", "[shading]") {
    Rng rng(5);
    double worst = 0;
    for (const float bm : {0.15f, 0.3f, 0.7f})
        for (const float bn : {0.2f, 0.5f}) {
            const Rgb sa = chiang_sigma_a_from_colour({0.8f, 0.45f, 0.2f}, bn);
            const float h = float(2 * rng.uniform() - 1);
            const P3 wo = uniform_sphere(rng);
            const ChiangHair hair(chiang(bm, bn, sa), h);
            const D3 uni = sphere_integral([&](P3 wi) { return hair.f_cos(wo, wi); }, 200, 400, rng);
            D3 imp;
            const int n = 40000;
            for (int i = 0; i < n; ++i)
                imp.add(hair.sample(wo, float(rng.uniform()), float(rng.uniform()), float(rng.uniform()),
                                    float(rng.uniform())).weight,
                        1.0 / n);
            for (int k = 0; k < 3; ++k) {
                INFO("beta_m " << bm << " beta_n " << bn << " channel " << k << " uniform " << uni.c[k]
                               << " importance " << imp.c[k]);
                CHECK(imp.c[k] == Approx(uni.c[k]).epsilon(0.05));
                worst = std::max(worst, std::fabs(imp.c[k] / uni.c[k] - 1.0));
            }
            if (verbose())
                std::printf("albedo beta_m %.2f beta_n %.1f: uniform %.4f %.4f %.4f importance %.4f %.4f %.4f\n", bm,
                            bn, uni.c[0], uni.c[1], uni.c[2], imp.c[0], imp.c[1], imp.c[2]);
        }
    if (verbose()) std::printf("importance vs uniform worst relative difference = %.4f\n", worst);
}

TEST_CASE("Chiang samples follow the pdf that sample() reports", "[shading]") {
    Rng rng(42);
    for (const float bm : {0.2f, 0.5f}) {
        const ChiangHair hair(chiang(bm, 0.3f, {0.3f, 0.6f, 1.2f}), 0.4f);
        const P3 wo = normalize({0.3f, 0.2f, 0.9f});
        // Histogram in (sin theta, phi) against the pdf integrated over each bin.
        const int nx = 12, nphi = 24, n = 200000;
        std::vector<double> hist(nx * nphi, 0.0), expect(nx * nphi, 0.0);
        for (int i = 0; i < n; ++i) {
            const ChiangHair::Sample s = hair.sample(wo, float(rng.uniform()), float(rng.uniform()),
                                                     float(rng.uniform()), float(rng.uniform()));
            REQUIRE(s.pdf > 0);
            if (i % 50 == 0) {  // consistency of what sample() returns with pdf() and f()
                REQUIRE(s.pdf == Approx(hair.pdf(wo, s.wi)).epsilon(1e-5));
                const Rgb f = hair.f(wo, s.wi);
                REQUIRE(s.f.g == Approx(f.g).epsilon(1e-5));
                REQUIRE(length(s.wi) == Approx(1.0f).epsilon(1e-5));
            }
            const double phi = std::atan2(s.wi.z, s.wi.y) + kPi;
            const int bx = std::clamp(int((s.wi.x + 1.0) * 0.5 * nx), 0, nx - 1);
            const int bp = std::clamp(int(phi / (2 * kPi) * nphi), 0, nphi - 1);
            hist[bx * nphi + bp] += 1.0 / n;
        }
        const int sub = 16;
        const double dw = 4 * kPi / (double(nx) * nphi * sub * sub);
        for (int bx = 0; bx < nx; ++bx)
            for (int bp = 0; bp < nphi; ++bp)
                for (int a = 0; a < sub; ++a)
                    for (int b = 0; b < sub; ++b) {
                        const double x = -1.0 + 2.0 * (bx + (a + rng.uniform()) / sub) / nx;
                        const double phi = 2 * kPi * (bp + (b + rng.uniform()) / sub) / nphi - kPi;
                        const double c = std::sqrt(std::max(0.0, 1 - x * x));
                        expect[bx * nphi + bp] +=
                            dw * hair.pdf(wo, P3{float(x), float(c * std::cos(phi)), float(c * std::sin(phi))});
                    }
        double tv = 0;
        for (std::size_t k = 0; k < hist.size(); ++k) tv += 0.5 * std::fabs(hist[k] - expect[k]);
        INFO("beta_m " << bm << " total variation " << tv);
        if (verbose()) std::printf("histogram vs pdf beta_m %.1f: total variation %.4f\n", bm, tv);
        CHECK(tv < 0.02);
    }
}

TEST_CASE("Chiang R lobe is tilted toward the root", "[shading]") {
    // Strong absorption leaves R alone; its peak sits at theta_i = -theta_o - 2 alpha.
    for (const float alpha : {3.0f, -3.0f, 0.0f}) {
        ChiangParams p = chiang(0.1f, 0.3f, {50, 50, 50});
        p.alpha_deg = alpha;
        const ChiangHair hair(p, 0.0f);
        const double th_o = 20 * kDeg;
        const P3 wo{float(std::sin(th_o)), 0, float(std::cos(th_o))};  // local frame, phi_o = pi/2
        double best = -1, best_th = 0;
        for (int i = -8000; i <= 8000; ++i) {
            const double th = i * 0.01 * kDeg;
            const double v = hair.f_cos(wo, {float(std::sin(th)), 0, float(std::cos(th))}).r;
            if (v > best) {
                best = v;
                best_th = th;
            }
        }
        INFO("alpha " << alpha << " peak theta_i " << best_th / kDeg);
        if (verbose()) std::printf("Chiang R alpha %+.0f: peak theta_i %+.2f deg\n", alpha, best_th / kDeg);
        CHECK(best_th / kDeg == Approx(-20.0 - 2.0 * alpha).margin(0.5));
    }
}

TEST_CASE("Chiang world-space shade matches the local frame", "[shading]") {
    // The frame: x = T, z = V made perpendicular to T, y = z x x; h = +1 is the +y edge.
    const HairFrame fr = HairFrame::from({1, 0, 0}, {0.3f, 0, 2});
    CHECK(fr.x.x == Approx(1.0f));
    CHECK(fr.z.z == Approx(1.0f));
    CHECK(fr.y.y == Approx(1.0f));
    Rng rng(8);
    const ChiangParams p = chiang(0.3f, 0.3f, {0.3f, 0.5f, 0.9f});
    for (int i = 0; i < 200; ++i) {
        const P3 T = uniform_sphere(rng), L = uniform_sphere(rng), V = uniform_sphere(rng);
        const float h = float(2 * rng.uniform() - 1);
        const HairFrame f = HairFrame::from(T, V);
        CHECK(std::fabs(dot(f.x, f.y)) < 1e-5f);
        CHECK(std::fabs(dot(f.y, f.z)) < 1e-5f);
        CHECK(dot(cross(f.x, f.y), f.z) == Approx(1.0f).epsilon(1e-5));
        const Rgb world = chiang_shade(T, L, V, h, p);
        const Rgb local = ChiangHair(p, h).f_cos(f.to_local(V), f.to_local(L));
        CHECK(world.r == Approx(local.r).epsilon(1e-5));
        CHECK(world.b == Approx(local.b).epsilon(1e-5));
        // Mirror symmetry: h -> -h with the light mirrored across the T-V plane.
        const P3 Lm = L - f.y * (2 * dot(L, f.y));
        const Rgb mirrored = chiang_shade(T, Lm, V, -h, p);
        CHECK(mirrored.g == Approx(world.g).epsilon(1e-3).margin(1e-6));
    }
}
