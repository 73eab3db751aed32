// RayScene's construction (see ray_scene.hpp).
#include "render/ray_scene.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "pelt/error.hpp"
#include "render/basics.hpp"

namespace pelt::rendering {

namespace {

void embree_error(void*, RTCError code, const char* str) {
    // Errors are checked where they matter (rtcGetDeviceError after building); this keeps Embree
    // from printing to stderr.
    (void)code;
    (void)str;
}

bool embree_memory(void* ptr, ssize_t bytes, bool) {
    static_cast<std::atomic<long long>*>(ptr)->fetch_add(bytes);
    return true;
}

}  // namespace

EmbreeDevice::EmbreeDevice() {
    device_ = rtcNewDevice("verbose=0");
    if (!device_) throw ProcessingError("render: cannot start Embree (rtcNewDevice failed)");
    rtcSetDeviceErrorFunction(device_, embree_error, nullptr);
    rtcSetDeviceMemoryMonitorFunction(device_, embree_memory, &bytes_);
}

EmbreeDevice::~EmbreeDevice() {
    if (device_) rtcReleaseDevice(device_);
}

RayScene::RayScene(const Image& depth, const Groom& g, const RenderOptions& opt, Groom* scratch) {
    scene_.reset(rtcNewScene(device_.get()));
    // Not RTC_SCENE_FLAG_COMPACT: its smaller nodes slow the long shadow walks through the fur
    // (docs/performance.md) for little memory beside the hairs' own.
    rtcSetSceneFlags(scene(), RTCSceneFlags(RTC_SCENE_FLAG_CONTEXT_FILTER_FUNCTION));
    rtcSetSceneBuildQuality(scene(), RTC_BUILD_QUALITY_MEDIUM);
    rmin_ = 0.5f * std::max(0.0f, opt.min_width);
    top_ = 0;
    widen(g, scratch);
    index_segments(g);
    attach_hairs(g);
    attach_surface(depth);
    rtcCommitScene(scene());
    const RTCError err = rtcGetDeviceError(device_.get());
    if (err != RTC_ERROR_NONE) throw ProcessingError("render: Embree could not build the scene (error " + std::to_string(int(err)) + ")");
    top_ += 10.0f;
}

// The control points Embree traces, each radius at least the minimum footprint's: the lent
// groom's own (their radii as grown kept), or a copy.
void RayScene::widen(const Groom& g, Groom* scratch) {
    const float rmin = rmin_;
    const std::size_t npts = g.points.size();
    if (scratch && scratch == &g && npts > 0) {
        // In place: the radii as grown kept (for the opacities and to put back), then widened.
        // Embree reads 16 bytes past the last vertex: the buffer keeps one more point's room.
        if (g.points.capacity() <= npts) scratch->points.reserve(npts + 1);
        lent_.radius.resize(npts);
        lent_.groom = scratch;
        lent_.data = scratch->points.data();
        for (std::size_t i = 0; i < npts; ++i) {
            HairPoint& p = scratch->points[i];
            lent_.radius[i] = p.radius;
            const float r = std::max(p.radius, 1e-4f);
            p.radius = std::max(r, rmin);
            top_ = std::max(top_, p.z + p.radius);
        }
        vertices_ = g.points.data();
    } else {
        points_ = g.points.data();
        verts.resize(npts + 1);  // one more: Embree reads 16 bytes past the last vertex
        for (std::size_t i = 0; i < npts; ++i) {
            HairPoint p = g.points[i];
            const float r = std::max(p.radius, 1e-4f);
            p.radius = std::max(r, rmin);
            verts[i] = p;
            top_ = std::max(top_, p.z + p.radius);
        }
        verts.back() = npts == 0 ? HairPoint{0, 0, 0, 0} : verts[npts - 1];
        vertices_ = verts.data();
    }
}

// Per segment: its first control point (Embree's index buffer), its hair and its place in it.
void RayScene::index_segments(const Groom& g) {
    const std::size_t nseg = g.segment_count();
    index.reserve(nseg);
    seg_hair.reserve(nseg);
    seg_index.reserve(nseg);
    for (std::size_t h = 0; h < g.size(); ++h)
        for (int s = 0; s < g.segments[h]; ++s) {
            index.push_back(g.first[h] + std::uint32_t(3 * s));
            seg_hair.push_back(std::uint32_t(h));
            seg_index.push_back(std::uint8_t(s));
        }
}

// Hairs: flat (camera-facing) cubic Bezier ribbons, one primitive per segment. Sub-pixel hairs are
// widened to the minimum footprint and made proportionally transparent (widen, opacity_of), so
// their coverage stays right and thin hair neither aliases nor vanishes.
void RayScene::attach_hairs(const Groom& g) {
    const std::size_t nseg = index.size();
    if (nseg > 0) {
        RTCGeometry geom = rtcNewGeometry(device_.get(), RTC_GEOMETRY_TYPE_FLAT_BEZIER_CURVE);
        rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT4, vertices_, 0, sizeof(HairPoint),
                                   g.points.size());
        rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT, index.data(), 0, sizeof(std::uint32_t),
                                   nseg);
        rtcSetGeometryMask(geom, kHairMask);
        rtcCommitGeometry(geom);
        hair_geom = rtcAttachGeometry(scene(), geom);
        rtcReleaseGeometry(geom);
    }
}

void RayScene::attach_surface(const Image& depth) {
    // The depth surface as triangles, for hair shadow rays (the body shadows its own fur). At most
    // about 4 M triangles: coarser steps on big photos (the shadow of a body needs no pixel detail).
    const int W = depth.width(), H = depth.height();
    const int step = std::max(1, int(std::ceil(std::sqrt(double(W) * H / 2.0e6))));
    const int mw = (W - 1) / step + 1, mh = (H - 1) / step + 1;
    surf_verts_.resize(std::size_t(mw) * mh * 3 + 1);
    for (int j = 0; j < mh; ++j)
        for (int i = 0; i < mw; ++i) {
            const int x = std::min(i * step, W - 1), y = std::min(j * step, H - 1);
            float* v = &surf_verts_[(std::size_t(j) * mw + i) * 3];
            v[0] = float(x) + 0.5f;
            v[1] = float(y) + 0.5f;
            v[2] = depth.at(x, y);
            top_ = std::max(top_, v[2]);
        }
    if (mw > 1 && mh > 1) {
        surf_tris_.reserve(std::size_t(mw - 1) * (mh - 1) * 6);
        for (int j = 0; j + 1 < mh; ++j)
            for (int i = 0; i + 1 < mw; ++i) {
                const std::uint32_t a = std::uint32_t(j * mw + i), b = a + 1, c = a + std::uint32_t(mw), d = c + 1;
                surf_tris_.insert(surf_tris_.end(), {a, b, d, a, d, c});
            }
        RTCGeometry geom = rtcNewGeometry(device_.get(), RTC_GEOMETRY_TYPE_TRIANGLE);
        rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, surf_verts_.data(), 0,
                                   3 * sizeof(float), std::size_t(mw) * mh);
        rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, surf_tris_.data(), 0,
                                   3 * sizeof(std::uint32_t), surf_tris_.size() / 3);
        rtcSetGeometryMask(geom, kSurfaceMask);
        rtcCommitGeometry(geom);
        surface_geom = rtcAttachGeometry(scene(), geom);
        rtcReleaseGeometry(geom);
    }
}

}  // namespace pelt::rendering
