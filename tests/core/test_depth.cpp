// Depth from luminance: each step alone, then the whole stage on spheres.
#include <catch2/catch.hpp>
#include <cmath>

#include "pelt/depth.hpp"
#include "pelt/error.hpp"
#include "pelt/image_io.hpp"
#include "pelt/parallel.hpp"
#include "test_support.hpp"

using namespace pelt;

namespace {

Image disk(int w, int h, double cx, double cy, double r) {
    Image m(w, h, 1);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x)
            m.at(x, y) = (x + 0.5 - cx) * (x + 0.5 - cx) + (y + 0.5 - cy) * (y + 0.5 - cy) <= r * r ? 1.0f : 0.0f;
    return m;
}

// Analytic sphere height sqrt(R^2 - r^2) (0 outside).
Image sphere_height(int w, int h, double cx, double cy, double R) {
    Image z(w, h, 1);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            const double d2 = (x + 0.5 - cx) * (x + 0.5 - cx) + (y + 0.5 - cy) * (y + 0.5 - cy);
            z.at(x, y) = d2 < R * R ? float(std::sqrt(R * R - d2)) : 0.0f;
        }
    return z;
}

// A Lambertian sphere lit from the viewing direction: luminance = n . v.
Image lambert_sphere(int w, int h, double cx, double cy, double R, float background) {
    Image z = sphere_height(w, h, cx, cy, R);
    Image rgba(w, h, 4);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            const float l = z.at(x, y) > 0 ? float(z.at(x, y) / R) : background;
            float* p = &rgba.at(x, y, 0);
            p[0] = p[1] = p[2] = l;
            p[3] = 1.0f;
        }
    return rgba;
}

// Pixels whose depth stands out of its 9x9 neighbourhood median by more than `thresh`.
std::size_t count_spikes(const Image& d, const Image& mask, float thresh) {
    std::size_t n = 0;
    std::vector<float> win;
    for (int y = 4; y < d.height() - 4; ++y)
        for (int x = 4; x < d.width() - 4; ++x) {
            if (mask.at(x, y) < 0.5f) continue;
            win.clear();
            for (int j = -4; j <= 4; ++j)
                for (int i = -4; i <= 4; ++i) win.push_back(d.at(x + i, y + j));
            std::nth_element(win.begin(), win.begin() + 40, win.end());
            n += d.at(x, y) - win[40] > thresh;
        }
    return n;
}

}  // namespace

TEST_CASE("Step 1: luminance uses the Rec. 709 weights", "[depth]") {
    Image rgba = pelt::test::solid(3, 1, 0, 0, 0);
    rgba.at(0, 0, 0) = 1;
    rgba.at(1, 0, 1) = 1;
    rgba.at(2, 0, 2) = 1;
    Image l = luminance(rgba);
    CHECK(l.at(0, 0) == Approx(0.2126f));
    CHECK(l.at(1, 0) == Approx(0.7152f));
    CHECK(l.at(2, 0) == Approx(0.0722f));
}

TEST_CASE("Step 2: semi-saturation is the log-average over the weighted region", "[depth]") {
    Image l(10, 10, 1, 0.2f), w(10, 10, 1, 0.0f);
    for (int y = 0; y < 10; ++y)
        for (int x = 5; x < 10; ++x) {
            l.at(x, y) = 0.8f;
            w.at(x, y) = 1.0f;
        }
    CHECK(semi_saturation(l, &w) == Approx(0.8).epsilon(1e-3));
    CHECK(semi_saturation(l) == Approx(std::sqrt(0.2 * 0.8)).epsilon(1e-3));  // geometric mean
}

TEST_CASE("Steps 3 and 5: the sigmoid maps sigma to 1/2 and its inverse undoes it", "[depth]") {
    const float sigma = 0.18f, n = 0.73f;
    std::vector<float> ls = {1e-3f, 0.01f, 0.1f, 0.18f, 0.5f, 1.0f, 4.0f, 50.0f};
    Image img(int(ls.size()), 1, 1);
    for (std::size_t i = 0; i < ls.size(); ++i) img.data()[i] = ls[i];
    apply_sigmoid(img, sigma, n);
    CHECK(img.data()[3] == Approx(0.5).epsilon(1e-6));
    for (std::size_t i = 0; i < ls.size(); ++i) {
        const double exact = std::pow(ls[i], n) / (std::pow(ls[i], n) + std::pow(sigma, n));
        CHECK(img.data()[i] == Approx(exact).epsilon(1e-5));
        if (i) CHECK(img.data()[i] > img.data()[i - 1]);
    }
    apply_inverse_sigmoid(img, sigma, n);
    for (std::size_t i = 0; i < ls.size(); ++i) CHECK(img.data()[i] == Approx(ls[i]).epsilon(2e-4));
}

