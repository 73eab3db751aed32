// libFuzzer target for image-valued inputs: a matte, a length or density map, depth edits or a
// project's depth cache, decoded from memory as the project loader does, feeding the groom with a
// small hair budget. Any bytes in, an InputError or a groom out; never a crash, a sanitizer
// report, a hang or unbounded memory. Built with clang (cmake --preset fuzz); the same function
// replays corpus-images/ in the normal build (a ctest).
//
// Input: byte 0 picks the role (its value mod 5), byte 1 the format (png, exr, pfm, tif, hdr: mod
// 5), the rest is the image file.
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

#include "pelt/error.hpp"
#include "pelt/groom.hpp"
#include "pelt/pipeline.hpp"
#include "pelt/project.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    if (size < 3) return 0;
    static const char* kExt[] = {".png", ".exr", ".pfm", ".tif", ".hdr"};
    const int role = data[0] % 5;
    const std::string entry = std::string("data/fuzz") + kExt[data[1] % 5];
    // A 24 x 16 photo with a gradient, stored as a PNG entry, and the fuzzed image beside it.
    pelt::Image photo(24, 16, 4, 1.0f);
    for (int y = 0; y < 16; ++y)
        for (int x = 0; x < 24; ++x) {
            photo.at(x, y, 0) = float(x) / 24.0f;
            photo.at(x, y, 1) = float(y) / 16.0f;
            photo.at(x, y, 2) = 0.3f;
        }
    auto archive = std::make_shared<pelt::ProjectArchive>();
    archive->entries["data/photo.png"] = pelt::encode_png(photo);
    archive->entries[entry].assign(data + 2, data + size);
    archive->width = 24;
    archive->height = 16;
    pelt::Document doc;
    doc.photo = "data/photo.png";
    pelt::Layer layer;
    layer.mode = pelt::LayerMode::Fill;
    layer.defaults.density = 0.5f;
    pelt::Stroke stroke;
    stroke.radius = 5.0f;
    stroke.points = {{4, 4, 1}, {20, 12, 0.5f}};
    stroke.params.density = 2.0f;
    layer.strokes.push_back(stroke);
    switch (role) {
        case 0: layer.matte = entry; break;
        case 1: layer.modulation.length = entry; break;
        case 2: layer.modulation.density = entry; break;
        case 3: doc.depth_edits = entry; break;
        case 4: archive->entries["data/cache/depth.exr"] = archive->entries[entry]; break;
    }
    doc.layers.push_back(layer);
    pelt::ReadOptions ro;
    ro.max_pixels = 1u << 20;
    try {
        if (role == 4) {
            // The cache is used only when its key matches: make it match.
            archive->depth_key = pelt::depth_key(doc.depth, photo, nullptr);
        }
        doc.archive = archive;
        const pelt::Scene scene = pelt::load_scene(std::move(doc), "fuzz.pelt", ro);
        pelt::GroomOptions opt;
        opt.max_hairs = 20000;
        opt.max_bytes = 64u << 20;
        pelt::grow_scene(scene, opt);
    } catch (const pelt::Error&) {
        // InputError for nearly every input; ProcessingError when the budget refuses
    }
    return 0;
}
