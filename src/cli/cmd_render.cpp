// pelt-cli render: the final image of a document, composited into its photo.
#include <sys/resource.h>

#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <memory>
#include <mutex>

#include "cli_common.hpp"
#include "commands.hpp"
#include "render_job.hpp"
#include "pelt/atomic_file.hpp"
#include "pelt/error.hpp"
#include "pelt/project.hpp"
#include "pelt/image_io.hpp"
#include "pelt/lighting.hpp"
#include "pelt/parallel.hpp"
#include "pelt/pipeline.hpp"
#include "pelt/render.hpp"

namespace pelt::cli {

namespace {


// --region X,Y,W,H: four whole numbers, W and H at least 1 (checked against the photo later).
PixelRegion parse_region(const std::string& text) {
    PixelRegion r;
    long long v[4];
    int used = 0;
    char tail = 0;
    if (std::sscanf(text.c_str(), "%lld,%lld,%lld,%lld%n%c", &v[0], &v[1], &v[2], &v[3], &used, &tail) != 4 ||
        used != int(text.size()))
        throw UsageError("--region: expected X,Y,W,H (four whole numbers: the top-left pixel and the size), got '" + text.substr(0, 60) + "'");
    for (long long x : v)
        if (x < 0 || x > 1'000'000) throw UsageError("--region: '" + text.substr(0, 60) + "': each number must be in [0, 1000000]");
    r.x = int(v[0]), r.y = int(v[1]), r.width = int(v[2]), r.height = int(v[3]);
    if (r.empty()) throw UsageError("--region: '" + text.substr(0, 60) + "': the width and height must be at least 1");
    return r;
}

LightMode light_mode(const std::string& s) {
    if (s == "auto") return LightMode::Auto;
    if (s == "manual") return LightMode::Manual;
    return LightMode::Both;
}

}  // namespace

namespace {
int run_render(const RenderArgs* a);
}  // namespace

void add_render_options(CLI::App& app, RenderArgs& args) {
    CLI::App* cmd = &app;
    RenderArgs* a = &args;
    cmd->add_option("--spp", a->spp, "Samples per pixel (default: the document's, 16)")->check(finite_range(1, 4096));
    cmd->add_option("--noise-threshold", a->noise_threshold,
                    "Adaptive sampling: pixels whose mean is noisier than this share of the photo's fine detail (the standard error "
                    "of their sRGB luma against compare's photo detail) take more samples, up to 4 x --spp, quiet ones --spp / 2; "
                    "0 gives every pixel --spp (default: the document's render.noise_threshold; 0.35 in new documents)")
        ->check(finite_range(0, 10));
    cmd->add_option("--model", a->model, "Shading model for every layer (default: each layer's own)")
        ->check(CLI::IsMember({"kajiya-kay", "marschner", "chiang"}));
    cmd->add_option("--lights", a->lights, "Lights: auto (from the photo), manual (the document's), both (default: the document's)")
        ->check(CLI::IsMember({"auto", "manual", "both"}));
    cmd->add_option("--seed", a->seed,
                    "Random seed of the render's samples, 0 to 18446744073709551615 (default: the document's; the colour "
                    "calibration's passes keep their own)");
    cmd->add_option("--max-hairs", a->max_hairs, "Refuse documents that would grow more hairs")
        ->default_val(std::uint64_t(50'000'000))->check(finite_range(std::uint64_t(1), std::uint64_t(4'000'000'000)));
    cmd->add_option("--light-sampling", a->light_sampling,
                    "With --traced-shadows, at each hair hit: one (a light picked per sample, fast) or all (every light, less noise); the default per-fibre shadows shade every light")
        ->check(CLI::IsMember({"one", "all"}));
    cmd->add_option("--shadow-rays", a->shadow_rays,
                    "Shadows through hair: smooth (the transmittance of every hair in the way) or stochastic (0/1 samples, faster)")
        ->check(CLI::IsMember({"smooth", "stochastic"}));
    cmd->add_option("--scattering", a->scattering,
                    "Light scattered between hairs: single (none), dual (the dual scattering approximation) or path "
                    "(path-traced bounces, the slow reference) (default: the document's, dual)")
        ->check(CLI::IsMember({"single", "dual", "path"}));
    cmd->add_option("--bounces", a->bounces, "Path scattering: the most bounces after the first hit (default: the document's, 8)")
        ->check(finite_range(0, 1024));
    cmd->add_flag("--no-calibration", a->no_calibration,
                  "Render the hairs with the colours taken from the photo as they are, without solving them through the "
                  "shading model first (the default calibrates when the document's lights.calibrate is on)");
    cmd->add_option("--calibration-step", a->calibration_step,
                    "The colour calibration's passes render every N-th pixel in x and y, its gains blurred over N times "
                    "as many pixels (default 0: the smallest step that leaves at most 2 M pixels, so pictures up to "
                    "2 MP are calibrated on every pixel and a 24 MP one on every 4th)")
        ->check(finite_range(0, 64));
    cmd->add_flag("--traced-shadows", a->traced_shadows,
                  "Trace every sample's own shadow rays, toward one light (--light-sampling) or all, instead of each hair's "
                  "shadows traced once along it and shading every light (the default; docs/rendering.md): the slower, noisier reference");
    cmd->add_option("--match-plate", a->match_plate,
                    "Give the fur the photo's own sharpness, colour resolution and grain, measured from the photo "
                    "(default: the document's render.match_plate; docs/rendering.md, matching the plate)")
        ->check(CLI::IsMember({"on", "off"}));
    cmd->add_flag("--no-dual-fit", a->no_dual_fit,
                  "Dual scattering: keep Zinke's fixed density factors instead of fitting each layer's multiple "
                  "scattering to path-traced bounces at a sparse grid of pixels (for comparisons)");
    cmd->add_flag("--progress", a->progress, "Show the stage (depth, groom, render) and the time left on stderr; Ctrl-C stops, writing nothing");
    add_common_options(*cmd, a->common);
}

Runner add_render_command(CLI::App& app) {
    auto a = std::make_shared<RenderArgs>();
    CLI::App* cmd = app.add_subcommand("render", "Render a document's fur into its photo (EXR, optionally PNG)");
    cmd->add_option("DOC", a->doc, "Document (JSON) or project (.pelt)")->required();
    cmd->add_option("-o,--output", a->output, "Output EXR: composite R,G,B,A, fur.R/G/B/A, depth.Z, shadow.Y")->required();
    cmd->add_option("--png", a->png, "Also write the composite as an sRGB PNG");
    cmd->add_option("--region", a->region,
                    "Render only these pixels of the whole render, X,Y,W,H (top-left pixel, size), bit for bit the "
                    "whole render's; the EXR's data window is the region inside the whole picture (docs/rendering.md, "
                    "rendering on a farm); --png gets the region's pixels");
    cmd->add_flag("--require-prepared", a->require_prepared,
                  "Fail unless the project holds a fit made by pelt-cli prepare for these options (a farm's region "
                  "tasks: none of them fits the whole picture again)");
    cmd->add_flag("--ignore-prepared", a->ignore_prepared, "Fit the whole picture again even when the project holds a prepared fit")
        ->excludes("--require-prepared");
    add_render_options(*cmd, *a);
    return [a]() -> int { return run_render(a.get()); };
}

void start_render_job(const RenderArgs& a, Scene&& scene_in, TaskControl& control, bool want_key, RenderJob& job) {
    job.scene = std::move(scene_in);
    const Scene& scene = job.scene;
    const auto t0 = std::chrono::steady_clock::now();
    RenderOptions& opt = job.options;
    opt = scene_render_options(scene, a.model);
    if (a.spp > 0) opt.samples_per_pixel = a.spp;
    if (a.noise_threshold >= 0) opt.noise_share = float(a.noise_threshold);
    if (!a.light_sampling.empty()) opt.all_lights = a.light_sampling == "all";
    if (!a.shadow_rays.empty()) opt.stochastic_shadows = a.shadow_rays == "stochastic";
    if (!a.seed.empty()) opt.seed = parse_seed(a.seed, "--seed");
    if (!a.scattering.empty()) opt.scattering = scattering_from_name(a.scattering);
    if (a.bounces >= 0) opt.bounces = a.bounces;
    if (a.no_dual_fit) opt.fit_dual = false;
    if (a.traced_shadows) opt.fibre_shadows = false;
    if (!a.match_plate.empty()) opt.match_plate = a.match_plate == "on";

    // The whole picture's fit the project holds, if it is the one these options ask for.
    job.has_fit = stored_scene_fit(scene.doc, scene.source, job.stored);
    if (job.has_fit || want_key || a.require_prepared) {
        FitInputs in;
        in.options = &opt;
        in.light_mode = a.lights;
        in.calibrate = !a.no_calibration;
        in.calibration_step = a.calibration_step;
        job.key = fit_key(scene, in);
    }
    job.use_fit = job.has_fit && !a.ignore_prepared && job.stored.key == job.key;
    if (a.require_prepared && !job.use_fit)
        throw InputError(scene.source, job.has_fit ? "its prepared fit (data/cache/fit.bin) was made for other render options or "
                                                     "another version of the document: run pelt-cli prepare again with the "
                                                     "options the renders use"
                                                   : "holds no prepared fit (data/cache/fit.bin): run pelt-cli prepare first");
    if (job.has_fit && !job.use_fit && !a.ignore_prepared)
        std::cerr << "pelt-cli: " << scene.source
                  << ": its prepared fit was made for other render options or another version of the document; fitting the "
                     "whole picture again\n";

    const LightMode mode = light_mode(a.lights);
    job.rig = job.use_fit ? job.stored.rig_before : scene_lights(scene, a.lights.empty() ? nullptr : &mode, [&] {
        ReadOptions ro;
        ro.max_pixels = std::uint64_t(a.common.max_megapixels * 1e6);
        return ro;
    }());
    GroomOptions go;
    go.max_hairs = a.max_hairs;
    go.control = &control;
    // The render's buffers and its BVH are budgeted with the hairs (pelt/render.hpp).
    go.reserved_bytes = render_buffer_bytes(scene.photo.width(), scene.photo.height());
    go.later_bytes_per_segment = kRenderBytesPerSegment;
    control.stage("groom");
    job.groom = grow_scene(scene, go, &job.rig);
    job.groom_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

namespace {

// The render's outputs (the EXR, and the PNG if asked), both complete before either is renamed
// into place (pelt/atomic_file.hpp); a region's in the EXR's windows of the whole picture.
void write_render_outputs(const RenderArgs& args, const RenderResult& r, const Scene& scene, const PixelRegion& region) {
    const RenderArgs* a = &args;
    const int W = scene.photo.width(), H = scene.photo.height();
    OutputFiles files;
    files.set_tag(image_set_tag(region.empty() ? r.composite : crop_result(r, region).composite));
    if (region.empty()) {
        write_render_exr(files.add(a->output), r, scene.depth.depth);
        if (!a->png.empty()) write_png(files.add(a->png), r.composite);
    } else {
        // The region's pixels, its place in the whole picture in the EXR's windows.
        const RenderResult part = crop_result(r, region);
        ExrWriteOptions eo;
        eo.x = region.x, eo.y = region.y, eo.full_width = W, eo.full_height = H;
        write_render_exr(files.add(a->output), part, crop(scene.depth.depth, region.x, region.y, region.width, region.height), eo);
        if (!a->png.empty()) write_png(files.add(a->png), part.composite);
    }
    files.publish();
}

// What --json prints of a render.
nlohmann::json render_json(const RenderArgs& args, const RenderJob& job, const RenderResult& r, const CalibrationReport& cal,
                           const PixelRegion& region, double groom_seconds, double total_seconds) {
    const RenderArgs* a = &args;
    const Scene& scene = job.scene;
    const Groom& groom = job.groom;
    const LightRig& rig = job.rig;
    const RenderOptions& opt = job.options;
    const int W = scene.photo.width(), H = scene.photo.height();
    const std::uint64_t rays = r.primary_rays + r.shadow_rays;
    struct rusage ru {};
    getrusage(RUSAGE_SELF, &ru);
    nlohmann::json j;
    j["command"] = "render";
    j["document"] = a->doc;
    j["width"] = scene.photo.width();
    j["height"] = scene.photo.height();
    j["spp"] = opt.samples_per_pixel;
    j["noise_threshold"] = std::round(double(opt.noise_share) * 1e6) / 1e6;  // as the document says it
    // What the adaptive sampling spent: the mean samples per rendered pixel.
    {
        const double px = region.empty() ? double(W) * H : double(region.width) * region.height;
        j["mean_spp"] = px > 0 ? double(r.camera_samples) / px : 0.0;
    }
    if (!region.empty()) j["region"] = {{"x", region.x}, {"y", region.y}, {"width", region.width}, {"height", region.height}};
    j["scattering"] = to_string(opt.scattering);
    j["calibration"] = {{"passes", cal.passes}, {"pixel_step", cal.pixel_step}, {"hairs", cal.hairs}, {"light_scale", cal.light_scale},
                        {"luminance_ratio", cal.luminance_ratio}};
    j["hairs"] = groom.size();
    j["segments"] = groom.segment_count();
    j["lights"] = rig.lights.size();
    // The rig the render was lit by (estimated or manual, after the calibration's scale).
    nlohmann::json rl = nlohmann::json::array();
    for (const Light& l : rig.lights)
        rl.push_back({{"direction", {l.direction.x, l.direction.y, l.direction.z}}, {"colour", {l.colour.r, l.colour.g, l.colour.b}}});
    j["light_rig"] = {{"lights", rl}, {"ambient", {rig.ambient.r, rig.ambient.g, rig.ambient.b}}};
    j["seconds"] = r.seconds;
    j["calibration_seconds"] = r.calibration_seconds;
    j["calibration_passes"] = r.calibration_passes;
    // Where the whole picture's fit came from: made by this render, or a prepared one.
    j["fit"] = job.use_fit ? "prepared" : "fitted";
    j["groom_seconds"] = groom_seconds;
    j["total_seconds"] = total_seconds;
    j["rays"] = rays;
    j["primary_rays"] = r.primary_rays;
    j["shadow_rays"] = r.shadow_rays;
    // Per layer: the multiple-scattering factor at each transmittance bin (pelt/render.hpp).
    nlohmann::json ds = nlohmann::json::array();
    for (std::size_t i = 0; i + kDualScaleBins <= r.dual_scale.size(); i += kDualScaleBins)
        ds.push_back(std::vector<float>(r.dual_scale.begin() + std::ptrdiff_t(i), r.dual_scale.begin() + std::ptrdiff_t(i + kDualScaleBins)));
    j["dual_scale"] = ds;
    j["dual_probe_rays"] = r.probe_rays;
    if (r.plate_matched) {
        const PlateOptics& p = r.plate;
        j["plate"] = {{"blur_px", p.blur_px}, {"chroma_blur_px", p.chroma_blur_px}, {"grain", p.grain}, {"chroma_grain", p.chroma_grain}};
    }
    j["rays_per_second"] = r.seconds > 0 ? double(rays) / r.seconds : 0.0;
    j["peak_memory_bytes"] = std::uint64_t(ru.ru_maxrss) * 1024u;
    j["render_memory_bytes"] = r.embree_bytes;
    j["threads"] = thread_count();
    j["outputs"] = {{"exr", a->output}};
    if (!a->png.empty()) j["outputs"]["png"] = a->png;
    return j;
}

int run_render(const RenderArgs* a) {
    {
        require_extension(a->output, ".exr", "--output");
        if (!a->png.empty()) require_extension(a->png, ".png", "--png");
        const PixelRegion region = a->region.empty() ? PixelRegion{} : parse_region(a->region);
        if (!a->seed.empty()) parse_seed(a->seed, "--seed");  // refused before anything is read
        ThreadLimit limit(a->common.threads);
        ReadOptions ro;
        ro.max_pixels = std::uint64_t(a->common.max_megapixels * 1e6);

        // Ctrl-C stops the depth and the grooming as well as the render: nothing is written.
        LongTask task("render", a->progress);
        TaskControl& control = task.control();

        const auto t0 = std::chrono::steady_clock::now();
        Document doc = open_document(a->doc);
        check_outputs(document_inputs(doc, a->doc), {{a->output, "--output"}, {a->png, "--png"}});
        task.stage("depth");
        Scene loaded = load_scene(std::move(doc), a->doc, ro, &control);
        const int W = loaded.photo.width(), H = loaded.photo.height();
        if (!region.empty() && (region.width > W - region.x || region.height > H - region.y))
            throw UsageError(a->doc + ": --region " + a->region + " does not lie inside the photo, which is " + std::to_string(W) + "x" +
                             std::to_string(H) + " (x + width <= " + std::to_string(W) + ", y + height <= " + std::to_string(H) + ")");
        RenderJob job;
        start_render_job(*a, std::move(loaded), control, false, job);
        const Scene& scene = job.scene;
        Groom& groom = job.groom;
        LightRig& rig = job.rig;
        RenderOptions& opt = job.options;
        const auto t1 = std::chrono::steady_clock::now();
        opt.control = &control;
        opt.region = region;
        opt.scratch_groom = &groom;  // lent: traced in place, no copy of its points
        // Holdouts, the fur's shadow on its own surface only, the hairs' colours solved through
        // the model so the fur reproduces the photo (pelt/pipeline.hpp), or as the prepared fit
        // solved them.
        CalibrationReport cal;
        FitUse fit;
        if (job.use_fit) fit.prepared = &job.stored;
        task.stage("render");
        const RenderResult r = render_scene(scene, groom, rig, opt, !a->no_calibration, nullptr, &cal, a->calibration_step, &fit);
        task.done();
        write_render_outputs(*a, r, scene, region);
        const auto t2 = std::chrono::steady_clock::now();
        auto secs = [](auto d) { return std::chrono::duration<double>(d).count(); };
        if (a->common.json) {
            print_json(render_json(*a, job, r, cal, region, secs(t1 - t0), secs(t2 - t0)));
        } else {
            std::cout << "render: " << scene.photo.width() << "x" << scene.photo.height() << ", " << groom.size() << " hairs, "
                      << opt.samples_per_pixel << " spp, " << rig.lights.size() << " lights in " << r.seconds << " s -> " << a->output;
            if (!a->png.empty()) std::cout << ", " << a->png;
            std::cout << "\n";
        }
        return 0;
    }
}

}  // namespace

}  // namespace pelt::cli
