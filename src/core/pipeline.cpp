#include "pelt/pipeline.hpp"

#include "pelt/fidelity.hpp"

#include <unistd.h>

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <optional>
#include <atomic>
#include <chrono>
#include <map>
#include <filesystem>
#include <fstream>

#include "pelt/atomic_file.hpp"
#include "pelt/document_json.hpp"
#include "pelt/error.hpp"
#include "pelt/orientation.hpp"
#include "pelt/render.hpp"
#include "pelt/scene_fit.hpp"
#include "pelt/parallel.hpp"
#include "pelt/project.hpp"

namespace pelt {

namespace {

// u = max(u, m), per value (two one-channel mattes of one size): a union of mattes.
void max_into(Image& u, const Image& m) {
    for (std::size_t i = 0; i < u.value_count(); ++i) u.data()[i] = std::max(u.data()[i], m.data()[i]);
}

// Runs read(source) on the image a document field refers to: the resolved file, or the bytes of a
// project entry or of an embedded data: URI, decoded straight from memory (no temporary file that
// another user could plant a link for). Errors name the document and the field.
template <class Read>
Image read_ref(const Document& doc, const std::string& doc_path, const std::string& field, const std::string& ref, Read&& read) {
    const std::vector<unsigned char>* entry = doc.archive ? doc.archive->find(ref) : nullptr;
    if (!entry && !is_embedded_image(ref)) {
        try {
            return read(ImageSource(doc.resolve(ref)));
        } catch (const InputError& e) {
            // The image names itself; the document and the field that named it come first.
            std::error_code ec;
            if (e.file() == doc_path || std::filesystem::weakly_canonical(e.file(), ec) == std::filesystem::weakly_canonical(doc_path, ec))
                throw;
            throw InputError(doc_path, field + ": " + e.what());
        }
    }
    std::string ext;
    std::vector<unsigned char> bytes;
    if (!entry) {
        try {
            bytes = decode_embedded_image(ref, &ext);
        } catch (const UsageError& e) {
            throw InputError(doc_path, field + ": " + e.what());
        }
    }
    try {
        return entry ? read(ImageSource(*entry, ref)) : read(ImageSource(bytes, field + " (embedded image" + ext + ")"));
    } catch (const InputError& e) {
        throw InputError(doc_path, entry ? ref + " (" + field + "): " + e.reason() : field + " (embedded image): " + e.reason());
    }
}

}  // namespace

std::vector<std::string> document_inputs(const Document& doc, const std::string& document_path) {
    std::vector<std::string> files{document_path};
    auto add = [&](const std::string& ref) {
        if (ref.empty() || is_embedded_image(ref) || (doc.archive && doc.archive->find(ref))) return;
        files.push_back(doc.resolve(ref));
    };
    add(doc.photo);
    add(doc.depth_edits);
    add(doc.lights.background_matte);
    for (const Layer& l : doc.layers) {
        add(l.matte);
        add(l.holdout);
        add(l.modulation.length);
        add(l.modulation.density);
    }
    return files;
}

Scene load_scene(const std::string& path, const ReadOptions& read, const TaskControl* control) {
    return load_scene(open_document(path), path, read, control);
}

Image read_document_photo(const Document& doc, const std::string& source, const ReadOptions& read) {
    if (doc.photo.empty()) throw InputError(source, "photo: the document names no photo");
    return read_ref(doc, source, "photo", doc.photo, [&](const ImageSource& f) { return read_image(f, read); });
}

Image read_project_picture(const Document& doc, const std::string& source, const std::string& entry, const ReadOptions& read) {
    if (!doc.archive || !doc.archive->find(entry)) return {};
    return read_ref(doc, source, entry, entry, [&](const ImageSource& f) { return read_image(f, read); });
}

Image read_document_channel(const Document& doc, const std::string& source, const std::string& field, const std::string& ref,
                            const std::string& channel, const ReadOptions& read) {
    return read_ref(doc, source, field, ref, [&](const ImageSource& f) { return read_channel(f, channel, read); });
}

Image read_document_matte(const Document& doc, const std::string& source, const std::string& field, const std::string& ref,
                          int width, int height, const ReadOptions& read) {
    return read_ref(doc, source, field, ref, [&](const ImageSource& f) { return read_matte(f, width, height, read); });
}

namespace {
// Whether a layer takes part in the depth's region: visible, and with fur or a place for it (a
// fill layer, strokes or a matte). A layer just added, with neither strokes nor matte, changes
// nothing: every other layer's hairs stay as they were.
bool shapes_depth(const Layer& layer) {
    return layer.visible && (layer.mode == LayerMode::Fill || !layer.strokes.empty() || !layer.matte.empty());
}
}  // namespace

namespace {
// The scene of `doc`, reusing from `old` (when given and reading the same files: the same base
// folder and project archive) every image whose reference did not change, and the depth estimate
// when its settings and region did not change. Without `old`, everything is read and estimated.
Scene build_scene(const Scene* old, Document doc, const std::string& path, const ReadOptions& read, const TaskControl* control) {
    Scene s;
    s.source = path;
    s.doc = std::move(doc);
    if (s.doc.photo.empty()) throw InputError(path, "photo: the document names no photo");
    if (old && !(old->doc.archive == s.doc.archive && old->doc.base_dir == s.doc.base_dir)) old = nullptr;
    if (old && old->doc.photo == s.doc.photo) {
        s.photo = old->photo;
    } else {
        old = nullptr;  // another photo: nothing of the old scene belongs to it
        s.photo = read_ref(s.doc, path, "photo", s.doc.photo, [&](const ImageSource& f) {
            Image photo = read_image(f, read);
            // The depth mesh has a triangle per 2 x 2 pixels: a photo needs at least that.
            if (photo.width() < 2 || photo.height() < 2)
                throw InputError(f.name, "is " + std::to_string(photo.width()) + " x " + std::to_string(photo.height()) +
                                             " pixels; fur needs a photo of at least 2 x 2");
            return photo;
        });
    }
    validate_document(s.doc, s.photo.width(), s.photo.height(), path);
    const std::size_t n = s.doc.layers.size();
    s.mattes.resize(n);
    s.length_maps.resize(n);
    s.density_maps.resize(n);
    s.holdouts.resize(n);
    s.maps.resize(n);
    const int w = s.photo.width(), h = s.photo.height();
    // The old scene's images by reference: a matte, holdout or map read before is read the same.
    std::map<std::string, const Image*> known;
    if (old) {
        for (std::size_t l = 0; l < old->doc.layers.size(); ++l) {
            const Layer& layer = old->doc.layers[l];
            const std::pair<const std::string*, const std::vector<Image>*> refs[] = {
                {&layer.matte, &old->mattes}, {&layer.holdout, &old->holdouts},
                {&layer.modulation.length, &old->length_maps}, {&layer.modulation.density, &old->density_maps}};
            for (const auto& [ref, images] : refs)
                if (!ref->empty() && l < images->size() && !(*images)[l].empty()) known.emplace(*ref, &(*images)[l]);
        }
    }
    auto layer_image = [&](const std::string& field, const std::string& ref) {
        if (auto it = known.find(ref); it != known.end()) return *it->second;
        return read_ref(s.doc, path, field, ref, [&](const ImageSource& f) { return read_matte(f, w, h, read); });
    };
    bool all_matted = true, any_visible = false;
    for (std::size_t l = 0; l < n; ++l) {
        const Layer& layer = s.doc.layers[l];
        const std::string lp = "layers[" + std::to_string(l) + "]";
        if (!layer.matte.empty()) s.mattes[l] = layer_image(lp + ".matte", layer.matte);
        if (!layer.holdout.empty()) s.holdouts[l] = layer_image(lp + ".holdout", layer.holdout);
        if (!layer.modulation.length.empty()) s.length_maps[l] = layer_image(lp + ".modulation.length", layer.modulation.length);
        if (!layer.modulation.density.empty()) s.density_maps[l] = layer_image(lp + ".modulation.density", layer.modulation.density);
        if (shapes_depth(layer)) {
            any_visible = true;
            all_matted = all_matted && !layer.matte.empty();
        }
    }
    // The photo's strands for layers that follow them, from the old scene when its layer had the
    // same photo and matte.
    s.orientations.resize(n);
    for (std::size_t l = 0; l < n; ++l) {
        const Layer& layer = s.doc.layers[l];
        const bool strokes_follow = std::any_of(layer.strokes.begin(), layer.strokes.end(), [](const Stroke& st) {
            return st.tool == Tool::Grow && st.direction == StrokeDirection::Photo;
        });
        if (!strokes_follow && (layer.direction != LayerDirection::Photo || layer.mode != LayerMode::Fill)) continue;
        if (old)
            for (std::size_t k = 0; k < old->doc.layers.size() && k < old->orientations.size(); ++k)
                if (!old->orientations[k].empty() && old->doc.layers[k].matte == layer.matte) {
                    s.orientations[l] = old->orientations[k];
                    break;
                }
        if (s.orientations[l].empty()) s.orientations[l] = photo_orientation_map(s.photo, s.mattes[l].empty() ? nullptr : &s.mattes[l]);
    }
    for (std::size_t l = 0; l < n; ++l) {
        s.maps[l].matte = s.mattes[l].empty() ? nullptr : &s.mattes[l];
        s.maps[l].length = s.length_maps[l].empty() ? nullptr : &s.length_maps[l];
        s.maps[l].density = s.density_maps[l].empty() ? nullptr : &s.density_maps[l];
        s.maps[l].orientation = s.orientations[l].empty() ? nullptr : &s.orientations[l];
    }
    if (any_visible && all_matted) {
        s.depth_matte = Image(w, h, 1, 0.0f);
        for (std::size_t l = 0; l < n; ++l)
            if (shapes_depth(s.doc.layers[l])) max_into(s.depth_matte, s.mattes[l]);
    }
    const Image* region = s.depth_matte.empty() ? nullptr : &s.depth_matte;
    // The old estimate holds when it was made from these settings over this region.
    if (old && old->doc.depth == s.doc.depth && old->depth_matte == s.depth_matte) {
        s.depth = old->depth;
        if (!old->depth_estimate.empty()) s.depth.depth = old->depth_estimate;  // before the old edits
        s.depth_from_cache = old->depth_from_cache;
        s.depth_key = old->depth_key;
        apply_depth_edits(s, read);
        return s;
    }
    // A project may carry the depth it was saved with; it is used only if it was computed from
    // exactly these settings, this photo and this region.
    if (s.doc.archive && !s.doc.archive->depth_key.empty() && s.doc.archive->find("data/cache/depth.exr")) {
        s.depth_key = depth_key(s.doc.depth, s.photo, region);
        if (s.depth_key == s.doc.archive->depth_key) {
            Image cached = read_ref(s.doc, path, "depth cache", "data/cache/depth.exr",
                                    [&](const ImageSource& f) { return read_channel(f, "Z", read); });
            if (const std::string why = depth_plane_problem(cached, s.photo.width(), s.photo.height()); !why.empty())
                throw InputError(path, "data/cache/depth.exr (the depth cache): " + why);
            if (cached.same_size(s.photo)) {
                s.depth.depth = std::move(cached);
                s.depth_from_cache = true;
                apply_depth_edits(s, read);
                return s;
            }
        }
    }
    const auto t0 = std::chrono::steady_clock::now();
    s.depth = estimate_depth(s.photo, region, s.doc.depth, control);
    s.depth_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    apply_depth_edits(s, read);
    return s;
}
}  // namespace

Scene load_scene(Document doc, const std::string& path, const ReadOptions& read, const TaskControl* control) {
    return build_scene(nullptr, std::move(doc), path, read, control);
}

Scene rebuild_scene(const Scene& old, Document doc, const ReadOptions& read, const TaskControl* control) {
    return build_scene(&old, std::move(doc), old.source, read, control);
}

void apply_depth_edits(Scene& s, const ReadOptions& read) {
    if (s.doc.depth_edits.empty()) return;
    const Image edits = read_ref(s.doc, s.source, "depth_edits", s.doc.depth_edits,
                                 [&](const ImageSource& f) { return read_channel(f, "Z", read); });
    if (!edits.same_size(s.depth.depth))
        throw InputError(s.source, "depth_edits: is " + std::to_string(edits.width()) + " x " + std::to_string(edits.height()) +
                                       ", the photo is " + std::to_string(s.depth.depth.width()) + " x " +
                                       std::to_string(s.depth.depth.height()));
    if (const std::string why = depth_plane_problem(edits, edits.width(), edits.height()); !why.empty())
        throw InputError(s.source, "depth_edits ('" + s.doc.depth_edits.substr(0, 200) + "'): " + why);
    s.depth_estimate = s.depth.depth;  // kept, so a rebuild with other edits starts from it
    float* d = s.depth.depth.data();
    const float* e = edits.data();
    for (std::size_t i = 0; i < edits.pixel_count(); ++i) d[i] += e[i];
}

LightRig scene_lights(const Scene& scene, const LightMode* mode, const ReadOptions& read) {
    LightSettings ls = scene.doc.lights;
    if (mode) ls.mode = *mode;
    Image background;
    if (!ls.background_matte.empty()) {
        background = read_ref(scene.doc, scene.source, "lights.background_matte", ls.background_matte,
                              [&](const ImageSource& f) { return read_matte(f, scene.photo.width(), scene.photo.height(), read); });
    } else if (!scene.depth_matte.empty()) {
        background = scene.depth_matte;  // outside every fur matte
        for (std::size_t i = 0; i < background.pixel_count(); ++i) background.data()[i] = 1.0f - background.data()[i];
    }
    LightRig rig = document_lights(ls, scene.photo, background.empty() ? nullptr : &background);
    if (ls.calibrate) calibrate_lights(rig, scene);
    return rig;
}

bool layer_uses_photo_colour(const Layer& l) {
    if (l.defaults.photo_colour > 0.0f) return true;
    for (const Stroke& s : l.strokes)
        if (s.params.photo_colour > 0.0f) return true;
    return false;
}

bool uses_photo_colour(const Document& doc) {
    for (const Layer& l : doc.layers)
        if (l.visible && layer_uses_photo_colour(l)) return true;
    return false;
}

float calibrate_lights(LightRig& rig, const Scene& scene) {
    if (!uses_photo_colour(scene.doc) || rig.lights.empty()) return 1.0f;
    // The albedo each pixel of the fur's region would need under these lights (photo / diffuse
    // shading, per channel), on a grid of at most about a million pixels; its 99th percentile per
    // channel is the brightest surface. A channel whose brightest surface needs more than 1 means
    // the lights are too dim there (an LDR photo, a background darker than the light on the
    // object, a tinted background): the channel is scaled up by that much.
    const Image shading = diffuse_shading(scene.depth.depth, photo_lights(rig));  // the photo was not lit by added lights
    const Image* region = scene.depth_matte.empty() ? nullptr : &scene.depth_matte;
    const int W = scene.photo.width(), H = scene.photo.height();
    const int step = std::max(1, int(std::sqrt(double(W) * double(H) / 1e6)));
    // Only where the depth says the lights reach well (diffuse shading at least half its 90th
    // percentile): where it says shadow, a picture bright there more likely shows a slope the
    // depth got wrong than lights too dim, and one such patch (a recovered slope turned from the
    // light, lit by the ambient alone) asked for lights many times too bright for the rest.
    std::vector<float> lit;
    for (int y = 0; y < H; y += step)
        for (int x = 0; x < W; x += step) {
            if (region && region->at(x, y) < 0.5f) continue;
            if (scene.photo.pixel(x, y)[3] < 0.5f) continue;
            const float* e = shading.pixel(x, y);
            lit.push_back(luminance_of(e[0], e[1], e[2]));
        }
    if (lit.size() < 16) return 1.0f;
    const auto p90 = lit.begin() + std::ptrdiff_t(0.9 * double(lit.size() - 1));
    std::nth_element(lit.begin(), p90, lit.end());
    const float well_lit = 0.5f * *p90;
    std::vector<float> a[3];
    for (int y = 0; y < H; y += step)
        for (int x = 0; x < W; x += step) {
            if (region && region->at(x, y) < 0.5f) continue;
            const float* p = scene.photo.pixel(x, y);
            if (p[3] < 0.5f) continue;
            const float* e = shading.pixel(x, y);
            if (luminance_of(e[0], e[1], e[2]) < well_lit) continue;
            for (int c = 0; c < 3; ++c) a[c].push_back(p[c] / (p[3] * std::max(1e-4f, e[c])));
        }
    if (a[0].size() < 16) return 1.0f;
    float scale[3];
    for (int c = 0; c < 3; ++c) {
        auto nth = a[c].begin() + std::ptrdiff_t(0.99 * double(a[c].size() - 1));
        std::nth_element(a[c].begin(), nth, a[c].end());
        scale[c] = std::clamp(*nth, 1.0f, 100.0f);
    }
    for (Light& l : rig.lights)
        if (!l.added) l.colour = {l.colour.r * scale[0], l.colour.g * scale[1], l.colour.b * scale[2]};
    rig.ambient = {rig.ambient.r * scale[0], rig.ambient.g * scale[1], rig.ambient.b * scale[2]};
    return std::max({scale[0], scale[1], scale[2]});
}

Image diffuse_shading(const Image& depth, const LightRig& rig) {
    const Surface surface(depth);
    Image out = Image::uninitialized(depth.width(), depth.height(), 3);
    parallel_ranges(std::size_t(depth.height()), 16, [&](std::size_t yb, std::size_t ye, std::size_t) {
        for (int y = int(yb); y < int(ye); ++y)
            for (int x = 0; x < depth.width(); ++x) {
                const P3 n = surface.vertex_normal(x, y);
                Rgb e = rig.ambient;
                for (const Light& l : rig.lights) {
                    const float k = std::max(0.0f, dot(n, l.direction)) * 0.318309886f;
                    e = {e.r + l.colour.r * k, e.g + l.colour.g * k, e.b + l.colour.b * k};
                }
                float* o = out.pixel(x, y);
                o[0] = e.r;
                o[1] = e.g;
                o[2] = e.b;
            }
    });
    // Smoothed over a few pixels: the estimate of how the scene lights a pixel should follow the
    // surface's shape, not the depth's pixel-scale ripples (they would speckle the hair colours).
    cv::Mat m(out.height(), out.width(), CV_32FC3, out.data());
    for (int k = 0; k < 2; ++k) cv::blur(m, m, cv::Size(7, 7), cv::Point(-1, -1), cv::BORDER_REPLICATE);
    return out;
}

namespace {
// The hue and saturation of an albedo at the scale of the fur's colour pattern, its brightness
// per pixel: each pixel keeps its luminance and takes the chromaticity of the colours around it
// (the ratio of the Gaussian-blurred colour to the blurred luminance). A hair copies the pixels
// under its root and tip, so without this the photo's own pixel noise, its sensor's and its
// JPEG's colour noise, comes back as every hair's own colour: coloured speckle, per-hair chroma
// jitter beyond the photo's own (docs/fidelity.md). Stripes, masks and patches are
// wider than the blur and keep their colours; the light and dark strands keep their brightness.
constexpr float kChromaSigma = 2.0f;  // px: the speckle's scale (fidelity.hpp: detail_sigma)

void chroma_at_pattern_scale(Image& albedo) {
    const int W = albedo.width(), H = albedo.height();
    if (W < 2 || H < 2) return;
    cv::Mat rgb(H, W, CV_32FC3, albedo.data());
    cv::Mat lum(H, W, CV_32F);
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            const float* a = albedo.pixel(x, y);
            lum.at<float>(y, x) = luminance_of(a[0], a[1], a[2]);
        }
    cv::Mat blur_rgb, blur_lum;
    cv::GaussianBlur(rgb, blur_rgb, cv::Size(0, 0), kChromaSigma, kChromaSigma, cv::BORDER_REFLECT);
    cv::GaussianBlur(lum, blur_lum, cv::Size(0, 0), kChromaSigma, kChromaSigma, cv::BORDER_REFLECT);
    parallel_ranges(std::size_t(H), 16, [&](std::size_t yb, std::size_t ye, std::size_t) {
        for (int y = int(yb); y < int(ye); ++y)
            for (int x = 0; x < W; ++x) {
                const float bl = blur_lum.at<float>(y, x);
                if (!(bl > 1e-6f)) continue;
                const cv::Vec3f& b = blur_rgb.at<cv::Vec3f>(y, x);
                const float k = lum.at<float>(y, x) / bl;
                float c[3] = {b[0] * k, b[1] * k, b[2] * k};
                if (const float m = std::max({c[0], c[1], c[2]}); m > 1.0f)
                    for (float& v : c) v /= m;
                float* a = albedo.pixel(x, y);
                for (int i = 0; i < 3; ++i) a[i] = std::max(0.0f, c[i]);
            }
    });
}
}  // namespace

