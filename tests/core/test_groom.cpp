// Growing hair: counts, distribution, shape, strokes, determinism and export.
#include <catch2/catch.hpp>
#include <cmath>
#include <fstream>
#include <map>
#include <sstream>

#include "pelt/error.hpp"
#include "pelt/groom.hpp"
#include "pelt/pipeline.hpp"
#include "pelt/hair_export.hpp"
#include "pelt/parallel.hpp"
#include "test_support.hpp"

using namespace pelt;

namespace {

Image plane(int w, int h, float slope_x = 0.0f) {
    Image d(w, h, 1);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) d.at(x, y) = slope_x * float(x);
    return d;
}

Image dome(int w, int h, float R) {
    Image d(w, h, 1);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            const float dx = x + 0.5f - w / 2.0f, dy = y + 0.5f - h / 2.0f;
            d.at(x, y) = std::sqrt(std::max(0.0f, R * R - dx * dx - dy * dy));
        }
    return d;
}

using test::fill_layer;

Stroke line_stroke(float x0, float y0, float x1, float y1, float radius, std::uint64_t seed, int n = 30) {
    Stroke s;
    s.radius = radius;
    s.seed = seed;
    for (int i = 0; i <= n; ++i) {
        const float t = float(i) / n;
        s.points.push_back({x0 + (x1 - x0) * t, y0 + (y1 - y0) * t, 1.0f});
    }
    return s;
}

double angle_deg(float ax, float ay, float bx, float by) {
    const double d = (ax * bx + ay * by) / (std::hypot(ax, ay) * std::hypot(bx, by));
    return std::acos(std::clamp(d, -1.0, 1.0)) * 180.0 / M_PI;
}

P3 tip(const Groom& g, std::size_t h) {
    const HairPoint& p = g.points[g.first[h] + 3u * g.segments[h]];
    return {p.x, p.y, p.z};
}

}  // namespace

TEST_CASE("Hair counts match density times 3D area within Poisson bounds", "[groom]") {
    for (float slope : {0.0f, 0.75f}) {
        Image depth = plane(101, 81, slope);
        Surface s(depth);
        Groom g;
        const float density = 1.7f;
        grow_fill(g, fill_layer(density), 0, s, {});
        const double area = 100.0 * 80.0 * std::sqrt(1.0 + slope * slope);
        const double expected = density * area;
        CAPTURE(slope, g.size(), expected);
        CHECK(std::fabs(double(g.size()) - expected) < 4.0 * std::sqrt(expected));
    }
}

TEST_CASE("Roots are uniformly distributed (chi-square over cells)", "[groom]") {
    Image depth = plane(141, 141);
    Surface s(depth);
    Groom g;
    grow_fill(g, fill_layer(0.35f), 0, s, {});
    // 7 x 7 bins of 20 px over the 140 x 140 mesh (not aligned with the triangles).
    const int bins = 7;
    std::vector<double> count(bins * bins, 0.0);
    for (std::size_t h = 0; h < g.size(); ++h) {
        const P3 r = g.root(h);
        const int bx = std::clamp(int((r.x - 0.5f) / 20.0f), 0, bins - 1), by = std::clamp(int((r.y - 0.5f) / 20.0f), 0, bins - 1);
        count[std::size_t(by * bins + bx)] += 1;
    }
    const double e = double(g.size()) / (bins * bins);
    double chi2 = 0;
    for (double c : count) chi2 += (c - e) * (c - e) / e;
    // 48 degrees of freedom: p = 0.001 at chi2 = 84.0.
    CAPTURE(chi2, g.size());
    CHECK(chi2 < 84.0);
}

TEST_CASE("Every root lies on the depth surface and its normal is the surface's", "[groom]") {
    Image depth = dome(90, 70, 40);
    Surface s(depth);
    Groom g;
    grow_fill(g, fill_layer(0.5f), 0, s, {});
    REQUIRE(g.size() > 1000);
    double worst = 0, worst_n = 0;
    for (std::size_t h = 0; h < g.size(); ++h) {
        const P3 r = g.root(h);
        worst = std::max(worst, double(std::fabs(r.z - s.height_at(r.x, r.y))));
        const P3 n = g.root_normal(h);
        // Against the nearest vertex's normal, away from the rim where normals turn fast.
        const P3 sn = s.vertex_normal(std::clamp(int(std::lround(r.x - 0.5f)), 0, 89), std::clamp(int(std::lround(r.y - 0.5f)), 0, 69));
        if (r.z > 15.0f) worst_n = std::max(worst_n, double(1.0f - dot(n, sn)));
    }
    CHECK(worst < 1e-3);
    CHECK(worst_n < 0.02);
}

