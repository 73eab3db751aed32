// The final render: hairs as Embree flat Bezier ribbons seen from the photo's own viewpoint, shaded
// (Kajiya-Kay/Banks, Marschner or Chiang), lit by the lights of the photo's background and manual
// lights, shadowed through semi-transparent hair, and composited over the photo (paper section 2.4).
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "pelt/fibre_scattering.hpp"
#include "pelt/groom.hpp"
#include "pelt/image.hpp"
#include "pelt/lighting.hpp"
#include "pelt/parallel.hpp"
#include "pelt/plate.hpp"

namespace pelt {

enum class ShadingModel { KajiyaKay, Marschner, Chiang };
class RenderReuse;
struct RenderResult;
namespace rendering {
class SceneSource;
}
ShadingModel shading_model_from_name(const std::string& name);  // throws UsageError

// A rectangle of pixels of the whole picture (x, y its top-left corner); empty: all of them.
struct PixelRegion {
    int x = 0, y = 0, width = 0, height = 0;
    bool empty() const noexcept { return width <= 0 || height <= 0; }
    bool contains(int px, int py) const noexcept { return px >= x && py >= y && px < x + width && py < y + height; }
    friend bool operator==(const PixelRegion&, const PixelRegion&) = default;
};

struct RenderOptions {
    int samples_per_pixel = 16;   // stratified, tent pixel filter (radius 1 px)
    // true (default): each pixel's samples are stratified over the pixel and shared, by the tent's
    // weights, with the neighbours it reaches (about 2.25 times the samples behind each pixel for
    // the same rays); false, or on a lattice (pixel_step > 1), or with the photo's shadow traced
    // per sample: each pixel draws its own samples through its tent. The same filter either way.
    bool share_samples = true;
    std::uint64_t seed = 1;
    float min_width = 0.5f;       // px: thinner hairs are widened to this and made more transparent
    bool shadows = true;          // hair onto hair and onto the surface under it
    bool shadow_on_photo = true;  // darken the photo under the fur by the fur's shadow
    // Where the photo may take the fur's shadow (1 channel, the photo's size, in [0, 1]: the share
    // of the shadow a pixel takes; 0: none); null: everywhere. The pipeline passes each layer's matte grown by its longest hair
    // (shadow_receivers in pelt/pipeline.hpp), so leaves in front of an animal and the ground far
    // from it stay exactly the photo.
    const Image* shadow_receivers = nullptr;
    // Where the photo already shows the animal (1 channel, the photo's size; >= 0.5 inside): the
    // pipeline passes the union of the layers' mattes. Outside it, the photo takes the shadow only
    // of the hairs that reach past it: what the hairs over the old outline would cast, the
    // animal's own fur cast in the photo already. Null: every hair shadows. (Smooth shadow walks
    // only: single scattering with stochastic_shadows counts every hair.)
    const Image* shadow_outline = nullptr;
    int max_layers = 24;          // hair hits composited per sample before giving up
    // Light scattered from hair to hair (pelt/fibre_scattering.hpp): Dual (default) adds the dual
    // scattering approximation to single scattering; Path traces the bounces (the reference: slow,
    // noisy at low sample counts); Single leaves multiple scattering out.
    Scattering scattering = Scattering::Dual;
    // Path: the most scattering events after the first hit (Russian roulette after the third).
    int bounces = 8;
    // Adaptive sampling (the shared-sample render): above 0, a pixel takes spp / 2 samples first
    // and from their spread as many more, up to 4 spp, as bring the standard error of its mean
    // down to this, in sRGB luma (0-1); 0: every pixel takes spp.
    float noise_threshold = 0.0f;
    // The rig whose lights' relative brightness the fur's shadow on the photo is weighted by, when
    // it has the render's light directions (else the render's own rig): the colour calibration's
    // passes scale every light alike, and the unscaled rig keeps their shares the same bits, so
    // the map made in the first pass serves every pass and the render after them (a region, making
    // its own, gets the same values).
    const LightRig* share_rig = nullptr;
    // The same as a share of the photo's fine detail (photo_fine_detail over the fur's mattes, or
    // where the fur reaches): render_scene sets noise_threshold from it where that is 0 (the
    // document's render.noise_threshold), so the fur is rendered to the noise its plate's own
    // texture hides.
    float noise_share = 0.0f;
    // Dual: each layer's multiple-scattering terms (the dual scattering terms and the ambient's)
    // scaled by factors fitted to path-traced bounces at a sparse set of the render's own first
    // hits, as a function of the fur's density (fit_dual; docs/shading.md):
    // Zinke's fixed density factors, made to follow the groom. `dual_scale` given (kDualScaleBins entries per layer,
    // > 0) skips the fit and uses it (the calibration's later passes reuse the first's); empty
    // with fit_dual off: 1 (Zinke's factors as they are).
    bool fit_dual = true;
    std::vector<float> dual_scale;
    // Path: the albedo of the skin under the fur (linear RGB or RGBA, the photo's size), which bounce
    // rays reaching the depth surface reflect diffusely; null: the skin is black.
    const Image* surface_albedo = nullptr;
    // Single only: how much of a hair's opacity blocks light in shadow rays. Below 1 a hair lets some
    // light through, standing in for the light fur scatters on: dense light fur stays bright inside
    // instead of going black under its top layer. Dual and path use the hairs' own opacity (the
    // scattered light is computed, not stood in for).
    float shadow_opacity = 0.5f;
    // Shadow rays through hair: false (default) accumulates the transmittance of every hair in the
    // way (smooth, no noise); true samples it as 0/1 by stochastic transparency (faster, grainy;
    // single scattering only: dual and path count the hairs in the way, which needs the smooth walk).
    bool stochastic_shadows = false;
    // At each hair hit: true shades every light with its own shadow ray; false (default) picks one
    // light per sample in proportion to its expected contribution (faster, noisier at low spp).
    bool all_lights = false;
    // Dual and single scattering with smooth shadows: true (default) traces each hair segment's
    // walk toward every light at three points once and interpolates it along the fibre for every
    // camera hit (smooth self-shadowing, every light at every sample, no shadow ray per sample);
    // false traces the shadow rays of every sample (the reference it approximates).
    bool fibre_shadows = true;
    // One shading model per document layer (index = Groom::layer); missing entries use the first,
    // an empty list Kajiya-Kay.
    std::vector<ShadingModel> layer_models;
    std::vector<ShadingParams> layer_shading;   // per layer; missing entries use the defaults
    std::vector<std::uint8_t> layer_undercoat;  // per layer: render a diffuse undercoat under its fur
    // Per layer (Layer::holdout; missing or null: none): 1 channel, the photo's size, in [0, 1],
    // where something in the photo lies in front of the layer's fur. A camera ray sees the fur
    // there with probability 1 - holdout (its opacity scaled), so the photo shows instead; the fur
    // still shadows and scatters light onto other hairs.
    std::vector<const Image*> layer_holdout;
    // Only these pixels are rendered (the rest of the result stays empty: fur 0, shadow 1,
    // composite 0); each is bit for bit the whole render's: every pixel's samples come from its
    // own seed, and what is fitted over the picture (the dual fit's probes, the undercoat, the
    // receivers) is still fitted over all of it. Empty: every pixel. Must lie inside the picture.
    PixelRegion region;
    // Match the plate (pelt/plate.hpp): the fur gets `plate`'s sharpness, colour resolution and
    // grain, over the region (the pixels around it are rendered for the blur and dropped). Only
    // with pixel_step 1: the colour calibration's passes compare means, which it leaves alone.
    // render_scene measures `plate` from the photo when it is not given (PlateOptics::measured).
    bool match_plate = false;
    PlateOptics plate;
    // Only the pixels of the region with x % pixel_step == 0 and y % pixel_step == 0 (x and y in
    // the whole picture) are rendered, each bit for bit the whole render's without share_samples
    // (with it, the whole render's estimate of the same filter); the others
    // stay empty as outside the region. The colour calibration's cheap passes on big pictures
    // (ColourCalibration::pixel_step). Must be >= 1.
    int pixel_step = 1;
    // The groom being rendered, lent to the render: its points are widened in place and traced
    // from its own buffer instead of a copy, 16 bytes a control point less (2 GB at 32 M hairs),
    // and its radii as grown (kept, 4 bytes a control point) are put back when the render ends or
    // throws. The pixels are the same; nothing may read the groom while it renders. Ignored unless
    // it is the groom passed to render().
    Groom* scratch_groom = nullptr;
    // Keeps what the render builds from the hairs' shapes for the next render of the same groom
    // (RenderReuse): null, every render builds its own.
    RenderReuse* reuse = nullptr;
    const TaskControl* control = nullptr;
};

// What a render builds from the hairs' shapes and the depth (Embree's scene and BVH, the fur's
// density), kept between renders of the same groom whose colours, lights or samples change but
// whose points do not: the colour calibration's passes and the render after them. The first render
// given it (RenderOptions::reuse) builds into it; the next ones with the same groom, depth and
// minimum width reuse it; another groom, depth or width builds again. The pixels are bit for bit
// those of renders without it. A groom lent to it (RenderOptions::scratch_groom) stays widened in
// place until clear() or the RenderReuse goes, and its points must not change meanwhile.
class RenderReuse {
public:
    RenderReuse();
    ~RenderReuse();
    RenderReuse(const RenderReuse&) = delete;
    RenderReuse& operator=(const RenderReuse&) = delete;
    void clear();  // drops what is kept; a lent groom's radii are put back
    bool holds(const Groom& groom) const noexcept;
    int builds() const noexcept { return builds_; }  // the scenes built into it so far

private:
    friend class rendering::SceneSource;  // src/core/render/reuse.hpp: what is kept, and how it is found
    struct State;
    std::unique_ptr<State> state_;
    int builds_ = 0;
};

struct RenderResult {
    Image composite;  // RGBA: the fur over the photo (linear, premultiplied)
    Image fur;        // RGBA: the fur alone (premultiplied)
    Image shadow;     // 1 channel: the factor applied to the photo (1: no fur shadow)
    std::uint64_t primary_rays = 0, shadow_rays = 0;
    // The camera samples the region's pixels took (adaptive sampling: their mean over spp says
    // how much of the budget it spent).
    std::uint64_t camera_samples = 0;
    // Dual: the multiple-scattering factor each layer was rendered with (fitted or given), and the
    // probe's share of the rays.
    std::vector<float> dual_scale;
    std::uint64_t probe_rays = 0;
    bool plate_matched = false;  // the fur was given `plate`'s optics (RenderOptions::match_plate)
    PlateOptics plate;
    double seconds = 0;  // the render itself
    // render_scene's colour calibration before it (0 and 0: none): what a caller timing the whole
    // wait adds to `seconds`.
    double calibration_seconds = 0;
    int calibration_passes = 0;
    std::size_t embree_bytes = 0;  // BVH and render buffers, measured by Embree's memory callback
};

// The dual fit's bins per layer: the number of hair layers over the hit's pixel (projected hair
// area per pixel area, blurred over a few pixels) at 2^(b - 2), b = 0 .. 7, interpolated linearly
// in log2 between them.
constexpr int kDualScaleBins = 8;

// What a render holds beside the groom, for the hair budget (GroomOptions): per cubic segment its
// vertex copy, opacities and BVH share, per pixel its buffers and the depth mesh with its BVH.
// Measured with embree_bytes on the examples (cat 131, dog 104 B a segment; 68 B a pixel with no
// hairs), with a margin.
constexpr double kRenderBytesPerSegment = 160.0;
inline std::uint64_t render_buffer_bytes(int width, int height) {
    return std::uint64_t(width > 0 ? width : 0) * std::uint64_t(height > 0 ? height : 0) * 96u;
}

// Renders `groom` grown on `depth` over `photo` (linear premultiplied RGBA, depth's size).
// Deterministic for a seed whatever the thread count. Throws CancelledError when cancelled.
RenderResult render(const Image& photo, const Image& depth, const Groom& groom, const LightRig& lights,
                    const RenderOptions& options = {});

// The region's pixels of a whole-picture result (every image cropped), for writing a region.
RenderResult crop_result(const RenderResult& result, const PixelRegion& region);

// Raw Embree throughput on the render's own scene: primary rays only (rtcIntersect1, one per pixel
// sample, no shading), for comparing with the renderer's rays per second. A groom lent in
// options.scratch_groom is traced in place as render() does.
struct RayBenchmark {
    std::uint64_t rays = 0;
    double seconds = 0;
};
RayBenchmark trace_primary_only(const Image& depth, const Groom& groom, const RenderOptions& options = {});

}  // namespace pelt
