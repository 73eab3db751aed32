// The final render: registration, exactness outside the fur, sub-pixel hair, shadows, determinism.
#include <catch2/catch.hpp>
#include <cmath>
#include <vector>

#include "pelt/error.hpp"
#include "pelt/groom.hpp"
#include "pelt/parallel.hpp"
#include "pelt/render.hpp"
#include "test_support.hpp"

using namespace pelt;

namespace {

using pelt::test::add_hair;

// A photo with some texture, so "unchanged" is a real check.
Image textured_photo(int w, int h) {
    Image p(w, h, 4);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            float* q = &p.at(x, y, 0);
            q[0] = 0.2f + 0.3f * float((x * 7 + y * 3) % 11) / 11.0f;
            q[1] = 0.25f + 0.2f * float(y) / float(h);
            q[2] = 0.3f;
            q[3] = 1.0f;
        }
    return p;
}

// 200 short straight hairs on a grid over a 70 x 50 picture, of slowly growing widths.
Groom hair_grid() {
    Groom g;
    for (int i = 0; i < 200; ++i) {
        const float x = 10.5f + float(i % 20) * 2.5f, y = 10.5f + float(i / 20) * 3.0f;
        add_hair(g, {x, y, 1.0f}, {x + 4.0f, y + 3.0f, 5.0f}, 0.3f + 0.002f * float(i));
    }
    return g;
}

// A dense patch of hairs standing up 12 px in the middle of a 96 x 96 picture, x and y in [36, 60].
Groom standing_patch() {
    Groom g;
    for (int j = 0; j < 24; ++j)
        for (int i = 0; i < 24; ++i) {
            const float x = 36.5f + float(i), y = 36.5f + float(j);
            add_hair(g, {x, y, 0.0f}, {x + 0.2f, y + 0.1f, 12.0f}, 0.5f);
        }
    return g;
}

// The mean luminance of two renders a and b (RGB or RGBA) and their Monte Carlo noise, the std
// of their difference over sqrt 2, 2 px in from the border, where `where`'s alpha (null:
// everywhere) is over a twentieth.
void mean_and_noise(const Image& a, const Image& b, const Image* where, double& mean, double& noise) {
    double sum = 0, diff2 = 0;
    std::size_t n = 0;
    for (int y = 2; y < a.height() - 2; ++y)
        for (int x = 2; x < a.width() - 2; ++x) {
            if (where && !(where->at(x, y, 3) > 0.05f)) continue;
            const float la = luminance_of(a.at(x, y, 0), a.at(x, y, 1), a.at(x, y, 2));
            const float lb = luminance_of(b.at(x, y, 0), b.at(x, y, 1), b.at(x, y, 2));
            sum += la + lb;
            diff2 += double(la - lb) * double(la - lb);
            ++n;
        }
    mean = n ? sum / double(2 * n) : 0.0;
    noise = n ? std::sqrt(diff2 / double(n) / 2.0) : 0.0;
}

LightRig one_light(P3 dir) {
    LightRig r;
    r.lights.push_back({normalize(dir), {1.0f, 1.0f, 1.0f}});
    r.ambient = {0.05f, 0.05f, 0.05f};
    return r;
}

}  // namespace

TEST_CASE("A hair appears exactly where it grows (orthographic registration)", "[render]") {
    const int w = 64, h = 48;
    Image photo = textured_photo(w, h), depth(w, h, 1, 0.0f);
    Groom g;
    add_hair(g, {20.5f, 30.5f, 0.5f}, {40.5f, 30.5f, 0.5f}, 0.6f);
    RenderOptions opt;
    opt.samples_per_pixel = 16;
    const RenderResult r = render(photo, depth, g, one_light({0, -1, 1}), opt);
    for (int x = 22; x <= 38; ++x) CHECK(r.fur.at(x, 30, 3) > 0.5f);  // row 30 holds the hair
    for (int x = 0; x < w; ++x) CHECK(r.fur.at(x, 34, 3) == 0.0f);      // four rows away: nothing
    CHECK(r.fur.at(10, 30, 3) == 0.0f);
    CHECK(r.fur.at(50, 30, 3) == 0.0f);
    // Its coverage: width 1.2 px over 20 px, spread by the tent filter but conserved.
    double cov = 0;
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) cov += r.fur.at(x, y, 3);
    CHECK(cov == Approx(1.2 * 20.0).epsilon(0.12));
}