Image layer_albedo(const Image& photo, const Image& shading, const Image* matte, const Image* holdout) {
    const int W = photo.width(), H = photo.height();
    const float white = shading.empty() ? photo_white_level(photo) : 1.0f;
    std::vector<double> sum(std::size_t(W) * H * 3, 0.0), weight(std::size_t(W) * H, 0.0);
    parallel_ranges(std::size_t(H), 16, [&](std::size_t yb, std::size_t ye, std::size_t) {
        for (int y = int(yb); y < int(ye); ++y)
            for (int x = 0; x < W; ++x) {
                if (matte && matte->at(x, y) < 0.5f) continue;
                if (holdout && holdout->at(x, y) >= 0.5f) continue;
                const float* p = photo.pixel(x, y);
                if (p[3] <= 1e-4f) continue;
                float c[3];
                for (int k = 0; k < 3; ++k) {
                    const float e = shading.empty() ? white : std::max(1e-3f, shading.pixel(x, y)[k]);
                    c[k] = std::max(0.0f, p[k] / (p[3] * e));
                }
                if (const float m = std::max({c[0], c[1], c[2]}); m > 1.0f)
                    for (float& v : c) v /= m;
                const std::size_t i = std::size_t(y) * W + x;
                for (int k = 0; k < 3; ++k) sum[3 * i + k] = c[k];
                weight[i] = 1.0;
            }
    });
    const std::vector<float> filled = push_pull_fill(W, H, std::move(sum), std::move(weight));
    Image out = Image::uninitialized(W, H, 3);
    std::copy(filled.begin(), filled.end(), out.data());
    chroma_at_pattern_scale(out);
    return out;
}

