// Exporting a groom as USD (text .usda) for Houdini, Blender, Maya-USD and Omniverse: one
// BasisCurves prim per document layer under a default prim, the hairs' own cubic Bezier control
// points, per-vertex widths and colours, per-strand primvars, and the photo's camera, so the curves
// line up with the plate. The mapping is specified in docs/file-format.md ("USD grooms").
#pragma once

#include <cstdint>
#include <string>

#include "pelt/atomic_file.hpp"
#include "pelt/document.hpp"
#include "pelt/groom.hpp"

namespace pelt {

struct UsdExportOptions {
    // Scene units are the photo's pixels; this says how long one is (the stage's metersPerUnit).
    // A photo has no scale of its own: the default makes a pixel a millimetre.
    double meters_per_unit = 0.001;
    std::string photo_name;  // recorded on the camera (pelt:photo), e.g. the photo's file name
};

// Writes `groom` (grown from `doc`, on a photo of width x height pixels) as USD text. Coordinates:
// X = x, Y = height - y, Z = z (x right, y up, z toward the viewer: right-handed, Y up), in pixels.
// Throws UsageError for a groom whose layers the document does not have. Atomic, and refuses
// before writing a file larger than its folder's free space.
void write_usd_file(const std::string& path, const Groom& groom, const Document& doc, int width, int height,
                    const UsdExportOptions& options = {});
void write_usd_file(AtomicFile& file, const Groom& groom, const Document& doc, int width, int height,
                    const UsdExportOptions& options = {});

}  // namespace pelt
