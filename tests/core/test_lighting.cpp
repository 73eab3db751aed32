// Lights from the background: the direction mapping, hole filling, median and variance cuts
// (direction of a bright patch, energy conservation), gain and ambient, document lights, errors,
// determinism and black photos.
#include <catch2/catch.hpp>
#include <cmath>
#include <cstdio>

#include "pelt/error.hpp"
#include "pelt/image_io.hpp"
#include "pelt/lighting.hpp"
#include "pelt/parallel.hpp"
#include "test_support.hpp"

using namespace pelt;

namespace {

constexpr double kPi = 3.14159265358979323846;

double angle_deg(P3 a, P3 b) {
    const double c = std::clamp(double(dot(normalize(a), normalize(b))), -1.0, 1.0);
    return std::acos(c) * 180.0 / kPi;
}

// The environment is mirrored front to back: a patch's radiance is seen at its direction and at
// (x, y, -z). Angle to the nearer of the two.
double angle_to_either(P3 d, P3 expected) {
    return std::min(angle_deg(d, expected), angle_deg(d, P3{expected.x, expected.y, -expected.z}));
}

double lum(const Rgb& c) { return 0.2126 * c.r + 0.7152 * c.g + 0.0722 * c.b; }

double rel(double a, double b) { return std::abs(a - b) / std::max(std::abs(b), 1e-30); }

// A dim photo with one bright square patch of side `s` centred at (cx, cy).
Image patch_photo(int w, int h, int cx, int cy, int s, float dim, float bright) {
    Image img = test::solid(w, h, dim, dim, dim);
    for (int y = cy - s / 2; y < cy - s / 2 + s; ++y)
        for (int x = cx - s / 2; x < cx - s / 2 + s; ++x)
            for (int c = 0; c < 3; ++c) img.at(x, y, c) = bright;
    return img;
}

Image ellipse_matte(int w, int h, double rx, double ry) {
    Image m(w, h, 1);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            const double u = (x + 0.5 - 0.5 * w) / rx, v = (y + 0.5 - 0.5 * h) / ry;
            m.at(x, y) = u * u + v * v <= 1.0 ? 1.0f : 0.0f;
        }
    return m;
}

Image invert(const Image& m) {
    Image r(m.width(), m.height(), 1);
    for (std::size_t i = 0; i < m.pixel_count(); ++i) r.data()[i] = 1.0f - m.data()[i];
    return r;
}

bool finite(const LightRig& rig) {
    for (const Light& l : rig.lights)
        if (!std::isfinite(l.direction.x) || !std::isfinite(l.direction.y) || !std::isfinite(l.direction.z) ||
            !std::isfinite(l.colour.r) || !std::isfinite(l.colour.g) || !std::isfinite(l.colour.b))
            return false;
    return std::isfinite(rig.ambient.r) && std::isfinite(rig.ambient.g) && std::isfinite(rig.ambient.b);
}

}  // namespace

