// What a render keeps for the next one of the same groom (RenderOptions::reuse: the colour
// calibration's passes, the app's renders), and SceneSource, which finds it or builds it: the
// Embree scene, the fur density, the per-fibre shadows, the photo's shadow map and the camera's
// hits, each with what it was made for.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "pelt/image.hpp"
#include "pelt/render.hpp"
#include "render/fibre_shadows.hpp"
#include "render/frame.hpp"
#include "render/fur_maps.hpp"
#include "render/ray_scene.hpp"

namespace pelt::rendering {

// What a camera sample found (Camera::hit): the segment, where along it and across.
struct CameraHit {
    unsigned prim = 0;
    float u = 0, v = 0;
    bool seen = false;
};

// The scene built from a groom and depth at a minimum width, the fur's density from the radii as
// grown, and what the last render made over them.
struct KeptScene {
    const Groom* groom = nullptr;
    const Image* depth = nullptr;
    const HairPoint* data = nullptr;  // the points' buffer, which Embree reads
    std::size_t points = 0, hairs = 0;
    float min_width = 0;
    bool lent = false;
    std::unique_ptr<RayScene> scene;
    Image density;
    std::unique_ptr<FibreShadows> shadows;  // of the last render's lights
    Image photo_shadow;                     // the last whole render's, and what it was made for
    std::vector<float> photo_shadow_key;
    std::uint64_t photo_shadow_receivers = 0;  // image_hash of the receivers it was made for
    // The last whole render's camera hits per lattice pixel and sample, and what they were traced
    // for (samples, seed, lattice, holdouts): the calibration's passes trace the same rays.
    std::vector<CameraHit> camera_hits;
    std::vector<std::uint64_t> camera_key;
    bool matches(const Groom& g, const Image& d, const RenderOptions& opt) const {
        return groom == &g && depth == &d && data == g.points.data() && points == g.points.size() && hairs == g.size() &&
               min_width == opt.min_width && lent == (opt.scratch_groom == &g);
    }
};

// A render's scene: the one kept from an earlier render of this groom, or a new one (kept for
// the next where RenderOptions::reuse asks); another groom's is dropped first (its lent radii put
// back) before anything reads this one's. What reads the hairs' radii as grown (the undercoat,
// the density) is made before a new scene, which may widen them in place.
class SceneSource {
public:
    SceneSource(const Frame& frame, bool wants_density);
    RayScene& scene() const { return kept_ ? *kept_->scene : *own_; }
    KeptScene* kept() const { return kept_; }  // null: nothing is kept
    const Image& density() const { return !wants_density_ ? none_ : kept_ ? kept_->density : own_density_; }
    const Undercoat& undercoat() const { return undercoat_; }

private:
    KeptScene* kept_ = nullptr;
    std::unique_ptr<RayScene> own_;
    Image own_density_, none_;
    bool wants_density_ = false;
    Undercoat undercoat_;
};

}  // namespace pelt::rendering