Image photo_orientation_map(const Image& photo, const Image* matte) {
    const OrientationField f = estimate_orientation(photo, matte);
    Image out(photo.width(), photo.height(), 3, 0.0f);
    for (std::size_t i = 0; i < out.pixel_count(); ++i) {
        out.data()[3 * i] = f.direction.data()[2 * i];
        out.data()[3 * i + 1] = f.direction.data()[2 * i + 1];
        out.data()[3 * i + 2] = f.coherence.data()[i];
    }
    return out;
}

void attach_albedo(const Scene& scene, const LightRig* lights, std::vector<LayerMaps>& maps, std::vector<Image>& storage) {
    storage.clear();
    storage.reserve(maps.size());  // the maps point into it: no reallocation
    Image shading;
    struct Made {
        const Image* matte;
        const Image* holdout;
        std::size_t image;
    };
    std::vector<Made> done;
    for (std::size_t l = 0; l < maps.size() && l < scene.doc.layers.size(); ++l) {
        maps[l].albedo = nullptr;
        if (!layer_uses_photo_colour(scene.doc.layers[l])) continue;
        const Image* holdout = l < scene.holdouts.size() && !scene.holdouts[l].empty() ? &scene.holdouts[l] : nullptr;
        auto it = std::find_if(done.begin(), done.end(), [&](const Made& d) { return d.matte == maps[l].matte && d.holdout == holdout; });
        if (it == done.end()) {
            if (lights && shading.empty()) shading = diffuse_shading(scene.depth.depth, photo_lights(*lights));
            storage.push_back(layer_albedo(scene.photo, shading, maps[l].matte, holdout));
            done.push_back({maps[l].matte, holdout, storage.size() - 1});
            it = done.end() - 1;
        }
        maps[l].albedo = &storage[it->image];
    }
}