TEST_CASE("Lat-long and photo directions follow the documented mapping", "[lighting]") {
    auto near = [](P3 a, P3 b) { return length(a - b) < 1e-5f; };
    CHECK(near(latlong_direction(0.5f, 0.5f), {0, 0, -1}));   // map centre: into the scene
    CHECK(near(latlong_direction(0.5f, 0.0f), {0, -1, 0}));   // top row: up (image -y)
    CHECK(near(latlong_direction(0.5f, 1.0f), {0, 1, 0}));    // bottom row: down
    CHECK(near(latlong_direction(0.75f, 0.5f), {1, 0, 0}));   // right of centre: +x
    CHECK(near(latlong_direction(0.25f, 0.5f), {-1, 0, 0}));  // left of centre: -x
    CHECK(near(latlong_direction(0.0f, 0.5f), {0, 0, 1}));    // edges: toward the viewer
    // The photo: centre into the scene, left and right edges at -x / +x, top edge up.
    CHECK(near(photo_direction(400, 300, 200, 150), {0, 0, -1}));
    CHECK(near(photo_direction(400, 300, 0, 150), {-1, 0, 0}));
    CHECK(near(photo_direction(400, 300, 400, 150), {1, 0, 0}));
    CHECK(near(photo_direction(400, 300, 200, 0), {0, -1, 0}));
    // A narrower field of view: the photo's edge at 45 degrees from the view direction.
    EnvironmentOptions narrow;
    narrow.fov_x_deg = 90.0f;
    CHECK(angle_deg(photo_direction(400, 300, 400, 150, narrow), {0, 0, -1}) == Approx(45.0).margin(1e-3));

    // A photo red on its left half and blue on its right: the map is red toward -x (front and
    // mirrored back), blue toward +x.
    Image photo = test::solid(64, 48, 0, 0, 1);
    for (int y = 0; y < 48; ++y)
        for (int x = 0; x < 32; ++x) {
            photo.at(x, y, 0) = 1;
            photo.at(x, y, 2) = 0;
        }
    const Image env = background_environment(photo, nullptr, {});
    REQUIRE(env.width() == 256);
    REQUIRE(env.height() == 128);
    REQUIRE(env.channels() == 3);
    for (int x : {10, 40, 80, 120}) CHECK(env.at(x, 64, 0) == Approx(1.0f));  // phi < 0: x < 0
    for (int x : {136, 170, 220, 250}) CHECK(env.at(x, 64, 2) == Approx(1.0f));
    for (int x = 0; x < 128; ++x) CHECK(env.at(x, 64, 0) == env.at(255 - x, 64, 2));  // mirror symmetric
}

TEST_CASE("The brightest light points at a bright background patch", "[lighting]") {
    const int W = 256, H = 192;
    struct Case {
        const char* name;
        int cx, cy;
    };
    const Case cases[] = {{"upper left", 48, 40}, {"right", 224, 96}, {"bottom", 128, 170},
                          {"upper right", 200, 30}, {"left low", 20, 130}};
    for (const CutRule rule : {CutRule::Variance, CutRule::Median})
        for (const Case& c : cases) {
            const char* rule_name = rule == CutRule::Median ? "median" : "variance";
            INFO(c.name << " " << rule_name);
            // A small sun: 8 x 8 pixels of 200 on a background of 0.02.
            const Image photo = patch_photo(W, H, c.cx, c.cy, 8, 0.02f, 200.0f);
            const P3 expected = photo_direction(W, H, float(c.cx), float(c.cy));
            // The patch's share of the energy: the map with and without it.
            const Rgb with = environment_integral(background_environment(photo, nullptr));
            const Rgb without = environment_integral(background_environment(test::solid(W, H, 0.02f, 0.02f, 0.02f), nullptr));
            const double patch_share = 1.0 - lum(without) / lum(with);
            AutoLightOptions opt;
            opt.cut = rule;
            opt.ambient_fraction = 0.0f;
            const LightRig rig = estimate_lights(photo, nullptr, opt);
            REQUIRE(rig.lights.size() == 8);
            const double a = angle_to_either(rig.lights.front().direction, expected);
            double near = 0;  // energy of the lights within 15 degrees of the patch (or its mirror image)
            for (const Light& l : rig.lights)
                if (angle_to_either(l.direction, expected) < 15.0) near += lum(l.colour);
            near /= lum(rig_energy(rig));
            std::printf("patch %-12s %-8s: brightest light %5.2f deg from the patch (%4.1f %% of the energy); "
                        "lights within 15 deg: %4.1f %%; the patch: %4.1f %%\n",
                        c.name, rule_name, a, 100.0 * lum(rig.lights.front().colour) / lum(rig_energy(rig)),
                        100.0 * near, 100.0 * patch_share);
            if (rule == CutRule::Variance) {
                // The default: the cuts keep each copy of the patch whole.
                CHECK(a < 2.0);
                CHECK(near > 0.97 * patch_share);
            } else {
                // Median cut slices the patch into equal-energy regions that also take in some of the
                // dim background, which pulls their centroids away (by up to 14 degrees here).
                CHECK(a < 15.0);
                CHECK(near > 0.9 * patch_share);
            }
        }
}

