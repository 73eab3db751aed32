// Helpers shared by the core tests: temporary folders, synthetic images, statistics.
#pragma once

#include <filesystem>
#include <string>

#include "pelt/document.hpp"
#include "pelt/groom.hpp"
#include "pelt/image.hpp"

namespace pelt::test {

// A fresh, empty folder under the system temp dir, removed when the object goes away.
class TempDir {
public:
    TempDir();
    ~TempDir();
    TempDir(const TempDir&) = delete;
    TempDir& operator=(const TempDir&) = delete;
    std::string path(const std::string& name) const { return (dir_ / name).string(); }
    const std::filesystem::path& dir() const { return dir_; }

private:
    std::filesystem::path dir_;
};

std::string data_path(const std::string& name);     // tests/data/NAME
std::string example_path(const std::string& name);  // examples/NAME

// Deterministic pseudo-random numbers for test images.
class Rng {
public:
    explicit Rng(unsigned long long seed) : s_(seed * 0x9E3779B97F4A7C15ull + 1) {}
    double uniform();  // [0, 1)
    double normal();

private:
    unsigned long long s_;
};

// A fill layer of the given density, everything else default.
Layer fill_layer(float density);

// One straight hair as a single cubic from a to b, with a radius and one colour (layer 0); `arch`
// lifts its two inner control points by that much in z.
void add_hair(Groom& g, P3 a, P3 b, float radius, Rgb colour = {0.4f, 0.3f, 0.2f}, float arch = 0.0f);

// RGBA image of constant colour.
Image solid(int w, int h, float r, float g, float b, float a = 1.0f);

// Pearson correlation of a and b over pixels where mask >= 0.5 (all if mask is null).
double pearson(const Image& a, const Image& b, const Image* mask = nullptr);

// Writes the file's bytes truncated to `keep` bytes into `to`.
void truncate_copy(const std::string& from, const std::string& to, std::size_t keep);

}  // namespace pelt::test