namespace {

// Whether hair h took its colour from the photo (its parameters' photo_colour > 0).
bool photo_coloured(const Document& doc, const Groom& g, std::size_t h) {
    return g.layer[h] < doc.layers.size() && grown_with(doc.layers[g.layer[h]], g.source[h]).photo_colour > 0.0f;
}

// Sum over the fur of the photo's luminance times the fur's coverage and of the fur's luminance.
// What the fur must add for the composite to equal the photo there: the photo less what of it
// shows through the fur, shadowed.
inline float covered(const RenderResult& r, std::size_t i) { return 1.0f - (1.0f - r.fur.data()[4 * i + 3]) * r.shadow.data()[i]; }

// Sums over the fur in `region`, at the pixels of a lattice of `step` (all of them at 1), of the
// photo's linear colour the fur must add and of the fur's, per channel.
struct FurSums {
    double target[3] = {0, 0, 0}, rendered[3] = {0, 0, 0};
    double target_luminance() const { return luminance_of(float(target[0]), float(target[1]), float(target[2])); }
    double rendered_luminance() const { return luminance_of(float(rendered[0]), float(rendered[1]), float(rendered[2])); }
    // The distance of the two means' rg chromaticities (as FidelityStats::chromaticity_delta).
    double chromaticity_delta() const {
        const double t = target[0] + target[1] + target[2], r = rendered[0] + rendered[1] + rendered[2];
        if (!(t > 0) || !(r > 0)) return 0;
        return std::hypot(rendered[0] / r - target[0] / t, rendered[1] / r - target[1] / t);
    }
};
FurSums fur_sums(const Image& photo, const RenderResult& res, const std::vector<std::uint8_t>& region, int step) {
    FurSums s;
    const Image& fur = res.fur;
    const int W = fur.width(), H = fur.height();
    for (int y = 0; y < H; y += step)
        for (int x = 0; x < W; x += step) {
            const std::size_t i = std::size_t(y) * W + x;
            const float* f = fur.data() + 4 * i;
            const float* p = photo.data() + 4 * i;
            if (f[3] < 0.5f || !region[i]) continue;
            const float k = covered(res, i);
            for (int c = 0; c < 3; ++c) {
                s.target[c] += double(p[c]) * k;
                s.rendered[c] += f[c];
            }
        }
    return s;
}

// The options of the calibration's passes: their own samples and seed, the whole picture on a
// lattice of `step`, the lights picked per sample, no plate, each pixel its own samples.
RenderOptions pass_options(const RenderOptions& options, const ColourCalibration& cal, const LightRig& unscaled, int step) {
    RenderOptions cheap = options;
    // The passes scale the lights alike: the fur's shadow on the photo is weighted by the rig as
    // it came (RenderOptions::share_rig), so one map serves them all.
    if (!cheap.share_rig) cheap.share_rig = &unscaled;
    cheap.samples_per_pixel = std::max(1, cal.samples_per_pixel);
    cheap.all_lights = false;
    cheap.control = cal.control;
    cheap.region = {};  // the colours are solved over the whole picture, whatever region is rendered
    cheap.seed = cal.seed;
    cheap.match_plate = false;  // the passes compare means, which the plate's optics leave as they are
    // Each pixel with its own samples: with shared ones the passes' gains settled 1.5 % darker on
    // the baboon and the squirrel (docs/fidelity.md), and the passes trace no ring around tiles.
    cheap.share_samples = false;
    cheap.pixel_step = step;
    return cheap;
}

// Where the photo shows what the fur stands for: inside the calibrated layers' mattes (a layer
// without one: everywhere). Hairs reaching past a matte lie over something else (a leaf, the
// background): the gain there is filled in from inside, as their colours are.
std::vector<std::uint8_t> solve_region(const Scene& scene, const Document& doc, const Groom& work) {
    const int W = scene.photo.width(), H = scene.photo.height();
    std::vector<std::uint8_t> region(std::size_t(W) * H, 0);
    for (std::size_t l = 0; l < doc.layers.size(); ++l) {
        bool used = false;
        for (std::size_t h = 0; h < work.size() && !used; ++h) used = work.layer[h] == l;
        if (!used) continue;
        const Image* m = l < scene.mattes.size() && !scene.mattes[l].empty() ? &scene.mattes[l] : nullptr;
        const Image* ho = l < scene.holdouts.size() && !scene.holdouts[l].empty() ? &scene.holdouts[l] : nullptr;
        for (std::size_t i = 0; i < region.size(); ++i)
            region[i] |= (!m || m->data()[i] >= 0.5f) && (!ho || ho->data()[i] < 0.5f);  // not what is in front
    }
    return region;
}

void scale_lights(LightRig& rig, float k) {
    for (Light& l : rig.lights) l.colour = {l.colour.r * k, l.colour.g * k, l.colour.b * k};
    rig.ambient = {rig.ambient.r * k, rig.ambient.g * k, rig.ambient.b * k};
}

// A pass's gain per lattice cell and channel: what the fur must add (covered) over the fur
// rendered, both blurred over the region, filled in from it elsewhere. On the lattice: cell (i, j)
// is pixel (i step, j step).
class GainMap {
public:
    GainMap(const RenderResult& r, const Image& photo, const std::vector<std::uint8_t>& region, int step, double blur_px)
        : W_(photo.width()), H_(photo.height()), step_(step), LW_((W_ - 1) / step + 1), LH_((H_ - 1) / step + 1) {
        const int W = W_, LW = LW_, LH = LH_;
        cv::Mat want(LH, LW, CV_32FC3), got(LH, LW, CV_32FC3);
        for (int j = 0; j < LH; ++j)
            for (int i = 0; i < LW; ++i) {
                const int x = i * step, y = j * step;
                const float* f = r.fur.pixel(x, y);
                const float* p = photo.pixel(x, y);
                float* w = want.ptr<float>(j) + 3 * i;
                float* g = got.ptr<float>(j) + 3 * i;
                const std::size_t idx = std::size_t(y) * W + x;
                const float k = region[idx] ? covered(r, idx) : 0.0f;
                for (int c = 0; c < 3; ++c) {
                    w[c] = p[c] * k;
                    g[c] = region[idx] ? f[c] : 0.0f;
                }
            }
        // Brightness is corrected at blur_px, hue at 3 x blur_px: the cheap passes are noisy (a
        // glint is a few bright samples), and a per-channel gain at the fine scale turned that
        // noise into coloured speckle (yellow and grey flecks on Marschner's cat); the photo's fur
        // colour varies slowly, its brightness does not.
        cv::Mat want_hue, got_hue;
        const double hue_blur = 3.0 * blur_px;
        cv::GaussianBlur(want, want_hue, cv::Size(0, 0), hue_blur, hue_blur, cv::BORDER_REFLECT);
        cv::GaussianBlur(got, got_hue, cv::Size(0, 0), hue_blur, hue_blur, cv::BORDER_REFLECT);
        cv::GaussianBlur(want, want, cv::Size(0, 0), blur_px, blur_px, cv::BORDER_REFLECT);
        cv::GaussianBlur(got, got, cv::Size(0, 0), blur_px, blur_px, cv::BORDER_REFLECT);
        std::vector<double> gsum(std::size_t(LW) * LH * 3, 0.0), gweight(std::size_t(LW) * LH, 0.0);
        for (int y = 0; y < LH; ++y)
            for (int x = 0; x < LW; ++x) {
                const float* g = got.ptr<float>(y) + 3 * x;
                const float* w = want.ptr<float>(y) + 3 * x;
                const float* gh = got_hue.ptr<float>(y) + 3 * x;
                const float* wh = want_hue.ptr<float>(y) + 3 * x;
                const float yg = luminance_of(g[0], g[1], g[2]), yw = luminance_of(w[0], w[1], w[2]);
                const float ygh = luminance_of(gh[0], gh[1], gh[2]), ywh = luminance_of(wh[0], wh[1], wh[2]);
                if (!(yg > 1e-5f) || !(ygh > 1e-7f) || !(ywh > 1e-7f)) continue;
                const std::size_t i = std::size_t(y) * LW + x;
                for (int c = 0; c < 3; ++c) {
                    const float hue = gh[c] > 1e-9f ? (wh[c] / ywh) / (gh[c] / ygh) : 1.0f;
                    gsum[3 * i + c] = std::clamp(yw / yg * hue, 0.25f, 4.0f);
                }
                gweight[i] = 1.0;
            }
        gains_ = push_pull_fill(LW, LH, std::move(gsum), std::move(gweight));
    }

