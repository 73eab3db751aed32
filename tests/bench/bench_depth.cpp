// Depth stage benchmarks: pelt's bilateral-grid depth against cv::bilateralFilter, image loading,
// scaling from 1 to 48 megapixels, and peak memory.
//
//   build/tests/bench/bench_depth                       all benchmarks
//   build/tests/bench/bench_depth --memory 12           peak memory of the depth stage at 12 MP
//
// The input is the bundled cat photo resized to the benchmark's size: real photo statistics.
#include <benchmark/benchmark.h>

#include <opencv2/imgproc.hpp>

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>

#include "pelt/bilateral.hpp"
#include "pelt/depth.hpp"
#include "pelt/image_io.hpp"

using namespace pelt;

namespace {

// The example photo resized to w x h (linear RGBA).
const Image& photo_of(int w, int h) {
    static std::map<std::pair<int, int>, Image> cache;
    auto key = std::make_pair(w, h);
    auto it = cache.find(key);
    if (it != cache.end()) return it->second;
    Image src = read_image(std::string(PELT_EXAMPLES) + "/cat_chelsea.png");
    cv::Mat s(src.height(), src.width(), CV_32FC4, src.data());
    Image out(w, h, 4);
    cv::Mat d(h, w, CV_32FC4, out.data());
    cv::resize(s, d, d.size(), 0, 0, cv::INTER_CUBIC);
    return cache.emplace(key, std::move(out)).first->second;
}

// Width and height for a photo of `mp` megapixels in 4:3.
std::pair<int, int> size_for(double mp) {
    const int w = int(std::lround(std::sqrt(mp * 1e6 * 4.0 / 3.0)));
    return {w, int(std::lround(w * 3.0 / 4.0))};
}

Image disk_matte(int w, int h) {
    Image m(w, h, 1);
    const double cx = w / 2.0, cy = h / 2.0, r = 0.45 * h;
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) m.at(x, y) = (x - cx) * (x - cx) + (y - cy) * (y - cy) <= r * r ? 1.0f : 0.0f;
    return m;
}

