// A quick look at a groom without the renderer: every hair drawn as a tapered, anti-aliased line
// in its root-to-tip colour over the photo, seen from the photo's viewpoint (hairs further from
// the viewer drawn first). No lighting: for checking where hair grows and how it lies.
#pragma once

#include "pelt/groom.hpp"
#include "pelt/image.hpp"

namespace pelt {

// `photo` is linear RGBA; the result has its size. Deterministic (hairs are drawn in a fixed order).
Image preview_groom(const Image& photo, const Groom& groom);

}  // namespace pelt
