// From a document file to hairs: photos by path or embedded, and their errors.
#include <catch2/catch.hpp>
#include <algorithm>
#include <mutex>
#include <chrono>
#include <fstream>
#include <iterator>

#include "pelt/document_json.hpp"
#include "pelt/error.hpp"
#include "pelt/image_io.hpp"
#include "pelt/fidelity.hpp"
#include "pelt/pipeline.hpp"
#include "pelt/render.hpp"
#include <cmath>
#include "test_support.hpp"

using namespace pelt;

namespace {
std::vector<unsigned char> file_bytes(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// A document whose paths are relative to `dir`.
Document small_doc(const std::string& photo, const std::filesystem::path& dir) {
    Document d;
    d.photo = photo;
    d.base_dir = dir;
    Layer l;
    l.mode = LayerMode::Fill;
    l.defaults.density = 0.5f;
    d.layers.push_back(l);
    return d;
}
}  // namespace

TEST_CASE("An embedded photo grows the same hairs as the same photo by path", "[pipeline]") {
    pelt::test::TempDir tmp;
    Image photo(64, 48, 4);
    for (int y = 0; y < 48; ++y)
        for (int x = 0; x < 64; ++x) {
            const float v = 0.1f + 0.8f * float(x) / 64.0f;
            float* p = &photo.at(x, y, 0);
            p[0] = p[1] = p[2] = v;
            p[3] = 1.0f;
        }
    write_png(tmp.path("p.png"), photo);
    const std::string uri = encode_embedded_image(file_bytes(tmp.path("p.png")), ".png");
    CHECK(uri.rfind("data:image/png;base64,", 0) == 0);
    std::string ext;
    CHECK(decode_embedded_image(uri, &ext) == file_bytes(tmp.path("p.png")));
    CHECK(ext == ".png");

    save_document(small_doc("p.png", tmp.dir()), tmp.path("by_path.json"));
    save_document(small_doc(uri, tmp.dir()), tmp.path("embedded.json"));
    const Scene a = load_scene(tmp.path("by_path.json"));
    const Scene b = load_scene(tmp.path("embedded.json"));
    CHECK(b.photo.width() == 64);
    CHECK(a.photo == b.photo);
    const Groom ga = grow_scene(a), gb = grow_scene(b);
    CHECK(ga.size() > 500);
    CHECK(ga == gb);
    // The embedded image survives a save into another folder untouched.
    std::filesystem::create_directories(tmp.path("sub"));
    save_document(load_document(tmp.path("embedded.json")), tmp.path("sub/again.json"));
    CHECK(load_document(tmp.path("sub/again.json")).photo == uri);
}

TEST_CASE("Broken embedded photos and missing files are refused with the field's name", "[pipeline][errors]") {
    pelt::test::TempDir tmp;
    save_document(small_doc("data:image/png;base64,@@@@", tmp.dir()), tmp.path("bad64.json"));
    CHECK_THROWS_WITH(load_scene(tmp.path("bad64.json")), Catch::Contains("photo: embedded image: invalid base64"));
    save_document(small_doc("data:image/gif;base64,AAAA", tmp.dir()), tmp.path("gif.json"));
    CHECK_THROWS_WITH(load_scene(tmp.path("gif.json")), Catch::Contains("unsupported type 'image/gif'"));
    // Valid base64 of bytes that are no image.
    save_document(small_doc(encode_embedded_image({1, 2, 3, 4, 5, 6, 7, 8}, ".png"), tmp.dir()), tmp.path("junk.json"));
    CHECK_THROWS_WITH(load_scene(tmp.path("junk.json")), Catch::Contains("photo (embedded image)"));
    save_document(small_doc("nothere.png", tmp.dir()), tmp.path("missing.json"));
    CHECK_THROWS_WITH(load_scene(tmp.path("missing.json")), Catch::Contains("nothere.png: file not found"));
}

namespace {

// `photo` and `matte` written into `tmp`, and a document of them with a new fill layer over the
// matte (its colour from the photo, as `pelt-cli new` makes it).
Document matted_fill_doc(pelt::test::TempDir& tmp, const Image& photo, const Image& matte) {
    write_png(tmp.path("photo.png"), photo);
    write_png(tmp.path("matte.png"), matte);
    Document d;
    d.photo = "photo.png";
    d.base_dir = tmp.dir();
    d.depth = new_document_depth();
    Layer l = new_layer(photo.width(), photo.height(), LayerMode::Fill);
    l.matte = "matte.png";
    d.layers.push_back(l);
    return d;
}

// A textured brown photo with a disk matte, and a fill layer over the disk whose colour comes from
// the photo (the default), in `dir`.
Document fur_disk_doc(pelt::test::TempDir& tmp, const std::string& model) {
    const int w = 96, h = 96;
    Image photo(w, h, 4), matte(w, h, 1, 0.0f);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            const float t = 0.75f + 0.25f * float(((x / 3) + (y / 5)) % 2);  // stripes: detail to keep
            float* p = &photo.at(x, y, 0);
            p[0] = 0.32f * t;
            p[1] = 0.2f * t;
            p[2] = 0.1f * t;
            p[3] = 1.0f;
            if (std::hypot(x - 48.0f, y - 48.0f) < 30.0f) matte.at(x, y) = 1.0f;
        }
    Document d = matted_fill_doc(tmp, photo, matte);
    Layer& l = d.layers.front();
    l.defaults.density = 1.5f;
    l.defaults.length = 8.0f;
    l.defaults.flatness = 0.7f;
    // Written for hairs that fall with gravity; a new fill follows the photo's strands, which on
    // this checkerboard run along its blocks' edges (Chiang's chromaticity after calibration then
    // 0.012 against 0.01: docs/fidelity.md is measured on photos).
    l.direction = LayerDirection::Gravity;
    l.shading_model = model;
    d.lights.mode = LightMode::Manual;
    d.lights.manual.push_back({{-0.4f, -0.5f, 0.75f}, {1.0f, 0.95f, 0.9f}, 1.0f});
    return d;
}

// A document saved in `tmp`, its scene loaded from there, its lights, its fur grown under them, and
// the render options it asks for at 8 samples a pixel.
struct GrownDoc {
    Scene scene;
    LightRig rig;
    Groom groom;
    RenderOptions opt;
    GrownDoc(pelt::test::TempDir& tmp, const Document& d) : scene((save_document(d, tmp.path("doc.json")), load_scene(tmp.path("doc.json")))) {
        rig = scene_lights(scene);
        groom = grow_scene(scene, {}, &rig);
        opt = scene_render_options(scene);
        opt.samples_per_pixel = 8;
    }
};

// The Kajiya-Kay fur disk's document saved in `tmp` and its scene loaded from there.
Scene fur_disk_scene(pelt::test::TempDir& tmp) {
    save_document(fur_disk_doc(tmp, "kajiya-kay"), tmp.path("doc.json"));
    return load_scene(tmp.path("doc.json"));
}

}  // namespace

