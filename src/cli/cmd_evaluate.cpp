// pelt-cli evaluate: the paper's evaluation (its Table 1) on a mesh (docs/evaluation.md).
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <unistd.h>
#include <memory>
#include <sstream>

#include "cli_common.hpp"
#include "commands.hpp"
#include "pelt/atomic_file.hpp"
#include "pelt/error.hpp"
#include "pelt/evaluation.hpp"
#include "pelt/parallel.hpp"

namespace pelt::cli {

namespace {
struct EvaluateArgs {
    std::string mesh;
    std::string materials = "lambert,blinn,phong";
    std::string colours = "photo";
    std::string light, tint, highlight_method;
    EvaluationOptions options;
    CommonOptions common;
};

std::vector<Material> parse_materials(const std::string& list) {
    std::vector<Material> out;
    std::stringstream s(list);
    std::string m;
    while (std::getline(s, m, ',')) {
        if (m == "lambert") out.push_back(Material::Lambert);
        else if (m == "blinn") out.push_back(Material::Blinn);
        else if (m == "phong") out.push_back(Material::Phong);
        else throw UsageError("--materials: unknown material '" + m.substr(0, 40) + "' (lambert, blinn, phong)");
        if (std::find(out.begin(), out.end() - 1, out.back()) != out.end() - 1)
            throw UsageError("--materials: '" + m + "' is named twice");
    }
    if (out.empty()) throw UsageError("--materials: name at least one of lambert, blinn, phong");
    return out;
}

// X,Y,Z: three finite numbers, or a UsageError naming the option.
std::array<float, 3> parse_triple(const std::string& text, const char* option, const char* expected) {
    float v[3];
    int used = 0;
    if (std::sscanf(text.c_str(), "%f,%f,%f%n", &v[0], &v[1], &v[2], &used) != 3 || used != int(text.size()) || !std::isfinite(v[0]) ||
        !std::isfinite(v[1]) || !std::isfinite(v[2]))
        throw UsageError(std::string(option) + ": expected " + expected + ", got '" + text.substr(0, 60) + "'");
    return {v[0], v[1], v[2]};
}

// --out: a folder (made if missing, in a folder that exists); an existing name that is not a
// folder, or a picture name in it that is not a regular file, is refused before the work.
void check_out_folder(const std::string& dir) {
    namespace fs = std::filesystem;
    std::error_code ec;
    const fs::file_status st = fs::status(dir, ec);
    if (fs::exists(st) && !fs::is_directory(st))
        throw UsageError("--out '" + dir + "' is not a folder: evaluate writes its pictures into a folder");
    if (!fs::exists(st)) {
        const fs::path parent = fs::path(dir).parent_path();
        if (!parent.empty() && !fs::is_directory(parent, ec))
            throw UsageError("--out '" + dir + "': folder '" + parent.string() + "' does not exist");
        return;
    }
    if (::access(dir.c_str(), W_OK | X_OK) != 0) throw UsageError("--out '" + dir + "': the folder is not writable");
    for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
        const std::string e = extension_of(it->path().string());
        if (e != ".png" && e != ".exr") continue;
        if (const std::string why = output_target_problem(it->path().string()); !why.empty())
            throw UsageError("--out '" + dir + "': '" + it->path().filename().string() + "' " + why);
    }
}

nlohmann::json depth_json(const DepthSettings& d) {
    return {{"sigma_spatial_pct", d.sigma_spatial_pct}, {"sigma_intensity_pct", d.sigma_intensity_pct}, {"multiplier", d.multiplier},
            {"reshape", d.reshape}, {"boundary_pct", d.boundary_pct}, {"suppress_highlights", d.suppress_highlights},
            {"highlight_method", to_string(d.highlights.method)}};
}

// The options the arguments give beyond CLI11's: the materials, the colour modes, the light, the
// tint and the highlight method (UsageError naming the option).
void apply_evaluate_args(EvaluateArgs& args) {
    EvaluateArgs* a = &args;
    a->options.materials = parse_materials(a->materials);
    a->options.colours.clear();
    if (a->colours != "fixed") a->options.colours.push_back(EvaluationColours::Photo);
    if (a->colours != "photo") a->options.colours.push_back(EvaluationColours::Fixed);
    if (!a->light.empty()) {
        const char* expected = "X,Y,Z with Z > 0 (toward the viewer)";
        const std::array<float, 3> v = parse_triple(a->light, "--light", expected);
        // In double: components near 1e38 square past float's range, near 1e-40 under it.
        const double n = std::sqrt(double(v[0]) * v[0] + double(v[1]) * v[1] + double(v[2]) * v[2]);
        if (!(n > 1e-6) || !std::isfinite(n) || !(double(v[2]) / n > 1e-6))
            throw UsageError(std::string("--light: expected ") + expected + " and a length above 1e-6, got '" + a->light.substr(0, 60) + "'");
        a->options.view.light = {float(v[0] / n), float(v[1] / n), float(v[2] / n)};
    }
    if (!a->tint.empty()) {
        const char* expected = "R,G,B, each in [0, 1]";
        a->options.view.tint = parse_triple(a->tint, "--tint", expected);
        for (const float t : a->options.view.tint)
            if (!(t >= 0.0f && t <= 1.0f)) throw UsageError(std::string("--tint: expected ") + expected + ", got '" + a->tint.substr(0, 60) + "'");
    }
    if (!a->highlight_method.empty()) {
        a->options.suppress_highlights = true;
        a->options.highlight_method = a->highlight_method == "colour" ? HighlightMethod::Colour : HighlightMethod::Local;
    }
}

// What --json prints: the settings, then the rows, the noise floor and (with --ruler) the ruler.
nlohmann::json evaluate_json(const EvaluateArgs& args, const std::vector<EvaluationRow>& rows) {
    const EvaluateArgs* a = &args;
    nlohmann::json j;
    j["command"] = "evaluate";
    j["mesh"] = a->mesh;
    j["size"] = a->options.view.size;
    j["samples_per_pixel"] = a->options.samples_per_pixel;
    j["pixels_per_degree"] = a->options.pixels_per_degree;
    j["light"] = a->options.view.light;
    j["albedo"] = a->options.view.albedo;
    j["specular"] = a->options.view.specular;
    j["relief"] = a->options.view.relief;
    j["suppress_highlights"] = a->options.suppress_highlights;
    j["highlight_method"] = to_string(a->options.highlight_method);
    j["tint"] = a->options.view.tint;
    j["interior_pct"] = a->options.interior_pct;
    j["colours"] = a->colours;
    j["rows"] = nlohmann::json::array();
    j["noise_floor"] = nlohmann::json::array();
    if (a->options.ruler) j["ruler"] = nlohmann::json::array();
    for (const EvaluationRow& r : rows) {
        const char* list = r.setting == "repeat" ? "noise_floor" : r.setting == "ruler" ? "ruler" : "rows";
        nlohmann::json row = {{"material", to_string(r.material)},
                               {"colours", to_string(r.colours)},
                               {"setting", r.setting},
                               {"fur", r.fur},
                               {"depth", depth_json(r.depth)},
                               {"depth_rmse", r.depth_rmse},
                               {"fur_pixels", r.fur_pixels},
                               {"flip_mean", r.flip_mean},
                               {"flip_over_0_05", r.flip_over_0_05},
                               {"flip_over_0_1", r.flip_over_0_1},
                               {"flip_over_0_25", r.flip_over_0_25},
                               {"ssim", r.ssim},
                               {"interior_pixels", r.interior_pixels},
                               {"interior_flip_mean", r.interior_flip_mean},
                               {"interior_flip_over_0_1", r.interior_flip_over_0_1}};
        if (!r.ruler.empty()) row["ruler"] = r.ruler;
        j[list].push_back(std::move(row));
    }
    return j;
}

// The rows as a table.
void print_evaluate_rows(const std::vector<EvaluationRow>& rows) {
    std::printf("%-8s %-7s %-6s %-5s %9s %9s %9s %9s %8s %7s %9s  %s\n", "material", "colours", "set", "fur", "rmse_px", "flip", ">0.05", ">0.1", ">0.25",
                "ssim", "inner>0.1", "depth settings (sigma_s %, sigma_i %, multiplier, reshape, fall-off %), or the ruler's");
    for (const EvaluationRow& r : rows) {
        std::printf("%-8s %-7s %-6s %-5s %9.2f %9.4f %8.2f%% %8.2f%% %7.2f%% %7.4f %8.2f%%  ", to_string(r.material), to_string(r.colours),
                    r.setting.c_str(), r.fur.c_str(),
                    r.depth_rmse, r.flip_mean, 100 * r.flip_over_0_05, 100 * r.flip_over_0_1, 100 * r.flip_over_0_25, r.ssim,
                    100 * r.interior_flip_over_0_1);
        if (!r.ruler.empty()) std::printf("%s\n", r.ruler.c_str());
        else if (r.setting == "repeat") std::printf("the truth, another render seed\n");
        else
            std::printf("%.1f, %.1f, %.2f, %d, %.0f\n", double(r.depth.sigma_spatial_pct), double(r.depth.sigma_intensity_pct),
                        double(r.depth.multiplier), r.depth.reshape, double(r.depth.boundary_pct));
    }
}

// The evaluate command, its arguments parsed.
int run_evaluate(const std::shared_ptr<EvaluateArgs>& a) {
    ThreadLimit limit(a->common.threads);
    apply_evaluate_args(*a);
    if (!a->options.out_dir.empty()) check_out_folder(a->options.out_dir);
    const Mesh mesh = read_mesh(a->mesh);
    check_mesh_view(mesh, a->mesh);
    std::vector<EvaluationRow> rows;
    try {
        rows = evaluate_mesh(mesh, a->options);
    } catch (const ProcessingError& e) {
        throw ProcessingError(a->mesh + ": " + e.what());  // which mesh the work failed on
    }
    if (a->common.json) {
        print_json(evaluate_json(*a, rows));
        return 0;
    }
    print_evaluate_rows(rows);
    return 0;
}

}  // namespace