TEST_CASE("Pixels with no fur and no fur shadow equal the photo exactly", "[render]") {
    const int w = 80, h = 60;
    Image photo = textured_photo(w, h), depth(w, h, 1, 2.0f);
    Groom g;
    for (int i = 0; i < 30; ++i) add_hair(g, {30.5f + i * 0.3f, 20.5f, 2.0f}, {32.5f + i * 0.3f, 30.5f, 6.0f}, 0.4f);
    const RenderResult r = render(photo, depth, g, one_light({-1, -1, 1}), RenderOptions{});
    std::size_t unchanged = 0, furred = 0;
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            if (r.fur.at(x, y, 3) == 0.0f && r.shadow.at(x, y) == 1.0f) {
                for (int c = 0; c < 4; ++c) REQUIRE(r.composite.at(x, y, c) == photo.at(x, y, c));
                ++unchanged;
            } else {
                ++furred;
            }
        }
    CHECK(unchanged > std::size_t(w * h * 3 / 4));
    CHECK(furred > 20);
}

TEST_CASE("Thin hair neither vanishes nor aliases: coverage follows its true width", "[render]") {
    const int w = 64, h = 32;
    Image photo = textured_photo(w, h), depth(w, h, 1, 0.0f);
    for (float width : {0.1f, 0.25f, 1.0f}) {
        Groom g;
        add_hair(g, {10.3f, 16.37f, 0.5f}, {54.3f, 16.61f, 0.5f}, 0.5f * width);  // not pixel aligned
        RenderOptions opt;
        opt.samples_per_pixel = 16;
        const RenderResult r = render(photo, depth, g, one_light({0, 0, 1}), opt);
        double cov = 0;
        for (int y = 0; y < h; ++y)
            for (int x = 0; x < w; ++x) cov += r.fur.at(x, y, 3);
        CAPTURE(width, cov);
        CHECK(cov == Approx(width * 44.0).epsilon(0.15));
    }
}

TEST_CASE("Fur casts its shadow on the photo away from the light", "[render]") {
    const int w = 96, h = 96;
    Image photo = textured_photo(w, h), depth(w, h, 1, 0.0f);
    const Groom g = standing_patch();
    // Light from the upper left, low: the shadow falls to the lower right.
    const RenderResult r = render(photo, depth, g, one_light({-1, -1, 0.6f}), RenderOptions{});
    CHECK(r.shadow.at(70, 70) < 0.5f);   // in the shadow, beside the patch
    CHECK(r.shadow.at(30, 30) == 1.0f);  // on the lit side
    CHECK(r.shadow.at(5, 90) == 1.0f);   // far away
    CHECK(r.composite.at(70, 70, 0) < photo.at(70, 70, 0));
}

// Issue 30 section 5: where the photo already shows the animal (the outline, its matte), what its
// fur shadows is in the photo; outside the outline the photo takes the shadow only of the hairs
// that reach past it.
TEST_CASE("Outside the photo's outline only the fur past it shadows the photo", "[render][shadow]") {
    const int w = 96, h = 96;
    Image photo = textured_photo(w, h), depth(w, h, 1, 0.0f);
    const Groom g = standing_patch();  // its outline covers it (or only a quarter of it)
    const LightRig rig = one_light({-1, -1, 0.6f});
    RenderOptions opt;
    const RenderResult all = render(photo, depth, g, rig, opt);
    Image outline(w, h, 1, 0.0f);
    for (int y = 36; y < 61; ++y)
        for (int x = 36; x < 61; ++x) outline.at(x, y) = 1.0f;
    opt.shadow_outline = &outline;
    const RenderResult past = render(photo, depth, g, rig, opt);
    // Beside the patch, outside its outline: the shadow its hairs cast there is the photo's own.
    CHECK(all.shadow.at(70, 70) < 0.5f);
    CHECK(past.shadow.at(70, 70) == 1.0f);
    CHECK(past.composite.at(70, 70, 0) == photo.at(70, 70, 0));
    // Inside the outline (under the fur) the shadow is as before; the fur itself is unchanged.
    CHECK(past.shadow.at(48, 48) == all.shadow.at(48, 48));
    CHECK(past.fur == all.fur);
    // A patch whose outline is smaller than its fur: the hairs past the outline still shadow.
    Image small(w, h, 1, 0.0f);
    for (int y = 36; y < 48; ++y)
        for (int x = 36; x < 48; ++x) small.at(x, y) = 1.0f;
    opt.shadow_outline = &small;
    CHECK(render(photo, depth, g, rig, opt).shadow.at(70, 70) < 0.5f);
}

