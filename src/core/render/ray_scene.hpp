// RayScene: the Embree scene a render traces: the hairs as flat cubic Bezier ribbons (widened to
// the minimum footprint), the depth surface as triangles, and what the shading reads of them (each
// segment's hair, its control points, their opacity).
#pragma once

#include <embree3/rtcore.h>

#include <atomic>
#include <cstdint>
#include <memory>
#include <vector>

#include "pelt/groom.hpp"
#include "pelt/image.hpp"
#include "pelt/render.hpp"

namespace pelt::rendering {

// One Embree device, its errors kept quiet (they are checked where they matter) and the bytes it
// holds counted.
class EmbreeDevice {
public:
    EmbreeDevice();  // throws ProcessingError
    ~EmbreeDevice();
    EmbreeDevice(const EmbreeDevice&) = delete;
    EmbreeDevice& operator=(const EmbreeDevice&) = delete;
    RTCDevice get() const { return device_; }
    std::size_t bytes() const { return bytes_.load() > 0 ? std::size_t(bytes_.load()) : 0; }

private:
    RTCDevice device_ = nullptr;
    std::atomic<long long> bytes_{0};
};

// The scene a render traces and the buffers its geometries read: one builder per geometry (the
// hairs, the depth surface), on a device of its own.
class RayScene {
public:
    // With `scratch` (the same groom, lent for the render), its points are widened in place and
    // traced from its own buffer instead of a copy (16 bytes a control point less); their radii as
    // grown are kept (4 bytes a control point) and put back when the scene goes, thrown or not.
    RayScene(const Image& depth, const Groom& groom, const RenderOptions& opt, Groom* scratch = nullptr);
    RayScene(const RayScene&) = delete;
    RayScene& operator=(const RayScene&) = delete;

    RTCScene scene() const { return scene_.get(); }
    float top() const { return top_; }
    std::size_t bytes() const { return device_.bytes(); }

    // Per segment: the hair it belongs to and its index in the hair.
    std::vector<std::uint32_t> seg_hair;
    std::vector<std::uint8_t> seg_index;
    // Render vertices (widened radii): a copy of the groom's points, or the scratch groom's own.
    // Their opacity comes from the radii as grown (opacity_of): the groom's when they are a copy,
    // so it costs no memory; the lent groom's kept radii (4 bytes a control point: 0.5 GB at 32 M
    // hairs) when widened in place.
    std::vector<HairPoint> verts;
    std::vector<std::uint32_t> index;
    const HairPoint& vertex(std::uint32_t v) const { return vertices_[v]; }
    std::size_t lent_bytes() const { return lent_.radius.capacity() * sizeof(float); }
    unsigned hair_geom = RTC_INVALID_GEOMETRY_ID, surface_geom = RTC_INVALID_GEOMETRY_ID;
    float shadow_opacity = 1.0f;

    // A control point's radius as grown (before widening).
    float grown_radius(std::uint32_t v) const { return lent_.radius.empty() ? points_[v].radius : lent_.radius[v]; }
    // A control point's opacity: a hair thinner than the minimum footprint is widened to it and
    // made as much more transparent (its coverage stays right).
    float opacity_of(std::uint32_t v) const {
        const float r = std::max(grown_radius(v), 1e-4f);
        return r < rmin_ ? r / rmin_ : 1.0f;
    }
    float opacity_at(unsigned seg, float u) const {
        const std::uint32_t v0 = index[seg];
        const float a = opacity_of(v0), b = opacity_of(v0 + 3);
        return a + (b - a) * u;
    }

private:
    void widen(const Groom& g, Groom* scratch);
    void index_segments(const Groom& g);
    void attach_hairs(const Groom& g);
    void attach_surface(const Image& depth);

    EmbreeDevice device_;  // first: it outlives the scene
    const HairPoint* points_ = nullptr;    // the groom's
    // A groom widened in place: its radii as grown, put back when the scene goes (a member, so
    // that happens even when the constructor throws).
    struct LentRadii {
        Groom* groom = nullptr;
        const HairPoint* data = nullptr;  // its points' buffer when lent (not put back into another)
        std::vector<float> radius;
        LentRadii() = default;
        LentRadii(const LentRadii&) = delete;
        LentRadii& operator=(const LentRadii&) = delete;
        ~LentRadii() {
            if (groom && groom->points.data() == data && groom->points.size() == radius.size())
                for (std::size_t i = 0; i < radius.size(); ++i) groom->points[i].radius = radius[i];
        }
    } lent_;
    const HairPoint* vertices_ = nullptr;  // what Embree traces: verts, or the scratch groom's points
    float rmin_ = 0.0f;
    std::unique_ptr<RTCSceneTy, void (*)(RTCScene)> scene_{nullptr, rtcReleaseScene};  // released before the device
    float top_ = 0;
    std::vector<float> surf_verts_;
    std::vector<std::uint32_t> surf_tris_;
};

}  // namespace pelt::rendering
