// .pelt project files: OpenRaster structure, round trips, versions, hostile files, safe saving.
#include <catch2/catch.hpp>
#include <pugixml.hpp>

#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>

#include "pelt/document_json.hpp"
#include "pelt/error.hpp"
#include "pelt/image_io.hpp"
#include "pelt/pipeline.hpp"
#include "pelt/project.hpp"
#include "project_fixture.hpp"

using namespace pelt;
using namespace pelt::test;
namespace fs = std::filesystem;

namespace {

const ZipEntry* find_entry(const std::vector<ZipEntry>& es, const std::string& name) {
    for (const ZipEntry& e : es)
        if (e.name == name) return &e;
    return nullptr;
}

std::string entry_text(const std::vector<ZipEntry>& es, const std::string& name) {
    const ZipEntry* e = find_entry(es, name);
    REQUIRE(e);
    return std::string(e->data.begin(), e->data.end());
}

// The error load_project gives for `bytes`, or "" if it loads.
std::string load_error(const TempDir& dir, const Bytes& bytes, const ProjectLimits& limits = {}) {
    const std::string p = dir.path("crafted.pelt");
    write_bytes(p, bytes);
    try {
        load_project(p, limits);
    } catch (const InputError& e) {
        CHECK(e.file() == p);
        return e.reason();
    }
    return "";
}

std::vector<ZipEntry> replace(std::vector<ZipEntry> es, const std::string& name, const Bytes& data) {
    for (ZipEntry& e : es)
        if (e.name == name) e.data = data;
    return es;
}

std::vector<ZipEntry> without(std::vector<ZipEntry> es, const std::string& name) {
    es.erase(std::remove_if(es.begin(), es.end(), [&](const ZipEntry& e) { return e.name == name; }), es.end());
    return es;
}

}  // namespace

TEST_CASE("A project round-trips the document with its strokes and images") {
    TempDir dir;
    const Document doc = make_project_document(dir);
    const std::string p = dir.path("work.pelt");
    save_project(doc, p);
    const Document back = load_project(p);
    REQUIRE(back.archive);
    CHECK(back.archive->format_version == "2.0");
    CHECK(back.archive->width == 96);
    CHECK(back.archive->height == 64);
    REQUIRE(back.layers.size() == 2);
    // The image fields now name entries, so the layers are compared field by field.
    for (std::size_t i = 0; i < 2; ++i) {
        CHECK(back.layers[i].strokes == doc.layers[i].strokes);
        CHECK(back.layers[i].defaults == doc.layers[i].defaults);
        CHECK(back.layers[i].name == doc.layers[i].name);
        CHECK(back.layers[i].shading_model == doc.layers[i].shading_model);
    }
    CHECK(back.photo == "data/photo.png");
    CHECK(back.layers[0].matte == "data/layers/0/matte.png");
    CHECK(back.depth == doc.depth);
    CHECK(back.lights == doc.lights);

    // The same groom from the project as from the JSON document with its files.
    const Scene a = load_scene(Document(doc), "json");
    const Scene b = load_scene(p);
    CHECK(a.photo.same_size(b.photo));
    const Groom ga = grow_scene(a), gb = grow_scene(b);
    CHECK(ga.size() > 100);
    CHECK(ga == gb);

    // Saving what was loaded gives the same file, byte for byte.
    const std::string p2 = dir.path("again.pelt");
    save_project(back, p2);
    CHECK(read_bytes(p2) == read_bytes(p));
}