    // The gain at an image position: its pixel's (step 1), or interpolated between the lattice's
    // cells, whose centres lie at (i step + 0.5, j step + 0.5).
    float at(float px, float py, int c) const {
        const int step = step_, LW = LW_, LH = LH_;
        if (step == 1) return cell(std::clamp(int(px), 0, W_ - 1), std::clamp(int(py), 0, H_ - 1), c);
        const float u = std::clamp((px - 0.5f) / float(step), 0.0f, float(LW - 1));
        const float v = std::clamp((py - 0.5f) / float(step), 0.0f, float(LH - 1));
        const int i0 = std::min(int(u), LW - 1), j0 = std::min(int(v), LH - 1);
        const int i1 = std::min(i0 + 1, LW - 1), j1 = std::min(j0 + 1, LH - 1);
        const float fu = u - float(i0), fv = v - float(j0);
        const float top = cell(i0, j0, c) + (cell(i1, j0, c) - cell(i0, j0, c)) * fu;
        const float bottom = cell(i0, j1, c) + (cell(i1, j1, c) - cell(i0, j1, c)) * fu;
        return top + (bottom - top) * fv;
    }

    // Hair h's root and tip colour times the gain where they lie (computed again where they are
    // written: 4 bytes a hair kept meanwhile, not 28, while the scene is kept), and the largest of
    // their channels.
    float gained(const Groom& work, std::size_t h, Rgb* nr, Rgb* nt) const {
        const HairPoint& a = work.points[work.first[h]];
        const HairPoint& b = work.points[work.first[h] + 3u * work.segments[h]];
        const Rgb rc = work.root_rgb(h), tc = work.tip_rgb(h);
        *nr = {rc.r * at(a.x, a.y, 0), rc.g * at(a.x, a.y, 1), rc.b * at(a.x, a.y, 2)};
        *nt = {tc.r * at(b.x, b.y, 0), tc.g * at(b.x, b.y, 1), tc.b * at(b.x, b.y, 2)};
        return std::max({nr->r, nr->g, nr->b, nt->r, nt->g, nt->b});
    }

private:
    float cell(int x, int y, int c) const {
        const float g = gains_[3 * (std::size_t(y) * LW_ + x) + std::size_t(c)];
        return g > 0 ? g : 1.0f;
    }

    int W_, H_, step_, LW_, LH_;
    std::vector<float> gains_;
};

// How much a pass raises the lights (1: not at all) for fur too dark for them: by what the
// brightest tenth of the hairs would need above an albedo of 1 (`need`: GainMap::gained's largest
// channels), damped (its square root: part of the fur's brightness, the highlights, grows with the
// lights but not with the colours), and at least half the fur's own deficit in log terms (fur
// too dark for its lights whose brightest tenth needs little more, a dark cushion under dim
// lights, would otherwise creep up a pass at a time). Only when the fur is darker than 0.98 of
// the photo's.
float light_raise(const std::vector<float>& need, double target, double rendered) {
    std::vector<float> sorted = need;
    auto nth = sorted.begin() + std::ptrdiff_t(0.9 * double(sorted.size() - 1));
    std::nth_element(sorted.begin(), nth, sorted.end());
    float k = std::sqrt(std::min(*nth, 4.0f));
    const bool too_dark = target > 0 && rendered < 0.98 * target;
    if (too_dark && rendered > 0) k = std::max(k, std::sqrt(std::min(4.0f, float(target / rendered))));
    return k > 1.02f && too_dark ? k : 1.0f;
}

// Each hair's colours times its gain, under lights raised by k: capped at an albedo of 1 after the
// lights' share (`need`, as light_raise took it). The hair's white highlight follows its colour
// (its whole response scales with the gain): where the fur's highlights make it brighter than the
// photo, the colours alone could not bring it down (a matte surface's picture has none to match).
void apply_gains(Groom& work, const GainMap& gains, const std::vector<float>& need, float k) {
    for (std::size_t h = 0; h < work.size(); ++h) {
        Rgb nr, nt;
        gains.gained(work, h, &nr, &nt);
        const float m = std::max(1.0f, need[h] / k) * k;
        auto brightness = [&] {
            const Rgb r = work.root_rgb(h), t = work.tip_rgb(h);
            return luminance_of(r.r + t.r, r.g + t.g, r.b + t.b);
        };
        const float was = brightness(), sheen = work.sheen(h);
        work.root_colour[h] = pack_colour({nr.r / m, nr.g / m, nr.b / m});
        work.tip_colour[h] = pack_colour({nt.r / m, nt.g / m, nt.b / m});
        if (was > 1e-6f) work.set_sheen(h, sheen * brightness() / was);
    }
}

}  // namespace

int calibration_pixel_step(int width, int height) {
    return std::max(1, int(std::ceil(std::sqrt(double(std::max(0, width)) * double(std::max(0, height)) / 2.0e6))));
}

