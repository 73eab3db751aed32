// The hair BSDFs as the renderer uses them: a layer's model and parameters, each model's
// parameters built from the document's ShadingParams in one place, its response toward the
// camera, its dual scattering tables, and the sampling of a scattered direction (path mode).
#pragma once

#include <cstddef>
#include <memory>

#include "pelt/bezier.hpp"
#include "pelt/fibre_scattering.hpp"
#include "pelt/render.hpp"
#include "pelt/shading.hpp"
#include "random.hpp"
#include "render/hair_hit.hpp"

namespace pelt::rendering {

// A layer's shading model: its own, the first layer's where the list is short, Kajiya-Kay with none.
ShadingModel layer_model(const RenderOptions& opt, std::size_t layer);
// A layer's shading parameters: its own, the defaults where the list is short.
const ShadingParams& layer_shading(const RenderOptions& opt, std::size_t layer);

// Marschner's parameters from a layer's (its R lobe's shift and width).
MarschnerParams marschner_params(const ShadingParams& sp);
// Chiang's, with the absorption that gives `colour` (Chiang 2016 eq. 9).
ChiangParams chiang_params(const ShadingParams& sp, Rgb colour);

// A fibre's single scattering from L toward V, per unit light: T its tangent, N its root's
// surface normal (Banks' self-shadowing), h the offset across it, `sheen` Groom::sheen.
Rgb shade(ShadingModel model, const ShadingParams& sp, P3 T, P3 L, P3 V, P3 N, float h, Rgb colour, float sheen = 1.0f);

// The dual scattering tables of a layer's model and parameters (pelt/fibre_scattering.hpp), built
// once per process and kept: Marschner and Chiang integrated from the models themselves (with
// Banks' factor left out: it is the surface's self-shadowing, not the fibre's), Kajiya-Kay as an
// energy-plausible diffuse fibre of albedo kd.
std::shared_ptr<const FibreTable> fibre_table(ShadingModel model, const ShadingParams& sp);

// Uniformly distributed direction on the sphere.
P3 uniform_sphere(float u1, float u2);
// Cosine-distributed direction about the unit normal n.
P3 cosine_hemisphere(P3 n, float u1, float u2);

// Kajiya-Kay's multiple-scattering analogue, the energy-plausible diffuse fibre of albedo
// kd x colour: f |cos theta_L| = albedo cos theta_L / pi^2 (it integrates to the albedo).
Rgb diffuse_fibre(const HairHit& hit, P3 L, const ShadingParams& sp);

// A direction wi the fibre scatters light arriving from wo into, and its weight f |cos| / pdf.
// Chiang: its own importance sampling. Marschner: a mixture of the uniform sphere and Chiang's
// sampling at Marschner's lobe widths, its energy capped as the dual table `t` caps it (t may be
// null). Kajiya-Kay: the energy-plausible diffuse fibre of its dual analogue (albedo kd x colour,
// f |cos| = albedo cos theta / pi^2), uniform on the sphere.
void sample_fibre(ShadingModel m, const ShadingParams& sp, const FibreTable* t, const HairHit& hit, P3 wo, Rng& rng, P3* wi, Rgb* k);

}  // namespace pelt::rendering
