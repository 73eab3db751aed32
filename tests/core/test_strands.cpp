// The strands' statistics (pelt/fidelity.hpp) and the orientation field (pelt/orientation.hpp) on
// synthetic pictures with known answers: stripes at a known angle, dashes of a known length, noise
// of a known standard deviation.
#include <catch2/catch.hpp>

#include <cmath>
#include <cstdint>
#include <utility>

#include "pelt/error.hpp"
#include "pelt/fidelity.hpp"
#include "pelt/image_io.hpp"
#include "pelt/orientation.hpp"
#include "pelt/pipeline.hpp"
#include "test_support.hpp"

using namespace pelt;

namespace {
constexpr double kPi = 3.14159265358979323846;

// Grey stripes running at `deg` degrees (x right, y down), period `period` px, in linear light.
Image stripes(int w, int h, double deg, double period, Rgb a = {0.1f, 0.1f, 0.1f}, Rgb b = {0.6f, 0.6f, 0.6f}) {
    Image im(w, h, 3);
    const double ux = std::cos(deg * kPi / 180), uy = std::sin(deg * kPi / 180);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            const double across = -uy * x + ux * y;  // distance across the stripes
            const float t = float(0.5 + 0.5 * std::sin(2 * kPi * across / period));
            float* p = im.pixel(x, y);
            p[0] = a.r + (b.r - a.r) * t, p[1] = a.g + (b.g - a.g) * t, p[2] = a.b + (b.b - a.b) * t;
        }
    return im;
}

// A swirl: strands on circles around the centre (the angle at each pixel is known).
Image swirl(int n, double period) {
    Image im(n, n, 3);
    for (int y = 0; y < n; ++y)
        for (int x = 0; x < n; ++x) {
            const double r = std::hypot(x - n / 2.0, y - n / 2.0);
            const float t = float(0.5 + 0.5 * std::sin(2 * kPi * r / period));
            for (int c = 0; c < 3; ++c) im.pixel(x, y)[c] = 0.05f + 0.5f * t;
        }
    return im;
}

using pelt::test::Rng;

Image ones(int w, int h) { return Image(w, h, 1, 1.0f); }

double angle_between_axes(double ax, double ay, double bx, double by) {
    return std::acos(std::min(1.0, std::fabs(ax * bx + ay * by))) * 180 / kPi;
}

// The mean angle, over the hairs of `g`, between each hair's course in the picture (its root to
// its control point `k`) and the axis `along(root)` (a unit x, y) wants there.
template <class Along>
double mean_hair_axis_error(const Groom& g, unsigned k, Along along) {
    double sum = 0;
    for (std::size_t h = 0; h < g.size(); ++h) {
        const P3 r = g.root(h);
        const HairPoint& q = g.points[g.first[h] + k];
        const double dx = q.x - r.x, dy = q.y - r.y, l = std::hypot(dx, dy);
        const auto [tx, ty] = along(r);
        sum += angle_between_axes(dx / l, dy / l, tx, ty);
    }
    return g.size() ? sum / double(g.size()) : 0.0;
}
}  // namespace

TEST_CASE("The orientation field follows stripes at a known angle, its sign toward gravity", "[strands]") {
    for (const double deg : {0.0, 30.0, 75.0, 120.0}) {
        const Image im = stripes(96, 96, deg, 6.0);
        const OrientationField f = estimate_orientation(im);
        double worst = 0, coh = 0;
        int n = 0;
        for (int y = 20; y < 76; y += 4)
            for (int x = 20; x < 76; x += 4) {
                const double dx = f.direction.at(x, y, 0), dy = f.direction.at(x, y, 1);
                worst = std::max(worst, angle_between_axes(dx, dy, std::cos(deg * kPi / 180), std::sin(deg * kPi / 180)));
                CHECK(dy >= -1e-6);  // root to tip: toward gravity (down the picture) when ambiguous
                coh += f.coherence.at(x, y);
                ++n;
            }
        CAPTURE(deg);
        CHECK(worst < 2.0);
        CHECK(coh / n > 0.9);
    }
    // Noise has no direction: low coherence.
    Image noise(96, 96, 3);
    Rng rng(7);
    for (std::size_t i = 0; i < noise.pixel_count() * 3; ++i) noise.data()[i] = float(rng.uniform()) * 0.5f;
    const OrientationField fn = estimate_orientation(noise);
    double coh = 0;
    for (std::size_t i = 0; i < fn.coherence.pixel_count(); ++i) coh += fn.coherence.data()[i];
    CHECK(coh / double(fn.coherence.pixel_count()) < 0.35);
}