CalibrationReport calibrate_colours(const Scene& scene, Groom& groom, LightRig& rig, const RenderOptions& options,
                                    const ColourCalibration& cal) {
    // Lights the artist added on top of the photo's (Light::added) are no part of what the photo
    // shows: the colours are solved under the photo's own lights, and the added ones then light
    // the fur on top of that, as they stand.
    if (has_added_lights(rig)) {
        LightRig solve = photo_lights(rig);
        RenderOptions o = options;
        if (o.share_rig && has_added_lights(*o.share_rig)) o.share_rig = nullptr;
        const CalibrationReport r = calibrate_colours(scene, groom, solve, o, cal);
        std::size_t i = 0;
        for (Light& l : rig.lights)
            if (!l.added) l = solve.lights[i++];
        rig.ambient = solve.ambient;
        return r;
    }
    CalibrationReport rep;
    const Document& doc = cal.document ? *cal.document : scene.doc;
    std::vector<std::uint8_t> chosen(groom.size());
    for (std::size_t h = 0; h < groom.size(); ++h) rep.hairs += chosen[h] = photo_coloured(doc, groom, h) ? 1 : 0;
    if (rep.hairs == 0 || cal.passes <= 0) return rep;
    // The passes scale the lights alike: the fur's shadow on the photo is weighted by the rig as
    // it came (RenderOptions::share_rig), so one map serves them all.
    const LightRig unscaled = rig;
    const int W = scene.photo.width(), H = scene.photo.height();
    // The passes render the pixels of a lattice (every step-th in x and y): its gain map is smooth
    // at blur_px lattice cells, so big pictures need not be rendered whole seven times.
    const int step = cal.pixel_step > 0 ? cal.pixel_step : calibration_pixel_step(W, H);
    RenderOptions cheap = pass_options(options, cal, unscaled, step);
    rep.pixel_step = step;
    // Only the calibrated hairs are rendered (other layers' fur would be counted as theirs).
    const bool some = rep.hairs < groom.size();
    Groom sub;
    if (some && options.reuse) options.reuse->clear();  // the groom's radii as grown, before they are copied
    if (some) sub = groom.filtered(chosen);
    Groom& work = some ? sub : groom;
    // Each pass borrows the groom's points, widened in place and put back after (no 16-byte copy
    // of every control point a pass: 2 GB at 24 MP), and the passes share one scene (BVH): only
    // the colours and lights change between them. The caller's RenderReuse when the passes render
    // its groom (the render after them shares it too), else one of the passes' own.
    cheap.scratch_groom = &work;
    RenderReuse own_reuse;
    if (some || !cheap.reuse) cheap.reuse = &own_reuse;
    const std::vector<std::uint8_t> region = solve_region(scene, doc, work);
    bool colours_only = false;  // the last pass changed the colours and not the lights
    std::vector<std::uint32_t> before_root, before_tip;  // the colours before it
    double chroma_before = 1.0;                         // and their fur's chromaticity delta
    for (int pass = 0; pass <= cal.passes; ++pass) {
        // Each pass its share of the calibration's progress.
        std::optional<TaskControl> part;
        if (cal.control) {
            cal.control->stage("calibrate", pass + 1, cal.passes + 1);
            part.emplace(*cal.control, float(pass) / float(cal.passes + 1), float(pass + 1) / float(cal.passes + 1));
            cheap.control = &*part;
        }
        RenderResult r = render(scene.photo, scene.depth.depth, work, rig, cheap);
        r.composite = Image();  // not needed here: its memory back before the gain map's
        // Dual: the later passes keep the first's multiple-scattering factors (fitted to the
        // path-traced bounces once), and so does the final render (CalibrationReport::dual_scale).
        if (cheap.dual_scale.empty()) cheap.dual_scale = r.dual_scale;
        const FurSums sums = fur_sums(scene.photo, r, region, step);
        const double target = sums.target_luminance(), rendered = sums.rendered_luminance();
        rep.luminance_ratio.push_back(target > 0 ? rendered / target : 1.0);
        const double chroma = sums.chromaticity_delta();
        const std::size_t nr = rep.luminance_ratio.size();
        // A correction of the colours alone that took the fur's brightness farther from the
        // photo's than the pass before it (by more than the passes' noise), and its colour no
        // nearer, is undone, and the passes stop: the fur's response to its colours is not
        // proportional (its highlights do not scale with them), and each such pass would take it
        // farther.
        if (colours_only && nr >= 2 && !(chroma < chroma_before) &&
            std::abs(rep.luminance_ratio[nr - 1] - 1.0) > std::abs(rep.luminance_ratio[nr - 2] - 1.0) + 0.5 * cal.converged) {
            std::copy(before_root.begin(), before_root.end(), work.root_colour.begin());
            std::copy(before_tip.begin(), before_tip.end(), work.tip_colour.begin());
            rep.luminance_ratio.pop_back();  // the fur is as the pass before measured it
            --rep.passes;
            break;
        }
        chroma_before = chroma;
        if (pass == cal.passes || !(rendered > 0)) break;
        // Converged: the last pass corrected the colours alone and moved the fur's brightness by
        // under cal.converged (the passes' own noise is a few tenths of a percent); the passes
        // after it would render the same fur again.
        if (colours_only && nr >= 2 && std::abs(rep.luminance_ratio[nr - 1] / rep.luminance_ratio[nr - 2] - 1.0) < cal.converged) break;
        colours_only = false;
        // Raised lights that made the fur too bright (they raise what the colours do not scale,
        // the highlights): lowered again, at most back to where they were.
        if (rep.light_scale > 1.0f && rendered > 1.05 * target) {
            const float k = std::max(1.0f / rep.light_scale, float(target / rendered));
            scale_lights(rig, k);
            rep.light_scale *= k;
            ++rep.passes;
            continue;  // (not colours_only)
        }
        const GainMap gains(r, scene.photo, region, step, cal.blur_px);
        std::vector<float> need(work.size());
        for (std::size_t h = 0; h < work.size(); ++h) {
            Rgb nr, nt;
            need[h] = gains.gained(work, h, &nr, &nt);
        }
        // Lights too dim for the photo are raised (light_raise) and the colours come down with
        // them; only in the first half of the passes (raising the lights also raises what the
        // colours do not scale, the highlights, which the passes after it correct), and the later
        // passes correct the colours alone (a model's response to its colour is not linear,
        // Chiang's least).
        float k = light_raise(need, target, rendered);
        if (k > 1.0f && pass + 1 < cal.passes) {
            scale_lights(rig, k);
            rep.light_scale *= k;
        } else {
            k = 1.0f;
            colours_only = true;
        }
        if (colours_only) {  // what this pass changes, kept until the next pass has measured it
            before_root.assign(work.root_colour.begin(), work.root_colour.end());
            before_tip.assign(work.tip_colour.begin(), work.tip_colour.end());
        }
        apply_gains(work, gains, need, k);
        ++rep.passes;
    }
    if (!some) rep.dual_scale = cheap.dual_scale;
    if (some)  // back into the groom, in order (filter keeps it)
        for (std::size_t h = 0, i = 0; h < groom.size(); ++h)
            if (chosen[h]) {
                groom.root_colour[h] = sub.root_colour[i];
                groom.tip_colour[h] = sub.tip_colour[i++];
            }
    return rep;
}

Groom grow_scene(const Scene& scene, const GroomOptions& options, const LightRig* lights) {
    const Surface surface(scene.depth.depth);
    // The albedo is attached here, not in load_scene: a Scene may have been moved since.
    std::vector<LayerMaps> maps = scene.maps;
    std::vector<Image> albedo;
    attach_albedo(scene, lights, maps, albedo);
    try {
        return groom_layers(scene.doc, surface, maps, options);
    } catch (const ProcessingError& e) {
        throw ProcessingError(scene.source + ": " + e.what());
    }
}

RenderOptions scene_render_options(const Scene& scene, const std::string& model) {
    RenderOptions opt = document_render_options(scene.doc, model);
    attach_holdouts(scene, opt);
    return opt;
}

void attach_holdouts(const Scene& scene, RenderOptions& opt) {
    opt.layer_holdout.assign(scene.holdouts.size(), nullptr);
    for (std::size_t l = 0; l < scene.holdouts.size(); ++l)
        if (!scene.holdouts[l].empty()) opt.layer_holdout[l] = &scene.holdouts[l];
}

RenderOptions document_render_options(const Document& doc, const std::string& model) {
    RenderOptions opt;
    const RenderSettings& rsd = doc.render;
    opt.samples_per_pixel = rsd.samples_per_pixel;
    opt.seed = rsd.seed;
    opt.min_width = rsd.min_width;
    opt.shadows = rsd.shadows;
    opt.shadow_on_photo = rsd.shadow_on_photo;
    opt.match_plate = rsd.match_plate;
    opt.noise_share = rsd.noise_threshold;
    opt.scattering = rsd.scattering;
    opt.bounces = rsd.bounces;
    for (const Layer& l : doc.layers) {
        opt.layer_models.push_back(shading_model_from_name(model.empty() ? l.shading_model : model));
        opt.layer_undercoat.push_back(l.undercoat ? 1 : 0);
        opt.layer_shading.push_back(l.shading);
    }
    return opt;
}

namespace {

// Each layer's fur rendered alone with `opt` (its samples, the calibrated dual factors); the
// layers that hold no hair get a clear picture. The groom is lent to each render (its radii
// widened in place and put back), so nothing but a layer's own hairs is copied.
std::vector<Image> render_layer_pictures(const Scene& scene, Groom& groom, const LightRig& lights, RenderOptions opt,
                                         std::size_t layers) {
    std::vector<Image> out;
    for (std::size_t l = 0; l < layers; ++l) {
        std::vector<std::uint8_t> keep(groom.size());
        std::size_t n = 0;
        for (std::size_t h = 0; h < groom.size(); ++h) n += keep[h] = groom.layer[h] == l ? 1 : 0;
        if (n == 0) {
            out.emplace_back(scene.photo.width(), scene.photo.height(), 4, 0.0f);
            continue;
        }
        if (n == groom.size()) {
            opt.scratch_groom = &groom;
            out.push_back(render(scene.photo, scene.depth.depth, groom, lights, opt).fur);
            continue;
        }
        Groom one = groom.filtered(keep);
        opt.scratch_groom = &one;
        out.push_back(render(scene.photo, scene.depth.depth, one, lights, opt).fur);
    }
    return out;
}

}  // namespace

std::vector<Image> layer_pictures(const Scene& scene, const Groom& groom, const LightRig& lights, int samples_per_pixel,
                                  const Document* document) {
    const Document& doc = document ? *document : scene.doc;
    RenderOptions opt = document_render_options(doc);
    attach_holdouts(scene, opt);
    opt.samples_per_pixel = samples_per_pixel;
    Groom copy = groom;
    return render_layer_pictures(scene, copy, lights, opt, doc.layers.size());
}

void write_render_exr(const std::string& path, const RenderResult& r, const Image& depth) {
    AtomicFile file(path);
    write_render_exr(file, r, depth);
    file.commit();
}

