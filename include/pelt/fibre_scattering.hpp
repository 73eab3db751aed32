// Multiple scattering in fur by the dual scattering approximation (Zinke, Yuksel, Weber, Keyser 2008,
// "Dual scattering approximation for fast multiple scattering in hair", SIGGRAPH): light reaching a
// hair through others is split into the part that arrives unscattered (the shadow ray's
// transmittance) and the part forward-scattered by the n hairs the shadow ray crossed (global
// multiple scattering: attenuated by a_f^n and spread longitudinally by n beta_f^2), and every hair
// is brightened by the light its neighbours scatter back (local multiple scattering, A_b).
// docs/shading.md "Multiple scattering" describes the model, its tables and its tests.
//
// The per-fibre averages the approximation needs (a_f, a_b, alpha_f, alpha_b, beta_f, beta_b of the
// paper's section 4) are tabulated per shading model and parameter set by integrating the model
// itself (Marschner, Chiang) or analytically (an energy-plausible diffuse fibre for Kajiya-Kay).
// Conventions are those of pelt/shading.hpp.
#pragma once

#include <functional>
#include <vector>

#include "pelt/bezier.hpp"
#include "pelt/document.hpp"

namespace pelt {

// Scattering (pelt/document.hpp) by name: single, dual, path. Throws UsageError.
Scattering scattering_from_name(const std::string& name);

// Zinke 2008's density factors (section 5): the share of the forward- and back-scattered light a
// fibre in real fur receives, 0.7 in the paper for every hair style.
inline constexpr float kForwardDensity = 0.7f;   // d_f
inline constexpr float kBackDensity = 0.7f;      // d_b
// Hairs a shadow ray counts before it stops: past this many, forward scattering has died out
// (a_f^16 is below 1 % for every fibre up to a_f = 0.75).
inline constexpr float kMaxFibresCounted = 16.0f;

// One fibre's response f |cos theta_L| to light from L seen from V at offset h (pelt/shading.hpp),
// for a colour parameter given per channel.
using FibreShader = std::function<Rgb(P3 T, P3 L, P3 V, float h, Rgb colour)>;

class FibreTable {
public:
    // The averages for light arriving at longitudinal angle theta (the table's first axis, in
    // sin theta) on a fibre of colour parameter c (second axis, per channel), and what the dual
    // scattering approximation derives from them (Zinke 2008 eqs. 12-17, d_b = kBackDensity).
    struct Entry {
        float a_f = 0, a_b = 0;            // energy scattered into the forward / backward half
        float alpha_f = 0, alpha_b = 0;    // mean longitudinal shift of theta_h there (radians)
        float beta2_f = 0, beta2_b = 0;    // its variance (radians^2)
        float A_b = 0, delta_b = 0, sigma2_b = 0;  // average back-scattering: attenuation, shift, variance
        float energy_scale = 1;            // the cap's factor on a_f and a_b (1: not capped)
    };
    static constexpr int kAngles = 17;   // sin theta in [-0.96, 0.96]
    static constexpr int kColours = 9;   // c in [0, 1], nodes uniform in sqrt(c)

    // Integrates `f` over every scattered direction for each table node (deterministic; about
    // 0.1 s on two cores). Each fibre's albedo a_f + a_b is capped at 0.98 (a model that is not
    // energy conserving, like Marschner's, may exceed 1).
    static FibreTable integrate(const FibreShader& f);
    // An energy-plausible diffuse fibre of albedo `albedo` x c, scattering half forward and half
    // back with the given longitudinal spread: the multiple-scattering analogue for Kajiya-Kay.
    static FibreTable diffuse(float albedo, float spread_rad);

    Entry at(float sin_theta, float c) const;  // bilinear in the table's axes

private:
    std::vector<Entry> e_;  // kAngles x kColours
    static Entry derive(Entry e);
};

// The light a hair at T scatters toward V from a light in direction L of unit radiance, beyond
// single scattering, per unit radiance arriving from L, cosine included (multiply by the light's
// colour and add to the single scattering term times `direct`):
//   direct (d_b f_back)                                      local back-scattering, lit directly
//   + (1 - direct) d_f a_f^n (f_scatter + d_b f_back')       light forward-scattered through n hairs
// `fibres` is n, the expected number of hairs the shadow ray crossed (sum of their opacities),
// `direct` the share of light arriving unscattered (the shadow ray's transmittance). f_back' and
// f_scatter are spread by the accumulated forward variance n beta_f^2; every term's azimuth is
// uniform (light that has crossed or bounced off other hairs has lost its azimuth).
Rgb dual_scattering(const FibreTable& table, P3 T, P3 L, P3 V, Rgb colour, float fibres, float direct);

}  // namespace pelt
