#include "qt_image.hpp"
#include "pelt/project.hpp"
#include <QPixmap>
#include <QDir>

#include <algorithm>
#include <array>
#include <cmath>

#include "pelt/parallel.hpp"

namespace pelt::app {

namespace {
float clamp01(float v) { return std::isfinite(v) ? std::clamp(v, 0.0f, 1.0f) : 0.0f; }

}  // namespace

QImage to_qimage(const pelt::Image& image) {
    if (image.empty()) return {};
    const int w = image.width(), h = image.height(), ch = image.channels();
    // Premultiplication happened in linear light, so it is undone there, before encoding.
    const bool premultiplied = ch == 2 || ch == 4;
    QImage out(w, h, QImage::Format_RGBA8888);
    uchar* const bits = out.bits();  // detach once here, not per row inside the parallel loop
    const qsizetype stride = out.bytesPerLine();
    auto convert_row = [&](int y) {
        const float* src = image.row(y);
        uchar* dst = bits + y * stride;
        for (int x = 0; x < w; ++x, src += ch, dst += 4) {
            float rgb[3];
            float a = 1.0f;
            if (ch <= 2) {
                rgb[0] = rgb[1] = rgb[2] = src[0];
                if (ch == 2) a = clamp01(src[1]);
            } else {
                for (int c = 0; c < 3; ++c) rgb[c] = src[c];
                if (ch == 4) a = clamp01(src[3]);
            }
            for (int c = 0; c < 3; ++c) {
                float v = std::isfinite(rgb[c]) ? rgb[c] : 0.0f;
                if (premultiplied) v = a > 0.0f ? v / a : 0.0f;
                dst[c] = pelt::linear_to_srgb8(v);
            }
            dst[3] = static_cast<uchar>(a * 255.0f + 0.5f);
        }
    };
    // Rows in parallel: a large photo is converted while the user waits to see it.
    pelt::parallel_ranges(std::size_t(h), 16, [&](std::size_t y0, std::size_t y1, std::size_t) {
        for (std::size_t y = y0; y < y1; ++y) convert_row(int(y));
    });
    return out;
}

QIcon project_icon(const QString& path) {
    const std::vector<unsigned char> png = pelt::project_thumbnail_png(QDir::toNativeSeparators(path).toStdString());
    QPixmap pixmap;
    if (!png.empty() && pixmap.loadFromData(png.data(), uint(png.size()), "PNG")) return QIcon(pixmap);
    return {};
}

}  // namespace pelt::app