// Issue 12 section 2: the hairs' colours are solved through each model (its self-shadowing and
// multiple scattering included) so the rendered fur has the photo's luminance and colour.
// Marschner is left out here: on this dark brown fur under one strong light its colourless R lobe
// alone is whiter and brighter than the photo (measured 1.08 luminance, 0.09 chromaticity after
// calibration; on the dog example 1.02 and 0.013), which no hair colour can undo.
TEST_CASE("Calibrated fur reproduces the photo's luminance and chromaticity (Kajiya-Kay and Chiang)", "[pipeline][render]") {
    for (const char* model : {"kajiya-kay", "chiang"}) {
        pelt::test::TempDir tmp;
        GrownDoc g(tmp, fur_disk_doc(tmp, model));
        Scene& scene = g.scene;
        LightRig& rig = g.rig;
        Groom& groom = g.groom;
        RenderOptions& opt = g.opt;
        REQUIRE(groom.size() > 2000);
        const Image matte = scene.mattes.at(0);
        const FidelityStats before = fidelity(scene.photo, render(scene.photo, scene.depth.depth, groom, rig, opt).composite, matte);
        const CalibrationReport rep = calibrate_colours(scene, groom, rig, opt);
        opt.dual_scale = rep.dual_scale;  // as render_scene does: the fur the passes solved the colours for
        const FidelityStats after = fidelity(scene.photo, render(scene.photo, scene.depth.depth, groom, rig, opt).composite, matte);
        INFO(model << ": luminance ratio " << before.luminance_ratio << " -> " << after.luminance_ratio << ", chromaticity "
                   << before.chromaticity_delta << " -> " << after.chromaticity_delta << ", detail " << after.detail_ratio
                   << ", lights x" << rep.light_scale << ", passes " << [&] {
                          std::string t;
                          for (double v : rep.luminance_ratio) t += std::to_string(v) + " ";
                          return t;
                      }());
        CHECK(rep.hairs == groom.size());
        CHECK(after.luminance_ratio == Approx(1.0).margin(0.05));
        CHECK(after.chromaticity_delta < 0.01);
        CHECK(std::fabs(after.luminance_ratio - 1.0) < std::fabs(before.luminance_ratio - 1.0));
        CHECK(after.detail_ratio > 0.9);  // the photo's stripes survive in the fur
    }
}