TEST_CASE("The render is identical for 1 and N threads", "[render][determinism]") {
    const int w = 70, h = 50;
    Image photo = textured_photo(w, h), depth(w, h, 1, 1.0f);
    const Groom g = hair_grid();
    LightRig rig = one_light({-1, -1, 1});
    rig.lights.push_back({normalize(P3{1, 0, 1}), {0.5f, 0.4f, 0.3f}});
    RenderResult a, b;
    {
        ThreadLimit one(1);
        a = render(photo, depth, g, rig, RenderOptions{});
    }
    {
        ThreadLimit two(2);
        b = render(photo, depth, g, rig, RenderOptions{});
    }
    CHECK(a.composite == b.composite);
    CHECK(a.fur == b.fur);
    CHECK(a.shadow == b.shadow);
}

// The 70 x 50 textured photo on a flat depth, the hair grid on it lit from the upper left, 4 spp.
struct GridScene {
    Image photo = textured_photo(70, 50), depth = Image(70, 50, 1, 1.0f);
    Groom g = hair_grid();
    LightRig rig = one_light({-1, -1, 1});
    RenderOptions opt = [] {
        RenderOptions o;
        o.samples_per_pixel = 4;
        return o;
    }();
};

namespace {
// A region's render: the whole render's pixels there, bit for bit, and outside it nothing
// rendered (the fur and composite 0, the shadow 1).
void check_region_of(const RenderResult& whole, const RenderResult& part, const PixelRegion& rg) {
    const RenderResult cut = crop_result(part, rg);
    CHECK(cut.composite == crop(whole.composite, rg.x, rg.y, rg.width, rg.height));
    CHECK(cut.fur == crop(whole.fur, rg.x, rg.y, rg.width, rg.height));
    CHECK(cut.shadow == crop(whole.shadow, rg.x, rg.y, rg.width, rg.height));
    CHECK(cut.composite.width() == rg.width);
    CHECK(cut.composite.height() == rg.height);
    std::size_t outside_nonzero = 0;
    for (int y = 0; y < part.fur.height(); ++y)
        for (int x = 0; x < part.fur.width(); ++x)
            if (!rg.contains(x, y) && (part.fur.at(x, y, 3) != 0.0f || part.composite.at(x, y, 0) != 0.0f || part.shadow.at(x, y) != 1.0f))
                ++outside_nonzero;
    CHECK(outside_nonzero == 0);
}
}  // namespace

TEST_CASE("A region renders exactly the whole render's pixels there, and nothing else", "[render][determinism]") {
    const int w = 70, h = 50;
    auto [photo, depth, g, rig, opt] = GridScene{};
    const RenderResult whole = render(photo, depth, g, rig, opt);
    // A region that cuts the render's tiles anywhere, and one that is the whole picture.
    opt.region = {13, 7, 37, 29};
    const RenderResult part = render(photo, depth, g, rig, opt);
    check_region_of(whole, part, opt.region);
    CHECK(part.primary_rays < whole.primary_rays);
    opt.region = {0, 0, w, h};
    CHECK(render(photo, depth, g, rig, opt).composite == whole.composite);
    // A region outside the picture is refused, saying so.
    opt.region = {60, 0, 11, 10};
    CHECK_THROWS_WITH(render(photo, depth, g, rig, opt), Catch::Contains("does not lie inside the 70x50 picture"));
    CHECK_THROWS_AS(crop(whole.fur, 0, 0, 71, 1), UsageError);
}

