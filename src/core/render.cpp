// The final render with Embree 3: the driver that puts the renderer's parts (src/core/render/)
// together, in the order of a frame (docs/architecture.md, "Inside the renderer"). See
// pelt/render.hpp.
//
// Camera: the photo's own viewpoint, an orthographic view along -z: a ray for image point (x, y)
// starts above everything at (x, y, z_top) and travels along (0, 0, -1), so a hair root at pixel
// (x, y) appears exactly at (x, y). Because the depth surface is a height field seen straight on,
// a ray meets it at z = height(x, y): a hair hit below that height is behind the skin, and so is
// every later hit; primary rays need only the hair geometry.
#include "pelt/render.hpp"

#include <embree3/rtcore.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <limits>
#include <memory>
#include <optional>

#include "pelt/error.hpp"
#include "render/basics.hpp"
#include "render/camera.hpp"
#include "render/compositor.hpp"
#include "render/dual_fit.hpp"
#include "render/fibre_radiance.hpp"
#include "render/fibre_shadows.hpp"
#include "render/frame.hpp"
#include "render/fur_maps.hpp"
#include "render/hair_bsdf.hpp"
#include "render/photo_shadow.hpp"
#include "render/ray_scene.hpp"
#include "render/reuse.hpp"
#include "render/sampling.hpp"
#include "render/tiles.hpp"