TEST_CASE("A fainter patch needs more lights to be found exactly", "[lighting]") {
    // 8 x 8 pixels of 20 on 0.05: about a third of the energy. With 8 lights the region holding the
    // patch also holds much dim background, whose weight pulls the light off the patch; 32 lights
    // find it within a few degrees.
    const int W = 256, H = 192;
    const int cases[][2] = {{48, 40}, {224, 96}, {128, 170}, {200, 30}, {20, 130}};
    for (const CutRule rule : {CutRule::Variance, CutRule::Median})
        for (const int count : {8, 32}) {
            double worst = 0;
            for (const auto& c : cases) {
                const Image photo = patch_photo(W, H, c[0], c[1], 8, 0.05f, 20.0f);
                AutoLightOptions opt;
                opt.cut = rule;
                opt.count = count;
                const LightRig rig = estimate_lights(photo, nullptr, opt);
                worst = std::max(worst, angle_to_either(rig.lights.front().direction,
                                                        photo_direction(W, H, float(c[0]), float(c[1]))));
            }
            std::printf("faint patch, %-8s %2d lights: brightest light at most %5.2f deg from the patch\n",
                        rule == CutRule::Median ? "median" : "variance", count, worst);
            if (count == 32) CHECK(worst < (rule == CutRule::Variance ? 2.0 : 5.0));
        }
}

TEST_CASE("Median cut conserves the energy of the environment", "[lighting]") {
    // A uniform map integrates to 4 pi exactly.
    const Image one(64, 32, 3, 1.0f);
    const Rgb i1 = environment_integral(one);
    CHECK(rel(i1.r, 4 * kPi) < 1e-6);
    CHECK(rel(i1.b, 4 * kPi) < 1e-6);

    const Image cat = read_image(test::example_path("cat_chelsea.png"));
    const Image patch = patch_photo(256, 192, 60, 50, 10, 0.05f, 20.0f);
    double worst = 0;
    for (const Image* photo : {&cat, &patch}) {
        const Image env = background_environment(*photo, nullptr, {});
        const Rgb total = environment_integral(env);
        for (const CutRule rule : {CutRule::Median, CutRule::Variance})
            for (int count : {1, 2, 3, 8, 13, 32}) {
                const LightRig rig = median_cut(env, count, rule);
                CHECK(rig.lights.size() == std::size_t(count));
                CHECK(rig.ambient == Rgb{});
                const Rgb e = rig_energy(rig);
                const double d = std::max({rel(e.r, total.r), rel(e.g, total.g), rel(e.b, total.b)});
                worst = std::max(worst, d);
                CHECK(d < 1e-4);
                for (std::size_t i = 1; i < rig.lights.size(); ++i)  // brightest first
                    CHECK(lum(rig.lights[i - 1].colour) >= lum(rig.lights[i].colour));
                for (const Light& l : rig.lights) CHECK(length(l.direction) == Approx(1.0f).margin(1e-5));
            }
        // Ambient takes its share, the total stays.
        for (const float frac : {0.0f, 0.25f, 1.0f}) {
            AutoLightOptions opt;
            opt.ambient_fraction = frac;
            const LightRig rig = estimate_lights(*photo, nullptr, opt);
            const Rgb e = rig_energy(rig);
            const double d = std::max({rel(e.r, total.r), rel(e.g, total.g), rel(e.b, total.b)});
            worst = std::max(worst, d);
            CHECK(d < 1e-4);
            CHECK(4 * kPi * rig.ambient.g == Approx(frac * total.g).epsilon(1e-5).margin(1e-9));
        }
    }
    std::printf("energy conservation: worst relative error %.3g\n", worst);
}

