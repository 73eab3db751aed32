// The final render with Embree 3. See pelt/render.hpp.
//
// Camera: the photo's own viewpoint, an orthographic view along -z: a ray for image point (x, y)
// starts above everything at (x, y, z_top) and travels along (0, 0, -1), so a hair root at pixel
// (x, y) appears exactly at (x, y). Because the depth surface is a height field seen straight on,
// a ray meets it at z = height(x, y): a hair hit below that height is behind the skin, and so is
// every later hit; primary rays need only the hair geometry.
#include "pelt/render.hpp"

#include <embree3/rtcore.h>
#include <xmmintrin.h>
#include <pmmintrin.h>

#include <algorithm>
#include <numeric>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <memory>
#include <mutex>

#include "pelt/error.hpp"
#include "pelt/shading.hpp"
#include "random.hpp"

namespace pelt {

ShadingModel shading_model_from_name(const std::string& name) {
    if (name == "kajiya-kay") return ShadingModel::KajiyaKay;
    if (name == "marschner") return ShadingModel::Marschner;
    if (name == "chiang") return ShadingModel::Chiang;
    throw UsageError("unknown shading model '" + name + "' (kajiya-kay, marschner or chiang)");
}

namespace {

constexpr unsigned kHairMask = 1u, kSurfaceMask = 2u;
// Dual scattering's forward albedo a_f of the hairs between a light and the photo under them: a
// mid-brown fibre's (Chiang, colour 0.3; Kajiya-Kay's diffuse fibre of colour 0.6 alike), grey so
// the fur's shadow keeps the photo's hue.
constexpr float kPhotoForwardAlbedo = 0.3f;
constexpr float kMaxOutputSample = 65504.0f;  // the largest half float
// Dual: the share of the uniform environment a hair on a body sees at most (the upper half).
constexpr float kAmbientSky = 0.5f;
const ShadingParams kDefaultShading{};
// The pixels a worker renders at a time: big enough that the ring of pixels a splatting tile
// samples around itself costs few rays (about 6 %), small enough to share the work out.
constexpr int kTile = 32;
// The per-sample random streams of a pixel are numbered below this (sample_rng).
constexpr int kMaxSamplesPerPixel = 4096;
// The dual fit's probes: about this many camera samples per render (on a grid), and the fewest
// hits of a layer its factor is fitted from (fewer: 1).
constexpr double kDualProbes = 32768.0;
constexpr double kDualMinProbes = 128.0;
constexpr double kDualPrior = 2048.0;
constexpr int kDualPaths = 2;  // path-traced bounces per probe

// The dual fit's bins (pelt/render.hpp): the number of hair layers over a pixel (fur_density) at
// 2^(b - 2), interpolated linearly in log2.
constexpr int kDualBins = kDualScaleBins;
struct DualBin {
    int lo;   // the bin below, 0 .. kDualBins - 2
    float t;  // the weight of lo + 1
};
inline DualBin density_bin(const Image& density, float x, float y) {
    const int ix = std::clamp(int(x), 0, density.width() - 1), iy = std::clamp(int(y), 0, density.height() - 1);
    const float u = std::clamp(std::log2(std::max(density.at(ix, iy), 1e-6f)) + 2.0f, 0.0f, float(kDualBins - 1));
    const int lo = std::min(int(u), kDualBins - 2);
    return {lo, u - float(lo)};
}

// Chiang's longitudinal roughness beta_m whose R lobe has standard deviation `width` (radians):
// the inverse of sqrt(v) = 0.726 beta_m + 0.812 beta_m^2 + 3.7 beta_m^20 (Chiang 2016 eq. 7), by
// fixed-point iteration (it converges for every width up to a radian).
inline float chiang_beta_m_for_width(float width) {
    float b = std::clamp(width / 0.726f, 0.01f, 1.0f);
    for (int i = 0; i < 12; ++i) b = std::clamp((width - 0.812f * b * b - 3.7f * std::pow(b, 20.0f)) / 0.726f, 0.01f, 1.0f);
    return b;
}

// Importance sampling of the tent filter of radius 1: offsets in (-1, 1) with density 1 - |x|.
inline float tent(float u) { return u < 0.5f ? std::sqrt(2.0f * u) - 1.0f : 1.0f - std::sqrt(2.0f - 2.0f * u); }

inline float luminance(Rgb c) { return luminance_of(c.r, c.g, c.b); }
inline Rgb operator*(Rgb a, Rgb b) { return {a.r * b.r, a.g * b.g, a.b * b.b}; }
inline Rgb operator*(Rgb a, float s) { return {a.r * s, a.g * s, a.b * s}; }
inline Rgb operator+(Rgb a, Rgb b) { return {a.r + b.r, a.g + b.g, a.b + b.b}; }

// The groom's packed 8-bit sRGB colours, linear.
inline Rgb unpack(std::uint32_t c) { return unpack_colour(c); }

// Everything Embree needs, owned here: the device, the scene, and the buffers the geometries read.
class RayScene {
public:
    // With `scratch` (the same groom, lent for the render), its points are widened in place and
    // traced from its own buffer instead of a copy (16 bytes a control point less); their radii as
    // grown are kept (4 bytes a control point) and put back when the scene goes, thrown or not.
    RayScene(const Image& depth, const Groom& groom, const RenderOptions& opt, Groom* scratch = nullptr);
    ~RayScene() {
        if (scene_) rtcReleaseScene(scene_);
        if (device_) rtcReleaseDevice(device_);
    }
    RayScene(const RayScene&) = delete;
    RayScene& operator=(const RayScene&) = delete;

    RTCScene scene() const { return scene_; }
    float top() const { return top_; }
    std::size_t bytes() const { return bytes_.load() > 0 ? std::size_t(bytes_.load()) : 0; }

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
    RTCDevice device_ = nullptr;
    RTCScene scene_ = nullptr;
    float top_ = 0;
    std::atomic<long long> bytes_{0};
    std::vector<float> surf_verts_;
    std::vector<std::uint32_t> surf_tris_;
};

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

RayScene::RayScene(const Image& depth, const Groom& g, const RenderOptions& opt, Groom* scratch) {
    device_ = rtcNewDevice("verbose=0");
    if (!device_) throw ProcessingError("render: cannot start Embree (rtcNewDevice failed)");
    rtcSetDeviceErrorFunction(device_, embree_error, nullptr);
    rtcSetDeviceMemoryMonitorFunction(device_, embree_memory, &bytes_);
    scene_ = rtcNewScene(device_);
    // Not RTC_SCENE_FLAG_COMPACT: its smaller nodes slow the long shadow walks through the fur
    // (docs/performance.md) for little memory beside the hairs' own.
    rtcSetSceneFlags(scene_, RTCSceneFlags(RTC_SCENE_FLAG_CONTEXT_FILTER_FUNCTION));
    rtcSetSceneBuildQuality(scene_, RTC_BUILD_QUALITY_MEDIUM);

    // Hairs: flat (camera-facing) cubic Bezier ribbons, one primitive per segment. Sub-pixel
    // hairs are widened to the minimum footprint and made proportionally transparent, so their
    // coverage stays right and thin hair neither aliases nor vanishes.
    const std::size_t nseg = g.segment_count();
    const float rmin = 0.5f * std::max(0.0f, opt.min_width);
    rmin_ = rmin;
    top_ = 0;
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
    index.reserve(nseg);
    seg_hair.reserve(nseg);
    seg_index.reserve(nseg);
    for (std::size_t h = 0; h < g.size(); ++h)
        for (int s = 0; s < g.segments[h]; ++s) {
            index.push_back(g.first[h] + std::uint32_t(3 * s));
            seg_hair.push_back(std::uint32_t(h));
            seg_index.push_back(std::uint8_t(s));
        }
    if (nseg > 0) {
        RTCGeometry geom = rtcNewGeometry(device_, RTC_GEOMETRY_TYPE_FLAT_BEZIER_CURVE);
        rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT4, vertices_, 0, sizeof(HairPoint),
                                   g.points.size());
        rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT, index.data(), 0, sizeof(std::uint32_t),
                                   nseg);
        rtcSetGeometryMask(geom, kHairMask);
        rtcCommitGeometry(geom);
        hair_geom = rtcAttachGeometry(scene_, geom);
        rtcReleaseGeometry(geom);
    }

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
        RTCGeometry geom = rtcNewGeometry(device_, RTC_GEOMETRY_TYPE_TRIANGLE);
        rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, surf_verts_.data(), 0,
                                   3 * sizeof(float), std::size_t(mw) * mh);
        rtcSetSharedGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, surf_tris_.data(), 0,
                                   3 * sizeof(std::uint32_t), surf_tris_.size() / 3);
        rtcSetGeometryMask(geom, kSurfaceMask);
        rtcCommitGeometry(geom);
        surface_geom = rtcAttachGeometry(scene_, geom);
        rtcReleaseGeometry(geom);
    }
    rtcCommitScene(scene_);
    const RTCError err = rtcGetDeviceError(device_);
    if (err != RTC_ERROR_NONE) throw ProcessingError("render: Embree could not build the scene (error " + std::to_string(int(err)) + ")");
    top_ += 10.0f;
}

// Shadow rays through semi-transparent hair, by stochastic transparency: each hair the ray meets
// blocks it with probability equal to its (shadow) opacity, decided by a hash of the ray's seed and
// the segment, so the same segment met twice decides the same way and the outcome does not depend
// on the traversal order. The expected visibility is the transmittance product prod (1 - opacity),
// and the ray stops at the first hair that blocks it. Opaque geometry (the surface) stops it too.
struct ShadowContext {
    RTCIntersectContext ctx;  // first: Embree hands this pointer back to the filter
    const RayScene* scene;
    std::uint64_t seed;
};

void shadow_filter(const RTCFilterFunctionNArguments* args) {
    if (!args->valid[0]) return;
    auto* sc = reinterpret_cast<ShadowContext*>(args->context);
    if (RTCHitN_geomID(args->hit, args->N, 0) != sc->scene->hair_geom) return;  // the surface: opaque, stop
    const unsigned seg = RTCHitN_primID(args->hit, args->N, 0);
    const float a = sc->scene->shadow_opacity * sc->scene->opacity_at(seg, RTCHitN_u(args->hit, args->N, 0));
    const float u = float(mix64(sc->seed ^ (std::uint64_t(seg) * 0x9e3779b97f4a7c15ull)) >> 40) * (1.0f / 16777216.0f);
    if (u < a) return;  // this hair blocks the ray
    args->valid[0] = 0;  // it lets the ray through: keep going
}

// Shadow rays with the transmittance itself instead of a 0/1 sample of it: every distinct hair
// segment the ray meets adds its optical depth -ln(1 - opacity) to a fixed-point sum (integer
// addition, so the result does not depend on the order Embree reports hits in), and the ray goes
// on. Once the sum passes kOpaqueDepth (transmittance below 1/64) the ray stops and counts as
// blocked; since the sum only grows, whether it passes is order-independent too. The surface
// blocks at once. Noise-free fur self-shadowing at the cost of traversing the hairs in the way.
constexpr double kDepthUnit = 1.0 / 65536.0;
constexpr std::uint32_t kOpaqueDepth = std::uint32_t(4.1588830833596715 / kDepthUnit);  // ln 64

//
// Counting (dual and path scattering): the ray also sums the opacities of the hairs it meets (the
// expected number of fibres the light crosses, for forward scattering) and goes on past the point
// where its transmittance is negligible, until it has counted kMaxFibresCounted fibres (then it
// stops, saturated) or meets the surface. Both sums are order-independent.
// One smooth walk's sums and how it ended.
struct SmoothWalkState {
    std::uint32_t depth = 0;  // optical depth, in kDepthUnit
    std::uint32_t fibres = 0; // sum of opacities, in kDepthUnit
    bool blocked = false;     // by the surface, or (not counting) by hair
    bool saturated = false;   // counting: kMaxFibresCounted reached
    bool dark = false;        // counting: past dark_depth and dark_fibres
    int nseen = 0;
    unsigned seen[48];
};
// What a smooth walk's filter reads: the walk's settings and its state.
struct SmoothShadowContext {
    RTCIntersectContext ctx;  // first: Embree hands this pointer back to the filter
    const RayScene* scene = nullptr;
    bool count = false;
    // Counting, with `dark_depth` > 0: the walk also ends (dark) once the optical depth has passed
    // dark_depth and the fibres dark_fibres, where the caller's light share can no longer be told
    // from none. Both sums only grow, so whether a walk ends dark does not depend on the order of
    // its hits either.
    std::uint32_t dark_depth = 0, dark_fibres = 0;
    // Hairs whose hit lies where this is at least 0.5 (the photo's own outline of the animal) are
    // not in the way: the photo already shows what its animal's own fur shadows. Null: all are.
    const Image* outline = nullptr;
    SmoothWalkState* walk = nullptr;
};
constexpr std::uint32_t kFibreCap = std::uint32_t(kMaxFibresCounted / kDepthUnit);

