// Render benchmark: 1 megapixel, 1 million hairs, 16 spp, Kajiya-Kay with 8 lights and shadows,
// beside raw Embree primary-ray throughput on the same scene (rtcIntersect1, no shading), with
// single scattering, dual scattering and path-traced bounces side by side in the same run.
//
//   build/tests/bench/bench_render [--spp N] [--hairs MILLIONS] [--light-sampling one|all]
//                                   [--shadow-rays smooth|stochastic] [--model kajiya-kay|marschner|chiang]
//                                   [--scattering single|dual|path|all] [--bounces N]
//
// Prints one JSON object per measurement, then the dual / single and path / single time ratios.
//
//   build/tests/bench/bench_render --document DOC [--spp N] [--raw-spp N] [--no-calibration]
//
// A document's own scene as pelt-cli render makes it (its photo, depth, lights, groom, the colour
// calibration, render_scene), the render timed beside raw Embree's closest-hit camera rays on the
// same hairs (at --raw-spp samples a pixel, default --spp), the render first so that the peak
// resident memory printed after it is the render's. One JSON object.
#include <opencv2/imgproc.hpp>
#include <sys/resource.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "pelt/depth.hpp"
#include "pelt/groom.hpp"
#include "pelt/image_io.hpp"
#include "pelt/lighting.hpp"
#include "pelt/pipeline.hpp"
#include "pelt/render.hpp"

using namespace pelt;

namespace {

double peak_gb() {
    rusage ru{};
    getrusage(RUSAGE_SELF, &ru);
    return double(ru.ru_maxrss) * 1024.0 / 1e9;
}

double since(std::chrono::steady_clock::time_point t) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

int bench_document(const std::string& path, int spp, int raw_spp, bool calibrate) {
    const auto t0 = std::chrono::steady_clock::now();
    Scene scene = load_scene(path);
    LightRig rig = scene_lights(scene);
    Groom groom = grow_scene(scene, {}, &rig);
    const double prepare = since(t0);
    RenderOptions opt = scene_render_options(scene);
    if (spp > 0) opt.samples_per_pixel = spp;
    opt.scratch_groom = &groom;  // as pelt-cli render: traced in place
    CalibrationReport cal;
    const auto t1 = std::chrono::steady_clock::now();
    const RenderResult r = render_scene(scene, groom, rig, opt, calibrate, nullptr, &cal);
    const double total = since(t1);
    const double render_peak = peak_gb();
    RenderOptions ro = opt;
    ro.samples_per_pixel = raw_spp > 0 ? raw_spp : opt.samples_per_pixel;
    const RayBenchmark raw = trace_primary_only(scene.depth.depth, groom, ro);
    const double raw_rate = double(raw.rays) / raw.seconds, rate = double(r.primary_rays + r.shadow_rays) / r.seconds;
    std::printf("{\"document\": \"%s\", \"width\": %d, \"height\": %d, \"hairs\": %zu, \"segments\": %zu, \"spp\": %d,\n"
                " \"load_depth_lights_groom_seconds\": %.1f, \"calibration_passes\": %d, \"calibration_pixel_step\": %d,\n"
                " \"calibration_seconds\": %.1f, \"render_seconds\": %.1f, \"primary_rays\": %llu, \"shadow_rays\": %llu,\n"
                " \"render_rays_per_second\": %.0f, \"raw_spp\": %d, \"raw_primary_rays\": %llu, \"raw_seconds\": %.1f,\n"
                " \"raw_rays_per_second\": %.0f, \"ratio\": %.3f, \"groom_bytes_per_hair\": %.1f, \"render_bytes_per_hair\": %.1f,\n"
                " \"peak_resident_gb_through_render\": %.2f, \"peak_resident_gb\": %.2f}\n",
                path.c_str(), scene.photo.width(), scene.photo.height(), groom.size(), groom.segment_count(), opt.samples_per_pixel,
                prepare, cal.passes, cal.pixel_step, total - r.seconds, r.seconds, (unsigned long long)r.primary_rays,
                (unsigned long long)r.shadow_rays, rate, ro.samples_per_pixel, (unsigned long long)raw.rays, raw.seconds, raw_rate,
                rate / raw_rate, double(groom.bytes()) / double(groom.size()), double(r.embree_bytes) / double(groom.size()), render_peak,
                peak_gb());
    return 0;
}

}  // namespace