TEST_CASE("With flatness 1 hairs stay in the tangent plane", "[groom]") {
    // Along a stroke both the initial direction and the pull lie in the tangent plane.
    Image depth = dome(120, 120, 56);
    Surface s(depth);
    Stroke st = line_stroke(30, 60, 90, 60, 16, 3);
    st.params.flatness = 1.0f;
    st.params.randomness = 0.0f;
    st.params.length = 8.0f;
    Groom g;
    apply_stroke(g, st, 0, Layer{}, 0, s, {});
    REQUIRE(g.size() > 500);
    double worst = 0;
    for (std::size_t h = 0; h < g.size(); ++h) {
        const P3 r = g.root(h), nr = g.root_normal(h);
        for (int k = 1; k <= 8; ++k) {
            const P3 p = g.segment(h, 0).eval(float(k) / 8.0f);
            worst = std::max(worst, double(std::fabs(dot(p - r, nr)) / g.length(h)));
        }
    }
    CAPTURE(worst);
    CHECK(worst < 0.01);
    // With flatness 0 they stand up along the normal.
    Layer l = fill_layer(0.3f);
    l.defaults.flatness = 0.0f;
    l.defaults.randomness = 0.0f;
    Groom up;
    grow_fill(up, l, 0, s, {});
    double rise = 0;
    for (std::size_t h = 0; h < up.size(); ++h) rise += dot(tip(up, h) - up.root(h), up.root_normal(h)) / up.length(h);
    CHECK(rise / double(up.size()) > 0.6);
}

TEST_CASE("A leaning pen lays the hair flatter", "[groom]") {
    // The rise of the tip above the surface, per unit of length, for a stroke drawn upright, at
    // 30 degrees and at 60 degrees (tilt toward x, toward y: the same lean); flatness 0.2.
    Image depth = plane(120, 80);
    Surface s(depth);
    auto rise = [&](float tx, float ty) {
        Stroke st = line_stroke(20, 40, 100, 40, 10, 5);
        st.params.flatness = 0.2f;
        st.params.randomness = 0.0f;
        for (StrokePoint& p : st.points) {
            p.tilt_x = tx;
            p.tilt_y = ty;
        }
        Groom g;
        apply_stroke(g, st, 0, Layer{}, 0, s, {});
        REQUIRE(g.size() > 300);
        double r = 0;
        for (std::size_t h = 0; h < g.size(); ++h) r += dot(tip(g, h) - g.root(h), g.root_normal(h)) / g.length(h);
        return r / double(g.size());
    };
    const double upright = rise(0, 0), half = rise(30, 0), flat = rise(0, 60), flat2 = rise(-42.43f, 42.43f);
    CAPTURE(upright, half, flat, flat2);
    CHECK(upright > 0.6);        // flatness 0.2: mostly standing
    CHECK(half < upright - 0.1);
    CHECK(flat < half - 0.1);
    CHECK(flat < 0.08);          // laid down along the surface (gravity off, no randomness)
    CHECK(std::abs(flat2 - flat) < 0.01);
}

TEST_CASE("Painted hairs follow the stroke", "[groom]") {
    Image depth = dome(160, 120, 70);
    Surface s(depth);
    Layer l;
    for (auto [dx, dy] : {std::pair{1.0f, 0.0f}, std::pair{0.6f, 0.8f}, std::pair{-0.8f, 0.6f}}) {
        Stroke st = line_stroke(80 - 40 * dx, 60 - 40 * dy, 80 + 40 * dx, 60 + 40 * dy, 12.0f, 9);
        st.params.flatness = 0.9f;
        Groom g;
        apply_stroke(g, st, 0, l, 0, s, {});
        REQUIRE(g.size() > 200);
        double mean = 0;
        for (std::size_t h = 0; h < g.size(); ++h) {
            const P3 d = tip(g, h) - g.root(h);
            mean += angle_deg(d.x, d.y, dx, dy);
        }
        mean /= double(g.size());
        CAPTURE(dx, dy, mean);
        CHECK(mean < 12.0);
    }
}

// Issue 31 section 2: a stroke's sides are a fringe, not a wall of parallel hairs: the hairs rooted
// at its edge turn outward (up to 20 degrees at the radius), those along its middle follow it.
TEST_CASE("A stroke's sides fan out into a fringe and its middle follows the stroke", "[groom]") {
    Image depth = dome(200, 120, 400);  // nearly flat
    Surface s(depth);
    Layer l;
    Stroke st = line_stroke(30, 60, 170, 60, 16.0f, 5);
    st.params.flatness = 1.0f;
    st.params.randomness = 0.0f;
    st.params.gravity = 0.0f;
    Groom g;
    apply_stroke(g, st, 0, l, 0, s, {});
    REQUIRE(g.size() > 500);
    double middle = 0, edge = 0;
    int n_middle = 0, n_edge = 0, outward = 0;
    for (std::size_t h = 0; h < g.size(); ++h) {
        const P3 r = g.root(h), d = tip(g, h) - r;
        if (r.x < 50 || r.x > 150) continue;  // clear of the round ends
        const float side = r.y - 60.0f;       // the stroke runs along +x: + is to its right (y down)
        const double a = angle_deg(d.x, d.y, 1.0f, 0.0f);
        if (std::fabs(side) < 0.3f * st.radius) {
            middle += a;
            ++n_middle;
        } else if (std::fabs(side) > 0.8f * st.radius) {
            edge += a;
            ++n_edge;
            outward += (d.y > 0) == (side > 0);
        }
    }
    REQUIRE(n_middle > 100);
    REQUIRE(n_edge > 50);
    middle /= n_middle;
    edge /= n_edge;
    CAPTURE(middle, edge, outward, n_edge);
    CHECK(middle < 3.0);
    CHECK(edge > 10.0);
    CHECK(edge < 21.0);
    CHECK(outward == n_edge);  // every edge hair turns away from the stroke, none across it
}

