// Regression tests for the holes found by attacking pelt-cli with hostile documents and images
// (issue 11): counts that overflowed, depth planes that were never checked, budgets that missed
// memory. Each test failed (or crashed) before its fix.
#include <catch2/catch.hpp>
#include <cmath>
#include <limits>
#include <string>

#include "pelt/depth.hpp"
#include "pelt/document_json.hpp"
#include "pelt/error.hpp"
#include "pelt/groom.hpp"
#include "pelt/image_io.hpp"
#include "pelt/pipeline.hpp"
#include "test_support.hpp"

using namespace pelt;
using Catch::Matchers::Contains;

namespace {

// A 4 x 2 depth whose columns step so that one cell's triangles expect 2^31 - 256 hairs each and
// the next cell's more than 2^31: int(floor()) of the latter was INT_MIN, the sum wrapped to a few
// thousand, the budget let it through and the second pass wrote billions of hairs past the arrays.
Image wrapping_depth() {
    Image d(4, 2, 1);
    const float row[4] = {0.0f, 4294966784.0f, 12884901888.0f, 12884901888.0f + 4096.0f};
    for (int y = 0; y < 2; ++y)
        for (int x = 0; x < 4; ++x) d.at(x, y) = row[x];
    return d;
}

using test::fill_layer;

std::string message_of(const std::function<void()>& f) {
    try {
        f();
    } catch (const std::exception& e) {
        return e.what();
    }
    return "(no error)";
}

}  // namespace

TEST_CASE("A fill over a depth with counts past 2^31 is refused by the budget, not grown", "[hardening][groom]") {
    const Image depth = wrapping_depth();
    const Surface surface(depth);
    Groom g;
    const std::string m = message_of([&] { grow_fill(g, fill_layer(1.0f), 0, surface, {}); });
    CHECK_THAT(m, Contains("over the budget of 50000000"));
    // The count is reported as it is, not wrapped: 4.3 + 8.6 billion hairs.
    CHECK_THAT(m, Contains("would grow 128849"));
    CHECK(g.size() == 0);
}

TEST_CASE("A stroke over a depth with counts past 2^31 is refused by the budget", "[hardening][groom]") {
    const Image depth = wrapping_depth();
    const Surface surface(depth);
    Layer layer;
    Stroke s;
    s.radius = 3.0f;
    s.params.density = 1.0f;
    s.points = {{1.5f, 1.0f, 1.0f}, {2.5f, 1.0f, 1.0f}};
    Groom g;
    const std::string m = message_of([&] { apply_stroke(g, s, 0, layer, 0, surface, {}); });
    CHECK_THAT(m, Contains("over the budget"));
    CHECK(g.size() == 0);
}

TEST_CASE("Infinite and absurd depths saturate the count instead of wrapping", "[hardening][groom]") {
    Image depth(4, 2, 1, 0.0f);
    depth.at(2, 0) = std::numeric_limits<float>::max();
    depth.at(2, 1) = std::numeric_limits<float>::max();
    const Surface surface(depth);
    Groom g;
    const std::string m = message_of([&] { grow_fill(g, fill_layer(1000.0f), 0, surface, {}); });
    CHECK_THAT(m, Contains("more than 4503599627370496 hairs"));
    CHECK(g.size() == 0);
}

TEST_CASE("depth_plane_problem names non-finite and absurd values and where they are", "[hardening][depth]") {
    Image z(8, 4, 1, 0.0f);
    CHECK(depth_plane_problem(z, 8, 4).empty());
    z.at(3, 2) = 7999.0f;  // within 1000 x the larger side
    CHECK(depth_plane_problem(z, 8, 4).empty());
    z.at(3, 2) = 8001.0f;
    CHECK_THAT(depth_plane_problem(z, 8, 4), Contains("at pixel (3, 2)") && Contains("far beyond the 8000 px"));
    z.at(3, 2) = std::nanf("");
    CHECK_THAT(depth_plane_problem(z, 8, 4), Contains("not a finite number at pixel (3, 2)"));
    z.at(3, 2) = -std::numeric_limits<float>::infinity();
    CHECK_THAT(depth_plane_problem(z, 8, 4), Contains("not a finite number"));
}

