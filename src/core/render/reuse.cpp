// RenderReuse and SceneSource (see reuse.hpp).
#include "render/reuse.hpp"

namespace pelt {

struct RenderReuse::State : rendering::KeptScene {};

RenderReuse::RenderReuse() = default;
RenderReuse::~RenderReuse() = default;
void RenderReuse::clear() { state_.reset(); }
bool RenderReuse::holds(const Groom& groom) const noexcept { return state_ && state_->groom == &groom; }

}  // namespace pelt

namespace pelt::rendering {

SceneSource::SceneSource(const Frame& f, bool wants_density) : wants_density_(wants_density) {
    const RenderOptions& opt = f.opt;
    const Groom& groom = f.groom;
    kept_ = opt.reuse ? opt.reuse->state_.get() : nullptr;
    if (kept_ && !kept_->matches(groom, f.depth, opt)) {
        opt.reuse->clear();
        kept_ = nullptr;
    }
    undercoat_ = make_undercoat(groom, f.width, f.height, opt.layer_undercoat, kept_ ? kept_->scene.get() : nullptr);
    if (!kept_) {
        // The density reads the radii as grown: before the scene widens them.
        if (wants_density) own_density_ = fur_density(groom, f.width, f.height, nullptr);
        own_ = std::make_unique<RayScene>(f.depth, groom, opt, opt.scratch_groom == &groom ? opt.scratch_groom : nullptr);
        if (opt.reuse) {
            auto st = std::make_unique<RenderReuse::State>();
            st->groom = &groom;
            st->depth = &f.depth;
            st->data = groom.points.data();
            st->points = groom.points.size();
            st->hairs = groom.size();
            st->min_width = opt.min_width;
            st->lent = opt.scratch_groom == &groom;
            st->scene = std::move(own_);
            st->density = std::move(own_density_);
            opt.reuse->state_ = std::move(st);  // empty before: cleared above, or never built
            ++opt.reuse->builds_;
            kept_ = opt.reuse->state_.get();
        }
    } else if (wants_density && kept_->density.empty()) {
        kept_->density = fur_density(groom, f.width, f.height, kept_->scene.get());  // first wanted now: from the kept radii as grown
    }
}

}  // namespace pelt::rendering
