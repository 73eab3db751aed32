#include "pelt/hair_preview.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "pelt/parallel.hpp"

namespace pelt {

Image preview_groom(const Image& photo, const Groom& g, int layer) {
    Image out = photo;
    const int W = out.width(), H = out.height(), C = out.channels();
    // Far to near by root depth; ties by index, so the order is fixed.
    std::vector<std::uint32_t> order;
    order.reserve(g.size());
    for (std::uint32_t h = 0; h < std::uint32_t(g.size()); ++h)
        if (layer < 0 || g.layer[h] == layer) order.push_back(h);
    std::stable_sort(order.begin(), order.end(), [&](std::uint32_t a, std::uint32_t b) {
        return g.points[g.first[a]].z < g.points[g.first[b]].z;
    });
    // Bands of rows in parallel: each band draws every hair in order, clipped to its rows.
    const int band = 64;
    for_each_chunk(std::size_t((H + band - 1) / band), [&](std::size_t c) {
        const int y0 = int(c) * band, y1 = std::min(H, y0 + band);
        for (std::uint32_t h : order) {
            const Rgb rc = g.root_rgb(h), tc = g.tip_rgb(h);
            for (int s = 0; s < g.segments[h]; ++s) {
                const Cubic cu = g.segment(h, s);
                const HairPoint* cp = &g.points[g.first[h] + std::size_t(3 * s)];
                float miny = 1e30f, maxy = -1e30f;
                for (const P3& b : cu.b) {
                    miny = std::min(miny, b.y);
                    maxy = std::max(maxy, b.y);
                }
                if (maxy < float(y0) - 2 || miny > float(y1) + 2) continue;
                const float len = cu.arc_length();
                const int n = std::max(2, int(std::ceil(len / 0.5f)));
                for (int k = 0; k <= n; ++k) {
                    const float t = float(k) / float(n), u = 1.0f - t;
                    const P3 p = cu.eval(t);
                    const float r = cp[0].radius * u * u * u + cp[1].radius * 3 * u * u * t + cp[2].radius * 3 * u * t * t +
                                    cp[3].radius * t * t * t;
                    // Thin hair: a half-pixel-wide footprint whose opacity carries the coverage.
                    const float rr = std::max(r, 0.5f), alpha = std::min(1.0f, r / rr) * (0.5f / float(n) * len);
                    const float f = (float(s) + t) / float(g.segments[h]);
                    const float col[3] = {rc.r + (tc.r - rc.r) * f, rc.g + (tc.g - rc.g) * f, rc.b + (tc.b - rc.b) * f};
                    const int xa = std::max(0, int(std::floor(p.x - rr))), xb = std::min(W - 1, int(std::floor(p.x + rr)));
                    const int ya = std::max(y0, int(std::floor(p.y - rr))), yb = std::min(y1 - 1, int(std::floor(p.y + rr)));
                    for (int y = ya; y <= yb; ++y)
                        for (int x = xa; x <= xb; ++x) {
                            const float dx = float(x) + 0.5f - p.x, dy = float(y) + 0.5f - p.y;
                            const float d = std::sqrt(dx * dx + dy * dy);
                            const float cov = std::clamp(rr + 0.5f - d, 0.0f, 1.0f) * std::min(1.0f, alpha * 2.0f);
                            if (cov <= 0) continue;
                            float* o = &out.at(x, y, 0);
                            for (int ch = 0; ch < 3; ++ch) o[ch] += (col[ch] - o[ch]) * cov;
                            if (C == 4) o[3] += (1.0f - o[3]) * cov;
                        }
                }
            }
        }
    });
    return out;
}

}  // namespace pelt