namespace {
// The stroke grown as the app's live preview grows it, an event of `step` points at a time: each
// piece from the last point grown before, its round end deferred, the cells grown marked.
Groom grow_in_pieces(const Stroke& whole, std::size_t step, const Surface& s, const Layer& l) {
    Groom pieces;
    std::vector<std::uint8_t> cells;
    std::size_t grown = 1;  // points grown so far (a lone first point grows nothing yet)
    for (std::size_t n = 1 + step; grown < whole.points.size(); n += step) {
        n = std::min(n, whole.points.size());
        Stroke part = whole;
        part.points.assign(whole.points.begin() + std::ptrdiff_t(grown - 1), whole.points.begin() + std::ptrdiff_t(n));
        GroomOptions opt;
        opt.defer_end_cap = n < whole.points.size();  // the last piece: the release
        opt.grown_cells = &cells;
        apply_stroke(pieces, part, 0, l, 0, s, {}, opt);
        grown = n;
    }
    return pieces;
}

// The hairs as a set: (root x, root y, every control point), sorted.
std::vector<std::vector<float>> hair_set(const Groom& g) {
    std::vector<std::vector<float>> out;
    for (std::size_t h = 0; h < g.size(); ++h) {
        std::vector<float> v;
        for (std::uint32_t k = g.first[h]; k < g.first[h] + 3u * g.segments[h] + 1u; ++k) {
            v.push_back(g.points[k].x);
            v.push_back(g.points[k].y);
            v.push_back(g.points[k].z);
        }
        out.push_back(std::move(v));
    }
    std::sort(out.begin(), out.end());
    return out;
}
}  // namespace

// Issue 13 section 2: the live preview grows a stroke piece by piece; the pieces together are the
// stroke's hairs, each cell grown once with its place on the whole stroke: no seams (missing or
// doubled cells, or cells grown at the edge of a piece's brush), no burst where it starts.
TEST_CASE("A stroke grown piece by piece has the hairs of the whole stroke", "[groom]") {
    Image depth = plane(240, 160);
    Surface s(depth);
    Layer l;
    Stroke whole;
    whole.radius = 12.0f;
    whole.smoothing = 0;
    whole.params.density = 1.0f;
    whole.params.length = 10.0f;
    SECTION("straight: exactly the same hairs, whatever the events") {
        for (int i = 0; i <= 50; ++i) whole.points.push_back({30.0f + 3.0f * float(i), 60.0f, 1.0f});
        Groom all;
        apply_stroke(all, whole, 0, l, 0, s, {});
        REQUIRE(all.size() > 2000);
        for (std::size_t step : {1, 3, 7}) {
            CAPTURE(step);
            CHECK(hair_set(grow_in_pieces(whole, step, s, l)) == hair_set(all));
        }
    }
    SECTION("curved: the same hairs but for a few cells where the curve turns") {
        for (int i = 0; i <= 60; ++i) {
            const float a = 3.4f + 2.6f * float(i) / 60.0f;
            whole.points.push_back({120.0f + 80.0f * std::cos(a), 140.0f + 80.0f * std::sin(a), 1.0f});
        }
        Groom all;
        apply_stroke(all, whole, 0, l, 0, s, {});
        const Groom pieces = grow_in_pieces(whole, 1, s, l);
        CAPTURE(all.size(), pieces.size());
        CHECK(std::abs(double(pieces.size()) - double(all.size())) < 0.02 * double(all.size()));
        // The same roots; each hair's direction (root to tip) within a few degrees of the whole
        // stroke's (a cell's nearest point on a curve can lie on the piece before).
        std::map<std::pair<float, float>, P3> dir;
        auto tip_dir = [](const Groom& g, std::size_t h) {
            const HairPoint& r = g.points[g.first[h]];
            const HairPoint& t = g.points[g.first[h] + 3u * g.segments[h]];
            return normalize(P3{t.x - r.x, t.y - r.y, t.z - r.z});
        };
        for (std::size_t h = 0; h < all.size(); ++h) dir[{all.root(h).x, all.root(h).y}] = tip_dir(all, h);
        std::size_t same_root = 0;
        double worst = 0, sum = 0;
        for (std::size_t h = 0; h < pieces.size(); ++h) {
            const auto it = dir.find({pieces.root(h).x, pieces.root(h).y});
            if (it == dir.end()) continue;
            ++same_root;
            const double deg = std::acos(std::clamp(double(dot(it->second, tip_dir(pieces, h))), -1.0, 1.0)) * 57.29578;
            worst = std::max(worst, deg);
            sum += deg;
        }
        CAPTURE(same_root, worst, sum / double(same_root));
        CHECK(double(same_root) > 0.99 * double(all.size()));
        CHECK(sum / double(same_root) < 1.0);  // degrees, on average
        CHECK(worst < 15.0);
    }
}

