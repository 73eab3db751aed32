// Camera: the photo's own viewpoint, rays straight down (orthographic along -z). What hair a ray
// through an image point stops at (stochastic transparency, each layer's holdout), and the hits
// the calibration's passes share (they trace the same rays: the first pass keeps them with the
// scene, the later ones look them up).
#pragma once

#include <embree3/rtcore.h>

#include <cstdint>
#include <vector>

#include "pelt/groom.hpp"
#include "random.hpp"
#include "render/frame.hpp"
#include "render/ray_scene.hpp"
#include "render/reuse.hpp"

namespace pelt::rendering {

class Camera {
public:
    Camera(const Frame& frame, const RayScene& rs, const Surface& surface) : f_(frame), rs_(rs), surface_(surface) {}

    // The hair a camera ray through (px, py) (a sample of output pixel x, y) stops at, by
    // stochastic transparency: a hair is opaque with probability equal to its opacity, else the
    // ray passes it. The expected colour and coverage are those of compositing every layer, and
    // every trace is a plain closest hit. False when the ray reaches the skin.
    bool hit(float px, float py, int x, int y, Rng& rng, std::uint64_t& nprimary, RTCRayHit& rh) const;

    // The holdout in front of a segment's layer, if any.
    const Image* holdout_of(unsigned seg) const {
        return f_.any_holdout() ? f_.holdout(f_.groom.layer[rs_.seg_hair[seg]]) : nullptr;
    }

private:
    const Frame& f_;
    const RayScene& rs_;
    const Surface& surface_;
};

// The camera hits a whole render shares with the next one of the same kept scene: read (`in`) when
// they were traced for the same seed, samples, lattice, layers, splatting and holdouts, else written
// (`out`, by the tile owning each pixel). Not with adaptive sampling: which samples a pixel takes
// follows its colours, which the next render changes.
class CameraHits {
public:
    CameraHits(const Frame& frame, KeptScene* kept, bool fibre_shadows, bool adaptive, bool splat);
    const std::vector<CameraHit>* in() const { return in_; }
    std::vector<CameraHit>* out() const { return out_; }
    // Where sample s of pixel (x, y) is kept.
    std::size_t index(int x, int y, int s) const {
        return (std::size_t(y / step_) * lattice_w_ + std::size_t(x / step_)) * std::size_t(spp_) + std::size_t(s);
    }
    // After the render: the hits written are whole.
    void finish() const {
        if (out_) kept_->camera_key = key_;
    }

private:
    KeptScene* kept_ = nullptr;
    std::vector<CameraHit>* out_ = nullptr;
    const std::vector<CameraHit>* in_ = nullptr;
    std::vector<std::uint64_t> key_;
    int step_ = 1, spp_ = 1;
    std::size_t lattice_w_ = 0;
};

}  // namespace pelt::rendering
