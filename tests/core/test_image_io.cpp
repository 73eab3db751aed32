// Image input and output: formats, bit depths, channels, colour decoding, orientation, and the
// errors a user gets for bad files.
#include <OpenImageIO/imageio.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>
#include <fstream>

#include "pelt/error.hpp"
#include "pelt/image_io.hpp"
#include "test_support.hpp"

using namespace pelt;
using pelt::test::TempDir;
OIIO_NAMESPACE_USING

namespace {

// Writes `values` (nch interleaved floats per pixel, in file units: 0..1 for integer types) with
// OpenImageIO directly, to make inputs in formats pelt itself never writes.
void write_raw(const std::string& path, int w, int h, int nch, TypeDesc type, const std::vector<float>& values,
               const std::vector<std::pair<std::string, std::string>>& string_attrs = {},
               const std::vector<std::pair<std::string, int>>& int_attrs = {}, const char* names = nullptr) {
    ImageSpec spec(w, h, nch, type);
    spec.attribute("oiio:UnassociatedAlpha", 1);  // the values given are straight colour
    for (auto& [k, v] : string_attrs) spec.attribute(k, v);
    for (auto& [k, v] : int_attrs) spec.attribute(k, v);
    if (names) {
        spec.channelnames.clear();
        std::string all(names);
        std::size_t pos = 0;
        while (pos <= all.size()) {
            std::size_t comma = all.find(',', pos);
            if (comma == std::string::npos) comma = all.size();
            spec.channelnames.push_back(all.substr(pos, comma - pos));
            pos = comma + 1;
        }
    }
    if (path.size() > 4 && path.compare(path.size() - 4, 4, ".pfm") == 0) {
        // OpenImageIO 2.4 reads PFM but has no writer for it: write it by hand (little endian,
        // rows bottom to top as the format defines).
        std::ofstream f(path, std::ios::binary);
        f << (nch == 1 ? "Pf" : "PF") << "\n" << w << " " << h << "\n-1.0\n";
        REQUIRE((nch == 1 || nch == 3));
        for (int y = h - 1; y >= 0; --y)
            f.write(reinterpret_cast<const char*>(&values[std::size_t(y) * w * nch]), std::streamsize(sizeof(float) * w * nch));
        return;
    }
    auto out = ImageOutput::create(path);
    INFO(OIIO::geterror());
    REQUIRE(out);
    REQUIRE(out->open(path, spec));
    REQUIRE(out->write_image(TypeDesc::FLOAT, values.data()));
    REQUIRE(out->close());
}

std::vector<float> ramp_values(int w, int h, int nch) {
    std::vector<float> v(std::size_t(w) * h * nch);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x)
            for (int c = 0; c < nch; ++c)
                v[(std::size_t(y) * w + x) * nch + c] = float((x * 7 + y * 13 + c * 29) % 97) / 96.0f;
    return v;
}

std::string message_of(const std::function<void()>& f) {
    try {
        f();
    } catch (const InputError& e) {
        return e.what();
    }
    return "(no error)";
}

std::uint32_t crc32(const unsigned char* p, std::size_t n, std::uint32_t crc = 0) {
    crc = ~crc;
    for (std::size_t i = 0; i < n; ++i) {
        crc ^= p[i];
        for (int k = 0; k < 8; ++k) crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
    }
    return ~crc;
}

void put_be32(std::vector<unsigned char>& b, std::uint32_t v) {
    for (int s = 24; s >= 0; s -= 8) b.push_back((unsigned char)(v >> s));
}

