#include "pelt/mesh.hpp"

#include <embree3/rtcore.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string_view>
#include <limits>
#include <sstream>

#include "pelt/error.hpp"
#include "pelt/parallel.hpp"

namespace pelt {

namespace {

std::string lower_ext(const std::string& path) {
    const std::size_t dot = path.find_last_of('.');
    std::string e = dot == std::string::npos ? "" : path.substr(dot);
    for (char& c : e) c = char(std::tolower(static_cast<unsigned char>(c)));
    return e;
}

// The next line that is not empty or a comment ('#'), and its number.
bool next_line(std::istream& in, std::string& line, std::size_t& number) {
    while (std::getline(in, line)) {
        ++number;
        const std::size_t hash = line.find('#');
        if (hash != std::string::npos) line.resize(hash);
        if (line.find_first_not_of(" \t\r") != std::string::npos) return true;
    }
    return false;
}

[[noreturn]] void fail(const std::string& path, std::size_t line, const std::string& why) {
    throw InputError(path, "line " + std::to_string(line) + ": " + why);
}

P3 read_vertex(std::istringstream& s, const std::string& path, std::size_t line) {
    double x, y, z;
    if (!(s >> x >> y >> z) || !std::isfinite(x) || !std::isfinite(y) || !std::isfinite(z) || std::abs(x) > 1e12 ||
        std::abs(y) > 1e12 || std::abs(z) > 1e12)
        fail(path, line, "a vertex needs three finite coordinates");
    return {float(x), float(y), float(z)};
}

void add_polygon(Mesh& m, const std::vector<std::uint32_t>& v, std::size_t max_triangles, const std::string& path, std::size_t line) {
    if (v.size() < 3) fail(path, line, "a face needs at least 3 vertices");
    for (std::size_t k = 1; k + 1 < v.size(); ++k) {
        if (m.triangles.size() >= max_triangles)
            throw InputError(path, "has more than " + std::to_string(max_triangles) + " triangles");
        m.triangles.push_back({v[0], v[k], v[k + 1]});
    }
}

Mesh read_off(std::istream& in, const std::string& path, std::size_t max_triangles, std::uint64_t file_bytes) {
    std::string line;
    std::size_t number = 0;
    if (!next_line(in, line, number)) throw InputError(path, "is empty (an OFF file starts with OFF)");
    std::istringstream head(line);
    std::string magic;
    head >> magic;
    if (magic != "OFF") fail(path, number, "an OFF file starts with OFF");
    long long nv = -1, nf = -1;
    if (!(head >> nv)) {
        if (!next_line(in, line, number)) throw InputError(path, "ends before its counts");
        head = std::istringstream(line);
        head >> nv;
    }
    if (!(head >> nf) || nv < 3 || nf < 1 || nv > 100'000'000 || nf > 100'000'000)
        fail(path, number, "the counts of vertices and faces are missing or out of range");
    // Every vertex line takes at least 6 bytes ("0 0 0\n") and every face 8: counts a file of its
    // size cannot hold are refused before anything is reserved.
    if (std::uint64_t(nv) * 6 + std::uint64_t(nf) * 8 > file_bytes + 64)
        fail(path, number, "declares " + std::to_string(nv) + " vertices and " + std::to_string(nf) + " faces, more than its " +
                               std::to_string(file_bytes) + " bytes can hold");
    if (std::uint64_t(nf) > max_triangles) throw InputError(path, "has more than " + std::to_string(max_triangles) + " triangles");
    Mesh m;
    m.vertices.reserve(std::size_t(nv));
    for (long long i = 0; i < nv; ++i) {
        if (!next_line(in, line, number)) throw InputError(path, "ends after " + std::to_string(i) + " of its " + std::to_string(nv) + " vertices");
        std::istringstream s(line);
        m.vertices.push_back(read_vertex(s, path, number));
    }
    for (long long i = 0; i < nf; ++i) {
        if (!next_line(in, line, number)) throw InputError(path, "ends after " + std::to_string(i) + " of its " + std::to_string(nf) + " faces");
        std::istringstream s(line);
        long long n;
        if (!(s >> n) || n < 3 || n > 1000) fail(path, number, "a face starts with its vertex count (3 to 1000)");
        std::vector<std::uint32_t> v;
        for (long long k = 0; k < n; ++k) {
            long long idx;
            if (!(s >> idx) || idx < 0 || idx >= nv) fail(path, number, "a face's vertex index is missing or out of range");
            v.push_back(std::uint32_t(idx));
        }
        add_polygon(m, v, max_triangles, path, number);
    }
    return m;
}

Mesh read_obj(std::istream& in, const std::string& path, std::size_t max_triangles) {
    Mesh m;
    std::string line;
    std::size_t number = 0, triangles = 0;
    // Faces are resolved once every vertex is read (an index may point forward); until then they
    // are kept flat: each face's vertex count, its line, and its indices in one array. Triangles are
    // counted as faces are read, so a file of too many is refused before it is stored.
    std::vector<long long> indices;
    std::vector<std::pair<std::uint32_t, std::size_t>> faces;  // (vertex count, line)
    while (next_line(in, line, number)) {
        const char* p = line.data();
        const char* end = p + line.size();
        while (p < end && (*p == ' ' || *p == '\t')) ++p;
        const char* tag = p;
        while (p < end && *p != ' ' && *p != '\t' && *p != '\r') ++p;
        const std::string_view t(tag, std::size_t(p - tag));
        if (t == "v") {
            if (m.vertices.size() >= 100'000'000) throw InputError(path, "has more than 100 000 000 vertices");
            std::istringstream s(std::string(p, end));
            m.vertices.push_back(read_vertex(s, path, number));
        } else if (t == "f") {
            std::uint32_t n = 0;
            for (;;) {
                while (p < end && (*p == ' ' || *p == '\t' || *p == '\r')) ++p;
                if (p >= end) break;
                if (++n > 1000) fail(path, number, "a face has more than 1000 vertices");
                long long i = 0;
                const auto r = std::from_chars(p, end, i);  // "7", "7/1", "7//3", "7/1/3"
                if (r.ec != std::errc() || i == 0) fail(path, number, "a face's vertex index is not a number");
                p = r.ptr;
                if (p < end && *p == '/')
                    while (p < end && *p != ' ' && *p != '\t' && *p != '\r') ++p;
                else if (p < end && *p != ' ' && *p != '\t' && *p != '\r')
                    fail(path, number, "a face's vertex index is not a number");
                indices.push_back(i);
            }
            if (n < 3) fail(path, number, "a face needs at least 3 vertices");
            triangles += n - 2;
            if (triangles > max_triangles) throw InputError(path, "has more than " + std::to_string(max_triangles) + " triangles");
            faces.emplace_back(n, number);
        }
        // Other records (vt, vn, o, g, s, usemtl, mtllib) are not needed.
    }
    const long long nv = (long long)m.vertices.size();
    m.triangles.reserve(triangles);
    std::vector<std::uint32_t> v;
    std::size_t at = 0;
    for (const auto& [n, line_number] : faces) {
        v.clear();
        for (std::uint32_t k = 0; k < n; ++k) {
            const long long i = indices[at++];
            const long long r = i > 0 ? i - 1 : nv + i;  // negative: relative to the end
            if (r < 0 || r >= nv) fail(path, line_number, "a face's vertex index is out of range");
            v.push_back(std::uint32_t(r));
        }
        add_polygon(m, v, max_triangles, path, line_number);
    }
    if (m.triangles.empty()) throw InputError(path, "has no faces");
    return m;
}

P3 vec(const std::array<float, 3>& a) { return {a[0], a[1], a[2]}; }

}  // namespace

Mesh read_mesh(std::istream& in, std::uint64_t bytes, const std::string& name, std::size_t max_triangles) {
    const std::string ext = lower_ext(name);
    if (ext == ".off") return read_off(in, name, max_triangles, bytes);
    if (ext == ".obj") return read_obj(in, name, max_triangles);
    throw InputError(name, "is not an OFF or OBJ mesh (by its extension)");
}

Mesh read_mesh(const std::string& path, std::size_t max_triangles, std::uint64_t max_bytes) {
    const std::string ext = lower_ext(path);
    if (ext != ".off" && ext != ".obj") throw InputError(path, "is not an OFF or OBJ mesh (by its extension)");
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path, ec)) throw InputError(path, "cannot be opened (not a regular file)");
    const std::uint64_t bytes = std::filesystem::file_size(path, ec);
    if (ec) throw InputError(path, "cannot be opened: " + ec.message());
    if (bytes > max_bytes)
        throw InputError(path, "is " + std::to_string(bytes / 1000000) + " MB, over the " + std::to_string(max_bytes / 1000000) +
                                   " MB a mesh may be");
    std::ifstream in(path, std::ios::binary);
    if (!in) throw InputError(path, "cannot be opened");
    return read_mesh(in, bytes, path, max_triangles);
}

