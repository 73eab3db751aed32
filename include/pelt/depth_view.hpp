// Views of a depth map for the artist: the surface lit by one light, as the paper's figures show
// it, and the same surface seen from a skewed angle, so its relief can be judged.
#pragma once

#include "pelt/image.hpp"

namespace pelt {

struct ShadedViewSettings {
    // Direction toward the light in image space: x right, y down, z toward the viewer.
    float light_x = -0.55f, light_y = -0.6f, light_z = 0.58f;
    float albedo = 0.8f;
    float ambient = 0.06f;
    float background = 0.02f;  // linear grey outside the matte
};

// Surface normals of a depth map (pixels, z toward the viewer) by central differences, as an
// RGB image of unit vectors (x right, y down, z toward the viewer).
Image depth_normals(const Image& depth);

// The depth map as a Lambertian grey surface lit by one directional light. Linear RGBA.
Image shaded_depth(const Image& depth, const Image* matte = nullptr, const ShadedViewSettings& settings = {});

struct SkewedViewSettings {
    float yaw_deg = -28.0f;    // turn about the vertical axis
    float tilt_deg = 48.0f;    // tip the top of the picture away from the viewer
    float depth_scale = 1.0f;  // exaggerate (> 1) or flatten (< 1) the relief in this view only
    int max_size = 1600;       // longer side of the output, pixels
    int max_mesh_vertices = 1'000'000;  // the depth is sampled every few pixels beyond this (a quick view: fewer)
    ShadedViewSettings light;  // the light, in view space
};

// The depth surface rendered from a skewed orthographic viewpoint by a small z-buffered triangle
// rasteriser, textured with `photo` (linear RGBA, optional) or grey, and lit. Only the matte's
// region (matte >= 0.5) is drawn when a matte is given. Linear RGBA, aspect of the input.
Image skewed_depth(const Image& depth, const Image* photo = nullptr, const Image* matte = nullptr,
                   const SkewedViewSettings& settings = {});

}  // namespace pelt