// A syntactically valid PNG whose header claims w x h pixels (and whose data is empty).
void write_png_header_only(const std::string& path, std::uint32_t w, std::uint32_t h) {
    std::vector<unsigned char> b = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
    std::vector<unsigned char> ihdr = {'I', 'H', 'D', 'R'};
    put_be32(ihdr, w);
    put_be32(ihdr, h);
    for (unsigned char c : {8, 2, 0, 0, 0}) ihdr.push_back(c);
    put_be32(b, 13);
    b.insert(b.end(), ihdr.begin(), ihdr.end());
    put_be32(b, crc32(ihdr.data(), ihdr.size()));
    // One tiny IDAT: decoders read the header up to the first IDAT before any pixel data.
    std::vector<unsigned char> idat = {'I', 'D', 'A', 'T', 0x78, 0x9c};
    put_be32(b, 2);
    b.insert(b.end(), idat.begin(), idat.end());
    put_be32(b, crc32(idat.data(), idat.size()));
    std::vector<unsigned char> iend = {'I', 'E', 'N', 'D'};
    put_be32(b, 0);
    b.insert(b.end(), iend.begin(), iend.end());
    put_be32(b, crc32(iend.data(), iend.size()));
    std::ofstream(path, std::ios::binary).write(reinterpret_cast<const char*>(b.data()), std::streamsize(b.size()));
}

}  // namespace

TEST_CASE("8 and 16-bit files without metadata are decoded from sRGB - float files are linear", "[image_io]") {
    TempDir tmp;
    // sRGB code 188/255 is linear 0.5 (to 0.3 %).
    std::vector<float> v(4 * 3, 188.0f / 255.0f);
    for (const char* name : {"a.png", "a.tif", "a.jpg"}) {
        write_raw(tmp.path(name), 2, 2, 3, TypeDesc::UINT8, v);
        ImageInfo info;
        Image img = read_image(tmp.path(name), {}, &info);
        CHECK(info.transfer == "srgb");
        CHECK(img.at(1, 1, 0) == Approx(0.5).epsilon(0.01));
        CHECK(img.at(1, 1, 3) == 1.0f);
    }
    write_raw(tmp.path("a16.png"), 2, 2, 3, TypeDesc::UINT16, v);
    CHECK(read_image(tmp.path("a16.png")).at(0, 0, 1) == Approx(srgb_to_linear(188.0f / 255.0f)).epsilon(1e-4));
    for (const char* name : {"a.exr", "a.hdr", "a.pfm", "af.tif"}) {
        write_raw(tmp.path(name), 2, 2, 3, TypeDesc::FLOAT, v);
        ImageInfo info;
        Image img = read_image(tmp.path(name), {}, &info);
        CAPTURE(name);
        CHECK(info.transfer == "linear");
        CHECK(img.at(0, 1, 2) == Approx(188.0f / 255.0f).epsilon(0.01));  // RGBE is 1 % precise
    }
    // An explicit colour space in the file (PNG gAMA / sRGB chunks) wins over the default.
    write_raw(tmp.path("lin.png"), 2, 2, 3, TypeDesc::UINT16, v, {{"oiio:ColorSpace", "Linear"}});
    ImageInfo lin;
    CHECK(read_image(tmp.path("lin.png"), {}, &lin).at(0, 0, 0) == Approx(188.0f / 255.0f).epsilon(1e-4));
    CHECK(lin.transfer == "linear");
    write_raw(tmp.path("g18.png"), 2, 2, 3, TypeDesc::UINT16, v, {{"oiio:ColorSpace", "Gamma1.8"}});
    CHECK(read_image(tmp.path("g18.png")).at(1, 0, 0) == Approx(std::pow(188.0 / 255.0, 1.8)).epsilon(1e-3));
}