TEST_CASE("Step 6: the reshaping curve keeps 0 - 1/2 - 1 and steepens the ends", "[depth]") {
    CHECK(reshape_curve(0.0f) == 0.0f);
    CHECK(reshape_curve(0.5f) == Approx(0.5f));
    CHECK(reshape_curve(1.0f) == Approx(1.0f));
    const float h = 1e-3f;
    CHECK((reshape_curve(h) - reshape_curve(0)) / h == Approx(3.0).epsilon(0.01));
    CHECK((reshape_curve(1) - reshape_curve(1 - h)) / h == Approx(3.0).epsilon(0.01));
    CHECK((reshape_curve(0.5f + h) - reshape_curve(0.5f - h)) / (2 * h) == Approx(0.0).margin(1e-3));
    Image d(5, 1, 1);
    for (int i = 0; i < 5; ++i) d.data()[i] = float(i) / 4.0f;
    apply_reshape(d, 3);
    for (int i = 1; i < 5; ++i) CHECK(d.data()[i] >= d.data()[i - 1]);  // monotone
    CHECK(d.data()[1] > 0.25f);  // lifted near the silhouette
    CHECK(d.data()[3] < 0.75f);  // and the middle flattened toward 1/2 (a cushion)
}

TEST_CASE("Step 7: the boundary fall-off is a circular arc from the matte edge", "[depth]") {
    Image m = disk(200, 200, 100, 100, 80);
    Image f = boundary_falloff(m, 20.0f);
    CHECK(f.at(5, 5) == 0.0f);
    CHECK(f.at(100, 100) == 1.0f);
    CHECK(f.at(100 + 60, 100) == Approx(1.0).margin(1e-3));  // 20 px in
    // 10 px in: t = 1/2, sqrt(1 - 1/4)
    CHECK(f.at(100 + 70, 100) == Approx(std::sqrt(0.75)).margin(0.05));
    for (int x = 100; x < 180; ++x) CHECK(f.at(x + 1, 100) <= f.at(x, 100) + 1e-6f);
}

TEST_CASE("The fall-off follows the exact Euclidean distance to the matte's edge", "[depth]") {
    pelt::test::Rng rng(3);
    const int w = 61, h = 47;
    Image m(w, h, 1, 1.0f);
    for (int i = 0; i < 25; ++i) m.at(int(rng.uniform() * w), int(rng.uniform() * h)) = 0.0f;  // holes
    const float width = 30.0f;
    Image f = boundary_falloff(m, width);
    double worst = 0;
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            double best = 1e30;
            for (int j = 0; j < h; ++j)
                for (int i = 0; i < w; ++i)
                    if (m.at(i, j) < 0.5f) best = std::min(best, double(i - x) * (i - x) + double(j - y) * (j - y));
            const double t = std::min(std::sqrt(best) / width, 1.0), u = 1.0 - t;
            worst = std::max(worst, std::fabs(f.at(x, y) - std::sqrt(1.0 - u * u)));
        }
    CHECK(worst < 1e-5);
}

