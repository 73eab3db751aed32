// The bilateral grid against the exact filter, masking, hole filling and determinism.
#include <catch2/catch.hpp>
#include <cmath>

#include "pelt/bilateral.hpp"
#include "pelt/depth.hpp"
#include "pelt/image_io.hpp"
#include "pelt/parallel.hpp"
#include "test_support.hpp"

using namespace pelt;

namespace {

// Piecewise-constant regions with sharp edges, a smooth ramp and noise: hard for any approximation.
Image synthetic(int w, int h, unsigned seed) {
    pelt::test::Rng rng(seed);
    Image img(w, h, 1);
    const double cx = rng.uniform() * w, cy = rng.uniform() * h, r = 0.3 * std::min(w, h);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            double v = 0.2 + 0.5 * double(x) / w;
            if ((x - cx) * (x - cx) + (y - cy) * (y - cy) < r * r) v = 0.85;
            if (x > w * 0.7 && y < h * 0.4) v = 0.1;
            v += 0.03 * rng.normal();
            img.at(x, y) = float(std::clamp(v, 0.0, 1.0));
        }
    return img;
}

// The cat photo's luminance in sigmoid space, cropped: real texture.
Image cat_sigmoid(int x0, int y0, int w, int h) {
    Image photo = read_image(pelt::test::example_path("cat_chelsea.png"));
    Image lum = luminance(photo);
    apply_sigmoid(lum, semi_saturation(lum), 0.73f);
    Image crop(w, h, 1);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) crop.at(x, y) = lum.at(x0 + x, y0 + y);
    return crop;
}

Image disk_mask(int w, int h, double cx, double cy, double r) {
    Image m(w, h, 1);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) m.at(x, y) = (x - cx) * (x - cx) + (y - cy) * (y - cy) <= r * r ? 1.0f : 0.0f;
    return m;
}

}  // namespace

TEST_CASE("Bilateral grid is within 45 dB PSNR of the exact filter", "[bilateral]") {
    struct Input {
        const char* name;
        Image values;
    };
    std::vector<Input> inputs;
    inputs.push_back({"synthetic A", synthetic(128, 96, 1)});
    inputs.push_back({"synthetic B", synthetic(100, 140, 2)});
    inputs.push_back({"cat crop", cat_sigmoid(150, 60, 160, 120)});
    for (const Input& in : inputs)
        for (float ss : {2.0f, 4.0f, 8.0f})
            for (float sr : {0.08f, 0.168f, 0.35f}) {
                BilateralParams p;
                p.sigma_spatial = ss;
                p.sigma_range = sr;
                const Image exact = bilateral_exact(in.values, nullptr, p);
                const Image grid = bilateral_grid(in.values, nullptr, p);
                const double db = psnr(exact, grid);
                CAPTURE(in.name, ss, sr, db);
                CHECK(db >= 45.0);
            }
}

TEST_CASE("Masked bilateral filter: normalised convolution - nothing bleeds in from outside", "[bilateral]") {
    const Image values = cat_sigmoid(100, 40, 140, 110);
    const Image mask = disk_mask(140, 110, 70, 55, 45);
    BilateralParams p;
    p.sigma_spatial = 5.0f;
    p.sigma_range = 0.168f;
    const Image exact = bilateral_exact(values, &mask, p);
    const Image grid = bilateral_grid(values, &mask, p);
    const double db = psnr(exact, grid, 1.0f, &mask);
    CAPTURE(db);
    CHECK(db >= 45.0);

    // Inside the matte the image is 0.2, outside 0.9 (close in value, so the range kernel alone
    // would not separate them): the masked output inside must stay 0.2.
    Image split(80, 60, 1);
    Image half(80, 60, 1);
    for (int y = 0; y < 60; ++y)
        for (int x = 0; x < 80; ++x) {
            const bool in = x < 40;
            split.at(x, y) = in ? 0.2f : 0.25f;
            half.at(x, y) = in ? 1.0f : 0.0f;
        }
    const Image f = bilateral_grid(split, &half, p);
    double worst = 0;
    for (int y = 0; y < 60; ++y)
        for (int x = 0; x < 40; ++x) worst = std::max(worst, std::fabs(f.at(x, y) - 0.2));
    CHECK(worst < 1e-5);
}

TEST_CASE("Zero-confidence pixels are filled from their surroundings - even wide holes", "[bilateral]") {
    const int w = 200, h = 160;
    Image v(w, h, 1), conf(w, h, 1, 1.0f);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) v.at(x, y) = 0.3f + 0.001f * float(x);
    for (float radius : {6.0f, 40.0f}) {  // one inside the kernel, one 10 sigmas wide
        Image vv = v, cc = conf;
        for (int y = 0; y < h; ++y)
            for (int x = 0; x < w; ++x)
                if ((x - 100) * (x - 100) + (y - 80) * (y - 80) <= radius * radius) {
                    vv.at(x, y) = 0.97f;  // a "highlight"
                    cc.at(x, y) = 0.0f;
                }
        BilateralParams p;
        p.sigma_spatial = 4.0f;
        p.sigma_range = 0.168f;
        const Image f = bilateral_grid(vv, &cc, p, &cc);
        CAPTURE(radius);
        CHECK(f.at(100, 80) == Approx(0.3 + 0.1).margin(0.03));
        CHECK(f.at(20, 20) == Approx(0.32).margin(0.005));
    }
}

TEST_CASE("Bilateral grid output is identical for 1 and N threads", "[bilateral][determinism]") {
    const Image values = cat_sigmoid(0, 0, 451, 300);
    const Image mask = disk_mask(451, 300, 220, 150, 130);
    BilateralParams p;
    p.sigma_spatial = 5.4f;
    p.sigma_range = 0.168f;
    Image one, many, odd;
    {
        ThreadLimit limit(1);
        one = bilateral_grid(values, &mask, p);
    }
    {
        ThreadLimit limit(2);
        many = bilateral_grid(values, &mask, p);
    }
    {
        ThreadLimit limit(5);
        odd = bilateral_grid(values, &mask, p);
    }
    CHECK(one == many);
    CHECK(one == odd);
}

TEST_CASE("Bilateral parameters are checked", "[bilateral][errors]") {
    Image v(8, 8, 1);
    BilateralParams p;
    p.sigma_spatial = -1;
    CHECK_THROWS_WITH(bilateral_grid(v, nullptr, p), Catch::Contains("spatial sigma"));
    p.sigma_spatial = 2;
    p.sigma_range = std::nanf("");
    CHECK_THROWS_WITH(bilateral_grid(v, nullptr, p), Catch::Contains("range sigma"));
    Image wrong(4, 4, 1);
    p.sigma_range = 0.1f;
    CHECK_THROWS_WITH(bilateral_grid(v, &wrong, p), Catch::Contains("weights"));
}

// Not run by ctest (hidden tag): the PSNR table of docs/depth.md.
TEST_CASE("Report: bilateral grid PSNR against the exact filter", "[.report]") {
    const Image cat = cat_sigmoid(0, 0, 451, 300);
    const Image synth = synthetic(256, 192, 7);
    for (float ss : {2.0f, 5.4f, 12.0f})
        for (float sr : {0.08f, 0.168f, 0.35f}) {
            BilateralParams p;
            p.sigma_spatial = ss;
            p.sigma_range = sr;
            std::printf("| %.1f | %.3f | %.1f | %.1f |\n", ss, sr, psnr(bilateral_exact(cat, nullptr, p), bilateral_grid(cat, nullptr, p)),
                        psnr(bilateral_exact(synth, nullptr, p), bilateral_grid(synth, nullptr, p)));
        }
}
