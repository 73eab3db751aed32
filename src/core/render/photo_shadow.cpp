// photo_shadow (see photo_shadow.hpp).
#include "render/photo_shadow.hpp"

#include <xmmintrin.h>
#include <pmmintrin.h>

#include <algorithm>
#include <cmath>
#include <cstdint>

#include "render/basics.hpp"
#include "render/shadow_walks.hpp"

namespace pelt::rendering {

Image photo_shadow(const RayScene& rs, const Surface& surface, const std::vector<Light>& lights, const std::vector<float>& share,
                   float ambient, const Image* receivers, const Image* outline, const PixelRegion& region,
                   bool counting, const TaskControl* control) {
    const int W = surface.width(), H = surface.height();
    Image out(W, H, 1, 1.0f);
    const int apron = int(std::ceil(3.0f * kPhotoShadowBlur));
    const int x0 = std::max(0, region.x - apron), y0 = std::max(0, region.y - apron);
    const int x1 = std::min(W, region.x + region.width + apron), y1 = std::min(H, region.y + region.height + apron);
    parallel_ranges(std::size_t(y1 - y0), 4, [&](std::size_t b, std::size_t e, std::size_t) {
        _MM_SET_FLUSH_ZERO_MODE(_MM_FLUSH_ZERO_ON);
        _MM_SET_DENORMALS_ZERO_MODE(_MM_DENORMALS_ZERO_ON);
        for (std::size_t row = b; row < e; ++row) {
            const int y = y0 + int(row);
            check_cancelled(control);
            for (int x = x0; x < x1; ++x) {
                if (receivers && !(receivers->at(x, y) > 0.0f)) continue;
                const float px = float(x) + 0.5f, py = float(y) + 0.5f;
                const P3 n = surface.vertex_normal(x, y);
                const P3 o{px, py, surface.height_at(px, py) + 0.01f};
                const Image* past = outline && outline->at(x, y) < 0.5f ? outline : nullptr;
                double lit = ambient, all = ambient;
                for (std::size_t i = 0; i < lights.size(); ++i) {
                    const Light& l = lights[i];
                    const float w = share[i] * std::max(0.0f, dot(n, l.direction)) * 0.318309886f;
                    if (!(w > 0.0f)) continue;
                    all += w;
                    lit += w * photo_light_share(rs, o, l.direction, counting, 0, false, past);
                }
                out.at(x, y) = all > 0 ? float(lit / all) : 1.0f;
            }
        }
    });
    // Separable Gaussian over the window, weights renormalised at the picture's edges, in fixed
    // point (values in 2^-24, weights in 2^-16, integer sums): the same bits whatever the window,
    // as a region needs (float sums can round differently where a loop's vector body and its
    // remainder fall differently).
    std::int64_t k[16];
    for (int i = -apron; i <= apron; ++i)
        k[i + apron] = std::llround(65536.0 * std::exp(-0.5 * double(i * i) / double(kPhotoShadowBlur * kPhotoShadowBlur)));
    constexpr double kOne = 16777216.0;
    std::vector<std::int64_t> q(std::size_t(x1 - x0) * std::size_t(y1 - y0)), h(q.size());
    const int ww = x1 - x0;
    for (int y = y0; y < y1; ++y)
        for (int x = x0; x < x1; ++x) q[std::size_t(y - y0) * ww + (x - x0)] = std::llround(double(out.at(x, y)) * kOne);
    // Only pixels whose whole kernel lies in the window or past the picture's edge are blurred:
    // the region's (the apron covers their kernel).
    auto blur = [&](const std::vector<std::int64_t>& src, std::vector<std::int64_t>& dst, bool vertical, int ya, int yb) {
        for (int y = ya; y < yb; ++y)
            for (int x = region.x; x < region.x + region.width; ++x) {
                std::int64_t sum = 0, wsum = 0;
                for (int i = -apron; i <= apron; ++i) {
                    const int xx = vertical ? x : x + i, yy = vertical ? y + i : y;
                    if (xx < 0 || xx >= W || yy < 0 || yy >= H) continue;
                    sum += k[i + apron] * src[std::size_t(yy - y0) * ww + (xx - x0)];
                    wsum += k[i + apron];
                }
                dst[std::size_t(y - y0) * ww + (x - x0)] = (sum + wsum / 2) / wsum;
            }
    };
    blur(q, h, false, y0, y1);
    blur(h, q, true, region.y, region.y + region.height);
    for (int y = region.y; y < region.y + region.height; ++y)
        for (int x = region.x; x < region.x + region.width; ++x) out.at(x, y) = float(double(q[std::size_t(y - y0) * ww + (x - x0)]) / kOne);
    return out;
}

PhotoShadowMap::PhotoShadowMap(const Frame& f, const RayScene& rs, const Surface& surface, KeptScene* kept) {
    const RenderOptions& opt = f.opt;
    const LightRig& rig = f.rig;
    const std::vector<Light>& lights = rig.lights;
    // Kept with a reused scene for the same light directions, relative brightness, receivers
    // (the calibration's passes scale every light alike).
    // Each light's and the ambient's share of their summed luminance, rounded to 2^-20, from
    // the unscaled rig where the caller has one (RenderOptions::share_rig): the calibration's
    // passes scale every light alike, but a float product rounds per component, and the
    // shares of the scaled lights could flip a rounding step and the map be made again.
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
    std::uint64_t receivers = opt.shadow_receivers ? image_hash(*opt.shadow_receivers, 0x7068736875ull) : 0;
    if (opt.shadow_outline) receivers = image_hash(*opt.shadow_outline, receivers ^ 0x6f75746c696e65ull);
    if (kept && f.whole && kept->photo_shadow_key == key && kept->photo_shadow_receivers == receivers && !kept->photo_shadow.empty()) {
        map_ = &kept->photo_shadow;
    } else {
        own_ = photo_shadow(rs, surface, lights, share, ambient_share, opt.shadow_receivers, opt.shadow_outline, f.region,
                            opt.scattering != Scattering::Single, opt.control);
        map_ = &own_;
        if (kept && f.whole) {
            kept->photo_shadow = std::move(own_);
            kept->photo_shadow_key = key;
            kept->photo_shadow_receivers = receivers;
            map_ = &kept->photo_shadow;
        }
    }
}

}  // namespace pelt::rendering
