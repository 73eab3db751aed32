// FLIP and SSIM (pelt/image_metrics.hpp): properties a user relies on, and one case derived by
// hand from FLIP's formulas.
#include <catch2/catch.hpp>

#include <cmath>

#include "pelt/error.hpp"
#include "pelt/image_metrics.hpp"

using namespace pelt;

namespace {
// A textured colour picture: stripes and a disc, linear RGB.
Image picture(int w = 96, int h = 72) {
    Image im(w, h, 3);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            const bool disc = std::hypot(x - 48.0, y - 36.0) < 20.0;
            const float s = ((x / 4 + y / 6) % 2) ? 0.6f : 0.25f;
            float* p = im.pixel(x, y);
            p[0] = disc ? 0.7f : s;
            p[1] = disc ? 0.3f : 0.5f * s;
            p[2] = disc ? 0.1f : 0.2f + 0.3f * s;
        }
    return im;
}
Image box_blur(const Image& im, int r) {
    Image out = im;
    for (int y = 0; y < im.height(); ++y)
        for (int x = 0; x < im.width(); ++x)
            for (int c = 0; c < 3; ++c) {
                double s = 0;
                int n = 0;
                for (int dy = -r; dy <= r; ++dy)
                    for (int dx = -r; dx <= r; ++dx) {
                        const int xx = std::clamp(x + dx, 0, im.width() - 1), yy = std::clamp(y + dy, 0, im.height() - 1);
                        s += im.at(xx, yy, c);
                        ++n;
                    }
                out.at(x, y, c) = float(s / n);
            }
    return out;
}
Image noisy(const Image& im, float amount) {
    Image out = im;
    std::uint32_t h = 12345;
    for (std::size_t i = 0; i < out.pixel_count() * 3; ++i) {
        h = h * 1664525u + 1013904223u;
        const float u = float(h >> 8) / 16777216.0f - 0.5f;
        out.data()[i] = std::clamp(out.data()[i] + amount * u, 0.0f, 1.0f);
    }
    return out;
}
Image shifted(const Image& im, float red) {
    Image out = im;
    for (std::size_t i = 0; i < out.pixel_count(); ++i) out.data()[i * 3] = std::clamp(out.data()[i * 3] + red, 0.0f, 1.0f);
    return out;
}
double flip_mean(const Image& a, const Image& b) { return summarize_map(flip_map(a, b)).mean; }
double ssim_mean(const Image& a, const Image& b) { return summarize_map(ssim_map(a, b)).mean; }
}  // namespace

TEST_CASE("FLIP is 0 for identical pictures, symmetric, and grows with blur, noise and colour shifts", "[metrics]") {
    const Image a = picture();
    CHECK(summarize_map(flip_map(a, a)).mean == 0.0);
    const Image b = noisy(a, 0.2f);
    const Image ab = flip_map(a, b), ba = flip_map(b, a);
    for (std::size_t i = 0; i < ab.pixel_count(); ++i) REQUIRE(ab.data()[i] == Approx(ba.data()[i]).margin(1e-5));
    const double blur1 = flip_mean(a, box_blur(a, 1)), blur2 = flip_mean(a, box_blur(a, 2)), blur4 = flip_mean(a, box_blur(a, 4));
    CAPTURE(blur1, blur2, blur4);
    CHECK(0.0 < blur1);
    CHECK(blur1 < blur2);
    CHECK(blur2 < blur4);
    const double n1 = flip_mean(a, noisy(a, 0.05f)), n2 = flip_mean(a, noisy(a, 0.15f)), n3 = flip_mean(a, noisy(a, 0.4f));
    CAPTURE(n1, n2, n3);
    CHECK(n1 < n2);
    CHECK(n2 < n3);
    const double c1 = flip_mean(a, shifted(a, 0.02f)), c2 = flip_mean(a, shifted(a, 0.08f)), c3 = flip_mean(a, shifted(a, 0.25f));
    CAPTURE(c1, c2, c3);
    CHECK(c1 < c2);
    CHECK(c2 < c3);
    const Image map = flip_map(a, box_blur(a, 4));
    for (std::size_t i = 0; i < map.pixel_count(); ++i) REQUIRE((map.data()[i] >= 0.0f && map.data()[i] <= 1.0f));
}

