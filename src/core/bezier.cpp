// Cubic Bezier evaluation and fitting. See pelt/bezier.hpp.
#include "pelt/bezier.hpp"

#include <algorithm>
#include <limits>

namespace pelt {

P3 Cubic::eval(float t) const {
    const float u = 1.0f - t;
    return b[0] * (u * u * u) + b[1] * (3 * u * u * t) + b[2] * (3 * u * t * t) + b[3] * (t * t * t);
}

P3 Cubic::derivative(float t) const {
    const float u = 1.0f - t;
    return (b[1] - b[0]) * (3 * u * u) + (b[2] - b[1]) * (6 * u * t) + (b[3] - b[2]) * (3 * t * t);
}

float Cubic::arc_length() const {
    // Gauss-Legendre nodes and weights on [0, 1].
    static const float x[5] = {0.0469100770f, 0.2307653449f, 0.5f, 0.7692346551f, 0.9530899230f};
    static const float w[5] = {0.1184634425f, 0.2393143352f, 0.2844444444f, 0.2393143352f, 0.1184634425f};
    float s = 0;
    for (int i = 0; i < 5; ++i) s += w[i] * length(derivative(x[i]));
    return s;
}

Cubic cubic_from_polynomial(P3 a0, P3 a1, P3 a2, P3 a3) {
    Cubic c;
    c.b[0] = a0;
    c.b[1] = a0 + a1 * (1.0f / 3.0f);
    c.b[2] = a0 + a1 * (2.0f / 3.0f) + a2 * (1.0f / 3.0f);
    c.b[3] = a0 + a1 + a2 + a3;
    return c;
}

namespace {

// Closest distance from p to the cubic, starting from parameter t0 (Newton on (B - p) . B', at
// most four steps). A step that leaves t where it is ends the search: the steps after it would
// compute the same values again, so the result is that of all four.
float distance_near(const Cubic& c, P3 p, float& t) {
    const P3 e0 = c.b[2] - c.b[1] * 2.0f + c.b[0], e1 = c.b[3] - c.b[2] * 2.0f + c.b[1];
    for (int it = 0; it < 4; ++it) {
        const P3 d = c.eval(t) - p;
        const P3 d1 = c.derivative(t);
        // Second derivative.
        const float u = 1.0f - t;
        const P3 d2 = e0 * (6 * u) + e1 * (6 * t);
        const float num = dot(d, d1), den = dot(d1, d1) + dot(d, d2);
        if (!(std::fabs(den) > 1e-12f)) return length(d);
        const float next = std::clamp(t - num / den, 0.0f, 1.0f);
        if (next == t) return length(d);
        t = next;
    }
    return length(c.eval(t) - p);
}

// distance_near for four points at once, one per lane of a 4-wide float vector, each lane the
// same operations in the same order as distance_near (IEEE single precision, no contraction: the
// build is ISO C++), so every distance and parameter is the scalar one bit for bit. The groom's
// fits spend most of their time here.
typedef float F4 __attribute__((vector_size(16)));
typedef int I4 __attribute__((vector_size(16)));

struct V3 {
    F4 x, y, z;
};
inline F4 dot4(const V3& a, const V3& b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
inline V3 scaled(P3 b, F4 s) { return {b.x * s, b.y * s, b.z * s}; }
inline V3 add(const V3& a, const V3& b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
inline F4 sqrt4(F4 v) {
    F4 r = v;
    for (int k = 0; k < 4; ++k) r[k] = std::sqrt(v[k]);
    return r;
}

void distance_near4(const Cubic& c, const P3* p, float* t_io, float* dist) {
    const P3 e0 = c.b[2] - c.b[1] * 2.0f + c.b[0], e1 = c.b[3] - c.b[2] * 2.0f + c.b[1];
    const P3 g0 = c.b[1] - c.b[0], g1 = c.b[2] - c.b[1], g2 = c.b[3] - c.b[2];
    const V3 P{{p[0].x, p[1].x, p[2].x, p[3].x}, {p[0].y, p[1].y, p[2].y, p[3].y}, {p[0].z, p[1].z, p[2].z, p[3].z}};
    F4 t = {t_io[0], t_io[1], t_io[2], t_io[3]};
    F4 out = {0, 0, 0, 0};
    I4 open = {-1, -1, -1, -1};  // lanes still searching
    auto eval_minus_p = [&](F4 tt) {
        const F4 u = 1.0f - tt;
        const V3 e = add(add(add(scaled(c.b[0], u * u * u), scaled(c.b[1], 3 * u * u * tt)), scaled(c.b[2], 3 * u * tt * tt)),
                         scaled(c.b[3], tt * tt * tt));
        return V3{e.x - P.x, e.y - P.y, e.z - P.z};
    };
    for (int it = 0; it < 4; ++it) {
        const V3 d = eval_minus_p(t);
        const F4 u = 1.0f - t;
        const V3 d1 = add(add(scaled(g0, 3 * u * u), scaled(g1, 6 * u * t)), scaled(g2, 3 * t * t));
        const V3 d2 = add(scaled(e0, 6 * u), scaled(e1, 6 * t));
        const F4 num = dot4(d, d1), den = dot4(d1, d1) + dot4(d, d2);
        const F4 here = sqrt4(dot4(d, d));
        const F4 aden = den < 0 ? -den : den;
        const I4 flat = ~(aden > 1e-12f);  // also NaN
        const F4 step = t - num / den;
        const F4 next = step < 0.0f ? F4{0, 0, 0, 0} : (1.0f < step ? F4{1, 1, 1, 1} : step);
        const I4 stop = open & (flat | (next == t));
        out = stop ? here : out;
        open &= ~stop;
        t = open ? next : t;
        if (!(open[0] | open[1] | open[2] | open[3])) break;
    }
    if (open[0] | open[1] | open[2] | open[3]) {
        const V3 d = eval_minus_p(t);
        const F4 last = sqrt4(dot4(d, d));
        out = open ? last : out;
    }
    for (int k = 0; k < 4; ++k) t_io[k] = t[k], dist[k] = out[k];
}

// Chord-length parameters of points[first..last].
std::vector<float> chord_params(const std::vector<P3>& pts, int first, int last) {
    std::vector<float> u(std::size_t(last - first + 1), 0.0f);
    for (int i = first + 1; i <= last; ++i)
        u[std::size_t(i - first)] = u[std::size_t(i - first - 1)] + length(pts[std::size_t(i)] - pts[std::size_t(i - 1)]);
    const float total = u.back();
    for (float& v : u) v = total > 0 ? v / total : 0.0f;
    if (total <= 0)
        for (std::size_t i = 0; i < u.size(); ++i) u[i] = float(i) / float(std::max<std::size_t>(1, u.size() - 1));
    return u;
}

// Least-squares cubic with fixed end points and end tangent directions t0, t1: solves for the two
// tangent lengths (Schneider's 2x2 system).
Cubic fit_one(const std::vector<P3>& pts, int first, int last, const std::vector<float>& u, P3 t0, P3 t1) {
    const P3 p0 = pts[std::size_t(first)], p3 = pts[std::size_t(last)];
    double c00 = 0, c01 = 0, c11 = 0, x0 = 0, x1 = 0;
    for (int i = first; i <= last; ++i) {
        const float t = u[std::size_t(i - first)], s = 1.0f - t;
        const float b0 = s * s * s, b1 = 3 * s * s * t, b2 = 3 * s * t * t, b3 = t * t * t;
        const P3 a0 = t0 * b1, a1 = t1 * b2;
        c00 += dot(a0, a0);
        c01 += dot(a0, a1);
        c11 += dot(a1, a1);
        const P3 r = pts[std::size_t(i)] - (p0 * (b0 + b1) + p3 * (b2 + b3));
        x0 += dot(a0, r);
        x1 += dot(a1, r);
    }
    const double det = c00 * c11 - c01 * c01;
    const float chord = length(p3 - p0);
    double alpha0 = chord / 3.0, alpha1 = chord / 3.0;
    if (std::fabs(det) > 1e-12 * std::max(1.0, c00 * c11)) {
        alpha0 = (x0 * c11 - x1 * c01) / det;
        alpha1 = (c00 * x1 - c01 * x0) / det;
    }
    // Degenerate or backward tangents: fall back to the chord heuristic.
    if (!(alpha0 > 1e-6 * chord) || !(alpha1 > 1e-6 * chord) || !std::isfinite(alpha0) || !std::isfinite(alpha1))
        alpha0 = alpha1 = chord / 3.0;
    Cubic c;
    c.b[0] = p0;
    c.b[1] = p0 + t0 * float(alpha0);
    c.b[2] = p3 + t1 * float(alpha1);
    c.b[3] = p3;
    return c;
}

P3 end_tangent(const std::vector<P3>& pts, int from, int toward) {
    // Direction from `from` toward the next distinct sample.
    const int step = toward > from ? 1 : -1;
    for (int i = from + step; i != toward + step; i += step) {
        const P3 d = pts[std::size_t(i)] - pts[std::size_t(from)];
        if (length(d) > 1e-9f) return normalize(d);
    }
    return {0, 0, 1};
}

// `spare`: how many more segments the whole fit may still add by splitting.
void fit_range(const std::vector<P3>& pts, int first, int last, P3 t0, P3 t1, float tol, int& spare,
               std::vector<P3>& out, std::vector<float>* params, float n_minus_1) {
    std::vector<float> u = chord_params(pts, first, last);
    Cubic c = fit_one(pts, first, last, u, t0, t1);
    auto worst = [&](const Cubic& cc, std::vector<float>& uu, int& at) {
        float e = 0;
        at = (first + last) / 2;
        auto keep = [&](int i, float d) {
            if (d > e) {
                e = d;
                at = i;
            }
        };
        int i = first;
        for (; i + 3 <= last; i += 4) {  // reparameterised for the next iteration
            float d[4];
            distance_near4(cc, &pts[std::size_t(i)], &uu[std::size_t(i - first)], d);
            for (int k = 0; k < 4; ++k) keep(i + k, d[k]);
        }
        for (; i <= last; ++i) {
            float t = uu[std::size_t(i - first)];
            keep(i, distance_near(cc, pts[std::size_t(i)], t));
            uu[std::size_t(i - first)] = t;
        }
        return e;
    };
    int split = first;
    float err = worst(c, u, split);
    for (int it = 0; it < 3 && err > tol; ++it) {  // a few rounds of reparameterisation
        c = fit_one(pts, first, last, u, t0, t1);
        err = worst(c, u, split);
    }
    if (err <= tol || spare <= 0 || last - first < 2) {
        out.push_back(c.b[1]);
        out.push_back(c.b[2]);
        out.push_back(c.b[3]);
        if (params) {
            const float a = float(first) / n_minus_1, b = float(last) / n_minus_1;
            params->push_back(a + (b - a) / 3.0f);
            params->push_back(a + 2.0f * (b - a) / 3.0f);
            params->push_back(b);
        }
        return;
    }
    split = std::clamp(split, first + 1, last - 1);
    // Tangent at the split: the centred difference of its neighbours, shared by both halves (C1).
    const P3 tm = normalize(pts[std::size_t(split + 1)] - pts[std::size_t(split - 1)]);
    --spare;  // one segment becomes two
    fit_range(pts, first, split, t0, tm * -1.0f, tol, spare, out, params, n_minus_1);
    fit_range(pts, split, last, tm, t1, tol, spare, out, params, n_minus_1);
}

}  // namespace

std::vector<P3> fit_cubics(const std::vector<P3>& points, float tolerance, int max_segments, std::vector<float>* params) {
    std::vector<P3> out;
    if (params) params->clear();
    if (points.size() < 2) return out;
    const int last = int(points.size()) - 1;
    out.push_back(points.front());
    if (params) params->push_back(0.0f);
    const P3 t0 = end_tangent(points, 0, last), t1 = end_tangent(points, last, 0);
    int spare = std::max(1, max_segments) - 1;
    fit_range(points, 0, last, t0, t1, tolerance, spare, out, params, float(last));
    return out;
}

float fit_error(const std::vector<P3>& points, const std::vector<P3>& control) {
    float worst = 0;
    const std::size_t segs = (control.size() - 1) / 3;
    for (const P3& p : points) {
        float best = std::numeric_limits<float>::max();
        for (std::size_t s = 0; s < segs; ++s) {
            Cubic c{{control[3 * s], control[3 * s + 1], control[3 * s + 2], control[3 * s + 3]}};
            // Coarse search then Newton.
            float bt = 0, bd = std::numeric_limits<float>::max();
            for (int k = 0; k <= 32; ++k) {
                const float t = float(k) / 32.0f;
                const float d = length(c.eval(t) - p);
                if (d < bd) {
                    bd = d;
                    bt = t;
                }
            }
            best = std::min(best, distance_near(c, p, bt));
        }
        worst = std::max(worst, best);
    }
    return worst;
}

}  // namespace pelt