TEST_CASE("A project is a valid OpenRaster file") {
    TempDir dir;
    const Document doc = make_project_document(dir, 600, 300);
    const std::string p = dir.path("work.pelt");
    save_project(doc, p);
    const Bytes zip = read_bytes(p);
    // The OpenRaster magic: the first local header names "mimetype" (stored, no extra field), so
    // its content starts at byte 38.
    REQUIRE(zip.size() > 60);
    CHECK(std::string(zip.begin() + 30, zip.begin() + 38) == "mimetype");
    CHECK(std::string(zip.begin() + 38, zip.begin() + 54) == "image/openraster");
    const auto es = unzip(zip);
    REQUIRE(es.front().name == "mimetype");
    CHECK_FALSE(es.front().deflate);
    const std::string stack = entry_text(es, "stack.xml");
    // Topmost first: layer 1, then layer 0, then the photo at the bottom.
    const auto l1 = stack.find("src=\"layers/fur-1.png\""), l0 = stack.find("src=\"layers/fur-0.png\""),
               ph = stack.find("pelt:role=\"photo\"");
    CHECK(l1 < l0);
    CHECK(l0 < ph);
    CHECK(ph != std::string::npos);
    // Escaped as XML (written with pugixml): the name reads back as it was.
    CHECK(stack.find("name=\"Tufts &amp; &lt;things") != std::string::npos);
    {
        pugi::xml_document x;
        REQUIRE(x.load_string(stack.c_str()));
        CHECK(std::string(x.child("image").child("stack").first_child().attribute("name").value()) == "Tufts & <things>");
        CHECK(std::string(x.child("image").attribute("pelt:version").value()).size() >= 3);
    }
    CHECK(stack.find("w=\"600\" h=\"300\"") != std::string::npos);
    for (const char* name : {"mergedimage.png", "layers/fur-0.png", "layers/fur-1.png", "Thumbnails/thumbnail.png"}) {
        const ZipEntry* e = find_entry(es, name);
        REQUIRE(e);
        write_bytes(dir.path("x.png"), e->data);
        const ImageInfo info = read_info(dir.path("x.png"));
        if (std::string(name) == "Thumbnails/thumbnail.png") {
            CHECK(info.width == 256);
            CHECK(info.height == 128);
        } else {
            CHECK(info.width == 600);
            CHECK(info.height == 300);
        }
    }
    CHECK(validate_project(p).empty());
}

TEST_CASE("The photo's bytes are kept unchanged and mattes become 16-bit grey") {
    TempDir dir;
    Document doc = make_project_document(dir);
    // A photo that is not a PNG: its original bytes go in, and a PNG picture of it for the stack.
    const Image photo = read_image(dir.path("photo.png"));
    write_exr_rgba(dir.path("photo.exr"), photo);
    doc.photo = "photo.exr";
    const std::string p = dir.path("work.pelt");
    save_project(doc, p);
    const auto es = unzip(read_bytes(p));
    const ZipEntry* e = find_entry(es, "data/photo.exr");
    REQUIRE(e);
    CHECK(e->data == read_bytes(dir.path("photo.exr")));
    CHECK(find_entry(es, "layers/photo.png"));
    const ZipEntry* m = find_entry(es, "data/layers/0/matte.png");
    REQUIRE(m);
    write_bytes(dir.path("m.png"), m->data);
    CHECK(read_info(dir.path("m.png")).pixel_type == "uint16");
    const Image original = read_matte(dir.path("matte.png"), 96, 64), stored = read_matte(dir.path("m.png"), 96, 64);
    for (std::size_t i = 0; i < original.pixel_count(); ++i) REQUIRE(stored.data()[i] == original.data()[i]);
}

TEST_CASE("Unknown entries and fields survive a re-save") {
    TempDir dir;
    Document doc = make_project_document(dir);
    doc.extra["x_studio"] = {{"shot", 12}};
    doc.layers[1].strokes[0].extra["x_brush"] = "round";
    const std::string p = dir.path("work.pelt");
    save_project(doc, p);
    // Another program adds an entry and an attribute in Pelt's namespace (say, a newer Pelt).
    auto es = unzip(read_bytes(p));
    es.push_back({"otherapp/notes.txt", text_bytes("keep me"), true});
    std::string stack = entry_text(es, "stack.xml");
    stack.replace(stack.find("pelt:version"), 12, "pelt:colour-profile=\"acescg\" pelt:version");
    es = replace(es, "stack.xml", text_bytes(stack));
    write_bytes(p, make_zip(es));
    const Document loaded = load_project(p);
    save_project(loaded, dir.path("resaved.pelt"));
    const auto re = unzip(read_bytes(dir.path("resaved.pelt")));
    REQUIRE(find_entry(re, "otherapp/notes.txt"));
    CHECK(entry_text(re, "otherapp/notes.txt") == "keep me");
    CHECK(entry_text(re, "stack.xml").find("pelt:colour-profile=\"acescg\"") != std::string::npos);
    const Document again = load_project(dir.path("resaved.pelt"));
    CHECK(again.extra["x_studio"]["shot"] == 12);
    CHECK(again.layers[1].strokes[0].extra["x_brush"] == "round");
}

