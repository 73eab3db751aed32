// In-memory images: planar-free, interleaved float pixels in linear light.
#pragma once

#include <cstddef>
#include <cstdint>
#include <new>
#include <vector>

namespace pelt {

namespace detail {
// Pixel memory. Large buffers are 2 MB aligned and asked to be backed by transparent huge pages:
// a fresh 48 MB plane then costs a few dozen page faults instead of twelve thousand (on the
// machines measured, faulting in 4 KB pages took longer than the depth stage's arithmetic).
void* allocate_pixels(std::size_t bytes);
void free_pixels(void* p, std::size_t bytes) noexcept;

template <class T>
struct PixelAllocator {
    using value_type = T;
    PixelAllocator() = default;
    template <class U>
    PixelAllocator(const PixelAllocator<U>&) noexcept {}
    T* allocate(std::size_t n) { return static_cast<T*>(allocate_pixels(n * sizeof(T))); }
    // Default-initialise (leave floats unset) when no value is given: fresh pages are zero
    // already, and planes that are overwritten whole need no second pass.
    template <class U>
    void construct(U* p) noexcept {
        ::new (static_cast<void*>(p)) U;
    }
    template <class U, class... Args>
    void construct(U* p, Args&&... args) {
        ::new (static_cast<void*>(p)) U(static_cast<Args&&>(args)...);
    }
    void deallocate(T* p, std::size_t n) noexcept { free_pixels(p, n * sizeof(T)); }
    template <class U>
    bool operator==(const PixelAllocator<U>&) const noexcept { return true; }
};
}  // namespace detail

// An interleaved float image. Colour images are RGBA (4 channels), linear light, with
// premultiplied (associated) alpha; data planes (depth, matte, luminance) have 1 channel.
class Image {
public:
    Image() = default;
    // Throws UsageError for negative sizes or a channel count outside 1..4.
    Image(int width, int height, int channels, float fill = 0.0f);
    // An image whose values are unspecified, for planes that are about to be overwritten whole.
    static Image uninitialized(int width, int height, int channels);

    int width() const noexcept { return width_; }
    int height() const noexcept { return height_; }
    int channels() const noexcept { return channels_; }
    bool empty() const noexcept { return width_ == 0 || height_ == 0; }
    std::size_t pixel_count() const noexcept { return std::size_t(width_) * std::size_t(height_); }
    std::size_t value_count() const noexcept { return pixel_count() * std::size_t(channels_); }

    float* data() noexcept { return values_.data(); }
    const float* data() const noexcept { return values_.data(); }
    float* row(int y) noexcept { return values_.data() + std::size_t(y) * std::size_t(width_) * channels_; }
    const float* row(int y) const noexcept {
        return values_.data() + std::size_t(y) * std::size_t(width_) * channels_;
    }
    float& at(int x, int y, int c = 0) noexcept { return row(y)[std::size_t(x) * channels_ + c]; }
    // The channels of pixel (x, y).
    float* pixel(int x, int y) noexcept { return row(y) + std::size_t(x) * channels_; }
    const float* pixel(int x, int y) const noexcept { return row(y) + std::size_t(x) * channels_; }
    float at(int x, int y, int c = 0) const noexcept { return row(y)[std::size_t(x) * channels_ + c]; }

    bool same_size(const Image& o) const noexcept { return width_ == o.width_ && height_ == o.height_; }
    // One channel of this image as a new 1-channel image.
    Image channel(int c) const;

    friend bool operator==(const Image&, const Image&) = default;

private:
    int width_ = 0;
    int height_ = 0;
    int channels_ = 0;
    std::vector<float, detail::PixelAllocator<float>> values_;
};

// sRGB transfer functions (IEC 61966-2-1), per value: Pelt's one implementation (the preview's
// shader writes the same formula in GLSL).
float srgb_to_linear(float v) noexcept;
float linear_to_srgb(float v) noexcept;
// 8-bit codes: the code round(255 linear_to_srgb(v)) of a linear value (clamped to [0, 1], NaN to
// 0), by table, without a pow; and the linear value of a code.
unsigned char linear_to_srgb8(float v) noexcept;
float srgb8_to_linear(unsigned char code) noexcept;

// The w x h pixels of `image` from (x, y), every channel; throws UsageError when they do not lie
// inside it. An empty image stays empty.
Image crop(const Image& image, int x, int y, int w, int h);
// A 64-bit hash of an image's size, channels and values (their bits), continuing from `h`: what a
// cached result was made from (the project's depth cache key, a render's kept photo shadow).
std::uint64_t image_hash(const Image& image, std::uint64_t h);

// Rec. 709 / sRGB primaries luminance of linear RGB.
inline float luminance_of(float r, float g, float b) noexcept {
    return 0.2126f * r + 0.7152f * g + 0.0722f * b;
}

}  // namespace pelt
