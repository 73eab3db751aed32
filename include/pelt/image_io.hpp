// Image files in and out, through OpenImageIO.
//
// Reading gives linear-light float RGBA with premultiplied alpha, whatever the file held:
// PNG, JPEG, TIFF, OpenEXR (any compression, half or float), Radiance HDR, PFM and more;
// 8, 16, half or 32-bit float; 1 to 4 channels; with or without alpha; EXIF orientation applied.
// Every failure throws InputError naming the file and the reason.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "pelt/image.hpp"

namespace pelt {

class AtomicFile;

struct ReadOptions {
    // Images with more pixels than this are refused before any pixel memory is allocated.
    std::uint64_t max_pixels = 100'000'000;
};

// Where an image comes from: a file, or encoded bytes in memory (an embedded data: URI, a project
// entry) decoded straight from memory, so no temporary file ever exists. For bytes, `name` is what
// messages call them, and its extension picks the reader first.
struct ImageSource {
    ImageSource(std::string file) : name(std::move(file)) {}
    ImageSource(const char* file) : name(file) {}
    ImageSource(const std::vector<unsigned char>& encoded, std::string display_name)
        : name(std::move(display_name)), bytes(&encoded) {}
    std::string name;
    const std::vector<unsigned char>* bytes = nullptr;
};

// What a file held, as read (before conversion).
struct ImageInfo {
    int width = 0;           // after orientation
    int height = 0;          // after orientation
    int file_channels = 0;   // channels in the file
    std::string format;      // OpenImageIO format name: "png", "openexr", "jpeg", ...
    std::string pixel_type;  // "uint8", "uint16", "half", "float", ...
    std::string transfer;    // how colour was decoded: "srgb", "linear" or "gamma <g>"
    bool has_alpha = false;
    int orientation = 1;     // EXIF orientation 1..8 found in the file
};

// The largest magnitude a colour sample keeps (the largest half float): brighter or darker values
// are clamped on reading, non-finite ones read as 0, so nothing downstream (sums over the photo,
// the half-float EXR output) can overflow to infinity or NaN.
constexpr float kMaxColourSample = 65504.0f;

// Reads a colour image as linear, premultiplied RGBA float (samples within +-kMaxColourSample).
Image read_image(const ImageSource& source, const ReadOptions& options = {}, ImageInfo* info = nullptr);

// Reads a matte: any greyscale image, or the alpha of an image with transparency, as coverage in
// [0, 1] (values are taken as stored: no colour decoding). Throws InputError if the size is not
// width x height.
Image read_matte(const ImageSource& source, int width, int height, const ReadOptions& options = {});

// Reads one data channel as stored (no colour decoding): the channel named `name` if the file has
// one, otherwise its first channel. For depth maps (Z) and other float data.
Image read_channel(const ImageSource& source, const std::string& name = "Z", const ReadOptions& options = {},
                   ImageInfo* info = nullptr);

// The "pelt:output_set" tag in an image's metadata (pelt/atomic_file.hpp), from its header alone;
// "" when it has none. Throws InputError when the file is not an image.
std::string read_output_set_tag(const std::string& path);

// Only the header: size, channels, type. Throws InputError like read_image.
ImageInfo read_info(const ImageSource& source, const ReadOptions& options = {});

enum class SampleType { Half, Float };

// One channel to write: channel `channel` of `image`, stored under `name` (e.g. "R", "fur.A", "depth.Z").
struct ExrChannel {
    std::string name;
    const Image* image = nullptr;
    int channel = 0;
    SampleType type = SampleType::Half;
};

struct ExrWriteOptions {
    // Lossless only: "zip" (default), "zips", "piz", "rle" or "none".
    std::string compression = "zip";
    // A region of a larger picture (pelt-cli render --region): the images hold the data window,
    // whose top-left pixel is (x, y) of the full_width x full_height display window. 0 x 0: the
    // images are the whole picture.
    int x = 0, y = 0, full_width = 0, full_height = 0;
};

// Writes an OpenEXR file with named channels (colour usually half, data float). All images must be
// the same size. The file appears atomically: written beside the target and renamed over it.
void write_exr(const std::string& path, const std::vector<ExrChannel>& channels,
               const ExrWriteOptions& options = {});

// Convenience: an RGBA (or 1-channel "Y") image as half EXR; a 1-channel data plane as float `name`.
void write_exr_rgba(const std::string& path, const Image& image, const ExrWriteOptions& options = {});
void write_exr_plane(const std::string& path, const Image& plane, const std::string& name,
                     const ExrWriteOptions& options = {});

struct PngWriteOptions {
    int bits = 8;         // 8 or 16
    bool dither = true;   // at 8 bits: deterministic 1-LSB dither (no banding in gradients)
    bool alpha = true;    // write the alpha channel of an RGBA image
    bool srgb = true;     // false: values stored as they are (a grey matte or data plane), no transfer curve
};

// Writes linear premultiplied RGBA (or a 1-channel grey image) as an sRGB-encoded PNG, with alpha
// un-premultiplied as PNG requires. Atomic like write_exr.
void write_png(const std::string& path, const Image& image, const PngWriteOptions& options = {});

// Into an AtomicFile the caller publishes (with the command's other outputs, publish_together).
void write_png(AtomicFile& file, const Image& image, const PngWriteOptions& options = {});
void write_exr(AtomicFile& file, const std::vector<ExrChannel>& channels, const ExrWriteOptions& options = {});

// The bytes write_png / write_exr would put in a file, encoded in memory (for project entries).
std::vector<unsigned char> encode_png(const Image& image, const PngWriteOptions& options = {});
std::vector<unsigned char> encode_exr(const std::vector<ExrChannel>& channels, const ExrWriteOptions& options = {});

// Writes `image` to a file whose type follows its extension (.exr, .png); throws UsageError otherwise.
void write_image(const std::string& path, const Image& image);

}  // namespace pelt