TEST_CASE("A project of a newer major version is refused with the version it needs") {
    TempDir dir;
    const std::string p = dir.path("work.pelt");
    save_project(make_project_document(dir), p);
    auto es = unzip(read_bytes(p));
    std::string stack = entry_text(es, "stack.xml");
    stack.replace(stack.find("pelt:version=\"2.0\""), 18, "pelt:version=\"3.1\"");
    const std::string why = load_error(dir, make_zip(replace(es, "stack.xml", text_bytes(stack))));
    CHECK_THAT(why, Catch::Contains("project format 3.1") && Catch::Contains("reads format 2.x") &&
                        Catch::Contains("reads format 3.x"));
    // A newer minor version loads.
    stack = entry_text(es, "stack.xml");
    stack.replace(stack.find("pelt:version=\"2.0\""), 18, "pelt:version=\"2.7\"");
    CHECK(load_error(dir, make_zip(replace(es, "stack.xml", text_bytes(stack)))) == "");
}

TEST_CASE("A format 1 project is migrated to the current format") {
    TempDir dir;
    const Document doc = make_project_document(dir);
    const std::string p = dir.path("work.pelt");
    save_project(doc, p);
    const auto es = unzip(read_bytes(p));
    // Format 1: the document at data/pelt.json with its strokes inline, no document attribute.
    Document inline_doc = load_project(p);
    nlohmann::json j = to_json(inline_doc);
    std::vector<ZipEntry> v1;
    for (const ZipEntry& e : es) {
        if (e.name == "data/document.json" || e.name.find("strokes.json") != std::string::npos) continue;
        if (e.name == "stack.xml") {
            std::string s(e.data.begin(), e.data.end());
            s.replace(s.find("pelt:version=\"2.0\" pelt:document=\"data/document.json\""), 53, "pelt:version=\"1.0\"");
            v1.push_back({e.name, text_bytes(s), true});
            continue;
        }
        v1.push_back(e);
    }
    v1.push_back({"data/pelt.json", text_bytes(j.dump()), true});
    write_bytes(dir.path("v1.pelt"), make_zip(v1));
    const Document m = load_project(dir.path("v1.pelt"));
    CHECK(m.archive->migrated_from_major == 1);
    CHECK(m.archive->format_version == "2.0");
    CHECK(m.layers[1].strokes == doc.layers[1].strokes);
    CHECK(to_json(m) == to_json(inline_doc));
    // Saved again, it is a format 2 file without the old entry.
    save_project(m, dir.path("v2.pelt"));
    const auto re = unzip(read_bytes(dir.path("v2.pelt")));
    CHECK_FALSE(find_entry(re, "data/pelt.json"));
    CHECK(find_entry(re, "data/layers/1/strokes.json"));

    // The step itself, on raw parts.
    RawProject raw;
    raw.version = "1.3";
    raw.document = j;
    raw.entries["data/pelt.json"] = text_bytes(j.dump());
    migrate_project(raw, "raw");
    CHECK(raw.version == "2.0");
    CHECK(raw.document["layers"][1]["strokes"] == "data/layers/1/strokes.json");
    CHECK(raw.entries.count("data/layers/1/strokes.json") == 1);
    CHECK(raw.entries.count("data/pelt.json") == 0);
}