namespace pelt {

using namespace rendering;

ShadingModel shading_model_from_name(const std::string& name) {
    if (name == "kajiya-kay") return ShadingModel::KajiyaKay;
    if (name == "marschner") return ShadingModel::Marschner;
    if (name == "chiang") return ShadingModel::Chiang;
    throw UsageError("unknown shading model '" + name + "' (kajiya-kay, marschner or chiang)");
}

namespace {

// Each layer's dual scattering tables (none for single scattering).
std::vector<std::shared_ptr<const FibreTable>> layer_tables(const Frame& f) {
    std::vector<std::shared_ptr<const FibreTable>> tables;
    if (f.opt.scattering == Scattering::Single) return tables;
    std::size_t layers = std::max<std::size_t>(1, f.opt.layer_models.size());
    for (std::uint16_t l : f.groom.layer) layers = std::max<std::size_t>(layers, std::size_t(l) + 1);
    for (std::size_t l = 0; l < layers; ++l) tables.push_back(fibre_table(layer_model(f.opt, l), layer_shading(f.opt, l)));
    return tables;
}

// Per-fibre light visibility (FibreShadows) for the camera's hits: dual and single scattering
// with smooth shadows; null otherwise. Kept with a reused scene while the lights' directions stay
// (the calibration's passes); else made into `own`.
const FibreShadows* fibre_shadows_for(const Frame& f, const RayScene& rs, KeptScene* kept, std::unique_ptr<FibreShadows>& own) {
    const RenderOptions& opt = f.opt;
    const std::vector<Light>& lights = f.rig.lights;
    if (!(opt.fibre_shadows && opt.shadows && !lights.empty() && !f.groom.points.empty() && opt.scattering != Scattering::Path &&
          !(opt.scattering == Scattering::Single && opt.stochastic_shadows)))
        return nullptr;
    const bool counting = opt.scattering != Scattering::Single;
    if (kept && kept->shadows && kept->shadows->matches(lights, counting, rs.shadow_opacity)) return kept->shadows.get();
    check_cancelled(opt.control);
    own = std::make_unique<FibreShadows>(rs, lights, counting);
    if (!kept) return own.get();
    kept->shadows = std::move(own);
    return kept->shadows.get();
}

// Every tile, in parallel; the rays and samples they took added to res.
void render_tiles(const Frame& f, const TileRenderer& tiles, RenderResult& res) {
    const std::size_t n = tiles.tiles();
    std::vector<TileCounts> counts(n);
    std::atomic<std::size_t> done{0};
    for_each_chunk(n, [&](std::size_t t) {
        counts[t] = tiles.render(t);
        const std::size_t d = done.fetch_add(1) + 1;
        if (f.opt.control) f.opt.control->report(float(d) / float(n));
    });
    for (const TileCounts& c : counts) {
        res.primary_rays += c.primary;
        res.camera_samples += c.samples;
        res.shadow_rays += c.shadow;
    }
}

// Matching the plate blurs the fur over the region; the margin's pixels, rendered for the blur
// only, are left empty.
void match_the_plate(const Frame& f, RenderResult& res) {
    match_plate(res.fur, res.composite, f.asked, f.opt.plate);
    res.plate_matched = true;
    res.plate = f.opt.plate;
    const PixelRegion& region = f.region;
    for (int y = region.y; y < region.y + region.height; ++y)
        for (int x = region.x; x < region.x + region.width; ++x) {
            if (f.asked.contains(x, y)) continue;
            std::fill_n(res.fur.pixel(x, y), 4, 0.0f);
            std::fill_n(res.composite.pixel(x, y), 4, 0.0f);
            res.shadow.at(x, y) = 1.0f;
        }
}

}  // namespace

RenderResult render(const Image& photo, const Image& depth, const Groom& groom, const LightRig& rig, const RenderOptions& opt) {
    const auto t0 = std::chrono::steady_clock::now();
    const Frame f(photo, depth, groom, rig, opt);
    const bool dual_fit = opt.scattering == Scattering::Dual && opt.shadows && opt.fit_dual && !groom.points.empty();
    const SceneSource source(f, dual_fit || !opt.dual_scale.empty());
    RayScene& rs = source.scene();
    KeptScene* kept = source.kept();
    // Single scattering stands in for the light scattered through fur by letting hairs pass some of
    // it; dual and path compute that light, so their shadow rays see the hairs' own opacity.
    rs.shadow_opacity = opt.scattering == Scattering::Single ? std::clamp(opt.shadow_opacity, 0.0f, 1.0f) : 1.0f;
    const Surface surface(depth);
    const auto tables = layer_tables(f);

    RenderResult res;
    res.fur = Image(f.width, f.height, 4, 0.0f);
    res.shadow = Image(f.width, f.height, 1, 1.0f);
    res.composite = Image(f.width, f.height, 4, 0.0f);

    std::unique_ptr<FibreShadows> own_shadows;
    const FibreShadows* fibre_shadows = fibre_shadows_for(f, rs, kept, own_shadows);
    const std::uint64_t traced_before = fibre_shadows ? fibre_shadows->traced() : 0;  // walks of earlier renders
    const Camera camera(f, rs, surface);
    res.dual_scale = opt.dual_scale;
    if (dual_fit && opt.dual_scale.empty())
        res.dual_scale = fit_dual_scale({f, rs, surface, camera, tables, source.density(), fibre_shadows}, res.probe_rays);
    FibreRadiance radiance(f, rs, fibre_shadows != nullptr);
    // The fur's shadow on the photo, one value per pixel with per-fibre shadows; else traced per sample.
    std::optional<PhotoShadowMap> photo_map;
    if (fibre_shadows && opt.shadow_on_photo) photo_map.emplace(f, rs, surface, kept);
    const Image* photo_shadows = photo_map ? &photo_map->map() : nullptr;
    // Splatting: each sample is stratified over its own pixel and shared, by the tent filter's
    // weights, with the neighbours the tent reaches (up to four), instead of each pixel drawing
    // its own samples through its tent: the same filter, about 2.25 times the samples behind
    // every pixel for the same rays. Where the photo's shadow is traced per sample (toward the
    // sample's own pixel's lights) and on the calibration's lattice, each pixel keeps its own.
    const bool per_sample_shadow = !photo_shadows && opt.shadows && opt.shadow_on_photo && !rig.lights.empty() && !groom.points.empty();
    const bool splat = opt.share_samples && f.step == 1 && !per_sample_shadow;
    const PixelSampler sampler(opt, f.width);
    const CameraHits hits(f, kept, fibre_shadows != nullptr, sampler.budget().adaptive(), splat);
    const Compositor compositor(f, surface, source.undercoat(), photo_shadows, res);
    const TileScene scene{rs, surface, camera, hits, radiance, tables, res.dual_scale, source.density(), fibre_shadows};
    render_tiles(f, TileRenderer(f, scene, sampler, compositor, splat), res);
    if (f.plate) match_the_plate(f, res);

    if (fibre_shadows) res.shadow_rays += fibre_shadows->traced() - traced_before;
    hits.finish();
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

