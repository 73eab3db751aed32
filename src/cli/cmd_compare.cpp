// pelt-cli compare: how closely a render reproduces its photo (docs/fidelity.md).
#include <cstdio>
#include <iostream>
#include <memory>

#include "cli_common.hpp"
#include "commands.hpp"
#include "pelt/error.hpp"
#include "pelt/fidelity.hpp"
#include "pelt/image_io.hpp"
#include "pelt/parallel.hpp"

namespace pelt::cli {

namespace {
struct CompareArgs {
    std::string photo, render;
    std::vector<std::string> mattes;
    FidelityOptions options;
    CommonOptions common;
};

nlohmann::json rgb_json(Rgb c) { return nlohmann::json::array({c.r, c.g, c.b}); }
}  // namespace

Runner add_compare_command(CLI::App& app) {
    auto a = std::make_shared<CompareArgs>();
    CLI::App* cmd = app.add_subcommand("compare", "Fidelity of a render to its photo inside and around each fur matte");
    cmd->add_option("PHOTO", a->photo, "The photo (any image Pelt reads)")->required();
    cmd->add_option("RENDER", a->render, "The render: pelt-cli render's EXR (its composite) or PNG")->required();
    cmd->add_option("--matte", a->mattes, "A fur matte of the photo's size (repeat for one row per layer)")->required();
    cmd->add_option("--erode", a->options.erode_px, "Inside the fur: the matte eroded by this many pixels")
        ->default_val(a->options.erode_px)->check(CLI::Range(0, 1000));
    cmd->add_option("--halo", a->options.halo_px, "The shadow halo: this many pixels outside the matte")
        ->default_val(a->options.halo_px)->check(CLI::Range(1, 10000));
    cmd->add_option("--far", a->options.far_px, "Far from the fur: farther than this many pixels from the matte")
        ->default_val(a->options.far_px)->check(CLI::Range(0, 100000));
    add_common_options(*cmd, a->common);
    return [a]() -> int {
        ThreadLimit limit(a->common.threads);
        ReadOptions ro;
        ro.max_pixels = std::uint64_t(a->common.max_megapixels * 1e6);
        const Image photo = read_image(a->photo, ro);
        const Image render = read_image(a->render, ro);
        if (!render.same_size(photo))
            throw InputError(a->render, "is " + std::to_string(render.width()) + " x " + std::to_string(render.height()) +
                                            ", the photo is " + std::to_string(photo.width()) + " x " + std::to_string(photo.height()));
        nlohmann::json rows = nlohmann::json::array();
        if (!a->common.json)
            std::printf("%-28s %8s %9s %8s %8s %10s %8s %8s %8s\n", "matte", "pixels", "lum", "chroma", "detail", "far_chg",
                        "halo", "speckle", "shiftDE");
        for (const std::string& m : a->mattes) {
            const Image matte = read_matte(m, photo.width(), photo.height(), ro);
            const FidelityStats s = fidelity(photo, render, matte, a->options);
            if (s.inside_pixels == 0)
                throw InputError(m, "has no pixel inside it once eroded by " + std::to_string(a->options.erode_px) + " px");
            if (a->common.json) {
                rows.push_back({{"matte", m},
                                {"inside_pixels", s.inside_pixels},
                                {"halo_pixels", s.halo_pixels},
                                {"far_pixels", s.far_pixels},
                                {"photo_mean", rgb_json(s.photo_mean)},
                                {"render_mean", rgb_json(s.render_mean)},
                                {"luminance_ratio", s.luminance_ratio},
                                {"chromaticity_delta", s.chromaticity_delta},
                                {"photo_detail", s.photo_detail},
                                {"render_detail", s.render_detail},
                                {"detail_ratio", s.detail_ratio},
                                {"far_changed", s.far_changed},
                                {"halo_luminance_ratio", s.halo_luminance_ratio},
                                {"halo_speckle", s.halo_speckle},
                                {"halo_colour_shift", s.halo_colour_shift}});
            } else {
                std::printf("%-28.28s %8zu %9.3f %8.4f %8.3f %10.4f %8.3f %8.4f %8.3f\n", m.c_str(), s.inside_pixels, s.luminance_ratio,
                            s.chromaticity_delta, s.detail_ratio, s.far_changed, s.halo_luminance_ratio, s.halo_speckle,
                            s.halo_colour_shift);
            }
        }
        if (a->common.json) {
            nlohmann::json j;
            j["command"] = "compare";
            j["photo"] = a->photo;
            j["render"] = a->render;
            j["erode_px"] = a->options.erode_px;
            j["halo_px"] = a->options.halo_px;
            j["far_px"] = a->options.far_px;
            j["rows"] = rows;
            print_json(j);
        }
        return 0;
    };
}

}  // namespace pelt::cli
