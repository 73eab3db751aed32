// Depth views: shaded surface and skewed 3D view. See pelt/depth_view.hpp.
#include "pelt/depth_view.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "pelt/error.hpp"
#include "pelt/parallel.hpp"

namespace pelt {
namespace {

struct V3 {
    float x, y, z;
};
inline V3 normalize(V3 v) {
    const float l = std::sqrt(v.x * v.x + v.y * v.y + v.z * v.z);
    return l > 0 ? V3{v.x / l, v.y / l, v.z / l} : V3{0, 0, 1};
}
inline float dot(V3 a, V3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }

inline V3 normal_at(const Image& d, int x, int y) {
    const int W = d.width(), H = d.height();
    const int xl = std::max(x - 1, 0), xr = std::min(x + 1, W - 1);
    const int yu = std::max(y - 1, 0), yd = std::min(y + 1, H - 1);
    const float dzdx = (d.at(xr, y) - d.at(xl, y)) / float(std::max(xr - xl, 1));
    const float dzdy = (d.at(x, yd) - d.at(x, yu)) / float(std::max(yd - yu, 1));
    return normalize({-dzdx, -dzdy, 1.0f});
}

void check_depth(const Image& depth, const Image* matte) {
    if (depth.channels() != 1 || depth.empty()) throw UsageError("depth view: needs a non-empty 1-channel depth map");
    if (matte && !matte->same_size(depth)) throw UsageError("depth view: matte size differs from the depth map");
}

}  // namespace

Image depth_normals(const Image& depth) {
    check_depth(depth, nullptr);
    Image n(depth.width(), depth.height(), 3);
    parallel_ranges(std::size_t(depth.height()), 16, [&](std::size_t yb, std::size_t ye, std::size_t) {
        for (int y = int(yb); y < int(ye); ++y)
            for (int x = 0; x < depth.width(); ++x) {
                const V3 v = normal_at(depth, x, y);
                float* p = &n.at(x, y, 0);
                p[0] = v.x;
                p[1] = v.y;
                p[2] = v.z;
            }
    });
    return n;
}

Image shaded_depth(const Image& depth, const Image* matte, const ShadedViewSettings& s) {
    check_depth(depth, matte);
    const V3 l = normalize({s.light_x, s.light_y, s.light_z});
    Image out(depth.width(), depth.height(), 4);
    parallel_ranges(std::size_t(depth.height()), 16, [&](std::size_t yb, std::size_t ye, std::size_t) {
        for (int y = int(yb); y < int(ye); ++y)
            for (int x = 0; x < depth.width(); ++x) {
                float v = s.background;
                if (!matte || matte->at(x, y) >= 0.5f) v = s.ambient + s.albedo * std::max(0.0f, dot(normal_at(depth, x, y), l));
                float* p = &out.at(x, y, 0);
                p[0] = p[1] = p[2] = v;
                p[3] = 1.0f;
            }
    });
    return out;
}

namespace {

// The depth as a mesh of at most max_mesh_vertices vertices (one every `step` pixels), turned by
// the view's yaw and tilt, with the extent of the matte's vertices.
struct SkewedMesh {
    int W = 0, H = 0, step = 1, mw = 0, mh = 0;
    std::vector<V3> pos, nrm;
    std::vector<unsigned char> inside;
    float minx = std::numeric_limits<float>::max(), maxx = -std::numeric_limits<float>::max();
    float miny = std::numeric_limits<float>::max(), maxy = -std::numeric_limits<float>::max();
    int px(int i) const { return std::min(i * step, W - 1); }
    int py(int j) const { return std::min(j * step, H - 1); }
};

SkewedMesh skewed_mesh(const Image& depth, const Image* matte, const SkewedViewSettings& s) {
    SkewedMesh m;
    const int W = m.W = depth.width(), H = m.H = depth.height();
    const int step = m.step = std::max(1, int(std::ceil(std::sqrt(double(W) * H / double(s.max_mesh_vertices)))));
    const int mw = m.mw = (W - 1) / step + 1, mh = m.mh = (H - 1) / step + 1;
    const float a = s.yaw_deg * float(M_PI) / 180.0f, t = s.tilt_deg * float(M_PI) / 180.0f;
    const float ca = std::cos(a), sa = std::sin(a), ct = std::cos(t), st = std::sin(t);
    auto rotate = [&](V3 p) {
        // Yaw about the picture's vertical axis, then tilt about its horizontal axis.
        const V3 q{p.x * ca + p.z * sa, p.y, -p.x * sa + p.z * ca};
        return V3{q.x, q.y * ct - q.z * st, q.y * st + q.z * ct};
    };
    const float cx = 0.5f * float(W - 1), cy = 0.5f * float(H - 1);
    const std::size_t nv = std::size_t(mw) * mh;
    m.pos.resize(nv);
    m.nrm.resize(nv);
    m.inside.resize(nv);
    for (int j = 0; j < mh; ++j)
        for (int i = 0; i < mw; ++i) {
            const int x = m.px(i), y = m.py(j);
            const std::size_t k = std::size_t(j) * mw + i;
            const float z = std::isfinite(depth.at(x, y)) ? depth.at(x, y) * s.depth_scale : 0.0f;
            m.pos[k] = rotate({float(x) - cx, float(y) - cy, z});
            V3 n = normal_at(depth, x, y);
            n.x *= s.depth_scale;  // the gradient scales with the relief
            n.y *= s.depth_scale;
            m.nrm[k] = rotate(normalize(n));
            m.inside[k] = !matte || matte->at(x, y) >= 0.5f;
            if (m.inside[k]) {
                m.minx = std::min(m.minx, m.pos[k].x);
                m.maxx = std::max(m.maxx, m.pos[k].x);
                m.miny = std::min(m.miny, m.pos[k].y);
                m.maxy = std::max(m.maxy, m.pos[k].y);
            }
        }
    return m;
}

// What a band of the skewed view's rows is drawn from: the mesh, its vertices on screen (sx, sy),
// the light, the photo's colours (or the albedo) and the depth buffer.
struct SkewedRaster {
    const SkewedMesh& m;
    const std::vector<float>& sx;
    const std::vector<float>& sy;
    V3 l;
    const Image* photo;
    const SkewedViewSettings& s;
    Image& out;
    std::vector<float>& zbuf;