TEST_CASE("OpenEXR in every compression - half and float - reads back", "[image_io]") {
    TempDir tmp;
    const int w = 37, h = 23;
    std::vector<float> v = ramp_values(w, h, 4);
    for (float& x : v) x = x * 8.0f;  // HDR values above 1 must survive
    for (const char* comp : {"none", "zip", "piz", "dwab", "rle", "zips"}) {
        for (TypeDesc type : {TypeDesc::HALF, TypeDesc::FLOAT}) {
            CAPTURE(comp, type.c_str());
            const std::string p = tmp.path(std::string(comp) + type.c_str() + ".exr");
            write_raw(p, w, h, 4, type, v, {{"compression", comp}});
            Image img = read_image(p);
            REQUIRE(img.width() == w);
            REQUIRE(img.height() == h);
            const bool lossy = std::string(comp) == "dwab";
            double max_rel = 0;
            for (int y = 0; y < h; ++y)
                for (int x = 0; x < w; ++x)
                    for (int c = 0; c < 4; ++c) {
                        const double want = v[(std::size_t(y) * w + x) * 4 + c];
                        max_rel = std::max(max_rel, std::fabs(img.at(x, y, c) - want) / std::max(want, 0.5));
                    }
            CHECK(max_rel < (lossy ? 0.1 : (type == TypeDesc::HALF ? 1e-3 : 1e-7)));
        }
    }
}

TEST_CASE("1 to 4 channels become RGBA - alpha is premultiplied", "[image_io]") {
    TempDir tmp;
    // grey
    write_raw(tmp.path("g.png"), 1, 1, 1, TypeDesc::UINT8, {188.0f / 255.0f});
    Image g = read_image(tmp.path("g.png"));
    CHECK(g.at(0, 0, 0) == g.at(0, 0, 2));
    CHECK(g.at(0, 0, 1) == Approx(0.5).epsilon(0.01));
    CHECK(g.at(0, 0, 3) == 1.0f);
    // grey + alpha: colour decoded first, then multiplied by alpha
    write_raw(tmp.path("ga.png"), 1, 1, 2, TypeDesc::UINT8, {188.0f / 255.0f, 51.0f / 255.0f});
    Image ga = read_image(tmp.path("ga.png"));
    CHECK(ga.at(0, 0, 3) == Approx(0.2).epsilon(1e-4));
    CHECK(ga.at(0, 0, 0) == Approx(0.5 * 0.2).epsilon(0.01));
    // RGBA
    write_raw(tmp.path("rgba.png"), 1, 1, 4, TypeDesc::UINT16, {1.0f, 0.0f, 188.0f / 255.0f, 0.5f});
    Image rgba = read_image(tmp.path("rgba.png"));
    CHECK(rgba.at(0, 0, 0) == Approx(0.5).epsilon(1e-3));
    CHECK(rgba.at(0, 0, 1) == 0.0f);
    CHECK(rgba.at(0, 0, 2) == Approx(0.25).epsilon(0.01));
    // EXR alpha is already associated: read as stored.
    write_raw(tmp.path("rgba.exr"), 1, 1, 4, TypeDesc::HALF, {0.25f, 0.1f, 0.0f, 0.5f});
    Image e = read_image(tmp.path("rgba.exr"));
    CHECK(e.at(0, 0, 0) == Approx(0.25).epsilon(1e-3));
    CHECK(e.at(0, 0, 3) == Approx(0.5).epsilon(1e-3));
}

TEST_CASE("EXIF orientation is honoured for all eight values", "[image_io]") {
    TempDir tmp;
    // Stored 3 wide, 2 high; pixel value = index.
    const int w = 3, h = 2;
    std::vector<float> v;
    for (int i = 0; i < w * h; ++i) v.push_back(float(i * 40) / 255.0f);
    // Displayed top-left pixel's stored index, and displayed size, per orientation.
    struct Case {
        int o, top_left, top_right, out_w;
    };
    // stored:  0 1 2 / 3 4 5
    const Case cases[] = {{1, 0, 2, 3}, {2, 2, 0, 3}, {3, 5, 3, 3}, {4, 3, 5, 3},
                          {5, 0, 3, 2}, {6, 3, 0, 2}, {7, 5, 2, 2}, {8, 2, 5, 2}};
    for (const Case& c : cases) {
        CAPTURE(c.o);
        const std::string p = tmp.path("o" + std::to_string(c.o) + ".tif");
        write_raw(p, w, h, 1, TypeDesc::UINT8, v, {}, {{"Orientation", c.o}});
        ImageInfo info;
        Image img = read_image(p, {}, &info);
        CHECK(info.orientation == c.o);
        REQUIRE(img.width() == c.out_w);
        CHECK(img.height() == (c.out_w == 3 ? 2 : 3));
        auto index = [&](int x, int y) { return std::lround(linear_to_srgb(img.at(x, y, 0)) * 255.0f / 40.0f); };
        CHECK(index(0, 0) == c.top_left);
        CHECK(index(img.width() - 1, 0) == c.top_right);
    }
}