TEST_CASE("Hostile and broken project files give an error naming the entry") {
    TempDir dir;
    const std::string good = dir.path("good.pelt");
    save_project(make_project_document(dir), good);
    const Bytes zip = read_bytes(good);
    const auto es = unzip(zip);
    REQUIRE(load_error(dir, make_zip(es)) == "");

    SECTION("truncated") {
        CHECK_THAT(load_error(dir, Bytes(zip.begin(), zip.begin() + long(zip.size() / 2))),
                   Catch::Contains("truncated"));
        CHECK_THAT(load_error(dir, Bytes(zip.begin(), zip.end() - 10)), Catch::Contains("zip"));
    }
    SECTION("not a zip") { CHECK_THAT(load_error(dir, text_bytes("{\"format\": \"pelt-document\"}")), Catch::Contains("not a zip")); }
    SECTION("wrong mimetype") {
        CHECK_THAT(load_error(dir, make_zip(replace(es, "mimetype", text_bytes("image/png")))),
                   Catch::Contains("mimetype: holds 'image/png'"));
    }
    SECTION("mimetype not first") {
        auto v = es;
        std::swap(v[0], v[1]);
        CHECK_THAT(load_error(dir, make_zip(v)), Catch::Contains("mimetype: must be the first entry"));
    }
    SECTION("mimetype compressed") {
        auto v = es;
        v[0].deflate = true;
        CHECK_THAT(load_error(dir, make_zip(v)), Catch::Contains("mimetype: must be stored uncompressed"));
    }
    SECTION("missing entries") {
        CHECK_THAT(load_error(dir, make_zip(without(es, "stack.xml"))), Catch::Contains("stack.xml: is missing"));
        CHECK_THAT(load_error(dir, make_zip(without(es, "data/document.json"))), Catch::Contains("data/document.json: is missing"));
        CHECK_THAT(load_error(dir, make_zip(without(es, "data/photo.png"))),
                   Catch::Contains("'data/photo.png', which is not in the project"));
        CHECK_THAT(load_error(dir, make_zip(without(es, "data/layers/1/strokes.json"))),
                   Catch::Contains("layers[1].strokes names 'data/layers/1/strokes.json', which is not in the project"));
        CHECK_THAT(load_error(dir, make_zip(without(es, "layers/fur-0.png"))), Catch::Contains("'layers/fur-0.png'"));
    }
    SECTION("invalid XML and JSON") {
        CHECK_THAT(load_error(dir, make_zip(replace(es, "stack.xml", text_bytes("<image w=\"3\"><stack>")))),
                   Catch::Contains("stack.xml: is not valid XML"));
        CHECK_THAT(load_error(dir, make_zip(replace(es, "data/document.json", text_bytes("{\"format\": ")))),
                   Catch::Contains("data/document.json") && Catch::Contains("not valid JSON"));
        const std::string bad_stroke = "[{\"tool\": \"grow\", \"radius\": -3, \"points\": [[1, 2, 1]]}]";
        CHECK_THAT(load_error(dir, make_zip(replace(es, "data/layers/1/strokes.json", text_bytes(bad_stroke)))),
                   Catch::Contains("data/layers/1/strokes.json: [0].radius"));
        // An XML entity bomb is read without expanding anything (pugixml expands no DTD entities).
        const std::string laughs =
            "<?xml version=\"1.0\"?><!DOCTYPE image [<!ENTITY a \"aaaaaaaaaa\"><!ENTITY b \"&a;&a;&a;&a;&a;&a;&a;&a;\">]>"
            "<image w=\"96\" h=\"64\" xmlns:pelt=\"urn:x-pelt:project\" pelt:version=\"2.0\" pelt:x=\"&b;\"><stack/></image>";
        CHECK(load_error(dir, make_zip(replace(es, "stack.xml", text_bytes(laughs)))) == "");
    }
    SECTION("entry names that leave the project (zip slip)") {
        auto v = es;
        v.push_back({"../../outside.txt", text_bytes("x"), false});
        CHECK_THAT(load_error(dir, make_zip(v)), Catch::Contains("entry '../../outside.txt': has '..'"));
        v.back().name = "/etc/passwd";
        CHECK_THAT(load_error(dir, make_zip(v)), Catch::Contains("absolute path"));
        v.back().name = "data\\..\\x";
        CHECK_THAT(load_error(dir, make_zip(v)), Catch::Contains("backslash"));
        v.back().name = "C:/x";
        CHECK_THAT(load_error(dir, make_zip(v)), Catch::Contains("drive letter"));
        CHECK_FALSE(fs::exists(dir.dir().parent_path().parent_path() / "outside.txt"));
    }
    SECTION("duplicate entries") {
        auto v = es;
        v.push_back({"stack.xmX", find_entry(es, "stack.xml")->data, true});
        Bytes b = make_zip(v);
        patch_bytes(b, "stack.xmX", "stack.xml");
        CHECK_THAT(load_error(dir, b), Catch::Contains("entry 'stack.xml': appears twice"));
    }
    SECTION("decompression bomb and huge declared sizes") {
        auto v = es;
        v.push_back({"otherapp/zeros.bin", Bytes(8u << 20, 0), true});  // 8 MiB of zeros deflate to a few KiB
        const Bytes b = make_zip(v);
        CHECK(b.size() < zip.size() + (100u << 10));
        ProjectLimits small;
        small.max_total_bytes = 4u << 20;
        CHECK_THAT(load_error(dir, b, small), Catch::Contains("decompression bomb"));
        small = {};
        small.max_entry_bytes = 1u << 20;
        CHECK_THAT(load_error(dir, b, small), Catch::Contains("entry 'otherapp/zeros.bin': declares 8.0 MiB"));
        small = {};
        small.max_entries = 5;
        CHECK_THAT(load_error(dir, b, small), Catch::Contains("entries, more than the limit of 5"));
    }
    SECTION("an entry whose data does not match its declared size or CRC") {
        auto v = es;
        v.push_back({"otherapp/data.bin", text_bytes("0123456789abcdef0123456789abcdef"), false});
        Bytes b = make_zip(v);
        patch_bytes(b, "0123456789abcdef0123456789abcdef", "0123456789abcdef0123456789abcdeX");
        CHECK_THAT(load_error(dir, b), Catch::Contains("entry 'otherapp/data.bin': is damaged"));
    }
    SECTION("a huge image declared in stack.xml") {
        std::string stack = entry_text(es, "stack.xml");
        stack.replace(stack.find("w=\"96\" h=\"64\""), 13, "w=\"900000\" h=\"900000\"");
        CHECK_THAT(load_error(dir, make_zip(replace(es, "stack.xml", text_bytes(stack)))),
                   Catch::Contains("stack.xml: the image is 900000 x 900000, more than the limit"));
    }
    SECTION("an OpenRaster file from another program") {
        const std::string other = "<?xml version=\"1.0\"?><image w=\"96\" h=\"64\"><stack><layer src=\"mergedimage.png\"/></stack></image>";
        CHECK_THAT(load_error(dir, make_zip(replace(es, "stack.xml", text_bytes(other)))),
                   Catch::Contains("without Pelt's namespace"));
    }
}

