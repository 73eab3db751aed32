// The final render with Embree 3: the driver that puts the renderer's parts (src/core/render/)
// together. See pelt/render.hpp, and docs/architecture.md for the order of a frame and a sample.
//
// Camera: the photo's own viewpoint, an orthographic view along -z: a ray for image point (x, y)
// starts above everything at (x, y, z_top) and travels along (0, 0, -1), so a hair root at pixel
// (x, y) appears exactly at (x, y). Because the depth surface is a height field seen straight on,
// a ray meets it at z = height(x, y): a hair hit below that height is behind the skin, and so is
// every later hit; primary rays need only the hair geometry.
#include "pelt/render.hpp"

#include <embree3/rtcore.h>
#include <xmmintrin.h>
#include <pmmintrin.h>

#include <algorithm>
#include <numeric>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <memory>

#include "pelt/error.hpp"
#include "pelt/shading.hpp"
#include "random.hpp"
#include "render/basics.hpp"
#include "render/fibre_shadows.hpp"
#include "render/fur_maps.hpp"
#include "render/hair_bsdf.hpp"
#include "render/hair_hit.hpp"
#include "render/lighting.hpp"
#include "render/photo_shadow.hpp"
#include "render/ray_scene.hpp"
#include "render/sampling.hpp"
#include "render/shadow_walks.hpp"