TEST_CASE("PNG output: sRGB encoded - 8 and 16-bit - alpha un-premultiplied", "[image_io]") {
    TempDir tmp;
    Image img(4, 1, 4);
    const float lin[4] = {0.0f, 0.05f, 0.5f, 1.0f};
    for (int x = 0; x < 4; ++x) {
        img.at(x, 0, 0) = img.at(x, 0, 1) = img.at(x, 0, 2) = lin[x] * 0.5f;  // premultiplied by a = 0.5
        img.at(x, 0, 3) = 0.5f;
    }
    write_png(tmp.path("o16.png"), img, {16, false, true});
    auto in = ImageInput::open(tmp.path("o16.png"));
    REQUIRE(in);
    CHECK(in->spec().format == TypeDesc::UINT16);
    CHECK(in->spec().nchannels == 4);
    std::vector<std::uint16_t> raw(16);
    ImageSpec config;
    in.reset();
    config.attribute("oiio:UnassociatedAlpha", 1);
    in = ImageInput::open(tmp.path("o16.png"), &config);
    REQUIRE(in->read_image(0, 0, 0, 4, TypeDesc::UINT16, raw.data()));
    for (int x = 0; x < 4; ++x) {
        CHECK(raw[std::size_t(x) * 4] == std::lround(linear_to_srgb(lin[x]) * 65535.0f));  // straight colour
        CHECK(raw[std::size_t(x) * 4 + 3] == 32768);
    }
    // And it reads back premultiplied, as it was.
    Image back = read_image(tmp.path("o16.png"));
    for (int x = 0; x < 4; ++x) CHECK(back.at(x, 0, 0) == Approx(lin[x] * 0.5f).margin(1e-4));
}

TEST_CASE("8-bit PNG: re-saving a photo changes no code - dither keeps gradients' means", "[image_io]") {
    TempDir tmp;
    Image photo = read_image(pelt::test::example_path("cat_chelsea.png"));
    write_png(tmp.path("again.png"), photo);  // dithered 8-bit, the default
    auto a = ImageInput::open(pelt::test::example_path("cat_chelsea.png"));
    auto b = ImageInput::open(tmp.path("again.png"));
    std::vector<unsigned char> ra(photo.pixel_count() * 3), rb(photo.pixel_count() * 4);
    REQUIRE(a->read_image(0, 0, 0, 3, TypeDesc::UINT8, ra.data()));
    REQUIRE(b->read_image(0, 0, 0, 4, TypeDesc::UINT8, rb.data()));
    std::size_t changed = 0;
    for (std::size_t i = 0; i < photo.pixel_count(); ++i)
        for (int c = 0; c < 3; ++c) changed += ra[i * 3 + c] != rb[i * 4 + c];
    CHECK(changed == 0);

    // A slow gradient between two codes: the dithered mean of each column matches the input.
    Image grad(256, 64, 4);
    for (int y = 0; y < 64; ++y)
        for (int x = 0; x < 256; ++x) {
            const float s = (100.0f + float(x) / 256.0f) / 255.0f;  // sRGB between codes 100 and 101
            grad.at(x, y, 0) = grad.at(x, y, 1) = grad.at(x, y, 2) = srgb_to_linear(s);
            grad.at(x, y, 3) = 1.0f;
        }
    write_png(tmp.path("grad.png"), grad);
    auto g = ImageInput::open(tmp.path("grad.png"));
    std::vector<unsigned char> rg(256 * 64 * 4);
    REQUIRE(g->read_image(0, 0, 0, 4, TypeDesc::UINT8, rg.data()));
    double worst = 0;
    for (int x = 0; x < 256; x += 16) {
        double mean = 0;
        for (int y = 0; y < 64; ++y) mean += rg[(std::size_t(y) * 256 + x) * 4];
        mean /= 64.0;
        worst = std::max(worst, std::fabs(mean - (100.0 + x / 256.0)));
    }
    CHECK(worst < 0.15);  // codes; plain rounding would be off by up to 0.5
}