TEST_CASE("Near a matte's edge the field points outward, and outside it is empty", "[strands]") {
    // Horizontal stripes (an axis along x) in a disc: on the disc's right edge the strands run off
    // to the right, on its left edge to the left.
    const int n = 128;
    const Image im = stripes(n, n, 0.0, 5.0);
    Image matte(n, n, 1, 0.0f);
    for (int y = 0; y < n; ++y)
        for (int x = 0; x < n; ++x) matte.at(x, y) = std::hypot(x - 64.0, y - 64.0) < 50 ? 1.0f : 0.0f;
    const OrientationField f = estimate_orientation(im, &matte);
    CHECK(f.direction.at(110, 64, 0) > 0.9f);
    CHECK(f.direction.at(18, 64, 0) < -0.9f);
    CHECK(f.direction.at(2, 2, 0) == 0.0f);
    CHECK(f.coherence.at(2, 2) == 0.0f);
    // A swirl: the field is tangent to the circles within a few degrees.
    const Image sw = swirl(n, 6.0);
    const OrientationField g = estimate_orientation(sw);
    double worst = 0;
    for (int y = 8; y < n - 8; y += 6)
        for (int x = 8; x < n - 8; x += 6) {
            const double r = std::hypot(x - n / 2.0, y - n / 2.0);
            if (r < 20 || r > 56) continue;
            const double tx = -(y - n / 2.0) / r, ty = (x - n / 2.0) / r;  // tangent of the circle
            worst = std::max(worst, angle_between_axes(g.direction.at(x, y, 0), g.direction.at(x, y, 1), tx, ty));
        }
    CHECK(worst < 5.0);
}