void write_render_exr(AtomicFile& file, const RenderResult& r, const Image& depth, const ExrWriteOptions& options) {
    write_exr(file, {{"R", &r.composite, 0, SampleType::Half},
                     {"G", &r.composite, 1, SampleType::Half},
                     {"B", &r.composite, 2, SampleType::Half},
                     {"A", &r.composite, 3, SampleType::Half},
                     {"fur.R", &r.fur, 0, SampleType::Half},
                     {"fur.G", &r.fur, 1, SampleType::Half},
                     {"fur.B", &r.fur, 2, SampleType::Half},
                     {"fur.A", &r.fur, 3, SampleType::Half},
                     {"depth.Z", &depth, 0, SampleType::Float},
                     {"shadow.Y", &r.shadow, 0, SampleType::Float}},
              options);
}

ShadowLimits shadow_limits(const Scene& scene, const Groom& groom, const Document* document) {
    const Document& doc = document ? *document : scene.doc;
    const int W = scene.photo.width(), H = scene.photo.height();
    std::vector<float> reach(doc.layers.size(), -1.0f);
    // A layer without a matte roots where its strokes put hairs: its roots stand for the matte
    // (each root pixel a matte pixel), so its shadow falls near its fur, not over the whole photo.
    std::vector<cv::Mat> roots(doc.layers.size());
    for (std::size_t h = 0; h < groom.size(); ++h) {
        const std::uint16_t l = groom.layer[h];
        if (l >= reach.size()) continue;
        const HairPoint& a = groom.points[groom.first[h]];
        if (l >= scene.mattes.size() || scene.mattes[l].empty()) {
            if (roots[l].empty()) roots[l] = cv::Mat(H, W, CV_8U, cv::Scalar(255));
            roots[l].at<unsigned char>(std::clamp(int(a.y), 0, H - 1), std::clamp(int(a.x), 0, W - 1)) = 0;
        }
        const HairPoint& b = groom.points[groom.first[h] + 3u * groom.segments[h]];
        // The hair's reach: its farthest control point from the root (a curl may pass the tip).
        float r = std::hypot(b.x - a.x, b.y - a.y);
        for (int k = 1; k < 3 * groom.segments[h]; ++k) {
            const HairPoint& q = groom.points[groom.first[h] + std::uint32_t(k)];
            r = std::max(r, std::hypot(q.x - a.x, q.y - a.y));
        }
        reach[l] = std::max(reach[l], r);
    }
    // A rooted layer's roots are samples of where it grows, a few pixels apart at its sparse edge.
    constexpr float kRootSpacing = 4.0f;
    ShadowLimits out;
    out.receivers = Image(W, H, 1, 0.0f);
    for (std::size_t l = 0; l < doc.layers.size(); ++l) {
        const bool matted = l < scene.mattes.size() && !scene.mattes[l].empty();
        if (matted && scene.mattes[l].same_size(scene.photo)) {
            if (out.outline.empty()) out.outline = Image(W, H, 1, 0.0f);
            max_into(out.outline, scene.mattes[l]);
        }
        if (reach[l] < 0) continue;  // no hairs
        const Image* holdout = l < scene.holdouts.size() && !scene.holdouts[l].empty() ? &scene.holdouts[l] : nullptr;
        cv::Mat d;
        if (matted) {
            const Image& m = scene.mattes[l];
            cv::Mat in(H, W, CV_8U);
            for (int y = 0; y < H; ++y)
                for (int x = 0; x < W; ++x) in.at<unsigned char>(y, x) = m.at(x, y) > 0.0f ? 0 : 255;  // hairs root wherever the matte is not 0
            cv::distanceTransform(in, d, cv::DIST_L2, cv::DIST_MASK_PRECISE);
        } else {
            cv::distanceTransform(roots[l], d, cv::DIST_L2, cv::DIST_MASK_PRECISE);
            // Where a matte-less layer roots is the artist's outline of the animal there: the
            // photo under it already shows that fur's own shading, as under a matte.
            if (out.outline.empty()) out.outline = Image(W, H, 1, 0.0f);
            for (int y = 0; y < H; ++y)
                for (int x = 0; x < W; ++x)
                    if (d.at<float>(y, x) <= kRootSpacing) out.outline.at(x, y) = 1.0f;
        }
        // The shadow ray's footprint: a pixel beyond the tips; a rooted layer's: the roots' spacing.
        const float r = reach[l] + (matted ? 1.5f : kRootSpacing);
        for (int y = 0; y < H; ++y)
            for (int x = 0; x < W; ++x) {
                if (d.at<float>(y, x) > r) continue;
                // What lies in front of the fur takes none of its shadow (a soft holdout edge: some).
                const float v = holdout ? 1.0f - std::clamp(holdout->at(x, y), 0.0f, 1.0f) : 1.0f;
                out.receivers.at(x, y) = std::max(out.receivers.at(x, y), v);
            }
    }
    return out;
}

Image shadow_receivers(const Scene& scene, const Groom& groom, const Document* document) {
    return shadow_limits(scene, groom, document).receivers;
}

ProjectPictures project_pictures(const Scene& scene, const Groom& groom, const LightRig& lights, int spp, const TaskControl* control,
                                 const Document* document) {
    return project_pictures(scene, Groom(groom), lights, spp, control, document);
}

namespace {
// Where the photo takes the fur's shadow and where it shows the animal already (shadow_limits):
// `limits` holds them for `opt`.
void attach_shadow_limits(const Scene& scene, const Groom& groom, const Document& doc, RenderOptions& opt, ShadowLimits& limits) {
    limits = shadow_limits(scene, groom, &doc);
    if (!limits.receivers.empty()) opt.shadow_receivers = &limits.receivers;
    if (!limits.outline.empty()) opt.shadow_outline = &limits.outline;
}

}  // namespace

ProjectPictures project_pictures(const Scene& scene, Groom&& groom, const LightRig& lights_in, int spp, const TaskControl* control,
                                 const Document* document) {
    const Document& doc = document ? *document : scene.doc;
    LightRig lights = lights_in;
    RenderOptions opt = document_render_options(doc);
    attach_holdouts(scene, opt);
    opt.samples_per_pixel = spp;
    // The shares of the progress: the calibration's cheap passes, the layers drawn alone, the
    // merged picture, by their samples.
    const ColourCalibration defaults;
    const bool calibrating = doc.lights.calibrate;
    std::vector<std::uint8_t> visible(groom.size());
    std::size_t shown = 0;
    for (std::size_t h = 0; h < groom.size(); ++h)
        shown += visible[h] = groom.layer[h] < doc.layers.size() && doc.layers[groom.layer[h]].visible;
    // One layer holding every hair, and shown: its picture is the merged render's fur (the same
    // hairs, options and samples), so it is not rendered twice.
    const bool one_layer = shown > 0 && shown == groom.size() &&
                           std::all_of(groom.layer.begin(), groom.layer.end(), [&](std::uint16_t l) { return l == groom.layer[0]; });
    const float cal_cost = calibrating ? float((defaults.passes + 1) * defaults.samples_per_pixel) : 0.0f;
    const float layers_cost = one_layer ? 0.0f : float(spp * std::max<std::size_t>(1, doc.layers.size()));
    const float total = cal_cost + layers_cost + float(spp);
    std::optional<TaskControl> cal_part, layers_part, merged_part;
    if (control) {
        cal_part.emplace(*control, 0.0f, cal_cost / total);
        layers_part.emplace(*control, cal_cost / total, (cal_cost + layers_cost) / total);
        merged_part.emplace(*control, (cal_cost + layers_cost) / total, 1.0f);
    }
    // The calibration's passes and the merged picture share one scene (BVH) when nothing renders
    // between them (one layer).
    RenderReuse reuse;
    opt.reuse = &reuse;
    const LightRig unscaled = lights;  // the shadow on the photo's weights (RenderOptions::share_rig)
    if (calibrating) {
        ColourCalibration cc;
        cc.control = control ? &*cal_part : nullptr;
        cc.document = &doc;
        opt.share_rig = &unscaled;
        // Its passes see the shadows the merged render draws (render_scene's own, below).
        RenderOptions co = opt;
        ShadowLimits limits;
        attach_shadow_limits(scene, groom, doc, co, limits);
        opt.dual_scale = calibrate_colours(scene, groom, lights, co, cc).dual_scale;
    }
    // The layers' pictures and the merged one render with the calibration's dual factors, so a
    // layer looks in other programs as it does in the merged picture and the render.
    ProjectPictures out;
    if (!one_layer) {
        reuse.clear();  // the layers render other grooms (their subsets)
        RenderOptions lo = opt;
        lo.reuse = nullptr;
        lo.control = control ? &*layers_part : nullptr;
        out.layers = render_layer_pictures(scene, groom, lights, lo, doc.layers.size());
    }
    if (shown < groom.size()) {
        reuse.clear();  // the hairs change
        groom.filter(visible);
    }
    opt.control = control ? &*merged_part : nullptr;
    opt.scratch_groom = &groom;
    RenderResult merged = render_scene(scene, groom, lights, opt, false, &doc);  // calibrated above
    if (one_layer) {
        out.layers.resize(doc.layers.size());
        for (std::size_t l = 0; l < doc.layers.size(); ++l)
            out.layers[l] = l == groom.layer[0] ? std::move(merged.fur) : Image(scene.photo.width(), scene.photo.height(), 4, 0.0f);
    }
    out.merged = std::move(merged.composite);
    return out;
}


