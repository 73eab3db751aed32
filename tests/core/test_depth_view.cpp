// The artist's depth views: shaded surface and skewed view.
#include <catch2/catch.hpp>
#include <cmath>

#include "pelt/depth.hpp"
#include "pelt/depth_view.hpp"
#include "pelt/parallel.hpp"
#include "test_support.hpp"

using namespace pelt;

namespace {
Image dome(int w, int h, double R) {
    Image z(w, h, 1);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            const double d2 = (x - w / 2.0) * (x - w / 2.0) + (y - h / 2.0) * (y - h / 2.0);
            z.at(x, y) = d2 < R * R ? float(std::sqrt(R * R - d2)) : 0.0f;
        }
    return z;
}
}  // namespace

TEST_CASE("Shaded depth: the side facing the light is brighter", "[depth_view]") {
    Image z = dome(128, 128, 50);
    Image shaded = shaded_depth(z);
    REQUIRE(shaded.width() == 128);
    REQUIRE(shaded.channels() == 4);
    // Default light comes from the upper left.
    CHECK(shaded.at(64 - 30, 64 - 30, 0) > shaded.at(64 + 30, 64 + 30, 0) + 0.3f);
    // A flat region faces the viewer: n . l = l_z.
    ShadedViewSettings s;
    const float lz = s.light_z / std::sqrt(s.light_x * s.light_x + s.light_y * s.light_y + s.light_z * s.light_z);
    CHECK(shaded.at(2, 2, 1) == Approx(s.ambient + s.albedo * lz).epsilon(1e-4));
    Image n = depth_normals(z);
    CHECK(n.at(64, 64, 2) == Approx(1.0).epsilon(1e-3));
    CHECK(n.at(64 + 40, 64, 0) > 0.5f);  // right flank faces right
}

TEST_CASE("Skewed view draws only the matte's surface - deterministically", "[depth_view]") {
    Image z = dome(160, 120, 50);
    Image matte(160, 120, 1);
    for (std::size_t i = 0; i < z.pixel_count(); ++i) matte.data()[i] = z.data()[i] > 0 ? 1.0f : 0.0f;
    Image a, b;
    {
        ThreadLimit one(1);
        a = skewed_depth(z, nullptr, &matte);
    }
    b = skewed_depth(z, nullptr, &matte);
    CHECK(a == b);
    CHECK(a.width() == 160);
    CHECK(a.height() == 120);
    // Some pixels are drawn (brighter than the background), the corners are background.
    SkewedViewSettings s;
    std::size_t drawn = 0;
    for (std::size_t i = 0; i < a.pixel_count(); ++i) drawn += a.data()[i * 4] > s.light.background + 0.01f;
    CHECK(drawn > a.pixel_count() / 10);
    CHECK(a.at(0, 0, 0) == Approx(s.light.background));
    // Exaggerated relief reaches higher up the picture (the dome's top rises on screen).
    SkewedViewSettings tall;
    tall.depth_scale = 2.0f;
    Image c = skewed_depth(z, nullptr, &matte, tall);
    auto top_row = [&](const Image& img) {
        for (int y = 0; y < img.height(); ++y)
            for (int x = 0; x < img.width(); ++x)
                if (img.at(x, y, 0) > s.light.background + 0.01f) return y;
        return img.height();
    };
    CHECK(top_row(c) <= top_row(a));
}
