// The shadow walks (see shadow_walks.hpp): Embree filter callbacks that decide, per hair met,
// whether the ray goes on.
#include "render/shadow_walks.hpp"

#include <algorithm>
#include <cmath>
#include <iterator>
#include <limits>

#include "pelt/fibre_scattering.hpp"
#include "random.hpp"
#include "render/basics.hpp"

namespace pelt::rendering {

// Dual scattering's forward albedo a_f of the hairs between a light and the photo under them: a
// mid-brown fibre's (Chiang, colour 0.3; Kajiya-Kay's diffuse fibre of colour 0.6 alike), grey so
// the fur's shadow keeps the photo's hue.
constexpr float kPhotoForwardAlbedo = 0.3f;

namespace {

// Shadow rays through semi-transparent hair, by stochastic transparency: each hair the ray meets
// blocks it with probability equal to its (shadow) opacity, decided by a hash of the ray's seed and
// the segment, so the same segment met twice decides the same way and the outcome does not depend
// on the traversal order. The expected visibility is the transmittance product prod (1 - opacity),
// and the ray stops at the first hair that blocks it. Opaque geometry (the surface) stops it too.
struct ShadowContext {
    RTCIntersectContext ctx;  // first: Embree hands this pointer back to the filter
    const RayScene* scene;
    std::uint64_t seed;
};

void shadow_filter(const RTCFilterFunctionNArguments* args) {
    if (!args->valid[0]) return;
    auto* sc = reinterpret_cast<ShadowContext*>(args->context);
    if (RTCHitN_geomID(args->hit, args->N, 0) != sc->scene->hair_geom) return;  // the surface: opaque, stop
    const unsigned seg = RTCHitN_primID(args->hit, args->N, 0);
    const float a = sc->scene->shadow_opacity * sc->scene->opacity_at(seg, RTCHitN_u(args->hit, args->N, 0));
    const float u = float(mix64(sc->seed ^ (std::uint64_t(seg) * 0x9e3779b97f4a7c15ull)) >> 40) * (1.0f / 16777216.0f);
    if (u < a) return;  // this hair blocks the ray
    args->valid[0] = 0;  // it lets the ray through: keep going
}

// Shadow rays with the transmittance itself instead of a 0/1 sample of it: every distinct hair
// segment the ray meets adds its optical depth -ln(1 - opacity) to a fixed-point sum (integer
// addition, so the result does not depend on the order Embree reports hits in), and the ray goes
// on. Once the sum passes kOpaqueDepth (transmittance below 1/64) the ray stops and counts as
// blocked; since the sum only grows, whether it passes is order-independent too. The surface
// blocks at once. Noise-free fur self-shadowing at the cost of traversing the hairs in the way.
constexpr std::uint32_t kOpaqueDepth = std::uint32_t(4.1588830833596715 / kDepthUnit);  // ln 64

//
// Counting (dual and path scattering): the ray also sums the opacities of the hairs it meets (the
// expected number of fibres the light crosses, for forward scattering) and goes on past the point
// where its transmittance is negligible, until it has counted kMaxFibresCounted fibres (then it
// stops, saturated) or meets the surface. Both sums are order-independent.
// One smooth walk's sums and how it ended.
struct SmoothWalkState {
    std::uint32_t depth = 0;  // optical depth, in kDepthUnit
    std::uint32_t fibres = 0; // sum of opacities, in kDepthUnit
    bool blocked = false;     // by the surface, or (not counting) by hair
    bool saturated = false;   // counting: kMaxFibresCounted reached
    bool dark = false;        // counting: past dark_depth and dark_fibres
    int nseen = 0;
    unsigned seen[48];
};
// What a smooth walk's filter reads: the walk's settings and its state.
struct SmoothShadowContext {
    RTCIntersectContext ctx;  // first: Embree hands this pointer back to the filter
    const RayScene* scene = nullptr;
    bool count = false;
    // Counting, with `dark_depth` > 0: the walk also ends (dark) once the optical depth has passed
    // dark_depth and the fibres dark_fibres, where the caller's light share can no longer be told
    // from none. Both sums only grow, so whether a walk ends dark does not depend on the order of
    // its hits either.
    std::uint32_t dark_depth = 0, dark_fibres = 0;
    // Hairs whose hit lies where this is at least 0.5 (the photo's own outline of the animal) are
    // not in the way: the photo already shows what its animal's own fur shadows. Null: all are.
    const Image* outline = nullptr;
    SmoothWalkState* walk = nullptr;
};
constexpr std::uint32_t kFibreCap = std::uint32_t(kMaxFibresCounted / kDepthUnit);

// Hit i of a filter call, on walk w: whether the walk ends there (the hit is accepted).
bool smooth_step(const SmoothShadowContext& sc, SmoothWalkState& w, const RTCFilterFunctionNArguments* args, unsigned i) {
    const unsigned N = args->N;
    if (RTCHitN_geomID(args->hit, N, i) != sc.scene->hair_geom) {  // the surface: opaque, stop
        w.blocked = true;
        return true;
    }
    const unsigned seg = RTCHitN_primID(args->hit, N, i);
    if (const Image* m = sc.outline) {
        const float t = RTCRayN_tfar(args->ray, N, i);
        const float hx = RTCRayN_org_x(args->ray, N, i) + t * RTCRayN_dir_x(args->ray, N, i);
        const float hy = RTCRayN_org_y(args->ray, N, i) + t * RTCRayN_dir_y(args->ray, N, i);
        const int ix = std::clamp(int(std::floor(hx)), 0, m->width() - 1), iy = std::clamp(int(std::floor(hy)), 0, m->height() - 1);
        if (m->at(ix, iy) >= 0.5f) return false;  // over the photo's own animal: its shadow is in the photo already
    }
    for (int k = 0; k < w.nseen; ++k)
        if (w.seen[k] == seg) return false;  // met before (a curved ribbon crossed twice): counted once
    if (w.nseen < int(std::size(w.seen))) w.seen[w.nseen++] = seg;
    const float full = sc.scene->opacity_at(seg, RTCHitN_u(args->hit, N, i));
    const float a = std::min(0.999f, sc.scene->shadow_opacity * full);
    w.depth += std::uint32_t(-std::log1p(-a) * float(1.0 / kDepthUnit) + 0.5f);
    if (sc.count) {
        w.fibres += std::uint32_t(double(full) / kDepthUnit + 0.5);
        if (w.fibres >= kFibreCap) {
            w.saturated = true;
            return true;
        }
        if (sc.dark_depth > 0 && w.depth >= sc.dark_depth && w.fibres >= sc.dark_fibres) {
            w.dark = true;
            return true;
        }
        return false;
    }
    if (w.depth >= kOpaqueDepth) {
        w.blocked = true;
        return true;
    }
    return false;
}

void smooth_shadow_filter(const RTCFilterFunctionNArguments* args) {
    auto* sc = reinterpret_cast<SmoothShadowContext*>(args->context);
    for (unsigned i = 0; i < args->N; ++i) {
        if (!args->valid[i]) continue;
        if (!smooth_step(*sc, *sc->walk, args, i)) args->valid[i] = 0;  // goes on
    }
}

// The context of a smooth walk (smooth_shadow_filter) whose state is `walk`.
SmoothShadowContext smooth_context(const RayScene& rs, bool count, const Image* outline, std::uint32_t dark_depth,
                                   std::uint32_t dark_fibres, SmoothWalkState* walk) {
    SmoothShadowContext sc;
    rtcInitIntersectContext(&sc.ctx);
    sc.ctx.filter = smooth_shadow_filter;
    sc.scene = &rs;
    sc.count = count;
    sc.outline = outline;
    sc.dark_depth = dark_depth;
    sc.dark_fibres = dark_fibres;
    sc.walk = walk;
    return sc;
}
// The smooth walk from `o` toward `d`, counting the fibres with `count`.
SmoothWalkState smooth_walk(const RayScene& rs, P3 o, P3 d, unsigned mask, float tnear, bool count,
                            const Image* outline = nullptr, std::uint32_t dark_depth = 0, std::uint32_t dark_fibres = 0) {
    SmoothWalkState w;
    SmoothShadowContext sc = smooth_context(rs, count, outline, dark_depth, dark_fibres, &w);
    RTCRay ray = make_ray(o, d, tnear, std::numeric_limits<float>::infinity(), mask);
    rtcOccluded1(rs.scene(), &sc.ctx, &ray);
    return w;
}

ShadowWalk walk_of(const SmoothWalkState& sc) {
    ShadowWalk w;
    w.fibres = float(double(std::min(sc.fibres, kFibreCap)) * kDepthUnit);
    w.opaque = sc.blocked;
    w.direct = sc.blocked ? 0.0f : float(std::exp(-double(sc.depth) * kDepthUnit));
    return w;
}

}  // namespace

ShadowWalk shadow_walk(const RayScene& rs, P3 o, P3 d, unsigned mask, float tnear, const Image* outline) {
    return walk_of(smooth_walk(rs, o, d, mask, tnear, true, outline));
}

// Transmittance from `o` toward `d` through the geometry in `mask`: smooth (smooth_shadow_filter),
// or with `stochastic` a 0/1 visibility whose expectation is the transmittance (shadow_filter).
float transmittance(const RayScene& rs, P3 o, P3 d, unsigned mask, float tnear, std::uint64_t seed, bool stochastic,
                    const Image* outline) {
    if (!stochastic) {
        // Not counting, the walk stops (blocked) at the surface or once the hairs are opaque.
        const SmoothWalkState w = smooth_walk(rs, o, d, mask, tnear, false, outline);
        return w.blocked ? 0.0f : float(std::exp(-double(w.depth) * kDepthUnit));
    }
    ShadowContext sc;
    rtcInitIntersectContext(&sc.ctx);
    sc.ctx.filter = shadow_filter;
    sc.scene = &rs;
    sc.seed = seed;
    RTCRay ray = make_ray(o, d, tnear, std::numeric_limits<float>::infinity(), mask);
    rtcOccluded1(rs.scene(), &sc.ctx, &ray);
    return ray.tfar == -std::numeric_limits<float>::infinity() ? 0.0f : 1.0f;
}

// Shadow walk or smooth transmittance (single scattering) from `o` toward a light.
Occlusion trace_occlusion(const RayScene& rs, P3 o, P3 d, bool counting, float tnear) {
    if (!counting) {
        const float tr = transmittance(rs, o, d, kHairMask | kSurfaceMask, tnear, 0, false);
        return {tr, 0.0f, 1.0f};
    }
    const ShadowWalk w = shadow_walk(rs, o, d, kHairMask | kSurfaceMask, tnear);
    return {w.opaque ? 0.0f : w.direct, w.fibres, w.opaque ? 0.0f : 1.0f};
}

constexpr std::uint32_t kPhotoDarkDepth = std::uint32_t(7.6246189861593985 / kDepthUnit);  // ln 2048
constexpr std::uint32_t kPhotoDarkFibres = std::uint32_t(6.05 / kDepthUnit);
float photo_light_share(const RayScene& rs, P3 o, P3 d, bool counting, std::uint64_t seed, bool stochastic,
                        const Image* outline) {
    if (!counting) return transmittance(rs, o, d, kHairMask, 0.0f, seed, stochastic, outline);
    const SmoothWalkState walk = smooth_walk(rs, o, d, kHairMask, 0.0f, true, outline, kPhotoDarkDepth, kPhotoDarkFibres);
    if (walk.dark) return 0.0f;
    const ShadowWalk w = walk_of(walk);
    return w.direct + (1.0f - w.direct) * kForwardDensity * std::pow(kPhotoForwardAlbedo, w.fibres);
}

}  // namespace pelt::rendering