TEST_CASE("A render matched to the plate changes only the fur, and a region is the whole render's", "[render][determinism][plate]") {
    const int w = 70, h = 50;
    auto [photo, depth, g, rig, opt] = GridScene{};
    const RenderResult plain = render(photo, depth, g, rig, opt);
    opt.match_plate = true;
    opt.plate.blur_px = 1.5f, opt.plate.chroma_blur_px = 1.0f, opt.plate.grain = 0.01f, opt.plate.chroma_grain = 0.004f;
    const RenderResult whole = render(photo, depth, g, rig, opt);
    CHECK(whole.plate_matched);
    // The fur's colour changed, its coverage and shadow did not; a pixel without fur is the same.
    std::size_t changed = 0;
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            REQUIRE(whole.fur.at(x, y, 3) == plain.fur.at(x, y, 3));
            REQUIRE(whole.shadow.at(x, y) == plain.shadow.at(x, y));
            changed += whole.fur.at(x, y, 0) != plain.fur.at(x, y, 0);
            if (plain.fur.at(x, y, 3) == 0.0f)
                for (int c = 0; c < 4; ++c) REQUIRE(whole.composite.at(x, y, c) == plain.composite.at(x, y, c));
        }
    CHECK(changed > std::size_t(w * h / 4));
    // A region cutting the tiles anywhere gets the whole render's bits, and nothing outside it.
    opt.region = {13, 7, 37, 29};
    check_region_of(whole, render(photo, depth, g, rig, opt), opt.region);
    // The colour calibration's lattice passes (pixel_step > 1) are left as rendered.
    opt.region = {};
    opt.pixel_step = 2;
    CHECK_FALSE(render(photo, depth, g, rig, opt).plate_matched);
}

TEST_CASE("Rendering a groom in place gives the same pixels as rendering a copy", "[render][memory]") {
    auto [photo, depth, g, rig, opt] = GridScene{};
    opt.min_width = 1.2f;  // most of the grid's hairs are thinner: widened, and made transparent
    const RenderResult copied = render(photo, depth, g, rig, opt);
    Groom scratch = g;
    opt.scratch_groom = &scratch;
    const RenderResult in_place = render(photo, depth, scratch, rig, opt);
    CHECK(in_place.composite == copied.composite);
    CHECK(in_place.fur == copied.fur);
    CHECK(in_place.shadow == copied.shadow);
    CHECK(in_place.dual_scale == copied.dual_scale);
    // Lent, not given up: the radii as grown are back once the render is done, and the groom
    // renders in place again to the same pixels.
    CHECK(scratch == g);
    CHECK(render(photo, depth, scratch, rig, opt).composite == copied.composite);
    CHECK(scratch == g);
    // And when the render is cancelled part way (it throws from inside the tiles).
    TaskControl control;
    control.on_progress = [&](float f) {
        if (f > 0.2f) control.cancel();
    };
    opt.control = &control;
    CHECK_THROWS_AS(render(photo, depth, scratch, rig, opt), CancelledError);
    CHECK(scratch == g);
    opt.control = nullptr;
    // A groom that is not the one rendered is left alone.
    Groom other = g;
    opt.scratch_groom = &other;
    CHECK(render(photo, depth, g, rig, opt).composite == copied.composite);
    CHECK(other == g);
}