namespace pelt {

using namespace rendering;

ShadingModel shading_model_from_name(const std::string& name) {
    if (name == "kajiya-kay") return ShadingModel::KajiyaKay;
    if (name == "marschner") return ShadingModel::Marschner;
    if (name == "chiang") return ShadingModel::Chiang;
    throw UsageError("unknown shading model '" + name + "' (kajiya-kay, marschner or chiang)");
}

namespace {

// The pixels a worker renders at a time: big enough that the ring of pixels a splatting tile
// samples around itself costs few rays (about 6 %), small enough to share the work out.
constexpr int kTile = 32;
// The dual fit's probes: about this many camera samples per render (on a grid), and the fewest
// hits of a layer its factor is fitted from (fewer: 1).
constexpr double kDualProbes = 32768.0;
constexpr double kDualMinProbes = 128.0;
constexpr double kDualPrior = 2048.0;
constexpr int kDualPaths = 2;  // path-traced bounces per probe

}  // namespace

// What a camera sample found (render's camera_hit): the segment, where along it and across.
struct CameraHit {
    unsigned prim = 0;
    float u = 0, v = 0;
    bool seen = false;
};

// What RenderReuse keeps: the scene built from a groom and depth at a minimum width, and the fur's
// density from the radii as grown.
struct RenderReuse::State {
    const Groom* groom = nullptr;
    const Image* depth = nullptr;
    const HairPoint* data = nullptr;  // the points' buffer, which Embree reads
    std::size_t points = 0, hairs = 0;
    float min_width = 0;
    bool lent = false;
    std::unique_ptr<RayScene> scene;
    Image density;
    std::unique_ptr<FibreShadows> shadows;  // of the last render's lights
    Image photo_shadow;                     // the last whole render's, and what it was made for
    std::vector<float> photo_shadow_key;
    std::uint64_t photo_shadow_receivers = 0;  // image_hash of the receivers it was made for
    // The last whole render's camera hits per lattice pixel and sample, and what they were traced
    // for (samples, seed, lattice, holdouts): the calibration's passes trace the same rays.
    std::vector<CameraHit> camera_hits;
    std::vector<std::uint64_t> camera_key;
    bool matches(const Groom& g, const Image& d, const RenderOptions& opt) const {
        return groom == &g && depth == &d && data == g.points.data() && points == g.points.size() && hairs == g.size() &&
               min_width == opt.min_width &&
               lent == (opt.scratch_groom == &g);
    }
};
RenderReuse::RenderReuse() = default;
RenderReuse::~RenderReuse() = default;
void RenderReuse::clear() { state_.reset(); }
bool RenderReuse::holds(const Groom& groom) const noexcept { return state_ && state_->groom == &groom; }

RenderResult render(const Image& photo, const Image& depth, const Groom& groom, const LightRig& rig, const RenderOptions& opt) {
    if (photo.channels() != 4 || depth.channels() != 1 || !photo.same_size(depth) || photo.empty())
        throw UsageError("render: the photo (RGBA) and the depth (1 channel) must have the same size");
    if (opt.samples_per_pixel < 1 || opt.samples_per_pixel > kMaxSamplesPerPixel) throw UsageError("render: samples per pixel must be in [1, 4096]");
    const auto t0 = std::chrono::steady_clock::now();
    const int W = photo.width(), H = photo.height();
    const PixelRegion asked = opt.region.empty() ? PixelRegion{0, 0, W, H} : opt.region;
    if (asked.x < 0 || asked.y < 0 || asked.width > W - asked.x || asked.height > H - asked.y)
        throw UsageError("render: the region " + std::to_string(asked.width) + "x" + std::to_string(asked.height) + "+" +
                         std::to_string(asked.x) + "+" + std::to_string(asked.y) + " does not lie inside the " + std::to_string(W) +
                         "x" + std::to_string(H) + " picture");
    if (opt.bounces < 0 || opt.bounces > 1024) throw UsageError("render: bounces must be in [0, 1024]");
    if (opt.pixel_step < 1) throw UsageError("render: the pixel step must be >= 1");
    const int step = opt.pixel_step;
    // Matching the plate blurs the fur: the pixels its kernel reaches around the region are
    // rendered too, then dropped.
    const bool plate = opt.match_plate && step == 1;
    const int margin = plate ? plate_margin(opt.plate) : 0;
    const PixelRegion region = margin == 0 ? asked : [&] {
        const int x0 = std::max(0, asked.x - margin), y0 = std::max(0, asked.y - margin);
        return PixelRegion{x0, y0, std::min(W, asked.x + asked.width + margin) - x0, std::min(H, asked.y + asked.height + margin) - y0};
    }();
    // A scene kept from an earlier render of this groom (RenderOptions::reuse), or none: another
    // groom's is dropped first (its lent radii put back) before anything reads this one's.
    RenderReuse::State* kept = opt.reuse ? opt.reuse->state_.get() : nullptr;
    if (kept && !kept->matches(groom, depth, opt)) {
        opt.reuse->clear();
        kept = nullptr;
    }
    // What reads the hairs' radii as grown comes before a new scene, which may widen them in place
    // (RenderOptions::scratch_groom); with a kept one, its radii as grown are read.
    const Undercoat under = make_undercoat(groom, W, H, opt.layer_undercoat, kept ? kept->scene.get() : nullptr);
    const bool dual_fit = opt.scattering == Scattering::Dual && opt.shadows && opt.fit_dual && !groom.points.empty();
    const bool wants_density = dual_fit || !opt.dual_scale.empty();
    Image own_density;
    std::unique_ptr<RayScene> own;
    if (!kept) {
        // The density reads the radii as grown: before the scene widens them.
        if (wants_density) own_density = fur_density(groom, W, H, nullptr);
        own = std::make_unique<RayScene>(depth, groom, opt, opt.scratch_groom == &groom ? opt.scratch_groom : nullptr);
        if (opt.reuse) {
            auto st = std::make_unique<RenderReuse::State>();
            st->groom = &groom;
            st->depth = &depth;
            st->data = groom.points.data();
            st->points = groom.points.size();
            st->hairs = groom.size();
            st->min_width = opt.min_width;
            st->lent = opt.scratch_groom == &groom;
            st->scene = std::move(own);
            st->density = std::move(own_density);
            opt.reuse->state_ = std::move(st);  // empty before: cleared above, or never built
            ++opt.reuse->builds_;
            kept = opt.reuse->state_.get();
        }
    } else if (wants_density && kept->density.empty()) {
        kept->density = fur_density(groom, W, H, kept->scene.get());  // first wanted now: from the kept radii as grown
    }
    RayScene& rs = kept ? *kept->scene : *own;
    const Image none;
    const Image& density = !wants_density ? none : kept ? kept->density : own_density;
    // Single scattering stands in for the light scattered through fur by letting hairs pass some of
    // it; dual and path compute that light, so their shadow rays see the hairs' own opacity.
    rs.shadow_opacity = opt.scattering == Scattering::Single ? std::clamp(opt.shadow_opacity, 0.0f, 1.0f) : 1.0f;
    const Surface surface(depth);
    std::vector<std::shared_ptr<const FibreTable>> tables;
    if (opt.scattering != Scattering::Single) {
        std::size_t layers = std::max<std::size_t>(1, opt.layer_models.size());
        for (std::uint16_t l : groom.layer) layers = std::max<std::size_t>(layers, std::size_t(l) + 1);
        for (std::size_t l = 0; l < layers; ++l) {
            tables.push_back(fibre_table(layer_model(opt, l), layer_shading(opt, l)));
        }
    }

    RenderResult res;
    res.fur = Image(W, H, 4, 0.0f);
    res.shadow = Image(W, H, 1, 1.0f);
    res.composite = Image(W, H, 4, 0.0f);

    const std::vector<Light>& lights = rig.lights;
    // The holdout in front of a segment's layer, if any.
    bool any_holdout = false;
    for (const Image* ho : opt.layer_holdout) {
        if (ho && !ho->empty() && (ho->width() != W || ho->height() != H || ho->channels() != 1))
            throw UsageError("render: a layer's holdout must be one channel of the photo's size");
        any_holdout = any_holdout || (ho && !ho->empty());
    }
    auto holdout_of = [&](unsigned seg) -> const Image* {
        if (!any_holdout) return nullptr;
        const std::uint16_t l = groom.layer[rs.seg_hair[seg]];
        const Image* ho = l < opt.layer_holdout.size() ? opt.layer_holdout[l] : nullptr;
        return ho && !ho->empty() ? ho : nullptr;
    };
    const int spp = opt.samples_per_pixel;
    const int strata = std::max(1, int(std::floor(std::sqrt(double(spp)))));
    // Adaptive sampling in the shared-sample (splatting) render only: the calibration's lattice
    // and the per-sample shadows keep spp.
    const bool pow2_grid = (strata & (strata - 1)) == 0;  // progressive_cell's grids
    const SampleBudget budget(spp, opt.share_samples && opt.pixel_step == 1 ? opt.noise_threshold : 0.0f,
                              pow2_grid && strata * strata == spp);
    // A multiplier coprime with spp: s -> s * light_perm mod spp permutes the light strata, so they
    // do not line up with the rows of the pixel strata.
    std::uint64_t light_perm = std::uint64_t(std::max(1, int(0.618 * spp))) | 1u;
    while (std::gcd(light_perm, std::uint64_t(spp)) != 1) light_perm += 2;
    const int tiles_x = (W + kTile - 1) / kTile, tiles_y = (H + kTile - 1) / kTile;
    const std::size_t tiles = std::size_t(tiles_x) * tiles_y;
    std::vector<std::uint64_t> tile_primary(tiles, 0), tile_shadow(tiles, 0), tile_samples(tiles, 0);
    std::atomic<std::size_t> done{0};
    const P3 V{0, 0, 1};
    const P3 down{0, 0, -1};

    // The hair a camera ray through (px, py) (a sample of output pixel x, y) stops at, by
    // stochastic transparency: a hair is opaque with probability equal to its opacity, else the
    // ray passes it. The expected colour and coverage are those of compositing every layer, and
    // every trace is a plain closest hit. False when the ray reaches the skin.
    auto camera_hit = [&](float px, float py, int x, int y, Rng& rng, std::uint64_t& nprimary, RTCRayHit& rh) {
        const float ground = surface.height_at(px, py);
        float tnear = 0.0f;
        for (int layer = 0; layer < opt.max_layers; ++layer) {
            rh = down_ray(px, py, rs.top(), tnear, rs.top() - ground + 0.05f);  // not below the skin
            RTCIntersectContext ctx;
            rtcInitIntersectContext(&ctx);
            ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;  // parallel rays of a tile
            rtcIntersect1(rs.scene(), &ctx, &rh);
            ++nprimary;
            if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return false;
            tnear = rh.ray.tfar + 1e-3f;
            float alpha = rs.opacity_at(rh.hit.primID, rh.hit.u);
            // Per output pixel, as the receivers: a pixel the holdout covers is the photo (its own
            // soft edge blends), not fur a filter sample brought in from beside it.
            if (const Image* ho = holdout_of(rh.hit.primID)) alpha *= 1.0f - std::clamp(ho->at(x, y), 0.0f, 1.0f);
            if (alpha < 1.0f && rng.uniform() >= alpha) continue;  // passes this hair
            return true;
        }
        return false;
    };

    // Per-fibre light visibility (FibreShadows) for the camera's hits: dual and single scattering
    // with smooth shadows. Kept with a reused scene while the lights' directions stay (the
    // calibration's passes).
    const FibreShadows* fibre_shadows = nullptr;
    std::unique_ptr<FibreShadows> own_shadows;
    if (opt.fibre_shadows && opt.shadows && !lights.empty() && !groom.points.empty() && opt.scattering != Scattering::Path &&
        !(opt.scattering == Scattering::Single && opt.stochastic_shadows)) {
        const bool counting = opt.scattering != Scattering::Single;
        if (kept && kept->shadows && kept->shadows->matches(lights, counting, rs.shadow_opacity)) {
            fibre_shadows = kept->shadows.get();
        } else {
            check_cancelled(opt.control);
            own_shadows = std::make_unique<FibreShadows>(rs, lights, counting);
            fibre_shadows = own_shadows.get();
            if (kept) kept->shadows = std::move(own_shadows);
        }
    }

    const std::uint64_t traced_before = fibre_shadows ? fibre_shadows->traced() : 0;  // walks of earlier renders

    // Dual: each layer's multiple-scattering factor, fitted to the path-traced reference as a
    // function of the fur's density (docs/shading.md). At about kDualProbes camera samples over the
    // pixels the hairs pass over (every k-th in raster order, or several samples each when there
    // are few), the dual terms before the factor (the lights' and the ambient's) and kDualPaths
    // path-traced bounces (render.bounces, black skin) from the same first hit are summed per
    // layer and density bin (fur_density, tent weights); a bin's factor is their ratio of
    // luminance (the single scattering both share is left out), shrunk toward the layer's overall
    // ratio by kDualPrior probes' worth (Marschner's bounces are noisy). A layer with fewer than
    // kDualMinProbes hits keeps 1. Deterministic: the probes and their random numbers are fixed,
    // the sums are in chunk order.
    if (!opt.dual_scale.empty()) {
        if (opt.dual_scale.size() % kDualBins != 0)
            throw UsageError("render: dual_scale must have " + std::to_string(kDualBins) + " entries per layer");
        for (float k : opt.dual_scale)
            if (!(std::isfinite(k) && k > 0.0f)) throw UsageError("render: dual_scale entries must be finite and > 0");
    }
    res.dual_scale = opt.dual_scale;
    if (dual_fit && opt.dual_scale.empty()) {
        // Per layer and bin: the dual terms, the path-traced bounces they stand for, the probes' weight.
        const std::size_t layers = tables.size(), cells = layers * kDualBins * 3;
        std::vector<std::uint32_t> probes;
        {
            std::vector<std::uint8_t> covered(std::size_t(W) * H, 0);
            for (const HairPoint& p : groom.points) {
                const int x = int(std::floor(p.x)), y = int(std::floor(p.y));
                if (x >= 0 && y >= 0 && x < W && y < H) covered[std::size_t(y) * W + x] = 1;
            }
            for (std::size_t i = 0; i < covered.size(); ++i)
                if (covered[i]) probes.push_back(std::uint32_t(i));
        }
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
            Lighting dual(rs, groom, rig, opt, surface, tables, Scattering::Dual, nullptr, nullptr, fibre_shadows);
            Lighting path(rs, groom, rig, opt, surface, tables, Scattering::Path);
            std::uint64_t nrays = 0;
            for (std::size_t j = chunk * per_chunk; j < std::min(count, (chunk + 1) * per_chunk); ++j)
                for (int smp = 0; smp < samples; ++smp) {
                    const std::uint32_t i = probes[j * every];
                    const int x = int(i % std::uint32_t(W)), y = int(i / std::uint32_t(W));
                    Rng rng(mix64(opt.seed ^ 0x6475616c666974ull) ^ mix64(std::uint64_t(i) * 16u + std::uint64_t(smp)));
                    const float px = float(x) + rng.uniform(), py = float(y) + rng.uniform();
                    RTCRayHit rh;
                    if (!camera_hit(px, py, x, y, rng, nrays, rh)) continue;
                    const HairHit hit = hair_hit(rs, groom, rh);
                    dual.direct(hit, V, rng.uniform(), rng, nrays);
                    const double d = luminance(dual.dual_part() + dual.dual_ambient(hit));  // no factors here: 1
                    double p = 0;
                    for (int k = 0; k < kDualPaths; ++k) p += luminance(path.bounces(hit, V, rng, nrays, nrays)) / kDualPaths;
                    const DualBin b = density_bin(density, hit.P.x, hit.P.y);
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
        for (std::uint64_t n : chunk_rays) res.probe_rays += n;
        res.dual_scale.assign(layers * kDualBins, 1.0f);
        for (std::size_t l = 0; l < layers; ++l) {
            const double* t = &total[l * kDualBins * 3];
            double sd = 0, sp = 0, sw = 0;
            for (int b = 0; b < kDualBins; ++b) sd += t[b * 3], sp += t[b * 3 + 1], sw += t[b * 3 + 2];
            if (!(sw >= kDualMinProbes && sd > 0)) continue;
            float* k = &res.dual_scale[l * kDualBins];
            for (int b = 0; b < kDualBins; ++b)
                k[b] = float(std::clamp((t[b * 3 + 1] + kDualPrior * sp / sw) / (t[b * 3] + kDualPrior * sd / sw), 0.2, 5.0));
        }
    }

    // With per-fibre shadows, the light each fibre sends toward the camera is shaded once, at
    // the same three points of each segment, and every camera hit interpolates it along the fibre
    // (Cook, Carpenter and Catmull, "The Reyes image rendering architecture", SIGGRAPH 1987:
    // shading at the vertices of the geometry, the samples only finding what they see). The
    // camera is orthographic, so a fibre point's light toward it does not depend on the sample.
    // Kajiya-Kay fibres only: their light does not depend on where across the ribbon a sample
    // lands. Marschner's and Chiang's azimuthal lobes do (a narrow transmission peak at the
    // centre), so their samples are shaded where they land, with the shadows looked up.
    // Every render with per-fibre shadows, the calibration's passes too: they solve the colours
    // for the fur as the render shades it. A segment is shaded when a camera sample first finds
    // it (most of a dense pelt's segments lie under others and are never seen): its three points'
    // light is a pure function of the segment, so whichever thread shades it writes the same
    // values, and a thread that finds another one shading it shades its own copy instead of
    // waiting.
    const bool shade_fibres = fibre_shadows != nullptr;
    std::vector<float> radiance;
    std::vector<std::atomic<std::uint8_t>> shaded;  // per segment: 0 not yet, 1 being shaded, 2 done
    if (shade_fibres) {
        radiance.assign(rs.index.size() * 9, 0.0f);
        shaded = std::vector<std::atomic<std::uint8_t>>(rs.index.size());
    }
    auto shade_segment = [&](Lighting& lighting, unsigned seg, float* out) {
        Rng rng(0);  // unused: every shadow is looked up
        std::uint64_t none = 0;
        for (int k = 0; k < 3; ++k) {
            const HairHit hit = hair_point(rs, groom, seg, 0.5f * float(k), 0.0f);
            Rgb c = lighting.direct(hit, V, 0.5f, rng, none);
            c = c + (opt.scattering == Scattering::Dual ? lighting.dual_ambient(hit) : hit.colour * rig.ambient);
            out[3 * k] = c.r, out[3 * k + 1] = c.g, out[3 * k + 2] = c.b;
        }
    };
    // The fur's shadow on the photo, per pixel (photo_shadow), with per-fibre shadows; else traced
    // per sample below.
    Image own_photo_shadow;
    const Image* photo_shadows = nullptr;
    if (fibre_shadows && opt.shadow_on_photo) {
        // Kept with a reused scene for the same light directions, relative brightness, receivers
        // (the calibration's passes scale every light alike).
        // Each light's and the ambient's share of their summed luminance, rounded to 2^-20, from
        // the unscaled rig where the caller has one (RenderOptions::share_rig): the calibration's
        // passes scale every light alike, but a float product rounds per component, and the
        // shares of the scaled lights could flip a rounding step (the map was then made again, up
        // to three times on the dog cushion).
        const bool same = opt.share_rig && opt.share_rig->lights.size() == lights.size() &&
                          std::equal(lights.begin(), lights.end(), opt.share_rig->lights.begin(),
                                     [](const Light& a, const Light& b) { return a.direction == b.direction; });
        const LightRig& by = same ? *opt.share_rig : rig;
        // A light the artist added did not light the photo: the fur casts no shadow of it there.
        double norm = luminance(by.ambient);
        for (const Light& l : by.lights) norm += l.added ? 0.0 : luminance(l.colour);
        auto rounded = [&](float v) { return norm > 0 ? float(std::round(double(v) / norm * 1048576.0) / 1048576.0) : 0.0f; };
        std::vector<float> share;
        for (const Light& l : by.lights) share.push_back(l.added ? 0.0f : rounded(luminance(l.colour)));
        const float ambient_share = rounded(luminance(by.ambient));
        std::vector<float> key{float(opt.scattering), ambient_share};
        for (std::size_t i = 0; i < lights.size(); ++i)
            key.insert(key.end(), {lights[i].direction.x, lights[i].direction.y, lights[i].direction.z, share[i]});
        const bool whole = region.x == 0 && region.y == 0 && region.width == W && region.height == H;
        std::uint64_t receivers = opt.shadow_receivers ? image_hash(*opt.shadow_receivers, 0x7068736875ull) : 0;
        if (opt.shadow_outline) receivers = image_hash(*opt.shadow_outline, receivers ^ 0x6f75746c696e65ull);
        if (kept && whole && kept->photo_shadow_key == key && kept->photo_shadow_receivers == receivers && !kept->photo_shadow.empty()) {
            photo_shadows = &kept->photo_shadow;
        } else {
            own_photo_shadow = photo_shadow(rs, surface, lights, share, ambient_share, opt.shadow_receivers, opt.shadow_outline, region,
                                            opt.scattering != Scattering::Single, opt.control);
            photo_shadows = &own_photo_shadow;
            if (kept && whole) {
                kept->photo_shadow = std::move(own_photo_shadow);
                kept->photo_shadow_key = key;
                kept->photo_shadow_receivers = receivers;
                photo_shadows = &kept->photo_shadow;
            }
        }
    }
    // With per-fibre shadows nothing after a sample's camera ray draws on its random numbers, so
    // the calibration's passes, which trace the same rays (same seed, samples and lattice), keep
    // their hits with the scene: the first pass traces them, the later ones look them up.
    const int lattice_w = (W - 1) / step + 1, lattice_h = (H - 1) / step + 1;
    std::vector<CameraHit>* hits_out = nullptr;
    const std::vector<CameraHit>* hits_in = nullptr;
    std::vector<std::uint64_t> camera_key;
    const bool whole_picture = region.x == 0 && region.y == 0 && region.width == W && region.height == H;
    // Splatting: each sample is stratified over its own pixel and shared, by the tent filter's
    // weights, with the neighbours the tent reaches (up to four), instead of each pixel drawing
    // its own samples through its tent: the same filter, about 2.25 times the samples behind
    // every pixel for the same rays. Where the photo's shadow is traced per sample (toward the
    // sample's own pixel's lights) and on the calibration's lattice, each pixel keeps its own.
    const bool per_sample_shadow = !photo_shadows && opt.shadows && opt.shadow_on_photo && !lights.empty() && !groom.points.empty();
    const bool splat = opt.share_samples && step == 1 && !per_sample_shadow;
    // Per pixel, what its holdouts say (a hash of every layer's value there): a sample is shared
    // only with pixels that say the same, so a pixel a holdout covers stays the photo.
    std::vector<std::uint64_t> holdout_key;
    if (splat && std::any_of(opt.layer_holdout.begin(), opt.layer_holdout.end(), [](const Image* h) { return h && !h->empty(); })) {
        holdout_key.assign(std::size_t(W) * std::size_t(H), 0);
        for (int y = 0; y < H; ++y)
            for (int x = 0; x < W; ++x) {
                std::uint64_t k = 0x686f6c64ull;
                for (const Image* h : opt.layer_holdout) {
                    float v = h && !h->empty() ? h->at(x, y) : 0.0f;
                    std::uint32_t bits;
                    std::memcpy(&bits, &v, 4);
                    k = mix64(k ^ bits);
                }
                holdout_key[std::size_t(y) * W + x] = k;
            }
    }
    // (Not adaptive: which samples a pixel takes follows its colours, which the next render changes.)
    if (fibre_shadows && kept && whole_picture && !budget.adaptive()) {
        camera_key = {opt.seed, std::uint64_t(spp), std::uint64_t(step), std::uint64_t(opt.max_layers), std::uint64_t(splat)};
        for (const Image* ho : opt.layer_holdout) camera_key.push_back(ho && !ho->empty() ? image_hash(*ho, 0x686f6c64ull) : 0);
        if (kept->camera_key == camera_key) {
            hits_in = &kept->camera_hits;
        } else {
            kept->camera_key.clear();
            kept->camera_hits.assign(std::size_t(lattice_w) * lattice_h * std::size_t(spp), CameraHit{});
            hits_out = &kept->camera_hits;
        }
    }
    // Whether a segment's light is shaded along it, and the interpolated light of a camera hit
    // there (shading the segment first if no sample has yet).
    auto fibre_shaded = [&](unsigned seg) {
        return layer_model(opt, groom.layer[rs.seg_hair[seg]]) == ShadingModel::KajiyaKay;
    };
    auto fibre_radiance = [&](Lighting& lighting, const RTCRayHit& rh) {
        const unsigned seg = rh.hit.primID;
        float* stored = &radiance[std::size_t(seg) * 9];
        float local[9];
        const float* r = stored;
        if (shaded[seg].load(std::memory_order_acquire) != 2) {
            std::uint8_t expected = 0;
            if (shaded[seg].compare_exchange_strong(expected, 1, std::memory_order_acq_rel)) {
                shade_segment(lighting, seg, stored);
                shaded[seg].store(2, std::memory_order_release);
            } else if (expected == 1) {
                shade_segment(lighting, seg, local);
                r = local;
            }
        }
        const float t = std::clamp(rh.hit.u, 0.0f, 1.0f) * 2.0f;
        const int k = std::min(1, int(t));
        const float f = t - float(k);
        const float* a = r + std::size_t(k) * 3;
        return Rgb{a[0] + (a[3] - a[0]) * f, a[1] + (a[4] - a[1]) * f, a[2] + (a[5] - a[2]) * f};
    };

    // One camera sample of pixel (x, y) at (px, py): the colour it sees and the light it lets
    // through to the photo. Its random numbers and its hit depend on the pixel and the sample's
    // number alone; `store` says whether this tile owns the pixel's hits (RenderReuse's camera
    // hits are written by their owner only: a neighbour's splatting tile traces its own copy).
    auto trace_sample = [&](Lighting& lighting, int x, int y, int s, float px, float py, float light_rot, Rng& rng, bool store,
                            std::uint64_t& nprimary, std::uint64_t& nshadow, float& trans) -> Rgb {
        Rgb c{0, 0, 0};
        trans = 1.0f;
        RTCRayHit rh;
        const std::size_t hit_index = (std::size_t(y / step) * lattice_w + std::size_t(x / step)) * std::size_t(spp) + std::size_t(s);
        bool seen;
        if (hits_in) {
            const CameraHit& ch = (*hits_in)[hit_index];
            seen = ch.seen;
            rh.hit.primID = ch.prim;
            rh.hit.u = ch.u;
            rh.hit.v = ch.v;
            rh.hit.geomID = rs.hair_geom;
        } else {
            seen = camera_hit(px, py, x, y, rng, nprimary, rh);
            if (hits_out && store) (*hits_out)[hit_index] = {rh.hit.primID, rh.hit.u, rh.hit.v, seen};
        }
        if (seen && shade_fibres && fibre_shaded(rh.hit.primID)) {
            c = fibre_radiance(lighting, rh);
            trans = 0.0f;
        } else if (seen) {
            const HairHit hit = hair_hit(rs, groom, rh);
            // The light pick is stratified over the pixel's samples (a rotated, permuted stratum
            // per sample), so they share out the lights instead of clumping on one.
            float ul = (float((std::uint64_t(s) * light_perm) % std::uint64_t(spp)) + rng.uniform()) / float(spp) + light_rot;
            ul -= std::floor(ul);
            const Rgb direct = lighting.direct(hit, V, ul, rng, nshadow);
            if (opt.scattering == Scattering::Path) {
                c = direct + lighting.bounces(hit, V, rng, nprimary, nshadow);
            } else if (opt.scattering == Scattering::Dual && opt.shadows) {
                c = direct + lighting.dual_ambient(hit);
            } else {
                c = direct + hit.colour * rig.ambient;
            }
            trans = 0.0f;
        }
        return c;
    };
    auto pixel_rotation = [&](int x, int y) {
        return float(mix64(mix64(opt.seed ^ 0x6c69676874ull) ^ (std::uint64_t(y) * std::uint64_t(W) + std::uint64_t(x))) >> 40) *
               (1.0f / 16777216.0f);
    };
    auto sample_rng = [&](int x, int y, int s) {
        return Rng(mix64(opt.seed) ^ mix64((std::uint64_t(y) * std::uint64_t(W) + std::uint64_t(x)) * std::uint64_t(kMaxSamplesPerPixel) + std::uint64_t(s)));
    };
    // Sample s's place in [0, 1)^2: stratified in a strata x strata grid (extra samples random).
    // Adaptive, in the order of progressive_cell (every prefix of a power-of-two grid spread over
    // the pixel), and the samples past spp stratified again, spp at a time.
    const bool progressive = budget.adaptive() && pow2_grid;
    auto stratified = [&](Rng& rng, int s, float& ux, float& uy) {
        ux = rng.uniform(), uy = rng.uniform();
        const int cells = strata * strata;
        int c = s < cells ? s : budget.adaptive() && s >= spp ? (s - spp) % spp : -1;
        if (c >= cells) c = -1;
        if (c >= 0) {
            int cx = c % strata, cy = c / strata;
            if (progressive) progressive_cell(c, strata, cx, cy);
            ux = (float(cx) + ux) / float(strata);
            uy = (float(cy) + uy) / float(strata);
        }
    };
    // A pixel's result from its samples' sums over n (the sample count, or the splatted weight):
    // the fur (premultiplied), the light it lets through, that times the fur's shadow on the
    // photo, and the composite.
    auto finish_pixel = [&](int x, int y, Rgb fur, double trans_sum, double visible_sum, double n) {
        const float inv = float(1.0 / n);
        float* f = &res.fur.at(x, y, 0);
        f[0] = fur.r * inv;
        f[1] = fur.g * inv;
        f[2] = fur.b * inv;
        f[3] = float(1.0 - trans_sum / n);
        const float visible = float(visible_sum / n);  // exactly 1 with no fur and no shadow
        res.shadow.at(x, y) = trans_sum > 0 ? float(visible_sum / trans_sum) : 1.0f;
        const float* p = photo.pixel(x, y);
        float* o = &res.composite.at(x, y, 0);
        float base[3] = {p[0], p[1], p[2]};
        if (under.any) {
            // The undercoat, lit diffusely (unshadowed here: the fur's shadow is `visible`).
            const float* uc = under.colour.pixel(x, y);
            if (uc[3] > 0.0f) {
                const P3 n = surface.vertex_normal(x, y);
                Rgb e = rig.ambient;
                for (const Light& l : lights) e = e + l.colour * (std::max(0.0f, dot(n, l.direction)) * 0.318309886f);
                const float lit[3] = {uc[0] * e.r, uc[1] * e.g, uc[2] * e.b};
                for (int ch = 0; ch < 3; ++ch) base[ch] += (lit[ch] * p[3] - base[ch]) * uc[3];
            }
        }
        for (int ch = 0; ch < 3; ++ch) o[ch] = f[ch] + base[ch] * visible;
        // Within what a half-float EXR channel holds (a photo at the sample limit, lit brightly,
        // would otherwise be written as infinity).
        for (int ch = 0; ch < 3; ++ch) {
            f[ch] = std::min(f[ch], kMaxOutputSample);
            o[ch] = std::min(o[ch], kMaxOutputSample);
        }
        o[3] = f[3] + p[3] * float(trans_sum / n);
    };
    // The fur's shadow on the photo at an output pixel when it is one value per pixel.
    auto pixel_shadow = [&](int x, int y) {
        const float receives = opt.shadow_receivers ? std::clamp(opt.shadow_receivers->at(x, y), 0.0f, 1.0f) : 1.0f;
        return photo_shadows && receives > 0.0f ? 1.0f + (photo_shadows->at(x, y) - 1.0f) * receives : 1.0f;
    };

    for_each_chunk(tiles, [&](std::size_t tile) {
        _MM_SET_FLUSH_ZERO_MODE(_MM_FLUSH_ZERO_ON);
        _MM_SET_DENORMALS_ZERO_MODE(_MM_DENORMALS_ZERO_ON);
        const int tx = int(tile % std::size_t(tiles_x)), ty = int(tile / std::size_t(tiles_x));
        // The tile's pixels inside the region (a tile outside it renders nothing).
        const int x0 = std::max(tx * kTile, region.x), y0 = std::max(ty * kTile, region.y);
        const int x1 = std::min({W, tx * kTile + kTile, region.x + region.width}), y1 = std::min({H, ty * kTile + kTile, region.y + region.height});
        std::uint64_t nprimary = 0, nshadow = 0, nsamples = 0;
        std::vector<float> lw(lights.size());
        Lighting lighting(rs, groom, rig, opt, surface, tables, opt.scattering, &res.dual_scale, density.empty() ? nullptr : &density,
                          fibre_shadows);
        if (splat && x0 < x1 && y0 < y1) {
            // Every sample of the tile's pixels and of the ring around them, stratified over its
            // own pixel, weighted by the tent of radius 1 around each output pixel it reaches:
            // the tent filter, its samples shared by the up to four pixels under it. The sums of
            // an output pixel come in the same order whatever the tile (its neighbours in raster
            // order, each one's samples in turn), so a region gets the whole picture's bits.
            const int ow = x1 - x0;
            std::vector<double> acc(std::size_t(ow) * std::size_t(y1 - y0) * 5, 0.0);  // r, g, b, w x trans, w
            const int sx0 = std::max(0, x0 - 1), sx1 = std::min(W, x1 + 1), sy0 = std::max(0, y0 - 1), sy1 = std::min(H, y1 + 1);
            struct Taken {
                Rgb c;
                float trans, ux, uy;
            };
            std::vector<Taken> taken;
            taken.reserve(std::size_t(budget.most()));
            for (int y = sy0; y < sy1; ++y) {
                check_cancelled(opt.control);
                for (int x = sx0; x < sx1; ++x) {
                    const bool own = x >= x0 && x < x1 && y >= y0 && y < y1;
                    const std::uint64_t key = holdout_key.empty() ? 0 : holdout_key[std::size_t(y) * W + x];
                    const float light_rot = pixel_rotation(x, y);
                    // The output pixels a sample at (ux, uy) in this pixel reaches (its own always)
                    // and their tent weights; across a change of holdout a sample stays with its
                    // own pixel.
                    int reach[9];
                    double weight[9];
                    auto reach_of = [&](float ux, float uy, double share) {
                        int nreach = 0;
                        for (int oy = std::max(y - 1, y0); oy <= std::min(y + 1, y1 - 1); ++oy) {
                            const float wy = 1.0f - std::abs(float(y - oy) + uy - 0.5f);
                            if (!(wy > 0.0f)) continue;
                            for (int ox = std::max(x - 1, x0); ox <= std::min(x + 1, x1 - 1); ++ox) {
                                const float wx = 1.0f - std::abs(float(x - ox) + ux - 0.5f);
                                if (!(wx > 0.0f)) continue;
                                if (!holdout_key.empty() && (ox != x || oy != y) && holdout_key[std::size_t(oy) * W + ox] != key) continue;
                                reach[nreach] = (oy - y0) * ow + (ox - x0);
                                weight[nreach++] = double(wx) * double(wy) * share;
                            }
                        }
                        return nreach;
                    };
                    // The pixel's samples: spp, or with adaptive sampling the count its first
                    // batch asks for (SampleBudget: a decision of the pixel's own, whatever the
                    // tile, so the first batch is traced whole). Samples reaching no pixel of the
                    // tile are not traced. Each is weighted by spp / the pixel's count, so every
                    // pixel lends its neighbours the same filter weight however many it took.
                    const float* pp = photo.pixel(x, y);
                    const double photo_y = luminance_of(pp[0], pp[1], pp[2]);
                    taken.clear();
                    double ysum = 0, ysq = 0;
                    int count = budget.first();
                    for (int s = 0; s < count; ++s) {
                        Rng rng = sample_rng(x, y, s);
                        float ux, uy;
                        stratified(rng, s, ux, uy);
                        const bool batch = budget.adaptive() && s < budget.first();
                        if (!batch && reach_of(ux, uy, 1.0) == 0) continue;
                        float trans;
                        const Rgb c = trace_sample(lighting, x, y, s, float(x) + ux, float(y) + uy, light_rot, rng, own, nprimary, nshadow, trans);
                        taken.push_back({c, trans, ux, uy});
                        if (batch) {
                            const double yv = double(luminance_of(c.r, c.g, c.b)) + double(trans) * photo_y;
                            ysum += yv;
                            ysq += yv * yv;
                            if (s + 1 == budget.first()) count = budget.count(s + 1, ysum, ysq);
                        }
                    }
                    if (own) nsamples += std::uint64_t(count);
                    const double share = budget.adaptive() ? double(spp) / double(count) : 1.0;
                    for (const Taken& t : taken) {
                        const int nreach = reach_of(t.ux, t.uy, share);
                        for (int i = 0; i < nreach; ++i) {
                            double* a = &acc[std::size_t(reach[i]) * 5];
                            const double w = weight[i];
                            a[0] += w * t.c.r;
                            a[1] += w * t.c.g;
                            a[2] += w * t.c.b;
                            a[3] += w * t.trans;
                            a[4] += w;
                        }
                    }
                }
            }
            for (int y = y0; y < y1; ++y)
                for (int x = x0; x < x1; ++x) {
                    const double* a = &acc[(std::size_t(y - y0) * std::size_t(ow) + std::size_t(x - x0)) * 5];
                    const Rgb fur{float(a[0]), float(a[1]), float(a[2])};
                    finish_pixel(x, y, fur, a[3], a[3] * double(pixel_shadow(x, y)), a[4]);
                }
        } else {
        for (int y = y0; y < y1; ++y) {
            if (y % step != 0) continue;
            check_cancelled(opt.control);
            for (int x = x0; x < x1; ++x) {
                if (x % step != 0) continue;
                Rgb fur{0, 0, 0};
                double trans_sum = 0, visible_sum = 0;  // sum of trans, and of trans x shadow
                const float light_rot = pixel_rotation(x, y);
                nsamples += std::uint64_t(spp);
                for (int s = 0; s < spp; ++s) {
                    Rng rng = sample_rng(x, y, s);
                    float ux, uy;  // through the tent filter
                    stratified(rng, s, ux, uy);
                    const float px = float(x) + 0.5f + tent(ux), py = float(y) + 0.5f + tent(uy);
                    const float ground = surface.height_at(px, py);
                    const int rx = std::clamp(int(px), 0, W - 1), ry = std::clamp(int(py), 0, H - 1);
                    float trans;
                    const Rgb c = trace_sample(lighting, x, y, s, px, py, light_rot, rng, true, nprimary, nshadow, trans);
                    // The photo under the fur, darkened by the fur's shadow.
                    // Seen through dense fur the photo matters little: its shadow ray is cast with
                    // probability min(1, 2 trans) and weighted by 1 / p (unbiased).
                    float shadow = 1.0f;
                    const float p_photo = std::min(1.0f, 2.0f * trans);
                    // Per output pixel (a sample may land in the neighbour's square): a pixel
                    // outside the receivers stays exactly the photo.
                    const float receives = opt.shadow_receivers ? std::clamp(opt.shadow_receivers->at(x, y), 0.0f, 1.0f) : 1.0f;
                    if (photo_shadows) {
                        shadow = pixel_shadow(x, y);
                    } else if (opt.shadows && opt.shadow_on_photo && receives > 0.0f && trans > 0.0f && !lights.empty() && !groom.points.empty() &&
                        (p_photo >= 1.0f || rng.uniform() < p_photo)) {
                        const int ix = rx, iy = ry;
                        const P3 n = surface.vertex_normal(ix, iy);
                        float total = 0;
                        for (std::size_t l = 0; l < lights.size(); ++l) {
                            lw[l] = lights[l].added ? 0.0f : luminance(lights[l].colour) * std::max(0.0f, dot(n, lights[l].direction));
                            total += lw[l];
                        }
                        if (total > 0) {
                            // Stratified over the pixel's samples like the hairs' light pick (its
                            // own rotation): the shadow's light-choice noise averages out per pixel.
                            float us = (float((std::uint64_t(s) * light_perm) % std::uint64_t(spp)) + rng.uniform()) / float(spp) +
                                       light_rot + 0.5f;
                            us -= std::floor(us);
                            const std::size_t l = pick_light(lw.data(), lights.size(), total, us);
                            const Image* past = opt.shadow_outline && opt.shadow_outline->at(x, y) < 0.5f ? opt.shadow_outline : nullptr;
                            shadow = photo_light_share(rs, {px, py, ground + 0.01f}, lights[l].direction,
                                                       opt.scattering != Scattering::Single, rng.s, opt.stochastic_shadows, past);
                            ++nshadow;
                            if (p_photo < 1.0f) shadow = 1.0f + (shadow - 1.0f) / p_photo;  // E[shadow] unchanged
                            if (receives < 1.0f) shadow = 1.0f + (shadow - 1.0f) * receives;  // a soft receiver edge
                        }
                    }
                    fur = fur + c;
                    trans_sum += trans;
                    visible_sum += double(trans) * shadow;
                }
                finish_pixel(x, y, fur, trans_sum, visible_sum, double(spp));
            }
        }
        }
        tile_primary[tile] = nprimary;
        tile_samples[tile] = nsamples;
        tile_shadow[tile] = nshadow;
        const std::size_t d = done.fetch_add(1) + 1;
        if (opt.control) opt.control->report(float(d) / float(tiles));
    });
    if (plate) {
        match_plate(res.fur, res.composite, asked, opt.plate);
        res.plate_matched = true;
        res.plate = opt.plate;
        // The margin's pixels were rendered for the blur only: outside the region, empty.
        for (int y = region.y; y < region.y + region.height; ++y)
            for (int x = region.x; x < region.x + region.width; ++x) {
                if (asked.contains(x, y)) continue;
                std::fill_n(res.fur.pixel(x, y), 4, 0.0f);
                std::fill_n(res.composite.pixel(x, y), 4, 0.0f);
                res.shadow.at(x, y) = 1.0f;
            }
    }
    if (fibre_shadows) res.shadow_rays += fibre_shadows->traced() - traced_before;
    if (hits_out) kept->camera_key = camera_key;  // whole: every hit written
    for (std::size_t t = 0; t < tiles; ++t) {
        res.primary_rays += tile_primary[t];
        res.camera_samples += tile_samples[t];
        res.shadow_rays += tile_shadow[t];
    }
    res.embree_bytes = rs.bytes() + rs.verts.capacity() * sizeof(HairPoint) + rs.lent_bytes() +
                       (fibre_shadows ? fibre_shadows->bytes() : 0) +
                       rs.index.capacity() * 4 + rs.seg_hair.capacity() * 4 + rs.seg_index.capacity();
    res.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return res;
}

RenderResult crop_result(const RenderResult& r, const PixelRegion& region) {
    if (region.empty()) return r;
    RenderResult out = r;
    out.composite = crop(r.composite, region.x, region.y, region.width, region.height);
    out.fur = crop(r.fur, region.x, region.y, region.width, region.height);
    out.shadow = crop(r.shadow, region.x, region.y, region.width, region.height);
    return out;
}

RayBenchmark trace_primary_only(const Image& depth, const Groom& groom, const RenderOptions& opt) {
    RayScene rs(depth, groom, opt, opt.scratch_groom == &groom ? opt.scratch_groom : nullptr);  // lent as by render()
    const int W = depth.width(), H = depth.height(), spp = opt.samples_per_pixel;
    const auto t0 = std::chrono::steady_clock::now();
    std::atomic<std::uint64_t> rays{0};
    parallel_ranges(std::size_t(H), 4, [&](std::size_t yb, std::size_t ye, std::size_t) {
        std::uint64_t n = 0;
        for (int y = int(yb); y < int(ye); ++y)
            for (int x = 0; x < W; ++x)
                for (int s = 0; s < spp; ++s) {
                    RTCRayHit rh = down_ray(float(x) + (float(s % 4) + 0.5f) / 4.0f, float(y) + (float(s / 4 % 4) + 0.5f) / 4.0f,
                                            rs.top(), 0.0f, std::numeric_limits<float>::infinity());
                    RTCIntersectContext ctx;
                    rtcInitIntersectContext(&ctx);
                    rtcIntersect1(rs.scene(), &ctx, &rh);
                    ++n;
                }
        rays += n;
    });
    return {rays.load(), std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()};
}

}  // namespace pelt