TEST_CASE("Median cut of a map with a single pixel source still conserves energy", "[lighting]") {
    Image env(32, 16, 3, 0.0f);
    env.at(5, 3, 0) = env.at(5, 3, 1) = env.at(5, 3, 2) = 100.0f;
    const Rgb total = environment_integral(env);
    for (int count : {1, 4, 64, 4096}) {
        const LightRig rig = median_cut(env, count);
        CHECK(rig.lights.size() <= std::size_t(count));
        CHECK(rel(rig_energy(rig).g, total.g) < 1e-5);
        CHECK(angle_deg(rig.lights.front().direction, latlong_direction(5.5f / 32, 3.5f / 16)) < 0.05);
    }
}

TEST_CASE("The hole of the object is filled from the background", "[lighting]") {
    const int W = 256, H = 192;
    // Background 0.1, a central ellipse object 50 times brighter.
    const Image matte = ellipse_matte(W, H, 60, 50);
    Image photo = test::solid(W, H, 0.1f, 0.1f, 0.1f);
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x)
            if (matte.at(x, y) >= 0.5f)
                for (int c = 0; c < 3; ++c) photo.at(x, y, c) = 5.0f;
    const Image background = invert(matte);

    const Image env = background_environment(photo, &background, {});
    float mx = 0, mn = 1e9f;
    for (std::size_t i = 0; i < env.value_count(); ++i) {
        mx = std::max(mx, env.data()[i]);
        mn = std::min(mn, env.data()[i]);
    }
    CHECK(mx == Approx(0.1f).epsilon(1e-5));
    CHECK(mn == Approx(0.1f).epsilon(1e-5));
    CHECK(rel(environment_integral(env).g, 0.1 * 4 * kPi) < 1e-5);

    // No light is brighter than twice the mean; without the matte the object is the brightest light.
    const LightRig rig = estimate_lights(photo, &background);
    REQUIRE(rig.lights.size() == 8);
    const double mean = (lum(rig_energy(rig)) - 4 * kPi * lum(rig.ambient)) / 8.0;
    CHECK(lum(rig.lights.front().colour) < 2.0 * mean);
    const LightRig unmasked = estimate_lights(photo, nullptr);
    CHECK(lum(unmasked.lights.front().colour) > 5.0 * lum(rig.lights.front().colour));
    CHECK(angle_to_either(unmasked.lights.front().direction, {0, 0, -1}) < 30.0);

    // Alpha weighs the pixels: transparent ones are holes too, half-transparent ones count half
    // (their colour is premultiplied).
    Image rgba = test::solid(W, H, 0.3f, 0.3f, 0.3f);
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            const float a = x < W / 3 ? 0.0f : (y < H / 2 ? 0.5f : 1.0f);
            for (int c = 0; c < 3; ++c) rgba.at(x, y, c) = a > 0 ? a * 0.3f : 9.0f;  // junk under alpha 0
            rgba.at(x, y, 3) = a;
        }
    const Image env_a = background_environment(rgba, nullptr, {});
    float dev = 0;
    for (std::size_t i = 0; i < env_a.value_count(); ++i) dev = std::max(dev, std::abs(env_a.data()[i] - 0.3f));
    CHECK(dev < 1e-5f);

    // background_from_mattes: outside every matte.
    const Image second = ellipse_matte(W, H, 10, 90);
    const Image bg2 = background_from_mattes({&matte, &second});
    CHECK(bg2.at(0, 0) == 1.0f);
    CHECK(bg2.at(W / 2, H / 2) == 0.0f);
    CHECK(bg2.at(W / 2, 10) == 0.0f);  // in the tall ellipse only
    CHECK(background_from_mattes({&matte}) == background);
}