Runner add_evaluate_command(CLI::App& app) {
    auto a = std::make_shared<EvaluateArgs>();
    CLI::App* cmd = app.add_subcommand("evaluate", "The paper's evaluation on a mesh: fur on ground-truth against fur on "
                                                   "recovered depth, FLIP and SSIM (docs/evaluation.md)");
    cmd->add_option("MESH", a->mesh, "A triangle mesh (.off or .obj)")->required();
    cmd->add_option("--materials", a->materials, "Comma-separated: lambert, blinn, phong")->default_val(a->materials);
    cmd->add_option("--colours", a->colours,
                    "The fur's colours: photo (from the picture, calibrated, as pelt-cli new colours it), fixed (the paper's "
                    "one brown, no calibration) or both (each its own rows)")
        ->default_val(a->colours)
        ->check(CLI::IsMember({"photo", "fixed", "both"}));
    cmd->add_option("--size", a->options.view.size, "The picture's side, pixels")->default_val(a->options.view.size)->check(finite_range(64, 4096));
    cmd->add_option("--spp", a->options.samples_per_pixel, "Samples per pixel of the fur renders")
        ->default_val(a->options.samples_per_pixel)->check(finite_range(1, 4096));
    cmd->add_option("--ppd", a->options.pixels_per_degree, "FLIP's pixels per degree")
        ->default_val(a->options.pixels_per_degree)->check(finite_range(1.0, 1000.0));
    cmd->add_option("--light", a->light,
                    "The light's direction in image space, X,Y,Z (x right, y down, z toward the viewer; default -0.4,-0.5,0.77: "
                    "the upper left); the mesh's picture and both furs are lit by it");
    cmd->add_option("--albedo", a->options.view.albedo, "The mesh's diffuse albedo (all three materials)")
        ->default_val(a->options.view.albedo)->check(finite_range(0.0, 1.0));
    cmd->add_option("--relief", a->options.view.relief,
                    "The mesh's depth times this before it is pictured (below 1: a bas-relief, its shading flatter too; "
                    "the truth's depth is the relief's)")
        ->default_val(a->options.view.relief)->check(finite_range(0.01, 4.0));
    cmd->add_option("--specular", a->options.view.specular,
                    "The strength of Blinn's and Phong's highlight, times the light (exponents 40 and 10)")
        ->default_val(a->options.view.specular)->check(finite_range(0.0, 4.0));
    cmd->add_flag("--suppress-highlights", a->options.suppress_highlights,
                  "Recover the depth with the depth stage's highlight suppression (both settings)");
    cmd->add_option("--highlight-method", a->highlight_method,
                    "How the suppression finds highlights: local or colour (the dichromatic split); turns suppression on")
        ->check(CLI::IsMember({"local", "colour"}));
    cmd->add_option("--tint", a->tint,
                    "The mesh's diffuse colour, R,G,B in [0, 1], times --albedo (default 1,1,1: grey); its highlight stays white");
    cmd->add_flag("!--no-floor", a->options.repeat_floor,
                  "Leave out the noise floor (the fur on the true depth rendered again with another seed)");
    cmd->add_flag("--ruler", a->options.ruler,
                  "Also the ruler: the fur on the true depth 10 % and 25 % shallower and smoothed over 1 % of the side, "
                  "with the comparisons' samples (what a known depth error costs)");
    cmd->add_option("--interior", a->options.interior_pct,
                    "The interior's share is over the fur pixels at least this % of the side inside the silhouette")
        ->default_val(a->options.interior_pct)->check(finite_range(0.1, 25.0));
    cmd->add_option("--out", a->options.out_dir, "Write every picture, depth (EXR) and FLIP error map here");
    add_common_options(*cmd, a->common);
    return [a]() -> int { return run_evaluate(a); };
}

}  // namespace pelt::cli