TEST_CASE("EXR output: named channels - half colour - float data - lossless compression", "[image_io]") {
    TempDir tmp;
    Image rgba = pelt::test::solid(5, 3, 0.25f, 1.5f, 3.0f, 1.0f);
    Image z(5, 3, 1);
    for (int i = 0; i < 15; ++i) z.data()[i] = 1000.0f + float(i) * 0.001f;  // needs float precision
    write_exr(tmp.path("o.exr"), {{"R", &rgba, 0, SampleType::Half}, {"G", &rgba, 1, SampleType::Half},
                                  {"B", &rgba, 2, SampleType::Half}, {"A", &rgba, 3, SampleType::Half},
                                  {"depth.Z", &z, 0, SampleType::Float}});
    auto in = ImageInput::open(tmp.path("o.exr"));
    REQUIRE(in);
    const ImageSpec& spec = in->spec();
    CHECK(spec.get_string_attribute("compression") == "zip");
    REQUIRE(spec.nchannels == 5);
    for (int c = 0; c < 5; ++c) {
        const std::string n = spec.channel_name(c);
        CAPTURE(n);
        CHECK(spec.channelformat(c) == (n == "depth.Z" ? TypeDesc::FLOAT : TypeDesc::HALF));
    }
    Image zb = read_channel(tmp.path("o.exr"), "Z");
    for (int i = 0; i < 15; ++i) CHECK(zb.data()[i] == z.data()[i]);
    Image back = read_image(tmp.path("o.exr"));
    CHECK(back.at(2, 1, 1) == 1.5f);
    CHECK(back.at(2, 1, 2) == 3.0f);
    CHECK_THROWS_AS(write_exr(tmp.path("l.exr"), {{"Y", &z, 0, SampleType::Float}}, {"dwab"}), UsageError);
}

TEST_CASE("Outputs appear atomically and failed writes leave no partial file", "[image_io]") {
    TempDir tmp;
    Image img = pelt::test::solid(8, 8, 0.5f, 0.5f, 0.5f);
    write_png(tmp.path("x.png"), img);
    write_png(tmp.path("x.png"), img);  // over an existing file
    std::size_t files = 0;
    for (auto& e : std::filesystem::directory_iterator(tmp.dir())) files += e.is_regular_file();
    CHECK(files == 1);  // no temporaries left behind
    try {
        write_png(tmp.path("missing/x.png"), img);
        FAIL("expected an error");
    } catch (const Error& e) {
        CHECK(std::string(e.what()).find("missing") != std::string::npos);
        CHECK(std::string(e.what()).find("does not exist") != std::string::npos);
    }
}

TEST_CASE("Mattes: grey values as stored - alpha when transparent - size must match", "[image_io]") {
    TempDir tmp;
    write_raw(tmp.path("m.png"), 2, 1, 1, TypeDesc::UINT8, {128.0f / 255.0f, 1.0f});
    Image m = read_matte(tmp.path("m.png"), 2, 1);
    CHECK(m.channels() == 1);
    CHECK(m.at(0, 0) == Approx(128.0 / 255.0).epsilon(1e-6));  // not sRGB-decoded
    write_raw(tmp.path("a.png"), 2, 1, 4, TypeDesc::UINT8, {1, 1, 1, 0.0f, 1, 1, 1, 1.0f});
    Image a = read_matte(tmp.path("a.png"), 2, 1);
    CHECK(a.at(0, 0) == 0.0f);
    CHECK(a.at(1, 0) == 1.0f);
    const std::string msg = message_of([&] { read_matte(tmp.path("m.png"), 3, 1); });
    CHECK(msg.find("m.png") != std::string::npos);
    CHECK(msg.find("matte is 2x1 but the photo is 3x1") != std::string::npos);
}