// Hit i of a filter call, on walk w: whether the walk ends there (the hit is accepted).
bool smooth_step(const SmoothShadowContext& sc, SmoothWalkState& w, const RTCFilterFunctionNArguments* args, unsigned i) {
    const unsigned N = args->N;
    if (RTCHitN_geomID(args->hit, N, i) != sc.scene->hair_geom) {  // the surface: opaque, stop
        w.blocked = true;
        return true;
    }
    const unsigned seg = RTCHitN_primID(args->hit, N, i);
    if (const Image* m = sc.outline) {
        const float t = RTCRayN_tfar(args->ray, N, i);
        const float hx = RTCRayN_org_x(args->ray, N, i) + t * RTCRayN_dir_x(args->ray, N, i);
        const float hy = RTCRayN_org_y(args->ray, N, i) + t * RTCRayN_dir_y(args->ray, N, i);
        const int ix = std::clamp(int(std::floor(hx)), 0, m->width() - 1), iy = std::clamp(int(std::floor(hy)), 0, m->height() - 1);
        if (m->at(ix, iy) >= 0.5f) return false;  // over the photo's own animal: its shadow is in the photo already
    }
    for (int k = 0; k < w.nseen; ++k)
        if (w.seen[k] == seg) return false;  // met before (a curved ribbon crossed twice): counted once
    if (w.nseen < int(std::size(w.seen))) w.seen[w.nseen++] = seg;
    const float full = sc.scene->opacity_at(seg, RTCHitN_u(args->hit, N, i));
    const float a = std::min(0.999f, sc.scene->shadow_opacity * full);
    w.depth += std::uint32_t(-std::log1p(-a) * float(1.0 / kDepthUnit) + 0.5f);
    if (sc.count) {
        w.fibres += std::uint32_t(double(full) / kDepthUnit + 0.5);
        if (w.fibres >= kFibreCap) {
            w.saturated = true;
            return true;
        }
        if (sc.dark_depth > 0 && w.depth >= sc.dark_depth && w.fibres >= sc.dark_fibres) {
            w.dark = true;
            return true;
        }
        return false;
    }
    if (w.depth >= kOpaqueDepth) {
        w.blocked = true;
        return true;
    }
    return false;
}

void smooth_shadow_filter(const RTCFilterFunctionNArguments* args) {
    auto* sc = reinterpret_cast<SmoothShadowContext*>(args->context);
    for (unsigned i = 0; i < args->N; ++i) {
        if (!args->valid[i]) continue;
        if (!smooth_step(*sc, *sc->walk, args, i)) args->valid[i] = 0;  // goes on
    }
}

// Cell c of a strata x strata grid (strata a power of two) in progressive order: c's base-4
// digits, least significant first, pick the 2 x 2 quadrant at each level from the coarsest down,
// each in the order (0,0), (1,1), (0,1), (1,0). So the first 4 samples fall one in each quadrant,
// the first 8 cover every row and column of a 4 x 4 grid, and every prefix of 4^k is a full
// stratification at that level: a pixel that stops early still has spread-out samples.
void progressive_cell(int c, int strata, int& cx, int& cy) {
    static constexpr int dx[4] = {0, 1, 0, 1}, dy[4] = {0, 1, 1, 0};
    cx = cy = 0;
    for (int half = strata / 2; half >= 1; half /= 2, c /= 4) {
        cx += dx[c % 4] * half;
        cy += dy[c % 4] * half;
    }
}

// How many camera samples a pixel takes (RenderOptions::noise_threshold). Fixed: spp. Adaptive:
// a first batch of spp / 2 where their order is progressive (else spp), and from its variance as
// many more, up to 4 spp, as bring the standard error of the pixel's mean luminance, in display
// terms (times the sRGB curve's slope at that mean, so a dark pixel's error counts as the eye
// sees it), down to the threshold: samples go where the fur's sub-pixel strands, glints and edges are, not into the
// photo around it or smooth fur. The decision is the pixel's own samples' alone, so it is the same
// whatever the tile, region or thread. (The adaptive sampling of production renderers, as
// Cycles' noise threshold and Arnold's adaptive AA do it.)
class SampleBudget {
public:
    SampleBudget(int spp, float threshold, bool progressive)
        : spp_(std::max(1, spp)), threshold_(threshold), adaptive_(threshold > 0.0f && spp >= 4) {
        first_ = adaptive_ && progressive ? spp_ / 2 : spp_;
        most_ = adaptive_ ? std::min(4 * spp_, kMaxSamplesPerPixel) : spp_;
    }
    bool adaptive() const { return adaptive_; }
    int first() const { return first_; }
    int most() const { return most_; }
    // After the first batch (n samples whose composite luminances sum to `sum`, their squares to
    // `sq`): the pixel's count, as many as bring the standard error of its mean down to the
    // threshold (in steps of the first batch, at least that batch, at most most()).
    int count(int n, double sum, double sq) const {
        if (!adaptive_ || n < 2) return n;
        const double mean = sum / n;
        const double var = std::max(0.0, (sq - sum * mean) / double(n - 1));
        // d/dY of 1.055 Y^(1/2.4): the sRGB curve's slope (not below 1 % luminance).
        const double slope = 0.4396 * std::pow(std::max(mean, 0.01), 1.0 / 2.4 - 1.0);
        const double t = double(threshold_) / slope;
        const double want = var / (t * t);
        if (!(want > double(n))) return n;
        if (!(want < double(most_))) return most_;
        return std::min(most_, int(std::ceil(want / double(first_))) * first_);
    }

private:
    int spp_;
    float threshold_;
    bool adaptive_;
    int first_ = 1, most_ = 1;
};

// A ray from `o` along `d` over (tnear, tfar), seeing the geometry in `mask`.
RTCRay make_ray(P3 o, P3 d, float tnear, float tfar, unsigned mask) {
    RTCRay ray;
    ray.org_x = o.x;
    ray.org_y = o.y;
    ray.org_z = o.z;
    ray.dir_x = d.x;
    ray.dir_y = d.y;
    ray.dir_z = d.z;
    ray.tnear = tnear;
    ray.tfar = tfar;
    ray.time = 0;
    ray.mask = mask;
    ray.id = 0;
    ray.flags = 0;
    return ray;
}

// A primary ray straight down at image point (x, y) from above everything, with no hit yet.
RTCRayHit down_ray(float x, float y, float top, float tnear, float tfar) {
    RTCRayHit rh;
    rh.ray = make_ray({x, y, top}, {0, 0, -1}, tnear, tfar, kHairMask);
    rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
    rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
    return rh;
}

// What reaches a point from a direction through the hair: the share arriving unscattered, the
// expected number of fibres crossed, and whether an opaque body (the surface) is in the way.
struct ShadowWalk {
    float direct = 1.0f;
    float fibres = 0.0f;
    bool opaque = false;
};
// The context of a smooth walk (smooth_shadow_filter) whose state is `walk`.
SmoothShadowContext smooth_context(const RayScene& rs, bool count, const Image* outline, std::uint32_t dark_depth,
                                   std::uint32_t dark_fibres, SmoothWalkState* walk) {
    SmoothShadowContext sc;
    rtcInitIntersectContext(&sc.ctx);
    sc.ctx.filter = smooth_shadow_filter;
    sc.scene = &rs;
    sc.count = count;
    sc.outline = outline;
    sc.dark_depth = dark_depth;
    sc.dark_fibres = dark_fibres;
    sc.walk = walk;
    return sc;
}
// The smooth walk from `o` toward `d`, counting the fibres with `count`.
SmoothWalkState smooth_walk(const RayScene& rs, P3 o, P3 d, unsigned mask, float tnear, bool count,
                            const Image* outline = nullptr, std::uint32_t dark_depth = 0, std::uint32_t dark_fibres = 0) {
    SmoothWalkState w;
    SmoothShadowContext sc = smooth_context(rs, count, outline, dark_depth, dark_fibres, &w);
    RTCRay ray = make_ray(o, d, tnear, std::numeric_limits<float>::infinity(), mask);
    rtcOccluded1(rs.scene(), &sc.ctx, &ray);
    return w;
}

ShadowWalk walk_of(const SmoothWalkState& sc) {
    ShadowWalk w;
    w.fibres = float(double(std::min(sc.fibres, kFibreCap)) * kDepthUnit);
    w.opaque = sc.blocked;
    w.direct = sc.blocked ? 0.0f : float(std::exp(-double(sc.depth) * kDepthUnit));
    return w;
}
ShadowWalk shadow_walk(const RayScene& rs, P3 o, P3 d, unsigned mask, float tnear, const Image* outline = nullptr) {
    return walk_of(smooth_walk(rs, o, d, mask, tnear, true, outline));
}

// Transmittance from `o` toward `d` through the geometry in `mask`: smooth (smooth_shadow_filter),
// or with `stochastic` a 0/1 visibility whose expectation is the transmittance (shadow_filter).
float transmittance(const RayScene& rs, P3 o, P3 d, unsigned mask, float tnear, std::uint64_t seed, bool stochastic,
                    const Image* outline = nullptr) {
    if (!stochastic) {
        // Not counting, the walk stops (blocked) at the surface or once the hairs are opaque.
        const SmoothWalkState w = smooth_walk(rs, o, d, mask, tnear, false, outline);
        return w.blocked ? 0.0f : float(std::exp(-double(w.depth) * kDepthUnit));
    }
    ShadowContext sc;
    rtcInitIntersectContext(&sc.ctx);
    sc.ctx.filter = shadow_filter;
    sc.scene = &rs;
    sc.seed = seed;
    RTCRay ray = make_ray(o, d, tnear, std::numeric_limits<float>::infinity(), mask);
    rtcOccluded1(rs.scene(), &sc.ctx, &ray);
    return ray.tfar == -std::numeric_limits<float>::infinity() ? 0.0f : 1.0f;
}

// What lies between a point of the fur and a light: the share of the light arriving unscattered,
// the fibres it passes on the way (dual: for forward scattering) and how much of it the body does
// not block (0 or 1 traced; in between where fibre_shadows interpolates).
struct Occlusion {
    float direct = 1.0f;
    float fibres = 0.0f;
    float lit = 1.0f;
};

// Shadow walk or smooth transmittance (single scattering) from `o` toward a light.
Occlusion trace_occlusion(const RayScene& rs, P3 o, P3 d, bool counting, float tnear) {
    if (!counting) {
        const float tr = transmittance(rs, o, d, kHairMask | kSurfaceMask, tnear, 0, false);
        return {tr, 0.0f, 1.0f};
    }
    const ShadowWalk w = shadow_walk(rs, o, d, kHairMask | kSurfaceMask, tnear);
    return {w.opaque ? 0.0f : w.direct, w.fibres, w.opaque ? 0.0f : 1.0f};
}

// Per-fibre light visibility: at every end point of the hairs' segments, what the walk toward
// each light finds (Occlusion), traced once, when a segment there is first looked up (and kept
// with the scene for the calibration's passes, whose lights only change brightness). A hit anywhere on the segment
// interpolates it along the fibre, so every sample shades every light with no shadow ray of its
// own: the self-shadowing is smooth along each strand, as the fibre's own optical depth is, and
// the samples of a pixel no longer disagree about which light they saw. This is the per-vertex
// form of the deep shadow maps film renderers give hair (Lokovic and Veach, "Deep shadow maps",
// SIGGRAPH 2000), sampled where the fibres are instead of on a light-space grid. Stored in 8
// bits each (direct light in 1/255, fibres in 1/254 of kMaxFibresCounted, 255 = the body blocks
// it). Deterministic: each value is a pure function of its point and light.
class FibreShadows {
public:
    FibreShadows(const RayScene& rs, const std::vector<Light>& lights, bool counting)
        : rs_(rs), lights_(lights.size()), counting_(counting), shadow_opacity_(rs.shadow_opacity),
          data_((rs.index.size() + hairs_of(rs)) * lights.size() * 2, 0), state_(rs.index.size() + hairs_of(rs)) {
        for (const Light& l : lights) directions_.push_back(l.direction);
    }

    // Whether it holds these lights' directions, for this kind of walk.
    bool matches(const std::vector<Light>& lights, bool counting, float shadow_opacity) const {
        if (lights.size() != lights_ || counting != counting_ || shadow_opacity != shadow_opacity_) return false;
        for (std::size_t l = 0; l < lights_; ++l)
            if (!(lights[l].direction == directions_[l])) return false;
        return true;
    }

    // Light l at parameter u of segment seg: linear between its ends. The walks belong to the
    // fibre's end points, not its segments: a segment's far end is the next one's near end (the
    // same control point, and a cubic evaluates to it exactly), so the two share one walk per
    // light. An end's walks are traced when a segment first looks them up (most of a dense pelt's
    // segments lie under others and are never seen): each value is a pure function of its point
    // and light, so whichever thread traces it stores the same bytes, and a thread that finds
    // another one tracing it traces its own copy of what it needs instead of waiting.
    Occlusion at(unsigned seg, float u, std::size_t l) const {
        const std::size_t end = std::size_t(seg) + rs_.seg_hair[seg];  // hair h's ends follow h earlier hairs' last ends
        const Occlusion a = end_value(seg, end, 0, l), b = end_value(seg, end + 1, 1, l);
        const float f = std::clamp(u, 0.0f, 1.0f);
        return {a.direct + (b.direct - a.direct) * f, a.fibres + (b.fibres - a.fibres) * f, a.lit + (b.lit - a.lit) * f};
    }

    std::size_t bytes() const { return data_.capacity() + state_.size(); }
    std::uint64_t traced() const { return traced_.load(); }

private:
    static std::size_t hairs_of(const RayScene& rs) { return rs.seg_hair.empty() ? 0 : std::size_t(rs.seg_hair.back()) + 1; }

    // Light l at end k (0 near, 1 far) of seg, whose slot in the table is `end`.
    Occlusion end_value(unsigned seg, std::size_t end, int k, std::size_t l) const {
        const std::uint8_t* v = &data_[end * lights_ * 2];
        if (state_[end].load(std::memory_order_acquire) != 2) {
            std::uint8_t expected = 0;
            if (state_[end].compare_exchange_strong(expected, 1, std::memory_order_acq_rel)) {
                trace(seg, k, const_cast<std::uint8_t*>(v), 0, lights_);
                state_[end].store(2, std::memory_order_release);
            } else if (expected == 1) {
                std::uint8_t local[2];
                trace(seg, k, local, l, 1);
                return decode(local);
            }
        }
        return decode(v + l * 2);
    }