// Issue 15 section 1: the colour calibration's passes share one scene (RenderReuse) and render a
// lattice of the pixels on big pictures (pixel_step); neither may change a pixel it renders.
TEST_CASE("A kept scene renders the same pixels as a new one, and a lattice the whole render's pixels", "[render][memory]") {
    const int w = 70, h = 50;
    auto [photo, depth, g, rig, opt] = GridScene{};
    opt.min_width = 1.2f;
    opt.layer_undercoat = {1};  // reads the radii as grown, which a kept lent scene has widened
    Groom scratch = g;
    RenderReuse reuse;
    opt.scratch_groom = &scratch;
    opt.reuse = &reuse;
    const RenderResult first = render(photo, depth, scratch, rig, opt);
    CHECK(reuse.builds() == 1);
    CHECK(reuse.holds(scratch));
    // The colours and lights change between renders (the calibration's passes); the scene stays.
    for (std::size_t i = 0; i < scratch.size(); ++i) scratch.root_colour[i] = pack_colour({0.8f, 0.3f, 0.1f});
    rig.lights[0].colour = {2.0f, 1.5f, 1.0f};
    opt.dual_scale = first.dual_scale;
    const RenderResult kept = render(photo, depth, scratch, rig, opt);
    CHECK(reuse.builds() == 1);
    {
        // The same render with no reuse, from the groom as the caller has it (radii as grown).
        RenderReuse none;
        Groom fresh = g;
        for (std::size_t i = 0; i < fresh.size(); ++i) fresh.root_colour[i] = pack_colour({0.8f, 0.3f, 0.1f});
        RenderOptions o = opt;
        o.reuse = nullptr;
        o.scratch_groom = nullptr;
        const RenderResult f = render(photo, depth, fresh, rig, o);
        CHECK(kept.composite == f.composite);
        CHECK(kept.fur == f.fur);
        CHECK(kept.shadow == f.shadow);
        CHECK(kept.composite != first.composite);  // the colours did change the picture
    }
    // Kept widened until the reuse lets go; then exactly as grown.
    CHECK_FALSE(scratch.points == g.points);
    reuse.clear();
    CHECK(scratch.points == g.points);
    // Another groom builds again.
    Groom other = g;
    opt.scratch_groom = &other;
    render(photo, depth, other, rig, opt);
    CHECK(reuse.builds() == 2);
    CHECK(reuse.holds(other));
    render(photo, depth, scratch, rig, opt);  // not lent this time: a copy, and a new build
    CHECK(reuse.builds() == 3);
    CHECK(other.points == g.points);  // given back when its scene was dropped

    // A lattice: every 3rd pixel in x and y is the whole render's (each pixel with its own
    // samples), the rest is empty.
    RenderOptions lo;
    lo.samples_per_pixel = 2;
    lo.share_samples = false;
    const RenderResult whole = render(photo, depth, g, rig, lo);
    lo.pixel_step = 3;
    const RenderResult lat = render(photo, depth, g, rig, lo);
    std::size_t fur_pixels = 0;
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            const bool on = x % 3 == 0 && y % 3 == 0;
            for (int c = 0; c < 4; ++c) {
                REQUIRE(lat.fur.at(x, y, c) == (on ? whole.fur.at(x, y, c) : 0.0f));
                REQUIRE(lat.composite.at(x, y, c) == (on ? whole.composite.at(x, y, c) : 0.0f));
            }
            REQUIRE(lat.shadow.at(x, y) == (on ? whole.shadow.at(x, y) : 1.0f));
            fur_pixels += on && lat.fur.at(x, y, 3) > 0.5f;
        }
    CHECK(fur_pixels > 20);
    CHECK(lat.primary_rays < whole.primary_rays / 5);
    lo.pixel_step = 0;
    CHECK_THROWS_WITH(render(photo, depth, g, rig, lo), Catch::Contains("pixel step"));
}

// Sharing each sample with the pixels its tent reaches: the same filter, so the same picture on
// average (mean fur within 2 %; 0.9 % measured), with the Monte Carlo noise (two seeds'
// difference) at most 0.8 of each pixel's own samples' at the same samples per pixel (in theory
// 2/3; 0.55 measured), for at most 15 % more camera rays (the ring of pixels around a tile).
TEST_CASE("Shared pixel samples lower the noise at the same samples, the picture the same", "[render][sampling]") {
    auto [photo, depth, g, rig, opt] = GridScene{};
    auto run = [&](bool share, std::uint64_t seed) {
        RenderOptions o = opt;
        o.share_samples = share;
        o.seed = seed;
        return render(photo, depth, g, rig, o);
    };
    const RenderResult s1 = run(true, 1), s2 = run(true, 2), o1 = run(false, 1), o2 = run(false, 2);
    double ms, ns, mo, no;
    mean_and_noise(s1.fur, s2.fur, nullptr, ms, ns);
    mean_and_noise(o1.fur, o2.fur, nullptr, mo, no);
    INFO("shared: mean " << ms << " noise " << ns << "; own: mean " << mo << " noise " << no << "; rays " << s1.primary_rays << " / "
                         << o1.primary_rays);
    CHECK(ms == Approx(mo).epsilon(0.02));
    CHECK(ns < 0.8 * no);
    CHECK(double(s1.primary_rays) < 1.15 * double(o1.primary_rays));
}

