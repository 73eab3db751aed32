// Reading a document takes bounded memory (issue 11, item 3): a JSON DOM costs up to ~60 times its
// text, so documents are parsed with stroke points packed as they arrive and everything else
// costed against a budget. This executable counts every byte allocated through operator new (its
// own replacement below) and checks the peak while a document loads against the file's size.
#include <malloc.h>

#include <atomic>
#include <catch2/catch.hpp>
#include <cstdlib>
#include <fstream>
#include <new>
#include <string>

#include "pelt/document_json.hpp"
#include "pelt/error.hpp"
#include "test_support.hpp"

namespace {
std::atomic<std::int64_t> g_now{0}, g_peak{0};

void* counted(std::size_t n) {
    void* p = std::malloc(n ? n : 1);
    if (!p) throw std::bad_alloc();
    const std::int64_t now = g_now.fetch_add(std::int64_t(malloc_usable_size(p))) + std::int64_t(malloc_usable_size(p));
    std::int64_t peak = g_peak.load();
    while (now > peak && !g_peak.compare_exchange_weak(peak, now)) {
    }
    return p;
}
void uncounted(void* p) noexcept {
    if (!p) return;
    g_now.fetch_sub(std::int64_t(malloc_usable_size(p)));
    std::free(p);
}
}  // namespace

// AddressSanitizer owns operator new in its builds (and reports a replacement's frees as
// mismatched): there the functional checks run and the peaks are not measured.
#if defined(__SANITIZE_ADDRESS__)
constexpr bool kCounting = false;
#else
constexpr bool kCounting = true;
void* operator new(std::size_t n) { return counted(n); }
void* operator new[](std::size_t n) { return counted(n); }
void operator delete(void* p) noexcept { uncounted(p); }
void operator delete[](void* p) noexcept { uncounted(p); }
void operator delete(void* p, std::size_t) noexcept { uncounted(p); }
void operator delete[](void* p, std::size_t) noexcept { uncounted(p); }
#endif

using namespace pelt;
using Catch::Matchers::Contains;

namespace {

// Peak bytes allocated above what was allocated before, while f runs (what f keeps included).
template <class F>
double peak_of(F&& f) {
    const std::int64_t base = g_now.load();
    g_peak.store(base);
    f();
    return kCounting ? double(g_peak.load() - base) : 0.0;
}

// Loads `file`, expecting an InputError: its message, and the peak of the attempt in `peak`.
std::string refusal_of(const std::string& file, double& peak) {
    std::string msg = "(loaded)";
    peak = peak_of([&] {
        try {
            load_document(file);
        } catch (const InputError& e) {
            msg = e.what();
        }
    });
    return msg;
}

std::string head() { return R"({"format": "pelt-document", "version": "1.1", "photo": "p.png", )"; }

std::string write(const test::TempDir& dir, const std::string& name, const std::string& text) {
    std::ofstream(dir.path(name), std::ios::binary) << text;
    return dir.path(name);
}

}  // namespace

TEST_CASE("A document of long strokes loads within 4 times its size", "[hardening][json][memory]") {
    test::TempDir dir;
    std::string t = head() + R"("layers": [{"name": "s", "mode": "strokes", "strokes": [)";
    for (int s = 0; s < 8; ++s) {
        t += std::string(s ? "," : "") + R"({"tool": "erase", "radius": 4, "seed": 1, "points": [)";
        for (int i = 0; i < 40000; ++i) t += (i ? ", [" : "[") + std::to_string(i % 640) + ".25, " + std::to_string(i % 480) + ".5, 0.75]";
        t += "]}";
    }
    t += "]}]}";
    const std::string f = write(dir, "long.json", t);
    Document d;
    const double peak = peak_of([&] { d = load_document(f); });
    INFO("peak " << peak / 1e6 << " MB for a " << double(t.size()) / 1e6 << " MB document");
    CHECK(d.layers.at(0).strokes.size() == 8);
    CHECK(d.layers[0].strokes[7].points.size() == 40000);
    CHECK(peak <= 4.0 * double(t.size()));
}

