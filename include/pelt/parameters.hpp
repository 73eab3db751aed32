// The document's hair parameters and render settings, each written out once: a row per parameter
// with its JSON key, where it lives in the struct, the range the document reader accepts, the
// range and precision the app's slider offers, and what the app calls it. The JSON reader, checker
// and writer (pelt/document_json.hpp) and the app's brush dock and render panel all walk these
// tables, so a parameter added here is read, checked, saved and shown.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "pelt/document.hpp"

namespace pelt {

template <class S>
struct Param {
    using Member = std::variant<float S::*, int S::*, bool S::*, std::uint64_t S::*, std::string S::*, Rgb S::*,
                                PressureMapping S::*, Scattering S::*>;
    const char* key;          // the JSON key, also the app's control name (camelCase: photoColour)
    Member member;
    // What the reader accepts (numbers and each colour component): [min, max], or (min, max] when
    // min_exclusive. Strings are checked by what they name (a shading model), flags and seeds not.
    double min = 0, max = 0;
    bool min_exclusive = false;
    // The app's slider: from slider_min to slider_max with `decimals` decimals; slider_max <=
    // slider_min: no slider (the app shows the parameter another way, or not at all).
    double slider_min = 0, slider_max = 0;
    int decimals = 2;
    const char* label = "";   // English; the app translates it
    const char* tooltip = "";
    const char* unit = "";    // "px" where the value is in photo pixels
    bool advanced = false;    // the app shows its slider under "More" (folded away at first)
    bool on_slider() const { return slider_max > slider_min; }
};

const std::vector<Param<HairParams>>& hair_parameters();
const std::vector<Param<RenderSettings>>& render_parameters();
// The row of `key`, or null.
const Param<HairParams>* find_hair_parameter(std::string_view key);
const Param<RenderSettings>* find_render_parameter(std::string_view key);

// The control name the app gives a parameter: its key in camelCase ("photo_colour" -> "photoColour").
std::string parameter_control_name(std::string_view key);

}  // namespace pelt
