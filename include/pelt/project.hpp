// Pelt project files (.pelt): a layered document that is also a valid OpenRaster file, so other
// painting programs open it and show the picture. The layout is specified in docs/file-format.md.
//
//   mimetype                   "image/openraster", first, stored
//   stack.xml                  OpenRaster stack (topmost first; the photo at the bottom) plus
//                              Pelt's attributes in its own XML namespace
//   mergedimage.png            the photo with every visible fur layer over it
//   Thumbnails/thumbnail.png   the same, at most 256 x 256
//   layers/photo.png           the photo as PNG (or the original, when it is a PNG)
//   layers/fur-N.png           layer N's fur as RGBA
//   data/document.json         the document (pelt/document_json.hpp); each layer's "strokes" names
//   data/layers/N/strokes.json   its strokes entry
//   data/photo.EXT             the original photo's bytes, never re-encoded
//   data/layers/N/*.png        mattes and modulation maps, 16-bit grey
//   data/lights/background.png the background matte, 16-bit grey
//   data/depth/edits.exr       the document's depth edits (float Z), bytes kept
//   data/cache/depth.exr       optional: the estimated depth, with the key it was computed from
//   data/cache/fit.bin         optional: the whole picture's fit (pelt/scene_fit.hpp), with its key
//
// Reading is defensive: every entry name, size and count is checked before anything is
// decompressed, the total decompressed size is capped, and each error names the file and entry.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "pelt/document.hpp"
#include "pelt/document_json.hpp"
#include "pelt/image.hpp"
#include "pelt/image_io.hpp"

