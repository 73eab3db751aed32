// pelt-cli prepare: fits the whole picture once (the depth, the lights, the colour calibration,
// the dual scattering factors, the plate) and writes a project that holds the fit, so that renders
// of its regions on a farm use it instead of each fitting again (pelt/scene_fit.hpp).
#include <chrono>
#include <filesystem>
#include <iostream>
#include <memory>

#include "cli_common.hpp"
#include "commands.hpp"
#include "pelt/error.hpp"
#include "pelt/project.hpp"
#include "render_job.hpp"

namespace pelt::cli {

namespace {

int run_prepare(const RenderArgs& a) {
    require_extension(a.output, ".pelt", "--output");
    if (!a.seed.empty()) parse_seed(a.seed, "--seed");
    ThreadLimit limit(a.common.threads);
    ReadOptions ro;
    ro.max_pixels = std::uint64_t(a.common.max_megapixels * 1e6);
    LongTask task("prepare", a.progress);
    TaskControl& control = task.control();
    const auto t0 = std::chrono::steady_clock::now();

    Document doc = open_document(a.doc);
    check_outputs(document_inputs(doc, a.doc), {{a.output, "--output"}});
    task.stage("depth");
    Scene first = load_scene(std::move(doc), a.doc, ro, &control);
    // The document as the project the renders read (images as its entries, the depth estimated
    // once and cached), read back: the fit's key is that of the file written.
    ProjectSaveOptions so;
    so.photo = &first.photo;
    const Image& estimate = first.depth_estimate.empty() ? first.depth.depth : first.depth_estimate;
    so.depth = &estimate;
    so.depth_key = depth_key(first.doc.depth, first.photo, first.depth_matte.empty() ? nullptr : &first.depth_matte);
    Document project = load_project_bytes(project_bytes(first.doc, so, a.doc), a.output);
    project.base_dir = std::filesystem::absolute(a.output).parent_path();
    first = Scene();
    Scene scene = load_scene(std::move(project), a.output, ro, &control);

    RenderJob job;
    RenderArgs fresh = a;
    fresh.ignore_prepared = true;  // a fit the input held is made again
    start_render_job(fresh, std::move(scene), control, true, job);
    job.options.control = &control;
    job.options.scratch_groom = &job.groom;
    SceneFit fit;
    FitUse use;
    use.fit_only = true;
    use.made = &fit;
    task.stage("calibrate");
    render_scene(job.scene, job.groom, job.rig, job.options, !a.no_calibration, nullptr, nullptr, a.calibration_step, &use);
    fit.key = job.key;
    const std::vector<unsigned char> bytes = encode_scene_fit(fit);
    ProjectSaveOptions out;
    out.fit = &bytes;
    out.fit_key = fit.key;
    save_project(job.scene.doc, a.output, out);
    task.done();
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (a.common.json) {
        nlohmann::json j;
        j["command"] = "prepare";
        j["document"] = a.doc;
        j["output"] = a.output;
        j["key"] = fit.key;
        j["hairs"] = fit.hairs;
        j["lights"] = fit.rig_after.lights.size();
        j["calibrated"] = fit.calibrated;
        j["calibration"] = {{"passes", fit.report.passes}, {"pixel_step", fit.report.pixel_step}, {"light_scale", fit.report.light_scale},
                            {"luminance_ratio", fit.report.luminance_ratio}};
        j["fit_bytes"] = bytes.size();
        j["depth_seconds"] = job.scene.depth_seconds;
        j["groom_seconds"] = job.groom_seconds;
        j["total_seconds"] = seconds;
        print_json(j);
    } else {
        std::cout << "prepare: " << job.scene.photo.width() << "x" << job.scene.photo.height() << ", " << fit.hairs << " hairs, "
                  << fit.rig_after.lights.size() << " lights, " << (fit.calibrated ? std::to_string(fit.report.passes) + " calibration passes" : std::string("not calibrated"))
                  << " in " << seconds << " s -> " << a.output << "\n";
    }
    return 0;
}

}  // namespace

Runner add_prepare_command(CLI::App& app) {
    auto a = std::make_shared<RenderArgs>();
    CLI::App* cmd = app.add_subcommand("prepare",
                                       "Fit the whole picture once (depth, lights, colour calibration, dual scattering, plate) and "
                                       "write a project holding the fit, for renders of its regions on a farm");
    cmd->add_option("DOC", a->doc, "Document (JSON) or project (.pelt)")->required();
    cmd->add_option("-o,--output", a->output, "The project to write (.pelt): the document, its cached depth and the fit")->required();
    add_render_options(*cmd, *a);
    return [a]() -> int { return run_prepare(*a); };
}

}  // namespace pelt::cli