// Issue 32: a matte surface's picture (a grey sphere, lit as Lambert lights it, as evaluate
// renders its meshes) has no highlights, and Kajiya-Kay fur on it does; the colours alone cannot
// take a white highlight down, so it showed as white patches wherever the hairs lay on the mirror
// cone. The calibration dims each hair's highlight with its colour (Groom::sheen): the fur then
// nowhere outshines the picture by much. Measured: the 95th percentile of the fur's local
// (7 x 7) luminance over the picture's 1.04 with the sheen solved, 1.18 with it put back to 1.
TEST_CASE("The calibration dims the highlights a matte picture does not have", "[pipeline][render]") {
    pelt::test::TempDir tmp;
    const int w = 96, h = 96;
    const float r = 34.0f;
    const P3 light = normalize(P3{-0.4f, -0.5f, 0.77f});
    Image photo(w, h, 4), matte(w, h, 1, 0.0f);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            const float dx = (float(x) + 0.5f - 48.0f) / r, dy = (float(y) + 0.5f - 48.0f) / r, q = dx * dx + dy * dy;
            float* p = &photo.at(x, y, 0);
            const float v = q < 1.0f ? 0.75f * (0.05f + std::max(0.0f, dot(P3{dx, dy, std::sqrt(1.0f - q)}, light))) : 0.02f;
            p[0] = p[1] = p[2] = v;
            p[3] = 1.0f;
            if (q < 0.85f) matte.at(x, y) = 1.0f;
        }
    Document d = matted_fill_doc(tmp, photo, matte);  // a new fill: along the picture's strands, here its isophotes
    d.layers.front().defaults.density = 1.0f;
    d.layers.front().defaults.length = 6.0f;
    d.lights.mode = LightMode::Manual;
    d.lights.manual.push_back({{light.x, light.y, light.z}, {1.0f, 1.0f, 1.0f}, 1.0f});
    GrownDoc g(tmp, d);
    Scene& scene = g.scene;
    LightRig& rig = g.rig;
    Groom& groom = g.groom;
    RenderOptions& opt = g.opt;
    REQUIRE(groom.size() > 2000);
    const CalibrationReport rep = calibrate_colours(scene, groom, rig, opt);
    opt.dual_scale = rep.dual_scale;
    std::size_t dimmed = 0;
    for (std::size_t i = 0; i < groom.size(); ++i) dimmed += groom.sheen(i) < 0.9f;
    // The 95th percentile over the matte (eroded 4 px) of the fur's 7 x 7 mean luminance over
    // the picture's.
    auto outshine = [&](const Image& composite) {
        std::vector<float> ratio;
        for (int y = 8; y < h - 8; ++y)
            for (int x = 8; x < w - 8; ++x) {
                bool inside = true;
                double a = 0, b = 0;
                for (int j = -4; j <= 4 && inside; ++j)
                    for (int i = -4; i <= 4; ++i) inside = inside && matte.at(x + i, y + j) >= 0.5f;
                if (!inside) continue;
                for (int j = -3; j <= 3; ++j)
                    for (int i = -3; i <= 3; ++i) {
                        const float* c = composite.pixel(x + i, y + j);
                        const float* p = photo.pixel(x + i, y + j);
                        a += luminance_of(c[0], c[1], c[2]);
                        b += luminance_of(p[0], p[1], p[2]);
                    }
                ratio.push_back(float(a / b));
            }
        std::sort(ratio.begin(), ratio.end());
        return ratio.empty() ? 0.0f : ratio[ratio.size() * 95 / 100];
    };
    const Image solved = render(scene.photo, scene.depth.depth, groom, rig, opt).composite;
    Groom full = groom;
    for (std::size_t i = 0; i < full.size(); ++i) full.set_sheen(i, 1.0f);
    const Image undimmed = render(scene.photo, scene.depth.depth, full, rig, opt).composite;
    const FidelityStats st = fidelity(scene.photo, solved, matte);
    INFO("hairs " << groom.size() << ", dimmed " << dimmed << ", outshine " << outshine(solved) << " (sheen 1: " << outshine(undimmed)
                  << "), luminance " << st.luminance_ratio << ", lights x" << rep.light_scale);
    CHECK(dimmed > groom.size() / 20);
    CHECK(outshine(solved) < 1.2f);
    CHECK(outshine(undimmed) > outshine(solved) + 0.08f);
    CHECK(st.luminance_ratio == Approx(1.0).margin(0.05));
}

// Issue 32: where the depth says the light cannot reach (a slope recovered from luminance turned
// away from it) but the picture is lit, the depth is what is wrong: the lights are scaled for the
// pixels the depth says are lit. A patch of a tenth of the fur tilted from the light once asked
// for lights 100 times brighter (the albedo it needs under the ambient alone).
TEST_CASE("A slope turned from the light does not brighten the lights for the whole fur", "[pipeline][lighting]") {
    pelt::test::TempDir tmp;
    Scene scene = fur_disk_scene(tmp);
    // A light grey picture: brighter than the document's light makes an albedo of 1.
    for (int y = 0; y < scene.photo.height(); ++y)
        for (int x = 0; x < scene.photo.width(); ++x)
            for (int c = 0; c < 3; ++c) scene.photo.at(x, y, c) = 0.8f;
    scene.doc.lights.calibrate = false;  // the rig as the document gives it; calibrated below
    LightRig rig = scene_lights(scene);
    LightRig flat_rig = rig;
    const float flat = calibrate_lights(flat_rig, scene);
    // The same picture on a depth with a steep ramp facing away from the light (the light comes
    // from the upper left; the ramp rises toward it) over a patch of the disk.
    Image& depth = scene.depth.depth;
    for (int y = 30; y < 48; ++y)
        for (int x = 30; x < 48; ++x) depth.at(x, y) += 6.0f * float((48 - x) + (48 - y));
    LightRig tilted_rig = rig;
    const float tilted = calibrate_lights(tilted_rig, scene);
    INFO("lights x" << flat << " on the flat depth, x" << tilted << " with the turned patch");
    CHECK(flat > 1.5f);  // the lights are raised on the flat depth
    CHECK(tilted < 1.25f * flat);
}

