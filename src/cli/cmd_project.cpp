// pelt-cli new, info, validate, pack, unpack: .pelt project files (pelt/project.hpp).
#include <filesystem>
#include <iostream>
#include <memory>

#include "cli_common.hpp"
#include "commands.hpp"
#include "pelt/document_json.hpp"
#include "pelt/error.hpp"
#include "pelt/fidelity.hpp"
#include "pelt/groom.hpp"
#include "pelt/image_io.hpp"
#include "pelt/parallel.hpp"
#include "pelt/pipeline.hpp"
#include "pelt/project.hpp"
#include "pelt/render.hpp"

namespace fs = std::filesystem;

namespace pelt::cli {

namespace {

void require_project_output(const std::string& path, bool force) {
    require_extension(path, ".pelt", "--output");
    std::error_code ec;
    if (!force && fs::exists(path, ec))
        throw UsageError(path + ": already exists (use --force to replace it; the old file is kept as " + backup_path_for(path) +
                         " until the new one is verified)");
}

ReadOptions read_options(const CommonOptions& c) {
    ReadOptions ro;
    ro.max_pixels = std::uint64_t(c.max_megapixels * 1e6);
    return ro;
}

// Grows the scene (for the layer pictures) and saves it as a project; returns the hair count.
std::size_t save_with_pictures(const Scene& scene, const std::string& out, bool cache_depth, int spp, std::uint64_t max_hairs,
                               LongTask& task) {
    const LightRig rig = scene_lights(scene);
    GroomOptions go;
    go.max_hairs = max_hairs;
    go.control = &task.control();
    // The layer pictures are renders: their buffers and BVH count with the hairs.
    go.reserved_bytes = render_buffer_bytes(scene.photo.width(), scene.photo.height());
    go.later_bytes_per_segment = kRenderBytesPerSegment;
    task.stage("groom");
    Groom groom = grow_scene(scene, go, &rig);
    const std::size_t hairs = groom.size();
    task.stage("pictures");
    save_scene_project(scene, std::move(groom), rig, out, cache_depth, spp, &task.control());  // no copy of the hairs
    task.done();
    return hairs;
}

// What `new` and `pack` share: where the project goes and how it is written.
struct SaveArgs {
    std::string output;
    bool force = false, depth_cache = false;
    int picture_spp = 4;
    std::uint64_t max_hairs = 50'000'000;
    bool progress = false;
    CommonOptions common;
};

void add_save_options(CLI::App& cmd, SaveArgs& a, const char* output_help) {
    cmd.add_option("-o,--output", a.output, output_help)->required();
    cmd.add_flag("--depth-cache", a.depth_cache, "Store the estimated depth in the project (data/cache/depth.exr)");
    cmd.add_flag("--force", a.force, "Replace an existing project");
    cmd.add_option("--picture-spp", a.picture_spp, "Samples per pixel of the layer pictures other programs show")
        ->default_val(4)
        ->check(finite_range(1, 1024));
    cmd.add_option("--max-hairs", a.max_hairs, "Refuse documents that would grow more hairs")
        ->default_val(std::uint64_t(50'000'000))->check(finite_range(std::uint64_t(1), std::uint64_t(4'000'000'000)));
    cmd.add_flag("--progress", a.progress,
                 "Show the stage (depth, groom, pictures) and the time left on stderr; Ctrl-C stops, writing nothing");
    add_common_options(cmd, a.common);
}

struct NewArgs : SaveArgs {
    std::string image, matte, holdout, name = "Fur";
};

Runner add_new(CLI::App& app) {
    auto a = std::make_shared<NewArgs>();
    CLI::App* cmd = app.add_subcommand("new", "Create a project from a photo, with one fill layer");
    cmd->add_option("IMAGE", a->image, "The photo (PNG, JPEG, TIFF, EXR, ...), or an OpenRaster file (.ora) whose merged image becomes the photo")->required();
    cmd->add_option("--matte", a->matte, "Where the fill layer grows (greyscale image, photo size)");
    cmd->add_option("--holdout", a->holdout,
                    "What lies in front of the fur (greyscale image, photo size): no fur is drawn over it and it takes no fur shadow");
    cmd->add_option("--name", a->name, "The layer's name")->default_val("Fur");
    add_save_options(*cmd, *a, "The project to create (.pelt)");
    return [a]() -> int {
        require_project_output(a->output, a->force);
        ThreadLimit limit(a->common.threads);
        Document doc;
        std::error_code ec;
        doc.base_dir = fs::current_path(ec);
        // An input file by its absolute path; a missing one is said by the name given.
        auto input = [&](const std::string& file) {
            if (file.empty()) return std::string();
            if (!fs::exists(file, ec))
                throw InputError(file, ec && ec != std::errc::no_such_file_or_directory ? "cannot be opened: " + ec.message() : "file not found");
            return fs::absolute(file, ec).lexically_normal().string();
        };
        // A photo, or an OpenRaster file's merged image (Krita, GIMP). Hair lengths follow the
        // photo's size; the relief is calm (pelt/document.hpp).
        ImageInfo info;
        doc.photo = new_document_photo(a->image, &info, read_options(a->common));
        Layer layer = new_layer(info.width, info.height, LayerMode::Fill);
        layer.name = a->name;
        doc.depth = new_document_depth();
        layer.matte = input(a->matte);
        layer.holdout = input(a->holdout);
        check_outputs({a->image, a->matte, a->holdout}, {{a->output, "--output"}});
        LongTask task("new", a->progress);
        task.stage("depth");
        doc.layers.push_back(layer);
        Scene scene = load_scene(std::move(doc), a->image, read_options(a->common), &task.control());
        // The hairs as long as the strands the photo shows inside the matte (all of it without
        // one); the length reaches nothing load_scene made, only the groom that follows.
        const Image* matte = scene.mattes.empty() || scene.mattes[0].empty() ? nullptr : &scene.mattes[0];
        const StrandScale strands = estimate_strand_scale(scene.photo, matte);
        apply_strand_length(scene.doc.layers[0], strands.dash_px, info.width, info.height);
        const std::size_t hairs = save_with_pictures(scene, a->output, a->depth_cache, a->picture_spp, a->max_hairs, task);
        if (a->common.json)
            print_json({{"command", "new"}, {"output", a->output}, {"width", scene.photo.width()}, {"height", scene.photo.height()},
                        {"layers", 1}, {"hairs", hairs}, {"strand_px", strands.dash_px},
                        {"length", scene.doc.layers.front().defaults.length}});
        else
            std::cout << "new: " << a->output << " (" << scene.photo.width() << " x " << scene.photo.height() << ", one fill layer, "
                      << hairs << " hairs " << scene.doc.layers.front().defaults.length << " px long)\n";
        return 0;
    };
}

struct InfoArgs {
    std::string project;
    CommonOptions common;
};

// Hairs a layer would grow over a flat surface (a lower bound: slopes hold more surface).
double estimate_layer_hairs(const Document& doc, std::size_t li, const Surface& flat, int w, int h, const std::string& src) {
    const Layer& l = doc.layers[li];
    Image matte;
    if (!l.matte.empty())
        matte = read_document_matte(doc, src, "layers[" + std::to_string(li) + "].matte", l.matte, w, h);
    LayerMaps maps;
    maps.matte = matte.empty() ? nullptr : &matte;
    double n = 0;
    if (l.mode == LayerMode::Fill) {
        double cover = double(w) * double(h);
        if (!matte.empty()) {
            cover = 0;
            for (std::size_t i = 0; i < matte.pixel_count(); ++i) cover += matte.data()[i];
        }
        n += cover * l.defaults.density;
    }
    for (const Stroke& s : l.strokes)
        if (s.tool == Tool::Grow) n += estimate_stroke_hairs(s, flat, maps);
    return n;
}

Runner add_info(CLI::App& app) {
    auto a = std::make_shared<InfoArgs>();
    CLI::App* cmd = app.add_subcommand("info", "Describe a project: version, photo, layers, strokes, hairs");
    cmd->add_option("PROJECT", a->project, "Project (.pelt) or document (JSON)")->required();
    add_common_options(*cmd, a->common);
    return [a]() -> int {
        ThreadLimit limit(a->common.threads);
        const Document doc = open_document(a->project);
        int w = doc.archive ? doc.archive->width : 0, h = doc.archive ? doc.archive->height : 0;
        if (!doc.archive) {
            // Only the photo's size is needed (loading the scene would hold a second document).
            const Image photo = read_document_photo(doc, a->project, read_options(a->common));
            w = photo.width();
            h = photo.height();
        }
        const Image zero(w, h, 1, 0.0f);  // Surface keeps a reference
        const Surface flat(zero);
        nlohmann::json j;
        j["command"] = "info";
        j["file"] = a->project;
        j["format"] = doc.archive ? "pelt" : "json";
        if (doc.archive) {
            j["version"] = doc.archive->format_version;
            if (doc.archive->migrated_from_major) j["migrated_from"] = doc.archive->migrated_from_major;
            j["entries"] = doc.archive->entries.size();
            j["depth_cache"] = !doc.archive->depth_key.empty();
            // pelt-cli prepare's fit (pelt/scene_fit.hpp): its key, or null.
            j["prepared_fit"] = doc.archive->fit_key.empty() ? nlohmann::json() : nlohmann::json(doc.archive->fit_key);
        }
        j["width"] = w;
        j["height"] = h;
        j["photo"] = is_embedded_image(doc.photo) ? std::string("(embedded)") : doc.photo;
        nlohmann::json layers = nlohmann::json::array();
        double total = 0;
        std::size_t strokes = 0;
        for (std::size_t i = 0; i < doc.layers.size(); ++i) {
            const Layer& l = doc.layers[i];
            const double n = estimate_layer_hairs(doc, i, flat, w, h, a->project);
            total += n;
            strokes += l.strokes.size();
            layers.push_back({{"name", l.name}, {"mode", to_string(l.mode)}, {"visible", l.visible}, {"strokes", l.strokes.size()},
                              {"shading_model", l.shading_model}, {"hairs_estimate", std::llround(n)}});
        }
        j["layers"] = layers;
        j["strokes"] = strokes;
        j["hairs_estimate"] = std::llround(total);
        if (a->common.json) {
            print_json(j);
            return 0;
        }
        std::cout << a->project << ": ";
        if (doc.archive) std::cout << "Pelt project, format " << doc.archive->format_version
                                   << (doc.archive->migrated_from_major ? " (migrated from an older format on load)" : "") << "\n";
        else std::cout << "Pelt document (JSON)\n";
        std::cout << "  photo: " << j["photo"].get<std::string>() << ", " << w << " x " << h << "\n";
        if (doc.archive) std::cout << "  depth cache: " << (doc.archive->depth_key.empty() ? "none" : "present") << "\n";
        std::cout << "  layers: " << doc.layers.size() << ", strokes: " << strokes << ", hairs (estimate over a flat surface): "
                  << std::llround(total) << "\n";
        for (const auto& l : layers)
            std::cout << "    - " << l["name"].get<std::string>() << " [" << l["mode"].get<std::string>()
                      << (l["visible"].get<bool>() ? "" : ", hidden") << ", " << l["shading_model"].get<std::string>() << "] "
                      << l["strokes"].get<std::size_t>() << " strokes, ~" << l["hairs_estimate"].get<long long>() << " hairs\n";
        return 0;
    };
}

struct ValidateArgs {
    std::string project;
    bool json = false;
};

Runner add_validate(CLI::App& app) {
    auto a = std::make_shared<ValidateArgs>();
    CLI::App* cmd = app.add_subcommand("validate", "Check a project thoroughly: exit 0 if valid, 3 with the reasons if not");
    cmd->add_option("PROJECT", a->project, "Project (.pelt)")->required();
    cmd->add_flag("--json", a->json, "Print {\"valid\": ..., \"problems\": [...]} on stdout");
    return [a]() -> int {
        require_extension(a->project, ".pelt", "PROJECT");
        std::vector<std::string> problems;
        try {
            problems = validate_project(a->project);
        } catch (const InputError& e) {
            problems = {e.reason()};
        }
        if (a->json) print_json({{"file", a->project}, {"valid", problems.empty()}, {"problems", problems}});
        if (problems.empty()) {
            if (!a->json) std::cout << a->project << ": valid\n";
            return 0;
        }
        for (const std::string& p : problems) std::cerr << "pelt-cli: error: " << a->project << ": " << p << "\n";
        return 3;
    };
}

struct PackArgs : SaveArgs {
    std::string doc;
};

Runner add_pack(CLI::App& app) {
    auto a = std::make_shared<PackArgs>();
    CLI::App* cmd = app.add_subcommand("pack", "Make a project file from a JSON document and the images it names");
    cmd->add_option("DOC", a->doc, "Document (JSON; a .pelt is re-packed)")->required();
    add_save_options(*cmd, *a, "The project to write (.pelt)");
    return [a]() -> int {
        require_project_output(a->output, a->force);
        ThreadLimit limit(a->common.threads);
        Document doc = open_document(a->doc);
        check_outputs(document_inputs(doc, a->doc), {{a->output, "--output"}});
        LongTask task("pack", a->progress);
        task.stage("depth");
        const Scene scene = load_scene(std::move(doc), a->doc, read_options(a->common), &task.control());
        const std::size_t hairs = save_with_pictures(scene, a->output, a->depth_cache, a->picture_spp, a->max_hairs, task);
        if (a->common.json)
            print_json({{"command", "pack"}, {"document", a->doc}, {"output", a->output}, {"layers", scene.doc.layers.size()},
                        {"hairs", hairs}});
        else
            std::cout << "pack: " << a->doc << " -> " << a->output << " (" << scene.doc.layers.size() << " layers, " << hairs
                      << " hairs drawn in the layer pictures)\n";
        return 0;
    };
}

struct UnpackArgs {
    std::string project, output;
};

Runner add_unpack(CLI::App& app) {
    auto a = std::make_shared<UnpackArgs>();
    CLI::App* cmd = app.add_subcommand("unpack", "Write a project's entries and its document (JSON) into a folder");
    cmd->add_option("PROJECT", a->project, "Project (.pelt)")->required();
    cmd->add_option("-o,--output", a->output, "Folder to create (must not exist or be empty)")->required();
    return [a]() -> int {
        require_extension(a->project, ".pelt", "PROJECT");
        std::error_code ec;
        if (fs::exists(a->output, ec) && !(fs::is_directory(a->output, ec) && fs::is_empty(a->output, ec)))
            throw UsageError(a->output + ": already exists and is not an empty folder (unpack never overwrites files)");
        const Document doc = load_project(a->project);
        unpack_project(doc, a->output);
        std::cout << "unpack: " << a->project << " -> " << (fs::path(a->output) / "document.json").string() << " and "
                  << doc.archive->entries.size() << " entries\n";
        return 0;
    };
}

}  // namespace

Runner add_new_command(CLI::App& app) { return add_new(app); }
Runner add_info_command(CLI::App& app) { return add_info(app); }
Runner add_validate_command(CLI::App& app) { return add_validate(app); }
Runner add_pack_command(CLI::App& app) { return add_pack(app); }
Runner add_unpack_command(CLI::App& app) { return add_unpack(app); }

}  // namespace pelt::cli
