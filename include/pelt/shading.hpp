// Hair shading models for the renderer: Kajiya-Kay with Banks' self-shadowing (what the fur paper
// used), Marschner et al. 2003 (human hair), and Chiang et al. 2016 (energy conserving, with
// importance sampling, for path tracing). Formulas: the papers cited at each function;
// docs/shading.md describes the models, parameters and tests.
//
// Conventions for every function here (world space = Pelt's image space: x right, y down, z toward
// the viewer; any right-handed space works):
//   T  unit hair tangent, pointing from the root to the tip;
//   L  unit direction from the shaded point TO the light;
//   V  unit direction from the shaded point TO the eye;
//   h  offset across the fibre in [-1, 1] (Embree's flat-curve v): h = +1 is the edge on the side
//      cross(Vp, T), where Vp is V made perpendicular to T (see HairFrame). For a hair pointing
//      right (+x) seen from +z, h = +1 is the lower edge (+y).
// Inputs need not be exactly unit length (they are normalised). Every function returns finite,
// non-negative values for any finite input, including L or V parallel to T, V = L and h = +-1.
// The world-space functions return the radiance reflected toward V per unit radiance arriving from
// L, cosine included: multiply by the light's colour (and visibility) and sum over lights.
#pragma once

#include "pelt/bezier.hpp"    // P3
#include "pelt/document.hpp"  // Rgb

namespace pelt {

// ---------------------------------------------------------------------------------------------
// Kajiya and Kay 1989 ("Rendering fur with three dimensional textures", SIGGRAPH), its lighting model
// with Banks 1994 ("Illumination in diverse codimensions", SIGGRAPH) self-shadowing.

struct KajiyaKayParams {
    float diffuse = 0.7f;               // kd
    float specular = 0.3f;              // ks
    float exponent = 60.0f;             // p, of the primary highlight
    Rgb specular_colour{1, 1, 1};       // colour of the primary highlight (untinted by default)
    float secondary = 0.15f;            // strength of a second highlight tinted by the hair colour
    float secondary_shift = 0.1f;       // radians: its cone's half-angle shift toward the tip
    float secondary_exponent = 15.0f;   // its exponent (a quarter of p: twice as wide)
    float banks_softness = 0.1f;        // half-width of the soft clamp of N_surface . L (0 = hard)
};

// banks(N.L) * (kd * colour * sin(T, L)
//               + ks * specular_colour * max(0, sin(thL) sin(thV) - (T.L)(T.V))^p
//               + secondary * colour * max(0, cos(a + b - pi + 2 shift))^secondary_exponent)
// with a, b the angles of L and V from T. The primary term peaks (= 1) when V lies on the cone of
// mirror directions, T.V = -T.L; the secondary one on the cone a + b = pi - 2 shift. `N_surface` is
// the surface normal at the hair's root (from the depth mesh).
Rgb kajiya_kay(P3 T, P3 L, P3 V, P3 N_surface, Rgb colour, const KajiyaKayParams& p = {});
// A document layer's Kajiya-Kay parameters (its kd, ks, p, highlight colour and second highlight).
KajiyaKayParams kajiya_kay_params(const ShadingParams& sp);

// Banks' factor max(0, n_dot_l), softened: 0 below -softness, n_dot_l above +softness and the C1
// quadratic (x + w)^2 / (4 w) between, so the terminator is not a hard line.
float banks_factor(float n_dot_l, float softness);

// ---------------------------------------------------------------------------------------------
// Marschner, Jensen, Cammarata, Worley, Hanrahan 2003 ("Light scattering from human hair fibers",
// SIGGRAPH): S = sum_p M_p(theta_h) N_p(phi) / cos^2(theta_d), p in {R, TT, TRT}.

struct MarschnerParams {
    float alpha_r_deg = -7.5f;          // longitudinal shift of R (negative: toward the root)
    float beta_r_deg = 7.5f;            // longitudinal width of R (TT: half, TRT: double)
    float eta = 1.55f;                  // index of refraction of the fibre
    float azimuthal_width_deg = 15.0f;  // std. dev. of each lobe about its exit azimuth Phi(p, h)
    float r = 1.0f, tt = 1.0f, trt = 1.0f;  // artistic scales of the three lobes (1 = the paper)
    float colour_beta_n = 0.3f;         // beta_n for the colour -> sigma_a mapping (Chiang 2016)
};

struct MarschnerLobes {
    Rgb r, tt, trt;  // each already times cos(theta_i) and the lobe scale
};

// The lobes separately (for tests and debugging) and their sum. `h` selects the path through the
// fibre (near-field: the renderer's samples across the ribbon integrate over h); sigma_a comes
// from `colour` by chiang_sigma_a_from_colour(colour, colour_beta_n). Returns S * cos(theta_i).
// Not energy conserving (nor is the paper's model).
MarschnerLobes marschner_lobes(P3 T, P3 L, P3 V, float h, Rgb colour, const MarschnerParams& p = {});
Rgb marschner(P3 T, P3 L, P3 V, float h, Rgb colour, const MarschnerParams& p = {});

// ---------------------------------------------------------------------------------------------
// Chiang, Bitterli, Tappan, Burley 2016 ("A practical and controllable hair and fur model for
// production path tracing", EGSR / CGF 35(4)), the model of pbrt-v4's HairBxDF: lobes R, TT, TRT
// with d'Eon et al. 2011 longitudinal lobes, logistic azimuthal lobes, and a closed-form residual
// for p >= 3. Energy conserving: with sigma_a = 0 the integral of f |cos theta_i| is 1.

// Absorption per unit fibre radius giving roughly `colour` as the multiple-scattering albedo of
// the fur (Chiang 2016 section 4.2, its fit); colour is clamped to
// [1e-4, 1], beta_n to [0, 1].
Rgb chiang_sigma_a_from_colour(Rgb colour, float beta_n);
// Absorption from melanin concentrations (the per-unit coefficients of d'Eon et al. 2011, as
// Chiang 2016 quotes them): eumelanin * (0.419, 0.697, 1.37) + pheomelanin * (0.187, 0.4, 1.05).
// Eumelanin ~0.3 blonde, ~1.3 brown, ~8 black; pheomelanin makes hair red. Negative -> 0.
Rgb chiang_sigma_a_from_pigment(float eumelanin, float pheomelanin);

struct ChiangParams {
    float beta_m = 0.3f;      // longitudinal roughness in [0, 1] (clamped to [0.01, 1]), section 4.1
    float beta_n = 0.3f;      // azimuthal roughness in [0, 1] (clamped to [0.01, 1]), section 4.1
    float alpha_deg = 2.0f;   // cuticle scale tilt; R moves toward the root, TT and TRT toward the tip
    float eta = 1.55f;        // index of refraction (clamped to >= 1.0001)
    Rgb sigma_a{0.5447f, 0.9061f, 1.781f};  // absorption; default brown = pigment(1.3, 0)
};

// The hair's local frame for ChiangHair: x = T, z = V made perpendicular to T (normalised; any
// perpendicular when V is parallel to T), y = cross(z, x). (x, y, z) is right-handed. In it a
// direction's longitudinal angle is theta = asin(w.x) (positive toward the tip) and its azimuth
// phi = atan2(w.z, w.y); V has phi = pi/2, and h = +1 is the +y edge.
struct HairFrame {
    P3 x, y, z;
    static HairFrame from(P3 T, P3 V);
    P3 to_local(P3 w) const { return {dot(w, x), dot(w, y), dot(w, z)}; }
    P3 to_world(P3 w) const { return x * w.x + y * w.y + z * w.z; }
};

class ChiangHair {
public:
    ChiangHair(const ChiangParams& p, float h);  // h in [-1, 1] (clamped)
    // Changing h alone is cheap (the roughness-dependent constants stay): build one ChiangHair per
    // material and thread, then set_h per hit, or take a copy with with_h.
    void set_h(float h);
    ChiangHair with_h(float h) const;
    float h() const { return float(h_); }