// The passes stop once one that corrected the colours alone moved the fur's mean by under 1 %:
// the passes after it rendered the same fur again (a third of a new document's render time).
TEST_CASE("The colour calibration stops once converged, with the fur of running every pass", "[pipeline][render]") {
    pelt::test::TempDir tmp;
    Scene scene = fur_disk_scene(tmp);
    const LightRig lights = scene_lights(scene);
    const Groom grown = grow_scene(scene, {}, &lights);
    RenderOptions opt = scene_render_options(scene);
    opt.samples_per_pixel = 8;
    auto solve = [&](double converged, CalibrationReport& rep) {
        Groom groom = grown;
        LightRig rig = lights;
        ColourCalibration cc;
        cc.converged = converged;
        rep = calibrate_colours(scene, groom, rig, opt, cc);
        RenderOptions o = opt;
        o.dual_scale = rep.dual_scale;
        return fidelity(scene.photo, render(scene.photo, scene.depth.depth, groom, rig, o).composite, scene.mattes.at(0));
    };
    CalibrationReport early, every;
    const FidelityStats a = solve(ColourCalibration{}.converged, early), b = solve(0.0, every);
    INFO("passes " << early.passes << " against " << every.passes << ", luminance " << a.luminance_ratio << " against " << b.luminance_ratio);
    CHECK(every.passes == ColourCalibration{}.passes);
    CHECK(early.passes < every.passes);
    CHECK(a.luminance_ratio == Approx(b.luminance_ratio).margin(0.01));
    CHECK(a.chromaticity_delta < 0.01);
    CHECK(a.detail_ratio == Approx(b.detail_ratio).margin(0.02));
}

// Issue 31: a light the artist adds on top of the photo's lights brightens the fur it lights. The
// colours are still solved against the photo's own lights (the photo was not lit by the new one):
// the hairs' colours come out exactly as without it, the fur brighter, and the photo beside the
// fur gets no shadow of the added light.
TEST_CASE("A light added on top of the photo's brightens the fur and leaves its colours as solved", "[pipeline][render][lighting]") {
    pelt::test::TempDir tmp;
    Scene scene = fur_disk_scene(tmp);
    RenderOptions opt = scene_render_options(scene);
    opt.samples_per_pixel = 4;
    auto rendered = [&](const Scene& s, Groom& groom) {
        LightRig rig = scene_lights(s);
        groom = grow_scene(s, {}, &rig);
        return render_scene(s, groom, rig, opt);
    };
    // The lights estimated from the photo (the test document's own are manual), then the same
    // with one of the artist's on top.
    scene.doc.lights.mode = LightMode::Auto;
    scene.doc.lights.manual.clear();
    Groom plain_groom, lit_groom;
    const RenderResult plain = rendered(scene, plain_groom);
    DirectionalLight front;
    front.direction = {0.0f, 0.0f, 1.0f};
    front.intensity = 1.0f;
    scene.doc.lights.mode = LightMode::Both;
    scene.doc.lights.manual = {front};
    const LightRig both = scene_lights(scene);
    REQUIRE(has_added_lights(both));
    CHECK(photo_lights(both).lights.size() + 1 == both.lights.size());
    const RenderResult lit = rendered(scene, lit_groom);
    REQUIRE(lit_groom.size() == plain_groom.size());
    CHECK(lit_groom.root_colour == plain_groom.root_colour);
    CHECK(lit_groom.tip_colour == plain_groom.tip_colour);
    const Image& matte = scene.mattes.at(0);
    double lp = 0, ll = 0;
    std::size_t n = 0, outside = 0, same = 0;
    for (int y = 0; y < matte.height(); ++y)
        for (int x = 0; x < matte.width(); ++x) {
            const float* a = plain.composite.pixel(x, y);
            const float* b = lit.composite.pixel(x, y);
            if (matte.at(x, y) > 0.9f) {
                lp += luminance_of(a[0], a[1], a[2]);
                ll += luminance_of(b[0], b[1], b[2]);
                ++n;
            } else if (plain.fur.pixel(x, y)[3] == 0.0f && lit.fur.pixel(x, y)[3] == 0.0f) {
                ++outside;  // no fur over it: the photo and the fur's shadow on it only
                same += std::abs(a[0] - b[0]) + std::abs(a[1] - b[1]) + std::abs(a[2] - b[2]) < 1e-5f;
            }
        }
    REQUIRE(n > 100);
    INFO("fur luminance " << lp / n << " -> " << ll / n << "; " << same << " of " << outside << " pixels beside the fur unchanged");
    CHECK(ll > 1.15 * lp);
    REQUIRE(outside > 100);
    CHECK(same == outside);
}

// Issue 31: a progress bar tells what the artist waits for. render_scene names its stages (each
// calibration pass, then the render) as they begin, its progress only goes forward, and the
// result says how long the calibration before the render took: the whole wait is its seconds
// and the render's.
TEST_CASE("render_scene names its stages and times its calibration", "[pipeline][render]") {
    pelt::test::TempDir tmp;
    const Scene scene = fur_disk_scene(tmp);
    LightRig rig = scene_lights(scene);
    Groom groom = grow_scene(scene, {}, &rig);
    RenderOptions opt = scene_render_options(scene);
    opt.samples_per_pixel = 4;
    TaskControl control;
    std::vector<std::pair<std::string, int>> stages;
    std::vector<float> progress;
    std::mutex m;
    control.on_stage = [&](std::string_view name, int step, int steps) {
        const std::lock_guard lock(m);
        stages.emplace_back(std::string(name), step);
        CHECK(step <= steps);
    };
    control.on_progress = [&](float f) {
        const std::lock_guard lock(m);
        progress.push_back(f);
    };
    opt.control = &control;
    const auto t0 = std::chrono::steady_clock::now();
    const RenderResult r = render_scene(scene, groom, rig, opt);
    const double waited = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    REQUIRE(stages.size() >= 2);
    CHECK(stages.back() == std::pair<std::string, int>("render", 0));
    CHECK(r.calibration_passes == int(stages.size()) - 1);
    for (std::size_t i = 0; i + 1 < stages.size(); ++i) CHECK(stages[i] == std::pair<std::string, int>("calibrate", int(i) + 1));
    CHECK(r.calibration_seconds > 0.0);
    CHECK(r.calibration_seconds + r.seconds <= waited + 1e-3);
    CHECK(r.calibration_seconds + r.seconds > 0.8 * waited);  // the two are the wait
    REQUIRE(!progress.empty());
    // (Reports come from several threads; each one's own stage is forward, the last is the end.)
    CHECK(*std::max_element(progress.begin(), progress.end()) == Approx(1.0f));
    // Without a calibration: the render alone, no calibration seconds.
    Document d = scene.doc;
    d.lights.calibrate = false;
    stages.clear();
    const RenderResult plain = render_scene(scene, groom, rig, opt, true, &d);
    CHECK(plain.calibration_passes == 0);
    CHECK(plain.calibration_seconds == 0.0);
    REQUIRE(stages.size() == 1);
    CHECK(stages[0].first == "render");
}

