#include "pelt/image.hpp"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <new>
#include <string>

#if defined(__linux__)
#include <sys/mman.h>
#endif

#include "pelt/error.hpp"
#include "random.hpp"

namespace pelt {

namespace detail {
namespace {
constexpr std::size_t kHugePage = std::size_t(2) << 20;
constexpr std::size_t kLarge = std::size_t(4) << 20;  // buffers from 4 MB on use huge pages
}  // namespace

void* allocate_pixels(std::size_t bytes) {
    if (bytes < kLarge) return ::operator new(bytes);
    const std::size_t size = (bytes + kHugePage - 1) / kHugePage * kHugePage;
    void* p = std::aligned_alloc(kHugePage, size);
    if (!p) throw std::bad_alloc();
#if defined(__linux__) && defined(MADV_HUGEPAGE)
    ::madvise(p, size, MADV_HUGEPAGE);  // advice only: failure is harmless
#endif
    return p;
}

void free_pixels(void* p, std::size_t bytes) noexcept {
    if (bytes < kLarge) ::operator delete(p);
    else std::free(p);
}
}  // namespace detail

namespace {
void check_shape(int width, int height, int channels) {
    if (width < 0 || height < 0)
        throw UsageError("image size must not be negative (got " + std::to_string(width) + "x" +
                         std::to_string(height) + ")");
    if (channels < 1 || channels > 4)
        throw UsageError("an image has 1 to 4 channels (got " + std::to_string(channels) + ")");
}
}  // namespace

Image Image::uninitialized(int width, int height, int channels) {
    check_shape(width, height, channels);
    Image img;
    img.width_ = width;
    img.height_ = height;
    img.channels_ = channels;
    img.values_.resize(std::size_t(width) * std::size_t(height) * std::size_t(channels));
    return img;
}

Image::Image(int width, int height, int channels, float fill) {
    check_shape(width, height, channels);
    width_ = width;
    height_ = height;
    channels_ = channels;
    values_.assign(std::size_t(width) * std::size_t(height) * std::size_t(channels), fill);
}

Image Image::channel(int c) const {
    Image out(width_, height_, 1);
    const std::size_t n = pixel_count();
    for (std::size_t i = 0; i < n; ++i) out.values_[i] = values_[i * channels_ + c];
    return out;
}

float srgb_to_linear(float v) noexcept {
    if (v <= 0.04045f) return v / 12.92f;
    return std::pow((v + 0.055f) / 1.055f, 2.4f);
}

float linear_to_srgb(float v) noexcept {
    if (v <= 0.0031308f) return 12.92f * v;
    return 1.055f * std::pow(v, 1.0f / 2.4f) - 0.055f;
}

namespace {
// The linear values at which the rounded 8-bit code steps up (step[k]: from k to k + 1), and for
// 4096 even steps of [0, 1] the code there, where the search for a value's code starts: at most
// two steps on from it (the curve's steepest slope, 12.92, is 0.8 codes per 1/4096).
struct Srgb8Tables {
    float step[255];
    unsigned char coarse[4097];
    float linear[256];
    Srgb8Tables() {
        for (int k = 0; k < 255; ++k) step[k] = srgb_to_linear((float(k) + 0.5f) / 255.0f);
        for (int i = 0; i <= 4096; ++i) {
            const float v = float(i) / 4096.0f;
            int c = 0;
            while (c < 255 && step[c] <= v) ++c;
            coarse[i] = static_cast<unsigned char>(c);
        }
        for (int k = 0; k < 256; ++k) linear[k] = srgb_to_linear(float(k) / 255.0f);
    }
};
const Srgb8Tables& srgb8_tables() {
    static const Srgb8Tables t;
    return t;
}
}  // namespace

Image crop(const Image& im, int x, int y, int w, int h) {
    if (im.empty()) return im;
    if (x < 0 || y < 0 || w <= 0 || h <= 0 || w > im.width() - x || h > im.height() - y)
        throw UsageError("crop: " + std::to_string(w) + "x" + std::to_string(h) + "+" + std::to_string(x) + "+" + std::to_string(y) +
                         " does not lie inside the " + std::to_string(im.width()) + "x" + std::to_string(im.height()) + " image");
    Image c(w, h, im.channels(), 0.0f);
    const std::size_t row = std::size_t(w) * std::size_t(im.channels());
    for (int r = 0; r < h; ++r)
        std::copy_n(&im.data()[(std::size_t(y + r) * std::size_t(im.width()) + std::size_t(x)) * std::size_t(im.channels())], row,
                    &c.data()[std::size_t(r) * row]);
    return c;
}

unsigned char linear_to_srgb8(float v) noexcept {
    if (!(v > 0.0f)) return 0;  // and NaN
    if (v >= 1.0f) return 255;
    const Srgb8Tables& t = srgb8_tables();
    int c = t.coarse[int(v * 4096.0f)];
    while (c < 255 && t.step[c] <= v) ++c;
    return static_cast<unsigned char>(c);
}

float srgb8_to_linear(unsigned char code) noexcept { return srgb8_tables().linear[code]; }

std::uint64_t image_hash(const Image& im, std::uint64_t h) {
    h = mix64(h ^ std::uint64_t(im.width()) << 32 ^ std::uint64_t(im.height()) << 8 ^ std::uint64_t(im.channels()));
    const float* p = im.data();
    const std::size_t n = im.value_count();
    // Four lanes: the values' mixing runs four at a time.
    std::uint64_t lanes[4] = {h, h ^ 1, h ^ 2, h ^ 3};
    std::size_t i = 0;
    for (; i + 8 <= n; i += 8) {
        for (int k = 0; k < 4; ++k) {
            std::uint32_t a, b;
            std::memcpy(&a, p + i + 2 * k, 4);
            std::memcpy(&b, p + i + 2 * k + 1, 4);
            lanes[k] = mix64(lanes[k] ^ (std::uint64_t(a) << 32 | b));
        }
    }
    for (; i < n; ++i) {
        std::uint32_t a;
        std::memcpy(&a, p + i, 4);
        lanes[0] = mix64(lanes[0] ^ a);
    }
    return mix64(lanes[0] ^ mix64(lanes[1] ^ mix64(lanes[2] ^ mix64(lanes[3]))));
}

}  // namespace pelt
