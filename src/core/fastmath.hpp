// Branch-free log and exp for the per-pixel loops of the depth stage. Written so that the
// compiler vectorises them; accurate to about 1e-7 relative, far below what the 45 dB
// bilateral target or 16-bit output can see. Internal to pelt_core.
#pragma once

#include <bit>
#include <cstdint>

namespace pelt::fastmath {

// Natural log for finite x > 0 (x is clamped below at 1e-30).
inline float log(float x) noexcept {
    x = x < 1e-30f ? 1e-30f : x;
    const std::uint32_t bits = std::bit_cast<std::uint32_t>(x);
    int e = int((bits >> 23) & 0xffu) - 127;
    float m = std::bit_cast<float>((bits & 0x007fffffu) | 0x3f800000u);  // [1, 2)
    const bool big = m > 1.41421356f;                                     // -> [sqrt(1/2), sqrt(2))
    m = big ? m * 0.5f : m;
    e += big ? 1 : 0;
    // log(m) = 2 atanh(s), s = (m - 1) / (m + 1), |s| <= 0.1716: five odd terms reach 1e-9.
    const float s = (m - 1.0f) / (m + 1.0f);
    const float s2 = s * s;
    const float p = s * (2.0f + s2 * (0.666666667f + s2 * (0.4f + s2 * (0.285714286f + s2 * 0.222222222f))));
    return p + float(e) * 0.693147181f;
}

// e^x, x clamped to [-87, 88] so the result is a normal float.
inline float exp(float x) noexcept {
    x = x < -87.0f ? -87.0f : (x > 88.0f ? 88.0f : x);
    const float t = x * 1.44269504f;  // log2(e)
    const float kf = __builtin_floorf(t + 0.5f);
    const float u = (t - kf) * 0.693147181f;  // |u| <= 0.347
    // Taylor series of e^u to degree 7: error below 6e-9.
    const float p =
        1.0f + u * (1.0f + u * (0.5f + u * (0.166666667f + u * (0.0416666667f + u * (0.00833333333f +
                                                                                   u * (0.00138888889f + u * 0.000198412698f))))));
    const std::int32_t k = std::int32_t(kf);
    const float scale = std::bit_cast<float>(std::uint32_t((k + 127) << 23));
    return p * scale;
}

}  // namespace pelt::fastmath