TEST_CASE("A background with a gradient fills the hole smoothly", "[lighting]") {
    // Brightness rising to the right; the object covers the middle third. The filled map keeps
    // rising across the hole (push-pull interpolates, it does not copy the object).
    const int W = 300, H = 150;
    Image photo(W, H, 4);
    Image bg(W, H, 1, 1.0f);
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            const float v = 0.1f + float(x) / W;
            const bool object = x >= 100 && x < 200;
            for (int c = 0; c < 3; ++c) photo.at(x, y, c) = object ? 0.0f : v;
            photo.at(x, y, 3) = 1.0f;
            if (object) bg.at(x, y) = 0.0f;
        }
    const Image env = background_environment(photo, &bg, {});
    const int y = 64;
    CHECK(env.at(64, y, 1) == Approx(0.1f).margin(0.005));   // the photo's left edge
    CHECK(env.at(191, y, 1) == Approx(1.1f).margin(0.005));  // its right edge
    for (int x = 104; x < 152; ++x) CHECK(env.at(x, y, 1) >= env.at(x - 8, y, 1) - 1e-4f);
    CHECK(env.at(128, y, 1) > 0.3f);
    CHECK(env.at(128, y, 1) < 0.9f);
}

TEST_CASE("Document lights combine automatic and manual lights", "[lighting]") {
    const Image photo = patch_photo(128, 96, 30, 20, 6, 0.05f, 10.0f);
    LightSettings s;
    s.auto_count = 4;
    s.auto_gain = 1.5f;
    s.manual = {DirectionalLight{{0, 0, 2}, {1.0f, 0.5f, 0.25f}, 2.0f},
                DirectionalLight{{-3, -4, 0}, {1, 1, 1}, 1.0f}};

    s.mode = LightMode::Manual;
    const LightRig manual = document_lights(s, Image{}, nullptr);  // the photo is not read
    REQUIRE(manual.lights.size() == 2);
    CHECK(manual.ambient == Rgb{});
    CHECK(length(manual.lights[0].direction - P3{0, 0, 1}) < 1e-6f);
    CHECK(length(manual.lights[1].direction - P3{-0.6f, -0.8f, 0}) < 1e-6f);
    CHECK(manual.lights[0].colour.r == Approx(2.0 * kPi));
    CHECK(manual.lights[0].colour.g == Approx(kPi));
    CHECK(manual.lights[0].colour.b == Approx(0.5 * kPi));

    s.mode = LightMode::Auto;
    const LightRig aut = document_lights(s, photo, nullptr);
    AutoLightOptions opt;
    opt.count = 4;
    opt.gain = 1.5f;
    opt.shared_colour = true;
    CHECK(aut == estimate_lights(photo, nullptr, opt));
    CHECK(aut.lights.size() == 4);
    CHECK(aut.ambient.g > 0.0f);

    s.mode = LightMode::Both;
    const LightRig both = document_lights(s, photo, nullptr);
    REQUIRE(both.lights.size() == 6);
    for (std::size_t i = 0; i < 4; ++i) CHECK(both.lights[i] == aut.lights[i]);
    // The manual lights of "both" are the artist's, on top of the photo's (Light::added).
    for (std::size_t i = 0; i < 2; ++i) {
        CHECK(both.lights[4 + i].added);
        CHECK_FALSE(manual.lights[i].added);
        CHECK(both.lights[4 + i].direction == manual.lights[i].direction);
        CHECK(both.lights[4 + i].colour == manual.lights[i].colour);
    }
    CHECK(photo_lights(both) == aut);
    CHECK(both.ambient == aut.ambient);

    // A background that covers almost nothing of the photo (a subject filling the frame) tells
    // nothing of the lights: neutral ones stand in, white, with the energy the photo would give.
    {
        Image bg(photo.width(), photo.height(), 1, 0.0f);
        for (int x = 0; x < photo.width() / 50; ++x) bg.at(x, 0) = 1.0f;  // a sliver
        LightSettings a = s;
        a.mode = LightMode::Auto;
        const LightRig n = document_lights(a, photo, &bg);
        CHECK(n.neutral);
        REQUIRE(n.lights.size() == 3);
        for (const Light& l : n.lights) CHECK(l.colour.r == l.colour.g);
        CHECK(n.lights[0].direction.z > 0.0f);  // the key in front
        CHECK(n.lights[2].direction.z < 0.0f);  // the rim behind
        const Rgb ne = rig_energy(n), ae = rig_energy(aut);
        CHECK(luminance_of(ne.r, ne.g, ne.b) == Approx(luminance_of(ae.r, ae.g, ae.b)).epsilon(0.02));
        // Half the photo as background: estimated as before.
        for (int y = 0; y < photo.height(); ++y)
            for (int x = 0; x < photo.width() / 2; ++x) bg.at(x, y) = 1.0f;
        CHECK_FALSE(document_lights(a, photo, &bg).neutral);
    }

    // The ambient scale.
    s.ambient = 0.0f;
    CHECK(document_lights(s, photo, nullptr).ambient == Rgb{});
    s.ambient = 2.0f;
    CHECK(document_lights(s, photo, nullptr).ambient.g == Approx(2.0f * aut.ambient.g));

    // Bad manual lights.
    s.mode = LightMode::Manual;
    s.manual = {DirectionalLight{{0, 0, 0}, {1, 1, 1}, 1.0f}};
    CHECK_THROWS_AS(document_lights(s, photo, nullptr), UsageError);
    s.manual = {DirectionalLight{{0, 0, 1}, {1, 1, 1}, -1.0f}};
    CHECK_THROWS_AS(document_lights(s, photo, nullptr), UsageError);
    s.manual = {DirectionalLight{{0, 0, 1}, {1, 1, 1}, 1.0f}};
    s.ambient = -1.0f;  // only the automatic rig has an ambient to scale
    CHECK_NOTHROW(document_lights(s, photo, nullptr));
    s.mode = LightMode::Both;
    CHECK_THROWS_AS(document_lights(s, photo, nullptr), UsageError);
}

