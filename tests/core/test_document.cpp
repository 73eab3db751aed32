// The document and its JSON: round trips, defaults, unknown fields, paths, every kind of invalid
// document (with the JSON path in the message), JSON syntax errors and hostile files.
#include <catch2/catch.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <sstream>

#include "pelt/document.hpp"
#include "pelt/document_json.hpp"
#include "pelt/error.hpp"
#include "test_support.hpp"

using namespace pelt;
using Catch::Matchers::Contains;
using nlohmann::json;
using pelt::test::TempDir;
namespace fs = std::filesystem;

namespace {

std::string read_text(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
}

void write_text(const std::string& path, const std::string& text) {
    std::ofstream out(path, std::ios::binary);
    out << text;
}

std::string doc_path(const std::string& name) { return pelt::test::data_path("documents/" + name); }

// The message of the InputError `f` throws ("FILE: REASON"), or a note saying it threw none or
// something else.
std::string input_error(const std::function<void()>& f) {
    try {
        f();
    } catch (const InputError& e) {
        return e.what();
    } catch (const std::exception& e) {
        return std::string("(not an InputError) ") + e.what();
    }
    return "(no error)";
}

// A small valid document to break in one place.
json base_doc() {
    return json::parse(R"({
      "format": "pelt-document", "version": "1.0", "photo": "cat.png",
      "layers": [{
        "name": "Fur",
        "defaults": {"length": 10},
        "strokes": [
          {"tool": "grow", "radius": 20, "points": [[10, 10, 1], [20, 12, 0.5]]},
          {"tool": "comb", "radius": 15, "points": [[30, 30, 1]]}
        ]
      }]
    })");
}

std::string parse_error_of(const json& j) {
    return input_error([&] { (void)parse_document(j, "doc.json"); });
}

std::string text_error_of(const std::string& text, const DocumentLimits& limits = {}) {
    return input_error([&] { (void)parse_document_text(text, "doc.json", limits); });
}

