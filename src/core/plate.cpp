#include "pelt/plate.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

#include "pelt/parallel.hpp"
#include "pelt/render.hpp"
#include "random.hpp"

#include <pmmintrin.h>
#include <xmmintrin.h>

namespace pelt {

namespace {

// As the renderer's tiles run: denormals flushed, whichever worker thread a row lands on.
inline void flush_denormals() {
    _MM_SET_FLUSH_ZERO_MODE(_MM_FLUSH_ZERO_ON);
    _MM_SET_DENORMALS_ZERO_MODE(_MM_DENORMALS_ZERO_ON);
}

// A plane of floats (the measurement's luma and chroma).
struct Plane {
    int w = 0, h = 0;
    std::vector<float> v;
    Plane(int w_, int h_) : w(w_), h(h_), v(std::size_t(w_) * std::size_t(h_), 0.0f) {}
    float& at(int x, int y) { return v[std::size_t(y) * std::size_t(w) + std::size_t(x)]; }
    float at(int x, int y) const { return v[std::size_t(y) * std::size_t(w) + std::size_t(x)]; }
};

// A Gaussian of `sigma`, cut at 3 sigma, normalised; {1} for sigma below 0.05.
std::vector<float> gaussian_kernel(float sigma) {
    if (!(sigma >= 0.05f)) return {1.0f};
    const int r = int(std::ceil(3.0f * sigma));
    std::vector<double> k(std::size_t(2 * r + 1));
    double sum = 0;
    for (int i = -r; i <= r; ++i) sum += k[std::size_t(i + r)] = std::exp(-0.5 * double(i) * i / (double(sigma) * sigma));
    std::vector<float> out(k.size());
    for (std::size_t i = 0; i < k.size(); ++i) out[i] = float(k[i] / sum);
    return out;
}

// A rectangle of pixels, [x0, x1) x [y0, y1).
struct Rect {
    int x0, y0, x1, y1;
    int w() const { return x1 - x0; }
    int h() const { return y1 - y0; }
    Rect grown(int m, int W, int H) const { return {std::max(0, x0 - m), std::max(0, y0 - m), std::min(W, x1 + m), std::min(H, y1 + m)}; }
};

// A separable Gaussian of `n` planes per pixel (`in` over `from`), for the pixels of `to`: along
// rows, then columns, each output summed in the same order whatever the rectangles (taps outside
// the W x H picture are left out; those inside it must lie in `from`), so a region gets the
// whole picture's bits.
std::vector<float> separable(const std::vector<float>& in, const Rect& from, int n, const std::vector<float>& k, const Rect& to,
                             int W, int H) {
    const int r = int(k.size() / 2);
    // One pass along x (down = false) or y: `dst` over `dst_rect` from `src` over `src_rect`.
    auto pass = [&](const std::vector<float>& src, const Rect& src_rect, const Rect& dst_rect, bool down) {
        std::vector<float> dst(std::size_t(dst_rect.w()) * std::size_t(dst_rect.h()) * std::size_t(n), 0.0f);
        const int extent = down ? H : W;
        parallel_ranges(std::size_t(dst_rect.h()), 32, [&](std::size_t j0, std::size_t j1, std::size_t) {
            flush_denormals();
            for (int y = dst_rect.y0 + int(j0); y < dst_rect.y0 + int(j1); ++y)
                for (int x = dst_rect.x0; x < dst_rect.x1; ++x) {
                    float* o = &dst[(std::size_t(y - dst_rect.y0) * std::size_t(dst_rect.w()) + std::size_t(x - dst_rect.x0)) * n];
                    const int at = down ? y : x;
                    for (int t = std::max(-r, -at); t <= std::min(r, extent - 1 - at); ++t) {
                        const int sx = down ? x : x + t, sy = down ? y + t : y;
                        const float* q = &src[(std::size_t(sy - src_rect.y0) * std::size_t(src_rect.w()) + std::size_t(sx - src_rect.x0)) * n];
                        const float kt = k[std::size_t(t + r)];
                        for (int c = 0; c < n; ++c) o[c] += kt * q[c];
                    }
                }
        });
        return dst;
    };
    const Rect rows_rect{to.x0, std::max(0, to.y0 - r), to.x1, std::min(H, to.y1 + r)};
    return pass(pass(in, from, rows_rect, false), rows_rect, to, true);
}

// A Gaussian blur of a plane, the taps outside it left out and the rest renormalised: the
// separable pass above over (1, value), divided.
Plane blurred(const Plane& p, float sigma) {
    const Rect all{0, 0, p.w, p.h};
    std::vector<float> in(p.v.size() * 2);
    for (std::size_t i = 0; i < p.v.size(); ++i) in[2 * i] = 1.0f, in[2 * i + 1] = p.v[i];
    const std::vector<float> s = separable(in, all, 2, gaussian_kernel(sigma), all, p.w, p.h);
    Plane o(p.w, p.h);
    for (std::size_t i = 0; i < o.v.size(); ++i) o.v[i] = s[2 * i + 1] / s[2 * i];
    return o;
}

float percentile(std::vector<float> v, double q) {
    if (v.empty()) return 0.0f;
    const std::size_t i = std::min(v.size() - 1, std::size_t(q * double(v.size() - 1) + 0.5));
    std::nth_element(v.begin(), v.begin() + std::ptrdiff_t(i), v.end());
    return v[i];
}

inline float gradient(const Plane& p, int x, int y, float& gx, float& gy) {
    gx = 0.5f * (p.at(x + 1, y) - p.at(x - 1, y));
    gy = 0.5f * (p.at(x, y + 1) - p.at(x, y - 1));
    return std::sqrt(gx * gx + gy * gy);
}

// How blurred a plane's sharpest edges are, by re-blurring (Crete-Roffet, Dolmiere, Ladret and
// Nicolas, "The blur effect: perception and estimation with a new no-reference perceptual blur
// metric", SPIE 2007, made quantitative): the more an edge is blurred already, the less the same
// 1 px blur lowers the peak of its gradient. The median ratio rho of the two peaks on the
// gradient's ridge (non-maximum suppressed, its strongest 5 % above `least`, steps only), which
// sigma_for_rho turns into a sigma; 0 with fewer than `least_count` ridge pixels.
double ridge_rho(const Plane& p, const std::vector<std::uint8_t>& where, float least, std::size_t& count, std::size_t least_count = 64) {
    count = 0;
    const int W = p.w, H = p.h, b = 5;
    if (W <= 2 * b || H <= 2 * b) return 0.0;
    const Plane r = blurred(p, 1.0f);
    Plane g(W, H);
    std::vector<float> all;
    for (int y = 1; y < H - 1; ++y)
        for (int x = 1; x < W - 1; ++x) {
            float gx, gy;
            g.at(x, y) = gradient(p, x, y, gx, gy);
            if (y >= b && x >= b && y < H - b && x < W - b && where[std::size_t(y) * W + x] && g.at(x, y) >= least)
                all.push_back(g.at(x, y));
        }
    if (all.size() < least_count) return 0.0;
    const float t = std::max(least, percentile(all, 0.95));
    std::vector<float> rho;
    for (int y = b; y < H - b; ++y)
        for (int x = b; x < W - b; ++x) {
            const float m = g.at(x, y);
            if (m < t || !where[std::size_t(y) * W + x]) continue;
            float gx, gy;
            gradient(p, x, y, gx, gy);
            // Across the edge: the gradient's direction rounded to the 8 neighbours.
            const int dx = std::abs(gx) > 0.4142f * std::abs(gy) ? (gx > 0 ? 1 : -1) : 0;
            const int dy = std::abs(gy) > 0.4142f * std::abs(gx) ? (gy > 0 ? 1 : -1) : 0;
            if (m < g.at(x + dx, y + dy) || m < g.at(x - dx, y - dy)) continue;
            // An edge, not a line: the plane steps across it (a thin strand's flanks, whose
            // gradient peaks as 1 / sigma^2, would read as sharper than they are).
            const float step = (p.at(x + 3 * dx, y + 3 * dy) - p.at(x - 3 * dx, y - 3 * dy)) * (float(dx) * gx + float(dy) * gy) / m;
            if (step < 1.6f * m) continue;
            float rx, ry;
            const float mr = gradient(r, x, y, rx, ry);
            rho.push_back(std::clamp(mr / m, 0.0f, 0.999f));
        }
    count = rho.size();
    if (rho.size() < least_count) return 0.0;
    const double q = percentile(rho, 0.5);
    return q;
}

// The ratio ridge_rho measures on a disk whose edge is a Gaussian step of `sigma`, sampled at the
// pixels' centres (a disk: every orientation of edge, as a photo's), tabulated once for 0 to 4 px
// by 0.05 and inverted: the same code measures the model and the photo, so its sampling and its
// orientations' differences cancel.
float sigma_for_rho(double rho) {
    static const std::vector<double> table = [] {
        std::vector<double> t;
        constexpr int n = 128;
        const std::vector<std::uint8_t> all(std::size_t(n) * n, 1);
        for (int i = 0; i <= 80; ++i) {
            const double sigma = 0.05 * i;
            Plane d(n, n);
            for (int y = 0; y < n; ++y)
                for (int x = 0; x < n; ++x) {
                    const double dist = 40.0 - std::hypot(x + 0.5 - 0.5 * n - 0.23, y + 0.5 - 0.5 * n - 0.37);
                    d.at(x, y) = float(0.2 + 0.5 * (sigma > 0 ? 0.5 * std::erfc(-dist / (sigma * std::sqrt(2.0))) : dist > 0 ? 1.0 : 0.0));
                }
            std::size_t count = 0;
            t.push_back(ridge_rho(d, all, 0.02f, count, 8));
        }
        // Monotone, as rho is in sigma (a sampled step's noise-free ratio can dip at the start).
        for (std::size_t i = 1; i < t.size(); ++i) t[i] = std::max(t[i], t[i - 1]);
        return t;
    }();
    if (!(rho > table.front())) return 0.0f;
    for (std::size_t i = 1; i < table.size(); ++i)
        if (rho <= table[i]) return float(0.05 * (double(i - 1) + (rho - table[i - 1]) / std::max(1e-12, table[i] - table[i - 1])));
    return 4.0f;
}

float edge_sigma(const Plane& p, const std::vector<std::uint8_t>& where, float least, std::size_t& count) {
    const double q = ridge_rho(p, where, least, count);
    return count >= 64 ? sigma_for_rho(q) : 0.0f;
}

// Immerkaer's Laplacian difference ("Fast noise variance estimation", CVIU 1996): |I * N| with N
// the difference of two Laplacians, which cancels every plane and ramp; sqrt(pi / 2) / 6 times its
// mean is the std of white noise.
inline float laplacian_difference(const Plane& p, int x, int y) {
    return std::abs(4.0f * p.at(x, y) - 2.0f * (p.at(x - 1, y) + p.at(x + 1, y) + p.at(x, y - 1) + p.at(x, y + 1)) +
                    (p.at(x - 1, y - 1) + p.at(x + 1, y - 1) + p.at(x - 1, y + 1) + p.at(x + 1, y + 1)));
}
constexpr int kGrainBlock = 8;
// Per 8 x 8 block of a plane (its interior), the mean |I * N|: texture raises a block, grain
// raises every block alike.
std::vector<float> block_noise(const Plane& p) {
    const int bw = (p.w - 2) / kGrainBlock, bh = (p.h - 2) / kGrainBlock;
    std::vector<float> out(std::size_t(std::max(0, bw)) * std::size_t(std::max(0, bh)), 0.0f);
    for (int by = 0; by < bh; ++by)
        for (int bx = 0; bx < bw; ++bx) {
            double sum = 0;
            for (int y = 1 + by * kGrainBlock; y < 1 + (by + 1) * kGrainBlock; ++y)
                for (int x = 1 + bx * kGrainBlock; x < 1 + (bx + 1) * kGrainBlock; ++x) sum += laplacian_difference(p, x, y);
            out[std::size_t(by) * std::size_t(bw) + std::size_t(bx)] = float(sum / (kGrainBlock * kGrainBlock));
        }
    return out;
}
// The grain's std from the blocks in `quiet`: their median, scaled to a std (Immerkaer), and
// divided by where the median of the quietest tenth of pure noise's blocks falls against their
// mean (0.75, measured on Gaussian noise: the test on known grain holds it).
float quiet_noise(const std::vector<float>& blocks, const std::vector<std::size_t>& quiet) {
    std::vector<float> v;
    for (std::size_t i : quiet) v.push_back(blocks[i]);
    return v.empty() ? 0.0f : float(std::sqrt(3.14159265358979 / 2.0) / 6.0 * percentile(v, 0.5) / 0.75);
}

// The sRGB-encoded value's slope in linear light: d linear / d encoded.
inline float srgb_slope(float v) {
    v = std::max(v, 0.0f);
    return v <= 0.04045f ? 1.0f / 12.92f : (2.4f / 1.055f) * std::pow((v + 0.055f) / 1.055f, 1.4f);
}

// A fixed field of unit-variance noise, bounded to +-3: the sum of three uniforms per pixel and
// channel, hashed from the position alone.
inline float grain_at(int x, int y, int c) {
    const std::uint64_t h = mix64((std::uint64_t(std::uint32_t(x)) << 32 | std::uint32_t(y)) ^ (0x5be1a7e0ull * std::uint64_t(c + 1)));
    const float u0 = float(h & 0xfffff), u1 = float((h >> 20) & 0xfffff), u2 = float((h >> 40) & 0xfffff);
    return ((u0 + u1 + u2) * (1.0f / 1048576.0f) - 1.5f) * 2.0f;
}

}  // namespace

PlateOptics measure_plate(const Image& photo, const Image* focus) {
    PlateOptics o;
    const int W = photo.width(), H = photo.height(), C = photo.channels();
    if (photo.empty() || C < 3) return o;
    // BT.601 luma and chroma of the sRGB-encoded colour, as a JPEG codes it.
    Plane y(W, H), cb(W, H), cr(W, H);
    parallel_ranges(std::size_t(H), 64, [&](std::size_t y0, std::size_t y1, std::size_t) {
        for (int j = int(y0); j < int(y1); ++j)
            for (int i = 0; i < W; ++i) {
                const float* p = photo.pixel(i, j);
                const float a = C == 4 && p[3] > 0.0f ? p[3] : 1.0f;
                const float r = linear_to_srgb(p[0] / a), g = linear_to_srgb(p[1] / a), b = linear_to_srgb(p[2] / a);
                const float l = 0.299f * r + 0.587f * g + 0.114f * b;
                y.at(i, j) = l;
                cb.at(i, j) = (b - l) * 0.564334f;
                cr.at(i, j) = (r - l) * 0.713267f;
            }
    });
    std::vector<std::uint8_t> where(std::size_t(W) * H, 1);
    if (focus && focus->same_size(photo) && focus->channels() >= 1) {
        std::size_t n = 0;
        for (int j = 0; j < H; ++j)
            for (int i = 0; i < W; ++i) n += where[std::size_t(j) * W + i] = focus->at(i, j) >= 0.5f;
        if (n == 0) std::fill(where.begin(), where.end(), 1);
    }
    o.blur_px = edge_sigma(y, where, 0.02f, o.edges);
    if (o.edges >= 64) {
        std::size_t nb = 0, nr = 0;
        const float sb = edge_sigma(cb, where, 0.01f, nb), sr = edge_sigma(cr, where, 0.01f, nr);
        o.chroma_edges = nb + nr;
        if (o.chroma_edges >= 128) {
            const float s = float((double(sb) * double(nb) + double(sr) * double(nr)) / double(o.chroma_edges));
            o.chroma_blur_px = std::sqrt(std::max(0.0f, s * s - o.blur_px * o.blur_px));
        }
    }
    // The grain: over the quietest tenth of the luma's 8 x 8 blocks (the flattest parts of the
    // picture, where texture does not pass for grain), in luma and in the same blocks' chroma.
    {
        const std::vector<float> by = block_noise(y), bb = block_noise(cb), br = block_noise(cr);
        std::vector<std::size_t> order(by.size());
        for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
        const std::size_t n = order.size() / 10;
        std::nth_element(order.begin(), order.begin() + std::ptrdiff_t(n), order.end(),
                         [&](std::size_t a, std::size_t b) { return by[a] < by[b] || (by[a] == by[b] && a < b); });
        order.resize(n);
        o.flat = n * kGrainBlock * kGrainBlock;
        o.grain = quiet_noise(by, order);
        o.chroma_grain = 0.5f * (quiet_noise(bb, order) + quiet_noise(br, order));
    }
    return o;
}

float plate_luma_sigma(const PlateOptics& p) {
    const float s2 = p.blur_px * p.blur_px - kRenderEdgeSigma * kRenderEdgeSigma;
    return s2 > 0.0025f ? std::sqrt(s2) : 0.0f;  // below 0.05 px: as rendered
}

int plate_margin(const PlateOptics& p) {
    return int(gaussian_kernel(plate_luma_sigma(p)).size() / 2 + gaussian_kernel(p.chroma_blur_px).size() / 2);
}

void match_plate(Image& fur, Image& composite, const PixelRegion& region, const PlateOptics& plate) {
    const int W = fur.width(), H = fur.height();
    if (fur.empty() || fur.channels() != 4 || !composite.same_size(fur) || composite.channels() != 4) return;
    const PixelRegion rg = region.empty() ? PixelRegion{0, 0, W, H} : region;
    const std::vector<float> kl = gaussian_kernel(plate_luma_sigma(plate)), kx = gaussian_kernel(plate.chroma_blur_px);
    const int rl = int(kl.size() / 2), rx = int(kx.size() / 2);
    // The optics first, in linear light as a lens blurs: the fur's premultiplied colour and its
    // coverage, blurred alike; their ratio is the colour of the fur around a pixel, weighted by
    // how much fur there is (the photo behind the fur plays no part, and the coverage, which
    // says where the photo shows through, stays as rendered). Then the encoding: the chroma of
    // that colour (BT.601 Cb and Cr of its sRGB-encoded values, as a JPEG codes it) blurred
    // again by the plate's colour resolution, weighted by the fur's coverage.
    const Rect target{rg.x, rg.y, rg.x + rg.width, rg.y + rg.height};
    const Rect mid = target.grown(rx, W, H), outer = mid.grown(rl, W, H);
    std::vector<float> src(std::size_t(outer.w()) * std::size_t(outer.h()) * 4);
    for (int y = outer.y0; y < outer.y1; ++y)
        std::copy_n(fur.pixel(outer.x0, y), std::size_t(outer.w()) * 4, &src[std::size_t(y - outer.y0) * std::size_t(outer.w()) * 4]);
    // Plane 0 of each pass is the weight: the coverage (a linear RGBA pixel reordered as a, r, g, b).
    for (std::size_t i = 0; i < src.size(); i += 4) std::rotate(&src[i], &src[i + 3], &src[i + 4]);
    const std::vector<float> lens = separable(src, outer, 4, kl, mid, W, H);
    // Per mid pixel: its own coverage a, and a * (Y', Cb, Cr) of the lens-blurred colour.
    std::vector<float> coded(std::size_t(mid.w()) * std::size_t(mid.h()) * 4, 0.0f);
    parallel_ranges(std::size_t(mid.h()), 32, [&](std::size_t j0, std::size_t j1, std::size_t) {
        flush_denormals();
        for (int y = mid.y0 + int(j0); y < mid.y0 + int(j1); ++y)
            for (int x = mid.x0; x < mid.x1; ++x) {
                const std::size_t i = (std::size_t(y - mid.y0) * std::size_t(mid.w()) + std::size_t(x - mid.x0)) * 4;
                const float a = fur.at(x, y, 3), wsum = lens[i];
                if (!(a > 0.0f) || !(wsum > 0.0f)) continue;
                const float r = linear_to_srgb(std::max(0.0f, lens[i + 1] / wsum)), g = linear_to_srgb(std::max(0.0f, lens[i + 2] / wsum)),
                            b = linear_to_srgb(std::max(0.0f, lens[i + 3] / wsum));
                const float l = 0.299f * r + 0.587f * g + 0.114f * b;
                coded[i] = a, coded[i + 1] = a * l, coded[i + 2] = a * (b - l) * 0.564334f, coded[i + 3] = a * (r - l) * 0.713267f;
            }
    });
    const std::vector<float> colour = rx > 0 ? separable(coded, mid, 4, kx, target, W, H) : std::vector<float>{};
    const float gy = plate.grain, gc = plate.chroma_grain;
    parallel_ranges(std::size_t(rg.height), 32, [&](std::size_t j0, std::size_t j1, std::size_t) {
        flush_denormals();
        for (int yy = rg.y + int(j0); yy < rg.y + int(j1); ++yy)
            for (int xx = rg.x; xx < rg.x + rg.width; ++xx) {
                float* f = fur.pixel(xx, yy);
                const float a = f[3];
                if (!(a > 0.0f)) continue;
                const float* own = &coded[(std::size_t(yy - mid.y0) * std::size_t(mid.w()) + std::size_t(xx - mid.x0)) * 4];
                if (!(own[0] > 0.0f)) continue;
                const float ly = own[1] / own[0];
                float cb = own[2] / own[0], cr = own[3] / own[0];
                if (rx > 0) {
                    const float* c = &colour[(std::size_t(yy - rg.y) * std::size_t(rg.width) + std::size_t(xx - rg.x)) * 4];
                    if (c[0] > 0.0f) cb = c[2] / c[0], cr = c[3] / c[0];
                }
                const float enc_rgb[3] = {ly + 1.402f * cr, ly - 0.344136f * cb - 0.714136f * cr, ly + 1.772f * cb};
                float out[3];
                for (int c = 0; c < 3; ++c) out[c] = srgb_to_linear(std::max(0.0f, enc_rgb[c])) * a;
                float* o = composite.pixel(xx, yy);
                if (gy > 0.0f || gc > 0.0f) {
                    // The plate's grain in sRGB-encoded values (BT.601's inverse for its chroma),
                    // turned into linear light at the pixel's own brightness, on the fur's share.
                    const float ny = gy * grain_at(xx, yy, 0), nb = gc * grain_at(xx, yy, 1), nr = gc * grain_at(xx, yy, 2);
                    const float enc[3] = {ny + 1.402f * nr, ny - 0.344136f * nb - 0.714136f * nr, ny + 1.772f * nb};
                    for (int c = 0; c < 3; ++c) out[c] += a * enc[c] * srgb_slope(linear_to_srgb(std::max(0.0f, o[c] - f[c] + out[c])));
                }
                for (int c = 0; c < 3; ++c) {
                    out[c] = std::max(0.0f, out[c]);
                    o[c] = std::max(0.0f, o[c] + (out[c] - f[c]));
                    f[c] = out[c];
                }
            }
    });
}

}  // namespace pelt
