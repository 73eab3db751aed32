// Growing hair over the depth surface. See pelt/groom.hpp.
//
// The hair model is the paper's Eq. 2: p'' = g l, p(0) = h, p'(0) = l (d + r) / |d + r|, with d the
// initial direction (the surface normal blended toward the stroke or gravity direction by the
// flatness), r a random vector with |r| <= randomness, integrated by explicit Euler with step dt.
// For constant acceleration the Euler recurrence has a closed form: with t = k dt,
//   p_k = h + (v0 - A dt / 2) t + (A / 2) t^2,     v0 = l (d + r) / |d + r|,  A = g l,
// a parabola in t, which a single cubic Bezier represents exactly. Pelt evaluates that closed form
// (equal to stepping, up to rounding; tested) and rescales the curve about its root so its arc
// length is the hair's length. Clumping blends the hair toward its clump's guide with a weight
// linear in t, which keeps the curve a cubic polynomial (still one exact Bezier). Curl adds a helix;
// that curve is sampled at the Euler steps and fitted by cubics within the fit tolerance.
#include "pelt/groom.hpp"

#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <string>

#include "pelt/error.hpp"
#include "random.hpp"

namespace pelt {

// ------------------------------------------------------------------------------------------------
// Groom arrays

std::size_t Groom::segment_count() const {
    std::size_t n = 0;
    for (std::uint8_t s : segments) n += s;
    return n;
}

std::size_t Groom::bytes() const {
    return points.capacity() * sizeof(HairPoint) + first.capacity() * 4 + segments.capacity() + normal.capacity() * 4 +
           root_colour.capacity() * 4 + tip_colour.capacity() * 4 + seed.capacity() * 4 + layer.capacity() * 2 +
           source.capacity() * 4;
}

P3 Groom::root_normal(std::size_t h) const { return decode_normal(normal[h]); }
Rgb Groom::root_rgb(std::size_t h) const { return unpack_colour(root_colour[h]); }
void Groom::set_sheen(std::size_t h, float s) {
    const std::uint32_t dim = std::uint32_t(std::lround(255.0f * (1.0f - std::clamp(s, 0.0f, 1.0f))));
    root_colour[h] = (root_colour[h] & 0x00ffffffu) | (dim << 24);
}
Rgb Groom::tip_rgb(std::size_t h) const { return unpack_colour(tip_colour[h]); }

Cubic Groom::segment(std::size_t h, int s) const {
    Cubic c;
    for (int k = 0; k < 4; ++k) {
        const HairPoint& p = points[first[h] + std::size_t(3 * s + k)];
        c.b[k] = {p.x, p.y, p.z};
    }
    return c;
}

float Groom::length(std::size_t h) const {
    float l = 0;
    for (int s = 0; s < segments[h]; ++s) l += segment(h, s).arc_length();
    return l;
}

void Groom::clear() { *this = Groom(); }

void Groom::append(const Groom& o) {
    const std::uint32_t base = std::uint32_t(points.size());
    points.insert(points.end(), o.points.begin(), o.points.end());
    const std::size_t n0 = first.size();
    first.insert(first.end(), o.first.begin(), o.first.end());
    for (std::size_t i = n0; i < first.size(); ++i) first[i] += base;
    segments.insert(segments.end(), o.segments.begin(), o.segments.end());
    normal.insert(normal.end(), o.normal.begin(), o.normal.end());
    root_colour.insert(root_colour.end(), o.root_colour.begin(), o.root_colour.end());
    tip_colour.insert(tip_colour.end(), o.tip_colour.begin(), o.tip_colour.end());
    seed.insert(seed.end(), o.seed.begin(), o.seed.end());
    layer.insert(layer.end(), o.layer.begin(), o.layer.end());
    source.insert(source.end(), o.source.begin(), o.source.end());
}

void Groom::reserve_more(std::size_t hairs, std::size_t more_points) {
    const std::size_t n = size() + hairs;
    points.reserve(points.size() + more_points);
    first.reserve(n);
    segments.reserve(n);
    normal.reserve(n);
    root_colour.reserve(n);
    tip_colour.reserve(n);
    seed.reserve(n);
    layer.reserve(n);
    source.reserve(n);
}

void Groom::truncate(std::size_t n) {
    if (n >= size()) return;
    // The kept hairs' points must all lie before the removed ones' (as append and growth lay
    // them out); if they do not, a filter keeps exactly them.
    std::size_t kept_end = 0, gone_start = points.size();
    for (std::size_t h = 0; h < n; ++h) kept_end = std::max<std::size_t>(kept_end, first[h] + 3u * segments[h] + 1u);
    for (std::size_t h = n; h < size(); ++h) gone_start = std::min<std::size_t>(gone_start, first[h]);
    if (kept_end > gone_start) {
        std::vector<std::uint8_t> keep(size(), 0);
        std::fill(keep.begin(), keep.begin() + std::ptrdiff_t(n), std::uint8_t(1));
        filter(keep);
        return;
    }
    points.resize(kept_end);
    first.resize(n);
    segments.resize(n);
    normal.resize(n);
    root_colour.resize(n);
    tip_colour.resize(n);
    seed.resize(n);
    layer.resize(n);
    source.resize(n);
}

void Groom::filter(const std::vector<std::uint8_t>& keep) { *this = filtered(keep); }

Groom Groom::filtered(const std::vector<std::uint8_t>& keep) const {
    Groom out;
    std::size_t n = 0, np = 0;
    for (std::size_t h = 0; h < size(); ++h)
        if (keep[h]) {
            ++n;
            np += 3u * segments[h] + 1u;
        }
    out.points.reserve(np);
    for (auto* v : {&out.first, &out.normal, &out.root_colour, &out.tip_colour, &out.seed, &out.source}) v->reserve(n);
    out.segments.reserve(n);
    out.layer.reserve(n);
    for (std::size_t h = 0; h < size(); ++h) {
        if (!keep[h]) continue;
        out.first.push_back(std::uint32_t(out.points.size()));
        out.points.insert(out.points.end(), points.begin() + first[h], points.begin() + first[h] + 3 * segments[h] + 1);
        out.segments.push_back(segments[h]);
        out.normal.push_back(normal[h]);
        out.root_colour.push_back(root_colour[h]);
        out.tip_colour.push_back(tip_colour[h]);
        out.seed.push_back(seed[h]);
        out.layer.push_back(layer[h]);
        out.source.push_back(source[h]);
    }
    return out;
}

// Octahedral normal encoding (Cigolle et al. 2014, "A survey of efficient representations for
// independent unit vectors").
std::uint32_t encode_normal(P3 n) {
    const float l1 = std::fabs(n.x) + std::fabs(n.y) + std::fabs(n.z);
    float u = n.x / l1, v = n.y / l1;
    if (n.z < 0) {
        const float pu = u, pv = v;
        u = (1.0f - std::fabs(pv)) * (pu >= 0 ? 1.0f : -1.0f);
        v = (1.0f - std::fabs(pu)) * (pv >= 0 ? 1.0f : -1.0f);
    }
    auto q = [](float x) { return std::uint32_t(std::lround((std::clamp(x, -1.0f, 1.0f) * 0.5f + 0.5f) * 65535.0f)); };
    return q(u) | (q(v) << 16);
}

P3 decode_normal(std::uint32_t e) {
    float u = float(e & 0xffffu) / 65535.0f * 2.0f - 1.0f;
    float v = float(e >> 16) / 65535.0f * 2.0f - 1.0f;
    const float z = 1.0f - std::fabs(u) - std::fabs(v);
    if (z < 0) {
        const float pu = u, pv = v;
        u = (1.0f - std::fabs(pv)) * (pu >= 0 ? 1.0f : -1.0f);
        v = (1.0f - std::fabs(pu)) * (pv >= 0 ? 1.0f : -1.0f);
    }
    return normalize({u, v, z});
}

std::uint32_t pack_colour(Rgb c) {
    return std::uint32_t(linear_to_srgb8(c.r)) | (std::uint32_t(linear_to_srgb8(c.g)) << 8) | (std::uint32_t(linear_to_srgb8(c.b)) << 16);
}

Rgb unpack_colour(std::uint32_t c) {
    return {srgb8_to_linear(c & 0xff), srgb8_to_linear((c >> 8) & 0xff), srgb8_to_linear((c >> 16) & 0xff)};
}

// ------------------------------------------------------------------------------------------------
// Surface

Surface::Surface(const Image& depth) : depth_(&depth), w_(depth.width()), h_(depth.height()) {
    if (depth.channels() != 1 || depth.width() < 2 || depth.height() < 2)
        throw UsageError("groom: the depth map must be a 1-channel image of at least 2x2 pixels");
}

P3 Surface::vertex_normal(int i, int j) const {
    const int il = std::max(i - 1, 0), ir = std::min(i + 1, w_ - 1);
    const int ju = std::max(j - 1, 0), jd = std::min(j + 1, h_ - 1);
    const float dzdx = (z(ir, j) - z(il, j)) / float(ir - il);
    const float dzdy = (z(i, jd) - z(i, ju)) / float(jd - ju);
    return normalize({-dzdx, -dzdy, 1.0f});
}

float Surface::height_at(float x, float y) const {
    // Pixel centres at i + 0.5: the cell (i, j) spans [i + 0.5, i + 1.5).
    const float gx = std::clamp(x - 0.5f, 0.0f, float(w_ - 1)), gy = std::clamp(y - 0.5f, 0.0f, float(h_ - 1));
    const int i = std::min(int(gx), w_ - 2), j = std::min(int(gy), h_ - 2);
    const float u = gx - float(i), v = gy - float(j);
    // Triangles (00, 10, 11) below the diagonal (u >= v) and (00, 11, 01) above it.
    const float z00 = z(i, j), z10 = z(i + 1, j), z01 = z(i, j + 1), z11 = z(i + 1, j + 1);
    if (u >= v) return z00 + u * (z10 - z00) + v * (z11 - z10);
    return z00 + v * (z01 - z00) + u * (z11 - z01);
}

P3 Surface::lift(P3 n, float dx, float dy) {
    // t = (dx, dy, dz) with t . n = 0.
    const float nz = std::max(n.z, 0.05f);
    const P3 t{dx, dy, -(n.x * dx + n.y * dy) / nz};
    if (length(t) < 1e-9f) {
        const P3 any = std::fabs(n.x) < 0.9f ? P3{1, 0, 0} : P3{0, 1, 0};
        return normalize(cross(n, cross(any, n)));
    }
    return normalize(t);
}

namespace {

inline Rgb operator*(Rgb a, float k) { return {a.r * k, a.g * k, a.b * k}; }

inline std::uint64_t key(std::uint64_t a, std::uint64_t b) { return mix64(a ^ mix64(b + 0x632be59bd9b4e019ull)); }

// A random vector uniformly inside the ball of radius r (rejection from the cube: 1.9 tries on
// average, cheaper than the trigonometry of a direct method).
P3 random_in_ball(Rng& rng, float r) {
    for (;;) {
        const P3 v{2.0f * rng.uniform() - 1.0f, 2.0f * rng.uniform() - 1.0f, 2.0f * rng.uniform() - 1.0f};
        if (dot(v, v) <= 1.0f) return v * r;
    }
}

inline float smoothstep(float a, float b, float x) {
    const float t = std::clamp((x - a) / (b - a), 0.0f, 1.0f);
    return t * t * (3.0f - 2.0f * t);
}

// ------------------------------------------------------------------------------------------------
// One hair

struct HairSpec {
    P3 root, normal;
    P3 tangent;           // unit, in the tangent plane: where flatness leans the hair
    float flatness = -1;  // >= 0: this hair's flatness instead of the parameters' (a leaning pen)
    P3 accel_dir;         // unit direction of g (strength in params.gravity)
    float length;         // after variation, modulation and pressure
    float base_length;    // before the per-hair variation (clump guides use it)
    float dir_x, dir_y;   // image direction the tangent was lifted from (clump guides lift it too)
    float width;          // root width, px
    Rgb root_colour, tip_colour;
    std::uint32_t seed;
    float luminance = 1.0f;  // the per-hair brightness variation
};

struct Scratch {
    std::vector<P3> samples, control;
    std::vector<float> params;
};

// The parabola of Eq. 2 for a hair with random vector r: returns polynomial coefficients
// q(t) = h + b t + c t^2 (closed form of Euler stepping with step dt), rescaled to arc length l.
void parabola(const HairSpec& s, const HairParams& p, P3 r, float dt, P3& b, P3& c) {
    const float f = std::clamp(s.flatness >= 0.0f ? s.flatness : p.flatness, 0.0f, 1.0f);
    const P3 d = normalize(s.normal * (1.0f - f) + s.tangent * f);
    const P3 v0 = normalize(d + r) * s.length;
    const P3 A = s.accel_dir * (p.gravity * s.length);
    b = v0 - A * (0.5f * dt);
    c = A * 0.5f;
    const float len = cubic_from_polynomial(s.root, b, c, {0, 0, 0}).arc_length();
    if (len > 1e-9f) {
        const float k = s.length / len;
        b = b * k;
        c = c * k;
    }
}

// The clump guide nearest to (x, y): a jittered point of a grid of spacing `size`; `cell`, when
// given, receives the key of the grid cell it belongs to.
P3 clump_guide_root(float x, float y, float size, std::uint64_t clump_key, std::uint64_t* cell = nullptr) {
    const int gx = int(std::floor(x / size)), gy = int(std::floor(y / size));
    float best = std::numeric_limits<float>::max();
    P3 out{x, y, 0};
    for (int j = gy - 1; j <= gy + 1; ++j)
        for (int i = gx - 1; i <= gx + 1; ++i) {
            const std::uint64_t k = key(clump_key, (std::uint64_t(std::uint32_t(j)) << 32) | std::uint32_t(i));
            Rng rng(k);
            const float px = (float(i) + rng.uniform()) * size, py = (float(j) + rng.uniform()) * size;
            const float d = (px - x) * (px - x) + (py - y) * (py - y);
            if (d < best) {
                best = d;
                out = {px, py, 0};
                if (cell) *cell = k;
            }
        }
    return out;
}

// Grows one hair: appends its control points to `out` and returns its segment count.
int grow_hair(const HairSpec& s, const HairParams& p, const Surface& surface, std::uint64_t clump_key,
              const GroomOptions& opt, Scratch& scratch, std::vector<HairPoint>& out) {
    Rng rng(s.seed);
    const P3 r = random_in_ball(rng, std::max(0.0f, p.randomness));
    P3 b, c;
    parabola(s, p, r, opt.step, b, c);
    P3 a1 = b, a2 = c, a3{0, 0, 0};
    if (p.clumping > 0.0f) {
        // Tips are drawn toward the guide's: P = q + k t (G - q), a cubic polynomial.
        HairSpec g = s;
        const P3 gr = clump_guide_root(s.root.x, s.root.y, std::max(1.0f, p.clump_size), clump_key);
        g.root = {gr.x, gr.y, surface.height_at(gr.x, gr.y)};
        const int gi = std::clamp(int(gr.x), 0, surface.width() - 1), gj = std::clamp(int(gr.y), 0, surface.height() - 1);
        // The guide depends only on its own place and the clump's direction and length, so every
        // hair of the clump is drawn to the same tip.
        g.normal = surface.vertex_normal(gi, gj);
        g.tangent = Surface::lift(g.normal, s.dir_x, s.dir_y);
        g.accel_dir = length(s.accel_dir) > 0.0f ? g.tangent : P3{0, 0, 0};
        g.length = s.base_length;
        P3 gb, gc;
        parabola(g, p, {0, 0, 0}, opt.step, gb, gc);
        const float k = std::clamp(p.clumping, 0.0f, 1.0f);
        a1 = b + (g.root - s.root) * k;
        a2 = c + (gb - b) * k;
        a3 = (gc - c) * k;
    }
    const float r0 = 0.5f * s.width, taper = std::clamp(p.taper, 0.0f, 1.0f);
    auto radius = [&](float t) { return r0 * (1.0f - taper * t); };
    if (!(p.curl > 0.0f)) {
        const Cubic cu = cubic_from_polynomial(s.root, a1, a2, a3);
        for (int k = 0; k < 4; ++k) out.push_back({cu.b[k].x, cu.b[k].y, cu.b[k].z, radius(float(k) / 3.0f)});
        return 1;
    }
    // Curl: a helix around the initial direction, sampled at the Euler steps and fitted.
    const P3 d0 = normalize(a1);
    P3 e1 = cross(d0, s.normal);
    if (length(e1) < 1e-4f) e1 = cross(d0, std::fabs(d0.x) < 0.9f ? P3{1, 0, 0} : P3{0, 1, 0});
    e1 = normalize(e1);
    const P3 e2 = cross(d0, e1);
    const float phase = 6.2831853f * rng.uniform();
    const float R = std::max(0.0f, p.curl_radius) * s.length;
    const int n = std::max(2, int(std::lround(1.0f / std::max(opt.step, 1e-3f)))) + 1;
    scratch.samples.resize(std::size_t(n));
    for (int k = 0; k < n; ++k) {
        const float t = float(k) / float(n - 1);
        const float th = phase + 6.2831853f * p.curl * t;
        const P3 q = s.root + a1 * t + a2 * (t * t) + a3 * (t * t * t);
        scratch.samples[std::size_t(k)] =
            q + e1 * (R * (std::cos(th) - std::cos(phase))) + e2 * (R * (std::sin(th) - std::sin(phase)));
    }
    scratch.control = fit_cubics(scratch.samples, opt.fit_tolerance, std::clamp(opt.max_segments, 1, 255), &scratch.params);
    for (std::size_t k = 0; k < scratch.control.size(); ++k) {
        const P3& q = scratch.control[k];
        out.push_back({q.x, q.y, q.z, radius(scratch.params[k])});
    }
    return int((scratch.control.size() - 1) / 3);
}

// Where one chunk's hairs go: when every hair is one segment (4 points) straight into the groom's
// arrays at a place known from the counts, else into the chunk's own arrays, appended in chunk
// order afterwards. Either way the order of hairs is the order of the chunks.
class HairSink {
public:
    HairSink(Groom& g, std::size_t hair, std::size_t point, bool direct) : g_(g), h_(hair), p_(point), direct_(direct) {}
    void emit(const HairSpec& s, const std::vector<HairPoint>& pts, int segs, std::uint16_t layer, std::uint32_t source) {
        if (direct_) {
            std::copy(pts.begin(), pts.end(), g_.points.begin() + std::ptrdiff_t(p_));
            g_.first[h_] = std::uint32_t(p_);
            g_.segments[h_] = std::uint8_t(segs);
            g_.normal[h_] = encode_normal(s.normal);
            g_.root_colour[h_] = pack_colour(s.root_colour);
            g_.tip_colour[h_] = pack_colour(s.tip_colour);
            g_.seed[h_] = s.seed;
            g_.layer[h_] = layer;
            g_.source[h_] = source;
            ++h_;
            p_ += pts.size();
            return;
        }
        g_.first.push_back(std::uint32_t(g_.points.size()));
        g_.points.insert(g_.points.end(), pts.begin(), pts.end());
        g_.segments.push_back(std::uint8_t(segs));
        g_.normal.push_back(encode_normal(s.normal));
        g_.root_colour.push_back(pack_colour(s.root_colour));
        g_.tip_colour.push_back(pack_colour(s.tip_colour));
        g_.seed.push_back(s.seed);
        g_.layer.push_back(layer);
        g_.source.push_back(source);
    }

private:
    Groom& g_;
    std::size_t h_, p_;
    bool direct_;
};

void resize_groom(Groom& g, std::size_t hairs, std::size_t points) {
    g.points.resize(points);
    for (auto* v : {&g.first, &g.normal, &g.root_colour, &g.tip_colour, &g.seed, &g.source}) v->resize(hairs);
    g.segments.resize(hairs);
    g.layer.resize(hairs);
}

// Runs body(chunk, sink) for every chunk, with `counts[c]` hairs each, appending to `groom`.
template <class Body>
void generate(Groom& groom, const std::vector<std::uint64_t>& counts, bool single_segment, Body&& body) {
    std::uint64_t total = 0;
    std::vector<std::uint64_t> offset(counts.size());
    for (std::size_t c = 0; c < counts.size(); ++c) {
        offset[c] = total;
        total += counts[c];
    }
    const std::size_t base_h = groom.size(), base_p = groom.points.size();
    if (single_segment) {
        resize_groom(groom, base_h + total, base_p + 4 * total);
        for_each_chunk(counts.size(), [&](std::size_t c) {
            HairSink sink(groom, base_h + offset[c], base_p + 4 * offset[c], true);
            body(c, sink);
        });
        return;
    }
    std::vector<Groom> parts(counts.size());
    for_each_chunk(counts.size(), [&](std::size_t c) {
        Groom& g = parts[c];
        g.points.reserve(counts[c] * 7);
        for (auto* v : {&g.first, &g.normal, &g.root_colour, &g.tip_colour, &g.seed, &g.source}) v->reserve(counts[c]);
        g.segments.reserve(counts[c]);
        g.layer.reserve(counts[c]);
        HairSink sink(g, 0, 0, false);
        body(c, sink);
    });
    std::size_t np = 0;
    for (const Groom& g : parts) np += g.points.size();
    groom.points.reserve(base_p + np);
    for (auto* v : {&groom.first, &groom.normal, &groom.root_colour, &groom.tip_colour, &groom.seed, &groom.source})
        v->reserve(base_h + total);
    for (const Groom& g : parts) groom.append(g);
}

// Per-hair variation of length and colour (the photo's colour comes once the hair has grown:
// photo_colour_along).
void vary(HairSpec& s, const HairParams& p, Rng& rng) {
    s.length *= std::max(0.0f, 1.0f + std::clamp(p.length_variation, 0.0f, 2.0f) * (rng.uniform() - 0.5f));
    s.luminance = std::max(0.0f, 1.0f + std::clamp(p.luminance_variation, 0.0f, 2.0f) * (rng.uniform() - 0.5f));
    s.root_colour = p.root_colour * s.luminance;
    s.tip_colour = p.tip_colour * s.luminance;
}

// With photo_colour, a grown hair takes the photo's albedo along its own length: its root the
// colour of the pixel it roots in, its tip that of the pixel its tip lies over (the renderer runs
// the colour from root to tip), so the dark and light strands of the photo survive a re-groom.
// The parameters' root darkening (root / tip luminance) and the hair's brightness variation stay
// on top; photo_colour < 1 mixes with the parameters' colours.
// A stroke's hair on a layer without a matte (from_root) takes both colours where it roots: its
// tip may lie over something else (a beard stroke's tips over the lip), and no matte says where
// the fur's colours end.
void photo_colour_along(HairSpec& s, const HairParams& p, const std::vector<HairPoint>& pts, const LayerMaps& maps, bool from_root = false) {
    if (!(p.photo_colour > 0.0f) || !maps.albedo || pts.empty()) return;
    const Image& a = *maps.albedo;
    auto at = [&](const HairPoint& q) {
        const int x = std::clamp(int(std::floor(q.x)), 0, a.width() - 1), y = std::clamp(int(std::floor(q.y)), 0, a.height() - 1);
        const float* v = a.pixel(x, y);
        return Rgb{v[0], v[1], v[2]};
    };
    const float lt = std::max(1e-4f, luminance_of(p.tip_colour.r, p.tip_colour.g, p.tip_colour.b));
    const float dark = std::clamp(luminance_of(p.root_colour.r, p.root_colour.g, p.root_colour.b) / lt, 0.0f, 1.0f);
    const float k = std::clamp(p.photo_colour, 0.0f, 1.0f);
    const Rgb root = at(pts.front()) * dark, tip = at(from_root ? pts.front() : pts.back());
    auto mix = [&](Rgb a0, Rgb b0) { return Rgb{a0.r + (b0.r - a0.r) * k, a0.g + (b0.g - a0.g) * k, a0.b + (b0.b - a0.b) * k}; };
    s.root_colour = mix(p.root_colour, root) * s.luminance;
    s.tip_colour = mix(p.tip_colour, tip) * s.luminance;
}

// A triangle of cell (i, j): tri 0 = (00, 10, 11), tri 1 = (00, 11, 01).
struct Tri {
    int vi[3], vj[3];
};
inline Tri cell_triangle(int i, int j, int tri) {
    if (tri == 0) return {{i, i + 1, i + 1}, {j, j, j + 1}};
    return {{i, i + 1, i}, {j, j + 1, j + 1}};
}

inline float map_at(const Image* m, int i, int j) { return m ? std::clamp(m->at(i, j), 0.0f, 1.0f) : 1.0f; }

struct TriSample {
    P3 p[3], n[3];   // vertices and (after with_normals) their normals
    float area;      // 3D
    float matte;     // average of the vertices
    float length;    // modulation
    float density;   // modulation
};

TriSample sample_triangle(const Surface& s, const LayerMaps& maps, int i, int j, int tri) {
    const Tri t = cell_triangle(i, j, tri);
    TriSample o;
    o.matte = o.length = o.density = 0;
    for (int k = 0; k < 3; ++k) {
        o.p[k] = s.vertex(t.vi[k], t.vj[k]);
        o.matte += map_at(maps.matte, t.vi[k], t.vj[k]) / 3.0f;
        o.length += map_at(maps.length, t.vi[k], t.vj[k]) / 3.0f;
        o.density += map_at(maps.density, t.vi[k], t.vj[k]) / 3.0f;
    }
    o.area = 0.5f * length(cross(o.p[1] - o.p[0], o.p[2] - o.p[0]));
    return o;
}

// The 3D area of a cell's triangle times its matte and density modulation, straight from the four
// depths (the counting passes visit every triangle; only those with hairs need a full sample).
inline float tri_weight(const Surface& s, const LayerMaps& maps, int i, int j, int tri) {
    const float z00 = s.z(i, j), z10 = s.z(i + 1, j), z01 = s.z(i, j + 1), z11 = s.z(i + 1, j + 1);
    float cx, cy;
    if (tri == 0) {  // (00, 10, 11): cross((1, 0, a), (1, 1, b)) = (-a, a - b, 1)
        cx = -(z10 - z00);
        cy = (z10 - z00) - (z11 - z00);
    } else {  // (00, 11, 01): cross((1, 1, b), (0, 1, c)) = (c - b, -c, 1)
        cx = (z01 - z00) - (z11 - z00);
        cy = -(z01 - z00);
    }
    float w = 0.5f * std::sqrt(cx * cx + cy * cy + 1.0f);
    if (maps.matte || maps.density) {
        const Tri t = cell_triangle(i, j, tri);
        float m = 0, d = 0;
        for (int k = 0; k < 3; ++k) {
            m += map_at(maps.matte, t.vi[k], t.vj[k]);
            d += map_at(maps.density, t.vi[k], t.vj[k]);
        }
        w *= (m / 3.0f) * (d / 3.0f);
    }
    return w;
}

// Number of hairs of a triangle: density x 3D area x matte x modulation, stochastically rounded.
// Counts are 64-bit and saturate at kCountCap, far above any budget: a tampered depth whose
// triangles stand billions of pixels tall gives a count the budget refuses, never an integer that
// wraps (a float past 2^31 converted to int is undefined behaviour).
constexpr std::uint64_t kCountCap = std::uint64_t(1) << 52;
inline std::uint64_t hair_count(float expected, Rng& rng) {
    if (!(expected > 0.0f)) return 0;  // also NaN
    const float u = rng.uniform();     // drawn for every triangle with hairs, capped or not
    if (!(double(expected) < double(kCountCap))) return kCountCap;
    const double fl = std::floor(double(expected));
    return std::uint64_t(fl) + (u < double(expected) - fl ? 1 : 0);
}

// a + b, saturating at kCountCap (a sum of capped counts cannot wrap).
inline std::uint64_t add_counts(std::uint64_t a, std::uint64_t b) { return std::min(kCountCap, a + std::min(b, kCountCap)); }

void with_normals(TriSample& t, const Surface& s, const Tri& tr) {
    for (int k = 0; k < 3; ++k) t.n[k] = s.vertex_normal(tr.vi[k], tr.vj[k]);
}

// A triangle about to grow hairs: its full sample and the stream its hairs draw from.
struct GrowingTriangle {
    TriSample t;
    Rng rng;
};
GrowingTriangle growing_triangle(const Surface& s, const LayerMaps& maps, int i, int j, int tri, std::uint64_t hair_base) {
    const std::uint64_t cell = std::uint64_t(j) * std::uint64_t(s.width() - 1) + std::uint64_t(i);
    GrowingTriangle g{sample_triangle(s, maps, i, j, tri), Rng(key(hair_base, cell * 2 + std::uint64_t(tri)))};
    with_normals(g.t, s, cell_triangle(i, j, tri));
    return g;
}

// Root position and interpolated normal at folded barycentric coordinates (Eq. 1).
void sample_root(const TriSample& t, Rng& rng, P3& root, P3& normal) {
    float x1 = rng.uniform(), x2 = rng.uniform();
    if (x1 + x2 > 1.0f) {
        x1 = 1.0f - x1;
        x2 = 1.0f - x2;
    }
    const float x3 = 1.0f - x1 - x2;
    root = t.p[0] * x1 + t.p[1] * x2 + t.p[2] * x3;
    normal = normalize(t.n[0] * x1 + t.n[1] * x2 + t.n[2] * x3);
}

void check_params(const HairParams& p, const char* what) {
    auto bad = [&](const char* field) {
        throw UsageError(std::string("groom: ") + what + ": hair parameter '" + field + "' is out of range");
    };
    if (!(p.length >= 0.0f && p.length <= 1e5f)) bad("length");
    if (!(p.density >= 0.0f && p.density <= 1000.0f)) bad("density");
    if (!(p.thickness >= 0.0f && p.thickness <= 1e4f)) bad("thickness");
    if (!std::isfinite(p.gravity) || !std::isfinite(p.randomness) || !std::isfinite(p.curl) || !std::isfinite(p.clumping))
        bad("gravity/randomness/curl/clumping");
}

std::string gb(double bytes) {
    char b[32];
    std::snprintf(b, sizeof b, "%.2f GB", bytes / 1e9);
    return b;
}

// Refuses, before anything is allocated, a growth that would pass the hair budget or the memory
// budget. Everything resident counts: the hairs of the layers grown so far, the new ones at the
// control points they can take (curly hairs grow into per-chunk arrays that are then copied, so
// twice), and what the caller reserves for later stages.
void check_budget(const Groom& groom, std::uint64_t adding, bool single_segment, const GroomOptions& opt) {
    const std::uint64_t total = add_counts(groom.size(), adding);
    if (total >= kCountCap)
        throw ProcessingError("groom: the document would grow more than " + std::to_string(kCountCap) + " hairs, over the budget of " +
                              std::to_string(opt.max_hairs) + " (is the depth or a depth edit absurdly steep?)");
    if (total > opt.max_hairs)
        throw ProcessingError("groom: the document would grow " + std::to_string(total) + " hairs, over the budget of " +
                              std::to_string(opt.max_hairs) + " (lower the density or raise the budget, --max-hairs)");
    const std::uint64_t per_hair = single_segment ? 4 : 3 * std::uint64_t(std::clamp(opt.max_segments, 1, 255)) + 1;
    const std::uint64_t new_points = adding * per_hair;
    const std::uint64_t points = groom.points.size() + new_points;
    if (points > 0xffffffffull)
        throw ProcessingError("groom: " + std::to_string(total) + " hairs could take " + std::to_string(points) +
                              " control points, more than the 4294967295 a groom indexes (lower the density or the curl)");
    const double segments = double(groom.points.size()) / 3.0 + double(new_points) / 3.0;
    // The arrays' peak while they grow: a vector that must move holds its old and its new block
    // at once (single-segment hairs resize in place, growing by at least half; curly ones reserve
    // exactly and also hold every chunk's own arrays until they are appended).
    auto peak = [&](std::size_t size, std::size_t cap, std::uint64_t add) {
        const double need = double(size) + double(add);
        if (need <= double(cap)) return double(cap);
        return double(cap) + (single_segment ? std::max(need, 2.0 * double(cap)) : need);
    };
    const double hair_bytes = double(groom_bytes_for(1, 0));
    double need = peak(groom.size(), groom.first.capacity(), adding) * hair_bytes +
                  peak(groom.points.size(), groom.points.capacity(), new_points) * double(sizeof(HairPoint));
    if (!single_segment) need += double(groom_bytes_for(adding, new_points));
    need += double(opt.reserved_bytes) + segments * opt.later_bytes_per_segment;
    const double have = double(memory_budget(opt));
    if (need > have) {
        std::string m = "groom: " + std::to_string(adding) + " more hairs (up to " + std::to_string(per_hair) +
                        " control points each) would need about " + gb(need) + " resident";
        if (groom.size()) m += " (" + gb(double(groom.bytes())) + " of it the " + std::to_string(groom.size()) + " hairs grown before)";
        if (opt.reserved_bytes || opt.later_bytes_per_segment > 0)
            m += ", rendering included";
        m += ", over the memory budget of " + gb(have) + (opt.max_bytes ? "" : " (80 % of this machine's memory)") +
             "; lower the density, the curl or the photo's size";
        throw ProcessingError(m);
    }
}

constexpr int kRowsPerChunk = 8;  // cell rows per work chunk (fixed: results do not depend on threads)

}  // namespace

// ------------------------------------------------------------------------------------------------
// Fill

namespace {
// The surface whose triangles' areas set the hair counts (GroomOptions::count_surface).
const Surface& counted_on(const Surface& surface, const GroomOptions& opt) {
    if (!opt.count_surface) return surface;
    if (opt.count_surface->width() != surface.width() || opt.count_surface->height() != surface.height())
        throw UsageError("groom: the counting surface must have the surface's size");
    return *opt.count_surface;
}

// A cell's own count draws, for fills and strokes (not a stream along its row): a cell's hairs
// depend on that cell alone, so a stroke grown piece by piece grows what it grows whole, and a
// change of the depth in one place (a depth edit, another estimate of the same shape) keeps the
// hairs everywhere its counts did not change: the same roots on another surface. The cell's key
// is hashed like every other stream's (key()): three mixes per cell over a row's stream.
Rng cell_draws(std::uint64_t count_base, int i, int j, int cw) {
    return Rng(key(count_base, std::uint64_t(j) * std::uint64_t(cw) + std::uint64_t(i)));
}
}  // namespace

// The photo's orientation field (LayerMaps::orientation) at its pixel nearest `root`: the strands'
// direction x, y and the coherence in [0, 1].
struct FieldSample {
    float x, y, coherence;
};
FieldSample field_at(const Image& field, const P3& root) {
    const int x = std::clamp(int(root.x), 0, field.width() - 1), y = std::clamp(int(root.y), 0, field.height() - 1);
    const float* f = field.pixel(x, y);
    return {f[0], f[1], std::clamp(f[2], 0.0f, 1.0f)};
}

// How far the photo's strands are trusted over the fallback direction, from the field's coherence:
// none below what the structure tensor of unstructured noise reaches over its window (about 0.1
// to 0.2 at the field's window), all from 0.35 up. A linear blend by the coherence itself would
// leave a typical fur field (median coherence about 0.5) half way to the fallback, 30-45 degrees
// off the strands where they run across it.
float field_trust(float coherence) {
    const float t = std::clamp((coherence - 0.12f) / (0.35f - 0.12f), 0.0f, 1.0f);
    return t * t * (3.0f - 2.0f * t);
}

// The direction a fill hair rooted at `root` runs in under LayerDirection::Photo: the photo's
// strands there (the field's nearest pixel), blended toward gravity's image direction as the
// field's coherence falls (an unsure field leaves gravity in charge), with gravity's pull toward
// the viewer kept.
P3 photo_direction(const Image& field, const P3& root, const P3& gravity) {
    const FieldSample f = field_at(field, root);
    const float c = field_trust(f.coherence);
    const float gl = std::hypot(gravity.x, gravity.y);
    const float gx = gl > 1e-6f ? gravity.x / gl : 0.0f, gy = gl > 1e-6f ? gravity.y / gl : 1.0f;
    P3 d{c * f.x + (1.0f - c) * gx, c * f.y + (1.0f - c) * gy, 0.0f};
    const float dl = std::hypot(d.x, d.y);
    if (!(dl > 1e-4f)) return gravity;
    d = {d.x / dl * gl, d.y / dl * gl, gravity.z};
    return normalize(d);
}

// A photo-mode stroke's direction at `root`: the field's axis there signed along the stroke's
// direction (dx, dy), blended toward the stroke's direction as the field's coherence falls.
void stroke_photo_direction(const Image& field, const P3& root, float& dx, float& dy) {
    FieldSample f = field_at(field, root);
    if (f.x * dx + f.y * dy < 0.0f) f.x = -f.x, f.y = -f.y;
    const float c = field_trust(f.coherence);
    const float nx = c * f.x + (1.0f - c) * dx, ny = c * f.y + (1.0f - c) * dy, l = std::hypot(nx, ny);
    if (l > 1e-4f) dx = nx / l, dy = ny / l;
}

void grow_fill(Groom& groom, const Layer& layer, std::uint16_t layer_id, const Surface& surface, const LayerMaps& maps,
               const GroomOptions& opt) {
    const HairParams& p = layer.defaults;
    check_params(p, "fill");
    const int cw = surface.width() - 1, ch = surface.height() - 1;
    const std::uint64_t base = key(layer.seed, 0x66696c6cull + layer_id);  // "fill"
    const std::uint64_t hair_base = key(base, 0x68616972ull);
    const std::uint64_t clump_key = key(base, 0x636c756dull);
    const std::uint64_t count_base = key(base, 0x636f756eull);  // "coun"
    const Surface& count_surface = counted_on(surface, opt);
    P3 gdir{layer.gravity.x, layer.gravity.y, layer.gravity.z};
    const bool has_gravity = length(gdir) > 1e-9f;
    gdir = has_gravity ? normalize(gdir) : P3{0, 1, 0};
    const Image* photo_dir = layer.direction == LayerDirection::Photo && maps.orientation ? maps.orientation : nullptr;

    const std::size_t chunks = std::size_t((ch + kRowsPerChunk - 1) / kRowsPerChunk);
    // Pass 1: exact counts (the same random draws pass 2 makes), so the budget is checked before
    // any hair memory is allocated.
    std::vector<std::uint64_t> counts(chunks, 0);
    for_each_chunk(chunks, [&](std::size_t c) {
        check_cancelled(opt.control);
        std::uint64_t n = 0;
        for (int j = int(c) * kRowsPerChunk; j < std::min(ch, int(c + 1) * kRowsPerChunk); ++j)
            for (int i = 0; i < cw; ++i) {
                Rng draws = cell_draws(count_base, i, j, cw);
                for (int tri = 0; tri < 2; ++tri) n = add_counts(n, hair_count(p.density * tri_weight(count_surface, maps, i, j, tri), draws));
            }
        counts[c] = n;
    });
    std::uint64_t total = 0;
    for (std::uint64_t n : counts) total = add_counts(total, n);
    check_budget(groom, total, !(p.curl > 0.0f), opt);

    // Pass 2: grow the hairs (the same draws again, then the hairs' own).
    std::atomic<std::size_t> done{0};
    generate(groom, counts, !(p.curl > 0.0f), [&](std::size_t c, HairSink& sink) {
        check_cancelled(opt.control);
        Scratch scratch;
        std::vector<HairPoint> pts;
        for (int j = int(c) * kRowsPerChunk; j < std::min(ch, int(c + 1) * kRowsPerChunk); ++j) {
            for (int i = 0; i < cw; ++i) {
                Rng draws = cell_draws(count_base, i, j, cw);
                for (int tri = 0; tri < 2; ++tri) {
                    const std::uint64_t n = hair_count(p.density * tri_weight(count_surface, maps, i, j, tri), draws);
                    if (n == 0) continue;
                    // The triangle's hairs draw from their own stream.
                    GrowingTriangle gt = growing_triangle(surface, maps, i, j, tri, hair_base);
                    const TriSample& t = gt.t;
                    Rng& rng = gt.rng;
                    for (std::uint64_t k = 0; k < n; ++k) {
                        HairSpec s;
                        sample_root(t, rng, s.root, s.normal);
                        const P3 dir = photo_dir ? photo_direction(*photo_dir, s.root, gdir) : gdir;
                        // Gravity pulls along the surface, never into it.
                        const float gn = dot(dir, s.normal);
                        s.accel_dir = dir - s.normal * std::min(0.0f, gn);
                        const P3 tang = dir - s.normal * gn;
                        s.tangent = photo_dir ? Surface::lift(s.normal, dir.x, dir.y)
                                    : length(tang) > 1e-4f ? normalize(tang) : Surface::lift(s.normal, 0.0f, 1.0f);
                        if (!has_gravity) s.accel_dir = {0, 0, 0};
                        s.dir_x = dir.x;
                        s.dir_y = length(P3{dir.x, dir.y, 0}) > 1e-6f ? dir.y : 1.0f;
                        s.length = s.base_length = p.length * t.length;
                        s.width = p.thickness;
                        vary(s, p, rng);
                        s.seed = rng.u32();
                        pts.clear();
                        const int segs = grow_hair(s, p, surface, clump_key, opt, scratch, pts);
                        photo_colour_along(s, p, pts, maps);
                        sink.emit(s, pts, segs, layer_id, Groom::kFill);
                    }
                }
            }
        }
        const std::size_t d = done.fetch_add(1) + 1;
        if (opt.control) opt.control->report(float(d) / float(chunks));
    });
}

// ------------------------------------------------------------------------------------------------
// Strokes

float distance_to_polyline(const std::vector<StrokePoint>& pts, float x, float y) {
    float best = std::numeric_limits<float>::infinity();
    for (std::size_t k = 0; k < pts.size(); ++k) {
        const StrokePoint& a = pts[k];
        const StrokePoint& b = pts[std::min(k + 1, pts.size() - 1)];
        const float ux = b.x - a.x, uy = b.y - a.y, l2 = ux * ux + uy * uy;
        const float t = l2 > 0 ? std::clamp(((x - a.x) * ux + (y - a.y) * uy) / l2, 0.0f, 1.0f) : 0.0f;
        const float px = a.x + t * ux - x, py = a.y + t * uy - y;
        best = std::min(best, px * px + py * py);
    }
    return std::sqrt(best);
}

std::vector<StrokePoint> prepare_stroke_points(const Stroke& stroke) {
    std::vector<StrokePoint> pts = stroke.points;
    if (pts.size() >= 3 && stroke.smoothing > 0.0f) {
        // A few passes of [1 2 1] / 4 smoothing, end points fixed.
        const int passes = int(std::lround(std::clamp(stroke.smoothing, 0.0f, 1.0f) * 8.0f));
        std::vector<StrokePoint> tmp = pts;
        for (int k = 0; k < passes; ++k) {
            for (std::size_t i = 1; i + 1 < pts.size(); ++i) {
                tmp[i].x = 0.25f * pts[i - 1].x + 0.5f * pts[i].x + 0.25f * pts[i + 1].x;
                tmp[i].y = 0.25f * pts[i - 1].y + 0.5f * pts[i].y + 0.25f * pts[i + 1].y;
            }
            pts.swap(tmp);
            tmp = pts;
        }
    }
    // Resample at a quarter radius: the footprint's cost then follows its area, however densely the
    // input device sampled.
    const float spacing = std::max(1.0f, 0.25f * stroke.radius);
    std::vector<StrokePoint> out;
    if (pts.empty()) return out;
    out.push_back(pts.front());
    float carry = 0;
    for (std::size_t i = 1; i < pts.size(); ++i) {
        const float dx = pts[i].x - pts[i - 1].x, dy = pts[i].y - pts[i - 1].y;
        const float seg = std::sqrt(dx * dx + dy * dy);
        float at = spacing - carry;
        while (at <= seg) {
            const float f = at / seg;
            StrokePoint q = pts[i - 1];
            q.x += dx * f;
            q.y += dy * f;
            q.pressure += (pts[i].pressure - pts[i - 1].pressure) * f;
            q.tilt_x += (pts[i].tilt_x - pts[i - 1].tilt_x) * f;
            q.tilt_y += (pts[i].tilt_y - pts[i - 1].tilt_y) * f;
            q.time += (pts[i].time - pts[i - 1].time) * f;
            out.push_back(q);
            at += spacing;
        }
        carry = seg - (at - spacing);
    }
    const StrokePoint& last = pts.back();
    if (std::fabs(out.back().x - last.x) + std::fabs(out.back().y - last.y) > 1e-3f) out.push_back(last);
    return out;
}

namespace {

// Distance from (x, y) to the stroke polyline with the nearest segment's direction and pressure.
struct Nearest {
    float dist = std::numeric_limits<float>::max();
    float dx = 0, dy = 1, pressure = 1;
    float lean = 0;  // the pen's lean there, 0 (upright) to 1 (60 degrees or more)
    // Beyond the stroke's last point (its round end, or anywhere around a single point): a part
    // of the footprint the stroke's next points will reach again.
    bool end_cap = false;
    // The cell's signed distance across the stroke (px): + to the right of its direction (x
    // right, y down: the side (-dy, dx) points to).
    float side = 0;
};

// How far a pen leans, from its tilt (degrees from upright toward x and y): 0 upright, 1 at 60
// degrees, the most a tablet reports. Pelt's own mapping, not the paper's.
inline float pen_lean(const StrokePoint& p) {
    return std::clamp(std::sqrt(p.tilt_x * p.tilt_x + p.tilt_y * p.tilt_y) / 60.0f, 0.0f, 1.0f);
}

struct Footprint {
    std::vector<StrokePoint> pts;
    float radius;
    int y0, y1;                                  // cell rows covered
    std::vector<std::pair<int, int>> rows;       // per row: x range [first, last] of cells (first > last: none)
    std::vector<std::vector<int>> row_segments;  // per row: segments whose capsule reaches the row
    std::vector<std::pair<float, float>> seg_x;  // per segment: x range of its capsule

