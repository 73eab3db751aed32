// Counter-based random numbers: every triangle, hair and pixel sample gets its own stream from a
// hash of its seed and index, so results do not depend on the order or thread work runs in.
// Internal to pelt_core.
#pragma once

#include <cstdint>

namespace pelt {

// SplitMix64's finaliser (Steele, Lea, Flood 2014): a bijective 64-bit mix.
inline std::uint64_t mix64(std::uint64_t z) {
    z += 0x9e3779b97f4a7c15ull;
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return z ^ (z >> 31);
}

struct Rng {
    std::uint64_t s;
    explicit Rng(std::uint64_t seed) : s(mix64(seed)) {}
    std::uint64_t next() {
        s += 0x9e3779b97f4a7c15ull;
        return mix64(s);
    }
    float uniform() { return float(next() >> 40) * (1.0f / 16777216.0f); }  // [0, 1)
    std::uint32_t u32() { return std::uint32_t(next() >> 32); }
};

}  // namespace pelt