TEST_CASE("The strand statistics: coherence and direction of stripes, length of dashes, noise of known size", "[strands][fidelity]") {
    const int n = 160;
    const Image matte = ones(n, n);
    FidelityOptions o;
    o.erode_px = 12;  // away from the picture's border
    const Image a = stripes(n, n, 20.0, 6.0);
    // The same picture: every ratio 1, no direction error.
    FidelityStats s = fidelity(a, a, matte, o);
    CHECK(s.photo_coherence > 0.9);
    CHECK(s.coherence_ratio == Approx(1.0));
    CHECK(s.direction_error_deg < 0.5);
    CHECK(s.strand_ratio == Approx(1.0));
    CHECK(s.photo_strand_px > 30.0);  // stripes never decorrelate along themselves: only the picture's edge stops them
    CHECK(s.speckle_ratio == Approx(1.0).epsilon(1e-6).margin(1e-9));
    // Turned by 90 degrees: the direction error is 90.
    s = fidelity(a, stripes(n, n, 110.0, 6.0), matte, o);
    CHECK(s.direction_error_deg == Approx(90.0).margin(2.0));
    // Turned by 30 degrees: 30.
    s = fidelity(a, stripes(n, n, 50.0, 6.0), matte, o);
    CHECK(s.direction_error_deg == Approx(30.0).margin(2.0));

    // Dashes: horizontal strokes of length L at random places decorrelate after about L/2 (a
    // patch shifted by half a dash overlaps the dash by half).
    auto dashes = [&](int len) {
        Image im(n, n, 3, 0.05f);
        Rng rng(3);
        for (int k = 0; k < n * n / (len * 2); ++k) {
            const int x0 = int(rng.uniform() * double(n - len)), y0 = int(rng.uniform() * double(n));
            for (int x = x0; x < x0 + len; ++x)
                for (int c = 0; c < 3; ++c) im.pixel(x, y0)[c] = 0.6f;
        }
        return im;
    };
    const StrandStats d8 = strand_stats(dashes(8), matte, o), d24 = strand_stats(dashes(24), matte, o);
    CAPTURE(d8.strand_px, d24.strand_px);
    CHECK(d24.strand_px > 2.0 * d8.strand_px);
    CHECK(d8.strand_px > 2.0);
    CHECK(d8.strand_px < 8.0);

    // Noise: a second render that differs by +-e in sRGB luma, half the pixels each way: its noise
    // is e / sqrt(2) (the std of the difference, e, over sqrt 2).
    const Image flat(n, n, 3, 0.2f);
    Image second = flat;
    const float code = linear_to_srgb(0.2f), e = 0.02f;
    for (int y = 0; y < n; ++y)
        for (int x = 0; x < n; ++x) {
            const float v = srgb_to_linear(code + ((x + y) % 2 ? e : -e));
            for (int c = 0; c < 3; ++c) second.pixel(x, y)[c] = v;
        }
    s = fidelity(a, flat, matte, o, &second);
    REQUIRE(s.has_noise);
    CHECK(s.noise == Approx(e / std::sqrt(2.0)).epsilon(0.02));
    const Image small(8, 8, 3, 0.2f);
    CHECK_THROWS_AS(fidelity(a, flat, matte, o, &small), UsageError);

    // Colour speckle: grey stripes have none; the same with colour noise on each pixel have some,
    // growing with the noise.
    CHECK(strand_stats(a, matte, o).speckle < 1e-3);
    auto tinted = [&](float amount) {
        Image im = a;
        Rng rng(11);
        for (std::size_t i = 0; i < im.pixel_count(); ++i) {
            const float t = float(rng.uniform() - 0.5) * amount;
            im.data()[3 * i] *= 1 + t, im.data()[3 * i + 2] *= 1 - t;
        }
        return im;
    };
    const double s1 = strand_stats(tinted(0.1f), matte, o).speckle, s2 = strand_stats(tinted(0.3f), matte, o).speckle;
    CAPTURE(s1, s2);
    CHECK(s1 > 0.1);
    CHECK(s2 == Approx(3 * s1).epsilon(0.15));
}

TEST_CASE("A grow stroke in photo mode follows a swirl of known angles", "[strands][groom]") {
    // A swirl photo, a flat surface (no relief), one stroke across the swirl's ring: in photo mode
    // each hair leaves its root along the circle through it (within 5 degrees on average, signed
    // along the stroke); along the stroke (the default) it does not.
    pelt::test::TempDir tmp;
    const int n = 160;
    write_png(tmp.path("swirl.png"), [&] {
        Image rgba(n, n, 4, 1.0f);
        const Image sw = swirl(n, 6.0);
        for (std::size_t i = 0; i < sw.pixel_count(); ++i)
            for (int c = 0; c < 3; ++c) rgba.data()[4 * i + std::size_t(c)] = sw.data()[3 * i + std::size_t(c)];
        return rgba;
    }());
    auto mean_error = [&](const char* direction) {
        Document doc;
        doc.base_dir = tmp.dir().string();
        doc.photo = "swirl.png";
        doc.depth.multiplier = 0.0f;
        Layer layer;
        layer.mode = LayerMode::Strokes;
        Stroke st;
        st.radius = 14.0f;
        st.params.randomness = 0.0f;
        st.params.flatness = 1.0f;
        st.params.density = 1.0f;
        st.params.length = 6.0f;
        st.params.curl = 0.0f;
        st.params.clumping = 0.0f;
        st.direction = std::string(direction) == "photo" ? StrokeDirection::Photo : StrokeDirection::Stroke;
        for (int x = 40; x <= 120; x += 4) st.points.push_back({float(x), 40.0f});
        layer.strokes.push_back(st);
        doc.layers.push_back(layer);
        const Scene scene = load_scene(doc, "swirl.json");
        const Groom g = grow_scene(scene);
        REQUIRE(g.size() > 200);
        return mean_hair_axis_error(g, 1, [&](const P3& r) {
            const double cr = std::hypot(r.x - n / 2.0, r.y - n / 2.0);
            return std::pair<double, double>{-(r.y - n / 2.0) / cr, (r.x - n / 2.0) / cr};
        });
    };
    const double photo = mean_error("photo"), stroke = mean_error("stroke");
    CAPTURE(photo, stroke);
    CHECK(photo <= 5.0);
    CHECK(stroke > 15.0);
}

