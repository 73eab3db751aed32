// What a render fits over the whole picture before it takes its own samples, kept so that a render
// of any region can use it instead of fitting again (a farm's tasks: docs/rendering.md, "Rendering
// on a farm"). `pelt-cli prepare` stores it in a project (data/cache/fit.bin, keyed like the depth
// cache: docs/file-format.md); `pelt-cli render` uses it when its key is the key of what it is
// asked to render, and the pixels are then bit for bit those of a render that fits again.
//
// The fit holds the rig as estimated from the photo (the lights are not estimated again), and what
// the colour calibration made of it and of the hairs' colours (calibrate_colours), the dual
// scattering factors the calibration fitted, and the plate's optics and the noise threshold
// measured from the photo. The groom itself is grown again (it is a pure function of the document
// and the rig); the fit records a digest of it and refuses a groom that differs.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "pelt/lighting.hpp"
#include "pelt/pipeline.hpp"
#include "pelt/plate.hpp"
#include "pelt/render.hpp"

namespace pelt {

inline constexpr int kSceneFitFormat = 1;  // bumped whenever what a fit holds or means changes

struct SceneFit {
    std::string key;                      // fit_key of the inputs it was made from
    LightRig rig_before;                  // as estimated (or the document's), before the calibration
    LightRig rig_after;                   // as the final render lights the fur
    bool calibrated = false;              // the colour calibration ran: the colours below hold
    std::uint64_t groom_digest = 0;       // groom_digest of the hairs as grown (before the calibration)
    std::uint64_t hairs = 0;
    std::vector<std::uint32_t> root_colour, tip_colour;  // every hair's, after the calibration
    std::vector<float> dual_scale;        // RenderOptions::dual_scale (empty: the render fits its own)
    bool plate_measured = false;
    PlateOptics plate;                    // RenderOptions::plate, when plate_measured
    float noise_threshold = 0.0f;         // RenderOptions::noise_threshold (0: as the options say)
    CalibrationReport report;             // the calibration's, as it ran
    friend bool operator==(const SceneFit&, const SceneFit&) = default;
};

// The inputs a fit depends on, for fit_key: the render's options as given (RenderOptions after the
// command line's overrides), the light mode asked for ("" = the document's), whether the colour
// calibration runs and its lattice step.
struct FitInputs {
    const RenderOptions* options = nullptr;
    std::string light_mode;
    bool calibrate = true;
    int calibration_step = 0;
};

// A key for what a fit of `scene` would hold: the document (its every field but the layer the
// app paints on), the bytes of every image it names (project entries or files), the options that
// change the fit (not the samples, the seed or the region: the calibration's passes keep their
// own), the format and Pelt's version. Equal keys, equal fits.
std::string fit_key(const Scene& scene, const FitInputs& inputs);

// A digest of every hair's points, colours and ids as grown.
std::uint64_t groom_digest(const Groom& groom);

// The fit as the bytes of data/cache/fit.bin (little-endian, versioned), and back. decode throws
// InputError(source, "data/cache/fit.bin: ...") for anything that is not a whole, valid fit.
std::vector<unsigned char> encode_scene_fit(const SceneFit& fit);
SceneFit decode_scene_fit(const std::vector<unsigned char>& bytes, const std::string& source);

// The fit a project holds (its data/cache/fit.bin with the key stack.xml gives it), or false when
// it holds none. Throws InputError when the entry is damaged.
bool stored_scene_fit(const Document& doc, const std::string& source, SceneFit& out);

}  // namespace pelt
