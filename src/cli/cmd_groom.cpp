// pelt-cli groom: grow every visible layer of a document and export the hairs.
#include <chrono>
#include <filesystem>
#include <iostream>
#include <memory>

#include "cli_common.hpp"
#include "commands.hpp"
#include "pelt/atomic_file.hpp"
#include "pelt/error.hpp"
#include "pelt/project.hpp"
#include "pelt/hair_export.hpp"
#include "pelt/hair_preview.hpp"
#include "pelt/parallel.hpp"
#include "pelt/pipeline.hpp"
#include "pelt/usd_export.hpp"

namespace pelt::cli {

namespace {
struct GroomArgs {
    std::string doc, output, format, preview, usd;
    double meters_per_unit = 0.001;
    int samples = 8;
    std::uint64_t max_hairs = 50'000'000;
    bool progress = false;
    CommonOptions common;
};
}  // namespace

Runner add_groom_command(CLI::App& app) {
    auto a = std::make_shared<GroomArgs>();
    CLI::App* cmd = app.add_subcommand("groom", "Grow the hairs of a document and export them");
    cmd->add_option("DOC", a->doc, "Document (JSON) or project (.pelt)")->required();
    cmd->add_option("-o,--output", a->output, "Output file: .hair (Cem Yuksel's HAIR), .pbrt (pbrt-v4 curves) or .usda (USD BasisCurves)");
    cmd->add_option("--format", a->format, "hair, pbrt or usd (default: from the output's extension)")
        ->check(CLI::IsMember({"hair", "pbrt", "usd"}));
    cmd->add_option("--usd", a->usd,
                    "Also (or only) write the groom as USD text (.usda): one BasisCurves prim per layer with widths, colours and "
                    "per-strand primvars, and the photo's camera (docs/file-format.md, USD grooms)");
    cmd->add_option("--meters-per-unit", a->meters_per_unit,
                    "USD: how long one unit, a pixel of the photo, is (the stage's metersPerUnit; default 0.001, a pixel a millimetre)")
        ->check(finite_range(1e-9, 1e9));
    cmd->add_option("--hair-samples", a->samples, "HAIR only: line pieces per cubic segment")
        ->default_val(8)->check(finite_range(1, 64));
    cmd->add_option("--max-hairs", a->max_hairs, "Refuse documents that would grow more hairs")
        ->default_val(std::uint64_t(50'000'000))->check(finite_range(std::uint64_t(1), std::uint64_t(4'000'000'000)));
    cmd->add_option("--preview", a->preview, "Also write a quick unlit look at the hairs over the photo (PNG)");
    cmd->add_flag("--progress", a->progress, "Show the stage (depth, groom, write) and the time left on stderr; Ctrl-C stops, writing nothing");
    add_common_options(*cmd, a->common);

    return [a]() -> int {
        if (a->output.empty() && a->usd.empty()) throw UsageError("an output is needed: -o/--output FILE or --usd FILE.usda");
        if (!a->usd.empty()) require_extension(a->usd, {".usda"}, "--usd", "USD text (.usda)");
        std::string format = a->format;
        const std::string ext = extension_of(a->output);
        if (a->output.empty()) {
            format.clear();
        } else if (format.empty()) {
            if (ext == ".hair") format = "hair";
            else if (ext == ".pbrt") format = "pbrt";
            else if (ext == ".usda") format = "usd";
            else throw UsageError("--output must end in .hair, .pbrt or .usda, or --format must say which (got '" + a->output + "')");
        } else if ((ext == ".hair" || ext == ".pbrt" || ext == ".usda") && ext != (format == "usd" ? std::string(".usda") : "." + format)) {
            throw UsageError("--format " + format + " and --output '" + a->output + "' disagree: the name says " + ext.substr(1) +
                             " (name the file ." + format + ", or leave --format out)");
        }
        if (!a->preview.empty()) require_extension(a->preview, {".png"}, "--preview", "a PNG picture");
        ThreadLimit limit(a->common.threads);
        ReadOptions ro;
        ro.max_pixels = std::uint64_t(a->common.max_megapixels * 1e6);
        const auto t0 = std::chrono::steady_clock::now();
        Document doc = open_document(a->doc);
        check_outputs(document_inputs(doc, a->doc), {{a->output, "--output"}, {a->usd, "--usd"}, {a->preview, "--preview"}});
        LongTask task("groom", a->progress);
        task.stage("depth");
        Scene scene = load_scene(std::move(doc), a->doc, ro, &task.control());
        const auto t1 = std::chrono::steady_clock::now();
        GroomOptions go;
        go.max_hairs = a->max_hairs;
        go.control = &task.control();
        const LightRig rig = scene_lights(scene, nullptr, ro);  // so photo colours match the render's
        task.stage("groom");
        Groom groom = grow_scene(scene, go, &rig);
        const auto t2 = std::chrono::steady_clock::now();
        task.stage("write");
        // Both outputs complete before either is renamed into place (pelt/atomic_file.hpp).
        OutputFiles files;
        UsdExportOptions uo;
        uo.meters_per_unit = a->meters_per_unit;
        // The photo as the user knows it: its file, or the project's entry inside the project.
        uo.photo_name = scene.doc.archive ? std::filesystem::path(a->doc).filename().string() + ":" + scene.doc.photo
                                          : std::filesystem::path(scene.doc.photo).filename().string();
        if (format == "hair") {
            HairExportOptions ho;
            ho.samples_per_segment = a->samples;
            write_hair_file(files.add(a->output), groom, ho);
        } else if (format == "pbrt") {
            write_pbrt_file(files.add(a->output), groom, scene.photo.width(), scene.photo.height());
        } else if (format == "usd") {
            write_usd_file(files.add(a->output), groom, scene.doc, scene.photo.width(), scene.photo.height(), uo);
        }
        if (!a->usd.empty()) write_usd_file(files.add(a->usd), groom, scene.doc, scene.photo.width(), scene.photo.height(), uo);
        if (!a->preview.empty()) write_png(files.add(a->preview), preview_groom(scene.photo, groom));
        check_cancelled(&task.control());  // Ctrl-C while writing: nothing published
        files.publish();
        task.done();
        const auto t3 = std::chrono::steady_clock::now();
        auto secs = [](auto d) { return std::chrono::duration<double>(d).count(); };
        if (a->common.json) {
            nlohmann::json j;
            j["command"] = "groom";
            j["document"] = a->doc;
            j["width"] = scene.photo.width();
            j["height"] = scene.photo.height();
            j["hairs"] = groom.size();
            j["segments"] = groom.segment_count();
            j["control_points"] = groom.points.size();
            j["bytes"] = groom.bytes();
            j["seconds"] = secs(t2 - t1);
            j["load_and_depth_seconds"] = secs(t1 - t0);
            j["write_seconds"] = secs(t3 - t2);
            j["threads"] = thread_count();
            if (!format.empty()) j["format"] = format;
            if (!a->output.empty()) j["output"] = a->output;
            if (!a->usd.empty()) j["usd"] = a->usd;
            print_json(j);
        } else {
            std::cout << "groom: " << groom.size() << " hairs, " << groom.segment_count() << " segments in " << secs(t2 - t1)
                      << " s -> " << (a->output.empty() ? a->usd : a->output) << (a->output.empty() || a->usd.empty() ? "" : ", " + a->usd) << "\n";
        }
        return 0;
    };
}

}  // namespace pelt::cli