TEST_CASE("A photo-mode fill shows the field's direction in the picture, on a slope and where the field is half sure", "[strands][groom]") {
    // A plane rising steeply to the right (normal 45 degrees off the view) and a field of strands
    // at 20 degrees, 0.45 sure (a typical fur photo's median coherence is about 0.5). The hairs lie
    // in the surface; seen in the picture each must run along the field, within 3 degrees on
    // average: neither bent toward the slope's normal nor half way to gravity (down the picture).
    const int n = 64;
    Image depth(n, n, 1);
    for (int y = 0; y < n; ++y)
        for (int x = 0; x < n; ++x) depth.at(x, y) = float(x);
    const Surface surface(depth);
    const double deg = 20.0, ux = std::cos(deg * kPi / 180), uy = std::sin(deg * kPi / 180);
    Image field(n, n, 3);
    for (std::size_t i = 0; i < field.pixel_count(); ++i) {
        field.data()[3 * i] = float(ux);
        field.data()[3 * i + 1] = float(uy);
        field.data()[3 * i + 2] = 0.45f;
    }
    Layer layer = new_layer(n, n, LayerMode::Fill);
    layer.defaults.length = 6.0f;
    layer.defaults.randomness = 0.0f;
    layer.defaults.gravity = 0.0f;
    layer.defaults.photo_colour = 0.0f;
    layer.defaults.density = 0.5f;
    REQUIRE(layer.direction == LayerDirection::Photo);
    const Image matte = ones(n, n);
    LayerMaps maps;
    maps.matte = &matte;
    maps.orientation = &field;
    Groom g;
    grow_fill(g, layer, 0, surface, maps);
    REQUIRE(g.size() > 500);
    const double err = mean_hair_axis_error(g, 3, [&](const P3&) { return std::pair<double, double>{ux, uy}; });
    CAPTURE(err);
    CHECK(err <= 3.0);
}

TEST_CASE("The strands' visible length is read back from dashes of known length, and sets a new layer's hair length", "[strands][fidelity]") {
    // Dashes unlike the table's own: 1.5 px wide, at 110 degrees, brightness from two levels (a
    // dark undercoat, light guard hairs), on a 160 px picture; their length is read back within 25 %.
    auto dashes = [](double length) {
        const int n = 160;
        Image im(n, n, 3, 0.05f);
        Rng rng(17);
        const double a = 110.0 * kPi / 180, ux = std::cos(a), uy = std::sin(a);
        const int count = int(2.5 * n * n / length);
        for (int k = 0; k < count; ++k) {
            const double x0 = -length + (n + 2 * length) * rng.uniform(), y0 = -length + (n + 2 * length) * rng.uniform();
            const float b = rng.uniform() < 0.5 ? 0.04f : 0.35f;
            for (int y = 0; y < n; ++y) {
                if (std::fabs(y - y0) > length + 2) continue;
                for (int x = 0; x < n; ++x) {
                    if (std::fabs(x - x0) > length + 2) continue;
                    const double px = x + 0.5 - x0, py = y + 0.5 - y0;
                    const double t = std::clamp(px * ux + py * uy, 0.0, length);
                    const double d = std::hypot(px - t * ux, py - t * uy);
                    const float c = float(std::clamp(1.25 - d, 0.0, 1.0));
                    float* p = im.pixel(x, y);
                    for (int ch = 0; ch < 3; ++ch) p[ch] += (b - p[ch]) * c;
                }
            }
        }
        return im;
    };
    for (double length : {4.0, 8.0, 14.0}) {
        const StrandScale s = estimate_strand_scale(dashes(length));
        CAPTURE(length, s.strand_px, s.dash_px);
        CHECK(s.dash_px == Approx(length).epsilon(0.25));
    }
    // Longer strands, longer hairs; a matte of too few pixels says nothing, and the layer keeps
    // the length of its photo's size.
    const StrandScale short_s = estimate_strand_scale(dashes(4.0)), long_s = estimate_strand_scale(dashes(14.0));
    CHECK(strand_hair_length(long_s.dash_px, 512, 512) > 2.0f * strand_hair_length(short_s.dash_px, 512, 512));
    Image few(160, 160, 1, 0.0f);
    for (int y = 0; y < 10; ++y)
        for (int x = 0; x < 10; ++x) few.at(x, y) = 1.0f;
    const StrandScale none = estimate_strand_scale(dashes(8.0), &few);
    CHECK(none.dash_px == 0.0);
    Layer l = new_layer(512, 512, LayerMode::Fill);
    const float base = l.defaults.length;
    apply_strand_length(l, none.dash_px, 512, 512);
    CHECK(l.defaults.length == base);
    apply_strand_length(l, 1000.0, 512, 512);  // absurd: held at 3 x
    CHECK(l.defaults.length == Approx(3.0f * base));
    const Image small = ones(8, 8);
    CHECK_THROWS_AS(estimate_strand_scale(dashes(8.0), &small), UsageError);
}

