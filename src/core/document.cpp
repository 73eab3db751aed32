// The document data model: path resolution, enum names, equality. JSON lives in document_json.cpp.
#include "pelt/document.hpp"

#include <algorithm>
#include <cmath>

#include "pelt/error.hpp"

namespace fs = std::filesystem;

namespace pelt {

std::string Document::resolve(const std::string& path) const {
    if (path.empty()) return {};
    if (is_embedded_image(path)) return path;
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

const char* to_string(LayerDirection d) {
    switch (d) {
        case LayerDirection::Gravity: return "gravity";
        case LayerDirection::Photo: return "photo";
    }
    return "?";
}

const char* to_string(StrokeDirection d) {
    switch (d) {
        case StrokeDirection::Stroke: return "stroke";
        case StrokeDirection::Photo: return "photo";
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

const char* to_string(Scattering s) {
    switch (s) {
        case Scattering::Single: return "single";
        case Scattering::Dual: return "dual";
        case Scattering::Path: return "path";
    }
    return "?";
}

namespace {
float image_scale(int width, int height) { return float(std::sqrt(double(std::max(1, width)) * double(std::max(1, height)))); }
}  // namespace

Layer new_layer(int width, int height, LayerMode mode) {
    Layer l;
    l.mode = mode;
    const HairParams base;
    l.defaults.length = std::max(4.0f, 0.015f * image_scale(width, height));
    l.defaults.clump_size = base.clump_size * l.defaults.length / base.length;
    l.defaults.photo_colour = 1.0f;
    // A new fill follows the strands the photo shows (gravity where it shows none), lying along
    // the surface as a pelt's hairs do, so that they show the photo's direction: standing at the
    // default 0.6 they are seen end-on and show little, and even a tenth of the normal in them
    // fans them out from every bump the luminance gives the depth, into tufts that cross.
    if (mode == LayerMode::Fill) {
        l.direction = LayerDirection::Photo;
        l.defaults.flatness = 1.0f;
        l.defaults.density = kNewFillDensity;
    }
    return l;
}

float strand_hair_length(double dash_px, int width, int height) {
    const float base = new_layer(width, height, LayerMode::Strokes).defaults.length;
    if (!(dash_px > 0.0) || !std::isfinite(dash_px)) return base;
    return std::clamp(kHairPerDash * float(dash_px), 0.35f * base, 3.0f * base);
}

void apply_strand_length(Layer& layer, double dash_px, int width, int height) {
    const HairParams base;
    layer.defaults.length = strand_hair_length(dash_px, width, height);
    layer.defaults.clump_size = base.clump_size * layer.defaults.length / base.length;
}

float new_brush_radius(int width, int height) { return std::max(4.0f, 0.02f * image_scale(width, height)); }

DepthSettings new_document_depth() {
    DepthSettings d;
    d.multiplier = 0.15f;
    return d;
}

bool operator==(const DepthSettings& a, const DepthSettings& b) {
    const HighlightSettings &ha = a.highlights, &hb = b.highlights;
    return a.sigmoid_n == b.sigmoid_n && a.sigma_spatial_pct == b.sigma_spatial_pct &&
           a.sigma_intensity_pct == b.sigma_intensity_pct && a.multiplier == b.multiplier &&
           a.reshape == b.reshape && a.boundary_pct == b.boundary_pct &&
           a.suppress_highlights == b.suppress_highlights && ha.ratio_start == hb.ratio_start &&
           ha.ratio_full == hb.ratio_full && ha.scale_pct == hb.scale_pct && ha.grow_pct == hb.grow_pct &&
           ha.min_over_average == hb.min_over_average && ha.method == hb.method;
}

bool operator==(const Document& a, const Document& b) {
    return a.photo == b.photo && a.depth == b.depth && a.depth_edits == b.depth_edits && a.layers == b.layers && a.active_layer == b.active_layer && a.lights == b.lights &&
           a.render == b.render && a.extra == b.extra;
}

namespace {
struct MimeType {
    const char* mime;
    const char* ext;
};
constexpr MimeType kImageTypes[] = {{"image/png", ".png"},  {"image/jpeg", ".jpg"},       {"image/tiff", ".tif"},
                                    {"image/x-exr", ".exr"}, {"image/aces", ".exr"},      {"image/vnd.radiance", ".hdr"}};
constexpr const char* kBase64 = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
}  // namespace

bool is_embedded_image(const std::string& ref) { return ref.rfind("data:", 0) == 0; }

std::vector<unsigned char> decode_embedded_image(const std::string& ref, std::string* extension) {
    if (!is_embedded_image(ref)) throw UsageError("not an embedded image (a data: URI)");
    const std::size_t comma = ref.find(',');
    if (comma == std::string::npos) throw UsageError("embedded image: no ',' before the data");
    const std::string head = ref.substr(5, comma - 5);  // "image/png;base64"
    const std::size_t semi = head.find(';');
    const std::string mime = head.substr(0, semi);
    if (semi == std::string::npos || head.substr(semi) != ";base64")
        throw UsageError("embedded image: only base64 data is supported (data:TYPE;base64,...)");
    const MimeType* type = nullptr;
    for (const MimeType& t : kImageTypes)
        if (mime == t.mime) type = &t;
    if (!type) throw UsageError("embedded image: unsupported type '" + mime + "' (png, jpeg, tiff, x-exr, vnd.radiance)");
    if (extension) *extension = type->ext;
    int value[256];
    for (int& v : value) v = -1;
    for (int i = 0; i < 64; ++i) value[static_cast<unsigned char>(kBase64[i])] = i;
    std::vector<unsigned char> out;
    out.reserve((ref.size() - comma) / 4 * 3);
    std::uint32_t acc = 0;
    int bits = 0, pad = 0;
    for (std::size_t i = comma + 1; i < ref.size(); ++i) {
        const unsigned char c = static_cast<unsigned char>(ref[i]);
        if (c == '=') {
            ++pad;
            continue;
        }
        if (pad || value[c] < 0) throw UsageError("embedded image: invalid base64 at character " + std::to_string(i));
        acc = (acc << 6) | std::uint32_t(value[c]);
        bits += 6;
        if (bits >= 8) {
            bits -= 8;
            out.push_back(static_cast<unsigned char>((acc >> bits) & 0xff));
        }
    }
    if (pad > 2 || ((ref.size() - comma - 1) % 4) != 0) throw UsageError("embedded image: base64 length is not a multiple of 4");
    if (out.empty()) throw UsageError("embedded image: no data");
    return out;
}

std::string encode_embedded_image(const std::vector<unsigned char>& bytes, const std::string& extension) {
    const MimeType* type = nullptr;
    for (const MimeType& t : kImageTypes)
        if (extension == t.ext) {
            type = &t;  // the first type for an extension is its usual one (image/x-exr, not image/aces)
            break;
        }
    if (!type) throw UsageError("cannot embed a '" + extension + "' image");
    std::string s = std::string("data:") + type->mime + ";base64,";
    for (std::size_t i = 0; i < bytes.size(); i += 3) {
        const std::uint32_t n = (std::uint32_t(bytes[i]) << 16) | (i + 1 < bytes.size() ? std::uint32_t(bytes[i + 1]) << 8 : 0) |
                                (i + 2 < bytes.size() ? std::uint32_t(bytes[i + 2]) : 0);
        s += kBase64[(n >> 18) & 63];
        s += kBase64[(n >> 12) & 63];
        s += i + 1 < bytes.size() ? kBase64[(n >> 6) & 63] : '=';
        s += i + 2 < bytes.size() ? kBase64[n & 63] : '=';
    }
    return s;
}

}  // namespace pelt
