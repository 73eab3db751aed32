#include "test_support.hpp"

#include <unistd.h>

#include <atomic>
#include <cmath>
#include <fstream>
#include <iterator>
#include <stdexcept>
#include <vector>

namespace pelt::test {

TempDir::TempDir() {
    static std::atomic<int> counter{0};
    dir_ = std::filesystem::temp_directory_path() /
           ("pelt-test-" + std::to_string(::getpid()) + "-" + std::to_string(counter.fetch_add(1)));
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
}

TempDir::~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);
}

std::string data_path(const std::string& name) { return std::string(PELT_TEST_DATA) + "/" + name; }
std::string example_path(const std::string& name) { return std::string(PELT_EXAMPLES) + "/" + name; }

double Rng::uniform() {
    s_ ^= s_ >> 12;
    s_ ^= s_ << 25;
    s_ ^= s_ >> 27;
    return double((s_ * 0x2545F4914F6CDD1Dull) >> 11) * (1.0 / 9007199254740992.0);
}

double Rng::normal() {
    const double u1 = std::max(uniform(), 1e-300), u2 = uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
}

Image solid(int w, int h, float r, float g, float b, float a) {
    Image img(w, h, 4);
    for (std::size_t i = 0; i < img.pixel_count(); ++i) {
        float* p = img.data() + i * 4;
        p[0] = r;
        p[1] = g;
        p[2] = b;
        p[3] = a;
    }
    return img;
}

double pearson(const Image& a, const Image& b, const Image* mask) {
    double sa = 0, sb = 0, saa = 0, sbb = 0, sab = 0;
    std::size_t n = 0;
    for (int y = 0; y < a.height(); ++y)
        for (int x = 0; x < a.width(); ++x) {
            if (mask && mask->at(x, y) < 0.5f) continue;
            const double u = a.at(x, y), v = b.at(x, y);
            sa += u;
            sb += v;
            saa += u * u;
            sbb += v * v;
            sab += u * v;
            ++n;
        }
    const double cov = sab / n - (sa / n) * (sb / n);
    const double va = saa / n - (sa / n) * (sa / n), vb = sbb / n - (sb / n) * (sb / n);
    return cov / std::sqrt(va * vb);
}

void truncate_copy(const std::string& from, const std::string& to, std::size_t keep) {
    std::ifstream in(from, std::ios::binary);
    std::vector<char> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    if (bytes.size() < keep) throw std::runtime_error("truncate_copy: file shorter than the cut");
    std::ofstream out(to, std::ios::binary);
    out.write(bytes.data(), std::streamsize(keep));
}

void add_hair(Groom& g, P3 a, P3 b, float radius, Rgb colour, float arch) {
    g.first.push_back(std::uint32_t(g.points.size()));
    for (int k = 0; k < 4; ++k) {
        const P3 p = a + (b - a) * (float(k) / 3.0f);
        g.points.push_back({p.x, p.y, p.z + (k == 1 || k == 2 ? arch : 0.0f), radius});
    }
    g.segments.push_back(1);
    g.normal.push_back(encode_normal({0, 0, 1}));
    g.root_colour.push_back(pack_colour(colour));
    g.tip_colour.push_back(pack_colour(colour));
    g.seed.push_back(1);
    g.layer.push_back(0);
    g.source.push_back(0);
}

Layer fill_layer(float density) {
    Layer l;
    l.mode = LayerMode::Fill;
    l.defaults.density = density;
    return l;
}

}  // namespace pelt::test