TEST_CASE("The light gain scales the estimated energy linearly", "[lighting]") {
    const Image cat = read_image(test::example_path("cat_chelsea.png"));
    AutoLightOptions opt;
    const LightRig base = estimate_lights(cat, nullptr, opt);
    for (const float gain : {0.5f, 2.5f, 10.0f}) {
        opt.gain = gain;
        const LightRig g = estimate_lights(cat, nullptr, opt);
        REQUIRE(g.lights.size() == base.lights.size());
        for (std::size_t i = 0; i < g.lights.size(); ++i) {
            CHECK(g.lights[i].direction == base.lights[i].direction);
            CHECK(g.lights[i].colour.g == Approx(gain * base.lights[i].colour.g).epsilon(1e-6));
        }
        CHECK(g.ambient.r == Approx(gain * base.ambient.r).epsilon(1e-6));
        CHECK(rig_energy(g).g == Approx(gain * rig_energy(base).g).epsilon(1e-5));
    }
    opt.gain = 0.0f;
    const LightRig off = estimate_lights(cat, nullptr, opt);
    CHECK(off.lights.empty());  // zero lights are dropped
    CHECK(off.ambient == Rgb{});
}

TEST_CASE("Bad light parameters are usage errors", "[lighting]") {
    const Image photo = test::solid(32, 24, 0.5f, 0.5f, 0.5f);
    const Image env = background_environment(photo, nullptr, {});
    for (int count : {0, -1, -8, 4097}) {
        INFO("count " << count);
        CHECK_THROWS_AS(median_cut(env, count), UsageError);
        AutoLightOptions opt;
        opt.count = count;
        CHECK_THROWS_AS(estimate_lights(photo, nullptr, opt), UsageError);
        LightSettings s;
        s.auto_count = count;
        CHECK_THROWS_AS(document_lights(s, photo, nullptr), UsageError);
    }
    try {
        median_cut(env, 0);
        FAIL("no error");
    } catch (const UsageError& e) {
        CHECK(std::string(e.what()) == "median cut: the number of lights must be in 1..4096, got 0");
    }
    AutoLightOptions opt;
    opt.gain = -1.0f;
    CHECK_THROWS_AS(estimate_lights(photo, nullptr, opt), UsageError);
    opt.gain = NAN;
    CHECK_THROWS_AS(estimate_lights(photo, nullptr, opt), UsageError);
    opt = {};
    opt.ambient_fraction = 1.5f;
    CHECK_THROWS_AS(estimate_lights(photo, nullptr, opt), UsageError);
    for (int w : {0, 6, 130, 100000}) {
        EnvironmentOptions e;
        e.width = w;
        CHECK_THROWS_AS(background_environment(photo, nullptr, e), UsageError);
    }
    EnvironmentOptions e;
    e.fov_y_deg = 0.0f;
    CHECK_THROWS_AS(background_environment(photo, nullptr, e), UsageError);
    e.fov_y_deg = 181.0f;
    CHECK_THROWS_AS(background_environment(photo, nullptr, e), UsageError);
    const Image wrong(10, 10, 1, 1.0f);
    CHECK_THROWS_AS(background_environment(photo, &wrong, {}), UsageError);
    const Image two(32, 24, 2, 1.0f);
    CHECK_THROWS_AS(background_environment(photo, &two, {}), UsageError);
    CHECK_THROWS_AS(background_environment(Image{}, nullptr, {}), UsageError);
    CHECK_THROWS_AS(median_cut(Image{}, 8), UsageError);
    CHECK_THROWS_AS(median_cut(Image(8, 4, 2), 8), UsageError);
    CHECK_THROWS_AS(background_from_mattes({}), UsageError);
}

