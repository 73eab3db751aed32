// TileRenderer (see tiles.hpp): the tile loops, one camera sample, and the photo's shadow traced
// per sample.
#include "render/tiles.hpp"

#include <xmmintrin.h>
#include <pmmintrin.h>

#include <algorithm>
#include <cmath>
#include <cstring>

#include "render/basics.hpp"
#include "render/hair_hit.hpp"
#include "render/shadow_walks.hpp"

namespace pelt::rendering {

namespace {

// The output pixels of a tile that a sample at (ux, uy) in pixel (x, y) reaches through the tent
// filter of radius 1 (its own always), and their weights times `share`; across a change of
// holdout (`key`, `holdout_key`) a sample stays with its own pixel.
struct TentReach {
    int pixel[9];  // indices into the tile's pixels (row length `ow`)
    double weight[9];
    int n = 0;
    TentReach(int x, int y, float ux, float uy, double share, int x0, int y0, int x1, int y1, int W,
              const std::vector<std::uint64_t>& holdout_key, std::uint64_t key) {
        const int ow = x1 - x0;
        for (int oy = std::max(y - 1, y0); oy <= std::min(y + 1, y1 - 1); ++oy) {
            const float wy = 1.0f - std::abs(float(y - oy) + uy - 0.5f);
            if (!(wy > 0.0f)) continue;
            for (int ox = std::max(x - 1, x0); ox <= std::min(x + 1, x1 - 1); ++ox) {
                const float wx = 1.0f - std::abs(float(x - ox) + ux - 0.5f);
                if (!(wx > 0.0f)) continue;
                if (!holdout_key.empty() && (ox != x || oy != y) && holdout_key[std::size_t(oy) * W + ox] != key) continue;
                pixel[n] = (oy - y0) * ow + (ox - x0);
                weight[n++] = double(wx) * double(wy) * share;
            }
        }
    }
};

}  // namespace

TileRenderer::TileRenderer(const Frame& f, const TileScene& scene, const PixelSampler& sampler, const Compositor& comp, bool splat)
    : f_(f), sc_(scene), sampler_(sampler), comp_(comp), splat_(splat) {
    const RenderOptions& opt = f.opt;
    const int W = f.width, H = f.height;
    if (!(splat && f.any_holdout())) return;
    holdout_key_.assign(std::size_t(W) * std::size_t(H), 0);
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            std::uint64_t k = 0x686f6c64ull;
            for (const Image* h : opt.layer_holdout) {
                float v = h && !h->empty() ? h->at(x, y) : 0.0f;
                std::uint32_t bits;
                std::memcpy(&bits, &v, 4);
                k = mix64(k ^ bits);
            }
            holdout_key_[std::size_t(y) * W + x] = k;
        }
}

TileCounts TileRenderer::render(std::size_t tile) const {
    _MM_SET_FLUSH_ZERO_MODE(_MM_FLUSH_ZERO_ON);
    _MM_SET_DENORMALS_ZERO_MODE(_MM_DENORMALS_ZERO_ON);
    const int W = f_.width, H = f_.height;
    const PixelRegion& region = f_.region;
    const int tx = int(tile % std::size_t(tiles_x())), ty = int(tile / std::size_t(tiles_x()));
    // The tile's pixels inside the region (a tile outside it renders nothing).
    Box b;
    b.x0 = std::max(tx * kTile, region.x), b.y0 = std::max(ty * kTile, region.y);
    b.x1 = std::min({W, tx * kTile + kTile, region.x + region.width}), b.y1 = std::min({H, ty * kTile + kTile, region.y + region.height});
    TileCounts n;
    Lighting lighting(sc_.rs, f_.groom, f_.rig, f_.opt, sc_.surface, sc_.tables, f_.opt.scattering, &sc_.dual_scale,
                      sc_.density.empty() ? nullptr : &sc_.density, sc_.shadows);
    if (splat_) {
        if (b.x0 < b.x1 && b.y0 < b.y1) splat_tile(b, lighting, n);
    } else {
        lattice_tile(b, lighting, n);
    }
    return n;
}