TEST_CASE("Loading refuses absurd depth_edits with exit-3 errors naming the entry", "[hardening][pipeline]") {
    test::TempDir dir;
    write_png(dir.path("photo.png"), test::solid(4, 2, 0.5f, 0.4f, 0.3f));
    write_exr_plane(dir.path("edits.exr"), wrapping_depth(), "Z");
    Document doc;
    doc.base_dir = dir.dir();
    doc.photo = "photo.png";
    doc.depth_edits = "edits.exr";
    doc.layers.push_back(fill_layer(1.0f));
    try {
        load_scene(doc, dir.path("doc.json"));
        FAIL("loaded");
    } catch (const InputError& e) {
        CHECK(exit_code_for(e.kind()) == 3);
        CHECK_THAT(std::string(e.what()), Contains("depth_edits ('edits.exr')") && Contains("far beyond"));
    }
    Image nan_edits(4, 2, 1, 0.0f);
    nan_edits.at(1, 1) = std::nanf("");
    write_exr_plane(dir.path("edits.exr"), nan_edits, "Z");
    CHECK_THROWS_WITH(load_scene(doc, dir.path("doc.json")), Contains("not a finite number at pixel (1, 1)"));
}

// ------------------------------------------------------------------------------------------------
// The memory budget counts every control point a hair can take and every layer grown before.

TEST_CASE("The memory budget counts curly hairs at their control points, with the numbers", "[hardening][groom][budget]") {
    Image depth(200, 200, 1, 0.0f);
    const Surface surface(depth);
    Layer curly = fill_layer(4.0f);
    curly.defaults.curl = 3.0f;
    curly.defaults.curl_radius = 0.1f;
    Layer straight = fill_layer(4.0f);
    GroomOptions opt;
    // 160 000 hairs: straight they need 4 points (91 B) each, about 14.6 MB; curly up to 49 points
    // (811 B) each, about 130 MB grown plus its copy.
    opt.max_bytes = 60'000'000;
    Groom g;
    grow_fill(g, straight, 0, surface, {}, opt);
    CHECK(g.size() > 150000);
    Groom c;
    const std::string m = message_of([&] { grow_fill(c, curly, 0, surface, {}, opt); });
    CHECK_THAT(m, Contains("up to 49 control points each") && Contains("over the memory budget of 0.06 GB"));
    CHECK(c.size() == 0);
}

TEST_CASE("The memory budget counts the layers grown before", "[hardening][groom][budget]") {
    Image depth(200, 200, 1, 0.0f);
    const Surface surface(depth);
    Document doc;
    for (int i = 0; i < 8; ++i) doc.layers.push_back(fill_layer(1.0f));  // 40 000 hairs, ~3.6 MB each
    GroomOptions opt;
    // Four layers fit (14.4 MB, about 25 MB at the peak of the fourth's move); eight would hold
    // 29 MB and need about 54 MB while the eighth moves the arrays.
    opt.max_bytes = 45'000'000;
    const std::vector<LayerMaps> maps(doc.layers.size());
    const std::string m = message_of([&] { groom_layers(doc, surface, maps, opt); });
    CHECK_THAT(m, Contains("hairs grown before") && Contains("over the memory budget"));
    doc.layers.resize(4);
    const std::vector<LayerMaps> maps4(doc.layers.size());
    CHECK(groom_layers(doc, surface, maps4, opt).size() > 150000);
}