    Nearest nearest(int row, float x, float y) const {
        Nearest best;
        const std::size_t last = pts.size() > 1 ? pts.size() - 2 : 0;
        for (int s : row_segments[std::size_t(row - y0)]) {
            if (x < seg_x[std::size_t(s)].first || x > seg_x[std::size_t(s)].second) continue;
            const StrokePoint& a = pts[std::size_t(s)];
            const StrokePoint& b = pts[std::size_t(s) + (pts.size() > 1 ? 1 : 0)];
            const float ux = b.x - a.x, uy = b.y - a.y, l2 = ux * ux + uy * uy;
            // A segment of no length (a lone point) is all end: every cell around it is beyond it.
            const float t_line = l2 > 0 ? ((x - a.x) * ux + (y - a.y) * uy) / l2 : 2.0f;
            const float t = std::clamp(t_line, 0.0f, 1.0f);
            const float px = a.x + t * ux - x, py = a.y + t * uy - y;
            const float d = std::sqrt(px * px + py * py);
            if (d < best.dist) {
                best.dist = d;
                best.end_cap = std::size_t(s) == last && t_line > 1.0f;
                const float l = std::sqrt(l2);
                if (l > 0) {
                    best.dx = ux / l;
                    best.dy = uy / l;
                }
                best.side = -px * -best.dy + -py * best.dx;
                best.pressure = a.pressure + t * (b.pressure - a.pressure);
                best.lean = pen_lean(a) + t * (pen_lean(b) - pen_lean(a));
            }
        }
        // A single point: no direction; keep the default (down the picture).
        return best;
    }
};

// The cells (and their rows' segments) within `radius` of the polyline: per segment, the rows its
// capsule spans and on each row the x range; ranges of one row are merged.
Footprint make_footprint(std::vector<StrokePoint> pts, float radius, int cw, int ch) {
    Footprint f;
    f.pts = std::move(pts);
    f.radius = radius;
    float miny = std::numeric_limits<float>::max(), maxy = -miny;
    for (const StrokePoint& p : f.pts) {
        miny = std::min(miny, p.y);
        maxy = std::max(maxy, p.y);
    }
    // Cell (i, j) has its centre at (i + 1, j + 1).
    f.y0 = std::max(0, int(std::floor(miny - radius)) - 1);
    f.y1 = std::min(ch - 1, int(std::ceil(maxy + radius)));
    if (f.y1 < f.y0) return f;
    f.rows.assign(std::size_t(f.y1 - f.y0 + 1), {std::numeric_limits<int>::max(), std::numeric_limits<int>::min()});
    f.row_segments.resize(f.rows.size());
    const std::size_t nseg = f.pts.size() > 1 ? f.pts.size() - 1 : 1;
    f.seg_x.resize(nseg);
    for (std::size_t s = 0; s < nseg; ++s) {
        const StrokePoint& a = f.pts[s];
        const StrokePoint& b = f.pts[std::min(s + 1, f.pts.size() - 1)];
        f.seg_x[s] = {std::min(a.x, b.x) - radius - 1.0f, std::max(a.x, b.x) + radius + 1.0f};
        const int r0 = std::max(f.y0, int(std::floor(std::min(a.y, b.y) - radius - 1.0f)));
        const int r1 = std::min(f.y1, int(std::ceil(std::max(a.y, b.y) + radius)));
        const int x0 = std::max(0, int(std::floor(std::min(a.x, b.x) - radius - 1.0f)));
        const int x1 = std::min(cw - 1, int(std::ceil(std::max(a.x, b.x) + radius)));
        if (x1 < x0) continue;
        for (int r = r0; r <= r1; ++r) {
            auto& range = f.rows[std::size_t(r - f.y0)];
            range.first = std::min(range.first, x0);
            range.second = std::max(range.second, x1);
            f.row_segments[std::size_t(r - f.y0)].push_back(int(s));
        }
    }
    return f;
}

inline float brush_falloff(float d, float radius) { return 1.0f - smoothstep(0.7f * radius, radius, d); }

// A brush's bristles fan out at its sides: a hair rooted at the stroke's edge turns outward by up
// to kEdgeSplay radians (quadratic in its offset `u` across the stroke, -1 to 1), so the fur's side
// is a feathered fringe of tips crossing the stroke's edge, not a straight wall of parallel hairs.
// Pelt's own shaping, not the paper's.
constexpr float kEdgeSplay = 0.35f;
inline void splay(float& dx, float& dy, float u) {
    const float a = kEdgeSplay * std::clamp(u, -1.0f, 1.0f) * std::fabs(std::clamp(u, -1.0f, 1.0f));
    const float c = std::cos(a), s = std::sin(a);
    const float x = c * dx - s * dy, y = c * dy + s * dx;  // toward (-dy, dx) for a > 0
    dx = x;
    dy = y;
}

inline float pressure_density(const HairParams& p, float pressure) {
    return (p.pressure == PressureMapping::Density || p.pressure == PressureMapping::Both) ? std::clamp(pressure, 0.0f, 1.0f) : 1.0f;
}
inline float pressure_length(const HairParams& p, float pressure) {
    return (p.pressure == PressureMapping::Length || p.pressure == PressureMapping::Both) ? std::clamp(pressure, 0.0f, 1.0f) : 1.0f;
}

void check_stroke(const Stroke& stroke) {
    if (stroke.points.empty()) throw UsageError("groom: a stroke has no points");
    if (!(stroke.radius > 0.0f) || !std::isfinite(stroke.radius)) throw UsageError("groom: a stroke's radius must be positive");
    for (const StrokePoint& p : stroke.points)
        if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.pressure))
            throw UsageError("groom: a stroke point is not a finite number");
}

