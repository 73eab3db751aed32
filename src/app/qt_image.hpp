// pelt::Image (linear light, premultiplied alpha, float) to QImage (sRGB, straight alpha, 8-bit)
// for display. Kept apart from the widgets so the colour handling can be tested on its own.
#pragma once

#include <QIcon>
#include <QImage>

#include "pelt/image.hpp"

namespace pelt::app {

// Converts a linear image to Format_RGBA8888. Channels: 1 grey, 2 premultiplied grey + alpha,
// 3 RGB, 4 premultiplied RGBA. Colour is un-premultiplied in linear light, then sRGB-encoded and
// rounded to 8 bits, as pelt::write_png does (without its dither, which only matters for files).
// Non-finite values become 0; values are clamped to [0, 1]. An empty image gives a null QImage.
QImage to_qimage(const pelt::Image& image);
// A project's own thumbnail (pelt::project_thumbnail_png) as an icon; null when it has none.
QIcon project_icon(const QString& path);

}  // namespace pelt::app
