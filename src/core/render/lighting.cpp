// Lighting's shading of a hair point (see lighting.hpp).
#include "render/lighting.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "pelt/shading.hpp"
#include "render/shadow_walks.hpp"

namespace pelt::rendering {

const ShadingParams& Lighting::params(std::uint16_t layer) const {
    return layer_shading(opt_, layer);
}

const FibreTable* Lighting::table(std::uint16_t layer) const {
    if (tables_.empty()) return nullptr;
    return tables_[std::min<std::size_t>(layer, tables_.size() - 1)].get();
}

Rgb Lighting::direct(const HairHit& hit, P3 V, float ul, Rng& rng, std::uint64_t& nshadow, bool bounced) {
    const std::vector<Light>& lights = rig_.lights;
    if (lights.empty()) return {0, 0, 0};
    dual_part_ = {0, 0, 0};
    const bool dual = mode_ == Scattering::Dual;
    if (dual && opt_.shadows) {  // the hit's forward albedo per channel, for openness()
        const FibreTable& t = *table(hit.layer);
        forward_ = {std::max(0.0f, t.at(0.0f, hit.colour.r).a_f), std::max(0.0f, t.at(0.0f, hit.colour.g).a_f),
                    std::max(0.0f, t.at(0.0f, hit.colour.b).a_f)};
    }
    if (!opt_.shadows || opt_.all_lights || shadows_) {
        // The ambient's openness (dual) is the lights' openness weighted by their brightness.
        if (dual && opt_.shadows)
            for (const Light& li : lights) open_weight_ += luminance(li.colour);
        Rgb sum{0, 0, 0};
        for (std::size_t l = 0; l < lights.size(); ++l) sum = sum + light(hit, V, l, rng, nshadow, bounced);
        return sum + scaled_dual(hit);
    }
    // Unshadowed: each light's single scattering and (dual) its local multiple scattering.
    Rgb single{0, 0, 0}, local{0, 0, 0};
    float total = 0;
    for (std::size_t l = 0; l < lights.size(); ++l) {
        const Light& li = lights[l];
        f_[l] = response(hit, V, li.direction, bounced) * li.colour;
        d_[l] = dual ? dual_scattering(*table(hit.layer), hit.T, li.direction, V, hit.colour, 0.0f, 1.0f) * li.colour : Rgb{0, 0, 0};
        single = single + f_[l];
        local = local + d_[l];
        lw_[l] = luminance(f_[l]) + luminance(d_[l]);
        total += lw_[l];
    }
    if (!(total > 0)) return {0, 0, 0};
    const std::size_t l = pick_light(lw_.data(), lights.size(), total, ul);
    const Occlusion o = occlusion(hit, l, rng, nshadow);
    if (dual) {
        // The ambient's openness: the picked light's (weighted as it was picked).
        open_weight_ += 1.0f;
        open_ = open_ + openness(o);
    }
    if (!(o.lit > 0.0f)) return {0, 0, 0};
    if (dual) {
        const Rgb shadowed = dual_scattering(*table(hit.layer), hit.T, lights[l].direction, V, hit.colour, o.fibres, o.direct) *
                             lights[l].colour;
        auto share = [](float s, float u) { return u > 0.0f ? std::clamp(s / u, 0.0f, 4.0f) : 0.0f; };
        dual_part_ = Rgb{local.r * share(shadowed.r, d_[l].r), local.g * share(shadowed.g, d_[l].g), local.b * share(shadowed.b, d_[l].b)} * o.lit;
    }
    return single * (o.direct * o.lit) + scaled_dual(hit);
}

Rgb Lighting::bounces(const HairHit& first, P3 V, Rng& rng, std::uint64_t& nrays, std::uint64_t& nshadow) {
    Rgb sum{0, 0, 0}, weight{1, 1, 1};
    HairHit hit = first;
    P3 wo = V, origin = first.P, n_skin{0, 0, 1};
    bool on_hair = true;
    Rgb skin{0, 0, 0};
    for (int b = 0; b < opt_.bounces; ++b) {
        P3 wi;
        Rgb k;
        if (on_hair) {
            sample_fibre(model(hit.layer), params(hit.layer), table(hit.layer), hit, wo, rng, &wi, &k);
        } else {
            wi = cosine_hemisphere(n_skin, rng.uniform(), rng.uniform());
            k = skin;  // albedo x cos / pdf of the cosine distribution
        }
        weight = weight * k;
        if (b >= 3) {  // Russian roulette: unbiased, and white fur's long paths end
            const float q = std::min(0.95f, std::max({weight.r, weight.g, weight.b}));
            if (!(q > 0) || rng.uniform() >= q) break;
            weight = weight * (1.0f / q);
        }
        if (!(std::max({weight.r, weight.g, weight.b}) > 0)) break;
        // The next vertex: the closest hair the ray does not pass (stochastic transparency) or the skin.
        float tnear = on_hair ? 0.3f : 0.01f;
        RTCRayHit rh;
        bool found = false;
        for (int layer = 0; layer < opt_.max_layers; ++layer) {
            rh.ray = make_ray(origin, wi, tnear, std::numeric_limits<float>::infinity(), kHairMask | kSurfaceMask);
            rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
            rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
            RTCIntersectContext ctx;
            rtcInitIntersectContext(&ctx);
            rtcIntersect1(rs_.scene(), &ctx, &rh);
            ++nrays;
            if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) break;
            if (rh.hit.geomID == rs_.hair_geom) {
                const float alpha = rs_.opacity_at(rh.hit.primID, rh.hit.u);
                if (alpha < 1.0f && rng.uniform() >= alpha) {
                    tnear = rh.ray.tfar + 1e-3f;
                    continue;
                }
            }
            found = true;
            break;
        }
        if (!found) {
            sum = sum + weight * rig_.ambient;  // left the scene: the environment
            break;
        }
        wo = wi * -1.0f;
        if (rh.hit.geomID == rs_.hair_geom) {
            hit = hair_hit(rs_, g_, rh);
            origin = hit.P;
            on_hair = true;
            sum = sum + weight * direct(hit, wo, rng.uniform(), rng, nshadow, true);
            continue;
        }
        // The skin: a diffuse reflector of the surface albedo, lit by the lights through the hair.
        if (!opt_.surface_albedo) break;
        const P3 p = origin + wi * rh.ray.tfar;
        const int ix = std::clamp(int(p.x), 0, surface_.width() - 1), iy = std::clamp(int(p.y), 0, surface_.height() - 1);
        const Image& alb = *opt_.surface_albedo;
        const float* a = alb.pixel(std::min(ix, alb.width() - 1), std::min(iy, alb.height() - 1));
        skin = {std::clamp(a[0], 0.0f, 1.0f), std::clamp(a[1], 0.0f, 1.0f), std::clamp(a[2], 0.0f, 1.0f)};
        n_skin = surface_.vertex_normal(ix, iy);
        if (dot(n_skin, wo) < 0) break;  // seen from below: nothing to reflect
        origin = {p.x, p.y, surface_.height_at(p.x, p.y) + 0.01f};
        on_hair = false;
        sum = sum + weight * skin * skin_direct(origin, n_skin, rng, nshadow);
    }
    return sum;
}

