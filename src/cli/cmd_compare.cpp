// pelt-cli compare: how closely a render reproduces its photo (docs/fidelity.md), and perceptual
// differences between two pictures (FLIP, SSIM; docs/evaluation.md).
#include <cstdio>
#include <iostream>
#include <memory>

#include "cli_common.hpp"
#include "commands.hpp"
#include "pelt/error.hpp"
#include "pelt/fidelity.hpp"
#include "pelt/groom.hpp"
#include "pelt/image_io.hpp"
#include "pelt/image_metrics.hpp"
#include "pelt/parallel.hpp"
#include "pelt/plate.hpp"

namespace pelt::cli {

namespace {
struct CompareArgs {
    std::string photo, render;
    std::vector<std::string> mattes;
    FidelityOptions options;
    std::string metric;  // flip, ssim, all; empty: the fidelity rows of the mattes
    std::string mask, map, second;
    double ppd = FlipOptions{}.pixels_per_degree;
    CommonOptions common;
};

nlohmann::json rgb_json(Rgb c) { return nlohmann::json::array({c.r, c.g, c.b}); }

nlohmann::json summary_json(const MapSummary& s) {
    return {{"pixels", s.pixels}, {"mean", s.mean}, {"over_0_05", s.over_0_05}, {"over_0_1", s.over_0_1}, {"over_0_25", s.over_0_25}};
}

// --metric: FLIP and / or SSIM of B against A, over --mask; --map writes FLIP's error picture.
int compare_metrics(const CompareArgs& a, const Image& ref, const Image& test, const ReadOptions& ro) {
    Image mask;
    if (!a.mask.empty()) mask = read_matte(a.mask, ref.width(), ref.height(), ro);
    const Image* m = mask.empty() ? nullptr : &mask;
    nlohmann::json j;
    j["command"] = "compare";
    j["reference"] = a.photo;
    j["test"] = a.render;
    if (m) j["mask"] = a.mask;
    const bool flip = a.metric == "flip" || a.metric == "all", ssim = a.metric == "ssim" || a.metric == "all";
    if (flip) {
        FlipOptions fo;
        fo.pixels_per_degree = a.ppd;
        const Image map = flip_map(ref, test, fo);
        const MapSummary s = summarize_map(map, m);
        if (m && s.pixels == 0) throw InputError(a.mask, "has no pixel at 0.5 or more");
        j["flip"] = summary_json(s);
        j["flip"]["pixels_per_degree"] = a.ppd;
        if (!a.map.empty()) write_png(a.map, difference_picture(map));
        if (!a.common.json)
            std::printf("FLIP (%.0f px/deg) over %zu px: mean %.4f, above 0.05 %.2f %%, above 0.1 %.2f %%, above 0.25 %.2f %%\n", a.ppd,
                        s.pixels, s.mean, 100 * s.over_0_05, 100 * s.over_0_1, 100 * s.over_0_25);
    }
    if (ssim) {
        const MapSummary s = summarize_map(ssim_map(ref, test), m);
        if (m && s.pixels == 0) throw InputError(a.mask, "has no pixel at 0.5 or more");
        j["ssim"] = {{"pixels", s.pixels}, {"mean", s.mean}};
        if (!a.common.json) std::printf("SSIM over %zu px: mean %.4f\n", s.pixels, s.mean);
    }
    if (a.common.json) print_json(j);
    return 0;
}

// Options that would be ignored are refused, before anything is read.
void check_compare_args(const CompareArgs& args) {
    const CompareArgs* a = &args;
    if (a->metric.empty()) {
        if (!a->mask.empty() || !a->map.empty()) throw UsageError("--mask and --map go with --metric");
        if (a->mattes.empty()) throw UsageError("compare needs --matte (the fidelity rows) or --metric (flip, ssim, all)");
    } else {
        if (!a->mattes.empty())
            throw UsageError("--matte gives the fidelity rows, which --metric replaces; to measure the metric over a matte, use --mask");
        if (!a->second.empty()) throw UsageError("--second goes with the fidelity rows (--matte), not --metric");
        if (!a->map.empty() && a->metric == "ssim")
            throw UsageError("--map writes FLIP's error picture: it goes with --metric flip or all, not ssim");
    }
}

// The memory comparing pictures of info's size needs, against the budget (ProcessingError naming the photo).
void check_compare_memory(const CompareArgs& args, const ImageInfo& info) {
    const CompareArgs* a = &args;
    const std::uint64_t pixels = std::uint64_t(info.width) * std::uint64_t(info.height);
    const bool flip = a->metric == "flip" || a->metric == "all", ssim = a->metric == "ssim" || a->metric == "all";
    const std::uint64_t need = a->metric.empty() ? metric_memory_bytes(pixels, false, false) : metric_memory_bytes(pixels, flip, ssim);
    const std::uint64_t have = machine_memory_budget();
    if (need > have) {
        char why[240];
        std::snprintf(why, sizeof why, "%d x %d: comparing it%s would need about %.2f GB, over the memory budget of %.2f GB "
                      "(80 %% of this machine's memory, or of its address-space limit); compare crops of the pictures",
                      info.width, info.height, a->metric.empty() ? "" : (" by " + a->metric).c_str(), double(need) / 1e9,
                      double(have) / 1e9);
        throw ProcessingError(a->photo + ": " + why);
    }
}

// One matte's fidelity row, as JSON.
nlohmann::json fidelity_row_json(const std::string& m, const FidelityStats& s, const PlateOptics& pp, const PlateOptics& rp) {
    nlohmann::json row = {{"matte", m},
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
                          {"halo_colour_shift", s.halo_colour_shift},
                          {"photo_speckle", s.photo_speckle},
                          {"render_speckle", s.render_speckle},
                          {"speckle_ratio", s.speckle_ratio},
                          {"photo_coherence", s.photo_coherence},
                          {"render_coherence", s.render_coherence},
                          {"coherence_ratio", s.coherence_ratio},
                          {"direction_error_deg", s.direction_error_deg},
                          {"photo_strand_px", s.photo_strand_px},
                          {"render_strand_px", s.render_strand_px},
                          {"strand_ratio", s.strand_ratio},
                          {"photo_width_px", s.photo_width_px},
                          {"render_width_px", s.render_width_px},
                          {"width_ratio", s.width_ratio},
                          {"photo_blur_px", pp.blur_px},
                          {"render_blur_px", rp.blur_px},
                          {"photo_chroma_blur_px", pp.chroma_blur_px},
                          {"render_chroma_blur_px", rp.chroma_blur_px}};
    if (s.has_noise) {
        row["noise"] = s.noise;
        row["noise_ratio"] = s.noise_ratio;
    }
    return row;
}

// One matte's fidelity row, as a line of the table (and the edges' sigmas under it).
void print_fidelity_row(const std::string& m, const FidelityStats& s, const PlateOptics& pp, const PlateOptics& rp) {
    std::printf("%-24.24s %7zu %6.3f %7.4f %6.3f %7.4f %6.3f %7.4f %6.3f %6.2f %6.2f %6.1f %6.2f", m.c_str(), s.inside_pixels,
                s.luminance_ratio, s.chromaticity_delta, s.detail_ratio, s.far_changed, s.halo_luminance_ratio, s.halo_speckle,
                s.halo_colour_shift, s.speckle_ratio, s.coherence_ratio, s.direction_error_deg, s.strand_ratio);
    if (s.has_noise) std::printf("  %5.3f", s.noise_ratio);
    std::printf("\n%-24s edges' sigma: photo %.2f px (colour +%.2f), render %.2f px (colour +%.2f)\n", "", pp.blur_px,
                pp.chroma_blur_px, rp.blur_px, rp.chroma_blur_px);
}

// The compare command, its arguments parsed.
int run_compare(const std::shared_ptr<CompareArgs>& a) {
    ThreadLimit limit(a->common.threads);
    check_compare_args(*a);
    if (!a->map.empty()) require_extension(a->map, {".png"}, "--map", "a PNG picture");
    std::vector<std::string> inputs{a->photo, a->render, a->mask, a->second};
    inputs.insert(inputs.end(), a->mattes.begin(), a->mattes.end());
    check_outputs(inputs, {{a->map, "--map"}});
    ReadOptions ro;
    ro.max_pixels = std::uint64_t(a->common.max_megapixels * 1e6);
    // The memory budget, from the headers, before the pictures are read.
    const ImageInfo info = read_info(a->photo, ro);
    check_compare_memory(*a, info);
    const Image photo = read_image(a->photo, ro);
    const Image render = read_image(a->render, ro);
    if (!render.same_size(photo))
        throw InputError(a->render, "is " + std::to_string(render.width()) + " x " + std::to_string(render.height()) +
                                        ", the photo is " + std::to_string(photo.width()) + " x " + std::to_string(photo.height()));
    if (!a->metric.empty()) return compare_metrics(*a, photo, render, ro);
    Image second;
    if (!a->second.empty()) {
        second = read_image(a->second, ro);
        if (!second.same_size(photo))
            throw InputError(a->second, "is " + std::to_string(second.width()) + " x " + std::to_string(second.height()) +
                                            ", the photo is " + std::to_string(photo.width()) + " x " + std::to_string(photo.height()));
    }
    nlohmann::json rows = nlohmann::json::array();
    if (!a->common.json)
        std::printf("%-24s %7s %6s %7s %6s %7s %6s %7s %6s %6s %6s %6s %6s%s\n", "matte", "pixels", "lum", "chroma", "detail",
                    "far_chg", "halo", "hspeck", "shftDE", "speck", "coher", "dirdeg", "strand", a->second.empty() ? "" : "  noise");
    for (const std::string& m : a->mattes) {
        const Image matte = read_matte(m, photo.width(), photo.height(), ro);
        const FidelityStats s = fidelity(photo, render, matte, a->options, second.empty() ? nullptr : &second);
        // The sharpness of the photo's and the render's edges inside the matte (pelt/plate.hpp).
        const PlateOptics pp = measure_plate(photo, &matte), rp = measure_plate(render, &matte);
        if (s.inside_pixels == 0)
            throw InputError(m, "has no pixel inside it once eroded by " + std::to_string(a->options.erode_px) + " px");
        if (a->common.json) {
            rows.push_back(fidelity_row_json(m, s, pp, rp));
        } else {
            print_fidelity_row(m, s, pp, rp);
        }
    }
    if (!a->common.json) {
        const PlateOptics plate = measure_plate(photo);
        std::printf("the photo's grain: %.4f luma, %.4f chroma (sRGB-encoded std over its flattest pixels)\n", plate.grain,
                    plate.chroma_grain);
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
        const PlateOptics plate = measure_plate(photo);
        j["photo_grain"] = plate.grain;
        j["photo_chroma_grain"] = plate.chroma_grain;
        print_json(j);
    }
    return 0;
}

}  // namespace

Runner add_compare_command(CLI::App& app) {
    auto a = std::make_shared<CompareArgs>();
    CLI::App* cmd = app.add_subcommand("compare", "Fidelity of a render to its photo inside and around each fur matte, or "
                                                  "perceptual differences of two pictures (FLIP, SSIM)");
    cmd->add_option("PHOTO", a->photo, "The photo, or the reference picture (any image Pelt reads)")->required();
    cmd->add_option("RENDER", a->render, "The render (pelt-cli render's EXR, its composite, or PNG), or the picture to compare")->required();
    cmd->add_option("--matte", a->mattes, "A fur matte of the photo's size (repeat for one row per layer; needed without --metric)");
    cmd->add_option("--metric", a->metric, "Perceptual difference instead of the fidelity rows: FLIP (LDR, Andersson et al. 2020), SSIM, or both")
        ->check(CLI::IsMember({"flip", "ssim", "all"}));
    cmd->add_option("--second", a->second,
                    "With --matte: the render again with another render seed; adds the Monte Carlo noise (std of the difference / sqrt 2)");
    cmd->add_option("--mask", a->mask, "With --metric: only the pixels where this matte is 0.5 or more");
    cmd->add_option("--map", a->map, "With --metric flip or all: write FLIP's error picture (PNG)");
    cmd->add_option("--ppd", a->ppd, "With --metric: FLIP's pixels per degree of visual angle")
        ->default_val(a->ppd)->check(finite_range(1.0, 1000.0));
    cmd->add_option("--erode", a->options.erode_px, "Inside the fur: the matte eroded by this many pixels")
        ->default_val(a->options.erode_px)->check(finite_range(0, 1000));
    cmd->add_option("--halo", a->options.halo_px, "The shadow halo: this many pixels outside the matte")
        ->default_val(a->options.halo_px)->check(finite_range(1, 10000));
    cmd->add_option("--far", a->options.far_px, "Far from the fur: farther than this many pixels from the matte")
        ->default_val(a->options.far_px)->check(finite_range(0, 100000));
    add_common_options(*cmd, a->common);
    return [a]() -> int { return run_compare(a); };
}

}  // namespace pelt::cli