TEST_CASE("Lights are deterministic across runs and thread counts", "[lighting]") {
    const Image cat = read_image(test::example_path("cat_chelsea.png"));
    const Image bg = invert(ellipse_matte(cat.width(), cat.height(), 120, 110));
    for (const CutRule rule : {CutRule::Median, CutRule::Variance}) {
        AutoLightOptions opt;
        opt.cut = rule;
        opt.count = 12;
        const LightRig a = estimate_lights(cat, &bg, opt);
        const LightRig b = estimate_lights(cat, &bg, opt);
        CHECK(a == b);
        ThreadLimit one(1);
        CHECK(estimate_lights(cat, &bg, opt) == a);
        CHECK(finite(a));
    }
}

TEST_CASE("Black photos give no light and no NaN", "[lighting]") {
    const Image black(64, 48, 4, 0.0f);
    const LightRig rig = estimate_lights(black, nullptr);
    CHECK(rig.lights.empty());
    CHECK(rig.ambient == Rgb{});
    const Image env = background_environment(black, nullptr, {});
    const LightRig cut = median_cut(env, 8);
    REQUIRE(cut.lights.size() == 8);
    CHECK(finite(cut));
    CHECK(rig_energy(cut) == Rgb{});
    // No background pixel at all: a black map, no lights.
    const Image photo = test::solid(64, 48, 1, 1, 1);
    const Image none(64, 48, 1, 0.0f);
    const LightRig empty = estimate_lights(photo, &none);
    CHECK(empty.lights.empty());
    CHECK(finite(empty));
    // NaN, infinite and negative pixels count as black.
    Image bad = test::solid(64, 48, 0.2f, 0.2f, 0.2f);
    bad.at(3, 3, 0) = NAN;
    bad.at(4, 3, 1) = INFINITY;
    bad.at(5, 3, 2) = -7.0f;
    bad.at(6, 3, 3) = NAN;
    const LightRig r2 = estimate_lights(bad, nullptr);
    CHECK(finite(r2));
    CHECK(r2.lights.size() == 8);
}