TEST_CASE("A Lambertian sphere lit from the view gives depth correlated >= 0.98 with the sphere", "[depth][quality]") {
    const int w = 320, h = 256;
    const double cx = 160, cy = 128, R = 110;
    Image photo = lambert_sphere(w, h, cx, cy, R, 0.03f);
    Image matte = disk(w, h, cx, cy, R);
    DepthResult r = estimate_depth(photo, &matte);  // default settings, reshaping off
    Image truth = sphere_height(w, h, cx, cy, R);
    Image inner = disk(w, h, cx, cy, 0.9 * R);
    const double rho = pelt::test::pearson(r.depth, truth, &inner);
    WARN("Lambertian sphere: Pearson r = " << rho);
    CHECK(rho >= 0.98);
    // Zero outside the matte and at its edge; relief = multiplier x object size at the top.
    CHECK(r.depth.at(5, 5) == 0.0f);
    CHECK(r.depth.at(int(cx + R + 2), int(cy)) == 0.0f);
    CHECK(r.extent == Approx(2 * R).margin(2));
    CHECK(r.depth.at(int(cx), int(cy)) == Approx(0.35 * r.extent).epsilon(0.02));
}

TEST_CASE("Without a matte the whole image is the region", "[depth]") {
    Image photo = read_image(pelt::test::example_path("cat_chelsea.png"));
    DepthResult r = estimate_depth(photo, nullptr);
    CHECK(r.extent == 451.0f);
    std::size_t zero = 0;
    for (std::size_t i = 0; i < r.depth.pixel_count(); ++i) zero += r.depth.data()[i] <= 0.0f;
    CHECK(zero < r.depth.pixel_count() / 1000);
    // Depth never exceeds multiplier x extent.
    for (std::size_t i = 0; i < r.depth.pixel_count(); ++i) REQUIRE(r.depth.data()[i] <= 0.35f * 451.0f + 1e-3f);
}

TEST_CASE("Depth is identical for 1 and N threads", "[depth][determinism]") {
    Image photo = read_image(pelt::test::example_path("cat_chelsea.png"));
    Image matte = disk(451, 300, 225, 150, 140);
    DepthSettings s;
    s.suppress_highlights = true;
    s.reshape = 2;
    Image a, b;
    {
        ThreadLimit one(1);
        a = estimate_depth(photo, &matte, s).depth;
    }
    {
        ThreadLimit two(2);
        b = estimate_depth(photo, &matte, s).depth;
    }
    CHECK(a == b);
}

TEST_CASE("Parameters change the depth the way their names say", "[depth]") {
    Image photo = lambert_sphere(160, 128, 80, 64, 55, 0.03f);
    Image matte = disk(160, 128, 80, 64, 55);
    DepthSettings s;
    const Image base = estimate_depth(photo, &matte, s).depth;
    s.multiplier = 0.7f;
    const Image doubled = estimate_depth(photo, &matte, s).depth;
    CHECK(doubled.at(80, 64) == Approx(2.0 * base.at(80, 64)).epsilon(1e-5));
    s.multiplier = 0.35f;
    s.reshape = 2;
    const Image reshaped = estimate_depth(photo, &matte, s).depth;
    // Reshaping lifts the low flanks near the silhouette and flattens the dome toward half height.
    CHECK(reshaped.at(80 + 50, 64) > base.at(80 + 50, 64));
    CHECK(reshaped.at(80 + 30, 64) < base.at(80 + 30, 64));
}

TEST_CASE("Highlight suppression removes the spikes highlights make in depth", "[depth][highlights]") {
    Image photo = read_image(pelt::test::data_path("matcap_sphere_shiny.exr"));
    const int w = photo.width(), h = photo.height();
    Image matte = disk(w, h, w / 2.0, h / 2.0, w / 2.0 - 2);
    DepthSettings s;
    const DepthResult off = estimate_depth(photo, &matte, s);
    s.suppress_highlights = true;
    const DepthResult on = estimate_depth(photo, &matte, s);
    const float thresh = 0.02f * off.extent * s.multiplier;  // 2 % of the relief
    const std::size_t spikes_off = count_spikes(off.depth, matte, thresh);
    const std::size_t spikes_on = count_spikes(on.depth, matte, thresh);
    CAPTURE(spikes_off, spikes_on);
    CHECK(spikes_off > 200);           // the metal sphere's reflections do make spikes
    CHECK(spikes_on * 3 < spikes_off); // and suppression removes most of them
}

