// The dual fit: each layer's multiple-scattering factor per fur density bin, fitted to
// path-traced bounces at a sparse grid of the fur's pixels (docs/shading.md).
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "pelt/fibre_scattering.hpp"
#include "pelt/groom.hpp"
#include "pelt/image.hpp"
#include "render/camera.hpp"
#include "render/fibre_shadows.hpp"
#include "render/frame.hpp"
#include "render/ray_scene.hpp"

namespace pelt::rendering {

// What the fit traces: the render's scene and camera, the layers' tables, the fur density
// (fur_density) and, where the render has them, its per-fibre shadows.
struct DualFitScene {
    const Frame& frame;
    const RayScene& rs;
    const Surface& surface;
    const Camera& camera;
    const std::vector<std::shared_ptr<const FibreTable>>& tables;
    const Image& density;
    const FibreShadows* shadows;
};

// Dual: each layer's multiple-scattering factor, fitted to the path-traced reference as a
// function of the fur's density (docs/shading.md). At about kDualProbes camera samples over the
// pixels the hairs pass over (every k-th in raster order, or several samples each when there
// are few), the dual terms before the factor (the lights' and the ambient's) and kDualPaths
// path-traced bounces (render.bounces, black skin) from the same first hit are summed per
// layer and density bin (fur_density, tent weights); a bin's factor is their ratio of
// luminance (the single scattering both share is left out), shrunk toward the layer's overall
// ratio by kDualPrior probes' worth (Marschner's bounces are noisy). A layer with fewer than
// kDualMinProbes hits keeps 1. Deterministic: the probes and their random numbers are fixed,
// the sums are in chunk order.
// Returns kDualScaleBins factors per layer (RenderOptions::dual_scale); adds its rays to probe_rays.
std::vector<float> fit_dual_scale(const DualFitScene& s, std::uint64_t& probe_rays);

}  // namespace pelt::rendering
