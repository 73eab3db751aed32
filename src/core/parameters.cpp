#include "pelt/parameters.hpp"

#include <algorithm>
#include <cctype>

namespace pelt {

namespace {
using H = HairParams;
using R = RenderSettings;
// A member added to HairParams needs its row below (and the test counting rows by type follows):
// 14 numbers, 2 colours and the pressure mapping, nothing else.
static_assert(sizeof(HairParams) == 14 * sizeof(float) + 2 * sizeof(Rgb) + sizeof(PressureMapping),
              "HairParams changed: give the new member its row in hair_parameters()");
}  // namespace

const std::vector<Param<HairParams>>& hair_parameters() {
    // The order is the order a document lists them in.
    static const std::vector<Param<H>> table = {
        {"length", &H::length, 0, 10000, false, 1, 200, 1, "Length", "Hair length in photo pixels (the range follows the photo's size)", "px"},
        {"density", &H::density, 0, 1000, false, 0.05, 10, 2, "Density", "Hairs per square pixel of surface"},
        {"root_colour", &H::root_colour, 0, 100, false, 0, 0, 2, "Root colour", "The hair's colour at its root (linear)"},
        {"tip_colour", &H::tip_colour, 0, 100, false, 0, 0, 2, "Tip colour", "The hair's colour at its tip (linear)"},
        {"flatness", &H::flatness, 0, 1, false, 0, 1, 2, "Flatness", "0: hair stands up along the surface normal; 1: it lies along the surface"},
        {"thickness", &H::thickness, 0, 1000, false, 0.05, 5, 2, "Thickness", "Width at the root, photo pixels", "px"},
        {"taper", &H::taper, 0, 1, false, 0, 1, 2, "Taper", "How much of the width the hair loses by its tip", "", true},
        {"randomness", &H::randomness, 0, 10, false, 0, 1, 2, "Randomness", "Random change of each hair's direction"},
        {"length_variation", &H::length_variation, 0, 2, false, 0, 1, 2, "Length variation", "How much hair lengths vary (relative)", "", true},
        {"luminance_variation", &H::luminance_variation, 0, 2, false, 0, 1, 2, "Brightness variation", "How much hairs' brightness varies (relative)", "", true},
        {"gravity", &H::gravity, 0, 100, false, 0, 4, 2, "Gravity", "How strongly the hair bends along the stroke (a fill: along the layer's gravity)", "", true},
        {"clumping", &H::clumping, 0, 1, false, 0, 1, 2, "Clumping", "How much tips gather into clumps"},
        {"clump_size", &H::clump_size, 0, 10000, true, 1, 60, 1, "Clump size", "Spacing of the clumps, photo pixels", "px", true},
        {"curl", &H::curl, 0, 100, false, 0, 4, 2, "Curl", "Turns of curl along the hair"},
        {"curl_radius", &H::curl_radius, 0, 1, false, 0, 0.5, 2, "Curl radius", "Radius of the curl, as a share of the hair's length", "", true},
        {"photo_colour", &H::photo_colour, 0, 1, false, 0, 1, 2, "Photo colour", "How much of the hair's colour comes from the photo under it"},
        {"pressure", &H::pressure, 0, 0, false, 0, 0, 0, "Pen pressure", "What the pen's pressure changes: none, length, density or both"},
    };
    return table;
}

const std::vector<Param<RenderSettings>>& render_parameters() {
    static const std::vector<Param<R>> table = {
        // The renderer's limit (its per-sample random streams are numbered below 4096).
        {"samples_per_pixel", &R::samples_per_pixel, 1, 4096, false, 0, 0, 0, "Samples", "Samples per pixel: more is less noise, slower"},
        {"scattering", &R::scattering, 0, 0, false, 0, 0, 0, "Scattering", "Single, dual (the fast default) or path-traced multiple scattering"},
        {"bounces", &R::bounces, 0, 1024, false, 0, 0, 0, "Bounces", "Path scattering: the most scattering events after the first hit"},
        {"model", &R::model, 0, 0, false, 0, 0, 0, "Shading", "The hair shading model of layers that name none"},
        {"seed", &R::seed, 0, 0, false, 0, 0, 0, "Seed", "Where the render's randomness starts"},
        {"min_width", &R::min_width, 0, 100, false, 0, 0, 2, "Least width", "Thinner hairs are widened to this and made more transparent", "px"},
        {"shadows", &R::shadows, 0, 0, false, 0, 0, 0, "Shadows", "Hairs shadow each other"},
        {"shadow_on_photo", &R::shadow_on_photo, 0, 0, false, 0, 0, 0, "Shadow on the photo", "Darken the photo under the fur by its shadow"},
        {"noise_threshold", &R::noise_threshold, 0, 10, false, 0, 2, 2, "Noise threshold", "Pixels noisier than this share of the photo's own fine detail take more samples (up to 4 times Samples), quiet ones half; 0 gives every pixel Samples", ""},
        {"match_plate", &R::match_plate, 0, 0, false, 0, 0, 0, "Match the plate", "Give the fur the photo's own sharpness, colour resolution and grain"},
    };
    return table;
}

namespace {
template <class S>
const Param<S>* find_in(const std::vector<Param<S>>& table, std::string_view key) {
    const auto it = std::find_if(table.begin(), table.end(), [key](const Param<S>& p) { return key == p.key; });
    return it == table.end() ? nullptr : &*it;
}
}  // namespace

const Param<HairParams>* find_hair_parameter(std::string_view key) { return find_in(hair_parameters(), key); }
const Param<RenderSettings>* find_render_parameter(std::string_view key) { return find_in(render_parameters(), key); }

std::string parameter_control_name(std::string_view key) {
    std::string out;
    bool up = false;
    for (const char c : key) {
        if (c == '_') {
            up = true;
            continue;
        }
        out += up ? char(std::toupper(static_cast<unsigned char>(c))) : c;
        up = false;
    }
    return out;
}

}  // namespace pelt