// The least fine detail (sRGB luma, photo_fine_detail) adaptive sampling measures its threshold
// against: the photos Pelt is tuned on show 0.036-0.10 inside their fur.
constexpr double kNoiseDetailFloor = 0.02;

RenderResult render_scene(const Scene& scene, Groom& groom, LightRig& rig, RenderOptions opt, bool calibrate,
                          const Document* document, CalibrationReport* report, int calibration_step, const FitUse* fit) {
    const Document& doc = document ? *document : scene.doc;
    const SceneFit* prepared = fit ? fit->prepared : nullptr;
    SceneFit* made = fit ? fit->made : nullptr;
    if (prepared && (prepared->hairs != groom.size() || groom_digest(groom) != prepared->groom_digest))
        throw ProcessingError(scene.source + ": the hairs grown (" + std::to_string(groom.size()) +
                              ") are not those its prepared fit was made for (" + std::to_string(prepared->hairs) +
                              "): prepare the document again with this version of Pelt");
    if (made) {
        *made = SceneFit();
        made->rig_before = rig;
        made->hairs = groom.size();
        made->groom_digest = groom_digest(groom);
    }
    // What the fit measured from the photo, as this render would measure it.
    if (prepared && prepared->plate_measured) opt.plate = prepared->plate;
    if (prepared && prepared->noise_threshold > 0.0f && !(opt.noise_threshold > 0.0f)) opt.noise_threshold = prepared->noise_threshold;
    attach_holdouts(scene, opt);
    // The calibration's passes and the render after them share one scene (BVH) when they render
    // the same hairs.
    RenderReuse reuse;
    if (!opt.reuse) opt.reuse = &reuse;
    // With a control, the calibration's cheap passes and the final render share its progress by
    // their samples.
    std::optional<TaskControl> calibrating, final_part;
    // The fur's shadow falls on the receivers only, in the calibration's passes as in the render
    // (so the colours are solved for the shadows the render draws, and both share them).
    ShadowLimits limits;
    attach_shadow_limits(scene, groom, doc, opt, limits);
    // The plate's sharpness where the fur is in the photo (the plane the camera focused on: the
    // mattes and where matte-less layers root, else where the fur reaches), its grain over the whole photo: from the photo alone,
    // so a region measures what the whole render does.
    if (opt.match_plate && !opt.plate.measured()) {
        const Image& focus = limits.outline.empty() ? limits.receivers : limits.outline;
        opt.plate = measure_plate(scene.photo, focus.empty() ? nullptr : &focus);
    }
    // Adaptive sampling to a share of the photo's own fine detail where the fur is (as the plate's
    // sharpness), from the photo alone so a region samples as the whole render does. A plate
    // smoother than a soft photo (a CG plate, a matcap) hides less: its detail counts as
    // kNoiseDetailFloor, or the threshold would ask every pixel for the most samples.
    if (opt.noise_share > 0.0f && !(opt.noise_threshold > 0.0f)) {
        const Image& focus = limits.outline.empty() ? limits.receivers : limits.outline;
        const double detail = std::max(kNoiseDetailFloor, photo_fine_detail(scene.photo, focus.empty() ? nullptr : &focus));
        opt.noise_threshold = float(double(opt.noise_share) * detail);
    }
    if (made) {
        made->plate_measured = opt.plate.measured();
        if (made->plate_measured) made->plate = opt.plate;
        made->noise_threshold = opt.noise_threshold;
    }
    if (calibrate && doc.lights.calibrate && prepared && prepared->calibrated) {
        // The calibration's outcome as it was: the hairs' colours, the lights, the dual factors.
        const LightRig unscaled = rig;
        std::copy(prepared->root_colour.begin(), prepared->root_colour.end(), groom.root_colour.begin());
        std::copy(prepared->tip_colour.begin(), prepared->tip_colour.end(), groom.tip_colour.begin());
        rig = prepared->rig_after;
        if (opt.dual_scale.empty()) opt.dual_scale = prepared->dual_scale;
        if (report) *report = prepared->report;
        if (made) {
            *made = *prepared;
            made->key.clear();
        }
        if (fit->fit_only) return {};
        opt.share_rig = &unscaled;
        if (opt.control) opt.control->stage("render");
        RenderResult out = render(scene.photo, scene.depth.depth, groom, rig, opt);
        out.calibration_passes = int(prepared->report.luminance_ratio.size());
        return out;
    }
    if (calibrate && doc.lights.calibrate) {
        ColourCalibration cc;
        cc.document = &doc;
        cc.pixel_step = calibration_step;
        if (opt.control) {
            const float c = float((cc.passes + 1) * cc.samples_per_pixel), share = c / (c + float(std::max(1, opt.samples_per_pixel)));
            calibrating.emplace(*opt.control, 0.0f, share);
            final_part.emplace(*opt.control, share, 1.0f);
            cc.control = &*calibrating;
        }
        const LightRig unscaled = rig;
        RenderOptions co = opt;
        co.share_rig = &unscaled;
        const auto t0 = std::chrono::steady_clock::now();
        const CalibrationReport r = calibrate_colours(scene, groom, rig, co, cc);
        const double calibration_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        if (opt.dual_scale.empty()) opt.dual_scale = r.dual_scale;
        if (report) *report = r;
        if (made) {
            made->calibrated = true;
            made->rig_after = rig;
            made->root_colour.assign(groom.root_colour.begin(), groom.root_colour.end());
            made->tip_colour.assign(groom.tip_colour.begin(), groom.tip_colour.end());
            made->dual_scale = opt.dual_scale;
            made->report = r;
        }
        if (fit && fit->fit_only) return {};
        if (final_part) opt.control = &*final_part;
        // The render after the passes: its shadow on the photo weighted as theirs was.
        opt.share_rig = &unscaled;
        if (opt.control) opt.control->stage("render");
        RenderResult out = render(scene.photo, scene.depth.depth, groom, rig, opt);
        out.calibration_seconds = calibration_seconds;
        out.calibration_passes = int(r.luminance_ratio.size());
        return out;
    }
    if (made) made->rig_after = rig;
    if (fit && fit->fit_only) return {};
    if (opt.control) opt.control->stage("render");
    return render(scene.photo, scene.depth.depth, groom, rig, opt);
}

void save_scene_project(const Scene& scene, const Groom& groom, const LightRig& lights, const std::string& path,
                        bool cache_depth, int picture_spp, const TaskControl* control) {
    save_scene_project(scene, Groom(groom), lights, path, cache_depth, picture_spp, control);
}

void save_scene_project(const Scene& scene, Groom&& groom, const LightRig& lights, const std::string& path, bool cache_depth,
                        int picture_spp, const TaskControl* control) {
    const ProjectPictures pictures = project_pictures(scene, std::move(groom), lights, picture_spp, control);
    check_cancelled(control);  // nothing is written once cancelled
    ProjectSaveOptions o;
    o.layer_pictures = &pictures.layers;
    o.merged = &pictures.merged;
    o.photo = &scene.photo;
    if (cache_depth) {
        o.depth = &scene.depth.depth;
        o.depth_key = depth_key(scene.doc.depth, scene.photo, scene.depth_matte.empty() ? nullptr : &scene.depth_matte);
    }
    save_project(scene.doc, path, o);
}

}  // namespace pelt