namespace pelt {

inline constexpr const char* kProjectMimetype = "image/openraster";
inline constexpr const char* kProjectNamespace = "urn:x-pelt:project";
inline constexpr int kProjectFormatMajor = 2;  // files with a larger major version are refused
inline constexpr int kProjectFormatMinor = 0;  // newer minor versions load; unknown fields are kept

struct ProjectLimits {
    std::uintmax_t max_file_bytes = std::uintmax_t(8) << 30;   // the .pelt file itself
    std::size_t max_entries = 10'000;
    std::uint64_t max_entry_bytes = std::uint64_t(1) << 30;    // one entry, decompressed
    std::uint64_t max_total_bytes = std::uint64_t(3) << 30;    // all entries, decompressed (zip bombs)
    std::uint64_t max_pixels = 100'000'000;                     // the photo's size
    DocumentLimits document;
};

// True when `path` ends in ".pelt" (any case).
bool is_project_path(const std::string& path);

// Reads a project file: the document with doc.base_dir set to the file's folder and doc.archive
// holding every entry (unknown ones included). Checks the zip, the OpenRaster structure, the
// format version (older ones are migrated, see migrate_project), the document and that every
// image it names is present. Pixel data is not decoded here (validate_project does that).
// Throws InputError("FILE", "ENTRY: reason").
Document load_project(const std::string& path, const ProjectLimits& limits = {});

// The same from the bytes of a project file (the fuzz target uses this). `source_name` is used
// in messages; base_dir is left empty.
Document load_project_bytes(const std::vector<unsigned char>& bytes, const std::string& source_name,
                            const ProjectLimits& limits = {});

// True when `path` ends in ".ora" (any case): an OpenRaster image from another program (Krita,
// GIMP, MyPaint), which Pelt opens as a new document on its merged image.
bool is_openraster_path(const std::string& path);
// The PNG bytes of an OpenRaster file's merged image (mergedimage.png), read with the project
// reader's checks (sizes, names, zip bombs). Throws InputError naming the file and what is wrong.
std::vector<unsigned char> openraster_merged_image(const std::string& path, const ProjectLimits& limits = {});

// The photo of a new document made from the image at `path`: its absolute path, or for an
// OpenRaster file its merged image embedded (a data: URI, so the project keeps its bytes).
// `info` receives the image's size. Throws InputError naming the file.
std::string new_document_photo(const std::string& path, ImageInfo* info, const ReadOptions& read = {});

// A document from a .pelt (load_project) or a JSON file (load_document), by extension.
Document open_document(const std::string& path, const ProjectLimits& limits = {});

// What `pelt-cli validate` checks beyond load_project: every image decodes, has the photo's size
// (mattes, maps, layer renders, merged image, depth cache), the thumbnail is at most 256 x 256
// and the strokes lie on the photo. Returns the problems found (empty: valid); a file that
// cannot be loaded at all throws like load_project.
std::vector<std::string> validate_project(const std::string& path, const ProjectLimits& limits = {});

// A migration step: rewrites the raw parts of a file of format major version `from` into those
// of version from + 1. Exposed for tests; load_project chains them.
struct RawProject {
    std::string version;                         // "major.minor"
    std::map<std::string, std::string> image_attributes;  // stack.xml <image> attributes in Pelt's namespace (no prefix)
    nlohmann::json document;                     // the document JSON, strokes assembled or not
    std::map<std::string, std::vector<unsigned char>> entries;
};
void migrate_project(RawProject& raw, const std::string& source_name);

// Test hooks for the save path: `after_bytes(n)` runs after each chunk written to the temporary
// file (n bytes so far) and may throw or kill the process; `before_verify` runs after the rename.
struct SaveHooks {
    std::function<void(std::uint64_t)> after_bytes;
    std::function<void(const std::string& path)> before_verify;
};

struct ProjectSaveOptions {
    // Layer N's fur as linear premultiplied RGBA of the photo's size, for layers/fur-N.png and the
    // merged image. Null or an empty image: the archive's previous picture of that layer when the
    // document came from a project with the same layer, else a transparent layer.
    const std::vector<Image>* layer_pictures = nullptr;
    // The merged image (linear premultiplied RGBA, the photo's size), e.g. the render's composite;
    // null: the layer pictures composited over the photo.
    const Image* merged = nullptr;
    // The photo decoded (linear RGBA); null: decoded from its bytes.
    const Image* photo = nullptr;
    // A depth map to cache in data/cache/depth.exr, with the key it was computed from (depth_key).
    const Image* depth = nullptr;
    std::string depth_key;
    // The whole picture's fit to keep in data/cache/fit.bin (encode_scene_fit), with its key
    // (pelt/scene_fit.hpp); null: the archive's, when the document came from a project with one.
    const std::vector<unsigned char>* fit = nullptr;
    std::string fit_key;
    bool verify = true;            // re-open the file after the rename; restore the backup if it fails
    const SaveHooks* hooks = nullptr;
};

// Writes `doc` as a project file, never destroying the previous version:
//   1. the whole file is written to a temporary file in the same folder and flushed to disk;
//   2. an existing file is kept as "PATH.bak" (a hard link, or a copy);
//   3. the temporary file is renamed over PATH and the folder flushed;
//   4. PATH is re-opened and checked against `doc`; if that fails, the backup is put back;
//   5. the backup is removed.
// Images the document names are taken from its archive, a data: URI or the file system (relative
// to doc.base_dir): the photo's bytes unchanged, mattes and maps as 16-bit grey PNG. Throws
// InputError for a missing or bad image, ProcessingError when writing fails; either way the file
// at PATH is what it was before.
void save_project(const Document& doc, const std::string& path, const ProjectSaveOptions& options = {});

// The bytes save_project writes (no file involved). Deterministic: the same document and
// pictures give the same bytes.
std::vector<unsigned char> project_bytes(const Document& doc, const ProjectSaveOptions& options = {},
                                         const std::string& source_name = "project");

// The backup file save_project keeps while a save is in progress.
std::string backup_path_for(const std::string& path);

// A key for the depth an estimate would give: the depth settings and the pixels of the photo and
// of the region's matte. Equal keys, equal depth.
std::string depth_key(const DepthSettings& settings, const Image& photo, const Image* matte);

// Writes every entry of a project to `folder` (created if needed) and the document as
// folder/document.json with its strokes inline and its images as files beside it, so that
// `pack` of that JSON gives the project back. Entry names were checked by load_project.
void unpack_project(const Document& doc, const std::filesystem::path& folder);

// The PNG bytes of a project's thumbnail (Thumbnails/thumbnail.png, at most 4 MiB) for a file
// chooser or a recovery list; empty when the file cannot be read as a zip or has none. Reads only
// that entry; never throws.
std::vector<unsigned char> project_thumbnail_png(const std::string& path);

}  // namespace pelt