TEST_CASE("Bad files give an InputError naming the file and the reason", "[image_io][errors]") {
    TempDir tmp;
    struct Case {
        std::string file, reason;
    };
    std::vector<Case> cases;
    cases.push_back({tmp.path("nope.png"), "file not found"});
    cases.push_back({tmp.dir().string(), "is a folder"});
    std::ofstream(tmp.path("empty.png")).close();
    cases.push_back({tmp.path("empty.png"), "file is empty"});
    std::ofstream(tmp.path("text.png")) << "this is not an image at all, just some text\n";
    cases.push_back({tmp.path("text.png"), "cannot be read as an image"});
    std::ofstream(tmp.path("notes.txt")) << "hello\n";
    cases.push_back({tmp.path("notes.txt"), "not a supported image format"});
    const std::string cat = pelt::test::example_path("cat_chelsea.png");
    pelt::test::truncate_copy(cat, tmp.path("cut.png"), 60000);
    cases.push_back({tmp.path("cut.png"), "corrupt or truncated"});
    write_raw(tmp.path("full.exr"), 64, 64, 3, TypeDesc::HALF, ramp_values(64, 64, 3), {{"compression", "none"}});
    pelt::test::truncate_copy(tmp.path("full.exr"), tmp.path("cut.exr"), 10000);
    cases.push_back({tmp.path("cut.exr"), "corrupt or truncated"});
    write_raw(tmp.path("full.jpg"), 64, 64, 3, TypeDesc::UINT8, ramp_values(64, 64, 3));
    pelt::test::truncate_copy(tmp.path("full.jpg"), tmp.path("cut.jpg"), 700);
    cases.push_back({tmp.path("cut.jpg"), "corrupt or truncated"});
    write_png_header_only(tmp.path("huge.png"), 200000, 100000);
    cases.push_back({tmp.path("huge.png"), "over the limit of 100 megapixels"});
    for (const Case& c : cases) {
        CAPTURE(c.file);
        const std::string msg = message_of([&] { read_image(c.file); });
        CHECK(msg.rfind(c.file + ": ", 0) == 0);
        CHECK(msg.find(c.reason) != std::string::npos);
    }
    // The limit is configurable.
    ReadOptions small;
    small.max_pixels = 1000;
    CHECK(message_of([&] { read_image(cat, small); }).find("over the limit of 0.001 megapixels") != std::string::npos);
    CHECK(read_info(cat).width == 451);
}

// Issue 13 section 1: one sRGB implementation; its 8-bit codes are the rounded transfer function.
TEST_CASE("8-bit sRGB codes are the rounded transfer function, and decode to the code's value", "[image]") {
    int off = 0;
    for (int i = 0; i <= 200000; ++i) {
        const float v = float(i) / 200000.0f;
        const long want = std::lround(255.0f * pelt::linear_to_srgb(v));
        const int got = pelt::linear_to_srgb8(v);
        if (got != want) {
            ++off;
            // Only where the exact value sits on a code's rounding boundary (float rounding).
            CHECK(std::fabs(255.0f * pelt::linear_to_srgb(v) - (float(std::min<long>(got, want)) + 0.5f)) < 1e-3f);
        }
    }
    CHECK(off < 5);
    CHECK(pelt::linear_to_srgb8(-1.0f) == 0);
    CHECK(pelt::linear_to_srgb8(std::nanf("")) == 0);
    CHECK(pelt::linear_to_srgb8(7.0f) == 255);
    for (int c = 0; c < 256; ++c) {
        CHECK(pelt::linear_to_srgb8(pelt::srgb8_to_linear((unsigned char)c)) == c);
        CHECK(pelt::srgb8_to_linear((unsigned char)c) == Approx(pelt::srgb_to_linear(float(c) / 255.0f)));
    }
}
