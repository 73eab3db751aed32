// The fur's shadow on the photo: one smoothed value per pixel of what share of the photo's light
// still reaches its surface past the fur.
#pragma once

#include <vector>

#include "pelt/groom.hpp"
#include "pelt/image.hpp"
#include "pelt/lighting.hpp"
#include "pelt/parallel.hpp"
#include "pelt/render.hpp"
#include "render/frame.hpp"
#include "render/ray_scene.hpp"
#include "render/reuse.hpp"

namespace pelt::rendering {

// The fur's shadow on the photo, per pixel: what share of the light the photo's surface receives
// there still arrives past the fur, every light's walk from the pixel's centre on the surface
// weighted by its diffuse irradiance (`share`, its share of the lights' and the ambient's summed
// luminance, x cos / pi), with the ambient's share (`ambient`) unshadowed (the photo's sky light is soft: the fur hides it only where it covers the photo,
// which its coverage already does). Smoothed by a Gaussian of kPhotoShadowBlur px: the lights
// stand for the photo's broad illumination, whose shadows are soft, and a hair's sharp shadow
// line would alias at the pixels' centres. Pure per pixel and its neighbours, so a region gets
// the whole picture's values, and so does the calibration's lattice; outside the receivers, 1
// (the photo as it is). Outside `outline` (RenderOptions::shadow_outline), only the hairs past it
// shadow the photo.
constexpr float kPhotoShadowBlur = 1.0f;
Image photo_shadow(const RayScene& rs, const Surface& surface, const std::vector<Light>& lights, const std::vector<float>& share,
                   float ambient, const Image* receivers, const Image* outline, const PixelRegion& region,
                   bool counting, const TaskControl* control);

// The fur's shadow on the photo as one map, for a render with per-fibre shadows: the map a kept
// scene holds where it was made for the same light directions, relative brightness and receivers
// (the calibration's passes scale every light alike), else made, and kept by a whole render.
class PhotoShadowMap {
public:
    PhotoShadowMap(const Frame& frame, const RayScene& rs, const Surface& surface, KeptScene* kept);
    const Image& map() const { return *map_; }

private:
    Image own_;
    const Image* map_ = nullptr;
};

}  // namespace pelt::rendering
