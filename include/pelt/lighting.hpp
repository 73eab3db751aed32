// Lights for the fur: estimated from the photo's background, given by hand, or both.
//
// The automatic lights follow the fur paper ("Rendering fur directly into images", Computers &
// Graphics 2010), which lights the fur with the photo's own background as Khan, Reinhard, Fleming
// and Buelthoff do ("Image-based material editing", SIGGRAPH 2006): the pixels around the object
// are taken as the environment seen from the object, the object's hole is filled, and the
// environment is cut into a few directional lights by the median cut algorithm of Debevec ("A
// median cut algorithm for light probe sampling", SIGGRAPH 2005 poster / technical report), or by
// variance-minimising cuts in the manner of Viriyothai and Debevec ("Variance minimization light
// probe sampling", SIGGRAPH 2009 poster). docs/lighting.md has the diagrams and figures.
//
// Conventions (the renderer relies on these):
//  - Directions are unit vectors TOWARD the light, in image space: x right, y down (so "up" is
//    -y), z toward the viewer. A light with direction (0, 0, 1) sits at the camera.
//  - Light::colour is the light's irradiance on a surface facing it: for an environment region R,
//    colour = sum over R of radiance x solid angle (linear RGB x steradians). A renderer that
//    computes  L_out = f(l, v) * colour * max(0, n . l)  with a BRDF f (1/sr) gets the radiance the
//    photo's environment would give: a white Lambertian surface (f = 1/pi) reflects
//    sum_i colour_i max(0, n . l_i) / pi, i.e. radiance 1 under an environment of uniform radiance 1
//    (the furnace test).
//  - LightRig::ambient is the radiance of a uniform environment added on top of the lights
//    (unshadowed): a diffuse surface of albedo a reflects a * ambient; in general add
//    ambient * (the BRDF's directional albedo). Its energy is 4 pi ambient, so the total energy of
//    a rig is  sum_i colour_i + 4 pi ambient  (rig_energy).
//  - Lat-long (equirectangular) environment maps: W x H pixels, column c at longitude
//    phi = 2 pi (c + 0.5) / W - pi, row r at polar angle theta = pi (r + 0.5) / H from "up";
//    direction (sin theta sin phi, -cos theta, -sin theta cos phi): the map's centre (phi = 0,
//    theta = pi / 2) looks INTO the scene (-z, the camera's view direction), its left and right
//    edges (phi = +-pi) toward the viewer (+z), its top row up (-y).
#pragma once

#include <vector>

#include "pelt/bezier.hpp"
#include "pelt/document.hpp"
#include "pelt/image.hpp"

namespace pelt {

struct Light {
    P3 direction{0, 0, 1};  // unit, toward the light (image space)
    Rgb colour;             // irradiance on a surface facing the light: sum of radiance x solid angle
    // A light the artist added on top of the photo's own (LightMode::Both's manual lights): it
    // brightens what it lights. What is solved from the photo (the albedo fur takes from it, the
    // lights' calibration, the colour calibration's passes) leaves it out: the photo was not lit
    // by it (photo_lights).
    bool added = false;
    friend bool operator==(const Light&, const Light&) = default;
};

struct LightRig {
    std::vector<Light> lights;  // brightest (luminance) first for estimated lights
    Rgb ambient;                // radiance of a uniform environment added to the lights
    // The photo showed (almost) no background to estimate lights from: the rig is neutral_lights.
    bool neutral = false;
    friend bool operator==(const LightRig&, const LightRig&) = default;
};

// Sum of the lights' colours plus 4 pi x ambient (per channel): the rig's total energy.
Rgb rig_energy(const LightRig& rig);
// The lights the photo was lit by: `rig` without its added lights (Light::added).
LightRig photo_lights(const LightRig& rig);
bool has_added_lights(const LightRig& rig);

// ---------------------------------------------------------------------------------------------
// The photo's background as an environment map.

struct EnvironmentOptions {
    int width = 256;              // lat-long map of width x width / 2; a multiple of 4 in 8..8192
    // How much of the hemisphere the camera sees (behind the object) the photo covers: its columns
    // span `fov_x_deg` of longitude around the view direction, its rows `fov_y_deg` of polar angle
    // around the horizon. 180 x 180 (default): the photo is the whole hemisphere, left edge at -x,
    // right edge at +x, top row straight up, bottom row straight down. Smaller angles leave a
    // border that is filled.
    float fov_x_deg = 180.0f;     // (0, 180]
    float fov_y_deg = 180.0f;     // (0, 180]

