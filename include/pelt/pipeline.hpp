// The pipeline from a document file to hairs: load the document, its photo and maps, estimate the
// depth, grow the groom. Shared by pelt-cli's groom and render and by the app.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "pelt/depth.hpp"
#include "pelt/document.hpp"
#include "pelt/groom.hpp"
#include "pelt/image.hpp"
#include "pelt/image_io.hpp"
#include "pelt/lighting.hpp"

namespace pelt {

struct Scene {
    std::string source;                  // the document's file name, for messages
    Document doc;
    Image photo;                         // linear premultiplied RGBA
    Image depth_matte;                   // the region the depth was estimated over (empty: whole photo)
    DepthResult depth;
    // Per layer: its images (empty when the layer has none) and the views the groom reads.
    std::vector<Image> mattes, length_maps, density_maps;
    std::vector<LayerMaps> maps;
};

// Loads a document (JSON) with everything it refers to, checks it against the photo, and
// estimates the depth. The depth's region is the union of the visible layers' mattes when every
// visible layer has one, else the whole photo. Throws InputError naming the bad file.
Scene load_scene(const std::string& document_path, const ReadOptions& read = {}, const TaskControl* control = nullptr);

// The lights the scene's document asks for, from the background outside every fur matte (or the
// document's background matte). `mode` overrides the document's light mode when given.
LightRig scene_lights(const Scene& scene, const LightMode* mode = nullptr, const ReadOptions& read = {});

// Per pixel, the luminance a white diffuse surface with the depth's normals reflects under `rig`:
// ambient + sum of colour x max(0, n . l) / pi, smoothed over about 7 px.
Image diffuse_shading(const Image& depth, const LightRig& rig);

// Grows every visible layer of the scene. With `lights`, hair colours taken from the photo
// (photo_colour) are divided by the diffuse shading those lights give each pixel; without, by the
// photo's white.
Groom grow_scene(const Scene& scene, const GroomOptions& options = {}, const LightRig* lights = nullptr);

}  // namespace pelt
