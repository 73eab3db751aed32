// From a document file to hairs: photos by path or embedded, and their errors.
#include <catch2/catch.hpp>
#include <fstream>
#include <iterator>

#include "pelt/document_json.hpp"
#include "pelt/error.hpp"
#include "pelt/image_io.hpp"
#include "pelt/pipeline.hpp"
#include "test_support.hpp"

using namespace pelt;

namespace {
std::vector<unsigned char> file_bytes(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// A document whose paths are relative to `dir`.
Document small_doc(const std::string& photo, const std::filesystem::path& dir) {
    Document d;
    d.photo = photo;
    d.base_dir = dir;
    Layer l;
    l.mode = LayerMode::Fill;
    l.defaults.density = 0.5f;
    d.layers.push_back(l);
    return d;
}
}  // namespace

TEST_CASE("An embedded photo grows the same hairs as the same photo by path", "[pipeline]") {
    pelt::test::TempDir tmp;
    Image photo(64, 48, 4);
    for (int y = 0; y < 48; ++y)
        for (int x = 0; x < 64; ++x) {
            const float v = 0.1f + 0.8f * float(x) / 64.0f;
            float* p = &photo.at(x, y, 0);
            p[0] = p[1] = p[2] = v;
            p[3] = 1.0f;
        }
    write_png(tmp.path("p.png"), photo);
    const std::string uri = encode_embedded_image(file_bytes(tmp.path("p.png")), ".png");
    CHECK(uri.rfind("data:image/png;base64,", 0) == 0);
    std::string ext;
    CHECK(decode_embedded_image(uri, &ext) == file_bytes(tmp.path("p.png")));
    CHECK(ext == ".png");

    save_document(small_doc("p.png", tmp.dir()), tmp.path("by_path.json"));
    save_document(small_doc(uri, tmp.dir()), tmp.path("embedded.json"));
    const Scene a = load_scene(tmp.path("by_path.json"));
    const Scene b = load_scene(tmp.path("embedded.json"));
    CHECK(b.photo.width() == 64);
    CHECK(a.photo == b.photo);
    const Groom ga = grow_scene(a), gb = grow_scene(b);
    CHECK(ga.size() > 500);
    CHECK(ga == gb);
    // The embedded image survives a save into another folder untouched.
    std::filesystem::create_directories(tmp.path("sub"));
    save_document(load_document(tmp.path("embedded.json")), tmp.path("sub/again.json"));
    CHECK(load_document(tmp.path("sub/again.json")).photo == uri);
}

TEST_CASE("Broken embedded photos and missing files are refused with the field's name", "[pipeline][errors]") {
    pelt::test::TempDir tmp;
    save_document(small_doc("data:image/png;base64,@@@@", tmp.dir()), tmp.path("bad64.json"));
    CHECK_THROWS_WITH(load_scene(tmp.path("bad64.json")), Catch::Contains("photo: embedded image: invalid base64"));
    save_document(small_doc("data:image/gif;base64,AAAA", tmp.dir()), tmp.path("gif.json"));
    CHECK_THROWS_WITH(load_scene(tmp.path("gif.json")), Catch::Contains("unsupported type 'image/gif'"));
    // Valid base64 of bytes that are no image.
    save_document(small_doc(encode_embedded_image({1, 2, 3, 4, 5, 6, 7, 8}, ".png"), tmp.dir()), tmp.path("junk.json"));
    CHECK_THROWS_WITH(load_scene(tmp.path("junk.json")), Catch::Contains("photo (embedded image)"));
    save_document(small_doc("nothere.png", tmp.dir()), tmp.path("missing.json"));
    CHECK_THROWS_WITH(load_scene(tmp.path("missing.json")), Catch::Contains("nothere.png: file not found"));
}