TEST_CASE("Straight hairs are one exact cubic of the set length", "[groom]") {
    Image depth = dome(80, 80, 36);
    Surface s(depth);
    Layer l = fill_layer(0.2f);
    l.defaults.length_variation = 0.0f;
    l.defaults.length = 11.0f;
    Groom g;
    grow_fill(g, l, 0, s, {});
    for (std::size_t h = 0; h < g.size(); ++h) {
        REQUIRE(g.segments[h] == 1);
        // Eq. 2 integrates to a parabola: the cubic's third difference vanishes.
        const Cubic c = g.segment(h, 0);
        const P3 d3 = c.b[3] - c.b[2] * 3.0f + c.b[1] * 3.0f - c.b[0];
        REQUIRE(length(d3) < 1e-3f);
        REQUIRE(g.length(h) == Approx(11.0).epsilon(0.01));
    }
    // Width tapers from root to tip.
    const HairPoint* p = &g.points[g.first[0]];
    CHECK(p[0].radius == Approx(0.5 * l.defaults.thickness));
    CHECK(p[3].radius == Approx(0.5 * l.defaults.thickness * (1 - l.defaults.taper)));
}

TEST_CASE("Curly hairs are fitted by several cubics within the error bound", "[groom][bezier]") {
    Image depth = plane(60, 60);
    Surface s(depth);
    Layer l = fill_layer(0.05f);
    l.defaults.curl = 3.0f;
    l.defaults.curl_radius = 0.1f;
    l.defaults.length = 30.0f;
    GroomOptions opt;
    Groom g;
    grow_fill(g, l, 0, s, {}, opt);
    REQUIRE(g.size() > 50);
    std::size_t multi = 0;
    for (std::size_t h = 0; h < g.size(); ++h) multi += g.segments[h] > 1;
    CHECK(multi == g.size());
    // The fitter's bound on a helix sampled like the model's curve.
    std::vector<P3> helix;
    for (int k = 0; k <= 50; ++k) {
        const float t = k / 50.0f, th = 6.2831853f * 3.0f * t;
        helix.push_back({3.0f * std::cos(th), 3.0f * std::sin(th), 30.0f * t});
    }
    for (float tol : {0.2f, 0.05f, 0.01f}) {
        const std::vector<P3> c = fit_cubics(helix, tol, 64);
        CAPTURE(tol, c.size());
        CHECK(fit_error(helix, c) <= tol * 1.001f);
    }
    // A straight line needs one segment.
    std::vector<P3> line;
    for (int k = 0; k <= 20; ++k) line.push_back({float(k), 2.0f * k, 0.0f});
    CHECK(fit_cubics(line, 0.01f).size() == 4);
}

TEST_CASE("Comb changes directions and not counts", "[groom]") {
    Image depth = plane(120, 100);
    Surface s(depth);
    Layer l = fill_layer(0.4f);
    l.defaults.flatness = 0.8f;
    Groom before;
    grow_fill(before, l, 0, s, {});
    Stroke comb = line_stroke(10, 50, 110, 50, 15.0f, 4);
    comb.tool = Tool::Comb;
    l.strokes.push_back(comb);
    Groom after = before;
    apply_stroke(after, comb, 0, l, 0, s, {});
    REQUIRE(after.size() == before.size());
    double mean_in = 0, mean_in_before = 0;
    std::size_t in = 0, far_changed = 0;
    for (std::size_t h = 0; h < after.size(); ++h) {
        const P3 r = after.root(h);
        REQUIRE(r == before.root(h));
        const P3 d = tip(after, h) - r, d0 = tip(before, h) - r;
        const float dist = std::fabs(r.y - 50.0f);
        if (dist < 8.0f && r.x > 20 && r.x < 100) {
            mean_in += angle_deg(d.x, d.y, 1, 0);
            mean_in_before += angle_deg(d0.x, d0.y, 1, 0);
            ++in;
        }
        if (dist > 16.0f) far_changed += !(tip(after, h) == tip(before, h));
    }
    CAPTURE(mean_in / in, mean_in_before / in);
    CHECK(mean_in / in < 20.0);          // now along the comb
    CHECK(mean_in_before / in > 60.0);   // before: down the picture (gravity)
    CHECK(far_changed == 0);
}

