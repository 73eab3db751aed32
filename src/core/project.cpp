// .pelt project files: OpenRaster zips with Pelt's document inside (pelt/project.hpp,
// docs/file-format.md). Reading never trusts the file: names, sizes and counts are checked before
// anything is decompressed. Writing goes through a temporary file, a backup and a verification.
#include "pelt/project.hpp"

#include <fcntl.h>
#include <signal.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zip.h>

#include <pugixml.hpp>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <set>
#include <sstream>

#include "pelt/atomic_file.hpp"
#include "pelt/depth.hpp"
#include "pelt/error.hpp"
#include "pelt/image_io.hpp"
#include "pelt/scene_fit.hpp"
#include "random.hpp"

namespace fs = std::filesystem;

namespace pelt {

using Bytes = std::vector<unsigned char>;

namespace {

constexpr const char* kMimetypeEntry = "mimetype";
constexpr const char* kStackEntry = "stack.xml";
constexpr const char* kMergedEntry = "mergedimage.png";
constexpr const char* kThumbnailEntry = "Thumbnails/thumbnail.png";
constexpr const char* kDocumentEntry = "data/document.json";
constexpr const char* kDocumentEntryV1 = "data/pelt.json";
constexpr const char* kDepthEntry = "data/cache/depth.exr";
constexpr const char* kFitEntry = "data/cache/fit.bin";  // pelt/scene_fit.hpp
constexpr const char* kBackgroundEntry = "data/lights/background.png";
constexpr const char* kDepthEditsEntry = "data/depth/edits.exr";
constexpr const char* kPhotoPicture = "layers/photo.png";
constexpr std::uint64_t kMaxStackXml = 16u << 20;
constexpr int kThumbnailSize = 256;

[[noreturn]] void fail(const std::string& file, const std::string& entry, const std::string& why) {
    throw InputError(file, entry.empty() ? why : entry + ": " + why);
}

std::string lower(std::string s) {
    for (char& c : s) c = char(std::tolower(static_cast<unsigned char>(c)));
    return s;
}

std::string mib(std::uint64_t bytes) {
    char b[64];
    std::snprintf(b, sizeof b, "%.1f MiB", double(bytes) / double(1 << 20));
    return b;
}

std::string layer_dir(std::size_t i) { return "data/layers/" + std::to_string(i) + "/"; }
std::string strokes_entry(std::size_t i) { return layer_dir(i) + "strokes.json"; }
std::string fur_picture_entry(std::size_t i) { return "layers/fur-" + std::to_string(i) + ".png"; }

bool all_digits(std::string_view s) {
    return !s.empty() && s.size() < 7 && std::all_of(s.begin(), s.end(), [](char c) { return c >= '0' && c <= '9'; });
}

// Entry names this version of the format writes itself; everything else is kept as found.
bool is_known_entry(const std::string& n) {
    if (n == kMimetypeEntry || n == kStackEntry || n == kMergedEntry || n == kThumbnailEntry || n == kDocumentEntry ||
        n == kDocumentEntryV1 || n == kDepthEntry || n == kFitEntry || n == kBackgroundEntry || n == kPhotoPicture || n == kDepthEditsEntry)
        return true;
    if (n.rfind("data/photo.", 0) == 0 && n.find('/', 5) == std::string::npos) return true;
    if (n.rfind("layers/fur-", 0) == 0 && n.size() > 15 && n.compare(n.size() - 4, 4, ".png") == 0)
        return all_digits(std::string_view(n).substr(11, n.size() - 15));
    if (n.rfind("data/layers/", 0) == 0) {
        const std::size_t slash = n.find('/', 12);
        if (slash == std::string::npos || !all_digits(std::string_view(n).substr(12, slash - 12))) return false;
        const std::string leaf = n.substr(slash + 1);
        return leaf == "strokes.json" || leaf == "matte.png" || leaf == "holdout.png" || leaf == "length.png" || leaf == "density.png";
    }
    return false;
}

// A zip entry name is refused unless it is a plain relative path inside the archive: no "..",
// no absolute path, no drive letter, no backslash, no control characters (zip slip and friends).
std::string entry_name_problem(const std::string& n) {
    if (n.empty()) return "has an empty name";
    if (n.size() > 1024) return "has a name longer than 1024 bytes";
    if (n.front() == '/') return "has an absolute path (refused: it would point outside the project)";
    if (n.find('\\') != std::string::npos) return "has a backslash in its name (refused: not a portable path)";
    if (n.find(':') != std::string::npos) return "has a ':' in its name (refused: a drive letter or stream)";
    for (unsigned char c : n)
        if (c < 0x20 || c == 0x7f) return "has a control character in its name";
    std::size_t start = 0;
    while (start <= n.size()) {
        std::size_t end = n.find('/', start);
        if (end == std::string::npos) end = n.size();
        const std::string_view part(n.data() + start, end - start);
        if (part == "..") return "has '..' in its path (refused: it would point outside the project)";
        if (part == ".") return "has '.' as a path component";
        if (part.empty() && end != n.size()) return "has an empty path component ('//')";
        start = end + 1;
    }
    return {};
}

std::string zip_message(zip_error_t* e) { return zip_error_strerror(e); }

// ---------------------------------------------------------------------------------------------
// Reading the zip

struct ZipReader {
    zip_t* za = nullptr;
    ~ZipReader() {
        if (za) zip_discard(za);
    }
};

// Opens the archive from `src` (owned from here on) and reads every entry into memory, checking
// names, sizes, methods and CRCs. The first entry's name is returned in `first`.
std::map<std::string, Bytes> read_zip(zip_source_t* src, const std::string& file, const ProjectLimits& L,
                                      std::string& first, zip_uint16_t& first_method) {
    zip_error_t err;
    zip_error_init(&err);
    ZipReader r;
    zip_source_keep(src);
    r.za = zip_open_from_source(src, ZIP_RDONLY | ZIP_CHECKCONS, &err);
    if (!r.za && zip_error_code_zip(&err) == ZIP_ER_EXISTS) {
        // Two entries share a name: open leniently, so that the message can name it.
        zip_error_fini(&err);
        zip_error_init(&err);
        r.za = zip_open_from_source(src, ZIP_RDONLY, &err);
    }
    zip_source_free(src);  // drops the reference zip_source_keep added
    if (!r.za) {
        zip_source_free(src);  // a failed open leaves the source with the caller (found by the fuzzer)
        const int code = zip_error_code_zip(&err);
        std::string why;
        if (code == ZIP_ER_NOZIP)
            why = "is not a zip archive (a .pelt file is a zip; this one is not a project, or it is truncated)";
        else if (code == ZIP_ER_INCONS)
            why = "the zip archive is damaged or truncated (its directory does not match its contents)";
        else
            why = "cannot be opened as a zip archive: " + zip_message(&err);
        zip_error_fini(&err);
        fail(file, "", why);
    }
    zip_error_fini(&err);

    const zip_int64_t n = zip_get_num_entries(r.za, 0);
    if (n <= 0) fail(file, "", "the zip archive has no entries (a project has at least mimetype and stack.xml)");
    if (std::uint64_t(n) > L.max_entries)
        fail(file, "", "the zip archive has " + std::to_string(n) + " entries, more than the limit of " +
                           std::to_string(L.max_entries));
    struct Item {
        zip_uint64_t index;
        std::string name;
        zip_uint64_t size;
    };
    std::vector<Item> items;
    std::set<std::string> names;
    std::uint64_t total = 0;
    for (zip_int64_t i = 0; i < n; ++i) {
        zip_stat_t st;
        zip_stat_init(&st);
        if (zip_stat_index(r.za, zip_uint64_t(i), 0, &st) != 0 || !(st.valid & ZIP_STAT_NAME))
            fail(file, "entry #" + std::to_string(i), "cannot be read from the zip directory");
        const std::string name = st.name;
        const std::string shown = "entry '" + name + "'";
        if (const std::string p = entry_name_problem(name); !p.empty()) fail(file, shown, p);
        if (!names.insert(name).second) fail(file, shown, "appears twice in the zip archive (duplicate entries are refused)");
        if (i == 0) {
            first = name;
            first_method = (st.valid & ZIP_STAT_COMP_METHOD) ? st.comp_method : ZIP_CM_DEFLATE;
        }
        if (name.back() == '/') continue;  // a folder entry
        if ((st.valid & ZIP_STAT_ENCRYPTION_METHOD) && st.encryption_method != ZIP_EM_NONE)
            fail(file, shown, "is encrypted (projects are never encrypted)");
        if ((st.valid & ZIP_STAT_COMP_METHOD) && st.comp_method != ZIP_CM_STORE && st.comp_method != ZIP_CM_DEFLATE)
            fail(file, shown, "uses compression method " + std::to_string(st.comp_method) + " (only stored and deflate are read)");
        if (!(st.valid & ZIP_STAT_SIZE)) fail(file, shown, "has no size in the zip directory");
        if (st.size > L.max_entry_bytes)
            fail(file, shown, "declares " + mib(st.size) + " uncompressed, over the limit of " + mib(L.max_entry_bytes));
        total += st.size;
        if (total > L.max_total_bytes)
            fail(file, shown, "the entries up to this one declare " + mib(total) + " uncompressed, over the limit of " +
                                  mib(L.max_total_bytes) + " (refused as a possible decompression bomb)");
        items.push_back({zip_uint64_t(i), name, st.size});
    }

    std::map<std::string, Bytes> out;
    for (const Item& it : items) {
        const std::string shown = "entry '" + it.name + "'";
        zip_file_t* zf = zip_fopen_index(r.za, it.index, 0);
        if (!zf) fail(file, shown, "cannot be opened: " + std::string(zip_strerror(r.za)));
        Bytes data(it.size);
        std::uint64_t got = 0;
        bool ok = true;
        std::string why;
        while (got < it.size) {
            const zip_int64_t k = zip_fread(zf, data.data() + got, it.size - got);
            if (k < 0) {
                ok = false;
                why = zip_file_strerror(zf);
                break;
            }
            if (k == 0) break;
            got += std::uint64_t(k);
        }
        unsigned char extra;
        if (ok && got == it.size) {
            const zip_int64_t k = zip_fread(zf, &extra, 1);  // also makes libzip check the CRC
            if (k < 0) {
                ok = false;
                why = zip_file_strerror(zf);
            } else if (k > 0) {
                ok = false;
                why = "holds more data than its declared size of " + std::to_string(it.size) + " bytes";
            }
        } else if (ok) {
            ok = false;
            why = "holds " + std::to_string(got) + " bytes, less than its declared size of " + std::to_string(it.size);
        }
        zip_fclose(zf);
        if (!ok) fail(file, shown, "is damaged: " + why);
        out.emplace(it.name, std::move(data));
    }
    return out;
}

Bytes read_file_bytes(const std::string& path, std::uintmax_t limit) {
    std::error_code ec;
    const fs::file_status st = fs::status(path, ec);
    if (ec && ec != std::errc::no_such_file_or_directory) throw InputError(path, "cannot be opened: " + ec.message());
    if (!fs::exists(st)) throw InputError(path, "file not found");
    if (!fs::is_regular_file(st)) throw InputError(path, "is not a regular file");
    const std::uintmax_t size = fs::file_size(path, ec);
    if (ec) throw InputError(path, "cannot read the file size: " + ec.message());
    if (size > limit) throw InputError(path, "is " + mib(size) + ", over the limit of " + mib(limit));
    std::ifstream in(path, std::ios::binary);
    if (!in) throw InputError(path, std::string("cannot be opened for reading: ") + std::strerror(errno));
    Bytes b(size);
    in.read(reinterpret_cast<char*>(b.data()), std::streamsize(size));
    if (std::uintmax_t(in.gcount()) != size) throw InputError(path, "read error");
    return b;
}

std::string extension_of_name(const std::string& name) {
    std::string e = lower(fs::path(name).extension().string());
    if (e == ".jpeg") e = ".jpg";
    if (e == ".tiff") e = ".tif";
    return e;
}

// The bytes of an image a document field names, and its extension: from the project's archive,
// an embedded data: URI, or a file (relative to base_dir).
Bytes image_bytes(const Document& doc, const std::string& ref, const std::string& field, std::string& ext,
                  const std::string& source, std::uintmax_t limit, bool* from_archive = nullptr) {
    if (from_archive) *from_archive = false;
    if (doc.archive) {
        if (const Bytes* b = doc.archive->find(ref)) {
            ext = extension_of_name(ref);
            if (from_archive) *from_archive = true;
            return *b;
        }
    }
    if (is_embedded_image(ref)) {
        try {
            return decode_embedded_image(ref, &ext);
        } catch (const UsageError& e) {
            throw InputError(source, field + ": " + e.what());
        }
    }
    ext = extension_of_name(ref);
    return read_file_bytes(doc.resolve(ref), limit);
}

// ---------------------------------------------------------------------------------------------
// stack.xml

bool parse_version(const std::string& v, int& major, int& minor) {
    const std::size_t dot = v.find('.');
    if (dot == std::string::npos) return false;
    const std::string a = v.substr(0, dot), b = v.substr(dot + 1);
    if (!all_digits(a) || !all_digits(b)) return false;
    major = std::stoi(a);
    minor = std::stoi(b);
    return true;
}

int parse_dimension(const pugi::xml_attribute& a, const std::string& file, const char* what) {
    const std::string v = a.value();
    // Up to 7 digits: the stated range 1 to 1000000 includes 1000000 itself.
    const bool digits = !v.empty() && v.size() <= 7 && std::all_of(v.begin(), v.end(), [](char c) { return c >= '0' && c <= '9'; });
    if (!a || !digits) fail(file, kStackEntry, std::string("<image> needs a positive integer '") + what + "' (got '" + v + "')");
    const int n = std::stoi(v);
    if (n <= 0 || n > 1'000'000) fail(file, kStackEntry, std::string("<image> ") + what + "=\"" + v + "\" is out of range (1 to 1000000)");
    return n;
}

struct StackInfo {
    int width = 0, height = 0;
    std::map<std::string, std::string> pelt;   // <image> attributes in Pelt's namespace
    std::vector<std::string> sources;          // every layer's src
};

StackInfo parse_stack(const Bytes& xml, const std::string& file, std::uint64_t max_pixels) {
    if (xml.size() > kMaxStackXml) fail(file, kStackEntry, "is " + mib(xml.size()) + ", over the limit of " + mib(kMaxStackXml));
    pugi::xml_document d;
    const pugi::xml_parse_result res = d.load_buffer(xml.data(), xml.size(), pugi::parse_default, pugi::encoding_utf8);
    if (!res) fail(file, kStackEntry, std::string("is not valid XML: ") + res.description() + " at byte " + std::to_string(res.offset));
    const pugi::xml_node image = d.child("image");
    if (!image) fail(file, kStackEntry, "has no <image> root element (not an OpenRaster stack)");
    StackInfo s;
    s.width = parse_dimension(image.attribute("w"), file, "w");
    s.height = parse_dimension(image.attribute("h"), file, "h");
    if (std::uint64_t(s.width) * std::uint64_t(s.height) > max_pixels)
        fail(file, kStackEntry, "the image is " + std::to_string(s.width) + " x " + std::to_string(s.height) +
                                    ", more than the limit of " + std::to_string(max_pixels) + " pixels");
    std::string prefix;
    for (const pugi::xml_attribute& a : image.attributes()) {
        const std::string n = a.name();
        if (n.rfind("xmlns:", 0) == 0 && std::string(a.value()) == kProjectNamespace) prefix = n.substr(6) + ":";
    }
    if (prefix.empty())
        fail(file, kStackEntry, std::string("is an OpenRaster stack without Pelt's namespace (") + kProjectNamespace +
                                    "): an image from another program, not a Pelt project");
    for (const pugi::xml_attribute& a : image.attributes()) {
        const std::string n = a.name();
        if (n.rfind(prefix, 0) == 0) s.pelt[n.substr(prefix.size())] = a.value();
    }
    const pugi::xml_node stack = image.child("stack");
    if (!stack) fail(file, kStackEntry, "has no <stack> element");
    // Layers may sit in nested stacks (other programs write groups); walk them all, iteratively.
    std::vector<pugi::xml_node> todo{stack};
    std::size_t visited = 0;
    while (!todo.empty()) {
        const pugi::xml_node n = todo.back();
        todo.pop_back();
        for (const pugi::xml_node& c : n.children()) {
            if (++visited > 100'000) fail(file, kStackEntry, "has more than 100000 elements");
            const std::string tag = c.name();
            if (tag == "stack") todo.push_back(c);
            else if (tag == "layer") {
                const std::string src = c.attribute("src").value();
                if (src.empty()) fail(file, kStackEntry, "a <layer> ('" + std::string(c.attribute("name").value()) + "') has no src");
                s.sources.push_back(src);
            }
        }
    }
    return s;
}

// ---------------------------------------------------------------------------------------------
// Reading a project

// Migration steps, one per major version: steps[k] turns version k+1 into k+2.
// 1.x (Pelt's first development builds): the document at data/pelt.json with its strokes inline.
// 2.0: the document at data/document.json, each layer's strokes in their own entry.
void migrate_1_to_2(RawProject& raw, const std::string& source) {
    auto it = raw.entries.find(kDocumentEntryV1);
    if (it != raw.entries.end()) raw.entries.erase(it);
    if (raw.document.contains("layers") && raw.document["layers"].is_array()) {
        auto& layers = raw.document["layers"];
        for (std::size_t i = 0; i < layers.size(); ++i) {
            if (!layers[i].is_object() || !layers[i].contains("strokes")) continue;
            nlohmann::json& st = layers[i]["strokes"];
            if (!st.is_array()) continue;
            const std::string text = st.dump();
            raw.entries[strokes_entry(i)] = Bytes(text.begin(), text.end());
            st = strokes_entry(i);
        }
    }
    raw.image_attributes["document"] = kDocumentEntry;
    raw.version = "2.0";
    (void)source;
}

using Step = void (*)(RawProject&, const std::string&);
constexpr Step kSteps[] = {migrate_1_to_2};
static_assert(std::size(kSteps) == kProjectFormatMajor - 1, "one migration step per older major version");

DocumentLimits json_limits(const ProjectLimits& L) {
    DocumentLimits d = L.document;
    d.max_file_bytes = std::min<std::uintmax_t>(d.max_file_bytes, L.max_entry_bytes);
    return d;
}

// "layers[3].strokes[2].radius: ..." from the assembled document names the strokes entry.
[[noreturn]] void rethrow_document_error(const InputError& e, const std::string& file, const std::vector<std::string>& stroke_entries) {
    const std::string& r = e.reason();
    if (r.rfind("layers[", 0) == 0) {
        const std::size_t close = r.find(']');
        const std::string idx = r.substr(7, close == std::string::npos ? 0 : close - 7);
        const std::string tail = close == std::string::npos ? "" : r.substr(close + 1);
        if (all_digits(idx) && tail.rfind(".strokes", 0) == 0) {
            const std::size_t i = std::size_t(std::stoul(idx));
            if (i < stroke_entries.size() && !stroke_entries[i].empty()) {
                std::string rest = tail.substr(8);
                if (!rest.empty() && rest[0] == ':') rest = rest.substr(1);
                fail(file, stroke_entries[i], (rest.rfind(' ', 0) == 0 ? rest.substr(1) : rest));
            }
        }
    }
    fail(file, kDocumentEntry, r);
}

nlohmann::json parse_entry_json(const Bytes& b, const std::string& file, const std::string& entry, const DocumentLimits& dl,
                                JsonShape shape, PackedPoints* side) {
    try {
        return parse_json_text(std::string_view(reinterpret_cast<const char*>(b.data()), b.size()), file, dl, shape, side);
    } catch (const InputError& e) {
        fail(file, entry, e.reason());
    }
}

Document read_project(zip_source_t* src, const std::string& file, const ProjectLimits& L) {
    std::string first;
    zip_uint16_t first_method = ZIP_CM_STORE;
    std::map<std::string, Bytes> entries = read_zip(src, file, L, first, first_method);

    // OpenRaster: mimetype first, stored, exactly "image/openraster".
    auto mt = entries.find(kMimetypeEntry);
    if (mt == entries.end()) fail(file, "", "has no 'mimetype' entry: not an OpenRaster/.pelt file");
    if (first != kMimetypeEntry) fail(file, kMimetypeEntry, "must be the first entry of the zip (the first is '" + first + "')");
    if (first_method != ZIP_CM_STORE) fail(file, kMimetypeEntry, "must be stored uncompressed");
    const std::string mime(mt->second.begin(), mt->second.end());
    if (mime != kProjectMimetype)
        fail(file, kMimetypeEntry, "holds '" + mime.substr(0, 64) + "', expected '" + kProjectMimetype + "'");
    auto stack_it = entries.find(kStackEntry);
    if (stack_it == entries.end()) fail(file, kStackEntry, "is missing");
    StackInfo stack = parse_stack(stack_it->second, file, L.max_pixels);
    for (const std::string& s : stack.sources) {
        if (const std::string p = entry_name_problem(s); !p.empty()) fail(file, kStackEntry, "layer src '" + s + "' " + p);
        if (!entries.count(s)) fail(file, kStackEntry, "a layer names '" + s + "', which is not in the project");
    }
    if (!entries.count(kMergedEntry)) fail(file, kMergedEntry, "is missing (OpenRaster requires the merged image)");

    RawProject raw;
    raw.version = stack.pelt.count("version") ? stack.pelt["version"] : "";
    int major = 0, minor = 0;
    if (!parse_version(raw.version, major, minor) || major < 1)
        fail(file, kStackEntry, "the Pelt format version '" + raw.version + "' is not MAJOR.MINOR (e.g. 2.0)");
    if (major > kProjectFormatMajor)
        fail(file, "", "was written in project format " + raw.version + " by a newer Pelt; this Pelt reads format " +
                           std::to_string(kProjectFormatMajor) + ".x and older. Open it with a Pelt that reads format " +
                           std::to_string(major) + ".x");
    raw.image_attributes = stack.pelt;
    const std::string doc_entry = major == 1 ? kDocumentEntryV1 : (stack.pelt.count("document") ? stack.pelt["document"] : kDocumentEntry);
    auto de = entries.find(doc_entry);
    if (de == entries.end()) fail(file, doc_entry, "is missing (the Pelt document)");
    const DocumentLimits dl = json_limits(L);
    // Format 1 held its strokes inline, and its migration writes them out again as JSON text: its
    // points stay plain JSON (format 2 keeps them in stroke entries, packed as they are parsed).
    PackedPoints side;  // every entry's stroke points, moved into the document
    raw.document = parse_entry_json(de->second, file, doc_entry, dl, major == 1 ? JsonShape::Plain : JsonShape::Document, &side);
    raw.entries = std::move(entries);
    const int from_major = major;
    migrate_project(raw, file);

    // Assemble each layer's strokes from its entry.
    std::vector<std::string> stroke_entries;
    if (raw.document.is_object() && raw.document.contains("layers") && raw.document["layers"].is_array()) {
        auto& layers = raw.document["layers"];
        stroke_entries.resize(layers.size());
        for (std::size_t i = 0; i < layers.size(); ++i) {
            if (!layers[i].is_object() || !layers[i].contains("strokes") || !layers[i]["strokes"].is_string()) continue;
            const std::string name = layers[i]["strokes"].get<std::string>();
            auto se = raw.entries.find(name);
            if (se == raw.entries.end())
                fail(file, kDocumentEntry, "layers[" + std::to_string(i) + "].strokes names '" + name + "', which is not in the project");
            stroke_entries[i] = name;
            nlohmann::json arr = parse_entry_json(se->second, file, name, dl, JsonShape::Strokes, &side);
            if (!arr.is_array()) fail(file, name, "must hold a JSON array of strokes");
            layers[i]["strokes"] = std::move(arr);
        }
    }
    Document doc;
    try {
        doc = parse_document(std::move(raw.document), file, dl, &side);
    } catch (const InputError& e) {
        rethrow_document_error(e, file, stroke_entries);
    }

    // Every image the document names must be in the project.
    auto need = [&](const std::string& ref, const std::string& field) {
        if (ref.empty() || is_embedded_image(ref)) return;
        if (!raw.entries.count(ref)) fail(file, kDocumentEntry, field + " names '" + ref + "', which is not in the project");
    };
    need(doc.photo, "photo");
    for (std::size_t i = 0; i < doc.layers.size(); ++i) {
        const std::string lp = "layers[" + std::to_string(i) + "]";
        need(doc.layers[i].matte, lp + ".matte");
        need(doc.layers[i].holdout, lp + ".holdout");
        need(doc.layers[i].modulation.length, lp + ".modulation.length");
        need(doc.layers[i].modulation.density, lp + ".modulation.density");
    }
    need(doc.lights.background_matte, "lights.background_matte");
    need(doc.depth_edits, "depth_edits");

    auto archive = std::make_shared<ProjectArchive>();
    archive->entries = std::move(raw.entries);
    archive->format_version = raw.version;
    archive->migrated_from_major = from_major < kProjectFormatMajor ? from_major : 0;
    archive->width = stack.width;
    archive->height = stack.height;
    archive->stack_sources = stack.sources;
    for (const auto& [k, v] : raw.image_attributes) {
        if (k == "version" || k == "document" || k == "depth-cache" || k == "fit-cache") continue;
        if (k == "depth-key") archive->depth_key = v;
        else if (k == "fit-key") archive->fit_key = v;
        else archive->unknown_attributes[k] = v;
    }
    if (!archive->depth_key.empty() && !archive->find(kDepthEntry)) archive->depth_key.clear();
    if (!archive->fit_key.empty() && !archive->find(kFitEntry)) archive->fit_key.clear();
    doc.archive = std::move(archive);
    return doc;
}

}  // namespace

void migrate_project(RawProject& raw, const std::string& source_name) {
    int major = 0, minor = 0;
    if (!parse_version(raw.version, major, minor)) throw InputError(source_name, "bad project format version '" + raw.version + "'");
    while (major < kProjectFormatMajor) {
        if (major < 1) throw InputError(source_name, "project format " + raw.version + " is not known");
        kSteps[major - 1](raw, source_name);
        int m2 = 0, n2 = 0;
        parse_version(raw.version, m2, n2);
        if (m2 != major + 1) throw ProcessingError("migration from project format " + std::to_string(major) + " did not advance");
        major = m2;
    }
}

bool is_project_path(const std::string& path) { return lower(fs::path(path).extension().string()) == ".pelt"; }

std::string backup_path_for(const std::string& path) { return path + ".bak"; }

namespace {
// A zip source over the file at `path` after the checks every project file gets (it exists, is a
// regular non-empty file within the size limit).
zip_source_t* open_zip_file(const std::string& path, const ProjectLimits& limits) {
    std::error_code ec;
    const fs::file_status st = fs::status(path, ec);
    if (ec && ec != std::errc::no_such_file_or_directory) throw InputError(path, "cannot be opened: " + ec.message());
    if (ec || !fs::exists(st)) throw InputError(path, "file not found");
    if (fs::is_directory(st)) throw InputError(path, "is a folder, not a file");
    if (!fs::is_regular_file(st)) throw InputError(path, "is not a regular file");
    const std::uintmax_t size = fs::file_size(path, ec);
    if (ec) throw InputError(path, "cannot read the file size: " + ec.message());
    if (size == 0) throw InputError(path, "file is empty (0 bytes)");
    if (size > limits.max_file_bytes) throw InputError(path, "is " + mib(size) + ", over the limit of " + mib(limits.max_file_bytes));
    zip_error_t err;
    zip_error_init(&err);
    zip_source_t* src = zip_source_file_create(path.c_str(), 0, -1, &err);
    if (!src) {
        const std::string why = zip_message(&err);
        zip_error_fini(&err);
        throw InputError(path, "cannot be opened: " + why);
    }
    zip_error_fini(&err);
    return src;
}
}  // namespace

bool is_openraster_path(const std::string& path) { return lower(fs::path(path).extension().string()) == ".ora"; }

Bytes openraster_merged_image(const std::string& path, const ProjectLimits& limits) {
    zip_source_t* src = open_zip_file(path, limits);
    std::string first;
    zip_uint16_t first_method = ZIP_CM_STORE;
    std::map<std::string, Bytes> entries = read_zip(src, path, limits, first, first_method);
    auto mt = entries.find(kMimetypeEntry);
    if (mt == entries.end()) fail(path, "", "has no 'mimetype' entry: not an OpenRaster file");
    const std::string mime(mt->second.begin(), mt->second.end());
    if (mime != kProjectMimetype) fail(path, kMimetypeEntry, "holds '" + mime.substr(0, 64) + "', expected '" + kProjectMimetype + "'");
    auto merged = entries.find(kMergedEntry);
    if (merged == entries.end())
        fail(path, kMergedEntry, "is missing: the OpenRaster file holds no merged image to paint on (save it again from its program)");
    return std::move(merged->second);
}

std::string new_document_photo(const std::string& path, ImageInfo* info, const ReadOptions& read) {
    std::error_code ec;
    if (!fs::exists(path, ec))
        throw InputError(path, ec && ec != std::errc::no_such_file_or_directory ? "cannot be opened: " + ec.message() : "file not found");
    if (is_openraster_path(path)) {
        const Bytes merged = openraster_merged_image(path);
        if (info) *info = read_info(ImageSource(merged, path + ": mergedimage.png"), read);
        return encode_embedded_image(merged, ".png");
    }
    if (info) *info = read_info(path, read);
    return fs::absolute(path, ec).lexically_normal().string();
}

Document load_project(const std::string& path, const ProjectLimits& limits) {
    std::error_code ec;
    if (!fs::exists(path, ec) && !ec && fs::exists(backup_path_for(path), ec))
        throw InputError(path, "file not found; a backup of it is at " + backup_path_for(path));
    zip_source_t* src = open_zip_file(path, limits);
    Document d;
    try {
        d = read_project(src, path, limits);
    } catch (const InputError& e) {
        if (fs::exists(backup_path_for(path), ec))
            throw InputError(e.file(), e.reason() + " (a backup of the previous version is at " + backup_path_for(path) + ")");
        throw;
    }
    d.base_dir = fs::absolute(fs::path(path).parent_path().empty() ? fs::path(".") : fs::path(path).parent_path(), ec).lexically_normal();
    return d;
}

Document load_project_bytes(const Bytes& bytes, const std::string& source_name, const ProjectLimits& limits) {
    if (bytes.empty()) throw InputError(source_name, "file is empty (0 bytes)");
    if (bytes.size() > limits.max_file_bytes)
        throw InputError(source_name, "is " + mib(bytes.size()) + ", over the limit of " + mib(limits.max_file_bytes));
    zip_error_t err;
    zip_error_init(&err);
    zip_source_t* src = zip_source_buffer_create(bytes.data(), bytes.size(), 0, &err);
    zip_error_fini(&err);
    if (!src) throw ProcessingError(source_name + ": out of memory");
    return read_project(src, source_name, limits);
}

Document open_document(const std::string& path, const ProjectLimits& limits) {
    if (is_project_path(path)) return load_project(path, limits);
    return load_document(path, limits.document);
}

// ---------------------------------------------------------------------------------------------
// Writing

namespace {

struct Entry {
    std::string name;
    Bytes data;
    bool compress;
};

// Premultiplied "over": `top` onto `dst`, both RGBA.
void composite_over(Image& dst, const Image& top) {
    const std::size_t n = dst.pixel_count();
    float* d = dst.data();
    const float* t = top.data();
    for (std::size_t i = 0; i < n; ++i, d += 4, t += 4) {
        const float k = 1.0f - t[3];
        for (int c = 0; c < 4; ++c) d[c] = t[c] + d[c] * k;
    }
}

// Area-average downscale so that the larger side is at most `size`.
Image thumbnail_of(const Image& img, int size) {
    const int W = img.width(), H = img.height();
    const double s = std::min(1.0, double(size) / double(std::max(W, H)));
    const int tw = std::max(1, int(std::lround(W * s))), th = std::max(1, int(std::lround(H * s)));
    Image t(tw, th, 4, 0.0f);
    for (int y = 0; y < th; ++y) {
        const int y0 = int(std::floor(double(y) * H / th)), y1 = std::max(y0 + 1, int(std::floor(double(y + 1) * H / th)));
        for (int x = 0; x < tw; ++x) {
            const int x0 = int(std::floor(double(x) * W / tw)), x1 = std::max(x0 + 1, int(std::floor(double(x + 1) * W / tw)));
            double acc[4] = {0, 0, 0, 0};
            for (int yy = y0; yy < std::min(y1, H); ++yy)
                for (int xx = x0; xx < std::min(x1, W); ++xx)
                    for (int c = 0; c < 4; ++c) acc[c] += img.at(xx, yy, c);
            const double k = 1.0 / double((std::min(y1, H) - y0) * (std::min(x1, W) - x0));
            for (int c = 0; c < 4; ++c) t.at(x, y, c) = float(acc[c] * k);
        }
    }
    return t;
}

struct Built {
    std::vector<Entry> entries;
    nlohmann::json document;  // the document JSON as written, strokes assembled (for verification)
};


// The project's data/ entries, in a fixed order: the photo's bytes as they are, the mattes and maps
// as 16-bit grey PNG (archive entries already PNG copied as they are), the depth edits as the EXR
// bytes they are; `doc`'s references become their entry names.
struct DataEntries {
    std::vector<Entry> entries;
    std::string photo_entry, ext;  // the photo's entry and its file extension
    Image decoded;                 // the photo decoded, when the caller gave no pixels
    const Image* given = nullptr;  // the caller's pixels (ProjectSaveOptions::photo)
    const Image& photo() const { return given ? *given : decoded; }
};

DataEntries data_entries(const Document& doc_in, Document& doc, const ProjectSaveOptions& opt, const std::string& source,
                         std::uintmax_t limit) {
    DataEntries d;
    std::vector<Entry>& data = d.entries;
    std::string& ext = d.ext;
    const Bytes photo_bytes = image_bytes(doc_in, doc_in.photo, "photo", ext, source, limit);
    if (ext.empty() || ext.size() > 6) ext = ".img";
    const std::string photo_entry = d.photo_entry = "data/photo" + ext;
    d.given = opt.photo;
    if (!d.given) {
        try {
            d.decoded = read_image(ImageSource(photo_bytes, "photo" + ext));
        } catch (const InputError& e) {
            throw InputError(source, "photo ('" + doc_in.photo.substr(0, 200) + "'): " + e.reason());
        }
    }
    const int W = d.photo().width(), H = d.photo().height();
    doc.photo = photo_entry;
    data.push_back({photo_entry, photo_bytes, false});

    auto grey = [&](const std::string& ref, const std::string& field, const std::string& entry) -> std::string {
        if (ref.empty()) return {};
        std::string e2;
        bool from_archive = false;
        Bytes b = image_bytes(doc_in, ref, field, e2, source, limit, &from_archive);
        if (!(from_archive && e2 == ".png")) {
            Image m;
            try {
                m = read_matte(ImageSource(b, field + e2), W, H);
            } catch (const InputError& e) {
                throw InputError(source, field + " ('" + ref.substr(0, 200) + "'): " + e.reason());
            }
            PngWriteOptions po;
            po.bits = 16;
            po.dither = false;
            po.srgb = false;
            b = encode_png(m, po);
        }
        data.push_back({entry, std::move(b), false});
        return entry;
    };
    for (std::size_t i = 0; i < doc.layers.size(); ++i) {
        Layer& l = doc.layers[i];
        const std::string lp = "layers[" + std::to_string(i) + "]";
        l.matte = grey(l.matte, lp + ".matte", layer_dir(i) + "matte.png");
        l.holdout = grey(l.holdout, lp + ".holdout", layer_dir(i) + "holdout.png");
        l.modulation.length = grey(l.modulation.length, lp + ".modulation.length", layer_dir(i) + "length.png");
        l.modulation.density = grey(l.modulation.density, lp + ".modulation.density", layer_dir(i) + "density.png");
    }
    doc.lights.background_matte = grey(doc.lights.background_matte, "lights.background_matte", kBackgroundEntry);
    // Depth edits: float data, kept as the EXR bytes they are.
    if (!doc_in.depth_edits.empty()) {
        std::string e2;
        Bytes b = image_bytes(doc_in, doc_in.depth_edits, "depth_edits", e2, source, limit);
        if (e2 != ".exr") throw InputError(source, "depth_edits: must be an OpenEXR image (got '" + e2 + "')");
        data.push_back({kDepthEditsEntry, std::move(b), false});
        doc.depth_edits = kDepthEditsEntry;
    }
    return d;
}

// Each layer's strokes as an entry of their own, one stroke a line (`dj`: the document's JSON).
std::vector<Entry> stroke_entries(const nlohmann::json& dj, std::size_t layers) {
    std::vector<Entry> strokes;
    for (std::size_t i = 0; i < layers; ++i) {
        const nlohmann::json& s = dj["layers"][i]["strokes"];
        std::string text = "[";
        for (std::size_t k = 0; k < s.size(); ++k) text += (k ? ",\n" : "\n") + s[k].dump();
        text += s.empty() ? "]\n" : "\n]\n";
        strokes.push_back({strokes_entry(i), Bytes(text.begin(), text.end()), true});
    }
    return strokes;
}

// The pictures for other programs: each fur layer's (given, kept from the archive, or empty), and
// the merged image and its thumbnail (given, kept while nothing under them changed, or composed).
struct Pictures {
    std::vector<Bytes> fur;
    Bytes merged_png, thumb_png;
};

Pictures pictures(const Document& doc_in, const Document& doc, const ProjectSaveOptions& opt, const Image& photo, const std::string& source) {
    const int W = photo.width(), H = photo.height();
    Pictures out;
    Image merged = photo;
    const bool have_archive_merged = doc_in.archive && doc_in.archive->find(kMergedEntry) && doc_in.archive->find(kThumbnailEntry);
    bool fresh = false;
    std::vector<Bytes>& fur = out.fur;
    fur.resize(doc.layers.size());
    for (std::size_t i = 0; i < doc.layers.size(); ++i) {
        const Image* given = opt.layer_pictures && i < opt.layer_pictures->size() && !(*opt.layer_pictures)[i].empty()
                                 ? &(*opt.layer_pictures)[i]
                                 : nullptr;
        if (given) {
            if (given->width() != W || given->height() != H || given->channels() != 4)
                throw UsageError(source + ": the picture of layer " + std::to_string(i) + " must be a " + std::to_string(W) + " x " +
                                 std::to_string(H) + " RGBA image");
            fur[i] = encode_png(*given);
            if (doc.layers[i].visible) composite_over(merged, *given);
            fresh = true;
        } else if (doc_in.archive && doc_in.archive->find(fur_picture_entry(i))) {
            fur[i] = *doc_in.archive->find(fur_picture_entry(i));
            if (doc.layers[i].visible && !have_archive_merged) {
                const Image pic = read_image(ImageSource(fur[i], fur_picture_entry(i)));
                if (pic.same_size(merged)) composite_over(merged, pic);
            }
        } else {
            fur[i] = encode_png(Image(W, H, 4, 0.0f));
        }
    }
    Bytes& merged_png = out.merged_png;
    Bytes& thumb_png = out.thumb_png;
    if (opt.merged) {
        if (opt.merged->width() != W || opt.merged->height() != H || opt.merged->channels() != 4)
            throw UsageError(source + ": the merged image must be a " + std::to_string(W) + " x " + std::to_string(H) + " RGBA image");
        merged_png = encode_png(*opt.merged);
        thumb_png = encode_png(thumbnail_of(*opt.merged, kThumbnailSize));
    } else if (have_archive_merged && !fresh && !opt.photo) {
        merged_png = *doc_in.archive->find(kMergedEntry);
        thumb_png = *doc_in.archive->find(kThumbnailEntry);
    } else {
        merged_png = encode_png(merged);
        thumb_png = encode_png(thumbnail_of(merged, kThumbnailSize));
    }
    return out;
}

// A cache entry and the key it was made for (empty: none).
struct Cache {
    Bytes bytes;
    std::string key;
};

// The depth estimate: given (ProjectSaveOptions::depth), or kept as found.
Cache depth_cache(const Document& doc_in, const ProjectSaveOptions& opt, int W, int H, const std::string& source) {
    Cache c;
    if (opt.depth) {
        if (opt.depth->width() != W || opt.depth->height() != H)
            throw UsageError(source + ": the depth to cache must have the photo's size");
        c.bytes = encode_exr({{"Z", opt.depth, 0, SampleType::Float}});
        c.key = opt.depth_key;
    } else if (doc_in.archive && doc_in.archive->find(kDepthEntry) && !doc_in.archive->depth_key.empty()) {
        c.bytes = *doc_in.archive->find(kDepthEntry);
        c.key = doc_in.archive->depth_key;
    }
    return c;
}

// The whole picture's fit (pelt/scene_fit.hpp): given, or kept as found; its key says what it holds
// for, so a fit kept past an edit is only never used.
Cache fit_cache(const Document& doc_in, const ProjectSaveOptions& opt, const std::string& source) {
    Cache c;
    if (opt.fit) {
        if (opt.fit_key.empty()) throw UsageError(source + ": a fit to store needs its key");
        c.bytes = *opt.fit;
        c.key = opt.fit_key;
    } else if (doc_in.archive && doc_in.archive->find(kFitEntry) && !doc_in.archive->fit_key.empty()) {
        c.bytes = *doc_in.archive->find(kFitEntry);
        c.key = doc_in.archive->fit_key;
    }
    return c;
}

// stack.xml (OpenRaster): topmost first, so the last document layer leads and the photo closes.
std::string stack_xml(const Document& doc_in, const Document& doc, int W, int H, const std::string& photo_src, const Cache& depth,
                      const Cache& fit) {
    pugi::xml_document xml;
    pugi::xml_node decl = xml.append_child(pugi::node_declaration);
    decl.append_attribute("version") = "1.0";
    decl.append_attribute("encoding") = "UTF-8";
    pugi::xml_node image = xml.append_child("image");
    image.append_attribute("version") = "0.0.5";
    image.append_attribute("w") = W;
    image.append_attribute("h") = H;
    image.append_attribute("xres") = 72;
    image.append_attribute("yres") = 72;
    image.append_attribute("xmlns:pelt") = kProjectNamespace;
    image.append_attribute("pelt:version") = (std::to_string(kProjectFormatMajor) + "." + std::to_string(kProjectFormatMinor)).c_str();
    image.append_attribute("pelt:document") = kDocumentEntry;
    if (!depth.bytes.empty()) {
        image.append_attribute("pelt:depth-cache") = kDepthEntry;
        image.append_attribute("pelt:depth-key") = depth.key.c_str();
    }
    if (!fit.bytes.empty()) {
        image.append_attribute("pelt:fit-cache") = kFitEntry;
        image.append_attribute("pelt:fit-key") = fit.key.c_str();
    }
    if (doc_in.archive)
        for (const auto& [k, v] : doc_in.archive->unknown_attributes) {
            const bool ok = !k.empty() && std::all_of(k.begin(), k.end(), [](char c) {
                return std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' || c == '.';
            });
            if (ok) image.append_attribute(("pelt:" + k).c_str()) = v.c_str();
        }
    pugi::xml_node stack = image.append_child("stack");
    auto add_layer = [&stack](const std::string& name, const std::string& src, bool visible) {
        pugi::xml_node layer = stack.append_child("layer");
        layer.append_attribute("name") = name.c_str();
        layer.append_attribute("src") = src.c_str();
        layer.append_attribute("x") = 0;
        layer.append_attribute("y") = 0;
        layer.append_attribute("opacity") = "1.0";
        layer.append_attribute("visibility") = visible ? "visible" : "hidden";
        layer.append_attribute("composite-op") = "svg:src-over";
        return layer;
    };
    for (std::size_t k = doc.layers.size(); k-- > 0;) {
        pugi::xml_node layer = add_layer(doc.layers[k].name, fur_picture_entry(k), doc.layers[k].visible);
        layer.append_attribute("pelt:layer") = (unsigned long long)k;
        layer.append_attribute("pelt:strokes") = strokes_entry(k).c_str();
    }
    add_layer("Photo", photo_src, true).append_attribute("pelt:role") = "photo";
    std::ostringstream xs;
    xml.save(xs, "  ", pugi::format_default, pugi::encoding_utf8);
    return xs.str();
}

Built build_project(const Document& doc_in, const ProjectSaveOptions& opt, const std::string& source) {
    check_document(doc_in, source);
    const std::uintmax_t limit = std::uintmax_t(1) << 31;
    Document doc = doc_in;
    doc.archive.reset();
    DataEntries data = data_entries(doc_in, doc, opt, source, limit);
    const Image& photo = data.photo();
    const int W = photo.width(), H = photo.height();

    // The document, strokes in their own entries; its text in the spec's key order (to_json_text),
    // each layer's strokes given as the name of its strokes entry.
    const nlohmann::json assembled = to_json(doc);
    std::vector<Entry> strokes = stroke_entries(assembled, doc.layers.size());
    std::vector<std::string> strokes_names;
    for (std::size_t i = 0; i < doc.layers.size(); ++i) strokes_names.push_back(strokes_entry(i));
    const std::string doc_text = to_json_text(doc, strokes_names);

    Pictures pics = pictures(doc_in, doc, opt, photo, source);
    const bool photo_is_png = data.ext == ".png";
    const std::string photo_src = photo_is_png ? data.photo_entry : kPhotoPicture;
    Cache depth = depth_cache(doc_in, opt, W, H, source);
    Cache fit = fit_cache(doc_in, opt, source);
    const std::string x = stack_xml(doc_in, doc, W, H, photo_src, depth, fit);

    Built out;
    const std::string mime = kProjectMimetype;
    out.entries.push_back({kMimetypeEntry, Bytes(mime.begin(), mime.end()), false});
    out.entries.push_back({kStackEntry, Bytes(x.begin(), x.end()), true});
    out.entries.push_back({kMergedEntry, std::move(pics.merged_png), false});
    out.entries.push_back({kThumbnailEntry, std::move(pics.thumb_png), false});
    if (!photo_is_png) out.entries.push_back({kPhotoPicture, encode_png(photo), false});
    for (std::size_t i = 0; i < pics.fur.size(); ++i) out.entries.push_back({fur_picture_entry(i), std::move(pics.fur[i]), false});
    out.entries.push_back({kDocumentEntry, Bytes(doc_text.begin(), doc_text.end()), true});
    for (Entry& e : strokes) out.entries.push_back(std::move(e));
    for (Entry& e : data.entries) out.entries.push_back(std::move(e));
    if (!depth.bytes.empty()) out.entries.push_back({kDepthEntry, std::move(depth.bytes), false});
    if (!fit.bytes.empty()) out.entries.push_back({kFitEntry, std::move(fit.bytes), true});
    if (doc_in.archive)
        for (const auto& [name, bytes] : doc_in.archive->entries)
            if (!is_known_entry(name)) out.entries.push_back({name, bytes, true});
    out.document = assembled;
    return out;
}

Bytes zip_entries(const std::vector<Entry>& entries, const std::string& source) {
    zip_error_t err;
    zip_error_init(&err);
    zip_source_t* buf = zip_source_buffer_create(nullptr, 0, 0, &err);
    if (!buf) throw ProcessingError(source + ": out of memory");
    zip_t* za = zip_open_from_source(buf, ZIP_TRUNCATE, &err);
    if (!za) {
        zip_source_free(buf);
        throw ProcessingError(source + ": cannot create the zip archive: " + zip_message(&err));
    }
    zip_source_keep(buf);
    auto bail = [&](const std::string& why) {
        zip_discard(za);
        zip_source_free(buf);
        throw ProcessingError(source + ": cannot build the project: " + why);
    };
    for (const Entry& e : entries) {
        zip_source_t* s = zip_source_buffer(za, e.data.data(), e.data.size(), 0);
        if (!s) bail(zip_strerror(za));
        const zip_int64_t idx = zip_file_add(za, e.name.c_str(), s, ZIP_FL_ENC_UTF_8);
        if (idx < 0) {
            zip_source_free(s);
            bail(e.name + ": " + zip_strerror(za));
        }
        // A fixed time (1 January 2000, as DOS date/time), so equal projects are equal bytes.
        zip_file_set_dostime(za, zip_uint64_t(idx), 0, (20 << 9) | (1 << 5) | 1, 0);
        if (zip_set_file_compression(za, zip_uint64_t(idx), e.compress ? ZIP_CM_DEFLATE : ZIP_CM_STORE, e.compress ? 6 : 0) != 0)
            bail(e.name + ": " + zip_strerror(za));
    }
    if (zip_close(za) != 0) bail(zip_strerror(za));
    Bytes out;
    if (zip_source_open(buf) != 0) {
        zip_source_free(buf);
        throw ProcessingError(source + ": cannot read the built archive");
    }
    zip_source_seek(buf, 0, SEEK_END);
    const zip_int64_t size = zip_source_tell(buf);
    zip_source_seek(buf, 0, SEEK_SET);
    out.resize(std::size_t(std::max<zip_int64_t>(0, size)));
    zip_int64_t got = 0;
    while (got < size) {
        const zip_int64_t k = zip_source_read(buf, out.data() + got, zip_uint64_t(size - got));
        if (k <= 0) break;
        got += k;
    }
    zip_source_close(buf);
    zip_source_free(buf);
    if (got != size) throw ProcessingError(source + ": cannot read the built archive");
    return out;
}

[[noreturn]] void save_failed(const std::string& path, const std::string& why) {
    throw ProcessingError(path + ": cannot save: " + why + " (the previous version of the file is untouched)");
}

// Copies `from` to a new file `to` (created exclusively, never through a link); false with errno
// set when it cannot.
bool copy_exclusive(const std::string& from, const std::string& to) {
    const int in = ::open(from.c_str(), O_RDONLY | O_NOFOLLOW | O_CLOEXEC);
    if (in < 0) return false;
    const int out = ::open(to.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, 0644);
    if (out < 0) {
        const int e = errno;
        ::close(in);
        errno = e;
        return false;
    }
    char buf[1 << 16];
    bool ok = true;
    for (;;) {
        const ssize_t k = ::read(in, buf, sizeof buf);
        if (k < 0 && errno == EINTR) continue;
        if (k <= 0) {
            ok = k == 0;
            break;
        }
        for (ssize_t done = 0; done < k;) {
            const ssize_t w = ::write(out, buf + done, std::size_t(k - done));
            if (w < 0 && errno == EINTR) continue;
            if (w <= 0) {
                ok = false;
                break;
            }
            done += w;
        }
        if (!ok) break;
    }
    const int e = errno;
    ok = ::fsync(out) == 0 && ok;
    ::close(out);
    ::close(in);
    if (!ok) {
        ::unlink(to.c_str());
        errno = e ? e : EIO;
    }
    return ok;
}

void fsync_folder(const fs::path& dir) {
    const int fd = ::open(dir.empty() ? "." : dir.c_str(), O_RDONLY | O_DIRECTORY);
    if (fd >= 0) {
        ::fsync(fd);
        ::close(fd);
    }
}

}  // namespace

Bytes project_bytes(const Document& doc, const ProjectSaveOptions& options, const std::string& source_name) {
    return zip_entries(build_project(doc, options, source_name).entries, source_name);
}

void save_project(const Document& doc, const std::string& path, const ProjectSaveOptions& options) {
    const fs::path target(path);
    std::error_code ec;
    const fs::path dir = target.parent_path();
    if (!dir.empty() && !fs::is_directory(dir, ec)) save_failed(path, "folder '" + dir.string() + "' does not exist");
    if (const std::string why = output_target_problem(path); !why.empty()) save_failed(path, why);

    Built built = build_project(doc, options, path);
    const Bytes bytes = zip_entries(built.entries, path);
    built.entries.clear();

    remove_stale_temporaries(dir.empty() ? std::string(".") : dir.string());
    static std::atomic<unsigned> counter{0};
    const fs::path temp = dir / ("." + target.filename().string() + ".save-" + std::to_string(::getpid()) + "-" +
                                 std::to_string(counter.fetch_add(1)));
    struct TempGuard {
        fs::path p;
        bool keep = false;
        ~TempGuard() {
            std::error_code e;
            if (!keep) fs::remove(p, e);
        }
    } guard{temp};

    // 1. The whole file, flushed to disk.
    const int fd = ::open(temp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, 0644);
    if (fd < 0) save_failed(path, std::string("cannot create a temporary file in its folder: ") + std::strerror(errno));
    {
        struct Fd {
            int fd;
            ~Fd() {
                if (fd >= 0) ::close(fd);
            }
        } hold{fd};
        const std::size_t chunk = 1 << 20;
        std::uint64_t done = 0;
        while (done < bytes.size()) {
            const std::size_t want = std::min<std::size_t>(chunk, bytes.size() - done);
            const ssize_t k = ::write(fd, bytes.data() + done, want);
            if (k < 0) {
                if (errno == EINTR) continue;
                save_failed(path, std::strerror(errno));
            }
            if (k == 0) save_failed(path, "the disk accepted no more data");
            done += std::uint64_t(k);
            if (options.hooks && options.hooks->after_bytes) options.hooks->after_bytes(done);
        }
        if (::fsync(fd) != 0) save_failed(path, std::string("flushing to disk failed: ") + std::strerror(errno));
        hold.fd = -1;
        if (::close(fd) != 0) save_failed(path, std::string("closing failed: ") + std::strerror(errno));
    }

    // 2. The previous version as a backup.
    const std::string backup = backup_path_for(path);
    const bool had_old = fs::exists(target, ec);
    if (had_old) {
        fs::remove(backup, ec);
        if (::link(target.c_str(), backup.c_str()) != 0 && !copy_exclusive(target.string(), backup))
            save_failed(path, "cannot keep a backup of the previous version: " + std::string(std::strerror(errno)));
    }
    // 3. Into place.
    if (::rename(temp.c_str(), target.c_str()) != 0) {
        const std::string why = std::strerror(errno);
        if (had_old) fs::remove(backup, ec);
        save_failed(path, "renaming the new file into place failed: " + why);
    }
    guard.keep = true;
    fsync_folder(dir);

    // 4. Verify; put the old version back if the new one does not read back as written.
    if (options.verify) {
        std::string problem;
        try {
            if (options.hooks && options.hooks->before_verify) options.hooks->before_verify(path);
            const Document back = load_project(path);
            if (to_json(back) != built.document) problem = "the file read back differs from the document";
        } catch (const std::exception& e) {
            problem = e.what();
        }
        if (!problem.empty()) {
            if (had_old) {
                ::rename(backup.c_str(), target.c_str());
                fsync_folder(dir);
                throw ProcessingError(path + ": the saved file did not verify (" + problem + "); the previous version was put back");
            }
            fs::remove(target, ec);
            throw ProcessingError(path + ": the saved file did not verify (" + problem + "); nothing was saved");
        }
    }
    // 5. Done: the backup goes.
    if (had_old) fs::remove(backup, ec);
}

std::string depth_key(const DepthSettings& settings, const Image& photo, const Image* matte) {
    Document d;
    d.depth = settings;
    const std::string s = to_json(d)["depth"].dump();
    std::uint64_t h = 0x243f6a8885a308d3ull;
    for (unsigned char c : s) h = mix64(h ^ c);
    h = image_hash(photo, h);
    if (matte) h = image_hash(*matte, h);
    char buf[32];
    std::snprintf(buf, sizeof buf, "1-%016llx", static_cast<unsigned long long>(h));
    return buf;
}

std::vector<std::string> validate_project(const std::string& path, const ProjectLimits& limits) {
    const Document doc = load_project(path, limits);
    const ProjectArchive& a = *doc.archive;
    std::vector<std::string> problems;
    auto decode = [&](const std::string& entry, auto&& read) {
        try {
            const Bytes* b = a.find(entry);
            if (!b) {
                problems.push_back(entry + ": is missing");
                return;
            }
            read(ImageSource(*b, entry));
        } catch (const Error& e) {
            const auto* ie = dynamic_cast<const InputError*>(&e);
            problems.push_back(entry + ": " + (ie ? ie->reason() : std::string(e.what())));
        }
    };
    const int W = a.width, H = a.height;
    auto same_size = [&](const std::string& entry) {
        return [&, entry](const ImageSource& f) {
            ReadOptions ro;
            ro.max_pixels = limits.max_pixels;
            const ImageInfo info = read_info(f, ro);
            if (info.width != W || info.height != H)
                problems.push_back(entry + ": is " + std::to_string(info.width) + " x " + std::to_string(info.height) +
                                   ", the project is " + std::to_string(W) + " x " + std::to_string(H));
            else
                read_image(f, ro);
        };
    };
    if (!is_embedded_image(doc.photo)) decode(doc.photo, same_size(doc.photo));
    for (const std::string& s : a.stack_sources) decode(s, same_size(s));
    decode(kMergedEntry, same_size(kMergedEntry));
    if (a.find(kThumbnailEntry))
        decode(kThumbnailEntry, [&](const ImageSource& f) {
            const ImageInfo info = read_info(f);
            if (info.width > kThumbnailSize || info.height > kThumbnailSize)
                problems.push_back(std::string(kThumbnailEntry) + ": is " + std::to_string(info.width) + " x " +
                                   std::to_string(info.height) + ", larger than 256 x 256");
            read_image(f);
        });
    else
        problems.push_back(std::string(kThumbnailEntry) + ": is missing");
    auto matte = [&](const std::string& ref) {
        if (ref.empty() || is_embedded_image(ref)) return;
        decode(ref, [&](const ImageSource& f) { read_matte(f, W, H); });
    };
    for (const Layer& l : doc.layers) {
        matte(l.matte);
        matte(l.holdout);
        matte(l.modulation.length);
        matte(l.modulation.density);
    }
    matte(doc.lights.background_matte);
    if (!a.fit_key.empty()) {  // the prepared fit decodes (its key matching the groom is the render's to check)
        try {
            SceneFit fit;
            stored_scene_fit(doc, path, fit);
        } catch (const InputError& e) {
            problems.push_back(e.reason());
        }
    }
    if (a.find(kDepthEntry))
        decode(kDepthEntry, [&](const ImageSource& f) {
            const Image d = read_channel(f, "Z");
            if (d.width() != W || d.height() != H)
                problems.push_back(std::string(kDepthEntry) + ": is " + std::to_string(d.width()) + " x " + std::to_string(d.height()) +
                                   ", the project is " + std::to_string(W) + " x " + std::to_string(H));
            else if (const std::string why = depth_plane_problem(d, W, H); !why.empty())
                problems.push_back(std::string(kDepthEntry) + " (the depth cache): " + why);
        });
    if (!doc.depth_edits.empty() && !is_embedded_image(doc.depth_edits))
        decode(doc.depth_edits, [&](const ImageSource& f) {
            const Image d = read_channel(f, "Z");
            if (d.width() != W || d.height() != H)
                problems.push_back(doc.depth_edits + " (depth_edits): is " + std::to_string(d.width()) + " x " +
                                   std::to_string(d.height()) + ", the project is " + std::to_string(W) + " x " + std::to_string(H));
            else if (const std::string why = depth_plane_problem(d, W, H); !why.empty())
                problems.push_back(doc.depth_edits + " (depth_edits): " + why);
        });
    try {
        validate_document(doc, W, H, path);
    } catch (const InputError& e) {
        problems.push_back(e.reason());
    }
    // An entry two fields name (one matte for two layers) is one problem, said once.
    std::vector<std::string> unique;
    for (std::string& p : problems)
        if (std::find(unique.begin(), unique.end(), p) == unique.end()) unique.push_back(std::move(p));
    return unique;
}

void unpack_project(const Document& doc, const fs::path& folder) {
    if (!doc.archive) throw UsageError("unpack: the document does not come from a project");
    std::error_code ec;
    const bool existed = fs::exists(folder, ec);
    fs::create_directories(folder, ec);
    if (ec) throw ProcessingError(folder.string() + ": cannot create the folder: " + ec.message());
    // A failure part way (a full disk) leaves nothing behind: the folder is emptied again, and
    // removed if unpack made it.
    struct Undo {
        fs::path folder;
        bool existed, done = false;
        ~Undo() {
            if (done) return;
            std::error_code e;
            if (existed) {
                for (const auto& entry : fs::directory_iterator(folder, e)) fs::remove_all(entry.path(), e);
            } else {
                fs::remove_all(folder, e);
            }
        }
    } undo{folder, existed};
    for (const auto& [name, bytes] : doc.archive->entries) {
        if (!entry_name_problem(name).empty()) continue;  // refused on load already
        const fs::path p = folder / fs::path(name);
        fs::create_directories(p.parent_path(), ec);
        if (ec) throw ProcessingError(p.parent_path().string() + ": cannot create the folder: " + ec.message());
        const int fd = ::open(p.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, 0644);
        if (fd < 0) throw ProcessingError(p.string() + ": cannot write: " + std::strerror(errno));
        std::size_t done = 0;
        int err = 0;
        while (done < bytes.size() && !err) {
            const ssize_t k = ::write(fd, bytes.data() + done, std::min<std::size_t>(bytes.size() - done, 1 << 20));
            if (k < 0 && errno == EINTR) continue;
            if (k <= 0) err = k < 0 ? errno : ENOSPC;
            else done += std::size_t(k);
        }
        if (!err && ::fsync(fd) != 0) err = errno;
        if (::close(fd) != 0 && !err) err = errno;
        if (err) throw ProcessingError(p.string() + ": cannot write: " + std::strerror(err));
    }
    Document d = doc;
    d.archive.reset();
    d.base_dir = folder;
    save_document(d, (folder / "document.json").string());
    undo.done = true;
}

std::vector<unsigned char> project_thumbnail_png(const std::string& path) {
    int err = 0;
    zip_t* za = zip_open(path.c_str(), ZIP_RDONLY, &err);
    if (!za) return {};
    Bytes out;
    zip_stat_t st;
    zip_stat_init(&st);
    if (zip_stat(za, kThumbnailEntry, 0, &st) == 0 && (st.valid & ZIP_STAT_SIZE) && st.size > 0 && st.size <= (4u << 20)) {
        if (zip_file_t* f = zip_fopen(za, kThumbnailEntry, 0)) {
            out.resize(st.size);
            if (zip_fread(f, out.data(), st.size) != zip_int64_t(st.size)) out.clear();
            zip_fclose(f);
        }
    }
    zip_discard(za);
    return out;
}

}  // namespace pelt
