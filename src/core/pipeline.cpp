#include "pelt/pipeline.hpp"

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <filesystem>
#include <fstream>

#include "pelt/document_json.hpp"
#include "pelt/error.hpp"

namespace pelt {

namespace {

// Runs read(file) on the image a document field refers to: the resolved path, or for an embedded
// image a temporary file holding its decoded bytes (removed afterwards). Errors name the document.
template <class Read>
Image read_ref(const Document& doc, const std::string& doc_path, const std::string& field, const std::string& ref, Read&& read) {
    if (!is_embedded_image(ref)) return read(doc.resolve(ref));
    std::string ext;
    std::vector<unsigned char> bytes;
    try {
        bytes = decode_embedded_image(ref, &ext);
    } catch (const UsageError& e) {
        throw InputError(doc_path, field + ": " + e.what());
    }
    static std::atomic<unsigned> counter{0};
    const std::filesystem::path tmp = std::filesystem::temp_directory_path() /
        ("pelt-embedded-" + std::to_string(::getpid()) + "-" + std::to_string(counter.fetch_add(1)) + ext);
    {
        std::ofstream out(tmp, std::ios::binary);
        out.write(reinterpret_cast<const char*>(bytes.data()), std::streamsize(bytes.size()));
        if (!out) throw ProcessingError(tmp.string() + ": cannot write a temporary copy of an embedded image");
    }
    struct Remove {
        std::filesystem::path p;
        ~Remove() {
            std::error_code ec;
            std::filesystem::remove(p, ec);
        }
    } remove{tmp};
    try {
        return read(tmp.string());
    } catch (const InputError& e) {
        throw InputError(doc_path, field + " (embedded image): " + e.reason());
    }
}

}  // namespace

Scene load_scene(const std::string& path, const ReadOptions& read, const TaskControl* control) {
    Scene s;
    s.source = path;
    s.doc = load_document(path);
    if (s.doc.photo.empty()) throw InputError(path, "photo: the document names no photo");
    s.photo = read_ref(s.doc, path, "photo", s.doc.photo, [&](const std::string& f) { return read_image(f, read); });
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
        const std::string lp = "layers[" + std::to_string(l) + "]";
        auto matte = [&](const std::string& f) { return read_matte(f, w, h, read); };
        if (!layer.matte.empty()) s.mattes[l] = read_ref(s.doc, path, lp + ".matte", layer.matte, matte);
        if (!layer.modulation.length.empty())
            s.length_maps[l] = read_ref(s.doc, path, lp + ".modulation.length", layer.modulation.length, matte);
        if (!layer.modulation.density.empty())
            s.density_maps[l] = read_ref(s.doc, path, lp + ".modulation.density", layer.modulation.density, matte);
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
    // The photo is attached here, not in load_scene: a Scene may have been moved since.
    std::vector<LayerMaps> maps = scene.maps;
    const float white = photo_white_level(scene.photo);
    for (LayerMaps& m : maps) {
        m.photo = &scene.photo;
        m.photo_white = white;
    }
    try {
        return groom_layers(scene.doc, surface, maps, options);
    } catch (const ProcessingError& e) {
        throw ProcessingError(scene.source + ": " + e.what());
    }
}

}  // namespace pelt