TEST_CASE("Erase removes exactly the hairs under its footprint", "[groom]") {
    Image depth = plane(120, 100);
    Surface s(depth);
    Layer l = fill_layer(0.4f);
    Groom g;
    grow_fill(g, l, 0, s, {});
    Stroke er = line_stroke(30, 30, 90, 70, 10.0f, 2);
    er.tool = Tool::Erase;
    er.smoothing = 0.0f;
    Groom after = g;
    apply_stroke(after, er, 0, l, 0, s, {});
    auto dist = [&](P3 r) {
        const float ux = 60, uy = 40, t = std::clamp(((r.x - 30) * ux + (r.y - 30) * uy) / (ux * ux + uy * uy), 0.0f, 1.0f);
        return std::hypot(r.x - (30 + t * ux), r.y - (30 + t * uy));
    };
    std::size_t inside = 0;
    for (std::size_t h = 0; h < g.size(); ++h) inside += dist(g.root(h)) <= 10.0f;
    CHECK(after.size() == g.size() - inside);
    for (std::size_t h = 0; h < after.size(); ++h) REQUIRE(dist(after.root(h)) > 10.0f - 1e-3f);
    CHECK(inside > 100);
}

TEST_CASE("Hairs are bit-identical for 1 and N threads", "[groom][determinism]") {
    Image depth = dome(150, 110, 60);
    Surface s(depth);
    Document doc;
    Layer l = fill_layer(0.3f);
    l.defaults.clumping = 0.5f;
    l.strokes.push_back(line_stroke(20, 20, 130, 90, 14, 5));
    Stroke curly = line_stroke(130, 20, 20, 90, 10, 6);
    curly.params.curl = 2.0f;
    l.strokes.push_back(curly);
    Stroke comb = line_stroke(75, 5, 75, 105, 20, 7);
    comb.tool = Tool::Comb;
    l.strokes.push_back(comb);
    doc.layers.push_back(l);
    const std::vector<LayerMaps> maps(1);
    Groom a, b, c;
    {
        ThreadLimit one(1);
        a = groom_layers(doc, s, maps);
    }
    {
        ThreadLimit two(2);
        b = groom_layers(doc, s, maps);
    }
    {
        ThreadLimit five(5);
        c = groom_layers(doc, s, maps);
    }
    REQUIRE(a.size() > 1000);
    CHECK(a == b);
    CHECK(a == c);
}

TEST_CASE("Each stroke owns its seed: removing or editing one leaves the others' hairs", "[groom][determinism]") {
    Image depth = dome(160, 120, 70);
    Surface s(depth);
    Document doc;
    Layer l;
    l.strokes = {line_stroke(20, 30, 140, 30, 12, 11), line_stroke(20, 60, 140, 60, 12, 22), line_stroke(20, 90, 140, 90, 12, 33)};
    doc.layers.push_back(l);
    const std::vector<LayerMaps> maps(1);
    const Groom all = groom_layers(doc, s, maps);
    auto hairs_of = [](const Groom& g, std::uint32_t source) {
        std::vector<HairPoint> pts;
        for (std::size_t h = 0; h < g.size(); ++h)
            if (g.source[h] == source) pts.insert(pts.end(), g.points.begin() + g.first[h], g.points.begin() + g.first[h] + 4);
        return pts;
    };
    Document edited = doc;
    edited.layers[0].strokes[1].radius = 20;
    edited.layers[0].strokes[1].params.length = 30;
    const Groom e = groom_layers(edited, s, maps);
    CHECK(hairs_of(e, 0) == hairs_of(all, 0));
    CHECK(hairs_of(e, 2) == hairs_of(all, 2));
    CHECK(!(hairs_of(e, 1) == hairs_of(all, 1)));
    Document removed = doc;
    removed.layers[0].strokes.erase(removed.layers[0].strokes.begin() + 1);
    const Groom r = groom_layers(removed, s, maps);
    CHECK(hairs_of(r, 0) == hairs_of(all, 0));
    CHECK(hairs_of(r, 1) == hairs_of(all, 2));  // the third stroke is now the second
}

TEST_CASE("Modulation maps and pressure scale density and length", "[groom]") {
    Image depth = plane(101, 61);
    Surface s(depth);
    Image dens(101, 61, 1, 1.0f), len(101, 61, 1, 0.5f);
    for (int y = 0; y < 61; ++y)
        for (int x = 0; x < 50; ++x) dens.at(x, y) = 0.0f;  // no hair on the left
    Layer l = fill_layer(0.5f);
    l.defaults.length_variation = 0;
    LayerMaps maps;
    maps.density = &dens;
    maps.length = &len;
    Groom g;
    grow_fill(g, l, 0, s, maps);
    REQUIRE(g.size() > 500);
    for (std::size_t h = 0; h < g.size(); ++h) REQUIRE(g.root(h).x > 49.0f);
    CHECK(g.length(0) == Approx(0.5 * l.defaults.length).epsilon(0.01));
    // Pressure mapped to density: half the pressure, about half the hairs.
    Stroke full = line_stroke(10, 30, 90, 30, 10, 3), half = full;
    for (auto& p : half.points) p.pressure = 0.5f;
    Groom gf, gh;
    apply_stroke(gf, full, 0, Layer{}, 0, s, {});
    apply_stroke(gh, half, 0, Layer{}, 0, s, {});
    CHECK(double(gh.size()) / double(gf.size()) == Approx(0.5).margin(0.05));
    CHECK(estimate_stroke_hairs(full, s, {}) == Approx(double(gf.size())).epsilon(0.05));
}

