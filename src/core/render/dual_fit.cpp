// The dual fit (see dual_fit.hpp).
#include "render/dual_fit.hpp"

#include <xmmintrin.h>
#include <pmmintrin.h>

#include <algorithm>
#include <cmath>

#include "pelt/parallel.hpp"
#include "random.hpp"
#include "render/basics.hpp"
#include "render/fur_maps.hpp"
#include "render/hair_hit.hpp"
#include "render/lighting.hpp"

namespace pelt::rendering {

namespace {

// The fit's probes: about this many camera samples per render (on a grid), the fewest hits of a
// layer its factor is fitted from (fewer: 1), the prior's weight in probes, and the path-traced
// bounces per probe.
constexpr double kDualProbes = 32768.0;
constexpr double kDualMinProbes = 128.0;
constexpr double kDualPrior = 2048.0;
constexpr int kDualPaths = 2;

// The pixels the hairs' control points fall in, in raster order.
std::vector<std::uint32_t> covered_pixels(const Groom& groom, int W, int H) {
    std::vector<std::uint32_t> probes;
    std::vector<std::uint8_t> covered(std::size_t(W) * H, 0);
    for (const HairPoint& p : groom.points) {
        const int x = int(std::floor(p.x)), y = int(std::floor(p.y));
        if (x >= 0 && y >= 0 && x < W && y < H) covered[std::size_t(y) * W + x] = 1;
    }
    for (std::size_t i = 0; i < covered.size(); ++i)
        if (covered[i]) probes.push_back(std::uint32_t(i));
    return probes;
}

// A layer's factor per bin from its probes' sums (dual terms, bounces, weight per bin): their
// ratio, shrunk toward the layer's overall ratio by kDualPrior probes' worth (Marschner's bounces
// are noisy); 1 where the layer has fewer than kDualMinProbes.
std::vector<float> factors(const std::vector<double>& total, std::size_t layers) {
    std::vector<float> scale(layers * kDualBins, 1.0f);
    for (std::size_t l = 0; l < layers; ++l) {
        const double* t = &total[l * kDualBins * 3];
        double sd = 0, sp = 0, sw = 0;
        for (int b = 0; b < kDualBins; ++b) sd += t[b * 3], sp += t[b * 3 + 1], sw += t[b * 3 + 2];
        if (!(sw >= kDualMinProbes && sd > 0)) continue;
        float* k = &scale[l * kDualBins];
        for (int b = 0; b < kDualBins; ++b)
            k[b] = float(std::clamp((t[b * 3 + 1] + kDualPrior * sp / sw) / (t[b * 3] + kDualPrior * sd / sw), 0.2, 5.0));
    }
    return scale;
}

}  // namespace

std::vector<float> fit_dual_scale(const DualFitScene& s, std::uint64_t& probe_rays) {
    const Frame& f = s.frame;
    const RenderOptions& opt = f.opt;
    const Groom& groom = f.groom;
    const LightRig& rig = f.rig;
    const RayScene& rs = s.rs;
    const int W = f.width, H = f.height, spp = opt.samples_per_pixel;
    const P3 V{0, 0, 1};
    // Per layer and bin: the dual terms, the path-traced bounces they stand for, the probes' weight.
    const std::size_t layers = s.tables.size(), cells = layers * kDualBins * 3;
    const std::vector<std::uint32_t> probes = covered_pixels(groom, W, H);
    const std::size_t every = std::max<std::size_t>(1, std::size_t(std::ceil(double(probes.size()) / kDualProbes)));
    const std::size_t count = (probes.size() + every - 1) / every, per_chunk = 256;
    // Small fur gets several samples a pixel, at most half the render's own.
    const int samples = int(std::clamp(kDualProbes / double(std::max<std::size_t>(1, count)), 1.0, std::max(1.0, spp / 2.0)));
    const std::size_t chunks = (count + per_chunk - 1) / per_chunk;
    std::vector<double> sums(chunks * cells, 0.0);
    std::vector<std::uint64_t> chunk_rays(chunks, 0);
    for_each_chunk(chunks, [&](std::size_t chunk) {
        _MM_SET_FLUSH_ZERO_MODE(_MM_FLUSH_ZERO_ON);
        _MM_SET_DENORMALS_ZERO_MODE(_MM_DENORMALS_ZERO_ON);
        check_cancelled(opt.control);
        Lighting dual(rs, groom, rig, opt, s.surface, s.tables, Scattering::Dual, nullptr, nullptr, s.shadows);
        Lighting path(rs, groom, rig, opt, s.surface, s.tables, Scattering::Path);
        std::uint64_t nrays = 0;
        for (std::size_t j = chunk * per_chunk; j < std::min(count, (chunk + 1) * per_chunk); ++j)
            for (int smp = 0; smp < samples; ++smp) {
                const std::uint32_t i = probes[j * every];
                const int x = int(i % std::uint32_t(W)), y = int(i / std::uint32_t(W));
                Rng rng(mix64(opt.seed ^ 0x6475616c666974ull) ^ mix64(std::uint64_t(i) * 16u + std::uint64_t(smp)));
                const float px = float(x) + rng.uniform(), py = float(y) + rng.uniform();
                RTCRayHit rh;
                if (!s.camera.hit(px, py, x, y, rng, nrays, rh)) continue;
                const HairHit hit = hair_hit(rs, groom, rh);
                dual.direct(hit, V, rng.uniform(), rng, nrays);
                const double d = luminance(dual.dual_part() + dual.dual_ambient(hit));  // no factors here: 1
                double p = 0;
                for (int k = 0; k < kDualPaths; ++k) p += luminance(path.bounces(hit, V, rng, nrays, nrays)) / kDualPaths;
                const DualBin b = density_bin(s.density, hit.P.x, hit.P.y);
                double* o = &sums[chunk * cells + (std::min<std::size_t>(hit.layer, layers - 1) * kDualBins + std::size_t(b.lo)) * 3];
                const double wl = 1.0 - b.t, wh = b.t;
                o[0] += wl * d, o[1] += wl * p, o[2] += wl;
                o[3] += wh * d, o[4] += wh * p, o[5] += wh;
            }
        chunk_rays[chunk] = nrays;
    });
    std::vector<double> total(cells, 0.0);
    for (std::size_t c = 0; c < chunks; ++c)
        for (std::size_t i = 0; i < cells; ++i) total[i] += sums[c * cells + i];
    for (std::uint64_t n : chunk_rays) probe_rays += n;
    return factors(total, layers);
}

}  // namespace pelt::rendering