// A document with a value other than the default in every field.
Document full_document() {
    Document d;
    d.photo = "photos/cat.png";
    d.depth.sigmoid_n = 0.8f;
    d.depth.sigma_spatial_pct = 2.5f;
    d.depth.sigma_intensity_pct = 12.0f;
    d.depth.multiplier = 0.5f;
    d.depth.reshape = 2;
    d.depth.boundary_pct = 4.0f;
    d.depth.suppress_highlights = true;
    d.depth.highlights = {1.7f, 2.9f, 5.0f, 0.6f, 1.4f, HighlightMethod::Colour};
    Layer l;
    l.name = "Tabby \"stripes\" \xc3\xa9";
    l.visible = false;
    l.mode = LayerMode::Fill;
    l.matte = "mattes/cat.png";
    l.modulation = {"maps/length.png", "maps/density.png"};
    l.defaults.length = 22.5f;
    l.defaults.density = 3.0f;
    l.defaults.root_colour = {0.1f, 0.2f, 0.3f};
    l.defaults.tip_colour = {1.5f, 0.7f, 0.01f};
    l.defaults.flatness = 0.3f;
    l.defaults.thickness = 1.1f;
    l.defaults.taper = 0.5f;
    l.defaults.randomness = 0.33f;
    l.defaults.length_variation = 0.4f;
    l.defaults.luminance_variation = 0.1f;
    l.defaults.gravity = 2.0f;
    l.defaults.clumping = 0.6f;
    l.defaults.clump_size = 9.0f;
    l.defaults.curl = 1.5f;
    l.defaults.curl_radius = 0.2f;
    l.defaults.pressure = PressureMapping::Length;
    l.gravity = {0.1f, 0.9f, -0.2f};
    l.seed = 123456789;
    l.shading_model = "marschner";
    l.undercoat = true;
    Stroke s;
    s.tool = Tool::Erase;
    s.points = {{1.5f, 2.25f, 0.5f, 0, 0, 0}, {3.0f, 4.0f, 0.75f, 10.0f, -20.0f, 0.125f}};
    s.radius = 12.5f;
    s.smoothing = 0.1f;
    s.params = l.defaults;
    s.params.length = 7.0f;
    s.params.pressure = PressureMapping::None;
    s.seed = std::numeric_limits<std::uint64_t>::max();  // written as a string
    s.extra["x_stroke_tag"] = "kept";
    l.strokes.push_back(s);
    s.tool = Tool::Comb;
    s.seed = (std::uint64_t(1) << 53) + 1;
    s.extra = json::object();
    l.strokes.push_back(s);
    l.extra["painter_notes"] = {{"author", "someone"}, {"revisions", {1, 2, 3}}};
    d.layers.push_back(l);
    d.layers.push_back(Layer{});
    d.lights.mode = LightMode::Manual;
    d.lights.auto_count = 3;
    d.lights.auto_gain = 2.0f;
    d.lights.ambient = 0.5f;
    d.lights.background_matte = "mattes/background.png";
    d.lights.manual.push_back({{0.0f, -1.0f, 1.0f}, {1.0f, 0.9f, 0.8f}, 2.0f});
    d.lights.manual.push_back({{1.0f, 0.0f, 0.5f}, {0.2f, 0.3f, 1.0f}, 0.25f});
    d.render = {64, Scattering::Path, 12, "chiang", 99, 0.25f, false, false};
    d.active_layer = 1;
    d.extra["app"] = {{"window", {{"zoom", 1.5}}}, {"recent_colours", json::array({json::array({1, 0, 0})})}};
    d.extra["x_top_level"] = 42;
    return d;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Round trips and defaults

TEST_CASE("A document survives to_json and parse_document unchanged", "[document]") {
    const Document d = full_document();
    const json j = to_json(d);
    CHECK(j["format"] == "pelt-document");
    CHECK(j["version"] == "1.8");
    CHECK(j["layers"][0]["strokes"][0]["seed"] == "18446744073709551615");  // above 2^53: a string
    CHECK(j["layers"][0]["strokes"][1]["seed"] == "9007199254740993");
    CHECK(j["layers"][0]["seed"] == 123456789);
    CHECK(j["layers"][0]["painter_notes"]["author"] == "someone");
    CHECK(j["layers"][0]["strokes"][0]["x_stroke_tag"] == "kept");
    CHECK(j["app"]["window"]["zoom"] == 1.5);
    const Document back = parse_document(j, "memory");
    CHECK(back == d);
    CHECK(back.layers[0].extra == d.layers[0].extra);
    CHECK(back.layers[0].strokes[0].extra == d.layers[0].strokes[0].extra);
    CHECK(back.extra == d.extra);
    // and through the text save_document writes
    CHECK(json::parse(to_json_text(d)) == j);  // the text and the JSON value agree
    const Document again = parse_document_text(to_json_text(d), "memory");
    CHECK(again == d);
    CHECK(to_json_text(again) == to_json_text(d));
}

TEST_CASE("Floats are written in their shortest form and read back exactly", "[document]") {
    Document d;
    d.photo = "p.png";
    Layer l;
    l.defaults.thickness = 0.7f;
    l.defaults.randomness = 0.1f;
    l.defaults.length = 1.0f / 3.0f;
    d.layers.push_back(l);
    const std::string text = to_json_text(d);
    CHECK_THAT(text, Contains("\"thickness\": 0.7,"));
    CHECK_THAT(text, Contains("\"randomness\": 0.1,"));
    CHECK(text.find("0.699999") == std::string::npos);
    const Document back = parse_document_text(text, "memory");
    CHECK(back.layers[0].defaults.length == 1.0f / 3.0f);
    CHECK(back == d);
    // arrays of numbers sit on one line; the text ends with a newline
    CHECK_THAT(text, Contains("\"gravity\": [0.0, 1.0, 0.0]"));
    CHECK(text.back() == '\n');
}

TEST_CASE("The active layer is kept when recorded and must name a layer", "[document]") {
    json j = base_doc();
    CHECK(parse_document(j, "doc.json").active_layer == -1);  // not recorded
    CHECK(!to_json(parse_document(j, "doc.json")).contains("active_layer"));
    j["active_layer"] = 0;
    CHECK(parse_document(j, "doc.json").active_layer == 0);
    CHECK(to_json(parse_document(j, "doc.json"))["active_layer"] == 0);
    j["active_layer"] = 1;  // one layer only
    CHECK_THAT(parse_error_of(j), Catch::Contains("active_layer") && Catch::Contains("one of the 1 layers"));
    j["active_layer"] = "top";
    CHECK_THAT(parse_error_of(j), Catch::Contains("active_layer"));
}

TEST_CASE("A minimal document takes the struct defaults", "[document]") {
    const Document d = load_document(doc_path("minimal.json"));
    CHECK(d.photo == "cat.png");
    CHECK(d.layers.empty());
    CHECK(d.depth == DepthSettings{});
    LightSettings lights_then;  // nor lights of one colour
    lights_then.auto_shared_colour = false;
    CHECK(d.lights == lights_then);
    RenderSettings then;  // a 1.0 file: its renders keep their pixels, without the plate's optics
    then.match_plate = false;  // or adaptive sampling
    then.noise_threshold = 0.0f;
    CHECK(d.render == then);
    CHECK(d.extra == json::object());

    json j = base_doc();
    // render.match_plate came in 1.5: on by default there, off in an older file unless it says so.
    j["version"] = "1.5";
    CHECK(parse_document(j, "memory").render.match_plate);
    j["version"] = "1.4";
    CHECK_FALSE(parse_document(j, "memory").render.match_plate);
    j["render"] = {{"match_plate", true}};
    CHECK(parse_document(j, "memory").render.match_plate);
    j.erase("render");
    // lights.auto_shared_colour came in 1.6, the same way.
    j["version"] = "1.6";
    CHECK(parse_document(j, "memory").lights.auto_shared_colour);
    j["version"] = "1.5";
    CHECK_FALSE(parse_document(j, "memory").lights.auto_shared_colour);
    j["lights"] = {{"auto_shared_colour", true}};
    CHECK(parse_document(j, "memory").lights.auto_shared_colour);
    j["lights"] = {{"auto_shared_colour", "yes"}};
    CHECK_THROWS_AS(parse_document(j, "memory"), InputError);
    j.erase("lights");
    // render.noise_threshold (adaptive sampling) came in 1.7: 0.45 there, 0.35 from 1.8, 0
    // (every pixel its samples) in an older file unless it says otherwise; out of [0, 10] it is
    // refused by name.
    j["version"] = "1.8";
    CHECK(parse_document(j, "memory").render.noise_threshold == Approx(0.35f));
    j["version"] = "1.7";
    CHECK(parse_document(j, "memory").render.noise_threshold == Approx(0.45f));
    j["version"] = "1.6";
    CHECK(parse_document(j, "memory").render.noise_threshold == 0.0f);
    j["render"] = {{"noise_threshold", 0.3}};
    CHECK(parse_document(j, "memory").render.noise_threshold == Approx(0.3f));
    j["render"] = {{"noise_threshold", -0.1}};
    CHECK_THAT(parse_error_of(j), Contains("render.noise_threshold"));
    j.erase("render");

    j["version"] = "1.2";
    j["layers"][0] = {{"strokes", {{{"points", {{5, 6, 1}}}}}}};
    const Document e = parse_document(j, "memory");
    // A file older than 1.2 keeps the hair defaults of its time: no colour from the photo, dark roots.
    j["version"] = "1.1";
    const Document old = parse_document(j, "memory");
    CHECK(old.layers.at(0).defaults.photo_colour == 0.0f);
    CHECK(old.layers.at(0).strokes.at(0).params.photo_colour == 0.0f);
    CHECK(old.layers.at(0).defaults.root_colour == Rgb{0.030f, 0.020f, 0.012f});
    CHECK(e.layers.at(0).defaults.photo_colour == 1.0f);
    const Layer& l = e.layers.at(0);
    CHECK(l.name == "Fur");
    CHECK(l.visible);
    CHECK(l.mode == LayerMode::Strokes);
    CHECK(l.gravity == Vec3{0, 1, 0});
    CHECK(l.defaults == HairParams{});
    CHECK(l.shading_model == "kajiya-kay");
    const Stroke& s = l.strokes.at(0);
    CHECK(s.tool == Tool::Grow);
    CHECK(s.radius == 20.0f);
    CHECK(s.seed == 1);
    CHECK(s.points.at(0) == StrokePoint{5, 6, 1, 0, 0, 0});
    CHECK(s.extra == json::object());
}

TEST_CASE("A stroke's missing hair parameters come from its layer's defaults", "[document]") {
    json j = base_doc();
    j["layers"][0]["defaults"] = {{"length", 30}, {"curl", 2}};
    j["layers"][0]["strokes"][0]["params"] = {{"density", 2.5}};
    const Document d = parse_document(j, "memory");
    const HairParams& p = d.layers[0].strokes[0].params;
    CHECK(p.length == 30.0f);
    CHECK(p.curl == 2.0f);
    CHECK(p.density == 2.5f);
    CHECK(d.layers[0].strokes[1].params == d.layers[0].defaults);  // no params at all
}

TEST_CASE("A stroke's params are written as their differences from the layer's defaults", "[document]") {
    Document d;
    d.photo = "p.png";
    Layer l;
    l.defaults.length = 25.0f;
    Stroke s;
    s.points = {{1, 1, 1, 0, 0, 0}};
    s.params = l.defaults;
    l.strokes.push_back(s);
    s.params.curl = 3.0f;
    s.params.root_colour = {0.5f, 0.5f, 0.5f};
    l.strokes.push_back(s);
    d.layers.push_back(l);
    const json j = to_json(d);
    CHECK(j["layers"][0]["strokes"][0]["params"] == json::object());
    CHECK(j["layers"][0]["strokes"][1]["params"] == json::parse(R"({"curl": 3.0, "root_colour": [0.5, 0.5, 0.5]})"));
    CHECK(json::parse(to_json_text(d)) == j);
    const Document back = parse_document(j, "memory");
    CHECK(back == d);
    CHECK(back.layers[0].strokes[1].params.length == 25.0f);
}

TEST_CASE("Stroke points are read as short arrays or long arrays or objects", "[document]") {
    json j = base_doc();
    j["layers"][0]["strokes"][0]["points"] = json::parse(
        R"([[1, 2, 0.5], [3, 4, 0.25, 10, -10, 0.5], {"x": 5, "y": 6}, {"x": 7, "y": 8, "pressure": 0.1, "time": 2}])");
    const Document d = parse_document(j, "memory");
    const auto& pts = d.layers[0].strokes[0].points;
    REQUIRE(pts.size() == 4);
    CHECK(pts[0] == StrokePoint{1, 2, 0.5f, 0, 0, 0});
    CHECK(pts[1] == StrokePoint{3, 4, 0.25f, 10, -10, 0.5f});
    CHECK(pts[2] == StrokePoint{5, 6, 1, 0, 0, 0});
    CHECK(pts[3] == StrokePoint{7, 8, 0.1f, 0, 0, 2});
    // Written compactly: three numbers when tilt and time are zero, six otherwise.
    const json out = to_json(d);
    CHECK(out["layers"][0]["strokes"][0]["points"][0] == json::parse("[1.0, 2.0, 0.5]"));
    CHECK(out["layers"][0]["strokes"][0]["points"][3] == json::parse("[7.0, 8.0, 0.1, 0.0, 0.0, 2.0]"));
}

TEST_CASE("Seeds are whole numbers or decimal strings", "[document]") {
    auto seed_of = [](const json& v) {
        json j = base_doc();
        j["layers"][0]["strokes"][0]["seed"] = v;
        return parse_document(j, "memory").layers[0].strokes[0].seed;
    };
    CHECK(seed_of(5) == 5);
    CHECK(seed_of(0) == 0);
    CHECK(seed_of(json::parse("18446744073709551615")) == std::numeric_limits<std::uint64_t>::max());
    CHECK(seed_of("18446744073709551615") == std::numeric_limits<std::uint64_t>::max());
    CHECK(seed_of(1e3) == 1000);
    for (const json& bad : {json(-1), json(1.5), json("abc"), json("-3"), json("18446744073709551616"), json(true),
                           json(1e300)}) {
        INFO(bad.dump());
        json j = base_doc();
        j["layers"][0]["strokes"][0]["seed"] = bad;
        CHECK_THAT(parse_error_of(j), Contains("doc.json: layers[0].strokes[0].seed: must be a whole number"));
    }
}

TEST_CASE("The complete example loads and is written back byte for byte", "[document]") {
    const std::string path = doc_path("example.json");
    const Document d = load_document(path);
    REQUIRE(d.layers.size() == 2);
    CHECK(d.layers[0].mode == LayerMode::Fill);
    CHECK(d.layers[1].strokes.size() == 2);
    CHECK(d.layers[1].strokes[1].tool == Tool::Comb);
    CHECK(d.layers[1].extra["x_note"] == "painted along the cat's forehead");
    CHECK(d.lights.mode == LightMode::Both);
    CHECK(d.depth.suppress_highlights);
    // The photo is the example cat (451 x 300), so the strokes must lie on it.
    CHECK(fs::exists(d.resolve(d.photo)));
    validate_document(d, 451, 300, path);
    CHECK(to_json_text(d) == read_text(path));
}

TEST_CASE("The example in docs/file-format.md is the example file", "[document]") {
    const std::string md = read_text(pelt::test::data_path("../../docs/file-format.md"));
    const std::string marker = "<!-- example: tests/data/documents/example.json -->";
    const std::size_t at = md.find(marker);
    REQUIRE(at != std::string::npos);
    const std::size_t begin = md.find("```json\n", at);
    REQUIRE(begin != std::string::npos);
    const std::size_t end = md.find("```", begin + 8);
    REQUIRE(end != std::string::npos);
    CHECK(md.substr(begin + 8, end - begin - 8) == read_text(doc_path("example.json")));
}

// ---------------------------------------------------------------------------------------------
// Unknown fields and versions

TEST_CASE("Unknown fields survive a load and a save", "[document]") {
    TempDir tmp;
    json j = base_doc();
    j["x_top"] = {{"nested", {1, 2, 3}}};
    j["editor_state"] = {{"zoom", 2}};  // top level: any unknown key is kept
    j["layers"][0]["blend"] = "multiply";  // in a layer
    j["layers"][0]["strokes"][1]["recorded_with"] = {{"tablet", "X"}};  // in a stroke
    j["layers"][0]["defaults"]["x_comment"] = "soft";  // in hair parameters: extensions only
    j["layers"][0]["strokes"][0]["points"][1] = {{"x", 20}, {"y", 12}, {"pressure", 0.5}, {"x_force", 3}};
    j["depth"] = {{"multiplier", 0.5}, {"highlights", {{"x-tuned", true}}}};
    j["lights"] = {{"manual", {{{"colour", {1, 1, 1}}}, {{"x_name", "key light"}}}}};
    j["render"] = {{"x_denoise", false}};
    write_text(tmp.path("in.json"), j.dump(2));

    const Document d = load_document(tmp.path("in.json"));
    CHECK(d.extra["x_top"]["nested"] == json({1, 2, 3}));
    CHECK(d.extra["editor_state"]["zoom"] == 2);
    CHECK(d.layers[0].extra["blend"] == "multiply");
    CHECK(d.layers[0].strokes[1].extra["recorded_with"]["tablet"] == "X");
    // below Document, Layer and Stroke: kept at the same relative path in the enclosing extra
    CHECK(d.layers[0].extra["defaults"]["x_comment"] == "soft");
    CHECK(d.layers[0].strokes[0].extra["points"][1]["x_force"] == 3);
    CHECK(d.extra["depth"]["highlights"]["x-tuned"] == true);
    CHECK(d.extra["lights"]["manual"][1]["x_name"] == "key light");
    CHECK(d.extra["render"]["x_denoise"] == false);
    CHECK(d.depth.multiplier == 0.5f);

    save_document(d, tmp.path("out.json"));
    const json saved = json::parse(read_text(tmp.path("out.json")));
    CHECK(saved["x_top"]["nested"] == json({1, 2, 3}));
    CHECK(saved["editor_state"]["zoom"] == 2);
    CHECK(saved["layers"][0]["blend"] == "multiply");
    CHECK(saved["layers"][0]["strokes"][1]["recorded_with"]["tablet"] == "X");
    CHECK(saved["layers"][0]["defaults"]["x_comment"] == "soft");
    CHECK(saved["layers"][0]["defaults"]["length"] == 10.0);
    CHECK(saved["layers"][0]["strokes"][0]["points"][0].is_array());
    CHECK(saved["layers"][0]["strokes"][0]["points"][1]["x_force"] == 3);  // written as an object
    CHECK(saved["layers"][0]["strokes"][0]["points"][1]["pressure"] == 0.5);
    CHECK(saved["depth"]["highlights"]["x-tuned"] == true);
    CHECK(saved["depth"]["highlights"]["ratio_start"].is_number());
    CHECK(saved["lights"]["manual"][1]["x_name"] == "key light");
    CHECK(saved["render"]["x_denoise"] == false);
    CHECK(saved["version"] == "1.8");
    const Document again = load_document(tmp.path("out.json"));
    CHECK(again == d);
    CHECK(json::parse(to_json_text(d)) == to_json(d));  // the text and the JSON value agree
}

TEST_CASE("A known field wins over an extra of the same name", "[document]") {
    Document d;
    d.photo = "p.png";
    d.layers.emplace_back();
    d.layers[0].extra["name"] = "not this";
    d.extra["photo"] = "nor this";
    const json j = to_json(d);
    CHECK(j["layers"][0]["name"] == "Fur");
    CHECK(j["photo"] == "p.png");
}

TEST_CASE("Unknown fields in objects of fixed shape are refused as typos in a 1.0 file", "[document]") {
    json j = base_doc();
    j["layers"][0]["defaults"]["lenght"] = 12;
    CHECK_THAT(parse_error_of(j),
               Contains("doc.json: layers[0].defaults.lenght: unknown field (did you mean \"length\"?)"));
    j = base_doc();
    j["depth"] = {{"sigma_spatial", 2}};
    CHECK_THAT(parse_error_of(j), Contains("depth.sigma_spatial: unknown field (did you mean \"sigma_spatial_pct\"?)"));
    j = base_doc();
    j["render"] = {{"wobble", 2}};
    CHECK_THAT(parse_error_of(j), Contains("render.wobble: unknown field; fields of your own must start with \"x_\""));
    j = base_doc();
    j["layers"][0]["strokes"][1]["points"][0] = {{"x", 1}, {"y", 2}, {"force", 1}};
    CHECK_THAT(parse_error_of(j), Contains("layers[0].strokes[1].points[0].force: unknown field"));
    j = base_doc();
    j["layers"][0]["modulation"] = {{"length", "a.png"}, {"colour", "b.png"}};
    CHECK_THAT(parse_error_of(j), Contains("layers[0].modulation.colour: unknown field"));
}

TEST_CASE("A newer minor version loads and keeps its new fields and its version", "[document]") {
    json j = base_doc();
    j["version"] = "1.9";
    j["layers"][0]["defaults"]["wave"] = 3;
    j["layers"][0]["strokes"][1]["points"][0] = {{"x", 30}, {"y", 30}, {"force", 1}};
    j["lights"] = {{"sky_model", "hosek"}};
    const Document d = parse_document(j, "new.json");
    CHECK(d.layers[0].extra["defaults"]["wave"] == 3);
    CHECK(d.layers[0].strokes[1].extra["points"][0]["force"] == 1);
    CHECK(d.extra["lights"]["sky_model"] == "hosek");
    CHECK(d.extra["version"] == "1.9");
    const json out = to_json(d);
    CHECK(out["version"] == "1.9");  // so that its new fields are acceptable when it is read again
    CHECK(out["layers"][0]["defaults"]["wave"] == 3);
    CHECK(parse_document_text(to_json_text(d), "again.json") == d);
    // The same new fields in a file that says 1.0 are typos.
    j["version"] = "1.0";
    CHECK_THAT(parse_error_of(j), Contains("unknown field"));
}

TEST_CASE("A newer major version or another format is refused", "[document]") {
    const std::string e = input_error([] { (void)load_document(doc_path("invalid/newer-major.json")); });
    CHECK_THAT(e, Contains("newer-major.json: version: this file needs Pelt document format version 2"));
    CHECK_THAT(e, Contains("this build reads 1.x"));
    json j = base_doc();
    j["version"] = "13.2";
    CHECK_THAT(parse_error_of(j), Contains("version: this file needs Pelt document format version 13 "));
    j["version"] = "0.9";
    CHECK_THAT(parse_error_of(j), Contains("version: unknown format version \"0.9\""));
    for (const json& bad : {json(1.0), json("1"), json("1.x"), json("v1.0"), json("1.0.0")}) {
        INFO(bad.dump());
        j["version"] = bad;
        CHECK_THAT(parse_error_of(j), Contains("version: must be a string \"MAJOR.MINOR\""));
    }
    j = base_doc();
    j.erase("version");
    CHECK_THAT(parse_error_of(j), Contains("version: missing"));
    j = base_doc();
    j["format"] = "gimp-xcf";
    CHECK_THAT(parse_error_of(j), Contains("format: expected \"pelt-document\" (got the string \"gimp-xcf\")"));
    j.erase("format");
    CHECK_THAT(parse_error_of(j), Contains("format: missing: not a Pelt document"));
    CHECK_THAT(parse_error_of(json::array()), Contains("doc.json: top level: a Pelt document must be a JSON object"));
}

// ---------------------------------------------------------------------------------------------
// Invalid documents

TEST_CASE("Invalid sample documents are refused with the JSON path of the bad field", "[document]") {
    struct Case {
        const char* file;
        const char* expect;
    };
    const Case cases[] = {
        {"negative-radius.json", "layers[0].strokes[1].radius: must be a positive number (got -3)"},
        {"empty-stroke.json", "layers[0].strokes[1].points: a stroke needs at least one point"},
        {"unknown-tool.json", "layers[0].strokes[1].tool: unknown tool \"brush\" (expected one of grow, comb, erase)"},
        {"wrong-type.json", "layers[0].strokes[1].params.density: must be a number (got the string \"thick\")"},
        {"overflow.json", "layers[0].strokes[1].radius: must be a finite number (got 1e999, which is out of range)"},
        {"bad-depth.json", "depth.sigma_spatial_pct: spatial sigma must be in (0, 100]"},
        {"newer-major.json", "version: this file needs Pelt document format version 2"},
        {"syntax-error.json", "line 10, column 50: not valid JSON"},
    };
    for (const Case& c : cases) {
        INFO(c.file);
        const std::string path = doc_path(std::string("invalid/") + c.file);
        const std::string e = input_error([&] { (void)load_document(path); });
        CHECK_THAT(e, Contains(path + ": " + c.expect));
    }
    // Parses, but its second point is far off the 451 x 300 photo.
    const std::string far = doc_path("invalid/far-outside.json");
    const Document d = load_document(far);
    CHECK_THAT(input_error([&] { validate_document(d, 451, 300, far); }),
               Contains(far + ": layers[0].strokes[1].points[1]: point (900, 200) is far outside the 451 x 300 photo"));
}

TEST_CASE("Each kind of bad value is refused with its JSON path", "[document]") {
    struct Case {
        const char* pointer;  // JSON pointer into base_doc()
        json value;
        const char* expect;
    };
    const std::vector<Case> cases = {
        {"/photo", 3, "photo: must be a string (got 3)"},
        {"/photo", "", "photo: must name the photo"},
        {"/layers", json::object(), "layers: must be an array of layers (got an empty object)"},
        {"/layers/0", "fur", "layers[0]: must be an object (got the string \"fur\")"},
        {"/layers/0/visible", 1, "layers[0].visible: must be true or false (got 1)"},
        {"/layers/0/mode", "paint", "layers[0].mode: unknown layer mode \"paint\" (expected one of fill, strokes)"},
        {"/layers/0/gravity", json({0, 0, 0}), "layers[0].gravity: must not be the zero vector"},
        {"/layers/0/gravity", json({0, 1}), "layers[0].gravity: must be an array [x, y, z] of 3 numbers"},
        {"/layers/0/shading_model", "phong", "layers[0].shading_model: unknown shading model \"phong\""},
        {"/layers/0/matte", json::array(), "layers[0].matte: must be a string (got an empty array)"},
        {"/layers/0/defaults/density", 2000, "layers[0].defaults.density: must be in [0, 1000] (got 2000)"},
        {"/layers/0/defaults/density", -1, "layers[0].defaults.density: must be in [0, 1000] (got -1)"},
        {"/layers/0/defaults/length", -2, "layers[0].defaults.length: must be in [0, 10000] (got -2)"},
        {"/layers/0/defaults/length", 1e6, "layers[0].defaults.length: must be in [0, 10000] (got 1000000)"},
        {"/layers/0/defaults/flatness", 1.5, "layers[0].defaults.flatness: must be in [0, 1] (got 1.5)"},
        {"/layers/0/defaults/taper", -0.1, "layers[0].defaults.taper: must be in [0, 1] (got -0.1)"},
        {"/layers/0/defaults/clumping", 2, "layers[0].defaults.clumping: must be in [0, 1] (got 2)"},
        {"/layers/0/defaults/clump_size", 0, "layers[0].defaults.clump_size: must be a positive number (got 0)"},
        {"/layers/0/defaults/root_colour", json({1, -1, 0}), "layers[0].defaults.root_colour[1]: must be in [0, 100] (got -1)"},
        {"/layers/0/defaults/tip_colour", json({1, 2, 300}), "layers[0].defaults.tip_colour[2]: must be in [0, 100] (got 300)"},
        {"/layers/0/defaults/tip_colour", json({1, 2, "x"}), "layers[0].defaults.tip_colour[2]: must be a number"},
        {"/layers/0/defaults/pressure", "tilt", "layers[0].defaults.pressure: unknown pressure mapping \"tilt\""},
        {"/layers/0/defaults", json::array(), "layers[0].defaults: must be an object (got an empty array)"},
        {"/layers/0/strokes/0/radius", -3, "layers[0].strokes[0].radius: must be a positive number (got -3)"},
        {"/layers/0/strokes/0/radius", 0, "layers[0].strokes[0].radius: must be a positive number (got 0)"},
        {"/layers/0/strokes/0/radius", 1e6, "layers[0].strokes[0].radius: must be at most 100000 (got 1000000)"},
        {"/layers/0/strokes/0/radius", 1e39, "layers[0].strokes[0].radius: must be a finite number (got 1e+39, too large for a 32-bit float)"},
        {"/layers/0/strokes/0/radius", nullptr, "layers[0].strokes[0].radius: must be a number (got null)"},
        {"/layers/0/strokes/0/smoothing", 3, "layers[0].strokes[0].smoothing: must be in [0, 1] (got 3)"},
        {"/layers/0/strokes/0/tool", "brush", "layers[0].strokes[0].tool: unknown tool \"brush\""},
        {"/layers/0/strokes/0/tool", 1, "layers[0].strokes[0].tool: must be a string, one of grow, comb, erase (got 1)"},
        {"/layers/0/strokes/1/points", json::array(), "layers[0].strokes[1].points: a stroke needs at least one point"},
        {"/layers/0/strokes/1/points", "none", "layers[0].strokes[1].points: must be an array of points"},
        {"/layers/0/strokes/1/points/0", json({1, 2, 1, 0}), "layers[0].strokes[1].points[0]: a point must be [x, y, pressure] or"},
        {"/layers/0/strokes/1/points/0", 7, "layers[0].strokes[1].points[0]: a point must be"},
        {"/layers/0/strokes/1/points/0", json({{"y", 2}}), "layers[0].strokes[1].points[0].x: missing"},
        {"/layers/0/strokes/1/points/0", json({1, 2, 1.5}), "layers[0].strokes[1].points[0][2]: must be in [0, 1] (got 1.5)"},
        {"/layers/0/strokes/1/points/0", json({1, 2, 1, 95, 0, 0}), "layers[0].strokes[1].points[0][3]: must be in [-90, 90] (got 95)"},
        {"/layers/0/strokes/1/points/0", json({1, 2, 1, 0, 0, -1}), "layers[0].strokes[1].points[0][5]: must be in [0, 10000000] (got -1)"},
        {"/layers/0/strokes/1/points/0", json({1, "2", 1}), "layers[0].strokes[1].points[0][1]: must be a number (got the string \"2\")"},
        {"/layers/0/strokes/1/params/curl", -1, "layers[0].strokes[1].params.curl: must be in [0, 100] (got -1)"},
        {"/depth/sigma_spatial_pct", 0, "depth.sigma_spatial_pct: spatial sigma must be in (0, 100]"},
        {"/depth/reshape", 40, "depth.reshape: reshape count must be in [0, 32]"},
        {"/depth/reshape", 1.5, "depth.reshape: must be a whole number (got 1.5)"},
        {"/depth/sigmoid_n", "x", "depth.sigmoid_n: must be a number"},
        {"/depth/suppress_highlights", "yes", "depth.suppress_highlights: must be true or false"},
        {"/depth/highlights", json({{"ratio_start", 3}}), "depth.highlights.ratio_start: highlight ratios must satisfy"},
        {"/depth/highlights", json({{"ratio_full", 1}}), "depth.highlights.ratio_full: highlight ratios must satisfy"},
        {"/depth/highlights", json({{"grow_pct", 50}}), "depth.highlights.grow_pct: highlight growth must be in [0, 10]"},
        {"/depth/highlights", json({{"min_over_average", -1}}), "depth.highlights.min_over_average: must be in [0, 100] (got -1)"},
        {"/lights/mode", "sun", "lights.mode: unknown light mode \"sun\" (expected one of auto, manual, both)"},
        {"/lights/auto_count", 1000, "lights.auto_count: must be a whole number in [0, 256] (got 1000)"},
        {"/lights/auto_count", 1e20, "lights.auto_count: must be a whole number of reasonable size"},
        {"/lights/manual", json({{{"intensity", -1}}}), "lights.manual[0].intensity: must be in [0, 1000] (got -1)"},
        {"/lights/manual", json({{{"direction", {0, 0, 0}}}}), "lights.manual[0].direction: must not be the zero vector"},
        {"/render/samples_per_pixel", 0, "render.samples_per_pixel: must be a whole number in [1, 4096] (got 0)"},
        {"/render/samples_per_pixel", 4097, "render.samples_per_pixel: must be a whole number in [1, 4096] (got 4097)"},
        {"/render/model", "lambert", "render.model: unknown shading model \"lambert\""},
        {"/render/min_width", -1, "render.min_width: must be in [0, 100] (got -1)"},
    };
    for (const Case& c : cases) {
        json j = base_doc();
        j[json::json_pointer(c.pointer)] = c.value;
        INFO(c.pointer << " = " << c.value.dump());
        CHECK_THAT(parse_error_of(j), Contains(std::string("doc.json: ") + c.expect));
    }
    json j = base_doc();
    j.erase("photo");
    CHECK_THAT(parse_error_of(j), Contains("doc.json: photo: missing"));
    j = base_doc();
    j.erase("layers");
    CHECK_THAT(parse_error_of(j), Contains("doc.json: layers: missing"));
    j = base_doc();
    j["layers"][0]["strokes"][0].erase("points");
    CHECK_THAT(parse_error_of(j), Contains("layers[0].strokes[0].points: missing (a stroke needs at least one point)"));
}

TEST_CASE("Numbers out of range of a double are refused with their path", "[document]") {
    std::string text = base_doc().dump();
    const std::string target = "\"radius\":15";
    REQUIRE(text.find(target) != std::string::npos);
    text.replace(text.find(target), target.size(), "\"radius\":-1e999");
    CHECK_THAT(text_error_of(text), Contains("doc.json: layers[0].strokes[1].radius: must be a finite number (got -1e999"));
    std::string in_array = base_doc().dump();
    const std::string pt = "[30,30,1]";
    REQUIRE(in_array.find(pt) != std::string::npos);
    in_array.replace(in_array.find(pt), pt.size(), "[30,2e400,1]");
    CHECK_THAT(text_error_of(in_array), Contains("doc.json: layers[0].strokes[1].points[0][1]: must be a finite number"));
}

TEST_CASE("Duplicate keys are refused", "[document]") {
    const std::string text =
        R"({"format": "pelt-document", "version": "1.0", "photo": "a.png", "photo": "b.png", "layers": []})";
    CHECK_THAT(text_error_of(text), Contains("doc.json: photo: duplicate key"));
}

TEST_CASE("Documents built in code are checked too", "[document]") {
    Document d;
    d.photo = "p.png";
    d.layers.emplace_back();
    d.layers[0].strokes.emplace_back();
    CHECK_THAT(input_error([&] { check_document(d); }), Contains("document: layers[0].strokes[0].points: a stroke needs at least one point"));
    d.layers[0].strokes[0].points.push_back({1, 2, 1, 0, 0, 0});
    check_document(d);
    d.layers[0].strokes[0].params.length = std::nanf("");
    CHECK_THAT(input_error([&] { check_document(d, "mine"); }), Contains("mine: layers[0].strokes[0].params.length: must be a finite number (got nan)"));
    d.layers[0].strokes[0].params.length = 5;
    d.layers[0].strokes[0].tool = Tool(7);
    CHECK_THAT(input_error([&] { check_document(d); }), Contains("layers[0].strokes[0].tool: is not one of grow, comb, erase"));
    d.layers[0].strokes[0].tool = Tool::Grow;
    d.depth.boundary_pct = -1;
    CHECK_THAT(input_error([&] { check_document(d); }), Contains("depth.boundary_pct: boundary fall-off must be in [0, 100]"));
}

TEST_CASE("validate_document refuses points far outside the image", "[document]") {
    Document d;
    d.photo = "p.png";
    d.layers.emplace_back();
    Stroke s;
    s.radius = 20;
    // 100 x 100 image: a point may lie up to 20 + 10 = 30 px beyond an edge.
    s.points = {{50, 50, 1, 0, 0, 0}, {129, 50, 1, 0, 0, 0}, {-29, -29, 1, 0, 0, 0}, {50, 129.5f, 1, 0, 0, 0}};
    d.layers[0].strokes.push_back(s);
    validate_document(d, 100, 100);
    for (const StrokePoint p : {StrokePoint{131, 50}, StrokePoint{-31, 50}, StrokePoint{50, 131}, StrokePoint{50, -31}}) {
        Document e = d;
        e.layers[0].strokes[0].points.push_back(p);
        CHECK_THAT(input_error([&] { validate_document(e, 100, 100, "doc.json"); }),
                   Contains("doc.json: layers[0].strokes[0].points[4]: point ("));
    }
    // The margin grows with the brush and with the image.
    Document e = d;
    e.layers[0].strokes[0].points.push_back({160, 50});
    CHECK_THROWS_AS(validate_document(e, 100, 100), InputError);
    e.layers[0].strokes[0].radius = 70;
    validate_document(e, 100, 100);
    e.layers[0].strokes[0].radius = 20;
    validate_document(e, 400, 100);  // 20 + 40
    CHECK_THROWS_AS(validate_document(d, 0, 100), UsageError);
}

// ---------------------------------------------------------------------------------------------
// JSON text and hostile files

TEST_CASE("A JSON syntax error reports its line and column", "[document]") {
    const std::string text = "{\n  \"format\": \"pelt-document\",\n  \"version\": ]\n}";
    const std::string e = text_error_of(text);
    CHECK_THAT(e, Contains("doc.json: line 3, column 14: not valid JSON"));
    CHECK_THAT(e, Contains("unexpected ']'"));
    CHECK_THAT(text_error_of("{\"format\": \"pelt-document\",\n\"layers\": [\n"), Contains("line 3, column 1: not valid JSON"));
    CHECK_THAT(text_error_of("{} x"), Contains("line 1, column 4: not valid JSON"));
    CHECK_THAT(text_error_of("{\"photo\": NaN}"), Contains("line 1, column 11: not valid JSON"));
    CHECK_THAT(text_error_of("{\"photo\": \"\xff\"}"), Contains("line 1, column 12: not valid JSON"));
    CHECK_THAT(text_error_of(""), Contains("line 1, column 1: not valid JSON"));
}

TEST_CASE("Deeply nested JSON is refused without a crash", "[document]") {
    const std::size_t n = 100000;
    // as the whole document, and hidden in an unknown field
    std::string deep = std::string(n, '[') + std::string(n, ']');
    CHECK_THAT(text_error_of(deep), Contains("doc.json: [0][0][0]"));
    CHECK_THAT(text_error_of(deep), Contains("nested deeper than 100 levels"));
    std::string hidden = base_doc().dump();
    hidden.insert(1, "\"x_deep\": " + deep + ", ");
    CHECK_THAT(text_error_of(hidden), Contains("doc.json: x_deep[0][0]"));
    std::string objects;
    for (std::size_t i = 0; i < n; ++i) objects += "{\"a\":";
    objects += "1" + std::string(n, '}');
    CHECK_THAT(text_error_of(objects), Contains("doc.json: a.a.a.a"));
    // The limit is adjustable; the schema itself needs 7 levels (root, layers, layer, strokes,
    // stroke, points, point).
    DocumentLimits tight;
    tight.max_nesting = 7;
    CHECK_NOTHROW(parse_document_text(base_doc().dump(), "doc.json", tight));
    tight.max_nesting = 6;
    CHECK_THAT(text_error_of(base_doc().dump(), tight), Contains("nested deeper than 6 levels"));
    // Already parsed JSON given to parse_document: the unknown field is measured before it is copied.
    json j = base_doc();
    json nested = 1;
    for (std::size_t i = 0; i < n; ++i) nested = json::array({std::move(nested)});
    j["x_deep"] = std::move(nested);
    CHECK_THAT(parse_error_of(j), Contains("doc.json: x_deep: nested deeper than 100 levels"));
}

TEST_CASE("Files and arrays over the size limits are refused", "[document]") {
    TempDir tmp;
    const std::string big = tmp.path("big.json");
    std::string text = base_doc().dump();
    text.insert(1, "\"x_padding\": \"" + std::string(5000, 'a') + "\", ");
    write_text(big, text);
    DocumentLimits limits;
    limits.max_file_bytes = 4096;
    CHECK_THAT(input_error([&] { (void)load_document(big, limits); }), Contains("big.json: file is 5"));
    CHECK_THAT(input_error([&] { (void)load_document(big, limits); }), Contains("over the limit of 4096 bytes"));
    CHECK_THAT(text_error_of(text, limits), Contains("over the limit of 4096"));
    CHECK_NOTHROW(load_document(big));

    DocumentLimits few;
    few.max_layers = 1;
    few.max_strokes_per_layer = 1;
    few.max_points_per_stroke = 1;
    few.max_manual_lights = 0;
    json j = base_doc();
    j["layers"].push_back(json::object());
    CHECK_THAT(input_error([&] { (void)parse_document(j, "doc.json", few); }),
               Contains("doc.json: layers: 2 layers, over the limit of 1"));
    few.max_layers = 2;
    CHECK_THAT(input_error([&] { (void)parse_document(j, "doc.json", few); }),
               Contains("doc.json: layers[0].strokes: 2 strokes, over the limit of 1"));
    few.max_strokes_per_layer = 2;
    CHECK_THAT(input_error([&] { (void)parse_document(j, "doc.json", few); }),
               Contains("doc.json: layers[0].strokes[0].points: 2 points, over the limit of 1"));
    few.max_points_per_stroke = 2;
    j["lights"] = {{"manual", {json::object()}}};
    CHECK_THAT(input_error([&] { (void)parse_document(j, "doc.json", few); }),
               Contains("doc.json: lights.manual: 1 lights, over the limit of 0"));
}

TEST_CASE("Missing and unreadable document files are refused", "[document]") {
    TempDir tmp;
    CHECK_THAT(input_error([&] { (void)load_document(tmp.path("none.json")); }), Contains("none.json: file not found"));
    CHECK_THAT(input_error([&] { (void)load_document(tmp.dir().string()); }), Contains("is a folder"));
    write_text(tmp.path("empty.json"), "");
    CHECK_THAT(input_error([&] { (void)load_document(tmp.path("empty.json")); }), Contains("empty.json: file is empty"));
    write_text(tmp.path("project.pelt"), std::string("PK\x03\x04", 4) + "rest");
    CHECK_THAT(input_error([&] { (void)load_document(tmp.path("project.pelt")); }), Contains("is a zip archive"));
    try {
        (void)load_document(tmp.path("none.json"));
    } catch (const InputError& e) {
        CHECK(e.kind() == ErrorKind::Input);
        CHECK(e.file() == tmp.path("none.json"));
    }
}

// ---------------------------------------------------------------------------------------------
// Paths

TEST_CASE("Paths in a document are relative to its file", "[document]") {
    const std::string path = doc_path("sub/relative.json");
    const Document d = load_document(path);
    const fs::path folder = fs::absolute(fs::path(path)).parent_path().lexically_normal();
    CHECK(d.base_dir == folder);
    CHECK(d.base_dir.is_absolute());
    CHECK(d.photo == "../photos/cat.png");  // stored as written
    CHECK(d.resolve(d.photo) == (folder.parent_path() / "photos" / "cat.png").string());
    CHECK(d.resolve(d.layers[0].matte) == (folder / "mattes" / "cat_matte.png").string());
    CHECK(d.resolve(d.layers[0].modulation.length) == (folder / "maps" / "length.png").string());
    CHECK(d.resolve(d.lights.background_matte) == "/absolute/background.png");
    CHECK(d.resolve("") == "");
    Document no_base = d;
    no_base.base_dir.clear();
    CHECK(no_base.resolve("a/./b.png") == "a/b.png");
}

TEST_CASE("Saving into another folder rebases the relative paths", "[document]") {
    TempDir tmp;
    fs::create_directories(tmp.dir() / "a" / "img");
    fs::create_directories(tmp.dir() / "b" / "c");
    json j = base_doc();
    j["photo"] = "img/cat.png";
    j["layers"][0]["matte"] = "../m.png";
    j["layers"][0]["modulation"] = {{"density", "img/d.png"}};
    j["lights"] = {{"background_matte", "/abs/bg.png"}};
    write_text(tmp.path("a/doc.json"), j.dump());
    const Document d = load_document(tmp.path("a/doc.json"));

    save_document(d, tmp.path("b/c/doc.json"));
    const json saved = json::parse(read_text(tmp.path("b/c/doc.json")));
    CHECK(saved["photo"] == "../../a/img/cat.png");
    CHECK(saved["layers"][0]["matte"] == "../../m.png");
    CHECK(saved["layers"][0]["modulation"]["density"] == "../../a/img/d.png");
    CHECK(saved["layers"][0]["modulation"]["length"] == "");
    CHECK(saved["lights"]["background_matte"] == "/abs/bg.png");
    const Document moved = load_document(tmp.path("b/c/doc.json"));
    CHECK(moved.resolve(moved.photo) == d.resolve(d.photo));
    CHECK(moved.resolve(moved.layers[0].matte) == d.resolve(d.layers[0].matte));
    CHECK(moved.resolve(moved.layers[0].modulation.density) == d.resolve(d.layers[0].modulation.density));
    CHECK(d.photo == "img/cat.png");  // the caller's document is unchanged

    // rebase_document gives the document that follows the file
    const Document r = rebase_document(d, tmp.dir() / "b" / "c");
    CHECK(r.photo == "../../a/img/cat.png");
    CHECK(r.base_dir == (tmp.dir() / "b" / "c").lexically_normal());
    CHECK(r == moved);

    // Saving beside the original keeps the paths exactly as written.
    save_document(d, tmp.path("a/copy.json"));
    CHECK(json::parse(read_text(tmp.path("a/copy.json")))["photo"] == "img/cat.png");
}

TEST_CASE("save_document replaces the file atomically and reports failures", "[document]") {
    TempDir tmp;
    Document d = full_document();
    const std::string path = tmp.path("doc.json");
    write_text(path, "old contents");
    save_document(d, path);
    CHECK(load_document(path) == rebase_document(d, tmp.dir()));
    d.layers.pop_back();
    save_document(d, path);  // over an existing document
    CHECK(load_document(path).layers.size() == 1);
    std::size_t files = 0;
    for (const auto& entry : fs::directory_iterator(tmp.dir())) {
        (void)entry;
        ++files;
    }
    CHECK(files == 1);  // no temporary left behind
    CHECK_THROWS_AS(save_document(d, tmp.path("missing/doc.json")), ProcessingError);
    CHECK_THROWS_AS(save_document(d, tmp.dir().string()), ProcessingError);
}

// ---------------------------------------------------------------------------------------------
// The data model

TEST_CASE("Document equality ignores base_dir but sees everything else", "[document]") {
    Document a = full_document(), b = full_document();
    b.base_dir = "/elsewhere";
    CHECK(a == b);
    b.extra["x_more"] = 1;
    CHECK_FALSE(a == b);
    b = a;
    b.depth.highlights.min_over_average += 0.5f;
    CHECK_FALSE(a == b);
    CHECK_FALSE(a.depth == b.depth);
    b = a;
    b.layers[0].strokes[0].points[1].time = 9;
    CHECK(a != b);
    b = a;
    b.render.shadows = !b.render.shadows;
    CHECK(a != b);
}

TEST_CASE("Enum names are the lowercase strings of the file format", "[document]") {
    CHECK(std::string(to_string(Tool::Grow)) == "grow");
    CHECK(std::string(to_string(Tool::Comb)) == "comb");
    CHECK(std::string(to_string(Tool::Erase)) == "erase");
    CHECK(std::string(to_string(LayerMode::Fill)) == "fill");
    CHECK(std::string(to_string(LayerMode::Strokes)) == "strokes");
    CHECK(std::string(to_string(PressureMapping::None)) == "none");
    CHECK(std::string(to_string(PressureMapping::Density)) == "density");
    CHECK(std::string(to_string(PressureMapping::Length)) == "length");
    CHECK(std::string(to_string(PressureMapping::Both)) == "both");
    CHECK(std::string(to_string(LightMode::Auto)) == "auto");
    CHECK(std::string(to_string(LightMode::Manual)) == "manual");
    CHECK(std::string(to_string(LightMode::Both)) == "both");
}

TEST_CASE("Layer shading parameters round-trip and are range-checked", "[document]") {
    Document d;
    d.photo = "cat.png";
    Layer l;
    l.shading.exponent = 120.0f;
    l.shading.specular_colour = {0.9f, 0.8f, 0.7f};
    d.layers.push_back(l);
    const Document back = parse_document(to_json(d), "mem");
    CHECK(back.layers[0].shading == l.shading);
    nlohmann::json j = to_json(d);
    j["layers"][0]["shading"]["exponent"] = 0.0;
    CHECK_THROWS_WITH(parse_document(j, "mem"), Catch::Contains("layers[0].shading.exponent"));
}