// Issue 15 section 1: on big pictures the calibration's passes render a lattice of the pixels
// (every 4th at 24 MP). Solved on every 2nd pixel the fur must reach the photo as well as when
// solved on all of them; and the calibration inside a render leaves the groom as grown.
// The calibration solves the document's colours, whatever seed the render after it draws its
// samples from: two renders that differ only in their seed get the same hair colours, lights and
// multiple-scattering factors, and differ only in their own samples.
TEST_CASE("The colour calibration's colours do not depend on the render's seed", "[pipeline][render]") {
    pelt::test::TempDir tmp;
    const Scene scene = fur_disk_scene(tmp);
    const LightRig rig0 = scene_lights(scene);
    const Groom groom0 = grow_scene(scene, {}, &rig0);
    auto solve = [&](std::uint64_t seed, Groom& groom, LightRig& rig) {
        groom = groom0;
        rig = rig0;
        RenderOptions opt = scene_render_options(scene);
        opt.seed = seed;
        return calibrate_colours(scene, groom, rig, opt);
    };
    Groom a, b;
    LightRig ra, rb;
    const CalibrationReport pa = solve(1, a, ra), pb = solve(777, b, rb);
    REQUIRE(pa.hairs > 0);
    CHECK(a.root_colour == b.root_colour);
    CHECK(a.tip_colour == b.tip_colour);
    CHECK(pa.dual_scale == pb.dual_scale);
    CHECK(pa.luminance_ratio == pb.luminance_ratio);
    // And they are solved: not the colours the hairs grew with.
    CHECK_FALSE(a.root_colour == groom0.root_colour);
}

TEST_CASE("The colour calibration solved on a pixel lattice reaches the photo as the whole one does", "[pipeline][render]") {
    CHECK(calibration_pixel_step(1155, 866) == 1);
    CHECK(calibration_pixel_step(2000, 1000) == 1);
    CHECK(calibration_pixel_step(2001, 1000) == 2);
    CHECK(calibration_pixel_step(3000, 2000) == 2);
    CHECK(calibration_pixel_step(6000, 4000) == 4);
    pelt::test::TempDir tmp;
    const Scene scene = fur_disk_scene(tmp);
    const Image matte = scene.mattes.at(0);
    double ratio[3] = {0, 0, 0};
    for (int step : {1, 2}) {
        LightRig rig = scene_lights(scene);
        Groom groom = grow_scene(scene, {}, &rig);
        RenderOptions opt = scene_render_options(scene);
        opt.samples_per_pixel = 8;
        ColourCalibration cc;
        cc.pixel_step = step;
        const CalibrationReport rep = calibrate_colours(scene, groom, rig, opt, cc);
        CHECK(rep.pixel_step == step);
        opt.dual_scale = rep.dual_scale;
        const FidelityStats after = fidelity(scene.photo, render(scene.photo, scene.depth.depth, groom, rig, opt).composite, matte);
        INFO("step " << step << ": luminance ratio " << after.luminance_ratio << ", chromaticity " << after.chromaticity_delta);
        CHECK(after.luminance_ratio == Approx(1.0).margin(0.05));
        CHECK(after.chromaticity_delta < 0.01);
        CHECK(after.detail_ratio > 0.9);
        ratio[step] = after.luminance_ratio;
    }
    // As close to the photo as the whole picture's (or closer), within a point.
    CHECK(std::fabs(ratio[2] - 1.0) <= std::fabs(ratio[1] - 1.0) + 0.01);
    // pelt-cli render's path: the calibration and the render share one scene, lent in place; the
    // caller's groom comes back with its radii as grown.
    LightRig rig = scene_lights(scene);
    Groom groom = grow_scene(scene, {}, &rig);
    const Groom grown = groom;
    RenderOptions opt = scene_render_options(scene);
    opt.samples_per_pixel = 2;
    opt.scratch_groom = &groom;
    render_scene(scene, groom, rig, opt);
    CHECK(groom.points == grown.points);
}

