// Exporting a groom for other tools: Cem Yuksel's binary HAIR format and pbrt-v4 curve shapes.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "pelt/atomic_file.hpp"
#include "pelt/groom.hpp"

namespace pelt {

struct HairExportOptions {
    int samples_per_segment = 8;  // HAIR stores polylines: each cubic becomes this many line pieces
};

// Writes the groom as a HAIR file (cyhair): per-strand segment counts, points, per-point thickness
// and colour. Points are in pixels with y flipped to point up (x right, y up, z toward the viewer:
// right-handed, y-up as most 3D tools expect); colours are linear RGB fading root to tip. Atomic.
// Refuses, before writing, a file larger than its folder's free space.
void write_hair_file(const std::string& path, const Groom& groom, const HairExportOptions& options = {});
// Into an AtomicFile the caller publishes (pelt/atomic_file.hpp).
void write_hair_file(AtomicFile& file, const Groom& groom, const HairExportOptions& options = {});

// A HAIR file read back (all arrays expanded to one entry per point or strand).
struct HairFile {
    std::uint32_t strands = 0, points = 0;
    std::vector<std::uint16_t> segments;  // per strand
    std::vector<float> xyz;               // 3 per point
    std::vector<float> thickness;         // per point
    std::vector<float> rgb;               // 3 per point
    std::string info;
};

// Reads a HAIR file; throws InputError for a malformed one. Arrays the file leaves out are filled
// from its defaults.
HairFile read_hair_file(const std::string& path);

// Writes the groom as pbrt-v4 scene text: one `Shape "curve"` per hair ("flat" ribbons, Bezier
// basis, width0 at the root and width1 at the tip) inside an attribute block with a "hair" material
// of the hair's mean colour. Coordinates are Pelt's (x right, y down, z toward the viewer: pbrt's
// left-handed space), with a header comment giving a matching orthographic camera. Atomic.
void write_pbrt_file(const std::string& path, const Groom& groom, int image_width, int image_height);
void write_pbrt_file(AtomicFile& file, const Groom& groom, int image_width, int image_height);

}  // namespace pelt
