// Growing hair: the paper's algorithm (section 2.2-2.3) over the depth surface, then beyond it
// (strokes that comb and erase, clumping, curl, modulation maps, pressure).
//
// Space: x right and y down in photo pixels (pixel centres at i + 0.5), z toward the viewer in
// pixels (the depth). The depth surface is the triangle mesh with a vertex at every pixel centre
// and two triangles per 2x2 block of depth values.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "pelt/bezier.hpp"
#include "pelt/document.hpp"
#include "pelt/image.hpp"
#include "pelt/parallel.hpp"

namespace pelt {

// A control point of a hair: position and radius (half the width), laid out as the FLOAT4
// vertices Embree's curves read.
struct HairPoint {
    float x, y, z, radius;
    friend bool operator==(const HairPoint&, const HairPoint&) = default;
};

// All hairs, as a structure of arrays. Hair h is a chain of segments[h] cubic Bezier segments
// whose control points are points[first[h] .. first[h] + 3 segments[h]] (consecutive segments
// share their end point). About 90 bytes per single-segment hair.
// Arrays of a groom: large, so on huge pages and not zero-filled when resized (pelt/image.hpp).
template <class T>
using HairArray = std::vector<T, detail::PixelAllocator<T>>;

struct Groom {
    HairArray<HairPoint> points;
    HairArray<std::uint32_t> first;        // index of the hair's root point
    HairArray<std::uint8_t> segments;      // cubic segments
    HairArray<std::uint32_t> normal;       // root surface normal, octahedral 2 x 16 bit
    // Linear colour as packed sRGB 8-bit (R | G << 8 | B << 16); root_colour's top byte is the
    // hair's sheen (sheen()), 0 for a hair as grown.
    HairArray<std::uint32_t> root_colour;
    HairArray<std::uint32_t> tip_colour;
    HairArray<std::uint32_t> seed;         // the hair's own random stream; random() derives from it
    HairArray<std::uint16_t> layer;        // index of the document layer
    HairArray<std::uint32_t> source;       // index of the stroke in its layer, kFill for the fill

    static constexpr std::uint32_t kFill = 0xffffffffu;