    void colour_at(int i, int j, float rgb[3]) const {
        if (photo) {
            const float* p = photo->row(m.py(j)) + std::size_t(m.px(i)) * 4;
            const float al = p[3] > 0 ? p[3] : 1.0f;
            for (int c = 0; c < 3; ++c) rgb[c] = std::clamp(p[c] / al, 0.0f, 1.0f);
        } else {
            rgb[0] = rgb[1] = rgb[2] = s.light.albedo;
        }
    }

    // Triangle v (mesh vertices; tij their lattice cells) over output rows [by0, by1): depth-tested,
    // Lambert-shaded, its colours interpolated.
    void triangle(const std::size_t v[3], const int tij[3][2], int by0, int by1) const {
        const int ow = out.width();
        if (!m.inside[v[0]] || !m.inside[v[1]] || !m.inside[v[2]]) return;
        const float ty0 = std::min({sy[v[0]], sy[v[1]], sy[v[2]]});
        const float ty1 = std::max({sy[v[0]], sy[v[1]], sy[v[2]]});
        if (ty1 < float(by0) - 1 || ty0 > float(by1) + 1) return;
        const float tx0 = std::min({sx[v[0]], sx[v[1]], sx[v[2]]});
        const float tx1 = std::max({sx[v[0]], sx[v[1]], sx[v[2]]});
        const float ax = sx[v[0]], ay = sy[v[0]], bx = sx[v[1]], by = sy[v[1]], qx = sx[v[2]], qy = sy[v[2]];
        const float area = (bx - ax) * (qy - ay) - (by - ay) * (qx - ax);
        if (std::fabs(area) < 1e-12f) return;
        const int x0 = std::max(0, int(std::floor(tx0))), x1 = std::min(ow - 1, int(std::ceil(tx1)));
        const int y0 = std::max(by0, int(std::floor(ty0))), y1 = std::min(by1 - 1, int(std::ceil(ty1)));
        const std::vector<V3>& pos = m.pos;
        const std::vector<V3>& nrm = m.nrm;
        for (int y = y0; y <= y1; ++y)
            for (int x = x0; x <= x1; ++x) {
                const float fx = float(x) + 0.5f, fy = float(y) + 0.5f;
                const float w0 = ((bx - fx) * (qy - fy) - (by - fy) * (qx - fx)) / area;
                const float w1 = ((qx - fx) * (ay - fy) - (qy - fy) * (ax - fx)) / area;
                const float w2 = 1.0f - w0 - w1;
                if (w0 < 0 || w1 < 0 || w2 < 0) continue;
                const float z = w0 * pos[v[0]].z + w1 * pos[v[1]].z + w2 * pos[v[2]].z;
                float& zb = zbuf[std::size_t(y) * ow + x];
                if (!(z > zb)) continue;
                zb = z;
                const V3 n = normalize({w0 * nrm[v[0]].x + w1 * nrm[v[1]].x + w2 * nrm[v[2]].x,
                                        w0 * nrm[v[0]].y + w1 * nrm[v[1]].y + w2 * nrm[v[2]].y,
                                        w0 * nrm[v[0]].z + w1 * nrm[v[1]].z + w2 * nrm[v[2]].z});
                const float lambert = std::max(0.0f, dot(n, l));
                float c0[3], c1[3], c2[3];
                colour_at(tij[0][0], tij[0][1], c0);
                colour_at(tij[1][0], tij[1][1], c1);
                colour_at(tij[2][0], tij[2][1], c2);
                float* o = &out.at(x, y, 0);
                const float shade = photo ? 0.25f + 0.85f * lambert : s.light.ambient + lambert;
                for (int c = 0; c < 3; ++c) o[c] = (w0 * c0[c] + w1 * c1[c] + w2 * c2[c]) * shade;
            }
    }
};

}  // namespace

Image skewed_depth(const Image& depth, const Image* photo, const Image* matte, const SkewedViewSettings& s) {
    check_depth(depth, matte);
    if (photo && (!photo->same_size(depth) || photo->channels() != 4))
        throw UsageError("skewed view: the photo must be RGBA of the depth map's size");
    if (s.max_size < 16) throw UsageError("skewed view: max_size must be at least 16");
    const int W = depth.width(), H = depth.height();
    if (s.max_mesh_vertices < 16) throw UsageError("skewed view: max_mesh_vertices must be at least 16");
    const SkewedMesh m = skewed_mesh(depth, matte, s);
    const int mw = m.mw, mh = m.mh;
    const float minx = m.minx, maxx = m.maxx, miny = m.miny, maxy = m.maxy;
    const float longer = float(std::max(W, H));
    const float f = std::min(1.0f, float(s.max_size) / longer);
    const int ow = std::max(16, int(std::lround(W * f))), oh = std::max(16, int(std::lround(H * f)));
    Image out(ow, oh, 4);
    for (std::size_t i = 0; i < out.pixel_count(); ++i) {
        float* p = out.data() + i * 4;
        p[0] = p[1] = p[2] = s.light.background;
        p[3] = 1.0f;
    }
    if (maxx < minx) return out;  // nothing inside the matte
    const float margin = 0.04f;
    const float scale = std::min(float(ow) * (1 - 2 * margin) / std::max(maxx - minx, 1e-3f),
                                 float(oh) * (1 - 2 * margin) / std::max(maxy - miny, 1e-3f));
    const float ox = 0.5f * float(ow) - 0.5f * (minx + maxx) * scale;
    const float oy = 0.5f * float(oh) - 0.5f * (miny + maxy) * scale;
    const std::size_t nv = m.pos.size();
    std::vector<float> sx(nv), sy(nv);
    for (std::size_t k = 0; k < nv; ++k) {
        sx[k] = m.pos[k].x * scale + ox;
        sy[k] = m.pos[k].y * scale + oy;
    }
    std::vector<float> zbuf(out.pixel_count(), -std::numeric_limits<float>::max());
    const SkewedRaster raster{m, sx, sy, normalize({s.light.light_x, s.light.light_y, s.light.light_z}), photo, s, out, zbuf};

    // Rasterise in bands of output rows: each band draws every triangle crossing it, in a fixed
    // order, so the picture is the same for any thread count.
    const int band_rows = 32;
    const int bands = (oh + band_rows - 1) / band_rows;
    for_each_chunk(std::size_t(bands), [&](std::size_t band) {
        const int by0 = int(band) * band_rows, by1 = std::min(oh, by0 + band_rows);
        for (int j = 0; j + 1 < mh; ++j)
            for (int i = 0; i + 1 < mw; ++i) {
                const std::size_t k00 = std::size_t(j) * mw + i, k10 = k00 + 1, k01 = k00 + mw, k11 = k01 + 1;
                const std::size_t tris[2][3] = {{k00, k10, k11}, {k00, k11, k01}};
                const int tij[2][3][2] = {{{i, j}, {i + 1, j}, {i + 1, j + 1}}, {{i, j}, {i + 1, j + 1}, {i, j + 1}}};
                for (int tri = 0; tri < 2; ++tri) raster.triangle(tris[tri], tij[tri], by0, by1);
            }
    });
    return out;
}

}  // namespace pelt