Rgb Lighting::ambient_openness() {
    Rgb o{1, 1, 1};
    if (open_weight_ > 0) o = open_ * (1.0f / open_weight_);
    open_ = {0, 0, 0};
    open_weight_ = 0;
    return o * kAmbientSky;
}

Rgb Lighting::response(const HairHit& hit, P3 V, P3 L, bool bounced) const {
    const ShadingModel m = model(hit.layer);
    if (bounced && m == ShadingModel::KajiyaKay) return diffuse_fibre(hit, L, params(hit.layer)) * banks_factor(dot(hit.N, L), 0.1f);
    return shade(m, params(hit.layer), hit.T, L, V, hit.N, hit.h, hit.colour, hit.sheen);
}

Occlusion Lighting::occlusion(const HairHit& hit, std::size_t l, Rng& rng, std::uint64_t& nshadow) const {
    if (shadows_) return shadows_->at(hit.seg, hit.u, l);
    ++nshadow;
    const P3 d = rig_.lights[l].direction;
    if (mode_ == Scattering::Single && opt_.stochastic_shadows)
        return {transmittance(rs_, hit.P, d, kHairMask | kSurfaceMask, 0.3f, rng.s, true), 0.0f, 1.0f};
    return trace_occlusion(rs_, hit.P, d, mode_ != Scattering::Single, 0.3f);
}

