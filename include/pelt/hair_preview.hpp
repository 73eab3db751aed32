// A quick look at a groom without the renderer: every hair drawn as a tapered, anti-aliased line
// in its root-to-tip colour over the photo, seen from the photo's viewpoint (hairs further from
// the viewer drawn first). No lighting: for checking where hair grows and how it lies.
#pragma once

#include "pelt/groom.hpp"
#include "pelt/image.hpp"

namespace pelt {

// `photo` is linear premultiplied RGBA; the result has its size. Hairs are composited "over" it,
// alpha included, so a transparent `photo` gives the fur alone as RGBA. With `layer` >= 0 only
// the hairs of that document layer are drawn. Deterministic (hairs are drawn in a fixed order).
Image preview_groom(const Image& photo, const Groom& groom, int layer = -1);

}  // namespace pelt
