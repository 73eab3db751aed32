// FibreShadows' walks (see fibre_shadows.hpp).
#include "render/fibre_shadows.hpp"

namespace pelt::rendering {

void FibreShadows::trace(unsigned seg, int k, std::uint8_t* out, std::size_t first, std::size_t count) const {
    const HairPoint& q = rs_.vertex(rs_.index[seg] + std::uint32_t(3 * k));
    const P3 o{q.x, q.y, q.z};
    for (std::size_t i = 0; i < count; ++i) {
        const Occlusion oc = trace_occlusion(rs_, o, directions_[first + i], counting_, 0.3f);
        std::uint8_t* v = out + i * 2;
        v[0] = std::uint8_t(std::lround(std::clamp(oc.direct, 0.0f, 1.0f) * 255.0f));
        v[1] = oc.lit <= 0.0f ? 255 : std::uint8_t(std::lround(std::clamp(oc.fibres / kMaxFibresCounted, 0.0f, 1.0f) * 254.0f));
    }
    traced_.fetch_add(count, std::memory_order_relaxed);
}

}  // namespace pelt::rendering
