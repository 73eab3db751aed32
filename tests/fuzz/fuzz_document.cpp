// libFuzzer target for the document JSON loader: any bytes in, an InputError or a document out;
// never a crash, a sanitizer report, a hang or unbounded memory. A document that loads is checked
// against a small photo and grown with a small hair budget (the counts, the budget, the strokes'
// footprints), then written back to JSON and read again. Built with clang (cmake --preset fuzz);
// the same function replays corpus-document/ in the normal build (a ctest).
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "pelt/document_json.hpp"
#include "pelt/error.hpp"
#include "pelt/groom.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    pelt::DocumentLimits limits;
    limits.max_file_bytes = 1u << 20;
    limits.max_layers = 16;
    limits.max_strokes_per_layer = 64;
    limits.max_points_per_stroke = 4096;
    limits.max_parse_bytes = 16u << 20;
    const std::string_view text(reinterpret_cast<const char*>(data), size);
    try {
        const pelt::Document d = pelt::parse_document_text(text, "fuzz.json", limits);
        pelt::validate_document(d, 48, 32, "fuzz.json");
        // A dome of depth: slopes, so the 3D areas and counts vary over the surface.
        pelt::Image depth(48, 32, 1, 0.0f);
        for (int y = 0; y < 32; ++y)
            for (int x = 0; x < 48; ++x) depth.at(x, y) = float((x - 24) * (x - 24) + (y - 16) * (y - 16)) * 0.05f;
        const pelt::Surface surface(depth);
        pelt::GroomOptions opt;
        opt.max_hairs = 20000;
        opt.max_bytes = 64u << 20;
        const std::vector<pelt::LayerMaps> maps(d.layers.size());
        pelt::groom_layers(d, surface, maps, opt);
        const pelt::Document again = pelt::parse_document_text(pelt::to_json_text(d), "fuzz-again.json");
        (void)again;
    } catch (const pelt::Error&) {
        // InputError for nearly every input; UsageError and ProcessingError (budget) for the rest
    }
    return 0;
}