Rgb TileRenderer::trace_sample(Lighting& lighting, int x, int y, int s, float px, float py, float light_rot, Rng& rng, bool store,
                               TileCounts& n, float& trans) const {
    const RenderOptions& opt = f_.opt;
    const P3 V{0, 0, 1};
    Rgb c{0, 0, 0};
    trans = 1.0f;
    RTCRayHit rh;
    const std::size_t hit_index = sc_.hits.index(x, y, s);
    bool seen;
    if (const std::vector<CameraHit>* in = sc_.hits.in()) {
        const CameraHit& ch = (*in)[hit_index];
        seen = ch.seen;
        rh.hit.primID = ch.prim;
        rh.hit.u = ch.u;
        rh.hit.v = ch.v;
        rh.hit.geomID = sc_.rs.hair_geom;
    } else {
        seen = sc_.camera.hit(px, py, x, y, rng, n.primary, rh);
        if (sc_.hits.out() && store) (*sc_.hits.out())[hit_index] = {rh.hit.primID, rh.hit.u, rh.hit.v, seen};
    }
    if (seen && sc_.radiance.along(rh.hit.primID)) {
        c = sc_.radiance.at(lighting, rh);
        trans = 0.0f;
    } else if (seen) {
        const HairHit hit = hair_hit(sc_.rs, f_.groom, rh);
        const float ul = sampler_.light_pick(s, rng.uniform(), light_rot);
        const Rgb direct = lighting.direct(hit, V, ul, rng, n.shadow);
        if (opt.scattering == Scattering::Path) {
            c = direct + lighting.bounces(hit, V, rng, n.primary, n.shadow);
        } else if (opt.scattering == Scattering::Dual && opt.shadows) {
            c = direct + lighting.dual_ambient(hit);
        } else {
            c = direct + hit.colour * f_.rig.ambient;
        }
        trans = 0.0f;
    }
    return c;
}

// Every sample of the tile's pixels and of the ring around them, stratified over its own pixel,
// weighted by the tent of radius 1 around each output pixel it reaches: the tent filter, its
// samples shared by the up to four pixels under it. The sums of an output pixel come in the same
// order whatever the tile (its neighbours in raster order, each one's samples in turn), so a
// region gets the whole picture's bits.
void TileRenderer::splat_tile(const Box& b, Lighting& lighting, TileCounts& n) const {
    const int W = f_.width, H = f_.height, spp = sampler_.spp();
    const SampleBudget& budget = sampler_.budget();
    const int ow = b.x1 - b.x0;
    std::vector<double> acc(std::size_t(ow) * std::size_t(b.y1 - b.y0) * 5, 0.0);  // r, g, b, w x trans, w
    const int sx0 = std::max(0, b.x0 - 1), sx1 = std::min(W, b.x1 + 1), sy0 = std::max(0, b.y0 - 1), sy1 = std::min(H, b.y1 + 1);
    struct Taken {
        Rgb c;
        float trans, ux, uy;
    };
    std::vector<Taken> taken;
    taken.reserve(std::size_t(budget.most()));
    for (int y = sy0; y < sy1; ++y) {
        check_cancelled(f_.opt.control);
        for (int x = sx0; x < sx1; ++x) {
            const bool own = x >= b.x0 && x < b.x1 && y >= b.y0 && y < b.y1;
            const std::uint64_t key = holdout_key_.empty() ? 0 : holdout_key_[std::size_t(y) * W + x];
            const float light_rot = sampler_.rotation(x, y);
            auto reach = [&](float ux, float uy, double share) { return TentReach(x, y, ux, uy, share, b.x0, b.y0, b.x1, b.y1, W, holdout_key_, key); };
            // The pixel's samples: spp, or with adaptive sampling the count its first batch asks
            // for (SampleBudget: a decision of the pixel's own, whatever the tile, so the first
            // batch is traced whole). Samples reaching no pixel of the tile are not traced. Each is
            // weighted by spp / the pixel's count, so every pixel lends its neighbours the same
            // filter weight however many it took.
            const float* pp = f_.photo.pixel(x, y);
            const double photo_y = luminance_of(pp[0], pp[1], pp[2]);
            taken.clear();
            double ysum = 0, ysq = 0;
            int count = budget.first();
            for (int s = 0; s < count; ++s) {
                Rng rng = sampler_.rng(x, y, s);
                float ux, uy;
                sampler_.place(rng, s, ux, uy);
                const bool batch = budget.adaptive() && s < budget.first();
                if (!batch && reach(ux, uy, 1.0).n == 0) continue;
                float trans;
                const Rgb c = trace_sample(lighting, x, y, s, float(x) + ux, float(y) + uy, light_rot, rng, own, n, trans);
                taken.push_back({c, trans, ux, uy});
                if (batch) {
                    const double yv = double(luminance_of(c.r, c.g, c.b)) + double(trans) * photo_y;
                    ysum += yv;
                    ysq += yv * yv;
                    if (s + 1 == budget.first()) count = budget.count(s + 1, ysum, ysq);
                }
            }
            if (own) n.samples += std::uint64_t(count);
            const double share = budget.adaptive() ? double(spp) / double(count) : 1.0;
            for (const Taken& t : taken) {
                const TentReach r = reach(t.ux, t.uy, share);
                for (int i = 0; i < r.n; ++i) {
                    double* a = &acc[std::size_t(r.pixel[i]) * 5];
                    const double w = r.weight[i];
                    a[0] += w * t.c.r;
                    a[1] += w * t.c.g;
                    a[2] += w * t.c.b;
                    a[3] += w * t.trans;
                    a[4] += w;
                }
            }
        }
    }
    for (int y = b.y0; y < b.y1; ++y)
        for (int x = b.x0; x < b.x1; ++x) {
            const double* a = &acc[(std::size_t(y - b.y0) * std::size_t(ow) + std::size_t(x - b.x0)) * 5];
            const Rgb fur{float(a[0]), float(a[1]), float(a[2])};
            comp_.finish(x, y, fur, a[3], a[3] * double(comp_.shadow(x, y)), a[4]);
        }
}

