// The whole picture's fit made once and used by renders of any region (pelt/scene_fit.hpp): the
// same pixels as fitting again, a key that follows what the fit depends on, and a stored fit that
// is refused, naming the entry, when it is damaged.
#include <catch2/catch.hpp>

#include "pelt/error.hpp"
#include "pelt/project.hpp"
#include "pelt/scene_fit.hpp"
#include "test_support.hpp"

using namespace pelt;

namespace {

// The dog cushion example (photo colours calibrated through its model, eight lights from the
// background, a holdout) at one sample a pixel.
struct Cushion {
    Scene scene = load_scene(pelt::test::example_path("dog_cushion.pelt"));
    RenderOptions opt = [this] {
        RenderOptions o = scene_render_options(scene);
        o.samples_per_pixel = 1;
        return o;
    }();
    std::string key(const RenderOptions& o, const std::string& lights = "") const {
        FitInputs in;
        in.options = &o;
        in.light_mode = lights;
        return fit_key(scene, in);
    }
};

// What render_scene fits over the cushion, with its key.
SceneFit made_fit(const Cushion& c, RenderResult* whole) {
    LightRig rig = scene_lights(c.scene);
    Groom groom = grow_scene(c.scene, {}, &rig);
    SceneFit fit;
    FitUse make;
    make.made = &fit;
    RenderResult r = render_scene(c.scene, groom, rig, c.opt, true, nullptr, nullptr, 0, &make);
    if (whole) *whole = std::move(r);
    fit.key = c.key(c.opt);
    return fit;
}

RenderResult prepared_render(const Cushion& c, const SceneFit& fit, const RenderOptions& opt) {
    LightRig rig = fit.rig_before;
    Groom groom = grow_scene(c.scene, {}, &rig);
    FitUse use;
    use.prepared = &fit;
    return render_scene(c.scene, groom, rig, opt, true, nullptr, nullptr, 0, &use);
}

}  // namespace

TEST_CASE("A prepared fit renders what fitting again renders, bit for bit, whole and in a region", "[fit]") {
    const Cushion c;
    RenderResult whole;
    const SceneFit fit = made_fit(c, &whole);
    REQUIRE(fit.calibrated);
    CHECK(fit.hairs > 10000);
    CHECK(fit.root_colour.size() == fit.hairs);
    CHECK(fit.rig_before == scene_lights(c.scene));  // the lights as estimated, before the calibration
    CHECK(!(fit.rig_after == fit.rig_before));       // the calibration raised them
    CHECK(fit.report.passes >= 2);
    CHECK(!fit.dual_scale.empty());

    // Through the bytes of data/cache/fit.bin and back, then used by a render of a fresh groom.
    const SceneFit back = decode_scene_fit(encode_scene_fit(fit), "cushion");
    CHECK(back == fit);
    const RenderResult again = prepared_render(c, back, c.opt);
    CHECK(again.composite == whole.composite);
    CHECK(again.fur == whole.fur);
    CHECK(again.shadow == whole.shadow);
    CHECK(again.calibration_seconds == 0.0);

    // A region that cuts the tiles anywhere: the whole render's pixels there.
    RenderOptions part = c.opt;
    part.region = {101, 203, 67, 45};
    const RenderResult r = prepared_render(c, back, part);
    const auto& g = part.region;
    CHECK(crop(r.composite, g.x, g.y, g.width, g.height) == crop(whole.composite, g.x, g.y, g.width, g.height));
    CHECK(crop(r.fur, g.x, g.y, g.width, g.height) == crop(whole.fur, g.x, g.y, g.width, g.height));

    // Another groom than the one the fit was made for is refused (no silent wrong colours).
    LightRig rig = back.rig_before;
    GroomOptions go;
    go.max_hairs = fit.hairs;
    Groom other = grow_scene(c.scene, go, &rig);
    other.root_colour[0] ^= 1u;
    FitUse use;
    use.prepared = &back;
    CHECK_THROWS_AS(render_scene(c.scene, other, rig, c.opt, true, nullptr, nullptr, 0, &use), ProcessingError);
}