// Issue 12 section 5: the fur's shadow falls on its layer's matte grown by its longest hair; the
// rest of the photo is untouched, bit for bit, even under a low light that throws long shadows.
TEST_CASE("The fur's shadow stays within its band and leaves the rest of the photo exact", "[pipeline][render]") {
    pelt::test::TempDir tmp;
    Document d = fur_disk_doc(tmp, "kajiya-kay");
    d.lights.manual[0].direction = {-1.0f, -0.2f, 0.25f};  // low: shadows run far to the right
    save_document(d, tmp.path("doc.json"));
    Scene scene = load_scene(tmp.path("doc.json"));
    LightRig rig = scene_lights(scene);
    const Groom groom = grow_scene(scene, {}, &rig);
    const Image band = shadow_receivers(scene, groom);
    REQUIRE_FALSE(band.empty());
    RenderOptions opt = scene_render_options(scene);
    opt.samples_per_pixel = 4;
    const RenderResult free = render(scene.photo, scene.depth.depth, groom, rig, opt);
    opt.shadow_receivers = &band;
    const RenderResult r = render(scene.photo, scene.depth.depth, groom, rig, opt);
    std::size_t outside = 0, darkened_without = 0;
    for (int y = 0; y < 96; ++y)
        for (int x = 0; x < 96; ++x) {
            if (band.at(x, y) >= 0.5f) continue;
            ++outside;
            for (int c = 0; c < 4; ++c) REQUIRE(r.composite.at(x, y, c) == scene.photo.at(x, y, c));
            darkened_without += free.shadow.at(x, y) < 1.0f;
        }
    CHECK(outside > 2000);
    CHECK(darkened_without > 50);  // without the band the low light's shadow reached out there
    CHECK(band.at(48, 48) == 1.0f);
    CHECK(band.at(48 + 34, 48) == 1.0f);  // within a hair's reach of the matte
    CHECK(band.at(2, 2) == 0.0f);
}

// Issue 12 section 4: a holdout is what lies in front of a layer's fur (a green leaf across the
// animal, inside its matte). The fur is not drawn over it, casts no shadow on it, and no hair takes
// its colour; the fur around it still matches the photo. The same scene without the holdout is
// the control: there the fur covers the leaf and edge hairs turn green.
TEST_CASE("A holdout keeps the object in front of the fur exactly the photo", "[pipeline][render]") {
    pelt::test::TempDir tmp;
    Document d = fur_disk_doc(tmp, "kajiya-kay");
    // The leaf: a vertical green bar across the disk, x in [44, 52).
    Image photo = read_image(tmp.path("photo.png"));
    Image leaf(96, 96, 1, 0.0f);
    auto in_leaf = [](int x) { return x >= 44 && x < 52; };
    for (int y = 0; y < 96; ++y)
        for (int x = 0; x < 96; ++x)
            if (in_leaf(x)) {
                float* p = &photo.at(x, y, 0);
                p[0] = 0.05f;
                p[1] = 0.45f;
                p[2] = 0.04f;
                leaf.at(x, y) = 1.0f;
            }
    write_png(tmp.path("photo.png"), photo);
    write_png(tmp.path("leaf.png"), leaf);
    save_document(d, tmp.path("without.json"));
    d.layers[0].holdout = "leaf.png";
    save_document(d, tmp.path("with.json"));

    struct Out {
        Scene scene;
        Groom groom;
        RenderResult r;
    };
    auto run = [&](const char* doc) {
        Out o{load_scene(tmp.path(doc)), {}, {}};
        LightRig rig = scene_lights(o.scene);
        o.groom = grow_scene(o.scene, {}, &rig);
        RenderOptions opt = scene_render_options(o.scene);
        opt.samples_per_pixel = 8;
        o.r = render_scene(o.scene, o.groom, rig, opt);
        return o;
    };
    const Out with = run("with.json"), without = run("without.json");
    REQUIRE(with.scene.holdouts.at(0).same_size(with.scene.photo));
    REQUIRE(with.groom.size() == without.groom.size());  // hairs still grow under the leaf

    // Over the leaf: the photo, bit for bit (no fur, no shadow); without the holdout, fur.
    double cover_without = 0;
    std::size_t leaf_px = 0;
    for (int y = 18; y < 78; ++y)
        for (int x = 44; x < 52; ++x) {
            for (int c = 0; c < 4; ++c) REQUIRE(with.r.composite.at(x, y, c) == with.scene.photo.at(x, y, c));
            REQUIRE(with.r.shadow.at(x, y) == 1.0f);
            cover_without += without.r.fur.at(x, y, 3);
            ++leaf_px;
        }
    CHECK(cover_without / double(leaf_px) > 0.5);

    // No hair takes the leaf's green (brown fur: red above green); without the holdout some do.
    auto green_hairs = [](const Groom& g) {
        std::size_t n = 0;
        for (std::size_t h = 0; h < g.size(); ++h) {
            const Rgb a = g.root_rgb(h), b = g.tip_rgb(h);
            n += a.g > a.r || b.g > b.r;
        }
        return n;
    };
    CHECK(green_hairs(with.groom) == 0);
    CHECK(green_hairs(without.groom) > 20);

    // The fur beside the leaf still reproduces the photo (the disk less the leaf, eroded).
    Image fur_matte = with.scene.mattes.at(0);
    for (int y = 0; y < 96; ++y)
        for (int x = 0; x < 96; ++x)
            if (in_leaf(x)) fur_matte.at(x, y) = 0.0f;
    const FidelityStats f = fidelity(with.scene.photo, with.r.composite, fur_matte);
    INFO("luminance ratio " << f.luminance_ratio << ", chromaticity " << f.chromaticity_delta);
    CHECK(f.luminance_ratio == Approx(1.0).margin(0.05));
    CHECK(f.chromaticity_delta < 0.01);
    // And the fur is there: covered away from the leaf.
    CHECK(with.r.fur.at(30, 48, 3) > 0.5f);
    CHECK(with.r.fur.at(66, 48, 3) > 0.5f);
}