    // Lights [first, first + count) at end k of seg, into out (count x 2 bytes).
    void trace(unsigned seg, int k, std::uint8_t* out, std::size_t first, std::size_t count) const {
        const HairPoint& q = rs_.vertex(rs_.index[seg] + std::uint32_t(3 * k));
        const P3 o{q.x, q.y, q.z};
        for (std::size_t i = 0; i < count; ++i) {
            const Occlusion oc = trace_occlusion(rs_, o, directions_[first + i], counting_, 0.3f);
            std::uint8_t* v = out + i * 2;
            v[0] = std::uint8_t(std::lround(std::clamp(oc.direct, 0.0f, 1.0f) * 255.0f));
            v[1] = oc.lit <= 0.0f ? 255 : std::uint8_t(std::lround(std::clamp(oc.fibres / kMaxFibresCounted, 0.0f, 1.0f) * 254.0f));
        }
        traced_.fetch_add(count, std::memory_order_relaxed);
    }
    static Occlusion decode(const std::uint8_t* v) {
        if (v[1] == 255) return {0.0f, kMaxFibresCounted, 0.0f};
        return {float(v[0]) * (1.0f / 255.0f), float(v[1]) * (kMaxFibresCounted / 254.0f), 1.0f};
    }

    const RayScene& rs_;
    std::size_t lights_;
    bool counting_;
    float shadow_opacity_;
    std::vector<P3> directions_;
    std::vector<std::uint8_t> data_;                   // per fibre end point and light: direct, fibres
    mutable std::vector<std::atomic<std::uint8_t>> state_;  // per end point: 0 not traced, 1 tracing, 2 done
    mutable std::atomic<std::uint64_t> traced_{0};
};

// A layer's shading model: its own, the first layer's where the list is short, Kajiya-Kay with none.
ShadingModel layer_model(const RenderOptions& opt, std::size_t layer) {
    if (opt.layer_models.empty()) return ShadingModel::KajiyaKay;
    return layer < opt.layer_models.size() ? opt.layer_models[layer] : opt.layer_models.front();
}

Rgb shade(ShadingModel model, const ShadingParams& sp, P3 T, P3 L, P3 V, P3 N, float h, Rgb colour, float sheen = 1.0f) {
    constexpr float kInvPi = 0.318309886f;
    switch (model) {
        case ShadingModel::Marschner: {
            MarschnerParams mp;
            mp.alpha_r_deg = sp.shift_deg;
            mp.beta_r_deg = sp.width_deg;
            return marschner(T, L, V, h, colour, mp) * banks_factor(dot(N, L), 0.1f);
        }
        case ShadingModel::Chiang: {
            ChiangParams p;
            p.beta_m = sp.roughness;
            p.beta_n = sp.azimuthal_roughness;
            p.sigma_a = chiang_sigma_a_from_colour(colour, p.beta_n);
            return chiang_shade(T, L, V, h, p) * banks_factor(dot(N, L), 0.1f);
        }
        case ShadingModel::KajiyaKay:
        default: {
            // The document's default kd is 1: a hair lying across a light then reflects like a
            // Lambertian surface of its colour (no multiple scattering is traced, so a smaller kd
            // only darkens fur further).
            KajiyaKayParams kk = kajiya_kay_params(sp);
            kk.specular *= sheen;
            return kajiya_kay(T, L, V, N, colour, kk) * kInvPi;
        }
    }
}

// What a ray hit on a hair: the hair's tangent there, the point, the root's surface normal, the
// offset across the ribbon (h), the colour at that point of the hair and its layer.
struct HairHit {
    P3 T, P, N;
    float h = 0;
    unsigned seg = 0;  // the segment hit, and where along it (0 to 1)
    float u = 0;
    Rgb colour;
    float sheen = 1.0f;  // Groom::sheen
    std::uint16_t layer = 0;
};

// The point at parameter u of segment seg, offset h across its ribbon.
HairHit hair_point(const RayScene& rs, const Groom& groom, unsigned seg, float u, float h_offset) {
    const std::uint32_t h = rs.seg_hair[seg];
    Cubic cu;
    for (int k = 0; k < 4; ++k) {
        const HairPoint& q = rs.vertex(rs.index[seg] + std::uint32_t(k));
        cu.b[k] = {q.x, q.y, q.z};
    }
    HairHit hit;
    hit.T = normalize(cu.derivative(u));
    hit.P = cu.eval(u);
    hit.N = groom.root_normal(h);
    hit.h = h_offset;
    hit.seg = seg;
    hit.u = u;
    const float along = (float(rs.seg_index[seg]) + u) / float(groom.segments[h]);
    const Rgb rc = unpack(groom.root_colour[h]), tc = unpack(groom.tip_colour[h]);
    hit.colour = rc + (tc + rc * -1.0f) * along;
    hit.sheen = groom.sheen(h);
    hit.layer = groom.layer[h];
    return hit;
}

HairHit hair_hit(const RayScene& rs, const Groom& groom, const RTCRayHit& rh) {
    return hair_point(rs, groom, rh.hit.primID, rh.hit.u, rh.hit.v);
}

// The dual scattering tables of a layer's model and parameters (pelt/fibre_scattering.hpp), built
// once per process and kept: Marschner and Chiang integrated from the models themselves (with
// Banks' factor left out: it is the surface's self-shadowing, not the fibre's), Kajiya-Kay as an
// energy-plausible diffuse fibre of albedo kd.
constexpr float kDiffuseFibreSpread = 0.35f;  // radians: the longitudinal spread of that fibre
std::shared_ptr<const FibreTable> fibre_table(ShadingModel model, const ShadingParams& sp) {
    static std::mutex mutex;
    static std::map<std::string, std::shared_ptr<const FibreTable>> cache;
    std::string key(1, char('0' + int(model)));
    key.append(reinterpret_cast<const char*>(&sp), sizeof sp);
    std::lock_guard<std::mutex> lock(mutex);
    if (auto it = cache.find(key); it != cache.end()) return it->second;
    std::shared_ptr<const FibreTable> t;
    switch (model) {
        case ShadingModel::KajiyaKay:
            t = std::make_shared<FibreTable>(FibreTable::diffuse(sp.diffuse, kDiffuseFibreSpread));
            break;
        case ShadingModel::Marschner: {
            MarschnerParams mp;
            mp.alpha_r_deg = sp.shift_deg;
            mp.beta_r_deg = sp.width_deg;
            t = std::make_shared<FibreTable>(
                FibreTable::integrate([mp](P3 T, P3 L, P3 V, float h, Rgb c) { return marschner(T, L, V, h, c, mp); }));
            break;
        }
        case ShadingModel::Chiang: {
            t = std::make_shared<FibreTable>(FibreTable::integrate([sp](P3 T, P3 L, P3 V, float h, Rgb c) {
                // One model per colour and offset, kept while the integration runs over V.
                thread_local Rgb last_c{-1, -1, -1};
                thread_local float last_h = 2.0f;
                thread_local ShadingParams last_sp;
                thread_local ChiangHair hair(ChiangParams{}, 0.0f);
                if (!(c == last_c) || h != last_h || !(sp == last_sp)) {
                    ChiangParams p;
                    p.beta_m = sp.roughness;
                    p.beta_n = sp.azimuthal_roughness;
                    p.sigma_a = chiang_sigma_a_from_colour(c, p.beta_n);
                    hair = ChiangHair(p, h);
                    last_c = c;
                    last_h = h;
                    last_sp = sp;
                }
                return hair.shade(T, L, V);
            }));
            break;
        }
    }
    cache.emplace(key, t);
    return t;
}

// Uniformly distributed direction on the sphere.
P3 uniform_sphere(float u1, float u2) {
    const float z = 1.0f - 2.0f * u1, r = std::sqrt(std::max(0.0f, 1.0f - z * z)), phi = 6.28318531f * u2;
    return {r * std::cos(phi), r * std::sin(phi), z};
}

// Cosine-distributed direction about the unit normal n.
P3 cosine_hemisphere(P3 n, float u1, float u2) {
    const P3 a = std::fabs(n.x) < 0.9f ? P3{1, 0, 0} : P3{0, 1, 0};
    const P3 t = normalize(cross(n, a)), b = cross(n, t);
    const float r = std::sqrt(u1), phi = 6.28318531f * u2;
    return t * (r * std::cos(phi)) + b * (r * std::sin(phi)) + n * std::sqrt(std::max(0.0f, 1.0f - u1));
}

// The lights of one render thread: direct light at a hair (single scattering shadowed through the
// hair, plus dual scattering), and the bounces of path mode.
class Lighting {
public:
    Lighting(const RayScene& rs, const Groom& g, const LightRig& rig, const RenderOptions& opt, const Surface& surface,
             const std::vector<std::shared_ptr<const FibreTable>>& tables, Scattering mode,
             const std::vector<float>* dual_scale = nullptr, const Image* density = nullptr, const FibreShadows* shadows = nullptr)
        : rs_(rs), g_(g), rig_(rig), opt_(opt), surface_(surface), tables_(tables), mode_(mode), dual_scale_(dual_scale),
          lw_(rig.lights.size()), f_(rig.lights.size()), d_(rig.lights.size()), density_(density), shadows_(shadows) {}

    ShadingModel model(std::uint16_t layer) const { return layer_model(opt_, layer); }
    const ShadingParams& params(std::uint16_t layer) const {
        return layer < opt_.layer_shading.size() ? opt_.layer_shading[layer] : kDefaultShading;
    }
    const FibreTable* table(std::uint16_t layer) const {
        if (tables_.empty()) return nullptr;
        return tables_[std::min<std::size_t>(layer, tables_.size() - 1)].get();
    }

    // Light arriving at the hit from the lights, toward V: every light with its own shadow ray, or
    // (one-light sampling) the ratio estimator of Heitz, Hill and McGuire, "Combining analytic
    // direct illumination and stochastic shadows" (I3D 2018): every light's unshadowed response
    // is evaluated (a shading evaluation each, no ray), one light is picked with `ul` in
    // proportion to it, and that light's shadow ray gives the share of the unshadowed sum that
    // arrives. Where the lights' shadows agree it is exact, so the lights' different lobes and
    // colours no longer show as noise; it leans toward the picked lights' shadows where they
    // differ (a colour bias of the order of their difference, none in brightness on average).
    // `bounced`: the hit is a vertex of a path after its first hit, where Kajiya-Kay is replaced
    // by the energy-plausible fibre of its multiple scattering (as in sample_fibre).
    Rgb direct(const HairHit& hit, P3 V, float ul, Rng& rng, std::uint64_t& nshadow, bool bounced = false) {
        const std::vector<Light>& lights = rig_.lights;
        if (lights.empty()) return {0, 0, 0};
        dual_part_ = {0, 0, 0};
        const bool dual = mode_ == Scattering::Dual;
        if (dual && opt_.shadows) {  // the hit's forward albedo per channel, for openness()
            const FibreTable& t = *table(hit.layer);
            forward_ = {std::max(0.0f, t.at(0.0f, hit.colour.r).a_f), std::max(0.0f, t.at(0.0f, hit.colour.g).a_f),
                        std::max(0.0f, t.at(0.0f, hit.colour.b).a_f)};
        }
        if (!opt_.shadows || opt_.all_lights || shadows_) {
            // The ambient's openness (dual) is the lights' openness weighted by their brightness.
            if (dual && opt_.shadows)
                for (const Light& li : lights) open_weight_ += luminance(li.colour);
            Rgb sum{0, 0, 0};
            for (std::size_t l = 0; l < lights.size(); ++l) sum = sum + light(hit, V, l, rng, nshadow, bounced);
            return sum + scaled_dual(hit);
        }
        // Unshadowed: each light's single scattering and (dual) its local multiple scattering.
        Rgb single{0, 0, 0}, local{0, 0, 0};
        float total = 0;
        for (std::size_t l = 0; l < lights.size(); ++l) {
            const Light& li = lights[l];
            f_[l] = response(hit, V, li.direction, bounced) * li.colour;
            d_[l] = dual ? dual_scattering(*table(hit.layer), hit.T, li.direction, V, hit.colour, 0.0f, 1.0f) * li.colour : Rgb{0, 0, 0};
            single = single + f_[l];
            local = local + d_[l];
            lw_[l] = luminance(f_[l]) + luminance(d_[l]);
            total += lw_[l];
        }
        if (!(total > 0)) return {0, 0, 0};
        float pick = std::min(ul, 0.99999994f) * total;
        std::size_t l = 0;
        while (l + 1 < lights.size() && (pick >= lw_[l] || lw_[l] <= 0.0f)) pick -= lw_[l++];
        const Occlusion o = occlusion(hit, l, rng, nshadow);
        if (dual) {
            // The ambient's openness: the picked light's (weighted as it was picked).
            open_weight_ += 1.0f;
            open_ = open_ + openness(o);
        }
        if (!(o.lit > 0.0f)) return {0, 0, 0};
        if (dual) {
            const Rgb shadowed = dual_scattering(*table(hit.layer), hit.T, lights[l].direction, V, hit.colour, o.fibres, o.direct) *
                                 lights[l].colour;
            auto share = [](float s, float u) { return u > 0.0f ? std::clamp(s / u, 0.0f, 4.0f) : 0.0f; };
            dual_part_ = Rgb{local.r * share(shadowed.r, d_[l].r), local.g * share(shadowed.g, d_[l].g), local.b * share(shadowed.b, d_[l].b)} * o.lit;
        }
        return single * (o.direct * o.lit) + scaled_dual(hit);
    }