TEST_CASE("The fit's key follows what the fit depends on, and not the samples, the seed or the region", "[fit]") {
    const Cushion c;
    const std::string k = c.key(c.opt);
    RenderOptions o = c.opt;
    o.samples_per_pixel = 64;
    o.seed = 99;
    o.region = {0, 0, 10, 10};
    CHECK(c.key(o) == k);
    o = c.opt;
    o.layer_models = {ShadingModel::Marschner};
    CHECK(c.key(o) != k);
    o = c.opt;
    o.fit_dual = false;
    CHECK(c.key(o) != k);
    CHECK(c.key(c.opt, "auto") != k);
    FitInputs in;
    in.options = &c.opt;
    in.calibration_step = 2;
    CHECK(fit_key(c.scene, in) != k);

    // The document: where the app paints next changes no pixel; a layer's length does.
    Cushion d;
    d.scene.doc.active_layer = 0;
    CHECK(d.key(d.opt) == k);
    d.scene.doc.layers[0].defaults.length *= 1.5f;
    CHECK(d.key(d.opt) != k);

    // The bytes of an image it names (the matte).
    Cushion e;
    auto archive = std::make_shared<ProjectArchive>(*e.scene.doc.archive);
    auto& matte = archive->entries.at(e.scene.doc.layers[0].matte);
    matte[matte.size() / 2] ^= 0x40u;
    e.scene.doc.archive = archive;
    CHECK(e.key(e.opt) != k);
}

TEST_CASE("A damaged fit is refused with the entry's name, and a project keeps its fit when saved again", "[fit][errors]") {
    SceneFit f;
    f.key = "1-0123456789abcdef";
    f.rig_before.lights.push_back({{0, 0, 1}, {1, 1, 1}, false});
    f.rig_after = f.rig_before;
    f.rig_after.lights[0].colour = {2, 2, 2};
    f.calibrated = true;
    f.hairs = 3;
    f.root_colour = {1, 2, 3};
    f.tip_colour = {4, 5, 6};
    f.dual_scale.assign(kDualScaleBins, 1.5f);
    f.report.passes = 2;
    f.report.luminance_ratio = {0.5, 0.9, 1.0};
    const std::vector<unsigned char> bytes = encode_scene_fit(f);
    CHECK(decode_scene_fit(bytes, "p.pelt") == f);
    // Every truncation, and a byte after the end.
    for (std::size_t n = 0; n < bytes.size(); ++n)
        CHECK_THROWS_WITH(decode_scene_fit(std::vector<unsigned char>(bytes.begin(), bytes.begin() + std::ptrdiff_t(n)), "p.pelt"),
                          Catch::Contains("p.pelt") && Catch::Contains("data/cache/fit.bin"));
    std::vector<unsigned char> longer = bytes;
    longer.push_back(0);
    CHECK_THROWS_WITH(decode_scene_fit(longer, "p.pelt"), Catch::Contains("after its end"));
    std::vector<unsigned char> magic = bytes;
    magic[0] = 'X';
    CHECK_THROWS_WITH(decode_scene_fit(magic, "p.pelt"), Catch::Contains("not a Pelt fit"));
    std::vector<unsigned char> format = bytes;
    format[8] = 9;
    CHECK_THROWS_WITH(decode_scene_fit(format, "p.pelt"), Catch::Contains("fit format 9"));
    // A light colour that is not a number (the first light's red, after the key and the count).
    std::vector<unsigned char> nan = bytes;
    const std::size_t red = 8 + 4 + 8 + f.key.size() + 4 + 12;
    nan[red + 3] = 0x7f, nan[red + 2] = 0xc0;
    CHECK_THROWS_WITH(decode_scene_fit(nan, "p.pelt"), Catch::Contains("not a number"));

    // In a project: read back with its key; kept when the project is saved again without a new one.
    const Document cushion = load_project(pelt::test::example_path("dog_cushion.pelt"));
    ProjectSaveOptions so;
    so.fit = &bytes;
    so.fit_key = f.key;
    const Document a = load_project_bytes(project_bytes(cushion, so, "a.pelt"), "a.pelt");
    SceneFit read;
    REQUIRE(stored_scene_fit(a, "a.pelt", read));
    CHECK(read == f);
    const Document b = load_project_bytes(project_bytes(a, {}, "b.pelt"), "b.pelt");
    REQUIRE(stored_scene_fit(b, "b.pelt", read));
    CHECK(read == f);
    SceneFit none;
    CHECK_FALSE(stored_scene_fit(cushion, "cushion", none));
    // An entry whose own key is not the one stack.xml gives it.
    Document c = a;
    auto archive = std::make_shared<ProjectArchive>(*a.archive);
    archive->fit_key = "1-ffffffffffffffff";
    c.archive = archive;
    CHECK_THROWS_WITH(stored_scene_fit(c, "c.pelt", read), Catch::Contains("c.pelt") && Catch::Contains("its key"));
}