void grow_stroke(Groom& groom, const Stroke& stroke, std::uint32_t stroke_index, std::uint16_t layer_id,
                 const Surface& surface, const LayerMaps& maps, const GroomOptions& opt) {
    const HairParams& p = stroke.params;
    check_params(p, "stroke");
    const int cw = surface.width() - 1, ch = surface.height() - 1;
    const Footprint fp = make_footprint(prepare_stroke_points(stroke), stroke.radius, cw, ch);
    if (fp.rows.empty()) return;
    const std::uint64_t base = key(stroke.seed, 0x67726f77ull);  // "grow"
    const Image* photo_dir = stroke.direction == StrokeDirection::Photo && maps.orientation ? maps.orientation : nullptr;
    const std::uint64_t hair_base = key(base, 0x68616972ull);
    const std::uint64_t clump_key = key(base, 0x636c756dull);
    const std::uint64_t count_base = key(base, 0x636f756eull);  // "coun"
    const Surface& count_surface = counted_on(surface, opt);
    std::vector<std::uint8_t>* grown = opt.grown_cells;
    if (grown && grown->size() != std::size_t(cw) * std::size_t(ch)) grown->assign(std::size_t(cw) * std::size_t(ch), 0);
    const int nrows = int(fp.rows.size());
    const int rows_per_chunk = 4;
    const std::size_t chunks = std::size_t((nrows + rows_per_chunk - 1) / rows_per_chunk);

    // Pass 1: per chunk of rows, the cells with hairs, their nearest segment and counts (the draws
    // are the same as they would be in one pass; pass 2 grows from this list).
    struct Cell {
        int i, j;
        Nearest nr;
        std::uint64_t n[2];
    };
    std::vector<std::vector<Cell>> cells(chunks);
    std::vector<std::uint64_t> counts(chunks, 0);
    for_each_chunk(chunks, [&](std::size_t c) {
        check_cancelled(opt.control);
        std::uint64_t total = 0;
        for (int r = int(c) * rows_per_chunk; r < std::min(nrows, int(c + 1) * rows_per_chunk); ++r) {
            const int j = fp.y0 + r;
            const auto [xa, xb] = fp.rows[std::size_t(r)];
            for (int i = xa; i <= xb; ++i) {
                const Nearest nr = fp.nearest(j, float(i) + 1.0f, float(j) + 1.0f);
                if (nr.dist > fp.radius) continue;
                if (opt.defer_end_cap && nr.end_cap) continue;  // the next piece grows it
                if (grown) {  // grown by an earlier piece of this stroke, or now by this one
                    std::uint8_t& done = (*grown)[std::size_t(j) * std::size_t(cw) + std::size_t(i)];
                    if (done) continue;
                    done = 1;  // each cell is in one chunk: no two threads write the same byte
                }
                const float fall = brush_falloff(nr.dist, fp.radius) * pressure_density(p, nr.pressure);
                Cell cell{i, j, nr, {0, 0}};
                // The count draws are the cell's own (keyed by the cell, not a stream along its
                // row): a cell grows the same hairs whether the stroke is grown whole or piece by
                // piece (the app's live preview), and pieces that start a row at the same place do
                // not repeat one pattern of draws (a stamp pattern).
                Rng draws = cell_draws(count_base, i, j, cw);
                for (int tri = 0; tri < 2; ++tri)
                    cell.n[tri] = hair_count(p.density * tri_weight(count_surface, maps, i, j, tri) * fall, draws);
                if (cell.n[0] + cell.n[1] == 0) continue;
                total = add_counts(total, add_counts(cell.n[0], cell.n[1]));
                cells[c].push_back(cell);
            }
        }
        counts[c] = total;
    });
    std::uint64_t total = 0;
    for (std::uint64_t n : counts) total = add_counts(total, n);
    check_budget(groom, total, !(p.curl > 0.0f), opt);

    std::atomic<std::size_t> done{0};
    generate(groom, counts, !(p.curl > 0.0f), [&](std::size_t c, HairSink& sink) {
        check_cancelled(opt.control);
        Scratch scratch;
        std::vector<HairPoint> pts;
        for (const Cell& cell : cells[c])
          for (int tri = 0; tri < 2; ++tri) {
            const std::uint64_t n = cell.n[tri];
            const int i = cell.i, j = cell.j;
            const Nearest& nr = cell.nr;
            if (n == 0) continue;
            GrowingTriangle gt = growing_triangle(surface, maps, i, j, tri, hair_base);
            const TriSample& t = gt.t;
            Rng& rng = gt.rng;
            for (std::uint64_t k = 0; k < n; ++k) {
                HairSpec s;
                sample_root(t, rng, s.root, s.normal);
                // The stroke direction replaces gravity, lifted into the tangent plane (the paper's d_i);
                // in photo mode the photo's strands under the stroke, signed along it.
                float dx = nr.dx, dy = nr.dy;
                if (photo_dir) stroke_photo_direction(*photo_dir, s.root, dx, dy);
                else splay(dx, dy, nr.side / fp.radius);
                s.tangent = Surface::lift(s.normal, dx, dy);
                s.accel_dir = s.tangent;
                s.dir_x = dx;
                s.dir_y = dy;
                s.length = s.base_length = p.length * t.length * pressure_length(p, nr.pressure);
                s.width = p.thickness;
                // A leaning pen lays the hair down: upright, the brush's flatness; laid at 60
                // degrees, flat along the surface.
                if (nr.lean > 0.0f) s.flatness = p.flatness + (1.0f - p.flatness) * nr.lean;
                vary(s, p, rng);
                s.seed = rng.u32();
                pts.clear();
                const int segs = grow_hair(s, p, surface, clump_key, opt, scratch, pts);
                photo_colour_along(s, p, pts, maps, maps.matte == nullptr);
                sink.emit(s, pts, segs, layer_id, stroke_index);
            }
          }
        if (opt.control) opt.control->report(float(done.fetch_add(1) + 1) / float(chunks));
    });
}