    // Directions in the local frame of HairFrame, both pointing away from the hair: wo toward the
    // eye (the path's outgoing direction), wi toward the light.
    Rgb f(P3 wo, P3 wi) const;      // the BSDF S(wo, wi), no cosine (cos theta_i clamped >= 1e-4)
    Rgb f_cos(P3 wo, P3 wi) const;  // f * |cos theta_i|, cos theta_i = sqrt(1 - wi.x^2): what to integrate

    struct Sample {
        P3 wi;        // local frame, unit
        Rgb f;        // f(wo, wi)
        float pdf;    // per unit solid angle; 0 when no sample could be made (then f = weight = 0)
        Rgb weight;   // f |cos theta_i| / pdf (1 for every channel when sigma_a = 0)
    };
    // Importance sampling of f |cos theta_i|: u0 picks the lobe, (u1, u2) the longitudinal angle
    // (d'Eon's lobe is sampled exactly), u3 the azimuth. All in [0, 1).
    Sample sample(P3 wo, float u0, float u1, float u2, float u3) const;
    float pdf(P3 wo, P3 wi) const;  // of sample(), per unit solid angle

    // World space, for the renderer: f * |cos theta_i| for world-space T, L, V (frame from T, V).
    Rgb shade(P3 T, P3 L, P3 V) const;

private:
    struct Geometry;  // per-wo quantities, in shading.cpp
    Geometry geometry(P3 wo) const;
    void eval(const Geometry& g, P3 wi, double* f_cos, double* pdf) const;
    double h_ = 0, gamma_o_ = 0, eta_ = 1.55;
    double v_[4], inv_v_[4], log_norm_[4];  // longitudinal variances of R, TT, TRT, residual
    double s_, cdf_lo_, cdf_span_;          // logistic scale; its CDF at -pi and over [-pi, pi]
    double sin_tilt_[3], cos_tilt_[3];
    double sigma_a_[3];
};

// = ChiangHair(p, h).shade(T, L, V) (builds the model each call: for many calls keep a
// ChiangHair and use set_h).
Rgb chiang_shade(P3 T, P3 L, P3 V, float h, const ChiangParams& p = {});

}  // namespace pelt
