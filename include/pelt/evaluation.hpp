// The paper's evaluation (its section 3 and Table 1), rerunnable on any mesh: the mesh rendered
// Lambertian, Blinn and Phong; depth recovered from each picture with the paper's same settings
// and with the best settings a search finds; the same fur grown on the ground-truth depth and on
// each recovered depth, short and ten times longer, rendered alike and compared over the fur's
// pixels with FLIP and SSIM (pelt/image_metrics.hpp). docs/evaluation.md.
#pragma once

#include <string>
#include <vector>

#include "pelt/depth.hpp"
#include "pelt/mesh.hpp"

namespace pelt {

// The fur's colours in an evaluation: Fixed, the paper's (one brown for every hair, whatever the
// picture, no calibration: the depth's effect alone); Photo, as the product colours it (pelt-cli
// new: each hair its colour from the picture, solved through the shading model by the colour
// calibration), for the fur on the true depth and on each recovered depth alike, each
// calibrated against the picture on its own depth.
enum class EvaluationColours { Fixed, Photo };
const char* to_string(EvaluationColours c);

struct EvaluationOptions {
    std::vector<Material> materials{Material::Lambert, Material::Blinn, Material::Phong};
    std::vector<EvaluationColours> colours{EvaluationColours::Photo};  // each mode its own rows
    MeshView view;                      // the picture (512 x 512 by default) and its light
    int samples_per_pixel = 16;         // of the fur renders (the noise floor rows show what it costs)
    float short_length_pct = 1.0f;      // short fur: this % of the picture's side (5 px at 512)
    float long_factor = 10.0f;          // long fur: this many times longer
    float density = 1.0f;               // hairs per square pixel of surface
    std::string model = "kajiya-kay";
    bool suppress_highlights = false;   // the depth stage's highlight suppression, for both settings
    HighlightMethod highlight_method = HighlightMethod::Local;  // and how it finds them
    int search_rounds = 2;              // coordinate-descent rounds of the best-settings search
    double pixels_per_degree = 67.0;    // FLIP's
    bool repeat_floor = true;           // also "repeat" rows: the truth's fur rendered again with other samples
    // Also "ruler" rows: the fur on the truth's own depth made slightly wrong in known ways (10 % and
    // 25 % shallower, smoothed over 1 % of the picture's side), rendered with the comparisons'
    // samples: how large a depth error the measures count, beside the recovered depths' rows.
    bool ruler = false;
    // The interior: the fur's pixels at least this % of the picture's side inside the silhouette
    // (10 px at 512), where the fur's outline against the background does not count.
    float interior_pct = 2.0f;
    std::string out_dir;                // non-empty: every picture, depth and error map is written here
};

struct EvaluationRow {
    Material material = Material::Lambert;
    EvaluationColours colours = EvaluationColours::Photo;
    // "same" (the paper's Table 2 settings), "best" (the search's), "repeat": the fur on the
    // truth rendered with another render seed against the truth's render (the noise floor), or
    // "ruler": the fur on the truth's depth made wrong as `ruler` says, with the same samples.
    std::string setting;
    std::string ruler;                  // "ruler" rows: "depth x 0.9", "depth x 0.75" or "depth smoothed 1 %"
    std::string fur;                    // "short" or "long"
    DepthSettings depth;                // the settings the depth was recovered with
    double depth_rmse = 0;              // recovered against ground truth over the mesh, pixels, less the mean offset
    std::size_t fur_pixels = 0;         // where either render's fur covers half a pixel or more
    double flip_mean = 0, flip_over_0_05 = 0, flip_over_0_1 = 0, flip_over_0_25 = 0;
    double ssim = 0;
    // The same over the interior's fur pixels (EvaluationOptions::interior_pct).
    std::size_t interior_pixels = 0;
    double interior_flip_mean = 0, interior_flip_over_0_1 = 0;
};

// The paper's "same settings for all" (its Table 2): sigma_s 1.2 % of the width, sigma_i 16.8 %,
// multiplier 0.35, and the rest of Pelt's defaults.
DepthSettings paper_same_settings();

// The depth settings that minimise the depth's aligned RMSE against `truth` over `matte`:
// coordinate descent over the spatial and intensity sigmas, the multiplier, the reshaping and
// the width of the fall-off at the silhouette, from `start`.
// `multiplier_scale`: the multipliers tried are the grid's times this (a mesh's bas-relief,
// MeshView::relief below 1, is that much shallower than the grid was made for).
DepthSettings best_depth_settings(const Image& picture, const Image& matte, const Image& truth, DepthSettings start,
                                  int rounds = 2, double* rmse = nullptr, float multiplier_scale = 1.0f);

// RMS of (a - b) over the pixels where `matte` >= 0.5; `aligned`: of (a - b - their mean
// difference), the error up to the constant offset an orthographic view cannot see (the depth
// stage puts the silhouette at 0, a mesh's truth puts it at the body's height).
double masked_rmse(const Image& a, const Image& b, const Image& matte, bool aligned = false);

// Every row: per material and colour mode, the same and the best settings, each with short and
// long fur; then the noise floor's rows (repeat_floor) and the ruler's (ruler), per material,
// colour mode and length.
std::vector<EvaluationRow> evaluate_mesh(const Mesh& mesh, const EvaluationOptions& options = {});

}  // namespace pelt
