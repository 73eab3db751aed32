// Image input and output through OpenImageIO. See pelt/image_io.hpp for the contract.
#include "pelt/image_io.hpp"

#include <OpenImageIO/filesystem.h>
#include <zlib.h>
#include <OpenImageIO/imageio.h>
#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <memory>
#include <mutex>

#include "pelt/atomic_file.hpp"
#include "pelt/error.hpp"
#include "pelt/parallel.hpp"

namespace fs = std::filesystem;
OIIO_NAMESPACE_USING

namespace pelt {
namespace {

constexpr int kStripRows = 64;

std::string lower(std::string s) {
    for (char& c : s) c = char(std::tolower(static_cast<unsigned char>(c)));
    return s;
}

// OpenImageIO's messages can span lines and repeat the file name; keep them short and readable.
std::string tidy(std::string msg) {
    for (char& c : msg)
        if (c == '\n' || c == '\r') c = ' ';
    while (!msg.empty() && msg.back() == ' ') msg.pop_back();
    if (msg.size() > 400) msg = msg.substr(0, 400) + "...";
    return msg;
}

// Checks that `path` names a readable, non-empty regular file; throws InputError otherwise.
void check_readable_file(const std::string& path) {
    std::error_code ec;
    const fs::file_status st = fs::status(path, ec);
    if (ec && ec != std::errc::no_such_file_or_directory) throw InputError(path, "cannot be opened: " + ec.message());
    if (ec || !fs::exists(st)) throw InputError(path, "file not found");
    if (fs::is_directory(st)) throw InputError(path, "is a folder, not an image file");
    if (!fs::is_regular_file(st)) throw InputError(path, "is not a regular file");
    const auto size = fs::file_size(path, ec);
    if (ec) throw InputError(path, "cannot read the file size: " + ec.message());
    if (size == 0) throw InputError(path, "file is empty (0 bytes)");
    std::ifstream probe(path, std::ios::binary);
    if (!probe) throw InputError(path, std::string("cannot be opened for reading: ") + std::strerror(errno));
}

using Bytes = std::vector<unsigned char>;

// libpng, inside OpenImageIO, prints its errors on stderr ("libpng error: IDAT: invalid distance
// too far back") although OpenImageIO hands the same text back as its error, which Pelt reports
// with the file's name. While any image is being decoded, stderr goes to an in-memory file; when
// the last decode ends it is restored and whatever was printed meanwhile goes back to it, less the
// lines libpng wrote.
class LibraryOutput {
public:
    LibraryOutput() {
        std::lock_guard<std::mutex> lock(mutex());
        if (users()++ > 0) return;
        std::fflush(stderr);
        saved() = ::dup(2);
        capture() = ::memfd_create("pelt-library-output", MFD_CLOEXEC);
        if (saved() < 0 || capture() < 0 || ::dup2(capture(), 2) < 0) restore();
    }
    ~LibraryOutput() {
        std::lock_guard<std::mutex> lock(mutex());
        if (--users() > 0) return;
        restore();
    }
    LibraryOutput(const LibraryOutput&) = delete;
    LibraryOutput& operator=(const LibraryOutput&) = delete;

private:
    static std::mutex& mutex() {
        static std::mutex m;
        return m;
    }
    static int& users() {
        static int n = 0;
        return n;
    }
    static int& saved() {
        static int fd = -1;
        return fd;
    }
    static int& capture() {
        static int fd = -1;
        return fd;
    }
    static void restore() {
        std::fflush(stderr);
        if (saved() >= 0) {
            ::dup2(saved(), 2);
            ::close(saved());
        }
        if (capture() >= 0) {
            std::string text;
            char buf[4096];
            ::lseek(capture(), 0, SEEK_SET);
            for (ssize_t k; (k = ::read(capture(), buf, sizeof buf)) > 0;) text.append(buf, std::size_t(k));
            ::close(capture());
            std::size_t at = 0;
            while (at < text.size()) {
                std::size_t nl = text.find('\n', at);
                nl = nl == std::string::npos ? text.size() : nl + 1;
                const std::string line = text.substr(at, nl - at);
                if (line.rfind("libpng ", 0) != 0) (void)!::write(2, line.data(), line.size());
                at = nl;
            }
        }
        saved() = capture() = -1;
    }
};

struct OpenedImage {
    std::unique_ptr<LibraryOutput> quiet;             // while the image is decoded: destroyed last
    Bytes owned;                                       // a PNG file read into memory
    std::unique_ptr<Filesystem::IOMemReader> proxy;  // bytes in memory: outlives the input
    std::unique_ptr<ImageInput> input;
    ImageSpec spec;
};

// The reader for bytes in memory: the one the name's extension suggests if it knows the bytes,
// else every reader that reads from memory in turn (as OpenImageIO does for files).
std::unique_ptr<ImageInput> open_memory(const ImageSource& src, const ImageSpec& config, Filesystem::IOMemReader& proxy,
                                        std::string& error) {
    const std::string ext = lower(fs::path(src.name).extension().string());
    auto try_format = [&](const std::string& format) -> std::unique_ptr<ImageInput> {
        auto in = ImageInput::create(format);
        if (!in || !in->supports("ioproxy")) return nullptr;
        proxy.seek(0);
        ImageSpec spec;
        in->set_ioproxy(&proxy);
        if (!in->open(src.name, spec, config)) {
            const std::string e = in->geterror();
            if (error.empty() || format == ext.substr(1)) error = e;  // the reader the name chose speaks first
            return nullptr;
        }
        return in;
    };
    if (!ext.empty())
        if (auto in = try_format(ext.substr(1))) return in;
    for (const char* f : {"png", "openexr", "jpeg", "tiff", "hdr", "pnm", "bmp", "targa"})
        if (auto in = try_format(f)) return in;
    if (error.empty()) error = "not a supported image format";
    return nullptr;
}

// PNG bytes are walked before libpng sees them: a chunk that declares more bytes than the file has
// left made libpng allocate that much first (a 324-byte file took 1.8 GB; fuzzing found it) and
// print its own error on stderr; a critical chunk with a bad CRC is refused here too, with the
// file's name. Returns "" when the chunk structure is sound.
constexpr unsigned char kPngSignature[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};

bool is_png(const std::vector<unsigned char>& b) {
    return b.size() >= 8 && std::memcmp(b.data(), kPngSignature, 8) == 0;
}

std::string png_chunk_problem(const std::vector<unsigned char>& b) {
    auto u32 = [&](std::size_t at) {
        return (std::uint32_t(b[at]) << 24) | (std::uint32_t(b[at + 1]) << 16) | (std::uint32_t(b[at + 2]) << 8) | std::uint32_t(b[at + 3]);
    };
    std::size_t at = 8;
    bool header = false;
    while (true) {
        if (b.size() - at < 12) return "corrupt or truncated image: the PNG ends inside a chunk header";
        const std::uint32_t len = u32(at);
        std::string type(reinterpret_cast<const char*>(&b[at + 4]), 4);
        for (char& c : type)
            if (!std::isalpha(static_cast<unsigned char>(c))) c = '?';
        if (len > 0x7fffffffu || std::uint64_t(len) + 12 > b.size() - at)
            return "corrupt or truncated image: PNG chunk '" + type + "' declares " + std::to_string(len) + " bytes, but the file has " +
                   std::to_string(b.size() - at - std::min<std::size_t>(12, b.size() - at)) + " left";
        const bool critical = std::isupper(static_cast<unsigned char>(type[0])) != 0;
        if (critical) {
            const std::uint32_t crc = std::uint32_t(::crc32(::crc32(0L, nullptr, 0), &b[at + 4], uInt(len) + 4));
            if (crc != u32(at + 8 + len)) return "corrupt image: PNG chunk '" + type + "' is damaged (its CRC does not match)";
        }
        if (!header && type != "IHDR") return "corrupt image: a PNG must begin with its IHDR chunk";
        header = true;
        at += std::size_t(len) + 12;
        if (type == "IEND") return {};
    }
}

// OpenEXR headers are walked too before OpenEXR sees them: an attribute that declares more bytes
// than the file has left made it allocate them first (a 589-byte file took 2.8 s and 520 MB;
// fuzzing found it), and so did a line-offset table for a data window larger than the file can
// describe. `read(offset, n, out)` reads n bytes at offset and returns how many it got.
// Four bytes as a little-endian 32-bit value (OpenEXR's byte order).
inline std::uint32_t le32(const unsigned char* p) {
    return std::uint32_t(p[0]) | (std::uint32_t(p[1]) << 8) | (std::uint32_t(p[2]) << 16) | (std::uint32_t(p[3]) << 24);
}

template <class Read>
std::string exr_header_problem(std::uint64_t size, std::uint64_t max_pixels, Read&& read) {
    unsigned char head[8];
    if (size < 8 || read(0, 8, head) != 8) return "corrupt or truncated image: the EXR ends inside its magic number";
    const std::uint32_t version = le32(head + 4);
    const bool tiled = version & 0x200, multipart = version & 0x1000, deep = version & 0x800;
    const std::size_t max_name = (version & 0x400) ? 256 : 32;
    std::uint64_t at = 8;
    int parts = 0;
    std::int64_t min_y = 0, max_y = -1, min_x = 0, max_x = -1;
    std::string compression = "zip";
    auto read_name = [&](std::string& out) -> bool {  // a NUL-terminated string at `at`
        out.clear();
        unsigned char c = 0;
        while (out.size() <= max_name) {
            if (at >= size || read(at, 1, &c) != 1) return false;
            ++at;
            if (c == 0) return true;
            out.push_back(char(c));
        }
        return false;
    };
    while (true) {
        std::string name, type;
        if (!read_name(name)) return "corrupt or truncated image: an EXR header attribute name is too long or cut off";
        if (name.empty()) {  // the end of one header
            ++parts;
            if (!multipart) break;
            unsigned char next = 0;
            if (at < size && read(at, 1, &next) == 1 && next == 0) break;  // an empty header ends the list
            if (parts > 64) return "corrupt image: more than 64 parts in an EXR";
            continue;
        }
        if (!read_name(type)) return "corrupt or truncated image: EXR attribute '" + name + "' has no type";
        unsigned char sz[4];
        if (size - at < 4 || read(at, 4, sz) != 4) return "corrupt or truncated image: EXR attribute '" + name + "' is cut off";
        at += 4;
        const std::int32_t n = std::int32_t(le32(sz));
        if (n < 0 || std::uint64_t(n) > size - at)
            return "corrupt or truncated image: EXR attribute '" + name + "' declares " + std::to_string(n) +
                   " bytes, but the file has " + std::to_string(size - at) + " left";
        if (type == "box2i" && name == "dataWindow" && n == 16) {
            unsigned char b[16];
            if (read(at, 16, b) != 16) return "corrupt or truncated image: the EXR data window is cut off";
            std::int32_t v[4];
            for (int k = 0; k < 4; ++k)
                v[k] = std::int32_t(le32(b + 4 * k));
            min_x = v[0], min_y = v[1], max_x = v[2], max_y = v[3];
            const double px = double(max_x - min_x + 1) * double(max_y - min_y + 1);
            if (max_x < min_x || max_y < min_y) return "corrupt image: the EXR data window is empty or inverted";
            if (px > double(max_pixels)) {
                char buf[200];
                std::snprintf(buf, sizeof buf, "image data window is %lld x %lld (%.4g megapixels), over the limit of %.4g megapixels",
                              static_cast<long long>(max_x - min_x + 1), static_cast<long long>(max_y - min_y + 1), px / 1e6,
                              double(max_pixels) / 1e6);
                return buf;
            }
        }
        if (type == "compression" && n == 1) {
            unsigned char c = 0;
            if (read(at, 1, &c) == 1) {
                static const char* kNames[] = {"none", "rle", "zips", "zip", "piz", "pxr24", "b44", "b44a", "dwaa", "dwab"};
                compression = c < 10 ? kNames[c] : "?";
            }
        }
        at += std::uint64_t(n);
    }
    // A single-part scanline file holds one 8-byte offset per block of lines: they must be there.
    if (!multipart && !tiled && !deep && max_y >= min_y) {
        const std::uint64_t lines = std::uint64_t(max_y - min_y + 1);
        const std::uint64_t per = compression == "none" || compression == "rle" || compression == "zips" ? 1
                                  : compression == "zip" || compression == "pxr24"                       ? 16
                                  : compression == "dwab"                                                 ? 256
                                                                                                          : 32;
        const std::uint64_t table = (lines + per - 1) / per * 8;
        if (table > size - at)
            return "corrupt or truncated image: the EXR's data window needs " + std::to_string(table) +
                   " bytes of line offsets, but the file has " + std::to_string(size - at) + " left";
    }
    return {};
}

bool is_exr_magic(const unsigned char* b, std::size_t n) { return n >= 4 && b[0] == 0x76 && b[1] == 0x2f && b[2] == 0x31 && b[3] == 0x01; }

std::string exr_problem(const ImageSource& src, std::uint64_t max_pixels) {
    if (src.bytes) {
        const Bytes& b = *src.bytes;
        if (!is_exr_magic(b.data(), b.size())) return {};
        return exr_header_problem(b.size(), max_pixels, [&](std::uint64_t off, std::size_t n, unsigned char* out) {
            const std::size_t k = off < b.size() ? std::min<std::size_t>(n, b.size() - std::size_t(off)) : 0;
            if (k) std::memcpy(out, b.data() + off, k);
            return k;
        });
    }
    std::ifstream in(src.name, std::ios::binary);
    unsigned char magic[4] = {};
    if (!in.read(reinterpret_cast<char*>(magic), 4) || !is_exr_magic(magic, 4)) return {};
    in.seekg(0, std::ios::end);
    const std::uint64_t size = std::uint64_t(in.tellg());
    return exr_header_problem(size, max_pixels, [&](std::uint64_t off, std::size_t n, unsigned char* out) -> std::size_t {
        in.clear();
        in.seekg(std::streamoff(off));
        in.read(reinterpret_cast<char*>(out), std::streamsize(n));
        return std::size_t(in.gcount());
    });
}

Bytes file_bytes(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw InputError(path, std::string("cannot be opened for reading: ") + std::strerror(errno));
    return Bytes(std::istreambuf_iterator<char>(in), {});
}

bool file_is_png(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    unsigned char sig[8] = {};
    return in.read(reinterpret_cast<char*>(sig), 8) && std::memcmp(sig, kPngSignature, 8) == 0;
}

OpenedImage open_image(const ImageSource& given, const ReadOptions& options) {
    // A PNG file is read whole and decoded from memory, once its chunks are checked.
    Bytes png_file;
    ImageSource src = given;
    if (!given.bytes) {
        check_readable_file(given.name);
        if (file_is_png(given.name)) {
            png_file = file_bytes(given.name);
            src.bytes = &png_file;
        }
    }
    const std::string& path = src.name;
    if (src.bytes && is_png(*src.bytes))
        if (const std::string why = png_chunk_problem(*src.bytes); !why.empty()) throw InputError(path, why);
    if (const std::string why = exr_problem(src, options.max_pixels); !why.empty()) throw InputError(path, why);
    ImageSpec config;
    // Ask for alpha as stored (unassociated for PNG/TIFF) so colour can be decoded before
    // premultiplying; OpenEXR data stays associated as the format defines.
    config.attribute("oiio:UnassociatedAlpha", 1);
    OpenedImage opened;
    // Any reader may hand the bytes to libpng (a PNG whose signature was mangled is still tried as
    // one): every decode keeps library output off stderr.
    opened.quiet = std::make_unique<LibraryOutput>();
    std::unique_ptr<ImageInput> in;
    std::string memory_error;
    if (src.bytes) {
        if (src.bytes->empty()) throw InputError(path, "image is empty (0 bytes)");
        if (!png_file.empty()) opened.owned = std::move(png_file);
        const Bytes& bytes = opened.owned.empty() ? *src.bytes : opened.owned;
        opened.proxy = std::make_unique<Filesystem::IOMemReader>(bytes.data(), bytes.size());
        in = open_memory(src, config, *opened.proxy, memory_error);
    } else {
        in = ImageInput::open(path, &config);
    }
    if (!in) {
        std::string detail = tidy(src.bytes ? memory_error : OIIO::geterror());
        const std::string l = lower(detail);
        if (l.find("format") != std::string::npos && (l.find("not") != std::string::npos ||
                                                      l.find("unknown") != std::string::npos))
            throw InputError(path, "not a supported image format (" + detail + ")");
        for (const char* sign : {"end of file", "truncat", "premature", "corrupt", "crc", "out of place", "unexpected end"})
            if (l.find(sign) != std::string::npos) throw InputError(path, "corrupt or truncated image: " + detail);
        throw InputError(path, "cannot be read as an image: " + (detail.empty() ? "unknown error" : detail));
    }
    ImageSpec spec = in->spec();
    if (spec.deep) throw InputError(path, "deep images are not supported");
    if (spec.depth > 1) throw InputError(path, "volume images are not supported");
    if (spec.width <= 0 || spec.height <= 0 || spec.full_width <= 0 || spec.full_height <= 0)
        throw InputError(path, "image has zero size (" + std::to_string(spec.width) + "x" +
                                   std::to_string(spec.height) + ")");
    if (spec.nchannels <= 0) throw InputError(path, "image has no channels");
    if (spec.nchannels > 1024)
        throw InputError(path, "image has " + std::to_string(spec.nchannels) + " channels (at most 1024)");
    const std::uint64_t data_px = std::uint64_t(spec.width) * std::uint64_t(spec.height);
    const std::uint64_t full_px = std::uint64_t(spec.full_width) * std::uint64_t(spec.full_height);
    const std::uint64_t px = std::max(data_px, full_px);
    if (px > options.max_pixels) {
        char buf[256];
        std::snprintf(buf, sizeof buf, "image is %dx%d (%.4g megapixels), over the limit of %.4g megapixels",
                      std::max(spec.width, spec.full_width), std::max(spec.height, spec.full_height),
                      double(px) / 1e6, double(options.max_pixels) / 1e6);
        throw InputError(path, buf);
    }
    opened.input = std::move(in);
    opened.spec = std::move(spec);
    return opened;
}

int find_channel(const ImageSpec& spec, std::initializer_list<const char*> names) {
    for (const char* n : names)
        for (int c = 0; c < spec.nchannels; ++c)
            if (lower(spec.channel_name(c)) == lower(n)) return c;
    return -1;
}

// Which file channels become R, G, B and A (-1: none).
struct ChannelMap {
    int r = -1, g = -1, b = -1, a = -1;
    int begin() const { return std::min({r, g, b, a < 0 ? r : a}); }
    int end() const { return std::max({r, g, b, a}) + 1; }
};

ChannelMap map_colour_channels(const ImageSpec& spec) {
    ChannelMap m;
    m.a = spec.alpha_channel >= 0 ? spec.alpha_channel : find_channel(spec, {"A", "alpha"});
    m.r = find_channel(spec, {"R", "red"});
    m.g = find_channel(spec, {"G", "green"});
    m.b = find_channel(spec, {"B", "blue"});
    if (m.r >= 0 && m.g >= 0 && m.b >= 0) return m;
    int y = find_channel(spec, {"Y", "L", "gray", "grey", "luminance"});
    if (y >= 0) {
        m.r = m.g = m.b = y;
        return m;
    }
    // Unnamed channels: the first three non-alpha channels are colour, one alone is grey.
    std::vector<int> colour;
    for (int c = 0; c < spec.nchannels; ++c)
        if (c != m.a) colour.push_back(c);
    if (spec.nchannels == 2 && m.a < 0) {
        m.a = 1;  // grey + alpha
        colour = {0};
    }
    if (colour.size() >= 3) {
        m.r = colour[0];
        m.g = colour[1];
        m.b = colour[2];
    } else if (!colour.empty()) {
        m.r = m.g = m.b = colour[0];
    } else {
        m.r = m.g = m.b = m.a;  // alpha only: use it as grey
        m.a = -1;
    }
    return m;
}

// Native sample type used for reading: integer data keeps its bits (decoded through a LUT),
// everything else is read as float.
TypeDesc read_type_for(const ImageSpec& spec) {
    if (spec.format == TypeDesc::UINT8) return TypeDesc::UINT8;
    if (spec.format == TypeDesc::UINT16) return TypeDesc::UINT16;
    return TypeDesc::FLOAT;
}

enum class Transfer { Linear, Srgb, Gamma };

Transfer transfer_for(const ImageSpec& spec, TypeDesc read_type, float& gamma) {
    const std::string cs = lower(spec.get_string_attribute("oiio:ColorSpace"));
    gamma = spec.get_float_attribute("oiio:Gamma", 0.0f);
    if (read_type == TypeDesc::FLOAT) {
        // EXR, HDR, PFM and float TIFF are linear unless they say sRGB outright.
        return cs == "srgb" ? Transfer::Srgb : Transfer::Linear;
    }
    if (cs.find("linear") != std::string::npos) return Transfer::Linear;
    if ((cs.rfind("gamma", 0) == 0) && gamma > 0.0f && std::isfinite(gamma) && gamma < 10.0f) return Transfer::Gamma;
    return Transfer::Srgb;  // 8/16-bit without metadata are sRGB
}

std::string transfer_name(Transfer t, float gamma) {
    switch (t) {
        case Transfer::Linear: return "linear";
        case Transfer::Srgb: return "srgb";
        case Transfer::Gamma: return "gamma " + std::to_string(gamma);
    }
    return "linear";
}

float decode(Transfer t, float gamma, float v) {
    switch (t) {
        case Transfer::Linear: return v;
        case Transfer::Srgb: return srgb_to_linear(v);
        case Transfer::Gamma: return std::pow(std::max(v, 0.0f), gamma);
    }
    return v;
}

// Maps a pixel of the stored image to the displayed one for EXIF orientation 1..8.
struct Orient {
    int o, w, h;  // stored size
    int out_w() const { return o >= 5 ? h : w; }
    int out_h() const { return o >= 5 ? w : h; }
    void map(int x, int y, int& X, int& Y) const {
        switch (o) {
            default:
            case 1: X = x; Y = y; break;
            case 2: X = w - 1 - x; Y = y; break;
            case 3: X = w - 1 - x; Y = h - 1 - y; break;
            case 4: X = x; Y = h - 1 - y; break;
            case 5: X = y; Y = x; break;
            case 6: X = h - 1 - y; Y = x; break;
            case 7: X = h - 1 - y; Y = w - 1 - x; break;
            case 8: X = y; Y = w - 1 - x; break;
        }
    }
};

// Reads the data window strip by strip (bounded temporary memory) and hands every pixel's selected
// channels, normalised to float, to `emit(x, y, values)` in full-image (display window) coordinates.
template <class Emit>
void read_strips(const std::string& path, ImageInput& in, const ImageSpec& spec, int chbegin, int chend,
                 TypeDesc type, Emit&& emit) {
    const int nch = chend - chbegin;
    const std::size_t sample = type.size();
    std::vector<unsigned char> buf(std::size_t(kStripRows) * std::size_t(spec.width) * std::size_t(nch) * sample);
    std::vector<float> px(static_cast<std::size_t>(nch));
    for (int y0 = 0; y0 < spec.height; y0 += kStripRows) {
        const int y1 = std::min(spec.height, y0 + kStripRows);
        if (!in.read_scanlines(0, 0, spec.y + y0, spec.y + y1, spec.z, chbegin, chend, type, buf.data())) {
            std::string detail = tidy(in.geterror());
            throw InputError(path, "corrupt or truncated image data" + (detail.empty() ? "" : ": " + detail));
        }
        const std::size_t row_values = std::size_t(spec.width) * nch;
        for (int y = y0; y < y1; ++y) {
            const unsigned char* row = buf.data() + std::size_t(y - y0) * row_values * sample;
            for (int x = 0; x < spec.width; ++x) {
                const std::size_t base = std::size_t(x) * nch;
                for (int c = 0; c < nch; ++c) {
                    const std::size_t i = base + c;
                    if (type == TypeDesc::UINT8) px[c] = float(row[i]);
                    else if (type == TypeDesc::UINT16) px[c] = float(reinterpret_cast<const std::uint16_t*>(row)[i]);
                    else px[c] = reinterpret_cast<const float*>(row)[i];
                }
                emit(x + spec.x - spec.full_x, y + spec.y - spec.full_y, px.data());
            }
        }
    }
    if (in.has_error()) {
        std::string detail = tidy(in.geterror());
        throw InputError(path, "corrupt or truncated image data" + (detail.empty() ? "" : ": " + detail));
    }
}

std::string type_name(const ImageSpec& spec) { return spec.format.c_str(); }

ImageInfo info_of(const std::string& path, const ImageInput& in, const ImageSpec& spec) {
    ImageInfo info;
    const int o = std::clamp(spec.get_int_attribute("Orientation", 1), 1, 8);
    Orient orient{o, spec.full_width, spec.full_height};
    info.width = orient.out_w();
    info.height = orient.out_h();
    info.file_channels = spec.nchannels;
    info.format = in.format_name();
    info.pixel_type = type_name(spec);
    info.has_alpha = map_colour_channels(spec).a >= 0;
    info.orientation = o;
    return info;
}

}  // namespace

ImageInfo read_info(const ImageSource& src, const ReadOptions& options) {
    const std::string& path = src.name;
    OpenedImage img = open_image(src, options);
    ImageInfo info = info_of(path, *img.input, img.spec);
    float gamma = 0;
    info.transfer = transfer_name(transfer_for(img.spec, read_type_for(img.spec), gamma), gamma);
    return info;
}

Image read_image(const ImageSource& src, const ReadOptions& options, ImageInfo* info_out) {
    const std::string& path = src.name;
    OpenedImage img = open_image(src, options);
    const ImageSpec& spec = img.spec;
    const ChannelMap map = map_colour_channels(spec);
    const TypeDesc type = read_type_for(spec);
    float gamma = 0;
    const Transfer transfer = transfer_for(spec, type, gamma);
    const bool unassociated = spec.get_int_attribute("oiio:UnassociatedAlpha", 0) != 0;
    const int o = std::clamp(spec.get_int_attribute("Orientation", 1), 1, 8);
    const Orient orient{o, spec.full_width, spec.full_height};

    // Integer data: decode through a table (exact, and far faster than pow per sample).
    const float scale = type == TypeDesc::UINT8 ? 1.0f / 255.0f : type == TypeDesc::UINT16 ? 1.0f / 65535.0f : 1.0f;
    std::vector<float> lut;
    if (type != TypeDesc::FLOAT) {
        lut.resize(type == TypeDesc::UINT8 ? 256 : 65536);
        for (std::size_t i = 0; i < lut.size(); ++i) lut[i] = decode(transfer, gamma, float(i) * scale);
    }

    Image out(orient.out_w(), orient.out_h(), 4, 0.0f);
    const int b = map.begin();
    const int e = map.end();
    const int ri = map.r - b, gi = map.g - b, bi = map.b - b, ai = map.a >= 0 ? map.a - b : -1;
    read_strips(path, *img.input, spec, b, e, type, [&](int x, int y, const float* v) {
        if (x < 0 || y < 0 || x >= spec.full_width || y >= spec.full_height) return;  // outside display window
        float rgb[3] = {v[ri], v[gi], v[bi]};
        float a = ai >= 0 ? v[ai] * scale : 1.0f;
        for (float& c : rgb) {
            if (!lut.empty()) c = lut[std::size_t(c)];
            else c = decode(transfer, gamma, c);
            c = std::isfinite(c) ? std::clamp(c, -kMaxColourSample, kMaxColourSample) : 0.0f;
        }
        a = std::isfinite(a) ? std::clamp(a, -kMaxColourSample, kMaxColourSample) : 0.0f;
        if (ai >= 0 && unassociated)
            for (float& c : rgb) c *= a;
        int X, Y;
        orient.map(x, y, X, Y);
        float* p = &out.at(X, Y, 0);
        p[0] = rgb[0];
        p[1] = rgb[1];
        p[2] = rgb[2];
        p[3] = a;
    });
    if (info_out) {
        *info_out = info_of(path, *img.input, spec);
        info_out->transfer = transfer_name(transfer, gamma);
    }
    return out;
}

namespace {

// Reads channel `ch` (raw, normalised to [0, 1] for integer data) into a 1-channel image. Integer
// codes are divided (correctly rounded), not multiplied by a reciprocal: an 8-bit code v and the
// 16-bit code 257 v a project stores it as (save_project's 16-bit mattes) give the same float, so a
// document packed into a project grows the same hairs.
Image read_raw_channel(const std::string& path, OpenedImage& img, int ch) {
    const ImageSpec& spec = img.spec;
    const TypeDesc type = read_type_for(spec);
    const float divisor = type == TypeDesc::UINT8 ? 255.0f : type == TypeDesc::UINT16 ? 65535.0f : 1.0f;
    const int o = std::clamp(spec.get_int_attribute("Orientation", 1), 1, 8);
    const Orient orient{o, spec.full_width, spec.full_height};
    Image out(orient.out_w(), orient.out_h(), 1, 0.0f);
    read_strips(path, *img.input, spec, ch, ch + 1, type, [&](int x, int y, const float* v) {
        if (x < 0 || y < 0 || x >= spec.full_width || y >= spec.full_height) return;
        int X, Y;
        orient.map(x, y, X, Y);
        out.at(X, Y) = v[0] / divisor;
    });
    return out;
}

}  // namespace

Image read_matte(const ImageSource& src, int width, int height, const ReadOptions& options) {
    const std::string& path = src.name;
    OpenedImage img = open_image(src, options);
    ImageInfo info = info_of(path, *img.input, img.spec);
    if (info.width != width || info.height != height)
        throw InputError(path, "matte is " + std::to_string(info.width) + "x" + std::to_string(info.height) +
                                   " but the photo is " + std::to_string(width) + "x" + std::to_string(height) +
                                   " (a matte must have the photo's size)");
    const ChannelMap map = map_colour_channels(img.spec);
    Image matte;
    bool use_alpha = false;
    if (map.a >= 0) {
        matte = read_raw_channel(path, img, map.a);
        const float* d = matte.data();
        use_alpha = std::any_of(d, d + matte.pixel_count(), [](float v) { return v < 0.999f; });
        if (!use_alpha) img = open_image(src, options);  // re-open to read the grey values
    }
    if (!use_alpha) {
        if (map.r != map.g || map.r != map.b) {
            // A colour image used as a matte: its luminance as stored.
            Image r = read_raw_channel(path, img, map.r);
            img = open_image(src, options);
            Image g = read_raw_channel(path, img, map.g);
            img = open_image(src, options);
            Image bl = read_raw_channel(path, img, map.b);
            matte = Image(r.width(), r.height(), 1);
            for (std::size_t i = 0; i < matte.pixel_count(); ++i)
                matte.data()[i] = luminance_of(r.data()[i], g.data()[i], bl.data()[i]);
        } else {
            matte = read_raw_channel(path, img, map.r);
        }
    }
    float* d = matte.data();
    for (std::size_t i = 0; i < matte.pixel_count(); ++i) d[i] = std::isfinite(d[i]) ? std::clamp(d[i], 0.0f, 1.0f) : 0.0f;
    return matte;
}

Image read_channel(const ImageSource& src, const std::string& name, const ReadOptions& options, ImageInfo* info) {
    const std::string& path = src.name;
    OpenedImage img = open_image(src, options);
    int ch = find_channel(img.spec, {name.c_str()});
    if (ch < 0) {
        // Also accept "layer.name" (e.g. depth.Z) when asked for "name".
        for (int c = 0; c < img.spec.nchannels && ch < 0; ++c) {
            const std::string n = lower(img.spec.channel_name(c));
            const std::string want = "." + lower(name);
            if (n.size() > want.size() && n.compare(n.size() - want.size(), want.size(), want) == 0) ch = c;
        }
    }
    if (ch < 0) ch = 0;
    if (info) *info = info_of(path, *img.input, img.spec);
    return read_raw_channel(path, img, ch);
}

// ---------------------------------------------------------------------------------------------
// Output

namespace {

[[noreturn]] void write_failed(const std::string& path, const std::string& why) {
    throw ProcessingError(path + ": cannot write: " + why);
}

void check_output_folder(const std::string& path) {
    fs::path p(path);
    fs::path dir = p.parent_path();
    std::error_code ec;
    if (!dir.empty() && !fs::is_directory(dir, ec)) write_failed(path, "folder '" + dir.string() + "' does not exist");
    if (fs::is_directory(p, ec)) write_failed(path, "is a folder");
}

// Where encoded pixels go: a file being written (an AtomicFile: a temporary beside the target,
// published by the caller) or bytes in memory.
struct Target {
    std::string path;                         // the file, or a name for messages
    std::vector<unsigned char>* bytes = nullptr;
    AtomicFile* file = nullptr;
};

template <class Fill>
void write_rows(ImageOutput& out, const std::string& path, const std::string& name, const ImageSpec& spec, TypeDesc type,
                Fill&& fill) {
    if (!out.open(name, spec)) write_failed(path, tidy(out.geterror()));
    const std::size_t row_bytes = std::size_t(spec.width) * spec.nchannels * type.size();
    std::vector<unsigned char> buf(row_bytes * kStripRows);
    for (int y0 = 0; y0 < spec.height; y0 += kStripRows) {
        const int y1 = std::min(spec.height, y0 + kStripRows);
        fill(y0, y1, buf.data());
        if (!out.write_scanlines(spec.y + y0, spec.y + y1, 0, type, buf.data())) write_failed(path, tidy(out.geterror()));
    }
    if (!out.close()) write_failed(path, tidy(out.geterror()));
}

template <class Fill>
void write_to(const Target& t, const char* format, const ImageSpec& spec, TypeDesc type, Fill&& fill) {
    std::unique_ptr<Filesystem::IOProxy> proxy;
    if (t.bytes) {
        t.bytes->clear();
        proxy = std::make_unique<Filesystem::IOVecOutput>(*t.bytes);
    } else {
        proxy = std::make_unique<Filesystem::IOFile>(t.file->stream(), Filesystem::IOProxy::Write);
    }
    auto out = ImageOutput::create(format, proxy.get());
    if (!out || !out->supports("ioproxy")) write_failed(t.path, "no " + std::string(format) + " writer: " + tidy(OIIO::geterror()));
    write_rows(*out, t.path, std::string("pelt.") + format, spec, type, fill);
    out.reset();
    if (t.file && std::ferror(t.file->stream())) write_failed(t.path, std::strerror(errno));
}

inline float hash01(std::uint32_t x, std::uint32_t y, std::uint32_t c) {
    std::uint32_t h = x * 0x8da6b343u ^ y * 0xd8163841u ^ (c + 1u) * 0xcb1ab31fu;
    h ^= h >> 16;
    h *= 0x7feb352du;
    h ^= h >> 15;
    h *= 0x846ca68bu;
    h ^= h >> 16;
    return float(h >> 8) * (1.0f / 16777216.0f);
}

}  // namespace

namespace {

void write_exr_to(const Target& target, const std::vector<ExrChannel>& channels, const ExrWriteOptions& options) {
    const std::string& path = target.path;
    if (channels.empty()) throw UsageError(path + ": no channels to write");
    static const std::array<const char*, 5> lossless = {"none", "rle", "zips", "zip", "piz"};
    if (std::find(lossless.begin(), lossless.end(), options.compression) == lossless.end())
        throw UsageError("EXR compression '" + options.compression +
                         "' is not one of the lossless kinds: none, rle, zips, zip, piz");
    const Image* first = channels.front().image;
    for (const ExrChannel& c : channels) {
        if (!c.image || c.image->empty()) throw UsageError(path + ": channel '" + c.name + "' has no image");
        if (!c.image->same_size(*first)) throw UsageError(path + ": channel '" + c.name + "' has another size");
        if (c.channel < 0 || c.channel >= c.image->channels())
            throw UsageError(path + ": channel '" + c.name + "' selects a channel the image lacks");
    }
    const int n = int(channels.size());
    ImageSpec spec(first->width(), first->height(), n, TypeDesc::FLOAT);
    spec.channelnames.clear();
    spec.channelformats.clear();
    spec.alpha_channel = -1;
    spec.z_channel = -1;
    for (int i = 0; i < n; ++i) {
        spec.channelnames.push_back(channels[i].name);
        spec.channelformats.push_back(channels[i].type == SampleType::Half ? TypeDesc::HALF : TypeDesc::FLOAT);
        if (channels[i].name == "A") spec.alpha_channel = i;
        if (channels[i].name == "Z") spec.z_channel = i;
    }
    spec.format = channels.front().type == SampleType::Half ? TypeDesc::HALF : TypeDesc::FLOAT;
    if (options.full_width > 0 || options.full_height > 0) {
        if (options.x < 0 || options.y < 0 || first->width() > options.full_width - options.x ||
            first->height() > options.full_height - options.y)
            throw UsageError(path + ": the data window " + std::to_string(first->width()) + "x" + std::to_string(first->height()) + "+" +
                             std::to_string(options.x) + "+" + std::to_string(options.y) + " does not lie inside the " +
                             std::to_string(options.full_width) + "x" + std::to_string(options.full_height) + " display window");
        spec.x = options.x;
        spec.y = options.y;
        spec.full_x = 0;
        spec.full_y = 0;
        spec.full_width = options.full_width;
        spec.full_height = options.full_height;
    }
    spec.attribute("compression", options.compression);
    spec.attribute("oiio:ColorSpace", "Linear");
    spec.attribute("Software", "Pelt " PELT_VERSION);
    // OpenImageIO stamps an EXR with the time of writing unless it already has a DateTime, so the
    // same document gave different bytes on every run; an empty one is kept out of the file.
    spec.attribute("DateTime", "");
    if (target.file && !target.file->set_tag().empty()) spec.attribute("pelt:output_set", target.file->set_tag());
    const int w = first->width();
    write_to(target, "openexr", spec, TypeDesc::FLOAT, [&](int y0, int y1, unsigned char* raw) {
        float* buf = reinterpret_cast<float*>(raw);
        for (int y = y0; y < y1; ++y)
            for (int x = 0; x < w; ++x)
                for (int i = 0; i < n; ++i)
                    *buf++ = channels[i].image->at(x, y, channels[i].channel);
    });
}

}  // namespace

void write_exr(AtomicFile& file, const std::vector<ExrChannel>& channels, const ExrWriteOptions& options) {
    write_exr_to({file.target(), nullptr, &file}, channels, options);
}

void write_exr(const std::string& path, const std::vector<ExrChannel>& channels, const ExrWriteOptions& options) {
    check_output_folder(path);
    AtomicFile file(path);
    write_exr(file, channels, options);
    file.commit();
}

std::vector<unsigned char> encode_exr(const std::vector<ExrChannel>& channels, const ExrWriteOptions& options) {
    std::vector<unsigned char> bytes;
    write_exr_to({"(EXR in memory)", &bytes}, channels, options);
    return bytes;
}

void write_exr_rgba(const std::string& path, const Image& image, const ExrWriteOptions& options) {
    std::vector<ExrChannel> ch;
    if (image.channels() == 1) {
        ch.push_back({"Y", &image, 0, SampleType::Half});
    } else {
        static const char* names[4] = {"R", "G", "B", "A"};
        for (int c = 0; c < image.channels(); ++c) ch.push_back({names[c], &image, c, SampleType::Half});
    }
    write_exr(path, ch, options);
}

void write_exr_plane(const std::string& path, const Image& plane, const std::string& name,
                     const ExrWriteOptions& options) {
    write_exr(path, {{name, &plane, 0, SampleType::Float}}, options);
}

namespace {

void write_png_to(const Target& target, const Image& image, const PngWriteOptions& options) {
    const std::string& path = target.path;
    if (options.bits != 8 && options.bits != 16) throw UsageError("PNG bit depth must be 8 or 16");
    if (image.empty()) throw UsageError(path + ": empty image");
    const int inch = image.channels();
    if (inch != 1 && inch != 4) throw UsageError(path + ": PNG output needs a 1- or 4-channel image");
    const bool alpha = inch == 4 && options.alpha;
    const int onch = inch == 1 ? 1 : (alpha ? 4 : 3);
    const TypeDesc type = options.bits == 8 ? TypeDesc::UINT8 : TypeDesc::UINT16;
    ImageSpec spec(image.width(), image.height(), onch, type);
    if (alpha) spec.alpha_channel = 3;
    spec.attribute("oiio:ColorSpace", options.srgb || inch != 1 ? "sRGB" : "Linear");
    spec.attribute("oiio:UnassociatedAlpha", 1);  // we un-premultiply ourselves
    spec.attribute("Software", "Pelt " PELT_VERSION);
    if (target.file && !target.file->set_tag().empty()) spec.attribute("pelt:output_set", target.file->set_tag());
    const float maxv = options.bits == 8 ? 255.0f : 65535.0f;
    const bool dither = options.dither && options.bits == 8;
    const int w = image.width();
    write_to(target, "png", spec, type, [&](int y0, int y1, unsigned char* raw) {
        parallel_ranges(std::size_t(y1 - y0), 8, [&](std::size_t rb, std::size_t re, std::size_t) {
            for (int y = y0 + int(rb); y < y0 + int(re); ++y) {
                const float* src = image.row(y);
                const std::size_t out_row = std::size_t(y - y0) * w * onch;
                for (int x = 0; x < w; ++x) {
                    float v[4];
                    const float* p = src + std::size_t(x) * inch;
                    if (inch == 1) {
                        const float g = std::clamp(std::isfinite(p[0]) ? p[0] : 0.0f, 0.0f, 1.0f);
                        v[0] = options.srgb ? linear_to_srgb(g) : g;
                    } else {
                        const float a = std::clamp(std::isfinite(p[3]) ? p[3] : 0.0f, 0.0f, 1.0f);
                        for (int c = 0; c < 3; ++c) {
                            float lin = std::isfinite(p[c]) ? p[c] : 0.0f;
                            if (alpha) lin = a > 0.0f ? lin / a : 0.0f;
                            v[c] = linear_to_srgb(std::clamp(lin, 0.0f, 1.0f));
                        }
                        v[3] = a;
                    }
                    for (int c = 0; c < onch; ++c) {
                        const float s = v[c] * maxv;
                        float q;
                        const float nearest = std::nearbyint(s);
                        // Values that are already (almost) exact codes stay put, so re-saving an
                        // 8-bit photo changes nothing; everything else gets a mean-preserving dither.
                        if (!dither || std::fabs(s - nearest) < 1e-3f) q = nearest;
                        else q = std::floor(s + hash01(std::uint32_t(x), std::uint32_t(y), std::uint32_t(c)));
                        q = std::clamp(q, 0.0f, maxv);
                        const std::size_t i = out_row + std::size_t(x) * onch + c;
                        if (options.bits == 8) raw[i] = static_cast<unsigned char>(q);
                        else reinterpret_cast<std::uint16_t*>(raw)[i] = static_cast<std::uint16_t>(q);
                    }
                }
            }
        });
    });
}

}  // namespace

void write_png(AtomicFile& file, const Image& image, const PngWriteOptions& options) {
    write_png_to({file.target(), nullptr, &file}, image, options);
}

void write_png(const std::string& path, const Image& image, const PngWriteOptions& options) {
    check_output_folder(path);
    AtomicFile file(path);
    write_png(file, image, options);
    file.commit();
}

std::vector<unsigned char> encode_png(const Image& image, const PngWriteOptions& options) {
    std::vector<unsigned char> bytes;
    write_png_to({"(PNG in memory)", &bytes}, image, options);
    return bytes;
}

std::string read_output_set_tag(const std::string& path) {
    std::error_code ec;
    if (!fs::is_regular_file(path, ec)) throw InputError(path, "is not a file Pelt can read (missing, or not a regular file)");
    auto in = ImageInput::open(path);
    if (!in) throw InputError(path, "is not an image Pelt reads: " + tidy(OIIO::geterror()));
    const std::string tag = in->spec().get_string_attribute("pelt:output_set");
    in->close();
    return tag;
}

void write_image(const std::string& path, const Image& image) {
    const std::string ext = lower(fs::path(path).extension().string());
    if (ext == ".exr") {
        if (image.channels() == 1) write_exr_plane(path, image, "Y");
        else write_exr_rgba(path, image);
    } else if (ext == ".png") {
        write_png(path, image);
    } else {
        throw UsageError(path + ": unknown output type '" + ext + "' (use .exr or .png)");
    }
}

}  // namespace pelt