// Issue 12 section 7: the picture a project shows other programs is the render: the merged image
// of project_pictures and the render pelt-cli makes (render_scene at the document's samples) have
// the same mean colour over the fur within 3 Delta E 2000 (they differ only by sample noise).
TEST_CASE("A project's merged picture matches the final render", "[pipeline][render]") {
    pelt::test::TempDir tmp;
    Scene scene = fur_disk_scene(tmp);
    LightRig rig = scene_lights(scene);
    Groom groom = grow_scene(scene, {}, &rig);
    const ProjectPictures pictures = project_pictures(scene, groom, rig, 4);
    RenderOptions opt = scene_render_options(scene);
    opt.samples_per_pixel = 16;
    const RenderResult r = render_scene(scene, groom, rig, opt);
    const Image& matte = scene.mattes.at(0);
    double a[3] = {0, 0, 0}, b[3] = {0, 0, 0};
    long n = 0;
    for (int y = 0; y < 96; ++y)
        for (int x = 0; x < 96; ++x) {
            if (matte.at(x, y) < 0.5f) continue;
            for (int c = 0; c < 3; ++c) {
                a[c] += pictures.merged.at(x, y, c);
                b[c] += r.composite.at(x, y, c);
            }
            ++n;
        }
    REQUIRE(n > 2000);
    const Rgb pa{float(a[0] / n), float(a[1] / n), float(a[2] / n)}, pb{float(b[0] / n), float(b[1] / n), float(b[2] / n)};
    const double de = delta_e_2000(pa, pb);
    INFO("merged " << pa.r << " " << pa.g << " " << pa.b << ", render " << pb.r << " " << pb.g << " " << pb.b << ": " << de);
    CHECK(de < 3.0);
    // And not the uncalibrated fur: the merged picture is calibrated as the render is.
    CHECK(fidelity(scene.photo, pictures.merged, matte).luminance_ratio == Approx(1.0).margin(0.06));
}

// Issue 15: `new` at 24 MP gives its groom up to the project's pictures, which must not change
// them: a lent groom gives the same pictures, bit for bit, as a copied one (and the caller's groom
// is left as it was); a project whose hairs all lie in one layer renders once, and that layer's
// picture is exactly the fur pelt-cli render makes at the pictures' samples (the calibration's
// colours and dual factors included), not a second, differently lit render.
TEST_CASE("A project's pictures are the same from a given-up groom, and one layer's picture is the render's fur", "[pipeline][render]") {
    pelt::test::TempDir tmp;
    Scene scene = fur_disk_scene(tmp);
    const LightRig rig = scene_lights(scene);
    const Groom groom = grow_scene(scene, {}, &rig);
    const Groom before = groom;
    const ProjectPictures copied = project_pictures(scene, groom, rig, 2);
    CHECK(groom == before);
    const ProjectPictures given = project_pictures(scene, Groom(groom), rig, 2);
    REQUIRE(given.layers.size() == 1);
    CHECK(given.layers[0] == copied.layers[0]);
    CHECK(given.merged == copied.merged);
    Groom g = groom;
    LightRig r = rig;
    RenderOptions opt = scene_render_options(scene);
    opt.samples_per_pixel = 2;
    const RenderResult rendered = render_scene(scene, g, r, opt);
    CHECK(given.layers[0] == rendered.fur);
    CHECK(given.merged == rendered.composite);
}

// Issue 12 section 5: the fur's shadow on the photo is smooth at the default 16 samples per pixel:
// where the photo shows beside the fur and the shadow falls, the shadow factor differs from the
// converged one (256 samples) by under 0.05 RMS (measured 0.035 where it darkens the photo by 46 %)
// and by under 0.15 of the 1-sample render's difference (0.42; stratified light and pixel
// samples do better than the 1/4 of independent ones; the per-fibre shadows' one value per pixel
// does not depend on the samples at all). (The
// shadows of single hairs are structure, not noise, so the converged render is the reference).
// And the shadow only darkens: the composite there differs from the photo darkened to its
// luminance by under 1 Delta E 2000.
TEST_CASE("The fur's shadow on the photo is smooth at 16 samples and keeps the photo's hue", "[pipeline][render]") {
    pelt::test::TempDir tmp;
    Document d = fur_disk_doc(tmp, "kajiya-kay");
    d.lights.manual[0].direction = {-0.6f, -0.3f, 0.55f};  // a long shadow to the right
    d.lights.manual.push_back({{0.3f, -0.7f, 0.6f}, {0.5f, 0.55f, 0.6f}, 1.0f});  // two lights: the pick is sampled
    save_document(d, tmp.path("doc.json"));
    const Scene scene = load_scene(tmp.path("doc.json"));
    const LightRig rig0 = scene_lights(scene);
    const Groom groom0 = grow_scene(scene, {}, &rig0);
    auto run = [&](int spp) {
        Groom groom = groom0;
        LightRig rig = rig0;
        RenderOptions opt = scene_render_options(scene);
        opt.samples_per_pixel = spp;
        return render_scene(scene, groom, rig, opt);
    };
    const RenderResult ref = run(256), r16 = run(16), r1 = run(1);
    double e16 = 0, e1 = 0, darkening = 0;
    long n = 0;
    for (int y = 0; y < 96; ++y)
        for (int x = 0; x < 96; ++x) {
            if (ref.fur.at(x, y, 3) > 0.02f || ref.shadow.at(x, y) > 0.98f) continue;  // only the photo, in the shadow
            e16 += std::pow(r16.shadow.at(x, y) - ref.shadow.at(x, y), 2.0);
            e1 += std::pow(r1.shadow.at(x, y) - ref.shadow.at(x, y), 2.0);
            darkening += 1.0 - ref.shadow.at(x, y);
            ++n;
        }
    REQUIRE(n > 100);
    const double rms16 = std::sqrt(e16 / double(n)), rms1 = std::sqrt(e1 / double(n));
    INFO(n << " px in the shadow, darkened by " << darkening / double(n) << ": noise " << rms16 << " at 16 spp, " << rms1 << " at 1");
    CHECK(darkening / double(n) > 0.05);  // there is a shadow to measure
    CHECK(rms16 < 0.05);
    CHECK(rms16 <= 0.15 * rms1);  // with per-fibre shadows one value per pixel: 0 at any samples
    const FidelityStats f = fidelity(scene.photo, r16.composite, scene.mattes.at(0));
    INFO("halo colour shift " << f.halo_colour_shift << ", halo luminance " << f.halo_luminance_ratio);
    CHECK(f.halo_luminance_ratio < 1.0);
    CHECK(f.halo_colour_shift < 1.0);
}