    // Throws UsageError naming the first bad value.
    void validate() const;
};

// Direction (unit, image space, toward the light) of the lat-long map position (u, v) in [0, 1]^2
// (u = (column + 0.5) / W, v = (row + 0.5) / H).
P3 latlong_direction(float u, float v);

// The direction the environment mapping gives photo position (x, y) in pixels (0, 0 the photo's
// top-left corner; pixel centres at + 0.5) of a photo of photo_width x photo_height. It lies on
// the hemisphere behind the object (z <= 0), where the camera saw that pixel; the mirrored
// direction (x, y, -z) carries the same radiance (see background_environment).
P3 photo_direction(int photo_width, int photo_height, float x, float y, const EnvironmentOptions& options = {});

// 1 where no matte covers the pixel (every matte < 0.5), else 0: "outside every fur matte".
// The mattes are 1-channel images of one size; throws UsageError if none is given or sizes differ.
Image background_from_mattes(const std::vector<const Image*>& mattes);

// The photo's background as a lat-long environment map of linear radiance, 3 channels
// (width x width / 2).
//  - `photo`: 1 (grey), 2 (grey + alpha), 3 (RGB) or 4 (premultiplied RGBA) channels, linear.
//    Alpha weighs the pixels (so the map holds un-premultiplied radiance); negative and
//    non-finite values count as 0.
//  - `background`: optional 1-channel plane of the photo's size; pixels where it is >= 0.5 are
//    background, the rest (the object, the fur) is a hole. Null: every pixel is background.
//  - The photo is laid on the hemisphere behind the object (z <= 0) by photo_direction: its
//    columns linear in longitude, its rows linear in polar angle (an equirectangular 180 x 180
//    degree view by default), box-filtered down onto the map. The hemisphere toward the viewer,
//    which the camera cannot see, is its mirror image (x, y, z) -> (x, y, -z), after Khan et al.
//  - The object's hole and any direction the photo does not cover are filled by push-pull
//    interpolation (a pyramid of box-averaged known pixels, pulled up to 1 x 1 and pushed back
//    down bilinearly into the unknown pixels; Gortler et al. 1996): smooth, deterministic, no
//    colour from the object leaks in. With no background pixel at all the map is black.
Image background_environment(const Image& photo, const Image* background, const EnvironmentOptions& options = {});

// Integral of an environment map's radiance over the sphere, per channel (sum of radiance x exact
// solid angle of each lat-long pixel): the energy a median cut of it conserves. 1-channel maps give
// r = g = b; the alpha channel of a 4-channel map is ignored; negative / non-finite values count 0.
Rgb environment_integral(const Image& environment);

// ---------------------------------------------------------------------------------------------
// Environment map -> lights.

enum class CutRule {
    // Debevec 2005: split each region across its longest side (its width measured on the sphere,
    // times sin theta at its middle row) where its summed luminance x solid angle halves.
    Median,
    // Cut at the position (either axis) that minimises the summed luminance-weighted angular
    // variance of the two halves, always cutting next the region whose cut lowers the variance most:
    // keeps a compact bright source whole, so its light sits on it.
    Variance,
};

// Cuts a lat-long environment map (1, 3 or 4 channels; any size, rows covering theta 0..pi, columns
// phi -pi..pi) into `count` lights (1..4096; throws UsageError otherwise) and no ambient.
// Median: regions are split level by level, every region at each level, so a power of two gives
// Debevec's 2^k equal-energy regions; any other count splits the most energetic regions (luminance)
// of the last level first. Variance: one cut at a time, greedily (any count). A region of a single
// pixel is not split, so a map with fewer splittable regions gives fewer lights. Each region becomes one light at its luminance-weighted centroid direction
// (the normalised luminance x solid angle weighted mean of its pixels' directions; the lat-long
// centroid where that mean nearly cancels, the region's middle where it is black) with colour = the
// region's sum of radiance x solid angle, so the colours sum to environment_integral exactly (up to
// float rounding).
// Lights are sorted brightest first (luminance), ties in region order.
LightRig median_cut(const Image& environment, int count, CutRule rule = CutRule::Median);

// ---------------------------------------------------------------------------------------------
// Automatic lights from a photo.

struct AutoLightOptions {
    int count = 8;                  // lights (1..4096)
    float gain = 1.0f;              // >= 0: multiplies every estimated light and the ambient (for
                                    // clipped LDR photos, whose skies and lamps saturate at 1)
    float ambient_fraction = 0.25f; // [0, 1]: share of the energy moved from the lights to ambient
    CutRule cut = CutRule::Variance;  // keeps compact bright sources whole (docs/lighting.md)
    // Every light takes the environment's own colour (its integral's chromaticity) at its own
    // luminance: the directions and strengths come from the background, the colour from all of it
    // (docs/lighting.md, "One colour").
    bool shared_colour = false;
    EnvironmentOptions environment;