TEST_CASE("Clumping draws the tips of a clump together", "[groom]") {
    Image depth = plane(80, 80);
    Surface s(depth);
    auto spread = [&](float clumping) {
        Layer l = fill_layer(1.0f);
        l.defaults.clumping = clumping;
        l.defaults.clump_size = 40.0f;  // clumps much larger than the 8 px cells measured
        l.defaults.randomness = 0.3f;
        l.defaults.flatness = 0.3f;
        Groom g;
        grow_fill(g, l, 0, s, {});
        // Distance from each tip to the mean tip of the hairs rooted in the same 8 px cell.
        std::map<int, std::pair<P3, int>> cells;
        for (std::size_t h = 0; h < g.size(); ++h) {
            const P3 r = g.root(h);
            auto& c = cells[int(r.y / 8) * 100 + int(r.x / 8)];
            c.first += tip(g, h);
            c.second += 1;
        }
        // The median: cells on the border of two clumps see two tips far apart.
        std::vector<double> d;
        for (std::size_t h = 0; h < g.size(); ++h) {
            const P3 r = g.root(h);
            const auto& c = cells[int(r.y / 8) * 100 + int(r.x / 8)];
            d.push_back(length(tip(g, h) - c.first * (1.0f / c.second)));
        }
        std::nth_element(d.begin(), d.begin() + d.size() / 2, d.end());
        return d[d.size() / 2];
    };
    const double loose = spread(0.0f), tight = spread(1.0f);
    CAPTURE(loose, tight);
    CHECK(tight < 0.7 * loose);
}

TEST_CASE("A document over the hair budget is refused before growing", "[groom][errors]") {
    Image depth = plane(400, 300);
    Surface s(depth);
    GroomOptions opt;
    opt.max_hairs = 100000;
    Groom g;
    CHECK_THROWS_WITH(grow_fill(g, fill_layer(5.0f), 0, s, {}, opt), Catch::Contains("over the budget of 100000"));
    CHECK(g.size() == 0);
    Stroke empty;
    CHECK_THROWS_AS(apply_stroke(g, empty, 0, Layer{}, 0, s, {}), UsageError);
}

TEST_CASE("HAIR export reads back and pbrt export has one curve per hair", "[groom][export]") {
    pelt::test::TempDir tmp;
    Image depth = dome(60, 50, 24);
    Surface s(depth);
    Layer l = fill_layer(0.2f);
    l.defaults.curl = 1.5f;
    Groom g;
    grow_fill(g, l, 0, s, {});
    REQUIRE(g.size() > 100);
    HairExportOptions opt;
    opt.samples_per_segment = 4;
    write_hair_file(tmp.path("g.hair"), g, opt);
    const HairFile f = read_hair_file(tmp.path("g.hair"));
    REQUIRE(f.strands == g.size());
    std::size_t at = 0;
    for (std::size_t h = 0; h < g.size(); ++h) {
        REQUIRE(f.segments[h] == g.segments[h] * 4);
        const P3 r = g.root(h);
        REQUIRE(f.xyz[at * 3] == r.x);
        REQUIRE(f.xyz[at * 3 + 1] == -r.y);  // y up in the file
        REQUIRE(f.xyz[at * 3 + 2] == r.z);
        REQUIRE(f.thickness[at] == Approx(l.defaults.thickness));
        const P3 t = tip(g, h);
        const std::size_t last = at + f.segments[h];
        REQUIRE(f.xyz[last * 3] == Approx(t.x).margin(1e-4));
        at = last + 1;
    }
    CHECK(at == f.points);
    write_pbrt_file(tmp.path("g.pbrt"), g, 60, 50);
    std::ifstream in(tmp.path("g.pbrt"));
    std::stringstream ss;
    ss << in.rdbuf();
    const std::string text = ss.str();
    std::size_t curves = 0;
    for (std::size_t p = text.find("Shape \"curve\""); p != std::string::npos; p = text.find("Shape \"curve\"", p + 1)) ++curves;
    CHECK(curves == g.size());
    CHECK(text.find("\"string type\" \"flat\"") != std::string::npos);
    // A corrupt HAIR file is refused.
    pelt::test::truncate_copy(tmp.path("g.hair"), tmp.path("cut.hair"), 300);
    CHECK_THROWS_WITH(read_hair_file(tmp.path("cut.hair")), Catch::Contains("truncated"));
}

TEST_CASE("Groom memory stays under 100 bytes per hair", "[groom]") {
    Image depth = plane(201, 201);
    Surface s(depth);
    Groom g;
    grow_fill(g, fill_layer(1.0f), 0, s, {});
    g.points.shrink_to_fit();
    const double per_hair = double(g.bytes()) / double(g.size());
    CAPTURE(per_hair);
    CHECK(per_hair <= 100.0);
}

