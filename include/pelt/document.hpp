// The document: everything an artist's work consists of, in one Qt-free data model shared by
// the CLI, the renderer and the app. Serialised as JSON (pelt/document_json.hpp, docs/file-format.md).
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "pelt/depth.hpp"

namespace pelt {

// Linear-light RGB.
struct Rgb {
    float r = 0, g = 0, b = 0;
    friend bool operator==(const Rgb&, const Rgb&) = default;
};

struct Vec3 {
    float x = 0, y = 0, z = 0;
    friend bool operator==(const Vec3&, const Vec3&) = default;
};

// What stylus pressure scales.
enum class PressureMapping { None, Density, Length, Both };

// The parameters of one kind of hair. Lengths and widths in pixels of the photo.
struct HairParams {
    float length = 14.0f;               // hair length, px
    float density = 1.0f;               // hairs per square pixel of (3D) surface
    // Used as they are with photo_colour 0; with photo_colour, root / tip luminance is how much
    // darker a hair is at its root than the photo it takes its colour from.
    Rgb root_colour{0.18f, 0.12f, 0.066f};
    Rgb tip_colour{0.30f, 0.20f, 0.11f};
    float flatness = 0.6f;              // 0: stands along the surface normal; 1: lies in the tangent plane
    float thickness = 0.7f;             // width at the root, px
    float taper = 0.85f;                // fraction of the width lost by the tip (tip = thickness (1 - taper))
    float randomness = 0.1f;            // |r| of the paper's Eq. 2: random perturbation of the direction
    float length_variation = 0.25f;     // relative: length varies uniformly in l (1 +- v / 2)
    float luminance_variation = 0.2f;   // relative: colour brightness varies in (1 +- v / 2)
    float gravity = 1.0f;               // |g| of Eq. 2 (fill: along the layer's gravity; strokes: along the stroke)
    float clumping = 0.0f;              // 0..1: tips drawn toward the shared guide of their clump
    float clump_size = 6.0f;            // px: spacing of clump guides
    float curl = 0.0f;                  // turns of curl along the hair (0: straight)
    float curl_radius = 0.08f;          // radius of the curl as a fraction of the length
    // 0..1: how much of the hair's colour comes from the photo along it (the albedo the photo shows
    // under the render's lights, so fur painted over fur takes that fur's colour, calibrated through
    // the shading model when lights.calibrate is on); the root keeps its darkening relative to the tip.
    float photo_colour = 1.0f;
    PressureMapping pressure = PressureMapping::Density;
    friend bool operator==(const HairParams&, const HairParams&) = default;
};

enum class Tool { Grow, Comb, Erase };

// One input sample of a stroke: image pixels, pressure in [0, 1], optional tilt (degrees) and
// time (seconds since the stroke began).
struct StrokePoint {
    float x = 0, y = 0;
    float pressure = 1.0f;
    float tilt_x = 0.0f, tilt_y = 0.0f;
    float time = 0.0f;
    friend bool operator==(const StrokePoint&, const StrokePoint&) = default;
};

// Which way a grow stroke's hairs run: along the stroke (a hair brush), or along the strands the
// photo shows under it (pelt/orientation.hpp), each strand's root-to-tip sign taken along the
// stroke and the stroke's direction kept where the photo shows no strands (format 1.4).
enum class StrokeDirection { Stroke, Photo };

struct Stroke {
    Tool tool = Tool::Grow;
    StrokeDirection direction = StrokeDirection::Stroke;
    std::vector<StrokePoint> points;
    float radius = 20.0f;               // brush radius, px
    float smoothing = 0.5f;             // 0..1: how much the points are smoothed before use
    HairParams params;                  // snapshot of the hair parameters when the stroke was made
    std::uint64_t seed = 1;             // all randomness of this stroke comes from here
    nlohmann::json extra = nlohmann::json::object();  // unknown fields, kept on re-save
    friend bool operator==(const Stroke&, const Stroke&) = default;
};

enum class LayerMode { Fill, Strokes };

// Which way a fill layer's hairs run before gravity and the comb bend them: down the layer's
// gravity, or along the strands the photo shows (pelt/orientation.hpp: the orientation field of
// the photo inside the layer's matte, gravity taking over where its coherence is low).
enum class LayerDirection { Gravity, Photo };

// The shading model's parameters for a layer (pelt/shading.hpp): Kajiya-Kay uses the first five,
// Marschner the shift and width, Chiang the shift (as its cuticle tilt, negated) and roughnesses.
struct ShadingParams {
    float diffuse = 1.0f;             // Kajiya-Kay kd
    float specular = 0.3f;            // Kajiya-Kay ks
    float exponent = 60.0f;           // Kajiya-Kay specular power p
    Rgb specular_colour{1, 1, 1};     // Kajiya-Kay highlight colour
    float secondary = 0.15f;          // Kajiya-Kay second, hair-coloured highlight
    float shift_deg = -7.5f;          // Marschner alpha_R (Chiang keeps its own 2 degree tilt)
    float width_deg = 7.5f;           // Marschner beta_R
    float roughness = 0.3f;           // Chiang beta_m (longitudinal)
    float azimuthal_roughness = 0.3f; // Chiang beta_n
    friend bool operator==(const ShadingParams&, const ShadingParams&) = default;
};

// A greyscale map that scales a hair parameter per pixel (the paper's Fig. 11).
struct ModulationMaps {
    std::string length;   // image path (relative to the document), empty: none
    std::string density;
    friend bool operator==(const ModulationMaps&, const ModulationMaps&) = default;
};

struct Layer {
    std::string name = "Fur";
    bool visible = true;
    LayerMode mode = LayerMode::Strokes;
    std::string matte;                  // image path, empty: no matte (the whole photo)
    // Image path, empty: none. Where something in the photo lies in front of this layer's fur (a
    // leaf, an eye, a hand): the fur is not drawn there (a soft edge fades it) and casts no shadow
    // there, and no hair takes its colour from it. Hairs still grow under it.
    std::string holdout;
    ModulationMaps modulation;
    HairParams defaults;                // fill mode grows these; new strokes start from them
    Vec3 gravity{0.0f, 1.0f, 0.0f};     // fill mode: direction of gravity (image y points down)
    LayerDirection direction = LayerDirection::Gravity;  // fill mode: the hairs' direction (format 1.4)
    std::uint64_t seed = 1;             // randomness of the fill
    std::string shading_model = "kajiya-kay";  // kajiya-kay | marschner | chiang
    ShadingParams shading;
    bool undercoat = false;
    std::vector<Stroke> strokes;        // applied in order, after the fill
    nlohmann::json extra = nlohmann::json::object();
    friend bool operator==(const Layer&, const Layer&) = default;
};

struct DirectionalLight {
    Vec3 direction{-0.4f, -0.6f, 0.7f}; // toward the light, image space (x right, y down, z to viewer)
    Rgb colour{1.0f, 1.0f, 1.0f};
    float intensity = 1.0f;
    friend bool operator==(const DirectionalLight&, const DirectionalLight&) = default;
};

enum class LightMode { Auto, Manual, Both };

struct LightSettings {
    LightMode mode = LightMode::Auto;
    int auto_count = 8;                 // lights estimated from the background
    float auto_gain = 1.0f;             // for clipped LDR photos
    // With fur that takes its colour from the photo: scale each colour channel of the lights up
    // until the photo's brightest surfaces are explained by an albedo of at most 1 (docs/lighting.md).
    bool calibrate = true;
    float ambient = 1.0f;               // scale of the ambient term
    // The estimated lights share the background's overall colour (AutoLightOptions::shared_colour;
    // format 1.6: an older file reads false, so its renders keep their pixels).
    bool auto_shared_colour = true;
    std::string background_matte;       // optional image path: where the background is
    std::vector<DirectionalLight> manual;
    friend bool operator==(const LightSettings&, const LightSettings&) = default;
};

// How the renderer handles light scattered from hair to hair (pelt/fibre_scattering.hpp): single
// scattering only, the dual scattering approximation (default), or path-traced bounces (reference).
enum class Scattering { Single, Dual, Path };

struct RenderSettings {
    int samples_per_pixel = 16;
    Scattering scattering = Scattering::Dual;
    int bounces = 8;                    // path: the most scattering events after the first hit
    std::string model = "kajiya-kay";
    std::uint64_t seed = 1;
    float min_width = 0.5f;             // px: thinner hairs are widened and made more transparent
    bool shadows = true;
    bool shadow_on_photo = true;        // darken the photo under the fur by the fur's shadow
    // Give the fur the photo's sharpness, colour resolution and grain (pelt/plate.hpp; format
    // 1.5: a file of an older version reads false, so its renders keep their pixels).
    bool match_plate = true;
    // Adaptive sampling: a pixel takes samples_per_pixel / 2 first and as many more, up to 4 times
    // samples_per_pixel, as bring the standard error of its mean down to this share of the
    // photo's fine detail; 0: a fixed samples_per_pixel (format 1.7: a file of an older version
    // reads 0; a 1.7 file without it reads 0.45, the default then).
    float noise_threshold = 0.35f;
    friend bool operator==(const RenderSettings&, const RenderSettings&) = default;
};

// The entries of a .pelt project file a document was read from (pelt/project.hpp), by entry name
// ("data/photo.jpg"). A document read from a project names its images by entry; those names are
// looked up here before the file system. Shared, never changed once built (copy on write).
struct ProjectArchive {
    std::map<std::string, std::vector<unsigned char>> entries;
    std::map<std::string, std::string> unknown_attributes;  // of stack.xml's <image>, kept on re-save
    std::string depth_key;              // what the cached depth (data/cache/depth.exr) was computed from
    std::string fit_key;                // what the whole picture's fit (data/cache/fit.bin) was made from
    std::string format_version;         // the project format the file was written in, e.g. "2.0"
    int migrated_from_major = 0;        // non-zero: the file was migrated from that major version
    int width = 0, height = 0;          // the image size stack.xml declares
    std::vector<std::string> stack_sources;  // the entries stack.xml's layers show
    const std::vector<unsigned char>* find(const std::string& name) const {
        auto it = entries.find(name);
        return it == entries.end() ? nullptr : &it->second;
    }
};

struct Document {
    std::string photo;                  // image path (relative to the document)
    DepthSettings depth;
    // Hand corrections of the estimated depth (the app's depth sculpting): an image with one float
    // channel Z, the photo's size, added in pixels to the estimate, whatever the depth settings.
    // Empty: none.
    std::string depth_edits;
    std::vector<Layer> layers;
    // The layer the app paints on (an index into layers), restored when the document is opened
    // again; -1: not recorded (the app picks one). Written only when recorded.
    int active_layer = -1;
    LightSettings lights;
    RenderSettings render;
    nlohmann::json extra = nlohmann::json::object();
    // Where relative paths are resolved (the folder of the JSON file); not serialised.
    std::filesystem::path base_dir;
    // The project file's entries when the document came from a .pelt; not serialised, not compared.
    std::shared_ptr<const ProjectArchive> archive;

