// The plate's optics ("matching the plate", docs/rendering.md): what the camera and the encoding did to the
// photo, measured from the photo itself, and the same given to the rendered fur, so that it is no
// sharper, no cleaner and no more colourful in its fine detail than the picture it sits in. What a
// compositor does to CG before it passes (docs/rendering.md, "Matching the plate").
#pragma once

#include <cstddef>
#include <cstdint>

#include "pelt/image.hpp"

namespace pelt {

struct PixelRegion;

struct PlateOptics {
    // The Gaussian sigma (px) of the photo's luma at its sharpest edges, the pixel's own sampling
    // included: a perfectly focused, perfectly sampled edge gives sqrt(1/12) = 0.29. 0: unknown
    // (too few edges), which leaves the fur's sharpness as rendered.
    float blur_px = 0;
    // The sigma (px) of its colour (CbCr) edges beyond its luma's, in quadrature: a JPEG's halved
    // chroma gives about 0.6-0.9; 0: colour as sharp as luma (or unknown).
    float chroma_blur_px = 0;
    // The std of the photo's grain, in sRGB-encoded values in [0, 1], of its luma and of its Cb and
    // Cr (BT.601), measured over its flattest pixels.
    float grain = 0, chroma_grain = 0;
    std::size_t edges = 0, chroma_edges = 0, flat = 0;  // pixels each was measured over
    bool measured() const noexcept { return edges > 0 || flat > 0; }
    friend bool operator==(const PlateOptics&, const PlateOptics&) = default;
};

// Measures `photo` (linear RGB or premultiplied RGBA). The sharpness from its strongest edges
// where `focus` (1 channel, its size) is at least 0.5, or everywhere without one (pass the fur's
// region: the plane the camera focused on is the animal's, not its background's); the grain from
// the flattest pixels of the whole picture.
PlateOptics measure_plate(const Image& photo, const Image* focus = nullptr);

// How sharp the renderer's fur measures by measure_plate's edges: its pixel filter is a tent of
// radius 1 (sigma 0.41 px), but its sharpest edges inside a pelt are the borders of strands a
// pixel or two wide, which measure 0.37-0.66 px on the photos of docs/fidelity.md.
constexpr float kRenderEdgeSigma = 0.6f;
// The Gaussian sigma (px) the fur needs to reach the plate's luma sharpness, in quadrature
// beyond kRenderEdgeSigma; 0 where the render is already as soft.
float plate_luma_sigma(const PlateOptics& plate);
// The pixels around a region that match_plate reads: the render must have rendered them.
int plate_margin(const PlateOptics& plate);

// Gives the fur of a render the plate's optics over `region`: its colour (not its coverage, so
// the photo behind the fur is not blurred) blurred by the plate's sharpness, its chroma by the
// plate's colour resolution, and the plate's grain added in sRGB-encoded values, in proportion to
// the fur's coverage. `fur` (premultiplied RGBA) must hold the whole render's values over the
// region grown by plate_margin (clipped to the picture); only the region changes, in `fur` and
// by the same amount in `composite`. Every pixel's result depends only on the fur around it and
// its own position (the grain is a fixed field, like the photo's own), so a region is bit for
// bit the whole picture's.
void match_plate(Image& fur, Image& composite, const PixelRegion& region, const PlateOptics& plate);

}  // namespace pelt