TEST_CASE("The densest point syntax loads within 4 times its size", "[hardening][json][memory]") {
    test::TempDir dir;
    std::string t = head() + R"("layers": [{"name": "s", "mode": "strokes", "strokes": [{"tool": "erase", "radius": 4, "points": [)";
    for (int i = 0; i < 600000; ++i) t += i ? ",[0,1,1]" : "[0,1,1]";
    t += "]}]}]}";
    const std::string f = write(dir, "dense.json", t);
    Document d;
    const double peak = peak_of([&] { d = load_document(f); });
    INFO("peak " << peak / 1e6 << " MB for a " << double(t.size()) / 1e6 << " MB document");
    CHECK(d.layers.at(0).strokes.at(0).points.size() == 600000);
    // 8 bytes of text a point become 24 of document: the text and the points are the floor, 4 times
    // the size; the rest of the document's structure adds a few kilobytes.
    CHECK(peak <= 4.0 * double(t.size()) + 65536.0);
}

TEST_CASE("A document whose structure would blow up is refused with bounded memory", "[hardening][json][memory]") {
    test::TempDir dir;
    // 6 MB of empty arrays in an extension field: 3 bytes of text each, ~60 bytes of DOM each.
    std::string t = head() + R"("layers": [], "x_junk": [)";
    for (int i = 0; i < 2'000'000; ++i) t += i ? ",[]" : "[]";
    t += "]}";
    double peak = 0;
    const std::string msg = refusal_of(write(dir, "junk.json", t), peak);
    INFO("peak " << peak / 1e6 << " MB for a " << double(t.size()) / 1e6 << " MB document");
    CHECK_THAT(msg, Contains("junk.json: x_junk[") && Contains("of memory to read"));
    CHECK(peak <= 4.0 * double(t.size()) + 17.0 * (1 << 20));
}

TEST_CASE("A stroke over the point limit is refused before its points are read", "[hardening][json][memory]") {
    test::TempDir dir;
    std::string t = head() + R"("layers": [{"name": "s", "mode": "strokes", "strokes": [{"tool": "erase", "radius": 4, "points": [)";
    for (int i = 0; i < 1'500'000; ++i) t += i ? ",[0,1,1]" : "[0,1,1]";
    t += "]}]}]}";
    double peak = 0;
    const std::string msg = refusal_of(write(dir, "many.json", t), peak);
    CHECK_THAT(msg, Contains("layers[0].strokes[0].points: 1500000 points, over the limit of 1000000"));
    CHECK(peak <= 1.5 * double(t.size()));  // the text and little else
}

TEST_CASE("Layer and stroke limits are enforced while parsing", "[hardening][json]") {
    DocumentLimits few;
    few.max_layers = 2;
    few.max_strokes_per_layer = 1;
    const std::string three = head() + R"("layers": [{}, {}, {}]})";
    CHECK_THROWS_WITH(parse_json_text(three, "doc.json", few), Contains("doc.json: layers[2]: more than 2 layers, over the limit of 2"));
    const std::string strokes = head() + R"("layers": [{"strokes": [{"points": [[1, 2, 1]]}, {"points": [[1, 2, 1]]}]}]})";
    CHECK_THROWS_WITH(parse_json_text(strokes, "doc.json", few), Contains("layers[0].strokes[1]: more than 1 strokes"));
}

TEST_CASE("Packed and plain points read the same, odd points keep their messages", "[hardening][json]") {
    const std::string text = head() + R"("layers": [{"strokes": [{"points": [[1, 2, 0.5], [3, 4, 1, 10, 20, 0.25], {"x": 5, "y": 6, "x_note": "kept"}]}]}]})";
    const Document packed = parse_document_text(text, "doc.json");
    const Document plain = parse_document(parse_json_text(text, "doc.json", {}, JsonShape::Plain), "doc.json");
    CHECK(packed == plain);
    REQUIRE(packed.layers[0].strokes[0].points.size() == 3);
    CHECK(packed.layers[0].strokes[0].points[1].tilt_y == 20.0f);
    CHECK(packed.layers[0].strokes[0].extra["points"][2]["x_note"] == "kept");
    CHECK_THROWS_WITH(parse_document_text(head() + R"("layers": [{"strokes": [{"points": [[1, 2]]}]}]})", "doc.json"),
                      Contains("layers[0].strokes[0].points[0]: a point must be [x, y, pressure]"));
    CHECK_THROWS_WITH(parse_document_text(head() + R"("layers": [{"strokes": [{"points": [[1, 2, 1], [1, "a", 1]]}]}]})", "doc.json"),
                      Contains("layers[0].strokes[0].points[1][1]: must be a number"));
}
