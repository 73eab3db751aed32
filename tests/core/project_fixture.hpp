// Shared by the project tests: a small document with a photo, a matte and strokes, and a raw zip
// writer for crafting broken and hostile project files.
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "pelt/document.hpp"
#include "test_support.hpp"

namespace pelt::test {

using Bytes = std::vector<unsigned char>;

// Writes photo.png (w x h noise-and-gradient) and matte.png (a disc) into `dir` and returns a
// document with a fill layer (the matte) and a strokes layer with two strokes.
Document make_project_document(const TempDir& dir, int w = 96, int h = 64);

Bytes read_bytes(const std::string& path);
void write_bytes(const std::string& path, const Bytes& b);
Bytes text_bytes(const std::string& s);

struct ZipEntry {
    std::string name;
    Bytes data;
    bool deflate = false;
};
// A zip with exactly these entries, in this order (libzip; names are not checked).
Bytes make_zip(const std::vector<ZipEntry>& entries);
// The entries of a zip, in order.
std::vector<ZipEntry> unzip(const Bytes& zip);

// Replaces every occurrence of `from` by `to` (same length) in the bytes.
void patch_bytes(Bytes& b, const std::string& from, const std::string& to);

}  // namespace pelt::test