// Each pixel of the lattice (every step-th) draws its own samples through its tent.
void TileRenderer::lattice_tile(const Box& b, Lighting& lighting, TileCounts& n) const {
    const int step = f_.step, spp = sampler_.spp();
    std::vector<float> lw(f_.rig.lights.size());
    for (int y = b.y0; y < b.y1; ++y) {
        if (y % step != 0) continue;
        check_cancelled(f_.opt.control);
        for (int x = b.x0; x < b.x1; ++x) {
            if (x % step != 0) continue;
            Rgb fur{0, 0, 0};
            double trans_sum = 0, visible_sum = 0;  // sum of trans, and of trans x shadow
            const float light_rot = sampler_.rotation(x, y);
            n.samples += std::uint64_t(spp);
            for (int s = 0; s < spp; ++s) {
                Rng rng = sampler_.rng(x, y, s);
                float ux, uy;  // through the tent filter
                sampler_.place(rng, s, ux, uy);
                const float px = float(x) + 0.5f + tent(ux), py = float(y) + 0.5f + tent(uy);
                float trans;
                const Rgb c = trace_sample(lighting, x, y, s, px, py, light_rot, rng, true, n, trans);
                const float shadow = comp_.per_pixel_shadow() ? comp_.shadow(x, y)
                                                              : sample_photo_shadow(x, y, s, px, py, trans, light_rot, rng, lw, n);
                fur = fur + c;
                trans_sum += trans;
                visible_sum += double(trans) * shadow;
            }
            comp_.finish(x, y, fur, trans_sum, visible_sum, double(spp));
        }
    }
}

// Seen through dense fur the photo matters little: its shadow ray is cast with probability
// min(1, 2 trans) and weighted by 1 / p (unbiased). Per output pixel (a sample may land in the
// neighbour's square): a pixel outside the receivers stays exactly the photo.
float TileRenderer::sample_photo_shadow(int x, int y, int s, float px, float py, float trans, float light_rot, Rng& rng,
                                        std::vector<float>& lw, TileCounts& n) const {
    const RenderOptions& opt = f_.opt;
    const std::vector<Light>& lights = f_.rig.lights;
    const int W = f_.width, H = f_.height;
    const float ground = sc_.surface.height_at(px, py);
    const int rx = std::clamp(int(px), 0, W - 1), ry = std::clamp(int(py), 0, H - 1);
    float shadow = 1.0f;
    const float p_photo = std::min(1.0f, 2.0f * trans);
    const float receives = opt.shadow_receivers ? std::clamp(opt.shadow_receivers->at(x, y), 0.0f, 1.0f) : 1.0f;
    if (!(opt.shadows && opt.shadow_on_photo && receives > 0.0f && trans > 0.0f && !lights.empty() && !f_.groom.points.empty() &&
          (p_photo >= 1.0f || rng.uniform() < p_photo)))
        return shadow;
    const P3 nrm = sc_.surface.vertex_normal(rx, ry);
    float total = 0;
    for (std::size_t l = 0; l < lights.size(); ++l) {
        lw[l] = lights[l].added ? 0.0f : luminance(lights[l].colour) * std::max(0.0f, dot(nrm, lights[l].direction));
        total += lw[l];
    }
    if (!(total > 0)) return shadow;
    // Stratified over the pixel's samples like the hairs' light pick (its own rotation): the
    // shadow's light-choice noise averages out per pixel.
    const std::size_t l = pick_light(lw.data(), lights.size(), total, sampler_.light_pick(s, rng.uniform(), light_rot, true));
    const Image* past = opt.shadow_outline && opt.shadow_outline->at(x, y) < 0.5f ? opt.shadow_outline : nullptr;
    shadow = photo_light_share(sc_.rs, {px, py, ground + 0.01f}, lights[l].direction, opt.scattering != Scattering::Single, rng.s,
                               opt.stochastic_shadows, past);
    ++n.shadow;
    if (p_photo < 1.0f) shadow = 1.0f + (shadow - 1.0f) / p_photo;  // E[shadow] unchanged
    if (receives < 1.0f) shadow = 1.0f + (shadow - 1.0f) * receives;  // a soft receiver edge
    return shadow;
}

}  // namespace pelt::rendering
