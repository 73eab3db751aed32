// pelt-cli orientation: the fur's orientation field read from the photo (pelt/orientation.hpp),
// for looking at and for scripts: depth's neighbour.
#include <cmath>
#include <cstdio>
#include <memory>

#include "cli_common.hpp"
#include "commands.hpp"
#include "pelt/atomic_file.hpp"
#include "pelt/document.hpp"
#include "pelt/error.hpp"
#include "pelt/fidelity.hpp"
#include "pelt/image_io.hpp"
#include "pelt/orientation.hpp"
#include "pelt/parallel.hpp"

namespace pelt::cli {

namespace {
struct OrientationArgs {
    std::string image, output, matte, picture;
    OrientationOptions options;
    CommonOptions common;
};

}  // namespace

Runner add_orientation_command(CLI::App& app) {
    auto a = std::make_shared<OrientationArgs>();
    CLI::App* cmd = app.add_subcommand("orientation", "Estimate the fur's orientation field from a photo: which way its strands run, "
                                                      "root to tip, and how sure (structure tensor, docs/fidelity.md)");
    cmd->add_option("IMAGE", a->image, "Input photo (PNG, JPEG, TIFF, EXR, HDR, PFM, ...)")->required();
    cmd->add_option("-o,--output", a->output,
                    "Output field: an EXR with float channels direction.X, direction.Y (a unit vector, x right, y down) and "
                    "coherence.Y (0 to 1)")
        ->required();
    cmd->add_option("--matte", a->matte, "Where the fur is (greyscale, the photo's size): the field only there, its edge turns the "
                                         "direction outward");
    cmd->add_option("--picture", a->picture, "Also write the field as a picture (PNG): hue the direction, brightness the coherence");
    OrientationOptions& o = a->options;
    cmd->add_option("--window-sigma", o.window_sigma,
                    "The tensor's window, px (the strands' scale; 0: 0.5 % of the shorter side, at least 2.5 px)")
        ->default_val(o.window_sigma)->check(finite_range(0.0, 200.0));
    cmd->add_option("--gradient-sigma", o.gradient_sigma, "The luma smoothed by this before its gradients, px (0: none)")
        ->default_val(o.gradient_sigma)->check(finite_range(0.0, 50.0));
    add_common_options(*cmd, a->common);
    return [a]() -> int {
        require_extension(a->output, {".exr"}, "--output", "an EXR field");
        if (!a->picture.empty()) require_extension(a->picture, {".png"}, "--picture", "a PNG picture");
        check_outputs({a->image, a->matte}, {{a->output, "--output"}, {a->picture, "--picture"}});
        ThreadLimit limit(a->common.threads);
        ReadOptions ro;
        ro.max_pixels = std::uint64_t(a->common.max_megapixels * 1e6);
        const double t0 = now_seconds();
        const Image photo = read_image(a->image, ro);
        Image matte;
        if (!a->matte.empty()) matte = read_matte(a->matte, photo.width(), photo.height(), ro);
        const OrientationField f = estimate_orientation(photo, matte.empty() ? nullptr : &matte, a->options);
        OutputFiles files;
        files.set_tag(image_set_tag(f.direction));
        write_exr(files.add(a->output), {{"coherence.Y", &f.coherence, 0, SampleType::Float},
                                         {"direction.X", &f.direction, 0, SampleType::Float},
                                         {"direction.Y", &f.direction, 1, SampleType::Float}});
        if (!a->picture.empty()) write_png(files.add(a->picture), orientation_picture(f));
        files.publish();
        // The field's summary: mean coherence, and the coherence-weighted mean direction.
        double c = 0, sx = 0, sy = 0;
        std::size_t n = 0;
        for (int y = 0; y < photo.height(); ++y)
            for (int x = 0; x < photo.width(); ++x) {
                if (!matte.empty() && matte.at(x, y) < 0.5f) continue;
                const double k = f.coherence.at(x, y);
                c += k;
                sx += k * f.direction.at(x, y, 0);
                sy += k * f.direction.at(x, y, 1);
                ++n;
            }
        const double mean = n ? c / double(n) : 0.0;
        const double angle = std::atan2(sy, sx) * 180.0 / 3.14159265358979323846;
        // The strands' visible length and the hair length pelt-cli new gives a layer for it.
        const StrandScale scale = estimate_strand_scale(photo, matte.empty() ? nullptr : &matte);
        const float hair = strand_hair_length(scale.dash_px, photo.width(), photo.height());
        if (a->common.json) {
            print_json({{"command", "orientation"}, {"image", a->image}, {"output", a->output}, {"width", photo.width()},
                        {"height", photo.height()}, {"pixels", n}, {"mean_coherence", mean}, {"mean_direction_deg", angle},
                        {"strand_px", scale.strand_px}, {"dash_px", scale.dash_px}, {"hair_length", hair},
                        {"width_px", scale.width_px},
                        {"seconds", now_seconds() - t0}});
        } else {
            std::printf("orientation: %dx%d, %zu px, mean coherence %.3f, mean direction %.0f deg (0 right, 90 down), strands %.1f px long "
                        "(hair length %.1f px) -> %s\n",
                        photo.width(), photo.height(), n, mean, angle, scale.dash_px, hair, a->output.c_str());
        }
        return 0;
    };
}

}  // namespace pelt::cli
