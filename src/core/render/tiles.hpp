// TileRenderer: the camera's samples of one tile of the picture and what becomes of them: each
// sample's hit and light (Camera, FibreRadiance or Lighting), the photo's shadow where it is
// traced per sample, and the pixels' filter (splatting each sample to the neighbours its tent
// reaches, or each pixel drawing its own through its tent), handed to the Compositor.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "pelt/fibre_scattering.hpp"
#include "render/camera.hpp"
#include "render/compositor.hpp"
#include "render/fibre_radiance.hpp"
#include "render/fibre_shadows.hpp"
#include "render/frame.hpp"
#include "render/lighting.hpp"
#include "render/ray_scene.hpp"
#include "render/sampling.hpp"

namespace pelt::rendering {

// The pixels a worker renders at a time: big enough that the ring of pixels a splatting tile
// samples around itself costs few rays (about 6 %), small enough to share the work out.
constexpr int kTile = 32;

// What a tile traced.
struct TileCounts {
    std::uint64_t primary = 0, shadow = 0, samples = 0;
};

// What the tiles trace and shade with, built once per render.
struct TileScene {
    const RayScene& rs;
    const Surface& surface;
    const Camera& camera;
    const CameraHits& hits;
    FibreRadiance& radiance;
    const std::vector<std::shared_ptr<const FibreTable>>& tables;
    const std::vector<float>& dual_scale;  // the factors the render uses
    const Image& density;                  // fur_density, or empty
    const FibreShadows* shadows;           // per-fibre shadows, or null
};

class TileRenderer {
public:
    // `splat`: each sample shared by the tent filter's weights with the neighbours it reaches.
    TileRenderer(const Frame& frame, const TileScene& scene, const PixelSampler& sampler, const Compositor& compositor, bool splat);

    int tiles_x() const { return (f_.width + kTile - 1) / kTile; }
    std::size_t tiles() const { return std::size_t(tiles_x()) * std::size_t((f_.height + kTile - 1) / kTile); }
    // Renders tile t's pixels inside the frame's region (any thread; each tile writes its own pixels).
    TileCounts render(std::size_t t) const;

private:
    struct Box {
        int x0, y0, x1, y1;  // the tile's pixels inside the region, [x0, x1) x [y0, y1)
    };
    void splat_tile(const Box& b, Lighting& lighting, TileCounts& n) const;
    void lattice_tile(const Box& b, Lighting& lighting, TileCounts& n) const;
    // One camera sample s of pixel (x, y) at (px, py): the colour it sees and the light it lets
    // through to the photo (`trans`). Its random numbers and its hit depend on the pixel and the
    // sample's number alone; `store` says whether this tile owns the pixel's hits (the kept
    // camera hits are written by their owner only: a neighbour's splatting tile traces its own copy).
    Rgb trace_sample(Lighting& lighting, int x, int y, int s, float px, float py, float light_rot, Rng& rng, bool store,
                     TileCounts& n, float& trans) const;
    // The fur's shadow on the photo under sample s of pixel (x, y) at (px, py), traced toward one
    // light picked in proportion to its light on the surface there (lw: scratch per light).
    float sample_photo_shadow(int x, int y, int s, float px, float py, float trans, float light_rot, Rng& rng,
                              std::vector<float>& lw, TileCounts& n) const;

    const Frame& f_;
    TileScene sc_;
    const PixelSampler& sampler_;
    const Compositor& comp_;
    bool splat_;
    // Per pixel, what its holdouts say (a hash of every layer's value there), when splatting
    // with holdouts: a sample is shared only with pixels that say the same, so a pixel a holdout
    // covers stays the photo.
    std::vector<std::uint64_t> holdout_key_;
};

}  // namespace pelt::rendering
