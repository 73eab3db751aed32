// Cubic Bezier curves for hair: evaluation, arc length, and least-squares fitting of a sampled
// curve with a bounded error (in the manner of Schneider, "An algorithm for automatically fitting
// digitized curves", Graphics Gems 1990): one cubic where it can follow the points, more where not.
#pragma once

#include <cmath>
#include <vector>

namespace pelt {

struct P3 {
    float x = 0, y = 0, z = 0;
    P3() = default;
    constexpr P3(float x_, float y_, float z_) : x(x_), y(y_), z(z_) {}
    P3 operator+(P3 o) const { return {x + o.x, y + o.y, z + o.z}; }
    P3 operator-(P3 o) const { return {x - o.x, y - o.y, z - o.z}; }
    P3 operator*(float s) const { return {x * s, y * s, z * s}; }
    P3& operator+=(P3 o) { x += o.x; y += o.y; z += o.z; return *this; }
    friend bool operator==(const P3&, const P3&) = default;
};
inline float dot(P3 a, P3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
inline P3 cross(P3 a, P3 b) { return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x}; }
inline float length(P3 a) { return std::sqrt(dot(a, a)); }
inline P3 normalize(P3 a) {
    const float l = length(a);
    return l > 0 ? a * (1.0f / l) : P3{0, 0, 1};
}

// One cubic segment b0..b3.
struct Cubic {
    P3 b[4];
    P3 eval(float t) const;
    P3 derivative(float t) const;
    float arc_length() const;  // 5-point Gauss-Legendre quadrature of |B'(t)|
};

// Control points of the cubic equal to the polynomial a0 + a1 t + a2 t^2 + a3 t^3 on [0, 1].
Cubic cubic_from_polynomial(P3 a0, P3 a1, P3 a2, P3 a3);

// Fits a chain of cubics to `points` (ordered samples of a curve, at least 2) so that every sample
// is within `tolerance` of the chain, splitting at the worst sample when one cubic cannot follow, up
// to `max_segments`. Returns 3k + 1 control points for k segments (consecutive segments share their
// end point). `params` (optional out) receives, for each control point, the fraction of the way
// along the samples (by index) it stands at, for interpolating per-point values such as width.
std::vector<P3> fit_cubics(const std::vector<P3>& points, float tolerance, int max_segments = 16,
                           std::vector<float>* params = nullptr);

// Largest distance from any sample to the chain of cubics (dense sampling of each segment plus a
// local Newton refinement): the quantity fit_cubics bounds.
float fit_error(const std::vector<P3>& points, const std::vector<P3>& control);

}  // namespace pelt