void BM_Depth(benchmark::State& state) {
    const double mp = double(state.range(0)) / 4.0;
    auto [w, h] = size_for(mp);
    const Image& photo = photo_of(w, h);
    for (auto _ : state) {
        DepthResult r = estimate_depth(photo, nullptr);
        benchmark::DoNotOptimize(r.depth.data());
    }
    state.counters["MP"] = double(w) * h / 1e6;
    state.counters["ns_per_px"] =
        benchmark::Counter(double(w) * h, benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
    state.SetItemsProcessed(state.iterations() * std::int64_t(w) * h);
}
// Argument = megapixels x 4 (1, 3, 12, 24, 48 MP).
BENCHMARK(BM_Depth)->Arg(4)->Arg(12)->Arg(48)->Arg(96)->Arg(192)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_DepthWithMatte(benchmark::State& state) {
    auto [w, h] = size_for(12);
    const Image& photo = photo_of(w, h);
    const Image matte = disk_matte(w, h);
    DepthSettings s;
    s.suppress_highlights = state.range(0) != 0;
    for (auto _ : state) {
        DepthResult r = estimate_depth(photo, &matte, s);
        benchmark::DoNotOptimize(r.depth.data());
    }
    state.counters["MP"] = double(w) * h / 1e6;
}
BENCHMARK(BM_DepthWithMatte)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();

// The bilateral filter alone: grid at 12 MP for several spatial sigmas (cost must not grow).
void BM_BilateralGridSigma(benchmark::State& state) {
    auto [w, h] = size_for(12);
    Image lum = luminance(photo_of(w, h));
    apply_sigmoid(lum, semi_saturation(lum), 0.73f);
    BilateralParams p;
    p.sigma_spatial = float(state.range(0)) * 0.01f * float(w) / 10.0f;
    p.sigma_range = 0.168f;
    for (auto _ : state) {
        Image f = bilateral_grid(lum, nullptr, p);
        benchmark::DoNotOptimize(f.data());
    }
    state.counters["sigma_px"] = p.sigma_spatial;
}
// Argument = sigma in tenths of a percent of width: 0.3 %, 1.2 %, 4.8 %.
BENCHMARK(BM_BilateralGridSigma)->Arg(3)->Arg(12)->Arg(48)->Unit(benchmark::kMillisecond)->UseRealTime();

// The baseline: OpenCV's exact bilateral filter on the same sigmoid-space input, same sigmas.
void BM_CvBilateral(benchmark::State& state) {
    const double mp = double(state.range(0)) / 4.0;
    auto [w, h] = size_for(mp);
    Image lum = luminance(photo_of(w, h));
    apply_sigmoid(lum, semi_saturation(lum), 0.73f);
    cv::Mat src(h, w, CV_32F, lum.data()), dst;
    const double sigma_s = 0.012 * w, sigma_c = 0.168;
    for (auto _ : state) {
        cv::bilateralFilter(src, dst, -1, sigma_c, sigma_s);
        benchmark::DoNotOptimize(dst.data);
    }
    state.counters["MP"] = double(w) * h / 1e6;
}
BENCHMARK(BM_CvBilateral)->Arg(3)->Arg(12)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(1);

// Loading a 12 MP photo: 8-bit PNG and half-float EXR written once at start.
std::string bench_file(const char* ext) {
    static std::map<std::string, std::string> files;
    auto it = files.find(ext);
    if (it != files.end()) return it->second;
    auto [w, h] = size_for(12);
    const std::string path =
        (std::filesystem::temp_directory_path() / ("pelt-bench-12mp" + std::string(ext))).string();
    write_image(path, photo_of(w, h));
    return files.emplace(ext, path).first->second;
}

void BM_LoadPng12MP(benchmark::State& state) {
    const std::string path = bench_file(".png");
    for (auto _ : state) {
        Image img = read_image(path);
        benchmark::DoNotOptimize(img.data());
    }
}
BENCHMARK(BM_LoadPng12MP)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_LoadExr12MP(benchmark::State& state) {
    const std::string path = bench_file(".exr");
    for (auto _ : state) {
        Image img = read_image(path);
        benchmark::DoNotOptimize(img.data());
    }
}
BENCHMARK(BM_LoadExr12MP)->Unit(benchmark::kMillisecond)->UseRealTime();

long read_status_kb(const char* key) {
    std::ifstream f("/proc/self/status");
    std::string line;
    while (std::getline(f, line))
        if (line.rfind(key, 0) == 0) return std::stol(line.substr(std::strlen(key)));
    return -1;
}

// Peak memory of the depth stage beyond the photo: resets the kernel's high-water mark after
// the photo is in memory, runs the stage once, and reads the new high-water mark.
int memory_report(double mp, bool matte) {
    auto [w, h] = size_for(mp);
    const Image& photo = photo_of(w, h);
    Image m = matte ? disk_matte(w, h) : Image();
    const long base = read_status_kb("VmRSS:");
    std::ofstream("/proc/self/clear_refs") << "5";  // reset VmHWM to the current RSS
    DepthResult r = estimate_depth(photo, matte ? &m : nullptr);
    const long peak = read_status_kb("VmHWM:");
    const double px = double(w) * h;
    std::printf("{\"width\": %d, \"height\": %d, \"matte\": %s, \"seconds\": %.4f, \"rss_before_kb\": %ld, "
                "\"peak_kb\": %ld, \"bytes_per_pixel_beyond_inputs\": %.1f}\n",
                w, h, matte ? "true" : "false", r.timings.total, base, peak, (peak - base) * 1024.0 / px);
    return 0;
}

}  // namespace

int main(int argc, char** argv) {
    if (argc >= 3 && std::string(argv[1]) == "--memory") return memory_report(std::atof(argv[2]), argc >= 4);
    benchmark::Initialize(&argc, argv);
    if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
    {
        // Warm up the thread pool and the allocator so the first benchmark is not charged for them.
        auto [w, h] = size_for(1);
        DepthResult r = estimate_depth(photo_of(w, h), nullptr);
        benchmark::DoNotOptimize(r.depth.data());
    }
    benchmark::RunSpecifiedBenchmarks();
    benchmark::Shutdown();
    return 0;
}