    // Path mode: the light reaching the hit along paths that bounce between hairs (and off the
    // skin): from the hit, directions sampled from the fibre's scattering, each vertex lit by
    // direct(); rays that leave the scene see the ambient light.
    Rgb bounces(const HairHit& first, P3 V, Rng& rng, std::uint64_t& nrays, std::uint64_t& nshadow) {
        Rgb sum{0, 0, 0}, weight{1, 1, 1};
        HairHit hit = first;
        P3 wo = V, origin = first.P, n_skin{0, 0, 1};
        bool on_hair = true;
        Rgb skin{0, 0, 0};
        for (int b = 0; b < opt_.bounces; ++b) {
            P3 wi;
            Rgb k;
            if (on_hair) {
                sample_fibre(hit, wo, rng, &wi, &k);
            } else {
                wi = cosine_hemisphere(n_skin, rng.uniform(), rng.uniform());
                k = skin;  // albedo x cos / pdf of the cosine distribution
            }
            weight = weight * k;
            if (b >= 3) {  // Russian roulette: unbiased, and white fur's long paths end
                const float q = std::min(0.95f, std::max({weight.r, weight.g, weight.b}));
                if (!(q > 0) || rng.uniform() >= q) break;
                weight = weight * (1.0f / q);
            }
            if (!(std::max({weight.r, weight.g, weight.b}) > 0)) break;
            // The next vertex: the closest hair the ray does not pass (stochastic transparency) or the skin.
            float tnear = on_hair ? 0.3f : 0.01f;
            RTCRayHit rh;
            bool found = false;
            for (int layer = 0; layer < opt_.max_layers; ++layer) {
                rh.ray = make_ray(origin, wi, tnear, std::numeric_limits<float>::infinity(), kHairMask | kSurfaceMask);
                rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
                rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
                RTCIntersectContext ctx;
                rtcInitIntersectContext(&ctx);
                rtcIntersect1(rs_.scene(), &ctx, &rh);
                ++nrays;
                if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) break;
                if (rh.hit.geomID == rs_.hair_geom) {
                    const float alpha = rs_.opacity_at(rh.hit.primID, rh.hit.u);
                    if (alpha < 1.0f && rng.uniform() >= alpha) {
                        tnear = rh.ray.tfar + 1e-3f;
                        continue;
                    }
                }
                found = true;
                break;
            }
            if (!found) {
                sum = sum + weight * rig_.ambient;  // left the scene: the environment
                break;
            }
            wo = wi * -1.0f;
            if (rh.hit.geomID == rs_.hair_geom) {
                hit = hair_hit(rs_, g_, rh);
                origin = hit.P;
                on_hair = true;
                sum = sum + weight * direct(hit, wo, rng.uniform(), rng, nshadow, true);
                continue;
            }
            // The skin: a diffuse reflector of the surface albedo, lit by the lights through the hair.
            if (!opt_.surface_albedo) break;
            const P3 p = origin + wi * rh.ray.tfar;
            const int ix = std::clamp(int(p.x), 0, surface_.width() - 1), iy = std::clamp(int(p.y), 0, surface_.height() - 1);
            const Image& alb = *opt_.surface_albedo;
            const float* a = alb.pixel(std::min(ix, alb.width() - 1), std::min(iy, alb.height() - 1));
            skin = {std::clamp(a[0], 0.0f, 1.0f), std::clamp(a[1], 0.0f, 1.0f), std::clamp(a[2], 0.0f, 1.0f)};
            n_skin = surface_.vertex_normal(ix, iy);
            if (dot(n_skin, wo) < 0) break;  // seen from below: nothing to reflect
            origin = {p.x, p.y, surface_.height_at(p.x, p.y) + 0.01f};
            on_hair = false;
            sum = sum + weight * skin * skin_direct(origin, n_skin, rng, nshadow);
        }
        return sum;
    }

    // Dual: the ambient light reaching a hit, per unit ambient radiance and colour. Half the
    // environment is the body under the fur; the half above reaches the hit as the light's
    // shadow rays found it, unscattered or forward-scattered (the openness measured by the calls
    // of direct() since the last call).
    Rgb ambient_openness() {
        Rgb o{1, 1, 1};
        if (open_weight_ > 0) o = open_ * (1.0f / open_weight_);
        open_ = {0, 0, 0};
        open_weight_ = 0;
        return o * kAmbientSky;
    }

    // Dual: the ambient light the hit sends toward the camera (after direct() at that hit),
    // multiple-scattering factor included.
    Rgb dual_ambient(const HairHit& hit) { return hit.colour * rig_.ambient * ambient_openness() * scale_; }

    // Dual, after direct() at a hit: its dual scattering terms before the factor, and its light
    // transmittance (what the fit compares with path-traced bounces, and bins by).
    Rgb dual_part() const { return dual_part_; }

private:
    // The fibre's single scattering at the hit from direction L toward V, per unit light.
    Rgb response(const HairHit& hit, P3 V, P3 L, bool bounced) const {
        const ShadingModel m = model(hit.layer);
        if (bounced && m == ShadingModel::KajiyaKay) return diffuse_fibre(hit, L, params(hit.layer)) * banks_factor(dot(hit.N, L), 0.1f);
        return shade(m, params(hit.layer), hit.T, L, V, hit.N, hit.h, hit.colour, hit.sheen);
    }

    // What lies between the hit and light l: looked up along the fibre (FibreShadows), or traced.
    Occlusion occlusion(const HairHit& hit, std::size_t l, Rng& rng, std::uint64_t& nshadow) const {
        if (shadows_) return shadows_->at(hit.seg, hit.u, l);
        ++nshadow;
        const P3 d = rig_.lights[l].direction;
        if (mode_ == Scattering::Single && opt_.stochastic_shadows)
            return {transmittance(rs_, hit.P, d, kHairMask | kSurfaceMask, 0.3f, rng.s, true), 0.0f, 1.0f};
        return trace_occlusion(rs_, hit.P, d, mode_ != Scattering::Single, 0.3f);
    }

    // Dual: how open the fur is above the hit toward a light, unscattered or forward-scattered
    // through the fibres in the way, per colour channel (for the ambient); 0 where the body blocks it.
    // (direct() looks up the hit's forward albedo first.)
    Rgb openness(const Occlusion& o) const {
        auto vis = [&](float a_f) { return o.direct + (1.0f - o.direct) * kForwardDensity * std::pow(a_f, o.fibres); };
        return Rgb{vis(forward_.r), vis(forward_.g), vis(forward_.b)} * o.lit;
    }

    // Light l's contribution at a hair (every-light sampling): single scattering times the share
    // of light arriving unscattered, plus (dual) the light scattered on the way and back from the
    // neighbours.
    Rgb light(const HairHit& hit, P3 V, std::size_t l, Rng& rng, std::uint64_t& nshadow, bool bounced) {
        const Light& li = rig_.lights[l];
        const Rgb f = response(hit, V, li.direction, bounced);
        const bool dual = mode_ == Scattering::Dual;
        if (!opt_.shadows) {
            if (dual) dual_part_ = dual_part_ + dual_scattering(*table(hit.layer), hit.T, li.direction, V, hit.colour, 0.0f, 1.0f) * li.colour;
            return f * li.colour;
        }
        if (mode_ == Scattering::Single && luminance(f) <= 0.0f) return {0, 0, 0};
        const Occlusion o = occlusion(hit, l, rng, nshadow);
        if (dual) open_ = open_ + openness(o) * luminance(li.colour);
        if (!(o.lit > 0.0f)) return {0, 0, 0};
        if (dual)
            dual_part_ = dual_part_ + dual_scattering(*table(hit.layer), hit.T, li.direction, V, hit.colour, o.fibres, o.direct) * (li.colour * o.lit);
        return f * (o.direct * o.lit) * li.colour;
    }

    // The hit's dual scattering terms times its layer's factor at the fur's density where it lies
    // (kept for its ambient term, dual_ambient).
    Rgb scaled_dual(const HairHit& hit) {
        scale_ = 1.0f;
        if (dual_scale_ && !dual_scale_->empty() && density_) {
            const std::size_t layers = dual_scale_->size() / kDualBins;
            const float* k = dual_scale_->data() + std::min<std::size_t>(hit.layer, layers - 1) * kDualBins;
            const DualBin b = density_bin(*density_, hit.P.x, hit.P.y);
            scale_ = k[b.lo] + (k[b.lo + 1] - k[b.lo]) * b.t;
        }
        return dual_part_ * scale_;
    }


    // The irradiance / pi a point of the skin with normal n receives from one light picked in
    // proportion to its contribution, through the hair (path mode).
    Rgb skin_direct(P3 p, P3 n, Rng& rng, std::uint64_t& nshadow) {
        const std::vector<Light>& lights = rig_.lights;
        float total = 0;
        for (std::size_t l = 0; l < lights.size(); ++l) {
            lw_[l] = luminance(lights[l].colour) * std::max(0.0f, dot(n, lights[l].direction));
            total += lw_[l];
        }
        if (!(total > 0)) return {0, 0, 0};
        float pick = rng.uniform() * total;
        std::size_t l = 0;
        while (l + 1 < lights.size() && pick >= lw_[l]) pick -= lw_[l++];
        const ShadowWalk w = shadow_walk(rs_, p, lights[l].direction, kHairMask | kSurfaceMask, 0.0f);
        ++nshadow;
        if (w.opaque) return {0, 0, 0};
        return lights[l].colour * (w.direct * std::max(0.0f, dot(n, lights[l].direction)) * 0.318309886f * total / lw_[l]);
    }

    // A direction wi the fibre scatters light arriving from wo into, and its weight f |cos| / pdf.
    // Chiang: its own importance sampling. Marschner: a mixture of the uniform sphere and Chiang's
    // sampling at Marschner's lobe widths, its energy capped as the dual tables cap it. Kajiya-Kay: the energy-plausible diffuse fibre of its dual analogue
    // (albedo kd x colour, f |cos| = albedo cos theta / pi^2), uniform on the sphere.
    void sample_fibre(const HairHit& hit, P3 wo, Rng& rng, P3* wi, Rgb* k) {
        const ShadingModel m = model(hit.layer);
        const ShadingParams& sp = params(hit.layer);
        const float u0 = rng.uniform(), u1 = rng.uniform(), u2 = rng.uniform(), u3 = rng.uniform();
        if (m == ShadingModel::Chiang) {
            ChiangParams p;
            p.beta_m = sp.roughness;
            p.beta_n = sp.azimuthal_roughness;
            p.sigma_a = chiang_sigma_a_from_colour(hit.colour, p.beta_n);
            const ChiangHair hair(p, hit.h);
            const HairFrame fr = HairFrame::from(hit.T, wo);
            const ChiangHair::Sample smp = hair.sample(fr.to_local(wo), u0, u1, u2, u3);
            *wi = fr.to_world(smp.wi);
            *k = smp.weight;
            return;
        }
        const float four_pi = 12.5663706f;
        if (m == ShadingModel::Marschner) {
            MarschnerParams mp;
            mp.alpha_r_deg = sp.shift_deg;
            mp.beta_r_deg = sp.width_deg;
            // One-sample mixture of the uniform sphere (defensive) and Chiang's importance sampling
            // with lobes of Marschner's widths and shift: its narrow R, TT and TRT lobes would make
            // uniform sampling alone very noisy (glints carried by rare directions).
            ChiangParams cp;
            cp.beta_m = chiang_beta_m_for_width(mp.beta_r_deg * 0.0174532925f);
            cp.beta_n = mp.colour_beta_n;
            cp.alpha_deg = -mp.alpha_r_deg;
            cp.sigma_a = chiang_sigma_a_from_colour(hit.colour, mp.colour_beta_n);
            const ChiangHair proposal(cp, hit.h);
            const HairFrame fr = HairFrame::from(hit.T, wo);
            const P3 lo = fr.to_local(wo);
            if (u0 < 0.5f) {
                *wi = uniform_sphere(u1, u2);
            } else {
                const ChiangHair::Sample smp = proposal.sample(lo, 2.0f * u0 - 1.0f, u1, u2, u3);
                *wi = smp.pdf > 0 ? fr.to_world(smp.wi) : uniform_sphere(u1, u2);
            }
            const float pdf = 0.5f / four_pi + 0.5f * proposal.pdf(lo, fr.to_local(*wi));
            const Rgb f = marschner(hit.T, *wi, wo, hit.h, hit.colour, mp);
            const FibreTable* t = table(hit.layer);
            const float s = dot(hit.T, wo), w = 1.0f / pdf;
            *k = {f.r * w * (t ? t->at(s, hit.colour.r).energy_scale : 1.0f),
                  f.g * w * (t ? t->at(s, hit.colour.g).energy_scale : 1.0f),
                  f.b * w * (t ? t->at(s, hit.colour.b).energy_scale : 1.0f)};
            return;
        }
        *wi = uniform_sphere(u0, u1);
        *k = diffuse_fibre(hit, *wi, sp) * four_pi;
    }

    // Kajiya-Kay's multiple-scattering analogue, the energy-plausible diffuse fibre of albedo
    // kd x colour: f |cos theta_L| = albedo cos theta_L / pi^2 (it integrates to the albedo).
    static Rgb diffuse_fibre(const HairHit& hit, P3 L, const ShadingParams& sp) {
        const float st = dot(hit.T, L);
        return hit.colour * (std::clamp(sp.diffuse, 0.0f, 1.0f) * std::sqrt(std::max(0.0f, 1.0f - st * st)) * 0.101321184f);
    }

    const RayScene& rs_;
    const Groom& g_;
    const LightRig& rig_;
    const RenderOptions& opt_;
    const Surface& surface_;
    const std::vector<std::shared_ptr<const FibreTable>>& tables_;
    const Scattering mode_;                 // opt.scattering, or Path for the dual fit's reference
    const std::vector<float>* dual_scale_;  // per layer and transmittance bin (null or empty: 1)
    std::vector<float> lw_;   // per light: its pick weight
    std::vector<Rgb> f_, d_;  // per light: its unshadowed single and (dual) local multiple scattering
    const Image* density_;    // the fur's layers per pixel (fur_density)
    const FibreShadows* shadows_;  // per-fibre light visibility (null: every shadow is traced)
    Rgb dual_part_{0, 0, 0};  // dual: the last hit's dual scattering terms, before the factor
    float scale_ = 1;         // its factor (the ambient term takes it too)
    Rgb open_{0, 0, 0};      // dual: the lights' openness at the last hit, weighted (ambient_openness)
    Rgb forward_{0, 0, 0};   // dual: the last hit's forward albedo a_f per channel
    float open_weight_ = 0;
};

