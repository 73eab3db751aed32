// Matching the plate (pelt/plate.hpp): the photo's sharpness, colour resolution and grain measured
// on synthetic pictures with known answers, and given to a render's fur without touching anything
// else, a region bit for bit the whole picture's.
#include <catch2/catch.hpp>

#include <cmath>
#include <random>

#include "pelt/plate.hpp"
#include "pelt/render.hpp"

using namespace pelt;

namespace {

double phi(double x) { return 0.5 * std::erfc(-x / std::sqrt(2.0)); }

// Disks of several radii whose edges are Gaussian-blurred steps: luma by `sigma`, colour (Cb, Cr)
// by `chroma_sigma`, in sRGB-encoded BT.601 values, returned as linear RGB.
Image disks(int n, double sigma, double chroma_sigma, double noise = 0.0, unsigned seed = 1) {
    Image im(n, n, 3);
    std::mt19937 rng(seed);
    std::normal_distribution<double> g(0.0, 1.0);
    const double cx[] = {0.25, 0.7, 0.3, 0.72}, cy[] = {0.3, 0.28, 0.72, 0.7}, rr[] = {0.16, 0.12, 0.14, 0.18};
    for (int y = 0; y < n; ++y)
        for (int x = 0; x < n; ++x) {
            double l = 0.25, cb = 0.0, cr = 0.0;
            for (int d = 0; d < 4; ++d) {
                const double dist = rr[d] * n - std::hypot(x + 0.5 - cx[d] * n, y + 0.5 - cy[d] * n);  // > 0 inside
                l += 0.45 * phi(dist / sigma);
                cb += (d % 2 ? 0.12 : -0.1) * phi(dist / chroma_sigma);
                cr += (d < 2 ? 0.1 : -0.12) * phi(dist / chroma_sigma);
            }
            if (noise > 0) l += noise * g(rng);
            const double r = l + 1.402 * cr, gg = l - 0.344136 * cb - 0.714136 * cr, b = l + 1.772 * cb;
            float* p = im.pixel(x, y);
            p[0] = srgb_to_linear(float(r)), p[1] = srgb_to_linear(float(gg)), p[2] = srgb_to_linear(float(b));
        }
    return im;
}

}  // namespace

TEST_CASE("the plate's sharpness is measured from its edges", "[plate]") {
    // Edge sigma from 0.6 to 2 px within 15 %: what decides how much the fur is blurred.
    for (double s : {0.6, 1.0, 1.5, 2.0}) {
        const PlateOptics p = measure_plate(disks(256, s, s));
        INFO("sigma " << s << " measured " << p.blur_px << " over " << p.edges << " edge pixels");
        CHECK(p.edges >= 64);
        CHECK(p.blur_px == Approx(s).epsilon(0.15));
        CHECK(p.chroma_blur_px < 0.45);  // colour as sharp as luma
    }
}

TEST_CASE("a plate's halved colour resolution is measured beyond its luma's", "[plate]") {
    const PlateOptics p = measure_plate(disks(256, 0.7, 1.6));
    const double expect = std::sqrt(1.6 * 1.6 - 0.7 * 0.7);
    INFO("luma " << p.blur_px << ", chroma beyond it " << p.chroma_blur_px << " (expected " << expect << ")");
    CHECK(p.blur_px == Approx(0.7).epsilon(0.15));
    CHECK(p.chroma_blur_px == Approx(expect).epsilon(0.2));
}

TEST_CASE("a plate's grain is measured over its flat pixels", "[plate]") {
    for (double sd : {0.004, 0.012}) {
        const PlateOptics p = measure_plate(disks(256, 1.0, 1.0, sd, 7));
        INFO("grain " << sd << " measured " << p.grain << " over " << p.flat << " flat pixels");
        CHECK(p.grain == Approx(sd).epsilon(0.15));
        CHECK(p.chroma_grain < 0.35 * sd + 0.001);  // the grain was put in luma only
    }
    CHECK(measure_plate(disks(256, 1.0, 1.0)).grain < 0.001);  // a clean picture has none
}