TEST_CASE("Bad depth settings are refused with the name of the setting", "[depth][errors]") {
    DepthSettings s;
    s.sigma_spatial_pct = -1;
    CHECK_THROWS_WITH(s.validate(), Catch::Contains("spatial sigma"));
    s = {};
    s.sigma_intensity_pct = std::nanf("");
    CHECK_THROWS_WITH(s.validate(), Catch::Contains("intensity sigma"));
    s = {};
    s.reshape = -2;
    CHECK_THROWS_WITH(s.validate(), Catch::Contains("reshape"));
    s = {};
    s.multiplier = INFINITY;
    CHECK_THROWS_AS(s.validate(), UsageError);
    Image photo = pelt::test::solid(8, 8, 0.5f, 0.5f, 0.5f);
    Image wrong(4, 4, 1);
    CHECK_THROWS_WITH(estimate_depth(photo, &wrong), Catch::Contains("matte"));
}

TEST_CASE("Depth stage honours cancellation", "[depth]") {
    Image photo = pelt::test::solid(64, 64, 0.5f, 0.5f, 0.5f);
    TaskControl control;
    control.cancel();
    CHECK_THROWS_AS(estimate_depth(photo, nullptr, {}, &control), CancelledError);
}

namespace {
struct ClaySphere {
    Image photo, matte, truth, inner;
    ClaySphere() {
        photo = read_image(pelt::test::data_path("matcap_sphere_clay.exr"));
        const int w = photo.width(), h = photo.height();
        const double R = w / 2.0;
        matte = disk(w, h, w / 2.0, h / 2.0, R - 1);
        truth = sphere_height(w, h, w / 2.0, h / 2.0, R);
        inner = disk(w, h, w / 2.0, h / 2.0, 0.9 * R);
    }
    double correlation(const DepthSettings& s) const {
        return pelt::test::pearson(estimate_depth(photo, &matte, s).depth, truth, &inner);
    }
};
}  // namespace

TEST_CASE("Clay matcap sphere (real render - lit from the upper left): correlation with the sphere",
          "[depth][quality]") {
    // Reported in docs/depth.md. Dark-is-deep only partly holds for a sphere lit from one side:
    // the depth leans toward the light. The bounds guard the measured values (0.18 with the
    // defaults, 0.34 with a wide boundary fall-off, whose circular arc adds a round prior).
    const ClaySphere clay;
    DepthSettings s;
    const double rho_default = clay.correlation(s);
    s.boundary_pct = 25.0f;
    const double rho_wide = clay.correlation(s);
    WARN("clay sphere: Pearson r = " << rho_default << " (defaults), " << rho_wide << " (boundary 25 %)");
    CHECK(rho_default >= 0.15);
    CHECK(rho_wide >= 0.30);
}

// Not run by ctest (hidden tag): prints the table of docs/depth.md.
TEST_CASE("Report: clay sphere correlation for several settings", "[.report]") {
    const ClaySphere clay;
    struct Row {
        const char* name;
        DepthSettings s;
    };
    std::vector<Row> rows;
    rows.push_back({"defaults (1.2 %, 16.8 %, boundary 3 %)", {}});
    auto with = [](auto f) {
        DepthSettings s;
        f(s);
        return s;
    };
    rows.push_back({"paper's best Lambertian (1.3 %, 12.5 %)", with([](DepthSettings& s) { s.sigma_spatial_pct = 1.3f; s.sigma_intensity_pct = 12.5f; })});
    rows.push_back({"spatial sigma 4 %", with([](DepthSettings& s) { s.sigma_spatial_pct = 4.0f; })});
    rows.push_back({"intensity sigma 60 %", with([](DepthSettings& s) { s.sigma_intensity_pct = 60.0f; })});
    rows.push_back({"reshape 1", with([](DepthSettings& s) { s.reshape = 1; })});
    rows.push_back({"reshape 3", with([](DepthSettings& s) { s.reshape = 3; })});
    rows.push_back({"boundary 10 %", with([](DepthSettings& s) { s.boundary_pct = 10.0f; })});
    rows.push_back({"boundary 25 %", with([](DepthSettings& s) { s.boundary_pct = 25.0f; })});
    rows.push_back({"boundary 50 %", with([](DepthSettings& s) { s.boundary_pct = 50.0f; })});
    rows.push_back({"highlight suppression", with([](DepthSettings& s) { s.suppress_highlights = true; })});
    for (const Row& r : rows) std::printf("| %s | %.3f |\n", r.name, clay.correlation(r.s));
}