TEST_CASE("Memory reserved for the render counts against the budget", "[hardening][groom][budget]") {
    Image depth(100, 100, 1, 0.0f);
    const Surface surface(depth);
    GroomOptions opt;
    opt.max_bytes = 100'000'000;
    Groom g;
    grow_fill(g, fill_layer(1.0f), 0, surface, {}, opt);
    opt.reserved_bytes = 99'500'000;
    Groom h;
    CHECK_THROWS_WITH(grow_fill(h, fill_layer(1.0f), 0, surface, {}, opt), Contains("rendering included"));
}

// ------------------------------------------------------------------------------------------------
// Outputs: exclusive temporaries, published together, stale ones of dead processes removed.

#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "pelt/atomic_file.hpp"

TEST_CASE("Outputs of one command appear together or not at all", "[hardening][output]") {
    test::TempDir dir;
    const std::string a = dir.path("a.exr"), b = dir.path("b.png");
    {
        AtomicFile fa(a), fb(b);
        fa.write("new a");
        fb.write("new b");
        fa.finish();  // the first complete, then the command fails before publishing
    }
    CHECK_FALSE(std::filesystem::exists(a));
    CHECK_FALSE(std::filesystem::exists(b));
    CHECK(std::distance(std::filesystem::directory_iterator(dir.dir()), {}) == 0);  // no temporaries left
    {
        AtomicFile fa(a), fb(b);
        fa.write("new a");
        fb.write("new b");
        publish_together({&fa, &fb});
    }
    std::string s;
    std::getline(std::ifstream(a), s);
    CHECK(s == "new a");
    std::getline(std::ifstream(b), s);
    CHECK(s == "new b");
}

TEST_CASE("A temporary name planted as a link is never written through", "[hardening][output]") {
    test::TempDir dir;
    const std::string victim = dir.path("victim.txt");
    std::ofstream(victim) << "keep";
    // Every name the next AtomicFiles of this process could take, planted as links to the victim.
    for (int n = 0; n < 400; ++n)
        std::filesystem::create_symlink(victim, dir.path(".out.txt.pelt-tmp-" + std::to_string(::getpid()) + "-" + std::to_string(n)));
    {
        AtomicFile f(dir.path("out.txt"));
        f.write("data");
        f.commit();
    }
    std::string s;
    std::getline(std::ifstream(victim), s);
    CHECK(s == "keep");
    std::getline(std::ifstream(dir.path("out.txt")), s);
    CHECK(s == "data");
}

TEST_CASE("Temporaries of dead processes are removed, a live process's kept", "[hardening][output]") {
    test::TempDir dir;
    // PID 1 runs; a PID beyond pid_max never does.
    const std::string dead = dir.path(".x.exr.pelt-tmp-999999999-0"), save = dir.path(".p.pelt.save-999999999-2");
    const std::string live = dir.path(".x.exr.pelt-tmp-1-0"), other = dir.path("keep.pelt-tmp-999999999-0");
    for (const std::string& p : {dead, save, live, other}) std::ofstream(p) << "x";
    remove_stale_temporaries(dir.dir().string());
    CHECK_FALSE(std::filesystem::exists(dead));
    CHECK_FALSE(std::filesystem::exists(save));
    CHECK(std::filesystem::exists(live));
    CHECK(std::filesystem::exists(other));  // not a hidden temporary of ours
}

TEST_CASE("An EXR's bytes depend only on its pixels", "[hardening][output]") {
    test::TempDir dir;
    const Image img = test::solid(16, 8, 0.25f, 0.5f, 0.75f);
    write_exr_rgba(dir.path("a.exr"), img);
    ::sleep(1);  // a time stamp would differ now
    write_exr_rgba(dir.path("b.exr"), img);
    auto bytes = [](const std::string& p) {
        std::ifstream in(p, std::ios::binary);
        return std::string(std::istreambuf_iterator<char>(in), {});
    };
    CHECK(bytes(dir.path("a.exr")) == bytes(dir.path("b.exr")));
    CHECK(encode_exr({{"Y", &img, 0, SampleType::Half}}) == encode_exr({{"Y", &img, 0, SampleType::Half}}));
}