namespace {

// A render's fur and composite over a grey photo: sharp vertical strands of two colours
// (tent-filtered edges, as the renderer draws them), coverage 0 in the left quarter.
struct FakeRender {
    Image fur, composite, photo;
};
FakeRender strands(int w, int h) {
    FakeRender r{Image(w, h, 4, 0.0f), Image(w, h, 4, 0.0f), Image(w, h, 4, 0.0f)};
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            float* p = r.photo.pixel(x, y);
            p[0] = p[1] = p[2] = 0.2f, p[3] = 1.0f;
            const double t = 0.5 + 0.5 * std::tanh(std::sin((x + 0.3 * y) * 0.45) * 6.0);  // strands
            const float a = x < w / 4 ? 0.0f : float(0.6 + 0.4 * ((x * 7 + y * 3) % 5) / 4.0);
            float* f = r.fur.pixel(x, y);
            f[0] = a * float(0.05 + 0.5 * t), f[1] = a * float(0.04 + 0.3 * t), f[2] = a * float(0.03 + 0.15 * (1 - t)), f[3] = a;
            float* o = r.composite.pixel(x, y);
            for (int c = 0; c < 3; ++c) o[c] = f[c] + p[c] * (1 - a);
            o[3] = 1.0f;
        }
    return r;
}

}  // namespace

TEST_CASE("matching the plate changes the fur only, a region bit for bit as the whole", "[plate][render]") {
    PlateOptics plate;
    plate.blur_px = 1.3f, plate.chroma_blur_px = 0.9f, plate.grain = 0.01f, plate.chroma_grain = 0.004f, plate.edges = 100;
    const FakeRender in = strands(97, 71);
    FakeRender whole = in;
    match_plate(whole.fur, whole.composite, PixelRegion{}, plate);
    // Nothing changes where there is no fur; the coverage never changes.
    for (int y = 0; y < 71; ++y)
        for (int x = 0; x < 97; ++x) {
            REQUIRE(whole.fur.at(x, y, 3) == in.fur.at(x, y, 3));
            if (in.fur.at(x, y, 3) == 0.0f)
                for (int c = 0; c < 4; ++c) REQUIRE(whole.composite.at(x, y, c) == in.composite.at(x, y, c));
        }
    // Regions at odd places (their windows clipped by the picture's edges or not) get the whole
    // picture's bits, and leave the rest alone.
    for (const PixelRegion rg : {PixelRegion{11, 7, 37, 23}, PixelRegion{0, 0, 13, 71}, PixelRegion{60, 50, 37, 21}, PixelRegion{33, 1, 1, 1}}) {
        FakeRender part = in;
        match_plate(part.fur, part.composite, rg, plate);
        for (int y = 0; y < 71; ++y)
            for (int x = 0; x < 97; ++x)
                for (int c = 0; c < 4; ++c) {
                    const FakeRender& want = rg.contains(x, y) ? whole : in;
                    REQUIRE(part.fur.at(x, y, c) == want.fur.at(x, y, c));
                    REQUIRE(part.composite.at(x, y, c) == want.composite.at(x, y, c));
                }
    }
}

TEST_CASE("matched fur has the plate's sharpness and grain, and its mean colour", "[plate][render]") {
    // Sharp disks as the renderer draws them (a tent filter: sigma^2 = 1/6) covering everything.
    const int n = 256;
    const Image sharp = disks(n, std::sqrt(1.0 / 6.0), std::sqrt(1.0 / 6.0));
    Image fur(n, n, 4), composite(n, n, 4);
    for (int y = 0; y < n; ++y)
        for (int x = 0; x < n; ++x)
            for (int c = 0; c < 4; ++c) fur.at(x, y, c) = composite.at(x, y, c) = c < 3 ? sharp.at(x, y, c) : 1.0f;
    PlateOptics plate = measure_plate(disks(n, 1.4, 2.0, 0.008, 3));
    REQUIRE(plate.blur_px == Approx(1.4).epsilon(0.15));
    match_plate(fur, composite, PixelRegion{}, plate);
    const PlateOptics got = measure_plate(composite);
    INFO("plate: blur " << plate.blur_px << " colour +" << plate.chroma_blur_px << " grain " << plate.grain << "; matched: blur "
                        << got.blur_px << " colour +" << got.chroma_blur_px << " grain " << got.grain);
    CHECK(got.blur_px == Approx(plate.blur_px).epsilon(0.15));
    CHECK(got.chroma_blur_px == Approx(plate.chroma_blur_px).epsilon(0.25));
    CHECK(got.grain == Approx(plate.grain).epsilon(0.2));
    double before = 0, after = 0;
    for (int y = 0; y < n; ++y)
        for (int x = 0; x < n; ++x) {
            before += luminance_of(sharp.at(x, y, 0), sharp.at(x, y, 1), sharp.at(x, y, 2));
            after += luminance_of(composite.at(x, y, 0), composite.at(x, y, 1), composite.at(x, y, 2));
        }
    CHECK(after / before == Approx(1.0).epsilon(0.005));
}
