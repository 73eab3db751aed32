// Groom benchmarks: fill mode over a 12 MP depth map (1 M, 10 M, 40 M hairs) on all cores against
// the same work on one thread, and one painted stroke on that map.
//
//   build/tests/bench/bench_groom
//
// The depth is the bundled cat photo's, estimated at 4000 x 3000 with the default settings.
#include <benchmark/benchmark.h>

#include <opencv2/imgproc.hpp>

#include "pelt/depth.hpp"
#include "pelt/groom.hpp"
#include "pelt/image_io.hpp"
#include "pelt/parallel.hpp"

using namespace pelt;

namespace {

const Image& depth_12mp() {
    static Image depth = [] {
        Image src = read_image(std::string(PELT_EXAMPLES) + "/cat_chelsea.png");
        cv::Mat s(src.height(), src.width(), CV_32FC4, src.data());
        Image big(4000, 3000, 4);
        cv::Mat d(3000, 4000, CV_32FC4, big.data());
        cv::resize(s, d, d.size(), 0, 0, cv::INTER_CUBIC);
        return estimate_depth(big, nullptr).depth;
    }();
    return depth;
}

// Density giving about `millions` M hairs over the 12 MP surface (its 3D area is larger than 12 M
// px^2; the first call measures it).
float density_for(double millions) {
    static double area = [] {
        Surface s(depth_12mp());
        Layer l;
        l.mode = LayerMode::Fill;
        l.defaults.density = 0.01f;
        Groom g;
        grow_fill(g, l, 0, s, {});
        return double(g.size()) / 0.01;
    }();
    return float(millions * 1e6 / area);
}

void fill(benchmark::State& state, int threads) {
    const double millions = double(state.range(0));
    Surface s(depth_12mp());
    Layer l;
    l.mode = LayerMode::Fill;
    l.defaults.density = density_for(millions);
    ThreadLimit limit(threads);
    std::size_t hairs = 0, bytes = 0;
    for (auto _ : state) {
        Groom g;
        grow_fill(g, l, 0, s, {});
        hairs = g.size();
        bytes = g.bytes();
        benchmark::DoNotOptimize(g.points.data());
    }
    state.counters["hairs"] = double(hairs);
    state.counters["hairs_per_s"] = benchmark::Counter(double(hairs), benchmark::Counter::kIsIterationInvariantRate);
    state.counters["bytes_per_hair"] = double(bytes) / double(hairs);
}

void BM_FillAllCores(benchmark::State& state) { fill(state, 0); }
void BM_FillOneThread(benchmark::State& state) { fill(state, 1); }
BENCHMARK(BM_FillAllCores)->Arg(1)->Arg(10)->Arg(40)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_FillOneThread)->Arg(1)->Arg(10)->Unit(benchmark::kMillisecond)->UseRealTime();

// A gently curved 12 MP surface (a low dome: 3D area within 1 % of the picture's), for strokes.
const Image& smooth_12mp() {
    static Image depth = [] {
        Image d(4000, 3000, 1);
        for (int y = 0; y < 3000; ++y)
            for (int x = 0; x < 4000; ++x) {
                const float dx = (x - 2000.0f) / 2500.0f, dy = (y - 1500.0f) / 2500.0f;
                d.at(x, y) = 300.0f * std::max(0.0f, 1.0f - dx * dx - dy * dy);
            }
        return d;
    }();
    return depth;
}

// One stroke 300 px long with a 40 px radius at density 2, on a 12 MP surface: the cat's depth
// (rugged: its 3D area is several times the picture's) or a smooth one.
void stroke(benchmark::State& state, int threads) {
    Surface s(state.range(0) ? smooth_12mp() : depth_12mp());
    Stroke st;
    st.radius = 40.0f;
    st.params.density = 2.0f;
    for (int i = 0; i <= 60; ++i) st.points.push_back({1800.0f + 5.0f * i, 1500.0f + 1.5f * i, 1.0f});
    ThreadLimit limit(threads);
    std::size_t hairs = 0;
    for (auto _ : state) {
        Groom g;
        apply_stroke(g, st, 0, Layer{}, 0, s, {});
        hairs = g.size();
        benchmark::DoNotOptimize(g.points.data());
    }
    state.counters["hairs"] = double(hairs);
}
void BM_StrokeAllCores(benchmark::State& state) { stroke(state, 0); }
void BM_StrokeOneThread(benchmark::State& state) { stroke(state, 1); }
// Argument: 0 the cat's depth, 1 the smooth surface.
BENCHMARK(BM_StrokeAllCores)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_StrokeOneThread)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
