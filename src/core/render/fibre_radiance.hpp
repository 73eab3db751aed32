// FibreRadiance: the light each Kajiya-Kay fibre sends toward the camera, shaded once at three
// points of each segment and interpolated along it for every camera hit there (Cook, Carpenter
// and Catmull, "The Reyes image rendering architecture", SIGGRAPH 1987: shading at the vertices
// of the geometry, the samples only finding what they see). The camera is orthographic, so a
// fibre point's light toward it does not depend on the sample. Kajiya-Kay fibres only: their light
// does not depend on where across the ribbon a sample lands; Marschner's and Chiang's azimuthal
// lobes do (a narrow transmission peak at the centre), so their samples are shaded where they
// land, with the shadows looked up. Used with per-fibre shadows, the calibration's passes too:
// they solve the colours for the fur as the render shades it.
#pragma once

#include <embree3/rtcore.h>

#include <atomic>
#include <cstdint>
#include <vector>

#include "render/frame.hpp"
#include "render/lighting.hpp"
#include "render/ray_scene.hpp"

namespace pelt::rendering {

class FibreRadiance {
public:
    // Off (shades nothing) without per-fibre shadows.
    FibreRadiance(const Frame& frame, const RayScene& rs, bool enabled);

    // Whether a camera hit on segment seg takes its light from here.
    bool along(unsigned seg) const {
        return enabled_ && layer_model(f_.opt, f_.groom.layer[rs_.seg_hair[seg]]) == ShadingModel::KajiyaKay;
    }
    // The light toward the camera at a camera hit, shading its segment first if no sample has yet
    // (most of a dense pelt's segments lie under others and are never seen). A segment's three
    // points' light is a pure function of the segment, so whichever thread shades it writes the
    // same values, and a thread that finds another one shading it shades its own copy instead of
    // waiting.
    Rgb at(Lighting& lighting, const RTCRayHit& rh);

private:
    void shade(Lighting& lighting, unsigned seg, float* out) const;

    const Frame& f_;
    const RayScene& rs_;
    bool enabled_;
    std::vector<float> radiance_;                 // per segment: RGB at u = 0, 0.5, 1
    std::vector<std::atomic<std::uint8_t>> state_;  // per segment: 0 not yet, 1 being shaded, 2 done
};

}  // namespace pelt::rendering
