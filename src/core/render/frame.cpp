// Frame's checks of a render's inputs (see frame.hpp).
#include "render/frame.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "pelt/error.hpp"
#include "render/sampling.hpp"

namespace pelt::rendering {

Frame::Frame(const Image& photo_, const Image& depth_, const Groom& groom_, const LightRig& rig_, const RenderOptions& opt_)
    : photo(photo_), depth(depth_), groom(groom_), rig(rig_), opt(opt_) {
    if (photo.channels() != 4 || depth.channels() != 1 || !photo.same_size(depth) || photo.empty())
        throw UsageError("render: the photo (RGBA) and the depth (1 channel) must have the same size");
    if (opt.samples_per_pixel < 1 || opt.samples_per_pixel > kMaxSamplesPerPixel) throw UsageError("render: samples per pixel must be in [1, 4096]");
    width = photo.width(), height = photo.height();
    const int W = width, H = height;
    asked = opt.region.empty() ? PixelRegion{0, 0, W, H} : opt.region;
    if (asked.x < 0 || asked.y < 0 || asked.width > W - asked.x || asked.height > H - asked.y)
        throw UsageError("render: the region " + std::to_string(asked.width) + "x" + std::to_string(asked.height) + "+" +
                         std::to_string(asked.x) + "+" + std::to_string(asked.y) + " does not lie inside the " + std::to_string(W) +
                         "x" + std::to_string(H) + " picture");
    if (opt.bounces < 0 || opt.bounces > 1024) throw UsageError("render: bounces must be in [0, 1024]");
    if (opt.pixel_step < 1) throw UsageError("render: the pixel step must be >= 1");
    step = opt.pixel_step;
    // Matching the plate blurs the fur: the pixels its kernel reaches around the region are
    // rendered too, then dropped.
    plate = opt.match_plate && step == 1;
    const int margin = plate ? plate_margin(opt.plate) : 0;
    region = asked;
    if (margin > 0) {
        const int x0 = std::max(0, asked.x - margin), y0 = std::max(0, asked.y - margin);
        region = PixelRegion{x0, y0, std::min(W, asked.x + asked.width + margin) - x0, std::min(H, asked.y + asked.height + margin) - y0};
    }
    whole = region.x == 0 && region.y == 0 && region.width == W && region.height == H;
    if (!opt.dual_scale.empty()) {
        if (opt.dual_scale.size() % kDualScaleBins != 0)
            throw UsageError("render: dual_scale must have " + std::to_string(kDualScaleBins) + " entries per layer");
        for (float k : opt.dual_scale)
            if (!(std::isfinite(k) && k > 0.0f)) throw UsageError("render: dual_scale entries must be finite and > 0");
    }
    for (const Image* ho : opt.layer_holdout) {
        if (ho && !ho->empty() && (ho->width() != W || ho->height() != H || ho->channels() != 1))
            throw UsageError("render: a layer's holdout must be one channel of the photo's size");
        any_holdout_ = any_holdout_ || (ho && !ho->empty());
    }
}

}  // namespace pelt::rendering