TEST_CASE("photo_colour takes each hair's colours from the photo along its length and only from inside its matte", "[groom]") {
    Image depth = plane(60, 40);
    Surface s(depth);
    Image photo(60, 40, 4);
    for (int y = 0; y < 40; ++y)
        for (int x = 0; x < 60; ++x) {
            float* p = photo.pixel(x, y);
            p[0] = x < 30 ? 0.6f : 0.1f;  // reddish left, bluish right
            p[1] = 0.2f;
            p[2] = x < 30 ? 0.1f : 0.6f;
            p[3] = 1.0f;
        }
    Layer l = fill_layer(0.3f);
    l.defaults.photo_colour = 1.0f;
    l.defaults.luminance_variation = 0.0f;
    l.defaults.length_variation = 0.0f;
    l.defaults.length = 16.0f;
    l.defaults.flatness = 1.0f;
    l.defaults.randomness = 0.0f;
    l.gravity = {1.0f, 0.0f, 0.0f};  // hairs lie toward +x: some root left of x = 30 and end right of it
    const Rgb r0 = l.defaults.root_colour, t0 = l.defaults.tip_colour;
    const float dark = luminance_of(r0.r, r0.g, r0.b) / luminance_of(t0.r, t0.g, t0.b);
    auto colour_at = [&](float x, float k) { return x < 30.0f ? Rgb{0.6f * k, 0.2f * k, 0.1f * k} : Rgb{0.1f * k, 0.2f * k, 0.6f * k}; };
    const float white = photo_white_level(photo);
    CHECK(white == Approx(luminance_of(0.6f, 0.2f, 0.1f)).epsilon(0.01));
    SECTION("no matte: root and tip each take the pixel they lie over") {
        const Image albedo = layer_albedo(photo, Image(), nullptr);
        LayerMaps maps;
        maps.albedo = &albedo;
        Groom g;
        grow_fill(g, l, 0, s, maps);
        REQUIRE(g.size() > 100);
        int crossing = 0;
        for (std::size_t h = 0; h < g.size(); ++h) {
            const float rx = g.root(h).x, tx = g.points[g.first[h] + 3u * g.segments[h]].x;
            // The albedo's hue is the photo's at the scale of its pattern (a 2 px Gaussian): 6 px
            // from the edge it is the side's own.
            if (std::fabs(rx - 30.0f) < 6.0f || std::fabs(tx - 30.0f) < 6.0f) continue;
            crossing += rx < 30.0f && tx > 30.0f;
            const Rgb tip = g.tip_rgb(h), root = g.root_rgb(h);
            // The albedo is the photo over its white level, capped at 1 keeping the hue; the root
            // keeps the parameters' darkening.
            auto capped = [](Rgb c, float k) {
                const float m = std::max({c.r, c.g, c.b});
                const float f = (m > 1.0f ? 1.0f / m : 1.0f) * k;
                return Rgb{c.r * f, c.g * f, c.b * f};
            };
            const Rgb ct = capped(colour_at(tx, 1.0f / white), 1.0f), cr = capped(colour_at(rx, 1.0f / white), dark);
            REQUIRE(tip.r == Approx(ct.r).margin(0.01));
            REQUIRE(tip.b == Approx(ct.b).margin(0.01));
            REQUIRE(root.r == Approx(cr.r).margin(0.01));
            REQUIRE(root.b == Approx(cr.b).margin(0.01));
        }
        CHECK(crossing > 20);  // hairs running from red into blue are red at the root and blue at the tip
    }
    SECTION("a matte over the left half: hairs reaching past it keep the colour inside") {
        Image matte(60, 40, 1, 0.0f);
        for (int y = 0; y < 40; ++y)
            for (int x = 0; x < 30; ++x) matte.at(x, y) = 1.0f;
        const Image albedo = layer_albedo(photo, Image(), &matte);
        LayerMaps maps;
        maps.albedo = &albedo;
        maps.matte = &matte;
        Groom g;
        grow_fill(g, l, 0, s, maps);
        REQUIRE(g.size() > 50);
        int past = 0;
        for (std::size_t h = 0; h < g.size(); ++h) {
            const Rgb tip = g.tip_rgb(h);
            past += g.points[g.first[h] + 3u * g.segments[h]].x > 31.0f;
            REQUIRE(tip.r > 2.0f * tip.b);  // red, never the blue beside the matte
        }
        CHECK(past > 10);
    }
}

// The evaluation grows "the same fur" on two depths (GroomOptions::count_surface): each cell's
// count comes from the counting surface, so the roots lie at the same places in the picture.
TEST_CASE("With a counting surface, a fill grows its roots at the same places on another depth", "[groom]") {
    Image a = dome(80, 80, 30), b = dome(80, 80, 18);
    Surface sa(a), sb(b);
    Layer l = fill_layer(1.0f);
    Groom ga, gb, gc;
    grow_fill(ga, l, 0, sa, {});
    GroomOptions o;
    o.count_surface = &sa;
    grow_fill(gb, l, 0, sb, {}, o);
    grow_fill(gc, l, 0, sb, {});
    REQUIRE(ga.size() > 3000);
    REQUIRE(gb.size() == ga.size());
    for (std::size_t h = 0; h < ga.size(); ++h) {
        REQUIRE(gb.root(h).x == Approx(ga.root(h).x).margin(1e-4));
        REQUIRE(gb.root(h).y == Approx(ga.root(h).y).margin(1e-4));
    }
    CHECK(gc.size() != ga.size());  // counted on its own (flatter) surface: fewer hairs
    Surface small(plane(40, 40));
    o.count_surface = &small;
    Groom gd;
    CHECK_THROWS_AS(grow_fill(gd, l, 0, sb, {}, o), UsageError);
}

