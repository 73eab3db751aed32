// FibreRadiance's shading of a segment (see fibre_radiance.hpp).
#include "render/fibre_radiance.hpp"

#include <algorithm>

#include "render/hair_hit.hpp"

namespace pelt::rendering {

FibreRadiance::FibreRadiance(const Frame& f, const RayScene& rs, bool enabled) : f_(f), rs_(rs), enabled_(enabled) {
    if (!enabled) return;
    radiance_.assign(rs.index.size() * 9, 0.0f);
    state_ = std::vector<std::atomic<std::uint8_t>>(rs.index.size());
}

void FibreRadiance::shade(Lighting& lighting, unsigned seg, float* out) const {
    const P3 V{0, 0, 1};
    Rng rng(0);  // unused: every shadow is looked up
    std::uint64_t none = 0;
    for (int k = 0; k < 3; ++k) {
        const HairHit hit = hair_point(rs_, f_.groom, seg, 0.5f * float(k), 0.0f);
        Rgb c = lighting.direct(hit, V, 0.5f, rng, none);
        c = c + (f_.opt.scattering == Scattering::Dual ? lighting.dual_ambient(hit) : hit.colour * f_.rig.ambient);
        out[3 * k] = c.r, out[3 * k + 1] = c.g, out[3 * k + 2] = c.b;
    }
}

Rgb FibreRadiance::at(Lighting& lighting, const RTCRayHit& rh) {
    const unsigned seg = rh.hit.primID;
    float* stored = &radiance_[std::size_t(seg) * 9];
    float local[9];
    const float* r = stored;
    if (state_[seg].load(std::memory_order_acquire) != 2) {
        std::uint8_t expected = 0;
        if (state_[seg].compare_exchange_strong(expected, 1, std::memory_order_acq_rel)) {
            shade(lighting, seg, stored);
            state_[seg].store(2, std::memory_order_release);
        } else if (expected == 1) {
            shade(lighting, seg, local);
            r = local;
        }
    }
    const float t = std::clamp(rh.hit.u, 0.0f, 1.0f) * 2.0f;
    const int k = std::min(1, int(t));
    const float fr = t - float(k);
    const float* a = r + std::size_t(k) * 3;
    return Rgb{a[0] + (a[3] - a[0]) * fr, a[1] + (a[4] - a[1]) * fr, a[2] + (a[5] - a[2]) * fr};
}

}  // namespace pelt::rendering
