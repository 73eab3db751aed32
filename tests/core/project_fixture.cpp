#include "project_fixture.hpp"

#include <zip.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <stdexcept>

#include "pelt/image_io.hpp"

namespace pelt::test {

Document make_project_document(const TempDir& dir, int w, int h) {
    Rng rng(7);
    Image photo(w, h, 4, 1.0f);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            const float g = 0.2f + 0.6f * float(x) / float(w);
            for (int c = 0; c < 3; ++c) photo.at(x, y, c) = std::min(1.0f, g * (0.8f + 0.1f * float(c)) + 0.05f * float(rng.uniform()));
        }
    write_png(dir.path("photo.png"), photo);
    Image matte(w, h, 1, 0.0f);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            const float dx = float(x) - 0.5f * float(w), dy = float(y) - 0.5f * float(h);
            matte.at(x, y) = std::sqrt(dx * dx + dy * dy) < 0.35f * float(h) ? 1.0f : 0.0f;
        }
    PngWriteOptions mo;
    mo.srgb = false;
    mo.dither = false;
    write_png(dir.path("matte.png"), matte, mo);

    Document d;
    d.base_dir = dir.dir();
    d.photo = "photo.png";
    Layer fill;
    fill.name = "Body";
    fill.mode = LayerMode::Fill;
    fill.matte = "matte.png";
    fill.defaults.length = 6;
    fill.defaults.density = 0.5f;
    d.layers.push_back(fill);
    Layer strokes;
    strokes.name = "Tufts & <things>";
    strokes.mode = LayerMode::Strokes;
    strokes.shading_model = "marschner";
    for (int k = 0; k < 2; ++k) {
        Stroke s;
        s.radius = 8;
        s.seed = 10 + std::uint64_t(k);
        for (int i = 0; i < 5; ++i) s.points.push_back({10.0f + 15.0f * float(i), 20.0f + 10.0f * float(k), 1.0f, 0, 0, 0.01f * float(i)});
        s.params.length = 9 + float(k);
        strokes.strokes.push_back(s);
    }
    d.layers.push_back(strokes);
    return d;
}

Bytes read_bytes(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw std::runtime_error("cannot read " + path);
    return Bytes(std::istreambuf_iterator<char>(in), {});
}

void write_bytes(const std::string& path, const Bytes& b) {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(b.data()), std::streamsize(b.size()));
    if (!out) throw std::runtime_error("cannot write " + path);
}

Bytes text_bytes(const std::string& s) { return Bytes(s.begin(), s.end()); }

Bytes make_zip(const std::vector<ZipEntry>& entries) {
    zip_error_t err;
    zip_error_init(&err);
    zip_source_t* buf = zip_source_buffer_create(nullptr, 0, 0, &err);
    zip_t* za = zip_open_from_source(buf, ZIP_TRUNCATE, &err);
    if (!za) throw std::runtime_error("zip_open_from_source failed");
    zip_source_keep(buf);
    for (const ZipEntry& e : entries) {
        zip_source_t* s = zip_source_buffer(za, e.data.data(), e.data.size(), 0);
        const zip_int64_t i = zip_file_add(za, e.name.c_str(), s, ZIP_FL_ENC_RAW);
        if (i < 0) throw std::runtime_error("zip_file_add " + e.name + ": " + zip_strerror(za));
        zip_set_file_compression(za, zip_uint64_t(i), e.deflate ? ZIP_CM_DEFLATE : ZIP_CM_STORE, 0);
    }
    if (zip_close(za) != 0) throw std::runtime_error("zip_close failed");
    zip_source_open(buf);
    zip_source_seek(buf, 0, SEEK_END);
    const zip_int64_t n = zip_source_tell(buf);
    zip_source_seek(buf, 0, SEEK_SET);
    Bytes out(static_cast<std::size_t>(n));
    zip_source_read(buf, out.data(), zip_uint64_t(n));
    zip_source_close(buf);
    zip_source_free(buf);
    return out;
}

std::vector<ZipEntry> unzip(const Bytes& zip) {
    zip_error_t err;
    zip_error_init(&err);
    zip_source_t* src = zip_source_buffer_create(zip.data(), zip.size(), 0, &err);
    zip_t* za = zip_open_from_source(src, ZIP_RDONLY, &err);
    if (!za) throw std::runtime_error("unzip: not a zip");
    std::vector<ZipEntry> out;
    for (zip_int64_t i = 0; i < zip_get_num_entries(za, 0); ++i) {
        zip_stat_t st;
        zip_stat_index(za, zip_uint64_t(i), 0, &st);
        ZipEntry e{st.name, Bytes(st.size), st.comp_method != ZIP_CM_STORE};
        zip_file_t* f = zip_fopen_index(za, zip_uint64_t(i), 0);
        zip_fread(f, e.data.data(), st.size);
        zip_fclose(f);
        out.push_back(std::move(e));
    }
    zip_discard(za);
    return out;
}

void patch_bytes(Bytes& b, const std::string& from, const std::string& to) {
    if (from.size() != to.size()) throw std::runtime_error("patch_bytes: sizes differ");
    for (std::size_t i = 0; i + from.size() <= b.size(); ++i)
        if (std::memcmp(b.data() + i, from.data(), from.size()) == 0) std::memcpy(b.data() + i, to.data(), to.size());
}

}  // namespace pelt::test