// The share of a light that reaches the photo's surface at `o` past the fur: the transmittance
// (single scattering; `seed` and `stochastic` as transmittance()), or (dual and path) what
// arrives unscattered plus what the hairs in the way scatter on (a grey fibre: the shadow
// darkens, its hue is the photo's). With `outline` (the smooth walks only), the hairs over the
// photo's own animal are not in the way (SmoothShadowContext::outline). Counting, the walk ends
// dark, a share of 0, where both terms are under 1/2048 and so the share under 1/1024: past an
// optical depth of ln 2048 and past 6.05 fibres (0.7 x 0.3^6.05 < 1/2048); under a dense pelt
// that is a third of the way to kMaxFibresCounted, where a walk would otherwise end.
constexpr std::uint32_t kPhotoDarkDepth = std::uint32_t(7.6246189861593985 / kDepthUnit);  // ln 2048
constexpr std::uint32_t kPhotoDarkFibres = std::uint32_t(6.05 / kDepthUnit);
float photo_light_share(const RayScene& rs, P3 o, P3 d, bool counting, std::uint64_t seed, bool stochastic,
                        const Image* outline = nullptr) {
    if (!counting) return transmittance(rs, o, d, kHairMask, 0.0f, seed, stochastic, outline);
    const SmoothWalkState walk = smooth_walk(rs, o, d, kHairMask, 0.0f, true, outline, kPhotoDarkDepth, kPhotoDarkFibres);
    if (walk.dark) return 0.0f;
    const ShadowWalk w = walk_of(walk);
    return w.direct + (1.0f - w.direct) * kForwardDensity * std::pow(kPhotoForwardAlbedo, w.fibres);
}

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
                   bool counting, const TaskControl* control) {
    const int W = surface.width(), H = surface.height();
    Image out(W, H, 1, 1.0f);
    const int apron = int(std::ceil(3.0f * kPhotoShadowBlur));
    const int x0 = std::max(0, region.x - apron), y0 = std::max(0, region.y - apron);
    const int x1 = std::min(W, region.x + region.width + apron), y1 = std::min(H, region.y + region.height + apron);
    parallel_ranges(std::size_t(y1 - y0), 4, [&](std::size_t b, std::size_t e, std::size_t) {
        _MM_SET_FLUSH_ZERO_MODE(_MM_FLUSH_ZERO_ON);
        _MM_SET_DENORMALS_ZERO_MODE(_MM_DENORMALS_ZERO_ON);
        for (std::size_t row = b; row < e; ++row) {
            const int y = y0 + int(row);
            check_cancelled(control);
            for (int x = x0; x < x1; ++x) {
                if (receivers && !(receivers->at(x, y) > 0.0f)) continue;
                const float px = float(x) + 0.5f, py = float(y) + 0.5f;
                const P3 n = surface.vertex_normal(x, y);
                const P3 o{px, py, surface.height_at(px, py) + 0.01f};
                const Image* past = outline && outline->at(x, y) < 0.5f ? outline : nullptr;
                double lit = ambient, all = ambient;
                for (std::size_t i = 0; i < lights.size(); ++i) {
                    const Light& l = lights[i];
                    const float w = share[i] * std::max(0.0f, dot(n, l.direction)) * 0.318309886f;
                    if (!(w > 0.0f)) continue;
                    all += w;
                    lit += w * photo_light_share(rs, o, l.direction, counting, 0, false, past);
                }
                out.at(x, y) = all > 0 ? float(lit / all) : 1.0f;
            }
        }
    });
    // Separable Gaussian over the window, weights renormalised at the picture's edges, in fixed
    // point (values in 2^-24, weights in 2^-16, integer sums): the same bits whatever the window,
    // as a region needs (float sums can round differently where a loop's vector body and its
    // remainder fall differently).
    std::int64_t k[16];
    for (int i = -apron; i <= apron; ++i)
        k[i + apron] = std::llround(65536.0 * std::exp(-0.5 * double(i * i) / double(kPhotoShadowBlur * kPhotoShadowBlur)));
    constexpr double kOne = 16777216.0;
    std::vector<std::int64_t> q(std::size_t(x1 - x0) * std::size_t(y1 - y0)), h(q.size());
    const int ww = x1 - x0;
    for (int y = y0; y < y1; ++y)
        for (int x = x0; x < x1; ++x) q[std::size_t(y - y0) * ww + (x - x0)] = std::llround(double(out.at(x, y)) * kOne);
    // Only pixels whose whole kernel lies in the window or past the picture's edge are blurred:
    // the region's (the apron covers their kernel).
    auto blur = [&](const std::vector<std::int64_t>& src, std::vector<std::int64_t>& dst, bool vertical, int ya, int yb) {
        for (int y = ya; y < yb; ++y)
            for (int x = region.x; x < region.x + region.width; ++x) {
                std::int64_t sum = 0, wsum = 0;
                for (int i = -apron; i <= apron; ++i) {
                    const int xx = vertical ? x : x + i, yy = vertical ? y + i : y;
                    if (xx < 0 || xx >= W || yy < 0 || yy >= H) continue;
                    sum += k[i + apron] * src[std::size_t(yy - y0) * ww + (xx - x0)];
                    wsum += k[i + apron];
                }
                dst[std::size_t(y - y0) * ww + (x - x0)] = (sum + wsum / 2) / wsum;
            }
    };
    blur(q, h, false, y0, y1);
    blur(h, q, true, region.y, region.y + region.height);
    for (int y = region.y; y < region.y + region.height; ++y)
        for (int x = region.x; x < region.x + region.width; ++x) out.at(x, y) = float(double(q[std::size_t(y - y0) * ww + (x - x0)]) / kOne);
    return out;
}

// The undercoat: a mostly diffuse surface in the local fur colour under the fur of the layers that
// ask for one, so sparse fur still reads as fur. Each hair adds its projected area (width x length)
// and its mean colour at its root's pixel; both are blurred (three box passes of radius 2 px, about
// a Gaussian of 2 px); the undercoat covers the surface fully where hair covers a quarter of it
// (coverage = 4 x blurred hair area per pixel, clamped to 1).
struct Undercoat {
    Image colour;    // RGB in 4 channels: linear colour, coverage in alpha
    bool any = false;
};

void box_blur(Image& img, int r) {
    const int W = img.width(), H = img.height(), C = img.channels();
    Image tmp(W, H, C);
    for (int pass = 0; pass < 2; ++pass) {
        const Image& src = pass == 0 ? img : tmp;
        Image& dst = pass == 0 ? tmp : img;
        parallel_ranges(std::size_t(pass == 0 ? H : W), 16, [&](std::size_t b, std::size_t e, std::size_t) {
            for (std::size_t line = b; line < e; ++line) {
                const int n = pass == 0 ? W : H;
                for (int i = 0; i < n; ++i)
                    for (int c = 0; c < C; ++c) {
                        float sum = 0;
                        for (int k = std::max(0, i - r); k <= std::min(n - 1, i + r); ++k)
                            sum += pass == 0 ? src.at(k, int(line), c) : src.at(int(line), k, c);
                        (pass == 0 ? dst.at(i, int(line), c) : dst.at(int(line), i, c)) = sum / float(2 * r + 1);
                    }
            }
        });
    }
}

// Control point v's radius as grown: the groom's, or with `held` (a scene that holds the groom
// widened in place, RenderReuse) the radius it kept.
inline float grown_radius(const Groom& g, const RayScene* held, std::uint32_t v) {
    return held ? held->grown_radius(v) : g.points[v].radius;
}

Undercoat make_undercoat(const Groom& g, int W, int H, const std::vector<std::uint8_t>& wanted, const RayScene* held) {
    Undercoat u;
    for (std::uint8_t w : wanted) u.any = u.any || w;
    if (!u.any) return u;
    u.colour = Image(W, H, 4, 0.0f);
    for (std::size_t h = 0; h < g.size(); ++h) {
        if (g.layer[h] >= wanted.size() || !wanted[g.layer[h]]) continue;
        const HairPoint& root = g.points[g.first[h]];
        const HairPoint& tip = g.points[g.first[h] + 3u * g.segments[h]];
        const int x = int(std::floor(root.x)), y = int(std::floor(root.y));
        if (x < 0 || y < 0 || x >= W || y >= H) continue;
        const float projected = std::hypot(tip.x - root.x, tip.y - root.y);
        const float r0 = grown_radius(g, held, g.first[h]), r1 = grown_radius(g, held, g.first[h] + 3u * g.segments[h]);
        const float area = (r0 + r1) * std::max(projected, 2.0f * r0);
        const Rgb c = unpack(g.root_colour[h]) + unpack(g.tip_colour[h]);
        float* p = &u.colour.at(x, y, 0);
        p[0] += 0.5f * c.r * area;
        p[1] += 0.5f * c.g * area;
        p[2] += 0.5f * c.b * area;
        p[3] += area;
    }
    for (int k = 0; k < 3; ++k) box_blur(u.colour, 2);
    for (std::size_t i = 0; i < u.colour.pixel_count(); ++i) {
        float* p = u.colour.data() + i * 4;
        if (p[3] > 1e-6f) {
            p[0] /= p[3];
            p[1] /= p[3];
            p[2] /= p[3];
        } else {
            p[0] = p[1] = p[2] = p[3] = 0.0f;  // exactly nothing where no fur is near
        }
        p[3] = std::min(1.0f, 4.0f * p[3]);
    }
    return u;
}

// The number of hair layers over each pixel: each cubic segment's projected area (its two end
// widths times its projected length) added at its midpoint's pixel, box-blurred three times over
// 2 px. What the dual fit's factors follow (dense fur keeps more of its scattered light).
Image fur_density(const Groom& g, int W, int H, const RayScene* held) {
    Image d(W, H, 1, 0.0f);
    for (std::size_t h = 0; h < g.size(); ++h)
        for (int s = 0; s < g.segments[h]; ++s) {
            const std::uint32_t ia = g.first[h] + 3u * s, ib = ia + 3u;
            const HairPoint& a = g.points[ia];
            const HairPoint& b = g.points[ib];
            const int x = int(std::floor(0.5f * (a.x + b.x))), y = int(std::floor(0.5f * (a.y + b.y)));
            if (x < 0 || y < 0 || x >= W || y >= H) continue;
            const float ra = grown_radius(g, held, ia), rb = grown_radius(g, held, ib);
            d.at(x, y) += (ra + rb) * std::max(std::hypot(b.x - a.x, b.y - a.y), ra + rb);
        }
    for (int k = 0; k < 3; ++k) box_blur(d, 2);
    return d;
}

}  // namespace

// What a camera sample found (render's camera_hit): the segment, where along it and across.
struct CameraHit {
    unsigned prim = 0;
    float u = 0, v = 0;
    bool seen = false;
};

// What RenderReuse keeps: the scene built from a groom and depth at a minimum width, and the fur's
// density from the radii as grown.
struct RenderReuse::State {
    const Groom* groom = nullptr;
    const Image* depth = nullptr;
    const HairPoint* data = nullptr;  // the points' buffer, which Embree reads
    std::size_t points = 0, hairs = 0;
    float min_width = 0;
    bool lent = false;
    std::unique_ptr<RayScene> scene;
    Image density;
    std::unique_ptr<FibreShadows> shadows;  // of the last render's lights
    Image photo_shadow;                     // the last whole render's, and what it was made for
    std::vector<float> photo_shadow_key;
    std::uint64_t photo_shadow_receivers = 0;  // image_hash of the receivers it was made for
    // The last whole render's camera hits per lattice pixel and sample, and what they were traced
    // for (samples, seed, lattice, holdouts): the calibration's passes trace the same rays.
    std::vector<CameraHit> camera_hits;
    std::vector<std::uint64_t> camera_key;
    bool matches(const Groom& g, const Image& d, const RenderOptions& opt) const {
        return groom == &g && depth == &d && data == g.points.data() && points == g.points.size() && hairs == g.size() &&
               min_width == opt.min_width &&
               lent == (opt.scratch_groom == &g);
    }
};
RenderReuse::RenderReuse() = default;
RenderReuse::~RenderReuse() = default;
void RenderReuse::clear() { state_.reset(); }
bool RenderReuse::holds(const Groom& groom) const noexcept { return state_ && state_->groom == &groom; }

