// Lighting: the light a hair point sends toward the camera, for one render thread: every light's
// single scattering shadowed through the fur (looked up along the fibre or traced), the dual
// scattering terms and their fitted factor, the ambient, and path mode's bounces.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "pelt/fibre_scattering.hpp"
#include "pelt/groom.hpp"
#include "pelt/lighting.hpp"
#include "pelt/render.hpp"
#include "random.hpp"
#include "render/basics.hpp"
#include "render/fibre_shadows.hpp"
#include "render/fur_maps.hpp"
#include "render/hair_bsdf.hpp"
#include "render/hair_hit.hpp"
#include "render/ray_scene.hpp"

namespace pelt::rendering {

// Dual: the share of the uniform environment a hair on a body sees at most (the upper half).
constexpr float kAmbientSky = 0.5f;

// The light a weighted pick with u in [0, 1) lands on: each of the n lights in proportion to its
// weight (those of weight 0 or less never), the last where rounding runs past the end.
inline std::size_t pick_light(const float* weight, std::size_t n, float total, float u) {
    float pick = std::min(u, 0.99999994f) * total;
    std::size_t l = 0;
    while (l + 1 < n && (pick >= weight[l] || weight[l] <= 0.0f)) pick -= weight[l++];
    return l;
}

// The lights of one render thread: direct light at a hair (single scattering shadowed through the
// hair, plus dual scattering), and the bounces of path mode.
class Lighting {
public:
    Lighting(const RayScene& rs, const Groom& g, const LightRig& rig, const RenderOptions& opt, const Surface& surface,
             const std::vector<std::shared_ptr<const FibreTable>>& tables, Scattering mode,
             const std::vector<float>* dual_scale = nullptr, const Image* density = nullptr, const FibreShadows* shadows = nullptr)
        : rs_(rs), g_(g), rig_(rig), opt_(opt), surface_(surface), tables_(tables), mode_(mode), dual_scale_(dual_scale),
          lw_(rig.lights.size()), f_(rig.lights.size()), d_(rig.lights.size()), density_(density), shadows_(shadows) {}

    ShadingModel model(std::uint16_t layer) const { return layer_model(opt_, layer); }
    const ShadingParams& params(std::uint16_t layer) const;
    const FibreTable* table(std::uint16_t layer) const;

    // Light arriving at the hit from the lights, toward V: every light with its own shadow ray, or
    // (one-light sampling) the ratio estimator of Heitz, Hill and McGuire, "Combining analytic
    // direct illumination and stochastic shadows" (I3D 2018): every light's unshadowed response
    // is evaluated (a shading evaluation each, no ray), one light is picked with `ul` in
    // proportion to it, and that light's shadow ray gives the share of the unshadowed sum that
    // arrives. Where the lights' shadows agree it is exact, so the lights' different lobes and
    // colours no longer show as noise; it leans toward the picked lights' shadows where they
    // differ (a colour bias of the order of their difference, none in brightness on average).
    // `bounced`: the hit is a vertex of a path after its first hit, where Kajiya-Kay is replaced
    // by the energy-plausible fibre of its multiple scattering (as in sample_fibre).
    Rgb direct(const HairHit& hit, P3 V, float ul, Rng& rng, std::uint64_t& nshadow, bool bounced = false);

    // Path mode: the light reaching the hit along paths that bounce between hairs (and off the
    // skin): from the hit, directions sampled from the fibre's scattering, each vertex lit by
    // direct(); rays that leave the scene see the ambient light.
    Rgb bounces(const HairHit& first, P3 V, Rng& rng, std::uint64_t& nrays, std::uint64_t& nshadow);

    // Dual: the ambient light reaching a hit, per unit ambient radiance and colour. Half the
    // environment is the body under the fur; the half above reaches the hit as the light's
    // shadow rays found it, unscattered or forward-scattered (the openness measured by the calls
    // of direct() since the last call).
    Rgb ambient_openness();

    // Dual: the ambient light the hit sends toward the camera (after direct() at that hit),
    // multiple-scattering factor included.
    Rgb dual_ambient(const HairHit& hit) { return hit.colour * rig_.ambient * ambient_openness() * scale_; }

    // Dual, after direct() at a hit: its dual scattering terms before the factor, and its light
    // transmittance (what the fit compares with path-traced bounces, and bins by).
    Rgb dual_part() const { return dual_part_; }

private:
    // The fibre's single scattering at the hit from direction L toward V, per unit light.
    Rgb response(const HairHit& hit, P3 V, P3 L, bool bounced) const;

    // What lies between the hit and light l: looked up along the fibre (FibreShadows), or traced.
    Occlusion occlusion(const HairHit& hit, std::size_t l, Rng& rng, std::uint64_t& nshadow) const;

    // Dual: how open the fur is above the hit toward a light, unscattered or forward-scattered
    // through the fibres in the way, per colour channel (for the ambient); 0 where the body blocks it.
    // (direct() looks up the hit's forward albedo first.)
    Rgb openness(const Occlusion& o) const;

    // Light l's contribution at a hair (every-light sampling): single scattering times the share
    // of light arriving unscattered, plus (dual) the light scattered on the way and back from the
    // neighbours.
    Rgb light(const HairHit& hit, P3 V, std::size_t l, Rng& rng, std::uint64_t& nshadow, bool bounced);

    // The hit's dual scattering terms times its layer's factor at the fur's density where it lies
    // (kept for its ambient term, dual_ambient).
    Rgb scaled_dual(const HairHit& hit);

    // The irradiance / pi a point of the skin with normal n receives from one light picked in
    // proportion to its contribution, through the hair (path mode).
    Rgb skin_direct(P3 p, P3 n, Rng& rng, std::uint64_t& nshadow);

    const RayScene& rs_;
    const Groom& g_;
    const LightRig& rig_;
    const RenderOptions& opt_;
    const Surface& surface_;
    const std::vector<std::shared_ptr<const FibreTable>>& tables_;
    const Scattering mode_;                 // opt.scattering, or Path for the dual fit's reference
    const std::vector<float>* dual_scale_;  // per layer and transmittance bin (null or empty: 1)
    std::vector<float> lw_;   // per light: its pick weight
    std::vector<Rgb> f_, d_;  // per light: its unshadowed single and (dual) local multiple scattering
    const Image* density_;    // the fur's layers per pixel (fur_density)
    const FibreShadows* shadows_;  // per-fibre light visibility (null: every shadow is traced)
    Rgb dual_part_{0, 0, 0};  // dual: the last hit's dual scattering terms, before the factor
    float scale_ = 1;         // its factor (the ambient term takes it too)
    Rgb open_{0, 0, 0};      // dual: the lights' openness at the last hit, weighted (ambient_openness)
    Rgb forward_{0, 0, 0};   // dual: the last hit's forward albedo a_f per channel
    float open_weight_ = 0;
};

}  // namespace pelt::rendering
