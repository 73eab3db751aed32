// The undercoat and the fur density (see fur_maps.hpp).
#include "render/fur_maps.hpp"

#include "pelt/parallel.hpp"
#include "render/basics.hpp"

namespace pelt::rendering {

namespace {

void box_blur(Image& img, int r) {
    const int W = img.width(), H = img.height(), C = img.channels();
    Image tmp(W, H, C);
    for (int pass = 0; pass < 2; ++pass) {
        const Image& src = pass == 0 ? img : tmp;
        Image& dst = pass == 0 ? tmp : img;
        parallel_ranges(std::size_t(pass == 0 ? H : W), 16, [&](std::size_t b, std::size_t e, std::size_t) {
            for (std::size_t line = b; line < e; ++line) {
                const int n = pass == 0 ? W : H;
                for (int i = 0; i < n; ++i)
                    for (int c = 0; c < C; ++c) {
                        float sum = 0;
                        for (int k = std::max(0, i - r); k <= std::min(n - 1, i + r); ++k)
                            sum += pass == 0 ? src.at(k, int(line), c) : src.at(int(line), k, c);
                        (pass == 0 ? dst.at(i, int(line), c) : dst.at(int(line), i, c)) = sum / float(2 * r + 1);
                    }
            }
        });
    }
}

// Control point v's radius as grown: the groom's, or with `held` (a scene that holds the groom
// widened in place, RenderReuse) the radius it kept.
inline float grown_radius(const Groom& g, const RayScene* held, std::uint32_t v) {
    return held ? held->grown_radius(v) : g.points[v].radius;
}

}  // namespace

Undercoat make_undercoat(const Groom& g, int W, int H, const std::vector<std::uint8_t>& wanted, const RayScene* held) {
    Undercoat u;
    for (std::uint8_t w : wanted) u.any = u.any || w;
    if (!u.any) return u;
    u.colour = Image(W, H, 4, 0.0f);
    for (std::size_t h = 0; h < g.size(); ++h) {
        if (g.layer[h] >= wanted.size() || !wanted[g.layer[h]]) continue;
        const HairPoint& root = g.points[g.first[h]];
        const HairPoint& tip = g.points[g.first[h] + 3u * g.segments[h]];
        const int x = int(std::floor(root.x)), y = int(std::floor(root.y));
        if (x < 0 || y < 0 || x >= W || y >= H) continue;
        const float projected = std::hypot(tip.x - root.x, tip.y - root.y);
        const float r0 = grown_radius(g, held, g.first[h]), r1 = grown_radius(g, held, g.first[h] + 3u * g.segments[h]);
        const float area = (r0 + r1) * std::max(projected, 2.0f * r0);
        const Rgb c = unpack(g.root_colour[h]) + unpack(g.tip_colour[h]);
        float* p = &u.colour.at(x, y, 0);
        p[0] += 0.5f * c.r * area;
        p[1] += 0.5f * c.g * area;
        p[2] += 0.5f * c.b * area;
        p[3] += area;
    }
    for (int k = 0; k < 3; ++k) box_blur(u.colour, 2);
    for (std::size_t i = 0; i < u.colour.pixel_count(); ++i) {
        float* p = u.colour.data() + i * 4;
        if (p[3] > 1e-6f) {
            p[0] /= p[3];
            p[1] /= p[3];
            p[2] /= p[3];
        } else {
            p[0] = p[1] = p[2] = p[3] = 0.0f;  // exactly nothing where no fur is near
        }
        p[3] = std::min(1.0f, 4.0f * p[3]);
    }
    return u;
}

// The number of hair layers over each pixel: each cubic segment's projected area (its two end
// widths times its projected length) added at its midpoint's pixel, box-blurred three times over
// 2 px. What the dual fit's factors follow (dense fur keeps more of its scattered light).
Image fur_density(const Groom& g, int W, int H, const RayScene* held) {
    Image d(W, H, 1, 0.0f);
    for (std::size_t h = 0; h < g.size(); ++h)
        for (int s = 0; s < g.segments[h]; ++s) {
            const std::uint32_t ia = g.first[h] + 3u * s, ib = ia + 3u;
            const HairPoint& a = g.points[ia];
            const HairPoint& b = g.points[ib];
            const int x = int(std::floor(0.5f * (a.x + b.x))), y = int(std::floor(0.5f * (a.y + b.y)));
            if (x < 0 || y < 0 || x >= W || y >= H) continue;
            const float ra = grown_radius(g, held, ia), rb = grown_radius(g, held, ib);
            d.at(x, y) += (ra + rb) * std::max(std::hypot(b.x - a.x, b.y - a.y), ra + rb);
        }
    for (int k = 0; k < 3; ++k) box_blur(d, 2);
    return d;
}

}  // namespace pelt::rendering