    // `path` resolved against base_dir (absolute paths and embedded images stay as they are).
    std::string resolve(const std::string& path) const;
};

bool operator==(const DepthSettings& a, const DepthSettings& b);

// An image field may embed the image itself instead of naming a file: an RFC 2397 data URI,
// "data:image/png;base64,....", with one of the types image/png, image/jpeg, image/tiff,
// image/x-exr (also image/aces), image/vnd.radiance.
bool is_embedded_image(const std::string& ref);
// Decodes an embedded image: its bytes and the file extension its type calls for (".png", ...).
// Throws UsageError saying what is malformed.
std::vector<unsigned char> decode_embedded_image(const std::string& ref, std::string* extension = nullptr);
// The data URI of an image file's bytes (for embedding a photo in a document).
std::string encode_embedded_image(const std::vector<unsigned char>& bytes, const std::string& extension);

const char* to_string(Tool t);
const char* to_string(LayerMode m);
const char* to_string(LayerDirection d);
const char* to_string(StrokeDirection d);
const char* to_string(PressureMapping p);
const char* to_string(LightMode m);
const char* to_string(Scattering s);

// A new layer on a photo of width x height pixels (pelt-cli new): hair length 1.5 % of
// sqrt(width x height) (at least 4 px; 7.7 px on 512 x 512, 73 px on 6000 x 4000), clumps scaled
// with it, colour taken from the photo (photo_colour 1); a fill follows the photo's strands
// (LayerDirection::Photo), lies along the surface (flatness 1), kNewFillDensity hairs a pixel.
Layer new_layer(int width, int height, LayerMode mode);

// The hair length that shows strands of the photo's visible length: a
// rendered hair of length L measures as dashes of about L / kHairPerDash (docs/fidelity.md), so
// `dash_px` (estimate_strand_scale in pelt/fidelity.hpp) asks for kHairPerDash x dash_px, kept
// within [0.35, 3] x the size-based length of new_layer, and that length where dash_px is 0.
constexpr float kHairPerDash = 1.3f;
// A new fill's density (hairs per square pixel): the visible top coat, three to four hairs deep
// at the lengths the photos ask for. Denser fur averages its hairs' colours into a smoother,
// less coherent picture than the photo's (the squirrel's fine detail 0.83 of its photo's at 1,
// 0.86 at 0.6; the cat's coherence 0.88 and 0.90, docs/fidelity.md "Top coat").
constexpr float kNewFillDensity = 0.6f;
float strand_hair_length(double dash_px, int width, int height);
// Gives a new layer that length (the clump size follows it, as in new_layer).
void apply_strand_length(Layer& layer, double dash_px, int width, int height);
// The app's brush radius on a photo of width x height pixels: 2 % of sqrt(width x height), at
// least 4 px (20 px at 1 megapixel, 98 px on 6000 x 4000).
float new_brush_radius(int width, int height);
// The depth settings of a new document: the defaults with a calm relief (multiplier 0.15, the
// relief an artist sets for a face or an animal seen from the front).
DepthSettings new_document_depth();

// Two documents are equal when everything that is serialised is equal (extra included); base_dir
// is not compared.
bool operator==(const Document& a, const Document& b);

}  // namespace pelt