TEST_CASE("Real photos give finite lights that conserve energy", "[lighting]") {
    for (const char* name : {"cat_chelsea.png", "coffee_cup.png"}) {
        INFO(name);
        const Image photo = read_image(test::example_path(name));
        const Image bg = invert(ellipse_matte(photo.width(), photo.height(), 0.3 * photo.width(), 0.35 * photo.height()));
        for (const Image* b : {static_cast<const Image*>(nullptr), &bg}) {
            const LightRig rig = estimate_lights(photo, b);
            CHECK(finite(rig));
            CHECK(rig.lights.size() == 8);
            const Rgb total = environment_integral(background_environment(photo, b, {}));
            CHECK(rel(rig_energy(rig).g, total.g) < 1e-4);
            std::printf("%s (%s): %zu lights, brightest (%.2f %.2f %.2f) colour (%.3f %.3f %.3f), ambient (%.4f %.4f %.4f)\n",
                        name, b ? "central ellipse" : "whole image", rig.lights.size(), rig.lights[0].direction.x,
                        rig.lights[0].direction.y, rig.lights[0].direction.z, rig.lights[0].colour.r,
                        rig.lights[0].colour.g, rig.lights[0].colour.b, rig.ambient.r, rig.ambient.g, rig.ambient.b);
        }
    }
}

TEST_CASE("A 3 MP photo gives its full set of lights", "[lighting]") {
    // Speed is measured in tests/bench, not here; this checks the large-photo path (downsampling).
    const Image photo = patch_photo(2000, 1500, 400, 300, 60, 0.05f, 20.0f);
    const LightRig rig = estimate_lights(photo, nullptr);
    CHECK(rig.lights.size() == 8);
    const Rgb e = rig_energy(rig);
    CHECK(e.r > 0.0f);
}

TEST_CASE("Lights of one colour: each keeps its direction and strength and takes the background's overall colour", "[lighting]") {
    // A background green on the left, blue on the right, a bright warm patch at the top: the
    // lights of each side take that side's colour unless they share the whole's.
    Image photo(128, 96, 3);
    for (int y = 0; y < 96; ++y)
        for (int x = 0; x < 128; ++x) {
            float* p = photo.pixel(x, y);
            const bool left = x < 64;
            p[0] = left ? 0.05f : 0.06f, p[1] = left ? 0.30f : 0.10f, p[2] = left ? 0.05f : 0.40f;
            if (std::abs(x - 64) < 6 && std::abs(y - 12) < 6) p[0] = 4.0f, p[1] = 3.0f, p[2] = 2.0f;
        }
    AutoLightOptions opt;
    opt.count = 8;
    const LightRig own = estimate_lights(photo, nullptr, opt);
    opt.shared_colour = true;
    const LightRig one = estimate_lights(photo, nullptr, opt);
    REQUIRE(one.lights.size() == own.lights.size());
    REQUIRE(own.lights.size() >= 4);
    auto chroma = [](Rgb c) {
        const double s = double(c.r) + c.g + c.b;
        return std::pair<double, double>{c.r / s, c.g / s};
    };
    double own_spread = 0;
    const auto first = chroma(one.lights[0].colour);
    for (std::size_t i = 0; i < one.lights.size(); ++i) {
        const Light &a = own.lights[i], &b = one.lights[i];
        CHECK(length(a.direction - b.direction) < 1e-6f);
        CHECK(luminance_of(b.colour.r, b.colour.g, b.colour.b) == Approx(luminance_of(a.colour.r, a.colour.g, a.colour.b)).epsilon(1e-4));
        const auto c = chroma(b.colour), o = chroma(a.colour), o0 = chroma(own.lights[0].colour);
        CHECK(c.first == Approx(first.first).margin(1e-5));
        CHECK(c.second == Approx(first.second).margin(1e-5));
        own_spread = std::max(own_spread, std::hypot(o.first - o0.first, o.second - o0.second));
    }
    CHECK(own_spread > 0.1);  // the lights had colours of their own before
    CHECK(one.ambient == own.ambient);
}
