// Compositor::finish (see compositor.hpp).
#include "render/compositor.hpp"

#include <algorithm>

#include "render/basics.hpp"

namespace pelt::rendering {

void Compositor::finish(int x, int y, Rgb fur, double trans_sum, double visible_sum, double n) const {
    const float inv = float(1.0 / n);
    float* f = &res_.fur.at(x, y, 0);
    f[0] = fur.r * inv;
    f[1] = fur.g * inv;
    f[2] = fur.b * inv;
    f[3] = float(1.0 - trans_sum / n);
    const float visible = float(visible_sum / n);  // exactly 1 with no fur and no shadow
    res_.shadow.at(x, y) = trans_sum > 0 ? float(visible_sum / trans_sum) : 1.0f;
    const float* p = f_.photo.pixel(x, y);
    float* o = &res_.composite.at(x, y, 0);
    float base[3] = {p[0], p[1], p[2]};
    if (under_.any) {
        // The undercoat, lit diffusely (unshadowed here: the fur's shadow is `visible`).
        const float* uc = under_.colour.pixel(x, y);
        if (uc[3] > 0.0f) {
            const P3 nrm = surface_.vertex_normal(x, y);
            Rgb e = f_.rig.ambient;
            for (const Light& l : f_.rig.lights) e = e + l.colour * (std::max(0.0f, dot(nrm, l.direction)) * 0.318309886f);
            const float lit[3] = {uc[0] * e.r, uc[1] * e.g, uc[2] * e.b};
            for (int ch = 0; ch < 3; ++ch) base[ch] += (lit[ch] * p[3] - base[ch]) * uc[3];
        }
    }
    for (int ch = 0; ch < 3; ++ch) o[ch] = f[ch] + base[ch] * visible;
    // Within what a half-float EXR channel holds (a photo at the sample limit, lit brightly,
    // would otherwise be written as infinity).
    for (int ch = 0; ch < 3; ++ch) {
        f[ch] = std::min(f[ch], kMaxOutputSample);
        o[ch] = std::min(o[ch], kMaxOutputSample);
    }
    o[3] = f[3] + p[3] * float(trans_sum / n);
}

}  // namespace pelt::rendering