void comb_or_erase(Groom& groom, const Stroke& stroke, const Layer& layer, std::uint16_t layer_id,
                   const Surface& surface, const GroomOptions& opt) {
    const int cw = surface.width() - 1, ch = surface.height() - 1;
    const Footprint fp = make_footprint(prepare_stroke_points(stroke), stroke.radius, cw, ch);
    if (fp.rows.empty()) return;
    const std::size_t n = groom.size();
    // Which hairs lie under the brush, and how strongly.
    std::vector<float> weight(n, 0.0f);
    std::vector<Nearest> near(n);
    parallel_ranges(n, 1 << 14, [&](std::size_t b, std::size_t e, std::size_t) {
        for (std::size_t h = b; h < e; ++h) {
            if (groom.layer[h] != layer_id) continue;
            const P3 r = groom.root(h);
            // The cell holding the root: cell (i, j) spans pixel centres i + 0.5 .. i + 1.5.
            const int j = int(std::floor(r.y - 0.5f));
            if (j < fp.y0 || j > fp.y1) continue;
            const auto [xa, xb] = fp.rows[std::size_t(j - fp.y0)];
            const int i = int(std::floor(r.x - 0.5f));
            if (i < xa - 1 || i > xb + 1) continue;
            const Nearest nr = fp.nearest(std::clamp(j, fp.y0, fp.y1), r.x, r.y);
            if (nr.dist > fp.radius) continue;
            near[h] = nr;
            weight[h] = stroke.tool == Tool::Erase ? 1.0f : brush_falloff(nr.dist, fp.radius) * std::clamp(nr.pressure, 0.0f, 1.0f);
        }
    });
    if (stroke.tool == Tool::Erase) {
        std::vector<std::uint8_t> keep(n);
        for (std::size_t h = 0; h < n; ++h) keep[h] = weight[h] > 0.0f ? 0 : 1;
        groom.filter(keep);
        return;
    }
    // Comb: regrow each hair under the brush with its direction turned toward the comb's, keeping
    // its root, length, width, colours and random stream.
    std::vector<std::vector<HairPoint>> regrown(n);
    std::vector<int> regrown_segs(n, 0);
    parallel_ranges(n, 1 << 12, [&](std::size_t b, std::size_t e, std::size_t) {
        Scratch scratch;
        for (std::size_t h = b; h < e; ++h) {
            if (!(weight[h] > 0.0f)) continue;
            const HairParams& p = grown_with(layer, groom.source[h]);
            HairSpec s;
            s.root = groom.root(h);
            s.normal = groom.root_normal(h);
            const HairPoint& p0 = groom.points[groom.first[h]];
            const HairPoint& p1 = groom.points[groom.first[h] + 1];
            P3 old = {p1.x - p0.x, p1.y - p0.y, p1.z - p0.z};
            old = old - s.normal * dot(old, s.normal);
            old = length(old) > 1e-6f ? normalize(old) : Surface::lift(s.normal, 0, 1);
            const P3 comb = Surface::lift(s.normal, near[h].dx, near[h].dy);
            P3 dir = old * (1.0f - weight[h]) + comb * weight[h];
            dir = length(dir) > 1e-6f ? normalize(dir) : comb;
            s.tangent = dir;
            s.accel_dir = dir;
            s.length = s.base_length = groom.length(h);
            s.dir_x = near[h].dx;
            s.dir_y = near[h].dy;
            s.width = 2.0f * p0.radius;
            s.seed = groom.seed[h];
            s.root_colour = groom.root_rgb(h);
            s.tip_colour = groom.tip_rgb(h);
            HairParams q = p;
            q.clumping = 0.0f;  // the comb sets the direction; clumps would pull it back
            regrown_segs[h] = grow_hair(s, q, surface, 0, opt, scratch, regrown[h]);
        }
    });
    Groom out;
    out.points.reserve(groom.points.size());
    for (std::size_t h = 0; h < n; ++h) {
        const std::uint32_t first = std::uint32_t(out.points.size());
        if (regrown_segs[h] > 0) {
            out.points.insert(out.points.end(), regrown[h].begin(), regrown[h].end());
            out.segments.push_back(std::uint8_t(regrown_segs[h]));
        } else {
            out.points.insert(out.points.end(), groom.points.begin() + groom.first[h],
                              groom.points.begin() + groom.first[h] + 3 * groom.segments[h] + 1);
            out.segments.push_back(groom.segments[h]);
        }
        out.first.push_back(first);
    }
    out.normal = std::move(groom.normal);
    out.root_colour = std::move(groom.root_colour);
    out.tip_colour = std::move(groom.tip_colour);
    out.seed = std::move(groom.seed);
    out.layer = std::move(groom.layer);
    out.source = std::move(groom.source);
    groom = std::move(out);
}

}  // namespace

