// Multiple scattering in fur (pelt/fibre_scattering.hpp): the fibre tables, the dual scattering
// term, the path-traced reference (white furnace) and dual against path on a fur patch.
// PELT_TEST_VERBOSE=1 prints the measured values (docs/shading.md quotes them).
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "pelt/fibre_scattering.hpp"
#include "pelt/groom.hpp"
#include "pelt/render.hpp"
#include "pelt/shading.hpp"
#include "test_support.hpp"

using namespace pelt;

namespace {

bool verbose() { return std::getenv("PELT_TEST_VERBOSE") != nullptr; }

FibreTable chiang_table() {
    return FibreTable::integrate([](P3 T, P3 L, P3 V, float h, Rgb c) {
        ChiangParams p;
        p.sigma_a = chiang_sigma_a_from_colour(c, p.beta_n);
        return chiang_shade(T, L, V, h, p);
    });
}

// A dense patch of fur: hairs rooted on a grid over [x0, x0 + n) x [y0, y0 + n), leaning along +x
// and rising slowly, several hairs deep, of one colour.
Groom fur_patch(int x0, int y0, int n, float spacing, Rgb colour) {
    Groom g;
    pelt::test::Rng rng(5);
    for (float y = float(y0); y < float(y0 + n); y += spacing)
        for (float x = float(x0); x < float(x0 + n); x += spacing) {
            const float jx = 0.4f * spacing * (rng.uniform() - 0.5f), jy = 0.4f * spacing * (rng.uniform() - 0.5f);
            const P3 a{x + jx, y + jy, 0.0f};
            const P3 b{x + jx + 10.0f, y + jy + 2.0f * (float(rng.uniform()) - 0.5f), 3.0f + float(rng.uniform())};
            pelt::test::add_hair(g, a, b, 0.35f, colour, 0.3f);
        }
    return g;
}

// A small fur patch on a flat, plain photo under one light and a dim ambient.
struct PatchScene {
    Image photo, depth;
    Groom groom;
    LightRig rig;
};
PatchScene patch_scene(int size, int inset, float spacing, Rgb colour, Rgb light, Rgb ambient) {
    PatchScene p{pelt::test::solid(size, size, 0.3f, 0.25f, 0.2f), Image(size, size, 1, 0.0f),
                 fur_patch(inset, inset, size - 2 * inset, spacing, colour), {}};
    p.rig.lights.push_back({normalize(P3{-0.5f, -0.4f, 0.75f}), light});
    p.rig.ambient = ambient;
    return p;
}

// Mean luminance of the composite over the square [c - r, c + r)^2.
double mean_luminance(const Image& im, int c, int r) {
    double s = 0;
    int n = 0;
    for (int y = c - r; y < c + r; ++y)
        for (int x = c - r; x < c + r; ++x) {
            s += luminance_of(im.at(x, y, 0), im.at(x, y, 1), im.at(x, y, 2));
            ++n;
        }
    return s / n;
}

}  // namespace

TEST_CASE("Chiang fibre table: a white fibre scatters all the light and mostly forward and absorption lowers it", "[scattering]") {
    const FibreTable t = chiang_table();
    for (float s : {-0.8f, -0.3f, 0.0f, 0.4f, 0.9f}) {
        const FibreTable::Entry w = t.at(s, 1.0f);
        const double raw = (double(w.a_f) + w.a_b) / w.energy_scale;
        if (verbose())
            std::printf("chiang sin %.1f: a_f %.3f a_b %.3f (raw sum %.3f) alpha_f %.3f alpha_b %.3f beta_f %.3f beta_b %.3f A_b %.3f\n", s,
                        w.a_f, w.a_b, raw, w.alpha_f, w.alpha_b, std::sqrt(w.beta2_f), std::sqrt(w.beta2_b), w.A_b);
        CHECK(raw == Approx(1.0).margin(0.07));  // energy conserving (the model's white furnace), to the grid's accuracy
        CHECK(w.a_f > w.a_b);                     // TT dominates: light passes through a fibre
        double last = 2.0;
        for (float c : {1.0f, 0.7f, 0.4f, 0.2f, 0.05f}) {
            const FibreTable::Entry e = t.at(s, c);
            const double sum = double(e.a_f) + e.a_b;
            CHECK(sum <= last + 1e-6);
            CHECK(e.A_b >= 0.0f);
            last = sum;
        }
    }
}