TEST_CASE("Adaptive sampling puts the samples where the fur is noisy, the picture the same and bit for bit per region", "[render][sampling]") {
    auto [photo, depth, g, rig, opt] = GridScene{};
    opt.samples_per_pixel = 16;
    auto run = [&](float threshold, std::uint64_t seed) {
        RenderOptions o = opt;
        o.noise_threshold = threshold;
        o.seed = seed;
        return render(photo, depth, g, rig, o);
    };
    const float threshold = 0.05f;
    const RenderResult f1 = run(0.0f, 1), f2 = run(0.0f, 2), a1 = run(threshold, 1), a2 = run(threshold, 2);
    const double pixels = double(photo.width()) * photo.height();
    CHECK(double(f1.camera_samples) == pixels * 16);
    const double spp_a = double(a1.camera_samples + a2.camera_samples) / (2 * pixels);
    double mf, nf, ma, na;
    // Over the fur (where the fixed render's covers at least a twentieth).
    mean_and_noise(f1.composite, f2.composite, &f1.fur, mf, nf);
    mean_and_noise(a1.composite, a2.composite, &f1.fur, ma, na);
    INFO("fixed 16: mean " << mf << " noise " << nf << "; adaptive: " << spp_a << " samples a pixel, mean " << ma << " noise " << na);
    // The same picture, within its noise.
    CHECK(ma == Approx(mf).epsilon(0.01));
    // Fewer samples in all than a fixed 16 (measured 10.9), and less noise in the fur for the
    // samples taken (noise x sqrt(samples): measured 6 % lower).
    CHECK(spp_a > 8.0);
    CHECK(spp_a < 12.5);
    CHECK(na * std::sqrt(spp_a) < 0.97 * nf * std::sqrt(16.0));
    // Off the fur the picture is the photo exactly, however few samples a pixel took.
    CHECK(a1.composite.at(1, 1, 0) == photo.at(1, 1, 0));
    CHECK(a1.composite.at(68, 48, 2) == photo.at(68, 48, 2));
    // Each pixel's count is its own samples' decision: a region is the whole render's, bit for
    // bit, and so is a render on one thread.
    RenderOptions o = opt;
    o.noise_threshold = threshold;
    o.seed = 1;
    o.region = {13, 7, 37, 29};
    check_region_of(a1, render(photo, depth, g, rig, o), o.region);
    // The bare photo (the corner the hairs do not reach) takes the first half, exactly; the fur
    // more.
    o.region = {0, 0, 8, 8};
    CHECK(render(photo, depth, g, rig, o).camera_samples == 64u * 8u);
    o.region = {20, 15, 24, 16};
    CHECK(render(photo, depth, g, rig, o).camera_samples > 24u * 16u * 10u);
    o.region = {};
    ThreadLimit one(1);
    CHECK(render(photo, depth, g, rig, o).composite == a1.composite);
}

TEST_CASE("Lights scaled alike cast the same shadow on the photo, bit for bit, weighted by the rig they came from", "[render][shadow]") {
    auto [photo, depth, g, rig, opt] = GridScene{};
    rig.lights.push_back({normalize(P3{1, 0.3f, 1}), {0.37f, 0.29f, 0.21f}});
    const RenderResult base = render(photo, depth, g, rig, opt);
    // The colour calibration's way: every light and the ambient times one factor, the rig as it
    // came kept for the shadow's weights. (At this factor the scaled lights' own shares round
    // differently: without the rig they came from the shadow changes in its last bits.)
    LightRig scaled = rig;
    const float k = 1.1384f;
    for (Light& l : scaled.lights) l.colour = {l.colour.r * k, l.colour.g * k, l.colour.b * k};
    scaled.ambient = {scaled.ambient.r * k, scaled.ambient.g * k, scaled.ambient.b * k};
    RenderOptions o = opt;
    o.share_rig = &rig;
    const RenderResult r = render(photo, depth, g, scaled, o);
    CHECK(r.shadow == base.shadow);
    std::size_t shadowed = 0;
    for (int y = 0; y < base.shadow.height(); ++y)
        for (int x = 0; x < base.shadow.width(); ++x) shadowed += base.shadow.at(x, y) < 0.999f;
    CHECK(shadowed > 100);  // there is a shadow to compare
    // A share rig of other directions is not this render's: its own lights weigh the shadow.
    LightRig other = rig;
    other.lights[0].direction = normalize(P3{0, 1, 1});
    o.share_rig = &other;
    CHECK(render(photo, depth, g, rig, o).shadow == base.shadow);
}