const HairParams& grown_with(const Layer& layer, std::uint32_t source) {
    if (source != Groom::kFill && source < layer.strokes.size()) return layer.strokes[source].params;
    return layer.defaults;
}

std::uint64_t groom_bytes_for(std::uint64_t hairs, std::uint64_t points) {
    constexpr std::uint64_t per_hair = sizeof(std::uint32_t) * 6 + sizeof(std::uint8_t) + sizeof(std::uint16_t);
    return points * sizeof(HairPoint) + hairs * per_hair;
}

std::uint64_t memory_budget(const GroomOptions& opt) { return opt.max_bytes ? opt.max_bytes : machine_memory_budget(); }

std::uint64_t machine_memory_budget() {
    double have = 1e18;
    const long pages = ::sysconf(_SC_PHYS_PAGES), page = ::sysconf(_SC_PAGE_SIZE);
    if (pages > 0 && page > 0) have = double(pages) * double(page);
    // An address-space limit (ulimit -v) is memory too: past it every allocation fails.
    struct rlimit rl {};
    if (::getrlimit(RLIMIT_AS, &rl) == 0 && rl.rlim_cur != RLIM_INFINITY) have = std::min(have, double(rl.rlim_cur));
    return std::uint64_t(0.8 * have);
}

double estimate_stroke_hairs(const Stroke& stroke, const Surface& surface, const LayerMaps& maps) {
    if (stroke.tool != Tool::Grow || stroke.points.empty()) return 0;
    const int cw = surface.width() - 1, ch = surface.height() - 1;
    const Footprint fp = make_footprint(prepare_stroke_points(stroke), stroke.radius, cw, ch);
    double e = 0;
    for (int r = 0; r < int(fp.rows.size()); ++r) {
        const int j = fp.y0 + r;
        for (int i = fp.rows[std::size_t(r)].first; i <= fp.rows[std::size_t(r)].second; ++i) {
            const Nearest nr = fp.nearest(j, float(i) + 1.0f, float(j) + 1.0f);
            if (nr.dist > fp.radius) continue;
            for (int tri = 0; tri < 2; ++tri) {
                const TriSample t = sample_triangle(surface, maps, i, j, tri);
                e += double(stroke.params.density * t.area * t.matte * t.density * brush_falloff(nr.dist, fp.radius) *
                            pressure_density(stroke.params, nr.pressure));
            }
        }
    }
    return e;
}