TEST_CASE("The dual scattering term is finite, falls with the hairs in the way and nearly vanishes for black fur", "[scattering]") {
    const FibreTable t = chiang_table();
    const P3 T{1, 0, 0}, L = normalize(P3{0.3f, 0.4f, 0.8f}), V{0, 0, 1};
    const Rgb brown{0.4f, 0.25f, 0.12f};
    double last = 1e9;
    for (float n : {1.0f, 2.0f, 4.0f, 8.0f, 16.0f}) {
        const Rgb d = dual_scattering(t, T, L, V, brown, n, 0.0f);
        CHECK(std::isfinite(d.r));
        CHECK(d.r > d.b);  // the fur's own hue, deepened by each scattering
        CHECK(d.r < last);
        last = d.r;
    }
    // Black fur keeps only its colourless surface reflection (R), scattered back by its neighbours.
    const Rgb black = dual_scattering(t, T, L, V, {0, 0, 0}, 3.0f, 0.2f);
    const Rgb brown_d = dual_scattering(t, T, L, V, brown, 3.0f, 0.2f);
    CHECK(black.r < 0.1f * brown_d.r);
    // Grazing and degenerate directions stay finite.
    for (P3 l : {P3{1, 0, 0}, P3{-1, 0, 0}, P3{0, 0, 0}}) {
        const Rgb d = dual_scattering(t, T, l, V, brown, 2.0f, 0.5f);
        CHECK((std::isfinite(d.r) && d.r >= 0.0f));
    }
}

TEST_CASE("White furnace: non-absorbing fur in uniform light converges to 1 with path-traced bounces", "[scattering][render]") {
    const int w = 72, h = 72;
    const Image photo = pelt::test::solid(w, h, 1, 1, 1), depth(w, h, 1, 0.0f);
    const Image skin = pelt::test::solid(w, h, 1, 1, 1);
    const Groom g = fur_patch(6, 6, 60, 0.8f, {1, 1, 1});
    LightRig rig;
    rig.ambient = {1, 1, 1};  // a uniform environment, no lights
    for (ShadingModel m : {ShadingModel::Chiang, ShadingModel::KajiyaKay}) {
        RenderOptions o;
        o.samples_per_pixel = 4;
        o.scattering = Scattering::Path;
        o.bounces = 64;
        o.surface_albedo = &skin;
        o.layer_models = {m};
        const RenderResult r = render(photo, depth, g, rig, o);
        const double fur_alpha = mean_luminance(r.fur, 36, 20) > 0 ? r.fur.at(36, 36, 3) : 0.0;
        const double lum = mean_luminance(r.composite, 36, 20);
        // With one bounce the fur is far darker: the bounces are what brings it to 1.
        o.bounces = 1;
        const double one = mean_luminance(render(photo, depth, g, rig, o).composite, 36, 20);
        if (verbose()) std::printf("furnace %s: 64 bounces %.4f, 1 bounce %.4f (fur alpha %.2f)\n", m == ShadingModel::Chiang ? "chiang" : "kajiya-kay", lum, one, fur_alpha);
        CHECK(fur_alpha > 0.9);
        CHECK(lum == Approx(1.0).margin(0.05));
        CHECK(one < 0.95 * lum);
    }
}