TEST_CASE("validate_project reports images of the wrong size") {
    TempDir dir;
    const std::string p = dir.path("work.pelt");
    save_project(make_project_document(dir), p);
    auto es = unzip(read_bytes(p));
    write_png(dir.path("small.png"), Image(40, 30, 1, 0.5f));
    const Bytes small = read_bytes(dir.path("small.png"));
    write_bytes(p, make_zip(replace(replace(es, "data/layers/0/matte.png", small), "layers/fur-1.png", small)));
    const std::vector<std::string> problems = validate_project(p);
    REQUIRE(problems.size() == 2);
    CHECK_THAT(problems[0] + problems[1], Catch::Contains("layers/fur-1.png: is 40 x 30, the project is 96 x 64"));
    CHECK_THAT(problems[0] + problems[1], Catch::Contains("data/layers/0/matte.png"));
    // The renderer refuses the matte too, naming the entry.
    try {
        load_scene(p);
        FAIL("a matte of the wrong size was accepted");
    } catch (const InputError& e) {
        CHECK_THAT(e.reason(), Catch::Contains("data/layers/0/matte.png (layers[0].matte)"));
    }
}

TEST_CASE("A save that fails midway leaves the previous file intact") {
    TempDir dir;
    Document doc = make_project_document(dir, 400, 300);
    const std::string p = dir.path("work.pelt");
    save_project(doc, p);
    const Bytes before = read_bytes(p);
    doc.layers[1].strokes.pop_back();

    SECTION("a write error while writing") {
        SaveHooks hooks;
        hooks.after_bytes = [](std::uint64_t) { throw ProcessingError("injected: No space left on device"); };
        ProjectSaveOptions o;
        o.hooks = &hooks;
        CHECK_THROWS_WITH(save_project(doc, p, o), Catch::Contains("injected"));
    }
    SECTION("the new file does not verify") {
        SaveHooks hooks;
        hooks.before_verify = [](const std::string& path) {
            Bytes b = read_bytes(path);
            b.resize(b.size() / 3);
            write_bytes(path, b);
        };
        ProjectSaveOptions o;
        o.hooks = &hooks;
        CHECK_THROWS_WITH(save_project(doc, p, o), Catch::Contains("did not verify") && Catch::Contains("previous version was put back"));
    }
    CHECK(read_bytes(p) == before);
    CHECK(load_project(p).layers[1].strokes.size() == 2);
    // No temporary or backup file is left beside it.
    for (const auto& e : fs::directory_iterator(dir.dir())) {
        const std::string n = e.path().filename().string();
        CHECK_FALSE(n.find(".save-") != std::string::npos);
        CHECK_FALSE(n == "work.pelt.bak");
    }
    // A good save afterwards replaces it and leaves no backup.
    save_project(doc, p);
    CHECK(load_project(p).layers[1].strokes.size() == 1);
    CHECK_FALSE(fs::exists(backup_path_for(p)));
}