void apply_stroke(Groom& groom, const Stroke& stroke, std::uint32_t stroke_index, const Layer& layer,
                  std::uint16_t layer_id, const Surface& surface, const LayerMaps& maps, const GroomOptions& opt) {
    check_stroke(stroke);
    check_cancelled(opt.control);
    if (stroke.tool == Tool::Grow) grow_stroke(groom, stroke, stroke_index, layer_id, surface, maps, opt);
    else comb_or_erase(groom, stroke, layer, layer_id, surface, opt);
}

float photo_white_level(const Image& photo) {
    std::vector<float> lum;
    const std::size_t n = photo.pixel_count();
    const std::size_t step = std::max<std::size_t>(1, n / 200000);  // a sample is enough for a percentile
    for (std::size_t i = 0; i < n; i += step) {
        const float* p = photo.data() + i * std::size_t(photo.channels());
        lum.push_back(photo.channels() >= 3 ? luminance_of(p[0], p[1], p[2]) : p[0]);
    }
    if (lum.empty()) return 1.0f;
    const std::size_t k = std::min(lum.size() - 1, std::size_t(double(lum.size()) * 0.995));
    std::nth_element(lum.begin(), lum.begin() + std::ptrdiff_t(k), lum.end());
    return std::max(1e-3f, std::isfinite(lum[k]) ? lum[k] : 1.0f);
}

