// The pipeline from a document file to hairs: load the document, its photo and maps, estimate the
// depth, grow the groom. Shared by pelt-cli's groom and render and by the app.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "pelt/depth.hpp"
#include "pelt/document.hpp"
#include "pelt/groom.hpp"
#include "pelt/image.hpp"
#include "pelt/image_io.hpp"
#include "pelt/lighting.hpp"
#include "pelt/render.hpp"

namespace pelt {

class AtomicFile;

struct Scene {
    std::string source;                  // the document's file name, for messages
    Document doc;
    Image photo;                         // linear premultiplied RGBA
    Image depth_matte;                   // the region the depth was estimated over (empty: whole photo)
    DepthResult depth;                   // with the document's depth edits added
    Image depth_estimate;                // the estimate before the edits (empty: no edits)
    double depth_seconds = 0;            // spent estimating the depth (0: reused or cached)
    // Per layer: its images (empty when the layer has none) and the views the groom reads.
    std::vector<Image> mattes, length_maps, density_maps;
    std::vector<Image> holdouts;         // Layer::holdout: where something in front hides the fur
    std::vector<Image> orientations;     // LayerDirection::Photo: photo_orientation_map over the layer's matte
    std::vector<LayerMaps> maps;
    bool depth_from_cache = false;       // the depth came from a project's cache (its key matched)
    std::string depth_key;               // set when a project with a depth cache was checked
};

// The photo's orientation field inside `matte` (the whole photo when null) as the groom reads it
// (LayerMaps::orientation): 3 channels, the strands' direction x, y (root to tip) and coherence.
Image photo_orientation_map(const Image& photo, const Image* matte);

// Loads a document (JSON or a .pelt project) with everything it refers to, checks it against the photo, and
// estimates the depth. The depth's region is the union of the visible layers' mattes when every
// visible layer with fur or a place for it (fill, strokes or a matte) has one, else the whole
// photo: an empty layer just added changes no other layer's hairs. Throws InputError naming the bad file.
Scene load_scene(const std::string& document_path, const ReadOptions& read = {}, const TaskControl* control = nullptr);
// The same for a document already in memory; `source` names it in messages.
// Every file reading `document_path` opens: the document (or project) itself and the photo, depth
// edits, mattes, maps and background matte it names as files (resolved; embedded images and
// project entries are not files). For refusing outputs that would overwrite an input.
std::vector<std::string> document_inputs(const Document& doc, const std::string& document_path);

Scene load_scene(Document doc, const std::string& source, const ReadOptions& read = {}, const TaskControl* control = nullptr);
// The scene of `doc`, an edit of old.doc (the app's path after every edit): the same as
// load_scene(doc), bit for bit, but the photo and every matte, holdout and map whose reference
// did not change are taken from `old`, and the depth is estimated again only when its settings or
// its region (the layers' mattes) changed; the depth edits are applied to the estimate again.
// Reads nothing again when the document reads the same files (base folder and project).
Scene rebuild_scene(const Scene& old, Document doc, const ReadOptions& read = {}, const TaskControl* control = nullptr);

// The document's photo (linear premultiplied RGBA), from a file, an embedded image or a project
// entry. Throws InputError naming `source` and the field.
Image read_document_photo(const Document& doc, const std::string& source, const ReadOptions& read = {});
// A picture entry of a project (say "mergedimage.png") as linear RGBA; empty if it has none.
Image read_project_picture(const Document& doc, const std::string& source, const std::string& entry,
                           const ReadOptions& read = {});

// One data channel (as stored, e.g. "Z") of an image a document field names.
Image read_document_channel(const Document& doc, const std::string& source, const std::string& field, const std::string& ref,
                            const std::string& channel, const ReadOptions& read = {});

// A matte or map a document field names (a file, an embedded image or a project entry), width x height.
Image read_document_matte(const Document& doc, const std::string& source, const std::string& field, const std::string& ref,
                          int width, int height, const ReadOptions& read = {});

// Adds the document's depth edits (Document::depth_edits) to scene.depth.depth; load_scene calls
// it after estimating the depth. Throws InputError if the edits are not the photo's size.
void apply_depth_edits(Scene& scene, const ReadOptions& read = {});

// The lights the scene's document asks for, from the background outside every fur matte (or the
// document's background matte). `mode` overrides the document's light mode when given.
LightRig scene_lights(const Scene& scene, const LightMode* mode = nullptr, const ReadOptions& read = {});

// Lights calibrated to the photo, for fur that takes its colour from it (photo_colour): each colour
// channel of `rig` (lights and ambient) is scaled up by the 99th percentile of the albedo the photo
// needs there under `rig` (photo / diffuse_shading, over the depth's region), when that is above 1,
// so the brightest surfaces come out white rather than clipped. scene_lights applies it when the
// document's lights.calibrate is on. Returns the largest scale (1: unchanged).
float calibrate_lights(LightRig& rig, const Scene& scene);
// Whether any visible layer's fur takes colour from the photo (its defaults or a stroke's
// parameters have photo_colour > 0): what decides whether calibrate_lights changes the rig.
bool uses_photo_colour(const Document& doc);
bool layer_uses_photo_colour(const Layer& layer);  // its defaults or any of its strokes

// Per pixel, the RGB radiance a white diffuse surface with the depth's normals reflects under
// `rig`: ambient + sum of colour x max(0, n . l) / pi, smoothed over about 7 px (3 channels).
Image diffuse_shading(const Image& depth, const LightRig& rig);

// The albedo the photo shows, for hair parameters' photo_colour (LayerMaps::albedo): the photo
// divided, channel by channel, by `shading` (diffuse_shading of the render's lights; empty: by the
// photo's white level), in [0, 1] (an albedo above 1 keeps its hue); with a matte, only the
// pixels inside it (>= 0.5) count and the rest is filled from them by push-pull interpolation, so
// hairs at the matte's edge never take the colour of what lies beside the fur.
// A holdout (Layer::holdout) is left out the same way: what lies in front is not the fur.
// Each pixel keeps its luminance and takes the chromaticity of its neighbourhood (a 2 px
// Gaussian): the colour pattern's hue, not the pixel noise's.
Image layer_albedo(const Image& photo, const Image& shading, const Image* matte, const Image* holdout = nullptr);

// The colour calibration of fur that takes its colour from the photo (docs/rendering.md, "Colours from the photo"): the
// hairs' colours are solved so that the rendered fur reproduces the photo, through the shading
// model, its self-shadowing and its multiple scattering, by re-rendering a cheap pass: each pass
// compares the photo under the fur (times the fur's coverage) with the fur rendered, both blurred
// over `blur_px`, and multiplies the colours of each hair's root and tip by the ratio where they
// lie. Colours stay albedos (at most 1, the hue kept); where the photo is brighter than the
// lights can explain, the lights are raised instead (the last passes). No pixel of the final
// render is corrected: the hairs' colours are, so highlights and shadows stay consistent.
// The passes share one scene (RenderReuse). With options.reuse, and every hair calibrated, that
// is the caller's, so a render after them reuses it too; the groom then stays lent (widened in
// place) until the caller's RenderReuse is cleared or goes.
struct ColourCalibration {
    int passes = 6;              // at most: they stop once converged
    // Converged: a pass that corrected the colours alone changed the fur's mean luminance by less
    // than this share.
    double converged = 0.01;
    int samples_per_pixel = 2;   // of each cheap pass
    float blur_px = 4.0f;        // in cells of the passes' pixel lattice
    // The passes render every pixel_step-th pixel in x and y (RenderOptions::pixel_step); 0: the
    // smallest step that leaves at most 2 M pixels (calibration_pixel_step), so pictures up to
    // 2 MP render whole and a 24 MP one every 4th pixel.
    int pixel_step = 0;
    // The passes' own random seed (their samples and the dual fit's probes), not the render's: the
    // colours solved are the document's whatever seed the render after them uses, so renders
    // that differ only in their seed differ only in their own samples (and a prepared calibration
    // can be shared by all of them).
    std::uint64_t seed = 0x63616c6962726174ull;
    const TaskControl* control = nullptr;
    const Document* document = nullptr;  // the groom's document when it is not scene.doc (the app's)
};
// The calibration's pixel step for a picture (ColourCalibration::pixel_step = 0): at most 2 M
// pixels of its lattice.
int calibration_pixel_step(int width, int height);
struct CalibrationReport {
    int passes = 0;
    int pixel_step = 1;                   // of the passes' lattice
    std::vector<double> luminance_ratio;  // rendered fur / photo under it, before each pass and after the last
    float light_scale = 1.0f;             // what the lights were multiplied by
    std::size_t hairs = 0;                // hairs calibrated
    // Dual: the multiple-scattering factors the passes rendered with (RenderOptions::dual_scale),
    // when every hair was calibrated; the final render keeps them, so it is the fur the passes
    // solved the colours for.
    std::vector<float> dual_scale;
    friend bool operator==(const CalibrationReport&, const CalibrationReport&) = default;
};
CalibrationReport calibrate_colours(const Scene& scene, Groom& groom, LightRig& rig, const RenderOptions& options,
                                    const ColourCalibration& calibration = {});

// Attaches each layer's albedo to `maps` (one entry per document layer), computing the images into
// `storage` (kept by the caller while the maps are used): layers that take no colour from the
// photo get none; layers with the same matte share one image.
void attach_albedo(const Scene& scene, const LightRig* lights, std::vector<LayerMaps>& maps, std::vector<Image>& storage);

// Grows every visible layer of the scene. With `lights`, hair colours taken from the photo
// (photo_colour) are divided by the diffuse shading those lights give each pixel; without, by the
// photo's white.
Groom grow_scene(const Scene& scene, const GroomOptions& options = {}, const LightRig* lights = nullptr);

// The render's options as the scene's document sets them (samples, seed, widths, shadows, each
// layer's model, shading and undercoat); a non-empty `model` replaces every layer's model.
RenderOptions scene_render_options(const Scene& scene, const std::string& model = "");
RenderOptions document_render_options(const Document& doc, const std::string& model = "");
// Points options.layer_holdout at the scene's holdout mattes (scene_render_options does; the
// options of document_render_options need it for a scene whose layers have holdouts).
void attach_holdouts(const Scene& scene, RenderOptions& options);

// Each layer's fur rendered alone (the fur of render(), at `samples_per_pixel`, without the
// calibration's dual factors: project_pictures gives them), as the pictures a project shows other
// programs. One RGBA image per document layer.
// `document`: the document the groom was grown from, when it is not scene.doc (the app's).
std::vector<Image> layer_pictures(const Scene& scene, const Groom& groom, const LightRig& lights, int samples_per_pixel = 4,
                                  const Document* document = nullptr);

// Where the photo takes the fur's shadow (RenderOptions::shadow_receivers): the union, over the
// visible layers with hairs, of the layer's matte (where not 0) grown by its longest hair's reach on the
// image (root to tip), less the layer's holdout (fur casts no shadow on what is in front of it).
// A layer without a matte (strokes alone) stands in with its hairs' roots: its shadow falls
// within its reach (and the roots' spacing) of where its hairs root, not over the whole photo.
// Values in [0, 1].
Image shadow_receivers(const Scene& scene, const Groom& groom, const Document* document = nullptr);

// The fur's shadow's limits on the photo: `receivers` as shadow_receivers gives them, and
// `outline` (RenderOptions::shadow_outline) where the photo shows the animal already: the union of
// the layers' mattes and, for a layer without a matte, of where its hairs root (within a few
// pixels of a root): the artist painted fur there, so the photo's own shading there is that fur's,
// and the shadow falls only from the hairs that reach past. Empty outline:
// no layer says where the animal is.
struct ShadowLimits {
    Image receivers;
    Image outline;
};
ShadowLimits shadow_limits(const Scene& scene, const Groom& groom, const Document* document = nullptr);

// The final render as pelt-cli render, the app's Render panel and a project's merged picture all
// make it: the layers' holdouts (attach_holdouts), the fur's shadow on its own surface only
// (shadow_receivers), the hairs' colours solved through the model (calibrate_colours, which
// changes `groom` and `rig`) when `calibrate` and the document's lights.calibrate are on, then
// render(). `document`: the groom's document when it is not scene.doc (the app's); `report` receives
// the calibration's; `calibration_step` is its ColourCalibration::pixel_step (0: by the picture's
// size). The calibration's passes and the render share one scene (RenderReuse: options.reuse,
// or one of its own) when every hair is calibrated and options.scratch_groom lends the groom (as
// pelt-cli render does). Throws CancelledError when options.control cancels.
//
// `fit` (pelt/scene_fit.hpp): with `prepared`, what it holds is used instead of fitting again (the
// caller has checked its key and taken `rig` from its rig_before; a groom that differs from the one
// it was made for throws ProcessingError), the pixels bit for bit those of fitting again; with
// `fit_only`, render_scene stops once fitted and returns an empty result; `made` receives what
// the render used (its key left to the caller).
struct SceneFit;
struct FitUse {
    const SceneFit* prepared = nullptr;
    bool fit_only = false;
    SceneFit* made = nullptr;
};
RenderResult render_scene(const Scene& scene, Groom& groom, LightRig& rig, RenderOptions options, bool calibrate = true,
                          const Document* document = nullptr, CalibrationReport* report = nullptr, int calibration_step = 0,
                          const FitUse* fit = nullptr);

// The pictures a project holds, all the renderer's own output: each layer's fur (layer_pictures)
// and the merged image, the composite of every visible layer as pelt-cli render makes it (the
// colours calibrated the same way when the document's lights.calibrate is on), so a project
// looks in other programs as it renders.
struct ProjectPictures {
    std::vector<Image> layers;
    Image merged;
};
// The layers' pictures and the merged one render with the calibration's multiple-scattering
// factors; a document whose hairs all lie in one shown layer renders once (that layer's picture is
// the merged render's fur). `control`: progress over the calibration, the layers and the merged
// picture by their samples, and cancelling.
ProjectPictures project_pictures(const Scene& scene, const Groom& groom, const LightRig& lights, int samples_per_pixel = 4,
                                 const TaskControl* control = nullptr, const Document* document = nullptr);
// The same from a groom the caller gives up: no copy of it (the calibration changes its colours,
// each render borrows its points in place).
ProjectPictures project_pictures(const Scene& scene, Groom&& groom, const LightRig& lights, int samples_per_pixel = 4,
                                 const TaskControl* control = nullptr, const Document* document = nullptr);

// The render's EXR as pelt-cli render writes it: composite R,G,B,A and fur.R/G/B/A (half),
// depth.Z and shadow.Y (float). Atomic (pelt/image_io.hpp).
void write_render_exr(const std::string& path, const RenderResult& result, const Image& depth);
// With `options` naming a display window (ExrWriteOptions::full_width), `result` and `depth` hold
// a region's pixels (crop_result) and the file's data window is that region.
void write_render_exr(AtomicFile& file, const RenderResult& result, const Image& depth, const ExrWriteOptions& options = {});

// Saves the scene's document as a .pelt project (save_project) with layer_pictures of its groom
// and, with `cache_depth`, the scene's depth in the depth cache.
void save_scene_project(const Scene& scene, const Groom& groom, const LightRig& lights, const std::string& path,
                        bool cache_depth = false, int picture_spp = 4, const TaskControl* control = nullptr);
// The same from a groom the caller gives up (pelt-cli new and pack: no copy of the hairs).
void save_scene_project(const Scene& scene, Groom&& groom, const LightRig& lights, const std::string& path,
                        bool cache_depth = false, int picture_spp = 4, const TaskControl* control = nullptr);

}  // namespace pelt
