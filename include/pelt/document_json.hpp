// The document as JSON: reading, checking, writing. The format is specified in docs/file-format.md.
//
// Every error names the file (InputError::file()) and, in its reason, the JSON path of the bad
// field, e.g. "layers[0].strokes[2].radius: must be a positive number (got -3)".
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>

#include "pelt/document.hpp"

namespace pelt {

inline constexpr const char* kDocumentFormatName = "pelt-document";
inline constexpr int kDocumentVersionMajor = 1;  // a file with a larger major version is refused
// 1.1 added lights.calibrate and depth_edits, 1.2 render.scattering and render.bounces, 1.3
// depth.highlights.method (an older file reads with their defaults), 1.4 the layers' and strokes'
// direction, 1.5 render.match_plate and 1.6 lights.auto_shared_colour (an older file reads them
// false: its renders keep their pixels), 1.7 render.noise_threshold (an older file reads 0), 1.8 its default 0.35 (a 1.7 file without
// it reads 1.7's 0.45).
// Newer minor versions load; their new fields are kept.
inline constexpr int kDocumentVersionMinor = 8;

// Sanity limits against hostile or broken files. Exceeding one is an InputError naming the field.
struct DocumentLimits {
    std::uintmax_t max_file_bytes = std::uintmax_t(256) << 20;  // 256 MiB of JSON text
    std::size_t max_nesting = 100;               // arrays and objects nested this deep (the schema needs 7)
    std::size_t max_layers = 1000;
    std::size_t max_strokes_per_layer = 1'000'000;
    std::size_t max_points_per_stroke = 1'000'000;
    std::size_t max_manual_lights = 256;
    // Memory the parsed JSON may take before the document is refused: 0 is 3 times the text's size
    // plus 16 MiB (stroke points are packed at 24 bytes each while parsing; everything else is
    // costed as it is built). With the text itself, reading takes at most about 4 times the file.
    std::uint64_t max_parse_bytes = 0;
};

// Reads and checks a document file (parse_document_text plus the file checks) and sets base_dir
// to the file's folder (absolute). Throws InputError(path, reason).
Document load_document(const std::string& path, const DocumentLimits& limits = {});

// Parses JSON text: syntax errors give line and column, nesting deeper than limits.max_nesting and
// duplicate keys are refused, then parse_document. base_dir is left empty.
Document parse_document_text(std::string_view text, const std::string& source_name,
                             const DocumentLimits& limits = {});

// The JSON checks of parse_document_text without the document: syntax (line and column), nesting
// depth, duplicate keys, size. Throws InputError(source_name, "JSON.PATH: reason").
// `shape` says where stroke points are (they are packed into binary values of StrokePoints as they
// are parsed, which parse_document reads): a whole document, an array of strokes (a project's
// stroke entry), or nowhere (any other JSON).
// With `side`, packed points are kept there and the JSON's binary values index them (for passing
// to parse_document, which moves them into the document instead of copying).
enum class JsonShape { Document, Strokes, Plain };
using PackedPoints = std::vector<std::vector<StrokePoint>>;
nlohmann::json parse_json_text(std::string_view text, const std::string& source_name,
                               const DocumentLimits& limits = {}, JsonShape shape = JsonShape::Document,
                               PackedPoints* side = nullptr);

// Builds a document from parsed JSON and runs check_document on it. base_dir is left empty.
// Unknown fields are kept in the `extra` of Document, Layer and Stroke (see docs/file-format.md):
// at those three levels verbatim; below them (in objects without an `extra`) at the same relative
// path in the nearest enclosing `extra`, e.g. an unknown "x_note" in layers[0].defaults becomes
// layers[0].extra["defaults"]["x_note"]. Below those levels a key that is not known is an error
// (a typo) unless it starts with "x_" or "x-" or the file's minor version is newer than this
// build's. When the file's version is newer, its version string is kept in extra["version"] so
// that saving it again claims that version (and its new fields stay acceptable).
Document parse_document(const nlohmann::json& j, const std::string& source_name,
                        const DocumentLimits& limits = {});
// The same, freeing the JSON's packed stroke points as they are read (for JSON read from text).
Document parse_document(nlohmann::json&& j, const std::string& source_name, const DocumentLimits& limits = {},
                        PackedPoints* side = nullptr);

// The document as JSON: every field written, except that a stroke's "params" hold only the
// fields that differ from its layer's defaults (which is what the reader starts from); extras
// merged back (a known field wins over an extra of the same name). Paths are written as stored
// (relative to base_dir).
nlohmann::json to_json(const Document& doc);

// The JSON text save_document writes: two-space indentation, key order as in the spec, arrays of
// numbers (points, colours, vectors) on one line, a final newline.
std::string to_json_text(const Document& doc);
// The same with each layer's "strokes" given as the name of the entry that holds them (a .pelt
// project's document.json: strokes_entries[i] for layer i) instead of the array.
std::string to_json_text(const Document& doc, const std::vector<std::string>& strokes_entries);

// A copy of `doc` whose relative paths are relative to `new_base_dir` instead of doc.base_dir
// (absolute paths, and paths that cannot be made relative, stay absolute), with base_dir set to
// new_base_dir. An empty base_dir stands for the current folder.
Document rebase_document(const Document& doc, const std::filesystem::path& new_base_dir);

// Writes the document to `path`, with its paths made relative to the new file's folder
// (rebase_document), atomically: a temporary file beside `path` is written, flushed to disk and
// renamed over it. Throws ProcessingError if the file cannot be written. The caller's document is
// not changed: after a "save as" into another folder, use rebase_document to follow the file.
void save_document(const Document& doc, const std::string& path);

// The checks that need no photo: every value in its range (docs/file-format.md), enums valid, no
// empty stroke, depth settings valid. parse_document runs these; call it on documents built in
// code. Throws InputError(source_name, "JSON.PATH: reason").
void check_document(const Document& doc, const std::string& source_name = "document");

// check_document plus the checks that need the photo's size: every stroke point lies within the
// image or at most (the stroke's radius + 10% of the larger image side) outside it.
void validate_document(const Document& doc, int image_width, int image_height,
                       const std::string& source_name = "document");

}  // namespace pelt
