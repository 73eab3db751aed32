// Compositor: a pixel's result from its samples' sums: the fur (premultiplied), the fur's shadow
// on the photo, the undercoat, and the composite over the photo, within what a half-float EXR holds.
#pragma once

#include "pelt/render.hpp"
#include "render/frame.hpp"
#include "render/fur_maps.hpp"

namespace pelt::rendering {

class Compositor {
public:
    // `photo_shadows`: the fur's shadow on the photo as one value per pixel (PhotoShadowMap), or
    // null where it is traced per sample.
    Compositor(const Frame& frame, const Surface& surface, const Undercoat& undercoat, const Image* photo_shadows, RenderResult& res)
        : f_(frame), surface_(surface), under_(undercoat), photo_shadows_(photo_shadows), res_(res) {}

    // Pixel (x, y) from its samples' sums over n (the sample count, or the splatted weight): the
    // fur, the light it lets through, and that times the fur's shadow on the photo.
    void finish(int x, int y, Rgb fur, double trans_sum, double visible_sum, double n) const;

    // The fur's shadow on the photo at an output pixel, from the one value per pixel (1 without).
    float shadow(int x, int y) const {
        const Image* rcv = f_.opt.shadow_receivers;
        const float receives = rcv ? std::clamp(rcv->at(x, y), 0.0f, 1.0f) : 1.0f;
        return photo_shadows_ && receives > 0.0f ? 1.0f + (photo_shadows_->at(x, y) - 1.0f) * receives : 1.0f;
    }
    bool per_pixel_shadow() const { return photo_shadows_ != nullptr; }

private:
    const Frame& f_;
    const Surface& surface_;
    const Undercoat& under_;
    const Image* photo_shadows_;
    RenderResult& res_;
};

}  // namespace pelt::rendering