Rgb Lighting::openness(const Occlusion& o) const {
    auto vis = [&](float a_f) { return o.direct + (1.0f - o.direct) * kForwardDensity * std::pow(a_f, o.fibres); };
    return Rgb{vis(forward_.r), vis(forward_.g), vis(forward_.b)} * o.lit;
}

Rgb Lighting::light(const HairHit& hit, P3 V, std::size_t l, Rng& rng, std::uint64_t& nshadow, bool bounced) {
    const Light& li = rig_.lights[l];
    const Rgb f = response(hit, V, li.direction, bounced);
    const bool dual = mode_ == Scattering::Dual;
    if (!opt_.shadows) {
        if (dual) dual_part_ = dual_part_ + dual_scattering(*table(hit.layer), hit.T, li.direction, V, hit.colour, 0.0f, 1.0f) * li.colour;
        return f * li.colour;
    }
    if (mode_ == Scattering::Single && luminance(f) <= 0.0f) return {0, 0, 0};
    const Occlusion o = occlusion(hit, l, rng, nshadow);
    if (dual) open_ = open_ + openness(o) * luminance(li.colour);
    if (!(o.lit > 0.0f)) return {0, 0, 0};
    if (dual)
        dual_part_ = dual_part_ + dual_scattering(*table(hit.layer), hit.T, li.direction, V, hit.colour, o.fibres, o.direct) * (li.colour * o.lit);
    return f * (o.direct * o.lit) * li.colour;
}

Rgb Lighting::scaled_dual(const HairHit& hit) {
    scale_ = 1.0f;
    if (dual_scale_ && !dual_scale_->empty() && density_) {
        const std::size_t layers = dual_scale_->size() / kDualBins;
        const float* k = dual_scale_->data() + std::min<std::size_t>(hit.layer, layers - 1) * kDualBins;
        const DualBin b = density_bin(*density_, hit.P.x, hit.P.y);
        scale_ = k[b.lo] + (k[b.lo + 1] - k[b.lo]) * b.t;
    }
    return dual_part_ * scale_;
}

Rgb Lighting::skin_direct(P3 p, P3 n, Rng& rng, std::uint64_t& nshadow) {
    const std::vector<Light>& lights = rig_.lights;
    float total = 0;
    for (std::size_t l = 0; l < lights.size(); ++l) {
        lw_[l] = luminance(lights[l].colour) * std::max(0.0f, dot(n, lights[l].direction));
        total += lw_[l];
    }
    if (!(total > 0)) return {0, 0, 0};
    const std::size_t l = pick_light(lw_.data(), lights.size(), total, rng.uniform());
    const ShadowWalk w = shadow_walk(rs_, p, lights[l].direction, kHairMask | kSurfaceMask, 0.0f);
    ++nshadow;
    if (w.opaque) return {0, 0, 0};
    return lights[l].colour * (w.direct * std::max(0.0f, dot(n, lights[l].direction)) * 0.318309886f * total / lw_[l]);
}

}  // namespace pelt::rendering