RenderResult render(const Image& photo, const Image& depth, const Groom& groom, const LightRig& rig, const RenderOptions& opt) {
    if (photo.channels() != 4 || depth.channels() != 1 || !photo.same_size(depth) || photo.empty())
        throw UsageError("render: the photo (RGBA) and the depth (1 channel) must have the same size");
    if (opt.samples_per_pixel < 1 || opt.samples_per_pixel > kMaxSamplesPerPixel) throw UsageError("render: samples per pixel must be in [1, 4096]");
    const auto t0 = std::chrono::steady_clock::now();
    const int W = photo.width(), H = photo.height();
    const PixelRegion asked = opt.region.empty() ? PixelRegion{0, 0, W, H} : opt.region;
    if (asked.x < 0 || asked.y < 0 || asked.width > W - asked.x || asked.height > H - asked.y)
        throw UsageError("render: the region " + std::to_string(asked.width) + "x" + std::to_string(asked.height) + "+" +
                         std::to_string(asked.x) + "+" + std::to_string(asked.y) + " does not lie inside the " + std::to_string(W) +
                         "x" + std::to_string(H) + " picture");
    if (opt.bounces < 0 || opt.bounces > 1024) throw UsageError("render: bounces must be in [0, 1024]");
    if (opt.pixel_step < 1) throw UsageError("render: the pixel step must be >= 1");
    const int step = opt.pixel_step;
    // Matching the plate blurs the fur: the pixels its kernel reaches around the region are
    // rendered too, then dropped.
    const bool plate = opt.match_plate && step == 1;
    const int margin = plate ? plate_margin(opt.plate) : 0;
    const PixelRegion region = margin == 0 ? asked : [&] {
        const int x0 = std::max(0, asked.x - margin), y0 = std::max(0, asked.y - margin);
        return PixelRegion{x0, y0, std::min(W, asked.x + asked.width + margin) - x0, std::min(H, asked.y + asked.height + margin) - y0};
    }();
    // A scene kept from an earlier render of this groom (RenderOptions::reuse), or none: another
    // groom's is dropped first (its lent radii put back) before anything reads this one's.
    RenderReuse::State* kept = opt.reuse ? opt.reuse->state_.get() : nullptr;
    if (kept && !kept->matches(groom, depth, opt)) {
        opt.reuse->clear();
        kept = nullptr;
    }
    // What reads the hairs' radii as grown comes before a new scene, which may widen them in place
    // (RenderOptions::scratch_groom); with a kept one, its radii as grown are read.
    const Undercoat under = make_undercoat(groom, W, H, opt.layer_undercoat, kept ? kept->scene.get() : nullptr);
    const bool dual_fit = opt.scattering == Scattering::Dual && opt.shadows && opt.fit_dual && !groom.points.empty();
    const bool wants_density = dual_fit || !opt.dual_scale.empty();
    Image own_density;
    std::unique_ptr<RayScene> own;
    if (!kept) {
        // The density reads the radii as grown: before the scene widens them.
        if (wants_density) own_density = fur_density(groom, W, H, nullptr);
        own = std::make_unique<RayScene>(depth, groom, opt, opt.scratch_groom == &groom ? opt.scratch_groom : nullptr);
        if (opt.reuse) {
            auto st = std::make_unique<RenderReuse::State>();
            st->groom = &groom;
            st->depth = &depth;
            st->data = groom.points.data();
            st->points = groom.points.size();
            st->hairs = groom.size();
            st->min_width = opt.min_width;
            st->lent = opt.scratch_groom == &groom;
            st->scene = std::move(own);
            st->density = std::move(own_density);
            opt.reuse->state_ = std::move(st);  // empty before: cleared above, or never built
            ++opt.reuse->builds_;
            kept = opt.reuse->state_.get();
        }
    } else if (wants_density && kept->density.empty()) {
        kept->density = fur_density(groom, W, H, kept->scene.get());  // first wanted now: from the kept radii as grown
    }
    RayScene& rs = kept ? *kept->scene : *own;
    const Image none;
    const Image& density = !wants_density ? none : kept ? kept->density : own_density;
    // Single scattering stands in for the light scattered through fur by letting hairs pass some of
    // it; dual and path compute that light, so their shadow rays see the hairs' own opacity.
    rs.shadow_opacity = opt.scattering == Scattering::Single ? std::clamp(opt.shadow_opacity, 0.0f, 1.0f) : 1.0f;
    const Surface surface(depth);
    std::vector<std::shared_ptr<const FibreTable>> tables;
    if (opt.scattering != Scattering::Single) {
        std::size_t layers = std::max<std::size_t>(1, opt.layer_models.size());
        for (std::uint16_t l : groom.layer) layers = std::max<std::size_t>(layers, std::size_t(l) + 1);
        for (std::size_t l = 0; l < layers; ++l) {
            tables.push_back(fibre_table(layer_model(opt, l), l < opt.layer_shading.size() ? opt.layer_shading[l] : kDefaultShading));
        }
    }

    RenderResult res;
    res.fur = Image(W, H, 4, 0.0f);
    res.shadow = Image(W, H, 1, 1.0f);
    res.composite = Image(W, H, 4, 0.0f);

    const std::vector<Light>& lights = rig.lights;
    // The holdout in front of a segment's layer, if any.
    bool any_holdout = false;
    for (const Image* ho : opt.layer_holdout) {
        if (ho && !ho->empty() && (ho->width() != W || ho->height() != H || ho->channels() != 1))
            throw UsageError("render: a layer's holdout must be one channel of the photo's size");
        any_holdout = any_holdout || (ho && !ho->empty());
    }
    auto holdout_of = [&](unsigned seg) -> const Image* {
        if (!any_holdout) return nullptr;
        const std::uint16_t l = groom.layer[rs.seg_hair[seg]];
        const Image* ho = l < opt.layer_holdout.size() ? opt.layer_holdout[l] : nullptr;
        return ho && !ho->empty() ? ho : nullptr;
    };
    const int spp = opt.samples_per_pixel;
    const int strata = std::max(1, int(std::floor(std::sqrt(double(spp)))));
    // Adaptive sampling in the shared-sample (splatting) render only: the calibration's lattice
    // and the per-sample shadows keep spp.
    const bool pow2_grid = (strata & (strata - 1)) == 0;  // progressive_cell's grids
    const SampleBudget budget(spp, opt.share_samples && opt.pixel_step == 1 ? opt.noise_threshold : 0.0f,
                              pow2_grid && strata * strata == spp);
    // A multiplier coprime with spp: s -> s * light_perm mod spp permutes the light strata, so they
    // do not line up with the rows of the pixel strata.
    std::uint64_t light_perm = std::uint64_t(std::max(1, int(0.618 * spp))) | 1u;
    while (std::gcd(light_perm, std::uint64_t(spp)) != 1) light_perm += 2;
    const int tiles_x = (W + kTile - 1) / kTile, tiles_y = (H + kTile - 1) / kTile;
    const std::size_t tiles = std::size_t(tiles_x) * tiles_y;
    std::vector<std::uint64_t> tile_primary(tiles, 0), tile_shadow(tiles, 0), tile_samples(tiles, 0);
    std::atomic<std::size_t> done{0};
    const P3 V{0, 0, 1};
    const P3 down{0, 0, -1};

    // The hair a camera ray through (px, py) (a sample of output pixel x, y) stops at, by
    // stochastic transparency: a hair is opaque with probability equal to its opacity, else the
    // ray passes it. The expected colour and coverage are those of compositing every layer, and
    // every trace is a plain closest hit. False when the ray reaches the skin.
    auto camera_hit = [&](float px, float py, int x, int y, Rng& rng, std::uint64_t& nprimary, RTCRayHit& rh) {
        const float ground = surface.height_at(px, py);
        float tnear = 0.0f;
        for (int layer = 0; layer < opt.max_layers; ++layer) {
            rh = down_ray(px, py, rs.top(), tnear, rs.top() - ground + 0.05f);  // not below the skin
            RTCIntersectContext ctx;
            rtcInitIntersectContext(&ctx);
            ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;  // parallel rays of a tile
            rtcIntersect1(rs.scene(), &ctx, &rh);
            ++nprimary;
            if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return false;
            tnear = rh.ray.tfar + 1e-3f;
            float alpha = rs.opacity_at(rh.hit.primID, rh.hit.u);
            // Per output pixel, as the receivers: a pixel the holdout covers is the photo (its own
            // soft edge blends), not fur a filter sample brought in from beside it.
            if (const Image* ho = holdout_of(rh.hit.primID)) alpha *= 1.0f - std::clamp(ho->at(x, y), 0.0f, 1.0f);
            if (alpha < 1.0f && rng.uniform() >= alpha) continue;  // passes this hair
            return true;
        }
        return false;
    };

    // Per-fibre light visibility (FibreShadows) for the camera's hits: dual and single scattering
    // with smooth shadows. Kept with a reused scene while the lights' directions stay (the
    // calibration's passes).
    const FibreShadows* fibre_shadows = nullptr;
    std::unique_ptr<FibreShadows> own_shadows;
    if (opt.fibre_shadows && opt.shadows && !lights.empty() && !groom.points.empty() && opt.scattering != Scattering::Path &&
        !(opt.scattering == Scattering::Single && opt.stochastic_shadows)) {
        const bool counting = opt.scattering != Scattering::Single;
        if (kept && kept->shadows && kept->shadows->matches(lights, counting, rs.shadow_opacity)) {
            fibre_shadows = kept->shadows.get();
        } else {
            check_cancelled(opt.control);
            own_shadows = std::make_unique<FibreShadows>(rs, lights, counting);
            fibre_shadows = own_shadows.get();
            if (kept) kept->shadows = std::move(own_shadows);
        }
    }

    const std::uint64_t traced_before = fibre_shadows ? fibre_shadows->traced() : 0;  // walks of earlier renders

    // Dual: each layer's multiple-scattering factor, fitted to the path-traced reference as a
    // function of the fur's density (docs/shading.md). At about kDualProbes camera samples over the
    // pixels the hairs pass over (every k-th in raster order, or several samples each when there
    // are few), the dual terms before the factor (the lights' and the ambient's) and kDualPaths
    // path-traced bounces (render.bounces, black skin) from the same first hit are summed per
    // layer and density bin (fur_density, tent weights); a bin's factor is their ratio of
    // luminance (the single scattering both share is left out), shrunk toward the layer's overall
    // ratio by kDualPrior probes' worth (Marschner's bounces are noisy). A layer with fewer than
    // kDualMinProbes hits keeps 1. Deterministic: the probes and their random numbers are fixed,
    // the sums are in chunk order.
    if (!opt.dual_scale.empty()) {
        if (opt.dual_scale.size() % kDualBins != 0)
            throw UsageError("render: dual_scale must have " + std::to_string(kDualBins) + " entries per layer");
        for (float k : opt.dual_scale)
            if (!(std::isfinite(k) && k > 0.0f)) throw UsageError("render: dual_scale entries must be finite and > 0");
    }
    res.dual_scale = opt.dual_scale;
    if (dual_fit && opt.dual_scale.empty()) {
        // Per layer and bin: the dual terms, the path-traced bounces they stand for, the probes' weight.
        const std::size_t layers = tables.size(), cells = layers * kDualBins * 3;
        std::vector<std::uint32_t> probes;
        {
            std::vector<std::uint8_t> covered(std::size_t(W) * H, 0);
            for (const HairPoint& p : groom.points) {
                const int x = int(std::floor(p.x)), y = int(std::floor(p.y));
                if (x >= 0 && y >= 0 && x < W && y < H) covered[std::size_t(y) * W + x] = 1;
            }
            for (std::size_t i = 0; i < covered.size(); ++i)
                if (covered[i]) probes.push_back(std::uint32_t(i));
        }
        const std::size_t every = std::max<std::size_t>(1, std::size_t(std::ceil(double(probes.size()) / kDualProbes)));
        const std::size_t count = (probes.size() + every - 1) / every, per_chunk = 256;
        // Small fur gets several samples a pixel, at most half the render's own.
        const int samples = int(std::clamp(kDualProbes / double(std::max<std::size_t>(1, count)), 1.0, std::max(1.0, spp / 2.0)));
        const std::size_t chunks = (count + per_chunk - 1) / per_chunk;
        std::vector<double> sums(chunks * cells, 0.0);
        std::vector<std::uint64_t> chunk_rays(chunks, 0);
        for_each_chunk(chunks, [&](std::size_t chunk) {
            _MM_SET_FLUSH_ZERO_MODE(_MM_FLUSH_ZERO_ON);
            _MM_SET_DENORMALS_ZERO_MODE(_MM_DENORMALS_ZERO_ON);
            check_cancelled(opt.control);
            Lighting dual(rs, groom, rig, opt, surface, tables, Scattering::Dual, nullptr, nullptr, fibre_shadows);
            Lighting path(rs, groom, rig, opt, surface, tables, Scattering::Path);
            std::uint64_t nrays = 0;
            for (std::size_t j = chunk * per_chunk; j < std::min(count, (chunk + 1) * per_chunk); ++j)
                for (int smp = 0; smp < samples; ++smp) {
                    const std::uint32_t i = probes[j * every];
                    const int x = int(i % std::uint32_t(W)), y = int(i / std::uint32_t(W));
                    Rng rng(mix64(opt.seed ^ 0x6475616c666974ull) ^ mix64(std::uint64_t(i) * 16u + std::uint64_t(smp)));
                    const float px = float(x) + rng.uniform(), py = float(y) + rng.uniform();
                    RTCRayHit rh;
                    if (!camera_hit(px, py, x, y, rng, nrays, rh)) continue;
                    const HairHit hit = hair_hit(rs, groom, rh);
                    dual.direct(hit, V, rng.uniform(), rng, nrays);
                    const double d = luminance(dual.dual_part() + dual.dual_ambient(hit));  // no factors here: 1
                    double p = 0;
                    for (int k = 0; k < kDualPaths; ++k) p += luminance(path.bounces(hit, V, rng, nrays, nrays)) / kDualPaths;
                    const DualBin b = density_bin(density, hit.P.x, hit.P.y);
                    double* o = &sums[chunk * cells + (std::min<std::size_t>(hit.layer, layers - 1) * kDualBins + std::size_t(b.lo)) * 3];
                    const double wl = 1.0 - b.t, wh = b.t;
                    o[0] += wl * d, o[1] += wl * p, o[2] += wl;
                    o[3] += wh * d, o[4] += wh * p, o[5] += wh;
                }
            chunk_rays[chunk] = nrays;
        });
        std::vector<double> total(cells, 0.0);
        for (std::size_t c = 0; c < chunks; ++c)
            for (std::size_t i = 0; i < cells; ++i) total[i] += sums[c * cells + i];
        for (std::uint64_t n : chunk_rays) res.probe_rays += n;
        res.dual_scale.assign(layers * kDualBins, 1.0f);
        for (std::size_t l = 0; l < layers; ++l) {
            const double* t = &total[l * kDualBins * 3];
            double sd = 0, sp = 0, sw = 0;
            for (int b = 0; b < kDualBins; ++b) sd += t[b * 3], sp += t[b * 3 + 1], sw += t[b * 3 + 2];
            if (!(sw >= kDualMinProbes && sd > 0)) continue;
            float* k = &res.dual_scale[l * kDualBins];
            for (int b = 0; b < kDualBins; ++b)
                k[b] = float(std::clamp((t[b * 3 + 1] + kDualPrior * sp / sw) / (t[b * 3] + kDualPrior * sd / sw), 0.2, 5.0));
        }
    }

    // With per-fibre shadows, the light each fibre sends toward the camera is shaded once, at
    // the same three points of each segment, and every camera hit interpolates it along the fibre
    // (Cook, Carpenter and Catmull, "The Reyes image rendering architecture", SIGGRAPH 1987:
    // shading at the vertices of the geometry, the samples only finding what they see). The
    // camera is orthographic, so a fibre point's light toward it does not depend on the sample.
    // Kajiya-Kay fibres only: their light does not depend on where across the ribbon a sample
    // lands. Marschner's and Chiang's azimuthal lobes do (a narrow transmission peak at the
    // centre), so their samples are shaded where they land, with the shadows looked up.
    // Every render with per-fibre shadows, the calibration's passes too: they solve the colours
    // for the fur as the render shades it. A segment is shaded when a camera sample first finds
    // it (most of a dense pelt's segments lie under others and are never seen): its three points'
    // light is a pure function of the segment, so whichever thread shades it writes the same
    // values, and a thread that finds another one shading it shades its own copy instead of
    // waiting.
    const bool shade_fibres = fibre_shadows != nullptr;
    std::vector<float> radiance;
    std::vector<std::atomic<std::uint8_t>> shaded;  // per segment: 0 not yet, 1 being shaded, 2 done
    if (shade_fibres) {
        radiance.assign(rs.index.size() * 9, 0.0f);
        shaded = std::vector<std::atomic<std::uint8_t>>(rs.index.size());
    }
    auto shade_segment = [&](Lighting& lighting, unsigned seg, float* out) {
        Rng rng(0);  // unused: every shadow is looked up
        std::uint64_t none = 0;
        for (int k = 0; k < 3; ++k) {
            const HairHit hit = hair_point(rs, groom, seg, 0.5f * float(k), 0.0f);
            Rgb c = lighting.direct(hit, V, 0.5f, rng, none);
            c = c + (opt.scattering == Scattering::Dual ? lighting.dual_ambient(hit) : hit.colour * rig.ambient);
            out[3 * k] = c.r, out[3 * k + 1] = c.g, out[3 * k + 2] = c.b;
        }
    };
    // The fur's shadow on the photo, per pixel (photo_shadow), with per-fibre shadows; else traced
    // per sample below.
    Image own_photo_shadow;
    const Image* photo_shadows = nullptr;
    if (fibre_shadows && opt.shadow_on_photo) {
        // Kept with a reused scene for the same light directions, relative brightness, receivers
        // (the calibration's passes scale every light alike).
        // Each light's and the ambient's share of their summed luminance, rounded to 2^-20, from
        // the unscaled rig where the caller has one (RenderOptions::share_rig): the calibration's
        // passes scale every light alike, but a float product rounds per component, and the
        // shares of the scaled lights could flip a rounding step (the map was then made again, up
        // to three times on the dog cushion).
        const bool same = opt.share_rig && opt.share_rig->lights.size() == lights.size() &&
                          std::equal(lights.begin(), lights.end(), opt.share_rig->lights.begin(),
                                     [](const Light& a, const Light& b) { return a.direction == b.direction; });
        const LightRig& by = same ? *opt.share_rig : rig;
        // A light the artist added did not light the photo: the fur casts no shadow of it there.
        double norm = luminance(by.ambient);
        for (const Light& l : by.lights) norm += l.added ? 0.0 : luminance(l.colour);
        auto rounded = [&](float v) { return norm > 0 ? float(std::round(double(v) / norm * 1048576.0) / 1048576.0) : 0.0f; };
        std::vector<float> share;
        for (const Light& l : by.lights) share.push_back(l.added ? 0.0f : rounded(luminance(l.colour)));
        const float ambient_share = rounded(luminance(by.ambient));
        std::vector<float> key{float(opt.scattering), ambient_share};
        for (std::size_t i = 0; i < lights.size(); ++i)
            key.insert(key.end(), {lights[i].direction.x, lights[i].direction.y, lights[i].direction.z, share[i]});
        const bool whole = region.x == 0 && region.y == 0 && region.width == W && region.height == H;
        std::uint64_t receivers = opt.shadow_receivers ? image_hash(*opt.shadow_receivers, 0x7068736875ull) : 0;
        if (opt.shadow_outline) receivers = image_hash(*opt.shadow_outline, receivers ^ 0x6f75746c696e65ull);
        if (kept && whole && kept->photo_shadow_key == key && kept->photo_shadow_receivers == receivers && !kept->photo_shadow.empty()) {
            photo_shadows = &kept->photo_shadow;
        } else {
            own_photo_shadow = photo_shadow(rs, surface, lights, share, ambient_share, opt.shadow_receivers, opt.shadow_outline, region,
                                            opt.scattering != Scattering::Single, opt.control);
            photo_shadows = &own_photo_shadow;
            if (kept && whole) {
                kept->photo_shadow = std::move(own_photo_shadow);
                kept->photo_shadow_key = key;
                kept->photo_shadow_receivers = receivers;
                photo_shadows = &kept->photo_shadow;
            }
        }
    }
    // With per-fibre shadows nothing after a sample's camera ray draws on its random numbers, so
    // the calibration's passes, which trace the same rays (same seed, samples and lattice), keep
    // their hits with the scene: the first pass traces them, the later ones look them up.
    const int lattice_w = (W - 1) / step + 1, lattice_h = (H - 1) / step + 1;
    std::vector<CameraHit>* hits_out = nullptr;
    const std::vector<CameraHit>* hits_in = nullptr;
    std::vector<std::uint64_t> camera_key;
    const bool whole_picture = region.x == 0 && region.y == 0 && region.width == W && region.height == H;
    // Splatting: each sample is stratified over its own pixel and shared, by the tent filter's
    // weights, with the neighbours the tent reaches (up to four), instead of each pixel drawing
    // its own samples through its tent: the same filter, about 2.25 times the samples behind
    // every pixel for the same rays. Where the photo's shadow is traced per sample (toward the
    // sample's own pixel's lights) and on the calibration's lattice, each pixel keeps its own.
    const bool per_sample_shadow = !photo_shadows && opt.shadows && opt.shadow_on_photo && !lights.empty() && !groom.points.empty();
    const bool splat = opt.share_samples && step == 1 && !per_sample_shadow;
    // Per pixel, what its holdouts say (a hash of every layer's value there): a sample is shared
    // only with pixels that say the same, so a pixel a holdout covers stays the photo.
    std::vector<std::uint64_t> holdout_key;
    if (splat && std::any_of(opt.layer_holdout.begin(), opt.layer_holdout.end(), [](const Image* h) { return h && !h->empty(); })) {
        holdout_key.assign(std::size_t(W) * std::size_t(H), 0);
        for (int y = 0; y < H; ++y)
            for (int x = 0; x < W; ++x) {
                std::uint64_t k = 0x686f6c64ull;
                for (const Image* h : opt.layer_holdout) {
                    float v = h && !h->empty() ? h->at(x, y) : 0.0f;
                    std::uint32_t bits;
                    std::memcpy(&bits, &v, 4);
                    k = mix64(k ^ bits);
                }
                holdout_key[std::size_t(y) * W + x] = k;
            }
    }
    // (Not adaptive: which samples a pixel takes follows its colours, which the next render changes.)
    if (fibre_shadows && kept && whole_picture && !budget.adaptive()) {
        camera_key = {opt.seed, std::uint64_t(spp), std::uint64_t(step), std::uint64_t(opt.max_layers), std::uint64_t(splat)};
        for (const Image* ho : opt.layer_holdout) camera_key.push_back(ho && !ho->empty() ? image_hash(*ho, 0x686f6c64ull) : 0);
        if (kept->camera_key == camera_key) {
            hits_in = &kept->camera_hits;
        } else {
            kept->camera_key.clear();
            kept->camera_hits.assign(std::size_t(lattice_w) * lattice_h * std::size_t(spp), CameraHit{});
            hits_out = &kept->camera_hits;
        }
    }
    // Whether a segment's light is shaded along it, and the interpolated light of a camera hit
    // there (shading the segment first if no sample has yet).
    auto fibre_shaded = [&](unsigned seg) {
        return layer_model(opt, groom.layer[rs.seg_hair[seg]]) == ShadingModel::KajiyaKay;
    };
    auto fibre_radiance = [&](Lighting& lighting, const RTCRayHit& rh) {
        const unsigned seg = rh.hit.primID;
        float* stored = &radiance[std::size_t(seg) * 9];
        float local[9];
        const float* r = stored;
        if (shaded[seg].load(std::memory_order_acquire) != 2) {
            std::uint8_t expected = 0;
            if (shaded[seg].compare_exchange_strong(expected, 1, std::memory_order_acq_rel)) {
                shade_segment(lighting, seg, stored);
                shaded[seg].store(2, std::memory_order_release);
            } else if (expected == 1) {
                shade_segment(lighting, seg, local);
                r = local;
            }
        }
        const float t = std::clamp(rh.hit.u, 0.0f, 1.0f) * 2.0f;
        const int k = std::min(1, int(t));
        const float f = t - float(k);
        const float* a = r + std::size_t(k) * 3;
        return Rgb{a[0] + (a[3] - a[0]) * f, a[1] + (a[4] - a[1]) * f, a[2] + (a[5] - a[2]) * f};
    };

    // One camera sample of pixel (x, y) at (px, py): the colour it sees and the light it lets
    // through to the photo. Its random numbers and its hit depend on the pixel and the sample's
    // number alone; `store` says whether this tile owns the pixel's hits (RenderReuse's camera
    // hits are written by their owner only: a neighbour's splatting tile traces its own copy).
    auto trace_sample = [&](Lighting& lighting, int x, int y, int s, float px, float py, float light_rot, Rng& rng, bool store,
                            std::uint64_t& nprimary, std::uint64_t& nshadow, float& trans) -> Rgb {
        Rgb c{0, 0, 0};
        trans = 1.0f;
        RTCRayHit rh;
        const std::size_t hit_index = (std::size_t(y / step) * lattice_w + std::size_t(x / step)) * std::size_t(spp) + std::size_t(s);
        bool seen;
        if (hits_in) {
            const CameraHit& ch = (*hits_in)[hit_index];
            seen = ch.seen;
            rh.hit.primID = ch.prim;
            rh.hit.u = ch.u;
            rh.hit.v = ch.v;
            rh.hit.geomID = rs.hair_geom;
        } else {
            seen = camera_hit(px, py, x, y, rng, nprimary, rh);
            if (hits_out && store) (*hits_out)[hit_index] = {rh.hit.primID, rh.hit.u, rh.hit.v, seen};
        }
        if (seen && shade_fibres && fibre_shaded(rh.hit.primID)) {
            c = fibre_radiance(lighting, rh);
            trans = 0.0f;
        } else if (seen) {
            const HairHit hit = hair_hit(rs, groom, rh);
            // The light pick is stratified over the pixel's samples (a rotated, permuted stratum
            // per sample), so they share out the lights instead of clumping on one.
            float ul = (float((std::uint64_t(s) * light_perm) % std::uint64_t(spp)) + rng.uniform()) / float(spp) + light_rot;
            ul -= std::floor(ul);
            const Rgb direct = lighting.direct(hit, V, ul, rng, nshadow);
            if (opt.scattering == Scattering::Path) {
                c = direct + lighting.bounces(hit, V, rng, nprimary, nshadow);
            } else if (opt.scattering == Scattering::Dual && opt.shadows) {
                c = direct + lighting.dual_ambient(hit);
            } else {
                c = direct + hit.colour * rig.ambient;
            }
            trans = 0.0f;
        }
        return c;
    };
    auto pixel_rotation = [&](int x, int y) {
        return float(mix64(mix64(opt.seed ^ 0x6c69676874ull) ^ (std::uint64_t(y) * std::uint64_t(W) + std::uint64_t(x))) >> 40) *
               (1.0f / 16777216.0f);
    };
    auto sample_rng = [&](int x, int y, int s) {
        return Rng(mix64(opt.seed) ^ mix64((std::uint64_t(y) * std::uint64_t(W) + std::uint64_t(x)) * std::uint64_t(kMaxSamplesPerPixel) + std::uint64_t(s)));
    };
    // Sample s's place in [0, 1)^2: stratified in a strata x strata grid (extra samples random).
    // Adaptive, in the order of progressive_cell (every prefix of a power-of-two grid spread over
    // the pixel), and the samples past spp stratified again, spp at a time.
    const bool progressive = budget.adaptive() && pow2_grid;
    auto stratified = [&](Rng& rng, int s, float& ux, float& uy) {
        ux = rng.uniform(), uy = rng.uniform();
        const int cells = strata * strata;
        int c = s < cells ? s : budget.adaptive() && s >= spp ? (s - spp) % spp : -1;
        if (c >= cells) c = -1;
        if (c >= 0) {
            int cx = c % strata, cy = c / strata;
            if (progressive) progressive_cell(c, strata, cx, cy);
            ux = (float(cx) + ux) / float(strata);
            uy = (float(cy) + uy) / float(strata);
        }
    };
    // A pixel's result from its samples' sums over n (the sample count, or the splatted weight):
    // the fur (premultiplied), the light it lets through, that times the fur's shadow on the
    // photo, and the composite.
    auto finish_pixel = [&](int x, int y, Rgb fur, double trans_sum, double visible_sum, double n) {
        const float inv = float(1.0 / n);
        float* f = &res.fur.at(x, y, 0);
        f[0] = fur.r * inv;
        f[1] = fur.g * inv;
        f[2] = fur.b * inv;
        f[3] = float(1.0 - trans_sum / n);
        const float visible = float(visible_sum / n);  // exactly 1 with no fur and no shadow
        res.shadow.at(x, y) = trans_sum > 0 ? float(visible_sum / trans_sum) : 1.0f;
        const float* p = photo.pixel(x, y);
        float* o = &res.composite.at(x, y, 0);
        float base[3] = {p[0], p[1], p[2]};
        if (under.any) {
            // The undercoat, lit diffusely (unshadowed here: the fur's shadow is `visible`).
            const float* uc = under.colour.pixel(x, y);
            if (uc[3] > 0.0f) {
                const P3 n = surface.vertex_normal(x, y);
                Rgb e = rig.ambient;
                for (const Light& l : lights) e = e + l.colour * (std::max(0.0f, dot(n, l.direction)) * 0.318309886f);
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
    };
    // The fur's shadow on the photo at an output pixel when it is one value per pixel.
    auto pixel_shadow = [&](int x, int y) {
        const float receives = opt.shadow_receivers ? std::clamp(opt.shadow_receivers->at(x, y), 0.0f, 1.0f) : 1.0f;
        return photo_shadows && receives > 0.0f ? 1.0f + (photo_shadows->at(x, y) - 1.0f) * receives : 1.0f;
    };

    for_each_chunk(tiles, [&](std::size_t tile) {
        _MM_SET_FLUSH_ZERO_MODE(_MM_FLUSH_ZERO_ON);
        _MM_SET_DENORMALS_ZERO_MODE(_MM_DENORMALS_ZERO_ON);
        const int tx = int(tile % std::size_t(tiles_x)), ty = int(tile / std::size_t(tiles_x));
        // The tile's pixels inside the region (a tile outside it renders nothing).
        const int x0 = std::max(tx * kTile, region.x), y0 = std::max(ty * kTile, region.y);
        const int x1 = std::min({W, tx * kTile + kTile, region.x + region.width}), y1 = std::min({H, ty * kTile + kTile, region.y + region.height});
        std::uint64_t nprimary = 0, nshadow = 0, nsamples = 0;
        std::vector<float> lw(lights.size());
        Lighting lighting(rs, groom, rig, opt, surface, tables, opt.scattering, &res.dual_scale, density.empty() ? nullptr : &density,
                          fibre_shadows);
        if (splat && x0 < x1 && y0 < y1) {
            // Every sample of the tile's pixels and of the ring around them, stratified over its
            // own pixel, weighted by the tent of radius 1 around each output pixel it reaches:
            // the tent filter, its samples shared by the up to four pixels under it. The sums of
            // an output pixel come in the same order whatever the tile (its neighbours in raster
            // order, each one's samples in turn), so a region gets the whole picture's bits.
            const int ow = x1 - x0;
            std::vector<double> acc(std::size_t(ow) * std::size_t(y1 - y0) * 5, 0.0);  // r, g, b, w x trans, w
            const int sx0 = std::max(0, x0 - 1), sx1 = std::min(W, x1 + 1), sy0 = std::max(0, y0 - 1), sy1 = std::min(H, y1 + 1);
            struct Taken {
                Rgb c;
                float trans, ux, uy;
            };
            std::vector<Taken> taken;
            taken.reserve(std::size_t(budget.most()));
            for (int y = sy0; y < sy1; ++y) {
                check_cancelled(opt.control);
                for (int x = sx0; x < sx1; ++x) {
                    const bool own = x >= x0 && x < x1 && y >= y0 && y < y1;
                    const std::uint64_t key = holdout_key.empty() ? 0 : holdout_key[std::size_t(y) * W + x];
                    const float light_rot = pixel_rotation(x, y);
                    // The output pixels a sample at (ux, uy) in this pixel reaches (its own always)
                    // and their tent weights; across a change of holdout a sample stays with its
                    // own pixel.
                    int reach[9];
                    double weight[9];
                    auto reach_of = [&](float ux, float uy, double share) {
                        int nreach = 0;
                        for (int oy = std::max(y - 1, y0); oy <= std::min(y + 1, y1 - 1); ++oy) {
                            const float wy = 1.0f - std::abs(float(y - oy) + uy - 0.5f);
                            if (!(wy > 0.0f)) continue;
                            for (int ox = std::max(x - 1, x0); ox <= std::min(x + 1, x1 - 1); ++ox) {
                                const float wx = 1.0f - std::abs(float(x - ox) + ux - 0.5f);
                                if (!(wx > 0.0f)) continue;
                                if (!holdout_key.empty() && (ox != x || oy != y) && holdout_key[std::size_t(oy) * W + ox] != key) continue;
                                reach[nreach] = (oy - y0) * ow + (ox - x0);
                                weight[nreach++] = double(wx) * double(wy) * share;
                            }
                        }
                        return nreach;
                    };
                    // The pixel's samples: spp, or with adaptive sampling the count its first
                    // batch asks for (SampleBudget: a decision of the pixel's own, whatever the
                    // tile, so the first batch is traced whole). Samples reaching no pixel of the
                    // tile are not traced. Each is weighted by spp / the pixel's count, so every
                    // pixel lends its neighbours the same filter weight however many it took.
                    const float* pp = photo.pixel(x, y);
                    const double photo_y = luminance_of(pp[0], pp[1], pp[2]);
                    taken.clear();
                    double ysum = 0, ysq = 0;
                    int count = budget.first();
                    for (int s = 0; s < count; ++s) {
                        Rng rng = sample_rng(x, y, s);
                        float ux, uy;
                        stratified(rng, s, ux, uy);
                        const bool batch = budget.adaptive() && s < budget.first();
                        if (!batch && reach_of(ux, uy, 1.0) == 0) continue;
                        float trans;
                        const Rgb c = trace_sample(lighting, x, y, s, float(x) + ux, float(y) + uy, light_rot, rng, own, nprimary, nshadow, trans);
                        taken.push_back({c, trans, ux, uy});
                        if (batch) {
                            const double yv = double(luminance_of(c.r, c.g, c.b)) + double(trans) * photo_y;
                            ysum += yv;
                            ysq += yv * yv;
                            if (s + 1 == budget.first()) count = budget.count(s + 1, ysum, ysq);
                        }
                    }
                    if (own) nsamples += std::uint64_t(count);
                    const double share = budget.adaptive() ? double(spp) / double(count) : 1.0;
                    for (const Taken& t : taken) {
                        const int nreach = reach_of(t.ux, t.uy, share);
                        for (int i = 0; i < nreach; ++i) {
                            double* a = &acc[std::size_t(reach[i]) * 5];
                            const double w = weight[i];
                            a[0] += w * t.c.r;
                            a[1] += w * t.c.g;
                            a[2] += w * t.c.b;
                            a[3] += w * t.trans;
                            a[4] += w;
                        }
                    }
                }
            }
            for (int y = y0; y < y1; ++y)
                for (int x = x0; x < x1; ++x) {
                    const double* a = &acc[(std::size_t(y - y0) * std::size_t(ow) + std::size_t(x - x0)) * 5];
                    const Rgb fur{float(a[0]), float(a[1]), float(a[2])};
                    finish_pixel(x, y, fur, a[3], a[3] * double(pixel_shadow(x, y)), a[4]);
                }
        } else {
        for (int y = y0; y < y1; ++y) {
            if (y % step != 0) continue;
            check_cancelled(opt.control);
            for (int x = x0; x < x1; ++x) {
                if (x % step != 0) continue;
                Rgb fur{0, 0, 0};
                double trans_sum = 0, visible_sum = 0;  // sum of trans, and of trans x shadow
                const float light_rot = pixel_rotation(x, y);
                nsamples += std::uint64_t(spp);
                for (int s = 0; s < spp; ++s) {
                    Rng rng = sample_rng(x, y, s);
                    float ux, uy;  // through the tent filter
                    stratified(rng, s, ux, uy);
                    const float px = float(x) + 0.5f + tent(ux), py = float(y) + 0.5f + tent(uy);
                    const float ground = surface.height_at(px, py);
                    const int rx = std::clamp(int(px), 0, W - 1), ry = std::clamp(int(py), 0, H - 1);
                    float trans;
                    const Rgb c = trace_sample(lighting, x, y, s, px, py, light_rot, rng, true, nprimary, nshadow, trans);
                    // The photo under the fur, darkened by the fur's shadow.
                    // Seen through dense fur the photo matters little: its shadow ray is cast with
                    // probability min(1, 2 trans) and weighted by 1 / p (unbiased).
                    float shadow = 1.0f;
                    const float p_photo = std::min(1.0f, 2.0f * trans);
                    // Per output pixel (a sample may land in the neighbour's square): a pixel
                    // outside the receivers stays exactly the photo.
                    const float receives = opt.shadow_receivers ? std::clamp(opt.shadow_receivers->at(x, y), 0.0f, 1.0f) : 1.0f;
                    if (photo_shadows) {
                        shadow = pixel_shadow(x, y);
                    } else if (opt.shadows && opt.shadow_on_photo && receives > 0.0f && trans > 0.0f && !lights.empty() && !groom.points.empty() &&
                        (p_photo >= 1.0f || rng.uniform() < p_photo)) {
                        const int ix = rx, iy = ry;
                        const P3 n = surface.vertex_normal(ix, iy);
                        float total = 0;
                        for (std::size_t l = 0; l < lights.size(); ++l) {
                            lw[l] = lights[l].added ? 0.0f : luminance(lights[l].colour) * std::max(0.0f, dot(n, lights[l].direction));
                            total += lw[l];
                        }
                        if (total > 0) {
                            // Stratified over the pixel's samples like the hairs' light pick (its
                            // own rotation): the shadow's light-choice noise averages out per pixel.
                            float us = (float((std::uint64_t(s) * light_perm) % std::uint64_t(spp)) + rng.uniform()) / float(spp) +
                                       light_rot + 0.5f;
                            us -= std::floor(us);
                            float pick = std::min(us, 0.99999994f) * total;
                            std::size_t l = 0;
                            while (l + 1 < lights.size() && pick >= lw[l]) pick -= lw[l++];
                            const Image* past = opt.shadow_outline && opt.shadow_outline->at(x, y) < 0.5f ? opt.shadow_outline : nullptr;
                            shadow = photo_light_share(rs, {px, py, ground + 0.01f}, lights[l].direction,
                                                       opt.scattering != Scattering::Single, rng.s, opt.stochastic_shadows, past);
                            ++nshadow;
                            if (p_photo < 1.0f) shadow = 1.0f + (shadow - 1.0f) / p_photo;  // E[shadow] unchanged
                            if (receives < 1.0f) shadow = 1.0f + (shadow - 1.0f) * receives;  // a soft receiver edge
                        }
                    }
                    fur = fur + c;
                    trans_sum += trans;
                    visible_sum += double(trans) * shadow;
                }
                finish_pixel(x, y, fur, trans_sum, visible_sum, double(spp));
            }
        }
        }
        tile_primary[tile] = nprimary;
        tile_samples[tile] = nsamples;
        tile_shadow[tile] = nshadow;
        const std::size_t d = done.fetch_add(1) + 1;
        if (opt.control) opt.control->report(float(d) / float(tiles));
    });
    if (plate) {
        match_plate(res.fur, res.composite, asked, opt.plate);
        res.plate_matched = true;
        res.plate = opt.plate;
        // The margin's pixels were rendered for the blur only: outside the region, empty.
        for (int y = region.y; y < region.y + region.height; ++y)
            for (int x = region.x; x < region.x + region.width; ++x) {
                if (asked.contains(x, y)) continue;
                std::fill_n(res.fur.pixel(x, y), 4, 0.0f);
                std::fill_n(res.composite.pixel(x, y), 4, 0.0f);
                res.shadow.at(x, y) = 1.0f;
            }
    }
    if (fibre_shadows) res.shadow_rays += fibre_shadows->traced() - traced_before;
    if (hits_out) kept->camera_key = camera_key;  // whole: every hit written
    for (std::size_t t = 0; t < tiles; ++t) {
        res.primary_rays += tile_primary[t];
        res.camera_samples += tile_samples[t];
        res.shadow_rays += tile_shadow[t];
    }
    res.embree_bytes = rs.bytes() + rs.verts.capacity() * sizeof(HairPoint) + rs.lent_bytes() +
                       (fibre_shadows ? fibre_shadows->bytes() : 0) +
                       rs.index.capacity() * 4 + rs.seg_hair.capacity() * 4 + rs.seg_index.capacity();
    res.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return res;
}

RenderResult crop_result(const RenderResult& r, const PixelRegion& region) {
    if (region.empty()) return r;
    RenderResult out = r;
    out.composite = crop(r.composite, region.x, region.y, region.width, region.height);
    out.fur = crop(r.fur, region.x, region.y, region.width, region.height);
    out.shadow = crop(r.shadow, region.x, region.y, region.width, region.height);
    return out;
}

RayBenchmark trace_primary_only(const Image& depth, const Groom& groom, const RenderOptions& opt) {
    RayScene rs(depth, groom, opt, opt.scratch_groom == &groom ? opt.scratch_groom : nullptr);  // lent as by render()
    const int W = depth.width(), H = depth.height(), spp = opt.samples_per_pixel;
    const auto t0 = std::chrono::steady_clock::now();
    std::atomic<std::uint64_t> rays{0};
    parallel_ranges(std::size_t(H), 4, [&](std::size_t yb, std::size_t ye, std::size_t) {
        std::uint64_t n = 0;
        for (int y = int(yb); y < int(ye); ++y)
            for (int x = 0; x < W; ++x)
                for (int s = 0; s < spp; ++s) {
                    RTCRayHit rh = down_ray(float(x) + (float(s % 4) + 0.5f) / 4.0f, float(y) + (float(s / 4 % 4) + 0.5f) / 4.0f,
                                            rs.top(), 0.0f, std::numeric_limits<float>::infinity());
                    RTCIntersectContext ctx;
                    rtcInitIntersectContext(&ctx);
                    rtcIntersect1(rs.scene(), &ctx, &rh);
                    ++n;
                }
        rays += n;
    });
    return {rays.load(), std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()};
}

}  // namespace pelt