// Issue 13 section 2: a layer's hairs depend only on that layer and the shared depth: adding an
// empty layer (no strokes, no matte, as Layers > Add makes it) leaves every hair bit for bit.
TEST_CASE("An empty layer added leaves the other layers' hairs exactly as they were", "[pipeline][groom]") {
    pelt::test::TempDir tmp;
    Document d = fur_disk_doc(tmp, "kajiya-kay");
    save_document(d, tmp.path("one.json"));
    Layer empty;
    empty.name = "Fur 2";
    empty.mode = LayerMode::Strokes;
    d.layers.push_back(empty);
    save_document(d, tmp.path("two.json"));
    const Scene a = load_scene(tmp.path("one.json")), b = load_scene(tmp.path("two.json"));
    CHECK(a.depth.depth == b.depth.depth);
    const Groom ga = grow_scene(a), gb = grow_scene(b);
    REQUIRE(ga.size() > 1000);
    CHECK(ga.points == gb.points);
    CHECK(ga.root_colour == gb.root_colour);
    CHECK(ga.tip_colour == gb.tip_colour);
}

// Issue 13 section 1: the app rebuilds its scene after each edit through the pipeline's one path.
// rebuild_scene gives what load_scene gives for the edited document, bit for bit (depth, mattes,
// edits, hairs), while taking the photo and unchanged images from the old scene.
TEST_CASE("rebuild_scene equals load_scene of the edited document and reuses what did not change", "[pipeline]") {
    pelt::test::TempDir tmp;
    const Document d = fur_disk_doc(tmp, "kajiya-kay");
    const Scene first = load_scene(Document(d), "doc");
    CHECK(first.depth_seconds > 0);

    // Depth edits: a raised patch, embedded as the app does.
    Image edits(96, 96, 1, 0.0f);
    for (int y = 40; y < 56; ++y)
        for (int x = 40; x < 56; ++x) edits.at(x, y) = 3.0f;
    write_exr_plane(tmp.path("edits.exr"), edits, "Z");
    std::ifstream in(tmp.path("edits.exr"), std::ios::binary);
    Document e = d;
    e.depth_edits = encode_embedded_image({std::istreambuf_iterator<char>(in), {}}, ".exr");
    const Scene edited = rebuild_scene(first, e);
    CHECK(edited.depth_seconds == 0);  // the estimate is reused: only the edits are new
    CHECK(edited.depth.depth == load_scene(Document(e), "doc").depth.depth);
    CHECK(edited.depth.depth.at(48, 48) == Approx(first.depth.depth.at(48, 48) + 3.0f));

    // Other edits replace the old ones (they do not add up); other settings are estimated again.
    Document f = e;
    f.depth_edits.clear();
    f.depth.multiplier *= 2.0f;
    f.layers[0].defaults.length = 12.0f;
    const Scene again = rebuild_scene(edited, f);
    CHECK(again.depth_seconds > 0);
    const Scene loaded = load_scene(Document(f), "doc");
    CHECK(again.depth.depth == loaded.depth.depth);
    CHECK(again.mattes == loaded.mattes);
    const Groom ga = grow_scene(again), gl = grow_scene(loaded);
    REQUIRE(ga.size() > 1000);
    CHECK(ga.points == gl.points);

    // The photo is not read again: changed on disk, the rebuilt scene keeps the one it had.
    write_png(tmp.path("photo.png"), Image(96, 96, 4, 0.5f));
    CHECK(rebuild_scene(again, f).photo == first.photo);
    // A document naming another photo reads it.
    Document g = f;
    write_png(tmp.path("other.png"), Image(96, 96, 4, 0.25f));
    g.photo = "other.png";
    CHECK(rebuild_scene(again, g).photo == load_scene(Document(g), "doc").photo);
}
