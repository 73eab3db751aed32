// FibreShadows: what each light's shadow walk finds at the hairs' segment ends, traced once per
// end point when first looked up and interpolated along the fibre.
#pragma once

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <vector>

#include "pelt/fibre_scattering.hpp"
#include "pelt/lighting.hpp"
#include "render/ray_scene.hpp"
#include "render/shadow_walks.hpp"

namespace pelt::rendering {

// Per-fibre light visibility: at every end point of the hairs' segments, what the walk toward
// each light finds (Occlusion), traced once, when a segment there is first looked up (and kept
// with the scene for the calibration's passes, whose lights only change brightness). A hit anywhere on the segment
// interpolates it along the fibre, so every sample shades every light with no shadow ray of its
// own: the self-shadowing is smooth along each strand, as the fibre's own optical depth is, and
// the samples of a pixel no longer disagree about which light they saw. This is the per-vertex
// form of the deep shadow maps film renderers give hair (Lokovic and Veach, "Deep shadow maps",
// SIGGRAPH 2000), sampled where the fibres are instead of on a light-space grid. Stored in 8
// bits each (direct light in 1/255, fibres in 1/254 of kMaxFibresCounted, 255 = the body blocks
// it). Deterministic: each value is a pure function of its point and light.
class FibreShadows {
public:
    FibreShadows(const RayScene& rs, const std::vector<Light>& lights, bool counting)
        : rs_(rs), lights_(lights.size()), counting_(counting), shadow_opacity_(rs.shadow_opacity),
          data_((rs.index.size() + hairs_of(rs)) * lights.size() * 2, 0), state_(rs.index.size() + hairs_of(rs)) {
        for (const Light& l : lights) directions_.push_back(l.direction);
    }

    // Whether it holds these lights' directions, for this kind of walk.
    bool matches(const std::vector<Light>& lights, bool counting, float shadow_opacity) const {
        if (lights.size() != lights_ || counting != counting_ || shadow_opacity != shadow_opacity_) return false;
        for (std::size_t l = 0; l < lights_; ++l)
            if (!(lights[l].direction == directions_[l])) return false;
        return true;
    }

    // Light l at parameter u of segment seg: linear between its ends. The walks belong to the
    // fibre's end points, not its segments: a segment's far end is the next one's near end (the
    // same control point, and a cubic evaluates to it exactly), so the two share one walk per
    // light. An end's walks are traced when a segment first looks them up (most of a dense pelt's
    // segments lie under others and are never seen): each value is a pure function of its point
    // and light, so whichever thread traces it stores the same bytes, and a thread that finds
    // another one tracing it traces its own copy of what it needs instead of waiting.
    Occlusion at(unsigned seg, float u, std::size_t l) const {
        const std::size_t end = std::size_t(seg) + rs_.seg_hair[seg];  // hair h's ends follow h earlier hairs' last ends
        const Occlusion a = end_value(seg, end, 0, l), b = end_value(seg, end + 1, 1, l);
        const float f = std::clamp(u, 0.0f, 1.0f);
        return {a.direct + (b.direct - a.direct) * f, a.fibres + (b.fibres - a.fibres) * f, a.lit + (b.lit - a.lit) * f};
    }

    std::size_t bytes() const { return data_.capacity() + state_.size(); }
    std::uint64_t traced() const { return traced_.load(); }

private:
    static std::size_t hairs_of(const RayScene& rs) { return rs.seg_hair.empty() ? 0 : std::size_t(rs.seg_hair.back()) + 1; }

    // Light l at end k (0 near, 1 far) of seg, whose slot in the table is `end`.
    Occlusion end_value(unsigned seg, std::size_t end, int k, std::size_t l) const {
        const std::uint8_t* v = &data_[end * lights_ * 2];
        if (state_[end].load(std::memory_order_acquire) != 2) {
            std::uint8_t expected = 0;
            if (state_[end].compare_exchange_strong(expected, 1, std::memory_order_acq_rel)) {
                trace(seg, k, const_cast<std::uint8_t*>(v), 0, lights_);
                state_[end].store(2, std::memory_order_release);
            } else if (expected == 1) {
                std::uint8_t local[2];
                trace(seg, k, local, l, 1);
                return decode(local);
            }
        }
        return decode(v + l * 2);
    }

    // Lights [first, first + count) at end k of seg, into out (count x 2 bytes).
    void trace(unsigned seg, int k, std::uint8_t* out, std::size_t first, std::size_t count) const;
    static Occlusion decode(const std::uint8_t* v) {
        if (v[1] == 255) return {0.0f, kMaxFibresCounted, 0.0f};
        return {float(v[0]) * (1.0f / 255.0f), float(v[1]) * (kMaxFibresCounted / 254.0f), 1.0f};
    }

    const RayScene& rs_;
    std::size_t lights_;
    bool counting_;
    float shadow_opacity_;
    std::vector<P3> directions_;
    std::vector<std::uint8_t> data_;                   // per fibre end point and light: direct, fibres
    mutable std::vector<std::atomic<std::uint8_t>> state_;  // per end point: 0 not traced, 1 tracing, 2 done
    mutable std::atomic<std::uint64_t> traced_{0};
};

}  // namespace pelt::rendering