namespace {
// Below this share of the picture a mesh shows the camera too little surface to grow fur on.
constexpr double kMinFrontCoverage = 0.005;
// Above this many layers of faces, summed over the picture, the mesh is stacked or repeated
// faces: every ray would test every layer (a closed surface has two, a very folded one tens).
constexpr double kMaxFrontLayers = 64.0;
// The view fits x and y into the picture and keeps z in the same scale: a mesh far deeper than it
// is wide would stand thousands of pixels toward the camera, past any fur's budget.
constexpr double kMaxDepthToWidth = 16.0;

double depth_to_width(const Mesh& mesh) {
    double lx = 1e300, ly = 1e300, lz = 1e300, hx = -1e300, hy = -1e300, hz = -1e300;
    for (const P3& v : mesh.vertices) {
        lx = std::min(lx, double(v.x)), hx = std::max(hx, double(v.x));
        ly = std::min(ly, double(v.y)), hy = std::max(hy, double(v.y));
        lz = std::min(lz, double(v.z)), hz = std::max(hz, double(v.z));
    }
    const double wide = std::max(hx - lx, hy - ly);
    return wide > 0 ? (hz - lz) / wide : 0.0;
}
}  // namespace

void check_mesh_view(const Mesh& mesh, const std::string& path) {
    // A mesh that shows the camera no surface would give rows of nothing, all zero.
    const double cover = front_coverage(mesh);
    char why[256];
    if (cover < kMinFrontCoverage) {
        std::snprintf(why, sizeof why,
                      "seen from the front (along -z) its faces cover %.3g %% of the picture, under the 0.5 %% the evaluation "
                      "needs: every vertex on one point or line, or a flat mesh seen edge-on",
                      100.0 * cover);
        throw InputError(path, why);
    }
    if (cover > kMaxFrontLayers) {
        std::snprintf(why, sizeof why,
                      "seen from the front its faces cover the picture %.0f times over, more than the %.0f layers a surface has: "
                      "faces stacked or repeated (every ray would test each)",
                      cover, kMaxFrontLayers);
        throw InputError(path, why);
    }
    if (const double ratio = depth_to_width(mesh); ratio > kMaxDepthToWidth) {
        std::snprintf(why, sizeof why,
                      "is %.3g times deeper (z) than it is wide (x, y), over the %.0f the evaluation's view allows: its depth "
                      "would stand thousands of pixels toward the camera",
                      ratio, kMaxDepthToWidth);
        throw InputError(path, why);
    }
}

