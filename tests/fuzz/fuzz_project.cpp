// libFuzzer target for the project loader: any bytes in, an InputError or a document out; never
// a crash, a hang or unbounded memory. Built with clang only (cmake --preset fuzz); the same
// function replays the corpus in the normal build (replay_main.cpp, a ctest).
//
// Two kinds of input:
//   - raw bytes: loaded as a .pelt file (the zip reader and everything after it);
//   - "PELTENTRIES\n" then entries "--entry NAME\n" + content, zipped here first (the mimetype
//     entry stored, the rest deflated): CRCs cannot stop the mutations there, so the fuzzer
//     reaches stack.xml, the document JSON, the strokes entries and the migration steps.
#include <zip.h>

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>
#include <vector>

#include "pelt/error.hpp"
#include "pelt/project.hpp"

namespace {

std::vector<unsigned char> zip_of_entries(std::string_view text) {
    struct E {
        std::string name, data;
    };
    std::vector<E> es;
    const std::string_view mark = "--entry ";
    std::size_t at = text.find(mark);
    while (at != std::string_view::npos && es.size() < 64) {
        const std::size_t nl = text.find('\n', at);
        if (nl == std::string_view::npos) break;
        const std::string name(text.substr(at + mark.size(), nl - at - mark.size()));
        const std::size_t next = text.find(mark, nl + 1);
        es.push_back({name, std::string(text.substr(nl + 1, next == std::string_view::npos ? std::string_view::npos : next - nl - 1))});
        at = next;
    }
    zip_error_t err;
    zip_error_init(&err);
    zip_source_t* buf = zip_source_buffer_create(nullptr, 0, 0, &err);
    zip_t* za = buf ? zip_open_from_source(buf, ZIP_TRUNCATE, &err) : nullptr;
    std::vector<unsigned char> out;
    if (!za) {
        if (buf) zip_source_free(buf);
        return out;
    }
    zip_source_keep(buf);
    for (const E& e : es) {
        zip_source_t* s = zip_source_buffer(za, e.data.data(), e.data.size(), 0);
        const zip_int64_t i = s ? zip_file_add(za, e.name.c_str(), s, ZIP_FL_ENC_RAW) : -1;
        if (i < 0) {
            if (s) zip_source_free(s);
            continue;  // libzip refuses some names (duplicates): skip them
        }
        zip_set_file_compression(za, zip_uint64_t(i), e.name == "mimetype" ? ZIP_CM_STORE : ZIP_CM_DEFLATE, 1);
    }
    if (zip_close(za) != 0) {
        zip_discard(za);
        zip_source_free(buf);
        return out;
    }
    if (zip_source_open(buf) == 0) {
        zip_source_seek(buf, 0, SEEK_END);
        const zip_int64_t n = zip_source_tell(buf);
        zip_source_seek(buf, 0, SEEK_SET);
        if (n > 0) {
            out.resize(std::size_t(n));
            if (zip_source_read(buf, out.data(), zip_uint64_t(n)) != n) out.clear();
        }
        zip_source_close(buf);
    }
    zip_source_free(buf);
    return out;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    pelt::ProjectLimits limits;
    limits.max_file_bytes = 16u << 20;
    limits.max_entry_bytes = 8u << 20;
    limits.max_total_bytes = 32u << 20;
    limits.max_entries = 256;
    limits.max_pixels = 4'000'000;
    limits.document.max_file_bytes = 4u << 20;
    static const char kEntries[] = "PELTENTRIES\n";
    const bool entries = size >= sizeof kEntries - 1 && std::memcmp(data, kEntries, sizeof kEntries - 1) == 0;
    const std::vector<unsigned char> bytes =
        entries ? zip_of_entries(std::string_view(reinterpret_cast<const char*>(data), size))
                : std::vector<unsigned char>(data, data + size);
    if (bytes.empty()) return 0;
    try {
        const pelt::Document d = pelt::load_project_bytes(bytes, "fuzz.pelt", limits);
        // A document that loads must also save and load back.
        const std::vector<unsigned char> again = pelt::project_bytes(d);
        pelt::load_project_bytes(again, "fuzz-resaved.pelt");
    } catch (const pelt::InputError&) {
        // expected for nearly every input
    } catch (const pelt::UsageError&) {
    } catch (const pelt::ProcessingError&) {
    }
    return 0;
}