    std::size_t size() const { return first.size(); }
    std::size_t segment_count() const;
    std::size_t bytes() const;               // memory held by the arrays
    P3 root(std::size_t h) const { const HairPoint& p = points[first[h]]; return {p.x, p.y, p.z}; }
    P3 root_normal(std::size_t h) const;
    float random(std::size_t h) const { return float(seed[h] >> 8) * (1.0f / 16777216.0f); }
    Rgb root_rgb(std::size_t h) const;
    // The share of its layer's white highlight (Kajiya-Kay's primary) the hair keeps, in
    // 1/255 steps: 1 as grown; the colour calibration dims it with the hair's colour where the
    // fur would be brighter than the photo (calibrate_colours), as it raises it back, to 1 at most.
    float sheen(std::size_t h) const { return 1.0f - float(root_colour[h] >> 24) * (1.0f / 255.0f); }
    void set_sheen(std::size_t h, float s);
    Rgb tip_rgb(std::size_t h) const;
    float length(std::size_t h) const;       // arc length
    Cubic segment(std::size_t h, int s) const;
    void clear();
    void append(const Groom& other);
    // Keeps the hairs whose keep[h] is non-zero, in order.
    void filter(const std::vector<std::uint8_t>& keep);
    // The hairs whose keep[h] is non-zero, in order, as a new groom (filter without a whole copy first).
    Groom filtered(const std::vector<std::uint8_t>& keep) const;
    // Keeps the first n hairs (what filter gives for a keep of n ones then zeros, without the copy).
    void truncate(std::size_t n);
    // Room for `hairs` more hairs of `points` more control points, so that appending them does
    // not copy the arrays (the room is address space: the arrays are not zero-filled).
    void reserve_more(std::size_t hairs, std::size_t points);
    friend bool operator==(const Groom&, const Groom&) = default;
};

// Octahedral encoding of unit vectors in 2 x 16 bits (error below 1e-4).
std::uint32_t encode_normal(P3 n);
P3 decode_normal(std::uint32_t e);
std::uint32_t pack_colour(Rgb c);
Rgb unpack_colour(std::uint32_t c);

// The surface hairs grow on: the depth map (1 channel, pixels) as a triangle mesh.
class Surface {
public:
    explicit Surface(const Image& depth);
    int width() const { return w_; }
    int height() const { return h_; }
    float z(int i, int j) const { return depth_->at(i, j); }
    P3 vertex(int i, int j) const { return {float(i) + 0.5f, float(j) + 0.5f, z(i, j)}; }
    // Vertex normal by central differences of the depth (the average of the adjacent faces').
    P3 vertex_normal(int i, int j) const;
    // The mesh's height at image point (x, y) (the triangle it falls in), clamped to the mesh.
    float height_at(float x, float y) const;
    // Unit tangent direction at a point with normal n whose projection on the image is (dx, dy).
    static P3 lift(P3 n, float dx, float dy);

private:
    const Image* depth_;
    int w_, h_;
};

// Per-layer images the groom samples: the matte and the modulation maps (optional, photo size).
struct LayerMaps {
    const Image* matte = nullptr;
    const Image* length = nullptr;
    const Image* density = nullptr;
    // For hair parameters' photo_colour: the albedo the photo shows (RGB, photo size, in [0, 1];
    // layer_albedo in pelt/pipeline.hpp), filled outside the layer's matte from inside it, so a
    // hair takes the colours of the pixels it lies over and never those of what borders the fur.
    const Image* albedo = nullptr;
    // For a fill layer whose direction is LayerDirection::Photo: the photo's orientation field
    // inside the layer's matte (3 channels: the strands' direction x, y, root to tip, and its
    // coherence; photo_orientation_map in pelt/pipeline.hpp). Without it such a layer follows gravity.
    const Image* orientation = nullptr;
};

// The white of a photo for photo_colour without lights: the 99.5th percentile of its luminance (at
// least 1e-3).
float photo_white_level(const Image& photo);

struct GroomOptions {
    float step = 0.02f;                 // Euler step of the particle model (the paper's default)
    float fit_tolerance = 0.05f;        // px: largest distance from the model's curve to its Beziers
    int max_segments = 16;
    std::uint64_t max_hairs = 50'000'000;  // refuse documents that would need more
    // Resident memory the groom may reach, with what later stages reserve below: 0 is 80 % of this
    // machine's physical memory. Hairs are budgeted at the control points they can take (a curly
    // hair up to 3 max_segments + 1), every layer grown so far included.
    std::uint64_t max_bytes = 0;
    std::uint64_t reserved_bytes = 0;       // what the caller needs beside the hairs (render buffers)
    double later_bytes_per_segment = 0;     // what a later stage adds per cubic segment (the render's BVH)
    const TaskControl* control = nullptr;
    // Grow strokes only, for growing a stroke piece by piece as its points come in (the app's live
    // preview), at a cost that follows the new area. With defer_end_cap, the cells beyond the
    // stroke's last point (its round end) are left for the next piece. `grown_cells`, one byte per
    // cell of the surface (row by row; resized and cleared when it has another size), marks the
    // cells an earlier piece of the same stroke grew: they are skipped, and the cells this piece
    // grows are marked. Every cell is then grown once, in the piece where it stops being part of
    // the end, with its nearest point on the stroke (no seams between pieces, no burst of hairs
    // pointing one way where the stroke starts).
    bool defer_end_cap = false;
    std::vector<std::uint8_t>* grown_cells = nullptr;
    // The surface whose triangles' areas set how many hairs each cell grows (null: the one grown
    // on). The evaluation (pelt/evaluation.hpp) grows "the same fur" on two depths: the counts,
    // and so the roots in the picture, of the first; the shape of each.
    const Surface* count_surface = nullptr;
};

// Grows the layer's fill (hairs wherever the matte allows, bent by the layer's gravity) into
// `groom`. Throws ProcessingError before allocating if the hair budget or memory would be exceeded
// (the message gives the numbers).
void grow_fill(Groom& groom, const Layer& layer, std::uint16_t layer_id, const Surface& surface,
               const LayerMaps& maps, const GroomOptions& options = {});

// Applies one stroke: grow adds hairs in the brush footprint, comb redirects the hairs of this
// layer already there, erase removes them. Cost follows the stroke's footprint, not the image.
void apply_stroke(Groom& groom, const Stroke& stroke, std::uint32_t stroke_index, const Layer& layer,
                  std::uint16_t layer_id, const Surface& surface, const LayerMaps& maps,
                  const GroomOptions& options = {});

// The hair parameters a hair of `layer` with this Groom::source was grown with (a stroke's, or the
// layer's defaults for the fill).
const HairParams& grown_with(const Layer& layer, std::uint32_t source);

// Expected number of hairs a stroke's growth adds (for budgets and the app's previews).
double estimate_stroke_hairs(const Stroke& stroke, const Surface& surface, const LayerMaps& maps);

// Distance from (x, y) to the polyline through `pts` (one point: to it; none: infinity).
float distance_to_polyline(const std::vector<StrokePoint>& pts, float x, float y);

// The stroke's points as used: smoothed by its smoothing amount and resampled to a spacing of
// a quarter of the radius (at least 1 px).
std::vector<StrokePoint> prepare_stroke_points(const Stroke& stroke);

// Every visible layer of the document: its fill (fill mode) and then its strokes in order.
// `maps` holds one entry per document layer.
Groom groom_layers(const Document& doc, const Surface& surface, const std::vector<LayerMaps>& maps,
                   const GroomOptions& options = {});

// Bytes a groom of `hairs` hairs with `points` control points holds (Groom::bytes() of it).
std::uint64_t groom_bytes_for(std::uint64_t hairs, std::uint64_t points);
// The resident memory budget `options` allow: max_bytes, or 80 % of the physical memory.
std::uint64_t memory_budget(const GroomOptions& options);
// 80 % of the physical memory, or of the address-space limit (ulimit -v) when that is lower: the
// budget every command checks its peak against before it allocates.
std::uint64_t machine_memory_budget();

// The clump a hair was drawn toward: an id of its clump's guide, the same for every hair of the
// clump and distinct between a layer's clumps (ids of different layers or strokes may repeat),
// or -1 for a hair grown without clumping. The USD export's primvars:pelt:clumpId.
std::int32_t hair_clump_id(const Document& doc, const Groom& groom, std::size_t hair);

}  // namespace pelt
