// The hair BSDFs as the renderer evaluates and samples them (see hair_bsdf.hpp).
#include "render/hair_bsdf.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <mutex>
#include <string>

#include "random.hpp"

namespace pelt::rendering {

namespace {

// Chiang's longitudinal roughness beta_m whose R lobe has standard deviation `width` (radians):
// the inverse of sqrt(v) = 0.726 beta_m + 0.812 beta_m^2 + 3.7 beta_m^20 (Chiang 2016 eq. 7), by
// fixed-point iteration (it converges for every width up to a radian).
float chiang_beta_m_for_width(float width) {
    float b = std::clamp(width / 0.726f, 0.01f, 1.0f);
    for (int i = 0; i < 12; ++i) b = std::clamp((width - 0.812f * b * b - 3.7f * std::pow(b, 20.0f)) / 0.726f, 0.01f, 1.0f);
    return b;
}

}  // namespace

MarschnerParams marschner_params(const ShadingParams& sp) {
    MarschnerParams mp;
    mp.alpha_r_deg = sp.shift_deg;
    mp.beta_r_deg = sp.width_deg;
    return mp;
}

ChiangParams chiang_params(const ShadingParams& sp, Rgb colour) {
    ChiangParams p;
    p.beta_m = sp.roughness;
    p.beta_n = sp.azimuthal_roughness;
    p.sigma_a = chiang_sigma_a_from_colour(colour, p.beta_n);
    return p;
}

const ShadingParams& layer_shading(const RenderOptions& opt, std::size_t layer) {
    static const ShadingParams kDefault{};
    return layer < opt.layer_shading.size() ? opt.layer_shading[layer] : kDefault;
}

ShadingModel layer_model(const RenderOptions& opt, std::size_t layer) {
    if (opt.layer_models.empty()) return ShadingModel::KajiyaKay;
    return layer < opt.layer_models.size() ? opt.layer_models[layer] : opt.layer_models.front();
}

Rgb shade(ShadingModel model, const ShadingParams& sp, P3 T, P3 L, P3 V, P3 N, float h, Rgb colour, float sheen) {
    constexpr float kInvPi = 0.318309886f;
    switch (model) {
        case ShadingModel::Marschner: {
            return marschner(T, L, V, h, colour, marschner_params(sp)) * banks_factor(dot(N, L), 0.1f);
        }
        case ShadingModel::Chiang: {
            return chiang_shade(T, L, V, h, chiang_params(sp, colour)) * banks_factor(dot(N, L), 0.1f);
        }
        case ShadingModel::KajiyaKay:
        default: {
            // The document's default kd is 1: a hair lying across a light then reflects like a
            // Lambertian surface of its colour (no multiple scattering is traced, so a smaller kd
            // only darkens fur further).
            KajiyaKayParams kk = kajiya_kay_params(sp);
            kk.specular *= sheen;
            return kajiya_kay(T, L, V, N, colour, kk) * kInvPi;
        }
    }
}

constexpr float kDiffuseFibreSpread = 0.35f;  // radians: the longitudinal spread of that fibre
std::shared_ptr<const FibreTable> fibre_table(ShadingModel model, const ShadingParams& sp) {
    static std::mutex mutex;
    static std::map<std::string, std::shared_ptr<const FibreTable>> cache;
    std::string key(1, char('0' + int(model)));
    key.append(reinterpret_cast<const char*>(&sp), sizeof sp);
    std::lock_guard<std::mutex> lock(mutex);
    if (auto it = cache.find(key); it != cache.end()) return it->second;
    std::shared_ptr<const FibreTable> t;
    switch (model) {
        case ShadingModel::KajiyaKay:
            t = std::make_shared<FibreTable>(FibreTable::diffuse(sp.diffuse, kDiffuseFibreSpread));
            break;
        case ShadingModel::Marschner: {
            const MarschnerParams mp = marschner_params(sp);
            t = std::make_shared<FibreTable>(
                FibreTable::integrate([mp](P3 T, P3 L, P3 V, float h, Rgb c) { return marschner(T, L, V, h, c, mp); }));
            break;
        }
        case ShadingModel::Chiang: {
            t = std::make_shared<FibreTable>(FibreTable::integrate([sp](P3 T, P3 L, P3 V, float h, Rgb c) {
                // One model per colour and offset, kept while the integration runs over V.
                thread_local Rgb last_c{-1, -1, -1};
                thread_local float last_h = 2.0f;
                thread_local ShadingParams last_sp;
                thread_local ChiangHair hair(ChiangParams{}, 0.0f);
                if (!(c == last_c) || h != last_h || !(sp == last_sp)) {
                    hair = ChiangHair(chiang_params(sp, c), h);
                    last_c = c;
                    last_h = h;
                    last_sp = sp;
                }
                return hair.shade(T, L, V);
            }));
            break;
        }
    }
    cache.emplace(key, t);
    return t;
}

P3 uniform_sphere(float u1, float u2) {
    const float z = 1.0f - 2.0f * u1, r = std::sqrt(std::max(0.0f, 1.0f - z * z)), phi = 6.28318531f * u2;
    return {r * std::cos(phi), r * std::sin(phi), z};
}

P3 cosine_hemisphere(P3 n, float u1, float u2) {
    const P3 a = std::fabs(n.x) < 0.9f ? P3{1, 0, 0} : P3{0, 1, 0};
    const P3 t = normalize(cross(n, a)), b = cross(n, t);
    const float r = std::sqrt(u1), phi = 6.28318531f * u2;
    return t * (r * std::cos(phi)) + b * (r * std::sin(phi)) + n * std::sqrt(std::max(0.0f, 1.0f - u1));
}

Rgb diffuse_fibre(const HairHit& hit, P3 L, const ShadingParams& sp) {
    const float st = dot(hit.T, L);
    return hit.colour * (std::clamp(sp.diffuse, 0.0f, 1.0f) * std::sqrt(std::max(0.0f, 1.0f - st * st)) * 0.101321184f);
}

void sample_fibre(ShadingModel m, const ShadingParams& sp, const FibreTable* t, const HairHit& hit, P3 wo, Rng& rng, P3* wi, Rgb* k) {
    const float u0 = rng.uniform(), u1 = rng.uniform(), u2 = rng.uniform(), u3 = rng.uniform();
    if (m == ShadingModel::Chiang) {
        const ChiangHair hair(chiang_params(sp, hit.colour), hit.h);
        const HairFrame fr = HairFrame::from(hit.T, wo);
        const ChiangHair::Sample smp = hair.sample(fr.to_local(wo), u0, u1, u2, u3);
        *wi = fr.to_world(smp.wi);
        *k = smp.weight;
        return;
    }
    const float four_pi = 12.5663706f;
    if (m == ShadingModel::Marschner) {
        const MarschnerParams mp = marschner_params(sp);
        // One-sample mixture of the uniform sphere (defensive) and Chiang's importance sampling
        // with lobes of Marschner's widths and shift: its narrow R, TT and TRT lobes would make
        // uniform sampling alone very noisy (glints carried by rare directions).
        ChiangParams cp;
        cp.beta_m = chiang_beta_m_for_width(mp.beta_r_deg * 0.0174532925f);
        cp.beta_n = mp.colour_beta_n;
        cp.alpha_deg = -mp.alpha_r_deg;
        cp.sigma_a = chiang_sigma_a_from_colour(hit.colour, mp.colour_beta_n);
        const ChiangHair proposal(cp, hit.h);
        const HairFrame fr = HairFrame::from(hit.T, wo);
        const P3 lo = fr.to_local(wo);
        if (u0 < 0.5f) {
            *wi = uniform_sphere(u1, u2);
        } else {
            const ChiangHair::Sample smp = proposal.sample(lo, 2.0f * u0 - 1.0f, u1, u2, u3);
            *wi = smp.pdf > 0 ? fr.to_world(smp.wi) : uniform_sphere(u1, u2);
        }
        const float pdf = 0.5f / four_pi + 0.5f * proposal.pdf(lo, fr.to_local(*wi));
        const Rgb f = marschner(hit.T, *wi, wo, hit.h, hit.colour, mp);
        const float s = dot(hit.T, wo), w = 1.0f / pdf;
        *k = {f.r * w * (t ? t->at(s, hit.colour.r).energy_scale : 1.0f),
              f.g * w * (t ? t->at(s, hit.colour.g).energy_scale : 1.0f),
              f.b * w * (t ? t->at(s, hit.colour.b).energy_scale : 1.0f)};
        return;
    }
    *wi = uniform_sphere(u0, u1);
    *k = diffuse_fibre(hit, *wi, sp) * four_pi;
}

}  // namespace pelt::rendering