    // Throws UsageError naming the first bad value.
    void validate() const;
};

// background_environment, then median_cut into opt.count lights; then every light's colour is
// scaled by (1 - ambient_fraction) x gain and ambient = ambient_fraction x gain x integral / (4 pi),
// so rig_energy = gain x environment_integral. Lights whose scaled colour is exactly zero are dropped
// (an all-black background, gain 0 or ambient fraction 1 give no lights). With shared_colour each
// light's colour is then the integral's chromaticity at the light's luminance.
LightRig estimate_lights(const Image& photo, const Image* background, const AutoLightOptions& opt = {});

// Below this share of the photo's pixels a background says too little about the lights (a
// subject that fills the frame): document_lights uses neutral_lights instead.
inline constexpr double kMinBackgroundShare = 0.05;
// A photo without background: a studio's three white lights (a key from the upper left in front,
// a fill from the right, a rim from above behind) and the ambient, sharing the energy the whole
// photo would give as environment (estimate_lights's: gain x integral, the same ambient fraction),
// at its luminance and without its hue (what the subject's own colours would give the light).
LightRig neutral_lights(const Image& photo, const AutoLightOptions& opt = {});

// The lights a document asks for.
//  - Auto: estimate_lights with count = settings.auto_count, gain = settings.auto_gain, the
//    default ambient fraction, then the ambient multiplied by settings.ambient (0: none).
//  - Manual: one light per settings.manual entry, direction normalised (a zero or non-finite
//    direction is a UsageError), colour = pi x colour x intensity: intensity 1 and colour white make
//    a white Lambertian surface facing the light reflect radiance 1 (as white as the photo's white).
//    No ambient: the artist's lights are exactly what is lit. The photo is not read.
//  - Both: the automatic rig (with its ambient), the manual lights appended after its lights,
//    marked Light::added: they light the fur on top of the photo's own light.
//  Auto and Both with a `background` that covers under kMinBackgroundShare of the photo (>= 0.5):
//  neutral_lights in place of the estimate.
// `background`: as for background_environment (the caller builds it from settings.background_matte
// or from the fur mattes with background_from_mattes). Throws UsageError for bad settings.
LightRig document_lights(const LightSettings& settings, const Image& photo, const Image* background);

// Push-pull fill of a W x H plane of RGB sums and weights: pixels with weight > 0 hold sum / weight,
// the others are interpolated from a pyramid of coarser averages (the hole filling the light
// estimation uses). Returns W x H x 3 floats.
std::vector<float> push_pull_fill(int W, int H, std::vector<double> sum, std::vector<double> weight);

}  // namespace pelt