TEST_CASE("A save killed mid-write or out of disk space leaves the previous file intact") {
    TempDir dir;
    const Document doc = make_project_document(dir, 700, 700);
    const std::string p = dir.path("work.pelt");
    save_project(doc, p);
    const Bytes before = read_bytes(p);
    REQUIRE(before.size() > (1u << 20));  // more than one write chunk
    const std::string helper = PELT_SAVE_HELPER;

    SECTION("killed") {
        const int rc = std::system((helper + " kill '" + p + "'").c_str());
        REQUIRE(WIFSIGNALED(rc) | (WIFEXITED(rc) && WEXITSTATUS(rc) == 128 + 9));
        CHECK(read_bytes(p) == before);
        CHECK(load_project(p).layers[1].strokes.size() == 2);
        std::size_t temps = 0;
        for (const auto& e : fs::directory_iterator(dir.dir())) temps += e.path().filename().string().find(".save-") != std::string::npos;
        CHECK(temps == 1);  // the dead save's partial file
        // The next save cleans it up.
        save_project(load_project(p), p);
        temps = 0;
        for (const auto& e : fs::directory_iterator(dir.dir())) temps += e.path().filename().string().find(".save-") != std::string::npos;
        CHECK(temps == 0);
    }
    SECTION("disk full (file size limit)") {
        const int rc = std::system((helper + " full '" + p + "'").c_str());
        REQUIRE(WIFEXITED(rc));
        CHECK(WEXITSTATUS(rc) == 0);  // the helper saw the save fail with a clear message
        CHECK(read_bytes(p) == before);
        CHECK(load_project(p).layers[1].strokes.size() == 2);
    }
}

TEST_CASE("The depth cache is used only while it matches the depth settings and photo") {
    TempDir dir;
    const Document doc = make_project_document(dir);
    const Scene s = load_scene(Document(doc), "json");
    const std::string p = dir.path("work.pelt");
    const LightRig rig = scene_lights(s);
    save_scene_project(s, grow_scene(s, {}, &rig), rig, p, true, 1);
    const Scene cached = load_scene(p);
    CHECK(cached.depth_from_cache);
    for (std::size_t i = 0; i < s.depth.depth.pixel_count(); ++i) REQUIRE(cached.depth.depth.data()[i] == s.depth.depth.data()[i]);
    // Changed depth settings: the cache is stale and the depth is estimated again.
    Document changed = load_project(p);
    changed.depth.multiplier *= 2;
    save_project(changed, p);
    const Scene fresh = load_scene(p);
    CHECK_FALSE(fresh.depth_from_cache);
    CHECK(fresh.depth.depth.pixel_count() == s.depth.depth.pixel_count());
}

TEST_CASE("Depth edits are added to the estimate whatever the depth settings and kept in a project") {
    TempDir dir;
    Document doc = make_project_document(dir);
    Image edits(96, 64, 1, 0.0f);
    for (int y = 20; y < 30; ++y)
        for (int x = 30; x < 40; ++x) edits.at(x, y) = 20.0f;
    write_exr_plane(dir.path("edits.exr"), edits, "Z");
    doc.depth_edits = "edits.exr";
    Document plain = doc;
    plain.depth_edits.clear();
    for (float multiplier : {0.35f, 0.8f}) {
        doc.depth.multiplier = plain.depth.multiplier = multiplier;
        const Scene a = load_scene(Document(doc), "edited"), b = load_scene(Document(plain), "plain");
        CHECK(a.depth.depth.at(35, 25) - b.depth.depth.at(35, 25) == Approx(20.0f));
        CHECK(a.depth.depth.at(5, 5) == b.depth.depth.at(5, 5));
    }
    const std::string p = dir.path("edited.pelt");
    save_project(doc, p);
    const Document back = load_project(p);
    CHECK(back.depth_edits == "data/depth/edits.exr");
    const Scene c = load_scene(p), a = load_scene(Document(doc), "edited");
    CHECK(c.depth.depth.at(35, 25) == a.depth.depth.at(35, 25));
    // Edits of the wrong size are refused with a message naming the field.
    write_exr_plane(dir.path("small.exr"), Image(10, 10, 1, 1.0f), "Z");
    doc.depth_edits = "small.exr";
    CHECK_THROWS_WITH(load_scene(Document(doc), "edited"), Catch::Contains("depth_edits: is 10 x 10"));
}