double front_coverage(const Mesh& mesh) {
    if (mesh.vertices.empty()) return 0.0;
    double lx = 1e300, ly = 1e300, hx = -1e300, hy = -1e300;
    for (const P3& v : mesh.vertices) {
        lx = std::min(lx, double(v.x));
        ly = std::min(ly, double(v.y));
        hx = std::max(hx, double(v.x));
        hy = std::max(hy, double(v.y));
    }
    const double extent = std::max(hx - lx, hy - ly);
    if (!(extent > 0.0)) return 0.0;
    double area = 0.0;
    for (const auto& t : mesh.triangles) {
        const P3 &a = mesh.vertices[t[0]], &b = mesh.vertices[t[1]], &c = mesh.vertices[t[2]];
        area += 0.5 * std::fabs((double(b.x) - a.x) * (double(c.y) - a.y) - (double(c.x) - a.x) * (double(b.y) - a.y));
    }
    return area / (extent * extent);
}

const char* to_string(Material m) {
    switch (m) {
        case Material::Lambert: return "lambert";
        case Material::Blinn: return "blinn";
        case Material::Phong: return "phong";
    }
    return "?";
}

MeshPicture render_mesh(const Mesh& mesh, Material material, const MeshView& view) {
    if (mesh.triangles.empty() || mesh.vertices.empty()) throw UsageError("render_mesh: an empty mesh");
    if (view.size < 8 || view.size > 16384) throw UsageError("render_mesh: the picture's size must be in [8, 16384]");
    if (!(view.relief > 0.0f && view.relief <= 4.0f)) throw UsageError("render_mesh: the relief must be in (0, 4]");
    for (const float t : view.tint)
        if (!(t >= 0.0f && t <= 1.0f)) throw UsageError("render_mesh: the tint's channels must be in [0, 1]");
    const int n = view.size;
    // Fit x and y into the picture (y up in the mesh, down in the picture); z in the same scale.
    P3 lo{1e30f, 1e30f, 1e30f}, hi{-1e30f, -1e30f, -1e30f};
    for (const P3& v : mesh.vertices) {
        lo = {std::min(lo.x, v.x), std::min(lo.y, v.y), std::min(lo.z, v.z)};
        hi = {std::max(hi.x, v.x), std::max(hi.y, v.y), std::max(hi.z, v.z)};
    }
    const float extent = std::max({hi.x - lo.x, hi.y - lo.y, 1e-12f});
    const float scale = float(n) * (1.0f - 2.0f * view.margin) / extent;
    const float cx = 0.5f * (lo.x + hi.x), cy = 0.5f * (lo.y + hi.y);
    std::vector<P3> pv(mesh.vertices.size());
    for (std::size_t i = 0; i < pv.size(); ++i) {
        const P3& v = mesh.vertices[i];
        pv[i] = {0.5f * float(n) + (v.x - cx) * scale, 0.5f * float(n) - (v.y - cy) * scale, (v.z - lo.z) * scale * view.relief};
    }
    // Smooth normals: area-weighted face normals summed at the vertices (in picture space, where
    // y is flipped: a face's winding flips with it).
    std::vector<P3> vn(pv.size(), P3{0, 0, 0});
    for (const auto& t : mesh.triangles) {
        if (t[0] >= pv.size() || t[1] >= pv.size() || t[2] >= pv.size()) throw UsageError("render_mesh: a triangle's index is out of range");
        const P3 f = cross(pv[t[2]] - pv[t[0]], pv[t[1]] - pv[t[0]]);
        for (int k = 0; k < 3; ++k) vn[t[std::size_t(k)]] += f;
    }
    RTCDevice device = rtcNewDevice("verbose=0");
    if (!device) throw ProcessingError("render_mesh: cannot start Embree (rtcNewDevice failed)");
    RTCScene scene = rtcNewScene(device);
    RTCGeometry geom = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_TRIANGLE);
    auto* vb = static_cast<float*>(rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float), pv.size()));
    auto* ib = static_cast<std::uint32_t*>(
        rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(std::uint32_t), mesh.triangles.size()));
    for (std::size_t i = 0; i < pv.size(); ++i) {
        vb[3 * i] = pv[i].x;
        vb[3 * i + 1] = pv[i].y;
        vb[3 * i + 2] = pv[i].z;
    }
    for (std::size_t i = 0; i < mesh.triangles.size(); ++i)
        for (int k = 0; k < 3; ++k) ib[3 * i + std::size_t(k)] = mesh.triangles[i][std::size_t(k)];
    rtcCommitGeometry(geom);
    rtcAttachGeometry(scene, geom);
    rtcReleaseGeometry(geom);
    rtcCommitScene(scene);

    const P3 L = normalize(vec(view.light)), V{0, 0, 1}, H = normalize(L + V);
    const float top = (hi.z - lo.z) * scale * view.relief + 10.0f;
    const int s = std::max(1, view.samples);
    MeshPicture out{Image(n, n, 4, 0.0f), Image(n, n, 1, 0.0f), Image(n, n, 1, 0.0f)};
    parallel_ranges(std::size_t(n), 8, [&](std::size_t y0, std::size_t y1, std::size_t) {
        for (int y = int(y0); y < int(y1); ++y)
            for (int x = 0; x < n; ++x) {
                double diffuse = 0, highlight = 0, depth = 0;
                int hits = 0;
                for (int sy = 0; sy < s; ++sy)
                    for (int sx = 0; sx < s; ++sx) {
                        RTCRayHit rh;
                        rh.ray.org_x = float(x) + (float(sx) + 0.5f) / float(s);
                        rh.ray.org_y = float(y) + (float(sy) + 0.5f) / float(s);
                        rh.ray.org_z = top;
                        rh.ray.dir_x = 0;
                        rh.ray.dir_y = 0;
                        rh.ray.dir_z = -1;
                        rh.ray.tnear = 0;
                        rh.ray.tfar = std::numeric_limits<float>::infinity();
                        rh.ray.mask = 0xffffffffu;
                        rh.ray.time = 0;
                        rh.ray.flags = 0;
                        rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
                        rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
                        RTCIntersectContext ctx;
                        rtcInitIntersectContext(&ctx);
                        rtcIntersect1(scene, &ctx, &rh);
                        if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) continue;
                        const auto& t = mesh.triangles[rh.hit.primID];
                        const float u = rh.hit.u, v = rh.hit.v;
                        P3 nrm = normalize(vn[t[0]] * (1 - u - v) + vn[t[1]] * u + vn[t[2]] * v);
                        if (nrm.z < 0) nrm = nrm * -1.0f;  // seen from the camera
                        const float nl = std::max(0.0f, dot(nrm, L));
                        diffuse += view.ambient + view.albedo * nl;  // times the tint, below
                        if (material == Material::Blinn && nl > 0)
                            highlight += view.specular * std::pow(std::max(0.0f, dot(nrm, H)), view.blinn_exponent);
                        if (material == Material::Phong && nl > 0) {
                            const P3 r = nrm * (2.0f * dot(nrm, L)) - L;
                            highlight += view.specular * std::pow(std::max(0.0f, dot(r, V)), view.phong_exponent);
                        }
                        depth += top - rh.ray.tfar;
                        ++hits;
                    }
                const float cover = float(hits) / float(s * s);
                float* p = out.colour.pixel(x, y);
                // Premultiplied by the coverage; the diffuse light in the tint's colour, the highlight
                // in the light's (white): a dielectric's two reflections.
                for (int k = 0; k < 3; ++k)
                    p[k] = hits ? float((diffuse * double(view.tint[std::size_t(k)]) + highlight) / (s * s)) : 0.0f;
                p[3] = cover;
                out.matte.at(x, y) = cover >= 0.5f ? 1.0f : 0.0f;
                out.depth.at(x, y) = hits && cover >= 0.5f ? float(depth / hits) : 0.0f;
            }
    });
    rtcReleaseScene(scene);
    rtcReleaseDevice(device);
    // Depth above the farthest visible point of the mesh (the depth stage's 0 is its region's floor).
    float floor_z = std::numeric_limits<float>::max();
    for (std::size_t i = 0; i < out.depth.pixel_count(); ++i)
        if (out.matte.data()[i] > 0) floor_z = std::min(floor_z, out.depth.data()[i]);
    if (floor_z < std::numeric_limits<float>::max())
        for (std::size_t i = 0; i < out.depth.pixel_count(); ++i)
            if (out.matte.data()[i] > 0) out.depth.data()[i] -= floor_z;
    return out;
}

}  // namespace pelt
