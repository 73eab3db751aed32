// Branch-free log and exp for the per-pixel loops of the depth stage. Written with selects and
// integer bit tricks only (no floor, no branches) so the compiler vectorises the loops that call
// them even on baseline x86-64 (SSE2). Accurate to about 1e-7 relative: far below what the 45 dB
// bilateral target or 16-bit output can see. Internal to pelt_core.
#pragma once

#include <bit>
#include <cfloat>
#include <cmath>
#include <cstdint>

namespace pelt::fastmath {

// v if finite, else 0 (NaN and infinities would poison sums and the grid). A bit mask, not a
// select: a select to a constant lets the compiler fold what follows into a branch.
inline float finite_or_zero(float v) noexcept {
    const std::uint32_t b = std::bit_cast<std::uint32_t>(v);
    const std::uint32_t keep = 0u - std::uint32_t((b & 0x7f800000u) != 0x7f800000u);
    return std::bit_cast<float>(b & keep);
}

inline float clamp(float v, float lo, float hi) noexcept {
    v = v < lo ? lo : v;
    return v > hi ? hi : v;
}

// Natural log of |x| + 1e-30 (so 0 gives about -69 rather than -infinity). Not a clamp: a select
// here lets the compiler turn the clamped case into a branch, which stops vectorisation.
inline float log(float x) noexcept {
    x = std::fabs(x) + 1e-30f;
    const std::uint32_t bits = std::bit_cast<std::uint32_t>(x);
    const float e = float(std::int32_t(bits >> 23) - 127);
    float m = std::bit_cast<float>((bits & 0x007fffffu) | 0x3f800000u);  // [1, 2)
    // Fold to [sqrt(1/2), sqrt(2)) so the series below converges fast.
    const float big = m > 1.41421356f ? 1.0f : 0.0f;
    m = m - 0.5f * big * m;
    // log(m) = 2 atanh(s), s = (m - 1) / (m + 1), |s| <= 0.1716: five odd terms reach 1e-9.
    const float s = (m - 1.0f) / (m + 1.0f);
    const float s2 = s * s;
    const float p = s * (2.0f + s2 * (0.666666667f + s2 * (0.4f + s2 * (0.285714286f + s2 * 0.222222222f))));
    return p + (e + big) * 0.693147181f;
}

// e^x, accurate for |x| < 87; beyond that the power of two saturates at 2^-126 / 2^127. The
// clamp is on the integer exponent: clamping x itself lets the compiler branch to a constant.
inline float exp(float x) noexcept {
    const float t = x * 1.44269504f;  // log2(e)
    // Round to nearest by the 1.5 * 2^23 trick (exact for |t| < 2^22; no floor needed).
    const float kf = (t + 12582912.0f) - 12582912.0f;
    const float u = (t - kf) * 0.693147181f;  // |u| <= 0.347
    // Taylor series of e^u to degree 7: error below 6e-9.
    const float p =
        1.0f + u * (1.0f + u * (0.5f + u * (0.166666667f + u * (0.0416666667f + u * (0.00833333333f +
                                                                                   u * (0.00138888889f + u * 0.000198412698f))))));
    std::int32_t k = std::int32_t(kf);
    k = k < -126 ? -126 : k;
    k = k > 127 ? 127 : k;
    return p * std::bit_cast<float>(std::uint32_t(k + 127) << 23);
}

}  // namespace pelt::fastmath
