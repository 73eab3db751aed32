// The one table of hair parameters and render settings (pelt/parameters.hpp) drives the document's
// reader, checker and writer: every row is read, refused out of range with its path, and written.
#include <catch2/catch.hpp>

#include <set>

#include "pelt/document_json.hpp"
#include "pelt/error.hpp"
#include "pelt/parameters.hpp"

using namespace pelt;

namespace {
nlohmann::json doc_with_defaults(const nlohmann::json& defaults) {
    return {{"format", "pelt-document"}, {"version", "1.0"}, {"photo", "p.png"}, {"layers", nlohmann::json::array({{{"defaults", defaults}}})}};
}
std::string refusal(const nlohmann::json& j) {
    try {
        parse_document(j, "doc.json");
    } catch (const InputError& e) {
        return e.what();
    }
    return "";
}
}  // namespace

TEST_CASE("Every hair parameter row is read, checked and written by the document", "[parameters][document]") {
    const auto& table = hair_parameters();
    int floats = 0, colours = 0, choices = 0;
    std::set<std::string> keys;
    for (const auto& p : table) {
        CHECK(keys.insert(p.key).second);  // each parameter once
        floats += std::holds_alternative<float HairParams::*>(p.member);
        colours += std::holds_alternative<Rgb HairParams::*>(p.member);
        choices += std::holds_alternative<PressureMapping HairParams::*>(p.member);
        if (p.on_slider()) {
            INFO(p.key);
            CHECK(p.slider_min >= p.min);  // a slider never offers what the reader refuses
            CHECK(p.slider_max <= p.max);
            CHECK(std::string(p.label).size() > 0);
            CHECK(std::string(p.tooltip).size() > 0);
        }
    }
    CHECK(floats == 14);
    CHECK(colours == 2);
    CHECK(choices == 1);
    CHECK(parameter_control_name("photo_colour") == "photoColour");
    REQUIRE(find_hair_parameter("clump_size"));
    CHECK(find_hair_parameter("no_such") == nullptr);

    // Each number row: a value inside its range survives a save and a read; one past it is
    // refused with the field's path.
    for (const auto& p : table) {
        const auto* m = std::get_if<float HairParams::*>(&p.member);
        if (!m) continue;
        INFO(p.key);
        const double inside = p.on_slider() ? 0.5 * (p.slider_min + p.slider_max) : 0.5 * (p.min + p.max);
        const Document d = parse_document(doc_with_defaults({{p.key, inside}}), "doc.json");
        CHECK(d.layers[0].defaults.*(*m) == Approx(inside));
        const Document again = parse_document(to_json(d), "doc.json");
        CHECK(again.layers[0].defaults == d.layers[0].defaults);
        const std::string why = refusal(doc_with_defaults({{p.key, p.max + 1}}));
        CHECK(why.find(std::string("layers[0].defaults.") + p.key) != std::string::npos);
        if (p.min_exclusive) CHECK(!refusal(doc_with_defaults({{p.key, p.min}})).empty());
    }
    CHECK(refusal(doc_with_defaults({{"tip_colour", {0.1, -1, 0.1}}})).find("tip_colour[1]") != std::string::npos);
    CHECK(refusal(doc_with_defaults({{"pressure", "sideways"}})).find("pressure") != std::string::npos);
}

TEST_CASE("Every render setting row is read, checked and written by the document", "[parameters][document]") {
    nlohmann::json j = doc_with_defaults(nlohmann::json::object());
    j["render"] = {{"samples_per_pixel", 64}, {"scattering", "path"}, {"bounces", 3}, {"model", "chiang"},
                   {"seed", 99}, {"min_width", 0.25}, {"shadows", false}, {"shadow_on_photo", false}};
    const Document d = parse_document(j, "doc.json");
    CHECK(d.render.samples_per_pixel == 64);
    CHECK(d.render.scattering == Scattering::Path);
    CHECK(d.render.model == "chiang");
    CHECK(d.render.seed == 99);
    CHECK(!d.render.shadow_on_photo);
    CHECK(parse_document(to_json(d), "doc.json").render == d.render);
    CHECK(to_json(d)["render"].size() == render_parameters().size());
    j["render"]["samples_per_pixel"] = 5000;
    CHECK(refusal(j).find("render.samples_per_pixel") != std::string::npos);
    j["render"]["samples_per_pixel"] = 4;
    j["render"]["model"] = "plush";
    CHECK(refusal(j).find("render.model") != std::string::npos);
}