TEST_CASE("The strands' width across grows with the width of dashes", "[strands][fidelity]") {
    // Dashes 12 px long, at 110 degrees, of two brightness levels, on a 160 px picture, w wide
    // (coverage of a w px band, antialiased over a pixel).
    auto dashes = [](double w) {
        const int n = 160;
        const double length = 12.0;
        Image im(n, n, 3, 0.05f);
        Rng rng(23);
        const double a = 110.0 * kPi / 180, ux = std::cos(a), uy = std::sin(a);
        const int count = int(2.5 * n * n / (length * std::max(1.0, w)));
        for (int k = 0; k < count; ++k) {
            const double x0 = -length + (n + 2 * length) * rng.uniform(), y0 = -length + (n + 2 * length) * rng.uniform();
            const float b = rng.uniform() < 0.5 ? 0.04f : 0.35f;
            for (int y = 0; y < n; ++y) {
                if (std::fabs(y - y0) > length + w + 2) continue;
                for (int x = 0; x < n; ++x) {
                    if (std::fabs(x - x0) > length + w + 2) continue;
                    const double px = x + 0.5 - x0, py = y + 0.5 - y0;
                    const double t = std::clamp(px * ux + py * uy, 0.0, length);
                    const double d = std::hypot(px - t * ux, py - t * uy);
                    const float c = float(std::clamp(0.5 * w + 0.5 - d, 0.0, 1.0));
                    float* p = im.pixel(x, y);
                    for (int ch = 0; ch < 3; ++ch) p[ch] += (b - p[ch]) * c;
                }
            }
        }
        return im;
    };
    // strand_width on its band (grain 1 px to detail 2 px): a sharp 1.5 px dash reads as about
    // 1.04 px, 5 px as about 1.39, and it saturates past the band (docs/fidelity.md).
    std::vector<double> read;
    for (double w : {1.5, 3.0, 5.0}) {
        const StrandScale s = estimate_strand_scale(dashes(w));
        CAPTURE(w, s.width_px);
        read.push_back(s.width_px);
    }
    CHECK(read[0] == Approx(1.04).margin(0.1));
    CHECK(read[1] > read[0] + 0.1);
    CHECK(read[2] > read[1] + 0.1);
    const Image wide = dashes(3.0), mask(160, 160, 1, 1.0f);
    FidelityStats st = fidelity(wide, wide, mask);
    CHECK(st.width_ratio == Approx(1.0));  // compare reports it
    CHECK(st.photo_width_px == Approx(read[1]).epsilon(0.05));
}
