#include "pelt/pipeline.hpp"

#include <algorithm>

#include "pelt/document_json.hpp"
#include "pelt/error.hpp"

namespace pelt {

Scene load_scene(const std::string& path, const ReadOptions& read, const TaskControl* control) {
    Scene s;
    s.source = path;
    s.doc = load_document(path);
    if (s.doc.photo.empty()) throw InputError(path, "photo: the document names no photo");
    s.photo = read_image(s.doc.resolve(s.doc.photo), read);
    validate_document(s.doc, s.photo.width(), s.photo.height(), path);
    const std::size_t n = s.doc.layers.size();
    s.mattes.resize(n);
    s.length_maps.resize(n);
    s.density_maps.resize(n);
    s.maps.resize(n);
    const int w = s.photo.width(), h = s.photo.height();
    bool all_matted = true, any_visible = false;
    for (std::size_t l = 0; l < n; ++l) {
        const Layer& layer = s.doc.layers[l];
        if (!layer.matte.empty()) s.mattes[l] = read_matte(s.doc.resolve(layer.matte), w, h, read);
        if (!layer.modulation.length.empty()) s.length_maps[l] = read_matte(s.doc.resolve(layer.modulation.length), w, h, read);
        if (!layer.modulation.density.empty())
            s.density_maps[l] = read_matte(s.doc.resolve(layer.modulation.density), w, h, read);
        if (layer.visible) {
            any_visible = true;
            all_matted = all_matted && !layer.matte.empty();
        }
    }
    for (std::size_t l = 0; l < n; ++l) {
        s.maps[l].matte = s.mattes[l].empty() ? nullptr : &s.mattes[l];
        s.maps[l].length = s.length_maps[l].empty() ? nullptr : &s.length_maps[l];
        s.maps[l].density = s.density_maps[l].empty() ? nullptr : &s.density_maps[l];
    }
    if (any_visible && all_matted) {
        s.depth_matte = Image(w, h, 1, 0.0f);
        for (std::size_t l = 0; l < n; ++l) {
            if (!s.doc.layers[l].visible) continue;
            for (std::size_t i = 0; i < s.depth_matte.pixel_count(); ++i)
                s.depth_matte.data()[i] = std::max(s.depth_matte.data()[i], s.mattes[l].data()[i]);
        }
    }
    s.depth = estimate_depth(s.photo, s.depth_matte.empty() ? nullptr : &s.depth_matte, s.doc.depth, control);
    return s;
}

Groom grow_scene(const Scene& scene, const GroomOptions& options) {
    const Surface surface(scene.depth.depth);
    try {
        return groom_layers(scene.doc, surface, scene.maps, options);
    } catch (const ProcessingError& e) {
        throw ProcessingError(scene.source + ": " + e.what());
    }
}

}  // namespace pelt