Groom groom_layers(const Document& doc, const Surface& surface, const std::vector<LayerMaps>& maps,
                   const GroomOptions& opt) {
    if (maps.size() != doc.layers.size()) throw UsageError("groom: one LayerMaps per layer is needed");
    if (doc.layers.size() > 65535) throw UsageError("groom: at most 65535 layers");
    Groom g;
    for (std::size_t l = 0; l < doc.layers.size(); ++l) {
        const Layer& layer = doc.layers[l];
        if (!layer.visible) continue;
        if (layer.mode == LayerMode::Fill) grow_fill(g, layer, std::uint16_t(l), surface, maps[l], opt);
        for (std::size_t s = 0; s < layer.strokes.size(); ++s)
            apply_stroke(g, layer.strokes[s], std::uint32_t(s), layer, std::uint16_t(l), surface, maps[l], opt);
    }
    return g;
}

std::int32_t hair_clump_id(const Document& doc, const Groom& g, std::size_t h) {
    const std::uint16_t l = g.layer[h];
    if (l >= doc.layers.size()) return -1;
    const Layer& layer = doc.layers[l];
    const HairParams* p = &layer.defaults;
    std::uint64_t base = 0;
    if (g.source[h] == Groom::kFill) {
        base = key(layer.seed, 0x66696c6cull + l);  // as grow_fill
    } else {
        if (g.source[h] >= layer.strokes.size()) return -1;
        const Stroke& stroke = layer.strokes[g.source[h]];
        p = &stroke.params;
        base = key(stroke.seed, 0x67726f77ull);  // as grow_stroke
    }
    if (!(p->clumping > 0.0f)) return -1;
    const HairPoint& root = g.points[g.first[h]];
    std::uint64_t cell = 0;
    clump_guide_root(root.x, root.y, std::max(1.0f, p->clump_size), key(base, 0x636c756dull), &cell);
    return std::int32_t(cell >> 33);
}

}  // namespace pelt
