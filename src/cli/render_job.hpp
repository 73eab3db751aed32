// What pelt-cli render and pelt-cli prepare share: their options, and a document's scene, render
// options, lights and groom set up from them, with the whole picture's fit the document holds
// (pelt/scene_fit.hpp) checked against what is asked.
#pragma once

#include <CLI/CLI.hpp>
#include <string>

#include "cli_common.hpp"
#include "pelt/groom.hpp"
#include "pelt/lighting.hpp"
#include "pelt/parallel.hpp"
#include "pelt/pipeline.hpp"
#include "pelt/render.hpp"
#include "pelt/scene_fit.hpp"

namespace pelt::cli {

struct RenderArgs {
    std::string doc, output, png, model, lights, light_sampling, shadow_rays, seed, scattering, region, match_plate;
    int spp = 0, bounces = -1;
    double noise_threshold = -1;
    std::uint64_t max_hairs = 50'000'000;
    bool progress = false, no_calibration = false, no_dual_fit = false, traced_shadows = false;
    bool require_prepared = false, ignore_prepared = false;
    int calibration_step = 0;
    CommonOptions common;
};

// The options that set how the fur is rendered (everything but the document, the outputs and the
// region), for render and prepare alike: prepare takes the same ones so that its fit is the one
// the renders after it ask for.
void add_render_options(CLI::App& cmd, RenderArgs& a);

// A document ready to render: its scene, the render's options (before the region and the task's
// control), the lights and the groom. With a fit stored in the document whose key is this
// render's (and not --ignore-prepared), the lights are the fit's and `use_fit` is set.
struct RenderJob {
    Scene scene;
    RenderOptions options;
    LightRig rig;
    Groom groom;
    std::string key;         // fit_key of what is asked (set when a fit is stored or `want_key`)
    SceneFit stored;         // the document's fit, when has_fit
    bool has_fit = false, use_fit = false;
    double groom_seconds = 0;
};

// Sets `job` up from `scene` (moved in): the options from the document and `a`, the fit's key,
// the lights (the fit's, or estimated), the groom. --require-prepared without a fit of this key
// throws InputError naming the document; a stale fit without it is reported on stderr and left.
void start_render_job(const RenderArgs& a, Scene&& scene, TaskControl& control, bool want_key, RenderJob& job);

}  // namespace pelt::cli