// Dual against the path-traced reference on dense (0.8 px apart) and sparse (2 px) fur, for every
// model. With Zinke's fixed density factors alone Chiang's dual scattering misses the density
// dependence of its forward-scattering fibres (measured: dual / path 0.61 dense, 1.30 sparse) and
// Marschner's is half as bright as its reference in dense fur; the factors fitted to path-traced
// bounces at the render's own hits (RenderOptions::fit_dual, the default) bring Chiang and
// Kajiya-Kay within 10 % (measured 0.95-1.06, 1.00). Marschner's fit is limited by the noise of its
// own bounces (its narrow lobes make them heavy-tailed): measured 0.79 dense, 1.22 sparse, within 25 %.
TEST_CASE("Dual scattering against path-traced bounces on dense and sparse fur", "[scattering][render]") {
    const int w = 72, h = 72;
    const Image photo = pelt::test::solid(w, h, 0.3f, 0.25f, 0.2f), depth(w, h, 1, 0.0f);
    for (float spacing : {0.8f, 2.0f}) {
    const Groom g = fur_patch(6, 6, 60, spacing, {0.55f, 0.4f, 0.25f});
    LightRig rig;
    rig.lights.push_back({normalize(P3{-0.5f, -0.4f, 0.75f}), {2.0f, 1.9f, 1.8f}});
    rig.lights.push_back({normalize(P3{0.6f, 0.2f, 0.5f}), {0.6f, 0.7f, 0.9f}});
    rig.ambient = {0.1f, 0.1f, 0.12f};
    for (ShadingModel m : {ShadingModel::Chiang, ShadingModel::Marschner, ShadingModel::KajiyaKay}) {
        RenderOptions o;
        o.samples_per_pixel = 16;
        o.layer_models = {m};
        o.all_lights = true;
        o.bounces = 16;
        o.scattering = Scattering::Path;
        // Marschner's bounces are heavy-tailed (narrow, bright lobes): 16 samples a pixel read a
        // quarter low on the dense patch, so its reference takes 128.
        if (m == ShadingModel::Marschner) o.samples_per_pixel = 128;
        const double path = mean_luminance(render(photo, depth, g, rig, o).fur, 36, 20);
        o.samples_per_pixel = 16;
        o.scattering = Scattering::Dual;
        const RenderResult fitted = render(photo, depth, g, rig, o);
        const double dual = mean_luminance(fitted.fur, 36, 20);
        o.fit_dual = false;
        const double zinke = mean_luminance(render(photo, depth, g, rig, o).fur, 36, 20);
        o.bounces = 0;  // path with no bounce: single scattering shadowed by the hairs' own opacity
        o.scattering = Scattering::Path;
        const double direct = mean_luminance(render(photo, depth, g, rig, o).fur, 36, 20);
        const char* name = m == ShadingModel::Chiang ? "chiang" : m == ShadingModel::Marschner ? "marschner" : "kajiya-kay";
        if (verbose())
            std::printf("%s, hairs %.1f px apart: direct %.4f path %.4f dual %.4f (dual / path %.3f; Zinke's factors %.3f)\n", name,
                        spacing, direct, path, dual, dual / path, zinke / path);
        INFO(name << ", " << spacing << " px apart: dual " << dual << ", path " << path << ", direct " << direct);
        CHECK(dual > direct);
        CHECK(dual / path == Approx(1.0).margin(m == ShadingModel::Marschner ? 0.25 : 0.10));
        REQUIRE(fitted.dual_scale.size() == std::size_t(kDualScaleBins));
        CHECK(fitted.probe_rays > 0);
    }
    }
}