TEST_CASE("A stage of a task reports into its share of the task's progress and is cancelled with it", "[render]") {
    TaskControl task;
    std::vector<float> seen;
    task.on_progress = [&](float f) { seen.push_back(f); };
    TaskControl stage(task, 0.25f, 0.75f);
    stage.report(0.0f);
    stage.report(0.5f);
    stage.report(1.0f);
    REQUIRE(seen.size() == 3);
    CHECK(seen[0] == Approx(0.25f));
    CHECK(seen[1] == Approx(0.5f));
    CHECK(seen[2] == Approx(0.75f));
    CHECK_FALSE(stage.cancelled());
    task.cancel();
    CHECK(stage.cancelled());
    CHECK_THROWS_AS(check_cancelled(&stage), CancelledError);
}

TEST_CASE("Rendering reports progress and stops when cancelled", "[render]") {
    Image photo = textured_photo(64, 64), depth(64, 64, 1, 0.0f);
    Groom g;
    add_hair(g, {10.5f, 10.5f, 0}, {50.5f, 50.5f, 3}, 0.5f);
    TaskControl control;
    float last = 0;
    control.on_progress = [&](float f) { last = std::max(last, f); };
    RenderOptions opt;
    opt.control = &control;
    render(photo, depth, g, one_light({0, 0, 1}), opt);
    CHECK(last == 1.0f);
    control.cancel();
    CHECK_THROWS_AS(render(photo, depth, g, one_light({0, 0, 1}), opt), CancelledError);
    Image wrong(10, 10, 1);
    CHECK_THROWS_AS(render(photo, wrong, g, one_light({0, 0, 1}), RenderOptions{}), UsageError);
}

TEST_CASE("The undercoat fills sparse fur with its colour and leaves the rest of the photo", "[render]") {
    const int w = 80, h = 60;
    Image photo = textured_photo(w, h), depth(w, h, 1, 0.0f);
    Groom g;
    for (int j = 0; j < 6; ++j)
        for (int i = 0; i < 6; ++i) {
            const float x = 30.5f + 4.0f * float(i), y = 20.5f + 4.0f * float(j);
            add_hair(g, {x, y, 0.0f}, {x + 3.0f, y + 2.0f, 1.0f}, 0.3f, {0.05f, 0.5f, 0.05f});  // green fur
        }
    RenderOptions opt;
    LightRig rig = one_light({0, 0, 1});
    rig.lights[0].colour = {3.14159f, 3.14159f, 3.14159f};  // a white diffuse surface facing it: radiance 1
    const RenderResult bare = render(photo, depth, g, rig, opt);
    opt.layer_undercoat = {1};
    const RenderResult under = render(photo, depth, g, rig, opt);
    // Between hairs the undercoat turns the photo toward the fur's colour (more green than red).
    const float* a = bare.composite.pixel(42, 30);
    const float* b = under.composite.pixel(42, 30);
    CHECK(b[1] - b[0] > a[1] - a[0] + 0.05f);
    // Far from the fur nothing changes.
    for (int c = 0; c < 4; ++c) CHECK(under.composite.at(5, 55, c) == photo.at(5, 55, c));
}

TEST_CASE("Per-layer shading parameters change the fur as they say", "[render]") {
    const int w = 48, h = 32;
    Image photo = textured_photo(w, h), depth(w, h, 1, 0.0f);
    Groom g;
    add_hair(g, {8.5f, 16.5f, 0.5f}, {40.5f, 16.5f, 0.5f}, 0.8f, {0.3f, 0.3f, 0.3f});
    LightRig rig = one_light({0, -0.3f, 1});
    rig.ambient = {0, 0, 0};  // only the light's diffuse reflection
    RenderOptions opt;
    ShadingParams dull;
    dull.specular = 0.0f;
    dull.secondary = 0.0f;
    ShadingParams dark = dull;
    dark.diffuse = 0.25f;
    opt.layer_shading = {dull};
    const RenderResult a = render(photo, depth, g, rig, opt);
    opt.layer_shading = {dark};
    const RenderResult b = render(photo, depth, g, rig, opt);
    // Without highlights the fur is purely diffuse, so a quarter of the diffuse is a quarter of the fur.
    CHECK(b.fur.at(24, 16, 1) == Approx(0.25 * a.fur.at(24, 16, 1)).epsilon(0.02));
}
