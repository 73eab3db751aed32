// The document data model: path resolution, enum names, equality. JSON lives in document_json.cpp.
#include "pelt/document.hpp"

namespace fs = std::filesystem;

namespace pelt {

std::string Document::resolve(const std::string& path) const {
    if (path.empty()) return {};
    const fs::path p(path);
    if (p.is_absolute() || base_dir.empty()) return p.lexically_normal().string();
    return (base_dir / p).lexically_normal().string();
}

const char* to_string(Tool t) {
    switch (t) {
        case Tool::Grow: return "grow";
        case Tool::Comb: return "comb";
        case Tool::Erase: return "erase";
    }
    return "?";
}

const char* to_string(LayerMode m) {
    switch (m) {
        case LayerMode::Fill: return "fill";
        case LayerMode::Strokes: return "strokes";
    }
    return "?";
}

const char* to_string(PressureMapping p) {
    switch (p) {
        case PressureMapping::None: return "none";
        case PressureMapping::Density: return "density";
        case PressureMapping::Length: return "length";
        case PressureMapping::Both: return "both";
    }
    return "?";
}

const char* to_string(LightMode m) {
    switch (m) {
        case LightMode::Auto: return "auto";
        case LightMode::Manual: return "manual";
        case LightMode::Both: return "both";
    }
    return "?";
}

bool operator==(const DepthSettings& a, const DepthSettings& b) {
    const HighlightSettings &ha = a.highlights, &hb = b.highlights;
    return a.sigmoid_n == b.sigmoid_n && a.sigma_spatial_pct == b.sigma_spatial_pct &&
           a.sigma_intensity_pct == b.sigma_intensity_pct && a.multiplier == b.multiplier &&
           a.reshape == b.reshape && a.boundary_pct == b.boundary_pct &&
           a.suppress_highlights == b.suppress_highlights && ha.ratio_start == hb.ratio_start &&
           ha.ratio_full == hb.ratio_full && ha.scale_pct == hb.scale_pct && ha.grow_pct == hb.grow_pct &&
           ha.min_over_average == hb.min_over_average;
}

bool operator==(const Document& a, const Document& b) {
    return a.photo == b.photo && a.depth == b.depth && a.layers == b.layers && a.lights == b.lights &&
           a.render == b.render && a.extra == b.extra;
}

}  // namespace pelt
