// Specular-highlight detection, so highlights stop becoming depth spikes (the extension the fur
// paper proposes for its depth stage).
#pragma once

#include <array>

#include "pelt/image.hpp"

namespace pelt {

// How highlight suppression finds the highlights.
//  - Local: a pixel much brighter than its surroundings (highlight_confidence); it then gets no
//    weight in the filter. Finds small, sharp highlights on any colour; a broad one is shading.
//  - Colour: the dichromatic reflection model (Shafer 1985, "Using color to separate reflection
//    components"): a dielectric's light is its diffuse colour times the shading plus a
//    highlight of the light's colour. With one diffuse colour for the object and a white (white
//    balanced) light, each pixel splits into the two, and the depth is recovered from the
//    diffuse part alone. Removes broad highlights too, on a coloured object of one colour; on a
//    grey object there is no colour to separate by, and the luminance is used as it is.
enum class HighlightMethod { Local, Colour };

struct HighlightSettings {
    // A pixel is compared with the local geometric mean luminance around it (a masked Gaussian
    // of log luminance). Ratios below `ratio_start` are not highlights; above `ratio_full` they
    // are entirely; in between the confidence falls smoothly.
    float ratio_start = 1.6f;
    float ratio_full = 2.6f;
    float scale_pct = 4.0f;  // sigma of the local reference, percent of image width
    float grow_pct = 0.4f;   // highlights are grown by this much (percent of width) to take their halo
    // Highlights must also be bright in absolute terms: at least this multiple of the log-average.
    float min_over_average = 1.2f;
    HighlightMethod method = HighlightMethod::Local;  // the ratios, scale and growth are Local's
};

// Per-pixel confidence in [0, 1]: 1 where luminance can be trusted as shape, 0 on highlights.
// `luminance` is linear luminance; `matte` (optional) limits the local reference to the region.
Image highlight_confidence(const Image& luminance, const Image* matte, const HighlightSettings& settings = {});

// The diffuse part of a photo under the dichromatic model (HighlightMethod::Colour).
struct DiffuseSplit {
    Image luminance;                 // 1 channel: the luminance of the diffuse part (all of it where not separated)
    std::array<float, 3> colour{};   // the object's diffuse chromaticity (r + g + b = 1)
    float saturation = 0;            // of that colour: 0 grey, 1 a pure primary (1 - 3 min(r, g, b))
    bool separated = false;          // false: too grey (below kMinSaturation) or not one colour (residual): luminance as it is
    double specular_share = 0;       // of the region's light, the share found to be highlight
    // How far the region's pixels are from the model: the RMS of what the two colours leave,
    // over the RMS of the pixels. Above kMaxResidual the region is not one colour under a white
    // light (several objects, a textured one, a coloured light), and nothing is separated.
    float residual = 0;
};
constexpr float kMinSaturation = 0.08f;
constexpr float kMaxResidual = 0.1f;
// `rgba` linear RGB(A); `matte` (optional, >= 0.5 inside) the object, whose colour is the median
// chromaticity of its most saturated tenth (a highlight only desaturates).
DiffuseSplit diffuse_luminance(const Image& rgba, const Image* matte);

const char* to_string(HighlightMethod m);

}  // namespace pelt
