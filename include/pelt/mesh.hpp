// Triangle meshes for the evaluation (docs/evaluation.md): read from OFF or OBJ, and rendered in
// the photo's orthographic view (Embree triangles) as a picture with its ground-truth depth.
#pragma once

#include <array>
#include <cstdint>
#include <istream>
#include <string>
#include <vector>

#include "pelt/bezier.hpp"
#include "pelt/image.hpp"

namespace pelt {

struct Mesh {
    std::vector<P3> vertices;
    std::vector<std::array<std::uint32_t, 3>> triangles;
};

// Reads an OFF (".off") or Wavefront OBJ (".obj": v and f lines; polygons of 3 to 1000 vertices as
// fans; negative indices count back) mesh. Throws InputError naming the file and the line at
// fault; refuses a file over `max_bytes` before reading it, and more than `max_triangles`
// triangles as they are counted, before they are stored.
Mesh read_mesh(const std::string& path, std::size_t max_triangles = 5'000'000, std::uint64_t max_bytes = 512'000'000);
// The same from a stream of `bytes` bytes; `name` (its extension picks the format) is for messages.
Mesh read_mesh(std::istream& in, std::uint64_t bytes, const std::string& name, std::size_t max_triangles = 5'000'000);

// Throws InputError naming `path` unless the evaluation's front view can show the mesh: its faces
// cover at least 0.5 % of the picture (not all on a point or line, not edge-on), at most 64 times
// over (not stacked or repeated copies, which every ray would test), and it is at most 16 times
// deeper than it is wide.
void check_mesh_view(const Mesh& mesh, const std::string& path);

// How much of the picture the mesh can cover seen from the front (along -z): the summed area of
// its faces projected on the x-y plane over the square of its larger x-y extent, which the view
// fits into the picture (overlapping faces count twice, so this bounds the coverage from above).
// 0 for a mesh whose vertices all lie on one point or line, or a flat mesh seen edge-on.
double front_coverage(const Mesh& mesh);

enum class Material { Lambert, Blinn, Phong };
const char* to_string(Material m);

// The view: the mesh's x (right) and y (up) fitted into a size x size picture with a margin,
// seen along -z by an orthographic camera; one light from `light` (toward it, in the picture's
// space); white albedo.
struct MeshView {
    int size = 512;
    float margin = 0.08f;                 // of the picture's side, on each side
    std::array<float, 3> light{-0.4f, -0.5f, 0.77f};  // image space: x right, y down, z toward the viewer
    float ambient = 0.05f;
    float albedo = 0.75f;
    std::array<float, 3> tint{1.0f, 1.0f, 1.0f};  // the diffuse colour: albedo times this, per channel (the highlight stays white)
    float specular = 0.35f;               // Blinn and Phong
    float blinn_exponent = 40.0f;         // (n . h)^e
    float phong_exponent = 10.0f;         // (r . v)^e: the same highlight size as Blinn's 40
    int samples = 4;                      // per pixel side: samples^2 rays per pixel
    // The mesh's depth (toward the viewer) times this: below 1 a bas-relief of it, flatter in its
    // depth and its shading alike, the kind of surface depth from luminance is meant for (the
    // paper's section 3: reliefs of a photographed object). In (0, 4].
    float relief = 1.0f;
};

struct MeshPicture {
    Image colour;  // linear RGBA (alpha: the mesh's coverage)
    Image depth;   // 1 channel, pixels toward the viewer above the mesh's farthest visible point; 0 outside
    Image matte;   // 1 channel: where the mesh is (coverage >= 0.5 gives 1)
};
MeshPicture render_mesh(const Mesh& mesh, Material material, const MeshView& view = {});

}  // namespace pelt