TEST_CASE("FLIP of two flat colours, derived by hand from its formulas", "[metrics]") {
    // Flat pictures: the CSF filters keep them flat and there are no features, so FLIP is the
    // compressed colour error alone. Black against white: Hunt-adjusted CIELAB (0, 0, 0) and
    // (100, 0, 0), HyAB 100, 100^0.7 = 25.119. The scale: green (L 87.737, a -86.185, b 83.181)
    // and blue (32.303, 79.197, -107.864), Hunt-adjusted (87.737, -75.617, 72.980) and
    // (32.303, 25.583, -34.843): HyAB 55.434 + 147.876 = 203.310, ^0.7 = 41.270; the knee
    // 0.4 x 41.270 = 16.508 < 25.119, so FLIP = 0.95 + (25.119 - 16.508) / (41.270 - 16.508) x 0.05.
    const Image black(16, 16, 3, 0.0f), white(16, 16, 3, 1.0f);
    const double e = std::pow(100.0, 0.7), cmax = std::pow(55.434 + 147.876, 0.7), knee = 0.4 * cmax;
    const double expected = 0.95 + (e - knee) / (cmax - knee) * 0.05;
    CAPTURE(expected);
    const Image m = flip_map(black, white);
    for (std::size_t i = 0; i < m.pixel_count(); ++i) REQUIRE(m.data()[i] == Approx(expected).margin(2e-3));
    // A small difference falls below the knee: linear in the compressed range.
    const Image grey(16, 16, 3, 0.18f), greyer(16, 16, 3, 0.20f);
    const double v = summarize_map(flip_map(grey, greyer)).mean;
    CHECK(v > 0.0);
    CHECK(v < 0.95);
}

TEST_CASE("SSIM is 1 for identical pictures, symmetric, and falls with blur and noise", "[metrics]") {
    const Image a = picture();
    CHECK(ssim_mean(a, a) == Approx(1.0).margin(1e-6));
    const Image b = noisy(a, 0.2f);
    CHECK(ssim_mean(a, b) == Approx(ssim_mean(b, a)).margin(1e-6));
    const double s1 = ssim_mean(a, box_blur(a, 1)), s2 = ssim_mean(a, box_blur(a, 3));
    const double n1 = ssim_mean(a, noisy(a, 0.05f)), n2 = ssim_mean(a, noisy(a, 0.3f));
    CAPTURE(s1, s2, n1, n2);
    CHECK(s1 < 1.0);
    CHECK(s2 < s1);
    CHECK(n2 < n1);
    CHECK(n1 < 1.0);
}

TEST_CASE("Map summaries count the mask's pixels and the shares above each threshold", "[metrics]") {
    Image map(10, 1, 1), mask(10, 1, 1, 0.0f);
    for (int x = 0; x < 10; ++x) map.at(x, 0) = 0.03f * float(x);  // 0 .. 0.27
    for (int x = 5; x < 10; ++x) mask.at(x, 0) = 1.0f;
    const MapSummary all = summarize_map(map), in = summarize_map(map, &mask);
    CHECK(all.pixels == 10);
    CHECK(all.over_0_05 == Approx(0.8));   // 0.06 and up
    CHECK(all.over_0_25 == Approx(0.1));   // 0.27
    CHECK(in.pixels == 5);
    CHECK(in.mean == Approx(0.21));
    CHECK(in.over_0_1 == Approx(1.0));
    CHECK_THROWS(summarize_map(Image(3, 3, 1), &mask));  // a mask of another size
}

TEST_CASE("SSIM in bands of rows is exactly the whole picture's map, and its memory is known before reading", "[metrics]") {
    const Image a = picture(), b = noisy(a, 0.2f);
    REQUIRE(a.height() > 40);
    const Image whole = ssim_map(a, b, a.height());
    for (const int band : {1, 7, 16, 33}) {
        const Image banded = ssim_map(a, b, band);
        CAPTURE(band);
        std::size_t differ = 0;
        for (std::size_t i = 0; i < whole.pixel_count(); ++i) differ += banded.data()[i] != whole.data()[i];
        CHECK(differ == 0);
    }
    CHECK_THROWS_AS(ssim_map(a, b, 0), UsageError);
    // The budget a command checks before it reads: the metrics run one after the other, so both
    // together cost what FLIP, the larger, costs; at 25 MP within the 5 GB a studio machine spares.
    const std::uint64_t px = 25'000'000;
    CHECK(metric_memory_bytes(px, true, true) == metric_memory_bytes(px, true, false));
    CHECK(metric_memory_bytes(px, true, false) > metric_memory_bytes(px, false, true));
    CHECK(metric_memory_bytes(px, false, false) >= px * 32);  // at least the two pictures as floats
    CHECK(metric_memory_bytes(px, true, true) < 5'000'000'000ull);
}