int main(int argc, char** argv) {
    std::string document;
    int raw_spp = 0;
    bool calibrate = true;
    for (int i = 1; i < argc; ++i) {
        if (std::string(argv[i]) == "--no-calibration") calibrate = false;
        if (i + 1 >= argc) continue;
        if (std::string(argv[i]) == "--document") document = argv[i + 1];
        if (std::string(argv[i]) == "--raw-spp") raw_spp = std::atoi(argv[i + 1]);
    }
    int spp = 16;
    double millions = 1.0;
    std::string light_sampling = "default", shadow_rays = "default", model = "kajiya-kay", scattering = "all";
    int bounces = 8;
    for (int i = 1; i + 1 < argc; ++i) {
        if (std::string(argv[i]) == "--light-sampling") light_sampling = argv[i + 1];
        if (std::string(argv[i]) == "--shadow-rays") shadow_rays = argv[i + 1];
        if (std::string(argv[i]) == "--spp") spp = std::atoi(argv[i + 1]);
        if (std::string(argv[i]) == "--hairs") millions = std::atof(argv[i + 1]);
        if (std::string(argv[i]) == "--model") model = argv[i + 1];
        if (std::string(argv[i]) == "--scattering") scattering = argv[i + 1];
        if (std::string(argv[i]) == "--bounces") bounces = std::atoi(argv[i + 1]);
    }
    if (!document.empty()) {
        try {
            return bench_document(document, spp, raw_spp, calibrate);
        } catch (const std::exception& e) {
            std::fprintf(stderr, "bench_render: %s\n", e.what());
            return 1;
        }
    }
    // The cat at 1 MP (1155 x 866).
    Image src = read_image(std::string(PELT_EXAMPLES) + "/cat_chelsea.png");
    cv::Mat s(src.height(), src.width(), CV_32FC4, src.data());
    Image photo(1155, 866, 4);
    cv::Mat d(866, 1155, CV_32FC4, photo.data());
    cv::resize(s, d, d.size(), 0, 0, cv::INTER_CUBIC);
    DepthSettings ds;
    ds.multiplier = 0.15f;  // a gentle relief, as an artist would set for a face
    const Image depth = estimate_depth(photo, nullptr, ds).depth;
    Surface surface(depth);
    Layer l;
    l.mode = LayerMode::Fill;
    l.defaults.density = 0.01f;
    Groom probe;
    grow_fill(probe, l, 0, surface, {});
    l.defaults.density = float(0.01 * millions * 1e6 / double(probe.size()));
    l.defaults.length = 10.0f;
    Groom groom;
    grow_fill(groom, l, 0, surface, {});

    AutoLightOptions lo;
    lo.count = 8;
    const LightRig rig = estimate_lights(photo, nullptr, lo);

    RenderOptions opt;
    opt.samples_per_pixel = spp;
    opt.layer_models = {shading_model_from_name(model)};
    opt.bounces = bounces;
    if (light_sampling != "default") opt.all_lights = light_sampling == "all";
    if (shadow_rays != "default") opt.stochastic_shadows = shadow_rays == "stochastic";
    const RayBenchmark raw = trace_primary_only(depth, groom, opt);
    const double raw_rate = double(raw.rays) / raw.seconds;
    std::vector<Scattering> modes;
    if (scattering == "all") modes = {Scattering::Single, Scattering::Dual, Scattering::Path};
    else modes = {scattering_from_name(scattering)};
    double seconds[3] = {0, 0, 0};
    for (Scattering m : modes) {
        opt.scattering = m;
        const RenderResult r = render(photo, depth, groom, rig, opt);
        seconds[int(m)] = r.seconds;
        const double rate = double(r.primary_rays + r.shadow_rays) / r.seconds;
        std::printf("{\"scattering\": \"%s\", \"model\": \"%s\", \"light_sampling\": \"%s\", \"shadow_rays\": \"%s\",\n \"width\": %d, \"height\": %d, \"hairs\": %zu, \"segments\": %zu, \"spp\": %d, \"lights\": %zu,\n"
                    " \"raw_primary_rays\": %llu, \"raw_seconds\": %.3f, \"raw_rays_per_second\": %.0f,\n"
                    " \"render_seconds\": %.3f, \"primary_rays\": %llu, \"shadow_rays\": %llu, \"render_rays_per_second\": %.0f,\n"
                    " \"ratio\": %.3f, \"render_bytes_per_hair\": %.1f, \"groom_bytes_per_hair\": %.1f, \"dual_probe_rays\": %llu}\n",
                    to_string(m), model.c_str(), opt.all_lights ? "all" : "one", opt.stochastic_shadows ? "stochastic" : "smooth",
                    photo.width(), photo.height(), groom.size(), groom.segment_count(), spp, rig.lights.size(),
                    (unsigned long long)raw.rays, raw.seconds, raw_rate, r.seconds, (unsigned long long)r.primary_rays,
                    (unsigned long long)r.shadow_rays, rate, rate / raw_rate, double(r.embree_bytes) / double(groom.size()),
                    double(groom.bytes()) / double(groom.size()), (unsigned long long)r.probe_rays);
    }
    if (seconds[0] > 0 && seconds[1] > 0)
        std::printf("{\"dual_over_single\": %.3f%s}\n", seconds[1] / seconds[0],
                    seconds[2] > 0 ? (", \"path_over_single\": " + std::to_string(seconds[2] / seconds[0])).c_str() : "");
    return 0;
}