// Undoing the last stroke cuts the groom in place (PaintSession::removeLastStroke): the result must
// be what filtering out the stroke's hairs gives, and a groom whose points are not laid out in hair
// order is filtered instead of cut.
TEST_CASE("Truncating a groom equals filtering out its last hairs", "[groom]") {
    const Image d = dome(120, 80, 60.0f);
    const Surface s(d);
    Groom g;
    apply_stroke(g, line_stroke(20, 40, 100, 40, 10, 7), 0, Layer{}, 0, s, {});
    const std::size_t first = g.size();
    apply_stroke(g, line_stroke(30, 20, 90, 60, 8, 9), 1, Layer{}, 0, s, {});
    REQUIRE(first > 100);
    REQUIRE(g.size() > first + 100);
    Groom cut = g, filtered = g;
    cut.truncate(first);
    std::vector<std::uint8_t> keep(g.size(), 0);
    std::fill(keep.begin(), keep.begin() + std::ptrdiff_t(first), std::uint8_t(1));
    filtered.filter(keep);
    CHECK(cut == filtered);
    CHECK(cut.points.size() == filtered.points.size());
    Groom same = g;
    same.truncate(g.size());
    CHECK(same == g);

    // The first hair's points moved to the end (as no grower lays them out): still exact.
    Groom odd = g;
    const std::size_t np = 3u * odd.segments[0] + 1u;
    const std::uint32_t at = std::uint32_t(odd.points.size());
    for (std::size_t k = 0; k < np; ++k) odd.points.push_back(odd.points[odd.first[0] + k]);
    odd.first[0] = at;
    Groom odd_filtered = odd;
    odd.truncate(first);
    odd_filtered.filter(keep);
    REQUIRE(odd.size() == first);
    for (std::size_t h = 0; h < first; ++h) {
        CHECK(odd.root(h).x == g.root(h).x);
        CHECK(odd.length(h) == g.length(h));
    }
    CHECK(odd == odd_filtered);
}

TEST_CASE("The photo's albedo keeps each pixel's brightness and takes its hue at the pattern's scale, not the pixel noise's", "[groom]") {
    // A photo with light and dark strands (the brightness alternates per pixel column), a red left
    // half and a green right half, and colour noise on every pixel (hue jitter at equal luminance).
    const int w = 80, h = 40;
    Image photo(w, h, 4);
    test::Rng rng(5);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            const float bright = x % 2 ? 0.5f : 0.25f;
            const Rgb base = x < w / 2 ? Rgb{0.8f, 0.4f, 0.3f} : Rgb{0.35f, 0.6f, 0.3f};
            const float j = 0.3f * float(rng.uniform() - 0.5);
            Rgb c{base.r * (1 + j), base.g, base.b * (1 - j)};
            const float k = bright / luminance_of(c.r, c.g, c.b);
            float* p = photo.pixel(x, y);
            p[0] = c.r * k, p[1] = c.g * k, p[2] = c.b * k, p[3] = 1.0f;
        }
    // Under a white light of 1 the albedo is the photo itself.
    const Image a = layer_albedo(photo, Image(w, h, 3, 1.0f), nullptr);
    auto red_share = [](const float* c) { return c[0] / (c[0] + c[1] + c[2]); };
    double noise_photo = 0, noise_albedo = 0, worst_lum = 0;
    int n = 0;
    for (int y = 8; y < h - 8; ++y)
        for (int x = 8; x < w - 8; ++x) {
            if (std::abs(x - w / 2) < 8) continue;
            const float* p = photo.pixel(x, y);
            const float* q = a.pixel(x, y);
            // Brightness per pixel, as the photo's.
            worst_lum = std::max(worst_lum, std::fabs(double(luminance_of(q[0], q[1], q[2])) - luminance_of(p[0], p[1], p[2])));
            const double side = x < w / 2 ? 0.8 / 1.5 : 0.35 / 1.25;  // the base's red share
            noise_photo += std::pow(red_share(p) - side, 2);
            noise_albedo += std::pow(red_share(q) - side, 2);
            ++n;
        }
    const double rp = std::sqrt(noise_photo / n), ra = std::sqrt(noise_albedo / n);
    CAPTURE(rp, ra, worst_lum);
    CHECK(worst_lum < 0.01);     // light and dark strands stay as the photo shows them
    CHECK(ra < rp / 3.0);        // the pixels' hue jitter mostly gone
    // Each half keeps its own hue.
    CHECK(red_share(a.pixel(12, 20)) > 0.45f);
    CHECK(red_share(a.pixel(w - 12, 20)) < 0.32f);
}