// The fit is what it says: the factors given back reproduce the fitted render exactly, and a
// render given other factors scales the fur's multiple scattering (not its single scattering).
TEST_CASE("The dual fit's factors reproduce its render and scale only the multiple scattering", "[scattering][render]") {
    const PatchScene scene = patch_scene(48, 4, 1.0f, {0.55f, 0.4f, 0.25f}, {2.0f, 1.9f, 1.8f}, {0.1f, 0.1f, 0.12f});
    const Image &photo = scene.photo, &depth = scene.depth;
    const Groom& g = scene.groom;
    const LightRig& rig = scene.rig;
    RenderOptions o;
    o.samples_per_pixel = 4;
    o.layer_models = {ShadingModel::Chiang};
    const RenderResult fitted = render(photo, depth, g, rig, o);
    o.dual_scale = fitted.dual_scale;
    const RenderResult again = render(photo, depth, g, rig, o);
    CHECK(again.composite == fitted.composite);
    CHECK(again.probe_rays == 0);
    o.dual_scale.assign(kDualScaleBins, 1.0f);
    const double one = mean_luminance(render(photo, depth, g, rig, o).fur, 24, 16);
    o.dual_scale.assign(kDualScaleBins, 2.0f);
    const double two = mean_luminance(render(photo, depth, g, rig, o).fur, 24, 16);
    o.dual_scale.clear();
    o.fit_dual = false;
    const double zinke = mean_luminance(render(photo, depth, g, rig, o).fur, 24, 16);
    o.scattering = Scattering::Path;
    o.bounces = 0;
    const double direct = mean_luminance(render(photo, depth, g, rig, o).fur, 24, 16);
    INFO("direct " << direct << ", factor 1 " << one << ", factor 2 " << two << ", unfitted " << zinke);
    CHECK(one == Approx(zinke).epsilon(1e-6));                  // factor 1 is Zinke's dual scattering
    CHECK(two - direct == Approx(2.0 * (one - direct)).epsilon(0.03));  // only the multiple scattering doubles
    o.scattering = Scattering::Dual;
    o.dual_scale = {1.0f, 2.0f};
    CHECK_THROWS_WITH(render(photo, depth, g, rig, o), Catch::Contains("dual_scale"));
}

TEST_CASE("Dual and path renders are identical for 1 and N threads", "[scattering][render][determinism]") {
    // (a 32-pixel patch inside 40: the edges render too)
    const PatchScene scene = patch_scene(40, 4, 1.0f, {0.5f, 0.4f, 0.3f}, {1, 1, 1}, {0.1f, 0.1f, 0.1f});
    const Image &photo = scene.photo, &depth = scene.depth;
    const Groom& g = scene.groom;
    const LightRig& rig = scene.rig;
    for (Scattering s : {Scattering::Dual, Scattering::Path}) {
        RenderOptions o;
        o.samples_per_pixel = 4;
        o.scattering = s;
        o.layer_models = {ShadingModel::Chiang};
        RenderResult a, b;
        {
            ThreadLimit one(1);
            a = render(photo, depth, g, rig, o);
        }
        {
            ThreadLimit two(2);
            b = render(photo, depth, g, rig, o);
        }
        CHECK(a.composite == b.composite);
    }
}

// One light picked per sample (the default) and every light shaded give the same fur in
// expectation, dual scattering's ambient openness included (it had been weighted by the picked
// light alone: 7.5 % brighter on the squirrel example, 13-30 % on this scene).
TEST_CASE("Dual scattering gives the same fur with one light picked or every light", "[scattering][render]") {
    const int w = 72, h = 72;
    const Image photo = pelt::test::solid(w, h, 0.3f, 0.25f, 0.2f), depth(w, h, 1, 0.0f);
    const Groom g = fur_patch(6, 6, 60, 1.2f, {0.55f, 0.4f, 0.25f});
    LightRig rig;
    // A bright grazing light (picked less often than its brightness says: Banks' factor is small)
    // and a dim one from above: the openness seen along each differs, so a wrongly weighted
    // estimate shows.
    rig.lights.push_back({normalize(P3{-1.0f, -0.2f, 0.12f}), {2.0f, 1.9f, 1.8f}});
    rig.lights.push_back({normalize(P3{0.05f, 0.05f, 1.0f}), {0.2f, 0.2f, 0.25f}});
    rig.ambient = {0.6f, 0.65f, 0.7f};  // a strong ambient: the openness matters
    for (ShadingModel m : {ShadingModel::KajiyaKay, ShadingModel::Chiang}) {
        RenderOptions o;
        o.samples_per_pixel = 64;
        o.layer_models = {m};
        o.all_lights = true;
        o.fit_dual = false;  // the openness's weighting alone (the fit's own probes would add their noise)
        const double all = mean_luminance(render(photo, depth, g, rig, o).fur, 36, 20);
        o.all_lights = false;
        const double one = mean_luminance(render(photo, depth, g, rig, o).fur, 36, 20);
        INFO((m == ShadingModel::Chiang ? "chiang" : "kajiya-kay") << ": every light " << all << ", one picked " << one);
        CHECK(one == Approx(all).epsilon(0.02));
    }
}
