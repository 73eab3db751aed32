// pelt-cli depth: the depth-from-luminance stage on one photo.
#include <filesystem>
#include <iostream>
#include <memory>

#include "cli_common.hpp"
#include "commands.hpp"
#include "pelt/atomic_file.hpp"
#include "pelt/depth.hpp"
#include "pelt/depth_view.hpp"
#include "pelt/error.hpp"
#include "pelt/image_io.hpp"
#include "pelt/parallel.hpp"

namespace pelt::cli {

namespace {
struct DepthArgs {
    std::string image, output, matte, shaded, skewed, highlight_method;
    DepthSettings settings;
    CommonOptions common;
};

}  // namespace

Runner add_depth_command(CLI::App& app) {
    auto args = std::make_shared<DepthArgs>();
    CLI::App* cmd = app.add_subcommand("depth", "Estimate a 2.5D depth map from a photo's luminance");
    cmd->add_option("IMAGE", args->image, "Input photo (PNG, JPEG, TIFF, EXR, HDR, PFM, ...)")->required();
    cmd->add_option("-o,--output", args->output, "Output depth map: an EXR with one float channel Z")->required();
    cmd->add_option("--matte", args->matte, "Greyscale (or alpha) matte of the photo's size; none = whole image");
    DepthSettings& s = args->settings;
    cmd->add_option("--sigma-spatial", s.sigma_spatial_pct, "Bilateral spatial sigma, percent of image width")
        ->default_val(s.sigma_spatial_pct)->check(finite_range(0.001, 100.0));
    cmd->add_option("--sigma-intensity", s.sigma_intensity_pct, "Bilateral intensity sigma, percent of the sigmoid range")
        ->default_val(s.sigma_intensity_pct)->check(finite_range(0.5, 1000.0));
    cmd->add_option("--multiplier", s.multiplier, "Depth relief as a fraction of the object's size")
        ->default_val(s.multiplier)->check(finite_range(0.0, 100.0));
    cmd->add_option("--reshape", s.reshape, "Apply the reshaping curve f(x) = 4x^3 - 6x^2 + 3x this many times")
        ->default_val(s.reshape)->check(finite_range(0, 32));
    cmd->add_option("--sigmoid-n", s.sigmoid_n, "Sigmoid exponent n")->default_val(s.sigmoid_n)->check(finite_range(0.06, 10.0));
    cmd->add_option("--boundary", s.boundary_pct, "Width of the fall-off to zero at the matte edge, percent of width")
        ->default_val(s.boundary_pct)->check(finite_range(0.0, 100.0));
    cmd->add_flag("--suppress-highlights", s.suppress_highlights,
                  "Detect specular highlights and give them no weight (default: off)");
    cmd->add_option("--highlight-method", args->highlight_method,
                    "How highlights are found: local (much brighter than around them) or colour (the dichromatic split of a "
                    "one-coloured object's diffuse colour from the light's white; broad highlights too); turns suppression on")
        ->check(CLI::IsMember({"local", "colour"}));
    cmd->add_option("--shaded", args->shaded, "Also write the depth as a lit grey surface (PNG)");
    cmd->add_option("--skewed", args->skewed, "Also write the depth surface seen from a skewed angle (PNG)");
    add_common_options(*cmd, args->common);

    return [args]() -> int {
        require_extension(args->output, ".exr", "--output");
        if (!args->shaded.empty()) require_extension(args->shaded, ".png", "--shaded");
        if (!args->skewed.empty()) require_extension(args->skewed, ".png", "--skewed");
        if (!args->highlight_method.empty()) {
            args->settings.suppress_highlights = true;
            args->settings.highlights.method = args->highlight_method == "colour" ? HighlightMethod::Colour : HighlightMethod::Local;
        }
        args->settings.validate();
        check_outputs({args->image, args->matte},
                      {{args->output, "--output"}, {args->shaded, "--shaded"}, {args->skewed, "--skewed"}});
        ThreadLimit limit(args->common.threads);
        ReadOptions ro;
        ro.max_pixels = std::uint64_t(args->common.max_megapixels * 1e6);
        ImageInfo info;
        const double t_load = now_seconds();
        Image photo = read_image(args->image, ro, &info);
        Image matte;
        if (!args->matte.empty()) matte = read_matte(args->matte, photo.width(), photo.height(), ro);
        const double load_seconds = now_seconds() - t_load;

        DepthResult r = estimate_depth(photo, matte.empty() ? nullptr : &matte, args->settings);
        const double t_write = now_seconds();
        // Every output complete before any is renamed into place (pelt/atomic_file.hpp).
        OutputFiles files;
        files.set_tag(image_set_tag(r.depth));
        const Image* m = matte.empty() ? nullptr : &matte;
        write_exr(files.add(args->output), {{"Z", &r.depth, 0, SampleType::Float}});
        if (!args->shaded.empty()) write_png(files.add(args->shaded), shaded_depth(r.depth, m));
        if (!args->skewed.empty()) write_png(files.add(args->skewed), skewed_depth(r.depth, &photo, m));
        files.publish();
        const double write_seconds = now_seconds() - t_write;

        float dmax = 0;
        for (std::size_t i = 0; i < r.depth.pixel_count(); ++i) dmax = std::max(dmax, r.depth.data()[i]);
        if (args->common.json) {
            nlohmann::json j;
            j["command"] = "depth";
            j["input"] = args->image;
            j["width"] = photo.width();
            j["height"] = photo.height();
            j["seconds"] = r.timings.total;
            j["threads"] = thread_count();
            j["timings"] = {{"luminance", r.timings.luminance}, {"highlights", r.timings.highlights},
                            {"sigmoid", r.timings.sigmoid},     {"bilateral", r.timings.bilateral},
                            {"finish", r.timings.finish},       {"load", load_seconds},
                            {"write", write_seconds}};
            j["semi_saturation"] = r.semi_saturation;
            j["depth_reference"] = r.reference;
            j["extent"] = r.extent;
            j["depth_max"] = dmax;
            if (args->settings.suppress_highlights) {
                j["highlights"] = {{"method", to_string(args->settings.highlights.method)}};
                if (args->settings.highlights.method == HighlightMethod::Colour)
                    j["highlights"].update({{"separated", r.colour_split.separated}, {"specular_share", r.colour_split.specular_share},
                                            {"residual", r.colour_split.residual}, {"colour", r.colour_split.colour}});
            }
            j["input_format"] = info.format;
            j["input_type"] = info.pixel_type;
            j["input_transfer"] = info.transfer;
            j["outputs"] = {{"depth", args->output}};
            if (!args->shaded.empty()) j["outputs"]["shaded"] = args->shaded;
            if (!args->skewed.empty()) j["outputs"]["skewed"] = args->skewed;
            print_json(j);
        } else {
            std::cout << "depth: " << photo.width() << "x" << photo.height() << ", depth 0.." << dmax << " px, "
                      << r.timings.total << " s -> " << args->output;
            if (!args->shaded.empty()) std::cout << ", " << args->shaded;
            if (!args->skewed.empty()) std::cout << ", " << args->skewed;
            std::cout << "\n";
        }
        return 0;
    };
}

}  // namespace pelt::cli
