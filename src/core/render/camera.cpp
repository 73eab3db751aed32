// The camera's rays and the kept hits (see camera.hpp).
#include "render/camera.hpp"

#include <algorithm>

#include "render/basics.hpp"

namespace pelt::rendering {

bool Camera::hit(float px, float py, int x, int y, Rng& rng, std::uint64_t& nprimary, RTCRayHit& rh) const {
    const float ground = surface_.height_at(px, py);
    float tnear = 0.0f;
    for (int layer = 0; layer < f_.opt.max_layers; ++layer) {
        rh = down_ray(px, py, rs_.top(), tnear, rs_.top() - ground + 0.05f);  // not below the skin
        RTCIntersectContext ctx;
        rtcInitIntersectContext(&ctx);
        ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;  // parallel rays of a tile
        rtcIntersect1(rs_.scene(), &ctx, &rh);
        ++nprimary;
        if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return false;
        tnear = rh.ray.tfar + 1e-3f;
        float alpha = rs_.opacity_at(rh.hit.primID, rh.hit.u);
        // Per output pixel, as the receivers: a pixel the holdout covers is the photo (its own
        // soft edge blends), not fur a filter sample brought in from beside it.
        if (const Image* ho = holdout_of(rh.hit.primID)) alpha *= 1.0f - std::clamp(ho->at(x, y), 0.0f, 1.0f);
        if (alpha < 1.0f && rng.uniform() >= alpha) continue;  // passes this hair
        return true;
    }
    return false;
}

CameraHits::CameraHits(const Frame& f, KeptScene* kept, bool fibre_shadows, bool adaptive, bool splat)
    : kept_(kept), step_(f.step), spp_(f.opt.samples_per_pixel), lattice_w_(std::size_t((f.width - 1) / f.step + 1)) {
    // With per-fibre shadows nothing after a sample's camera ray draws on its random numbers.
    if (!(fibre_shadows && kept && f.whole && !adaptive)) return;
    const RenderOptions& opt = f.opt;
    const std::size_t lattice_h = std::size_t((f.height - 1) / f.step + 1);
    key_ = {opt.seed, std::uint64_t(spp_), std::uint64_t(step_), std::uint64_t(opt.max_layers), std::uint64_t(splat)};
    for (const Image* ho : opt.layer_holdout) key_.push_back(ho && !ho->empty() ? image_hash(*ho, 0x686f6c64ull) : 0);
    if (kept->camera_key == key_) {
        in_ = &kept->camera_hits;
    } else {
        kept->camera_key.clear();
        kept->camera_hits.assign(lattice_w_ * lattice_h * std::size_t(spp_), CameraHit{});
        out_ = &kept->camera_hits;
    }
}

}  // namespace pelt::rendering
