// Frame: what one render is asked for, validated: its inputs, the picture's size, the pixel
// lattice, and the region rendered (the one asked, widened by what matching the plate blurs in).
// Every stage of a render reads it; none changes it.
#pragma once

#include "pelt/groom.hpp"
#include "pelt/image.hpp"
#include "pelt/lighting.hpp"
#include "pelt/render.hpp"

namespace pelt::rendering {

struct Frame {
    // Checks the inputs and options (UsageError naming the problem).
    Frame(const Image& photo, const Image& depth, const Groom& groom, const LightRig& rig, const RenderOptions& opt);

    const Image& photo;
    const Image& depth;
    const Groom& groom;
    const LightRig& rig;
    const RenderOptions& opt;
    int width = 0, height = 0;
    int step = 1;           // the lattice: every step-th pixel in x and y (the calibration's passes)
    bool plate = false;     // matching the plate (on the full lattice only)
    PixelRegion asked;      // the pixels asked for
    PixelRegion region;     // those rendered: asked, and the plate's blur margin around it
    bool whole = false;     // region is the whole picture

    // A layer's holdout (a hair there is hidden where it is > 0), or null.
    const Image* holdout(std::size_t layer) const {
        const Image* ho = layer < opt.layer_holdout.size() ? opt.layer_holdout[layer] : nullptr;
        return ho && !ho->empty() ? ho : nullptr;
    }
    bool any_holdout() const { return any_holdout_; }

private:
    bool any_holdout_ = false;
};

}  // namespace pelt::rendering
