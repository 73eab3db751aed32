// HAIR (Cem Yuksel's format, www.cemyuksel.com/research/hairmodels) and pbrt-v4 export.
#include "pelt/hair_export.hpp"

#include <cstring>
#include <fstream>
#include <iterator>

#include "pelt/atomic_file.hpp"
#include "pelt/error.hpp"

namespace pelt {

namespace {

// HAIR header: 128 bytes, little endian.
struct HairHeader {
    char magic[4];
    std::uint32_t strands;
    std::uint32_t points;
    std::uint32_t flags;  // bit 0 segments, 1 points, 2 thickness, 3 transparency, 4 colour
    std::uint32_t default_segments;
    float default_thickness;
    float default_transparency;
    float default_colour[3];
    char info[88];
};
static_assert(sizeof(HairHeader) == 128, "HAIR header is 128 bytes");

constexpr std::uint32_t kSegments = 1, kPoints = 2, kThickness = 4, kTransparency = 8, kColour = 16;

}  // namespace

void write_hair_file(AtomicFile& out, const Groom& g, const HairExportOptions& opt) {
    const std::string& path = out.target();
    const int k = std::max(1, opt.samples_per_segment);
    std::uint64_t total_points = 0;
    for (std::size_t h = 0; h < g.size(); ++h) {
        const std::uint64_t segs = std::uint64_t(g.segments[h]) * std::uint64_t(k);
        if (segs > 65535) throw UsageError(path + ": a hair has more than 65535 line pieces; lower the samples");
        total_points += segs + 1;
    }
    if (g.size() > 0xffffffffull || total_points > 0xffffffffull)
        throw UsageError(path + ": too many hairs or points for the HAIR format (32-bit counts)");
    HairHeader hd{};
    std::memcpy(hd.magic, "HAIR", 4);
    hd.strands = std::uint32_t(g.size());
    hd.points = std::uint32_t(total_points);
    hd.flags = kSegments | kPoints | kThickness | kColour;
    hd.default_segments = std::uint32_t(k);
    hd.default_thickness = 1.0f;
    hd.default_transparency = 0.0f;
    hd.default_colour[0] = hd.default_colour[1] = hd.default_colour[2] = 0.5f;
    std::snprintf(hd.info, sizeof hd.info, "Pelt %s: pixels, x right, y up, z toward the viewer", PELT_VERSION);

    // Its exact size, against the folder's free space before a byte is written.
    check_free_space(path, sizeof hd + 2 * std::uint64_t(g.size()) + 28 * total_points);
    out.write(&hd, sizeof hd);
    std::vector<std::uint16_t> segs(g.size());
    for (std::size_t h = 0; h < g.size(); ++h) segs[h] = std::uint16_t(g.segments[h] * k);
    out.write(segs.data(), segs.size() * 2);
    // Points, thickness and colour are written in three passes over the hairs (the format keeps
    // them in separate arrays), each through a bounded buffer.
    std::vector<float> buf;
    auto flush = [&](bool force) {
        if (force || buf.size() > (1u << 20)) {
            out.write(buf.data(), buf.size() * sizeof(float));
            buf.clear();
        }
    };
    for (int pass = 0; pass < 3; ++pass) {
        for (std::size_t h = 0; h < g.size(); ++h) {
            const Rgb rc = g.root_rgb(h), tc = g.tip_rgb(h);
            const int n = g.segments[h];
            for (int s = 0; s < n; ++s) {
                const Cubic c = g.segment(h, s);
                const HairPoint* cp = &g.points[g.first[h] + std::size_t(3 * s)];
                for (int i = (s == 0 ? 0 : 1); i <= k; ++i) {
                    const float t = float(i) / float(k);
                    const float u = 1.0f - t;
                    if (pass == 0) {
                        const P3 p = c.eval(t);
                        buf.insert(buf.end(), {p.x, -p.y, p.z});
                    } else if (pass == 1) {
                        // The radius is a Bezier function too.
                        const float r = cp[0].radius * u * u * u + cp[1].radius * 3 * u * u * t + cp[2].radius * 3 * u * t * t +
                                        cp[3].radius * t * t * t;
                        buf.push_back(2.0f * r);
                    } else {
                        const float f = (float(s) + t) / float(n);
                        buf.insert(buf.end(), {rc.r + (tc.r - rc.r) * f, rc.g + (tc.g - rc.g) * f, rc.b + (tc.b - rc.b) * f});
                    }
                }
            }
            flush(false);
        }
        flush(true);
    }
}

void write_hair_file(const std::string& path, const Groom& groom, const HairExportOptions& options) {
    AtomicFile out(path);
    write_hair_file(out, groom, options);
    out.commit();
}

HairFile read_hair_file(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw InputError(path, "file not found or unreadable");
    std::vector<char> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    if (bytes.size() < sizeof(HairHeader)) throw InputError(path, "too short for a HAIR header");
    HairHeader hd;
    std::memcpy(&hd, bytes.data(), sizeof hd);
    if (std::memcmp(hd.magic, "HAIR", 4) != 0) throw InputError(path, "not a HAIR file (no 'HAIR' signature)");
    HairFile f;
    f.strands = hd.strands;
    f.points = hd.points;
    f.info.assign(hd.info, strnlen(hd.info, sizeof hd.info));
    std::size_t at = sizeof hd;
    auto take = [&](std::size_t n, void* dst) {
        if (bytes.size() - at < n) throw InputError(path, "truncated HAIR data");
        std::memcpy(dst, bytes.data() + at, n);
        at += n;
    };
    if (hd.flags & kSegments) {
        f.segments.resize(hd.strands);
        take(std::size_t(hd.strands) * 2, f.segments.data());
    } else {
        f.segments.assign(hd.strands, std::uint16_t(hd.default_segments));
    }
    std::uint64_t expect = 0;
    for (std::uint16_t s : f.segments) expect += std::uint64_t(s) + 1;
    if (expect != hd.points) throw InputError(path, "segment counts do not add up to the point count");
    if (!(hd.flags & kPoints)) throw InputError(path, "HAIR file without points");
    f.xyz.resize(std::size_t(hd.points) * 3);
    take(f.xyz.size() * 4, f.xyz.data());
    if (hd.flags & kThickness) {
        f.thickness.resize(hd.points);
        take(f.thickness.size() * 4, f.thickness.data());
    } else {
        f.thickness.assign(hd.points, hd.default_thickness);
    }
    if (hd.flags & kTransparency) at += std::size_t(hd.points) * 4;
    if (hd.flags & kColour) {
        f.rgb.resize(std::size_t(hd.points) * 3);
        take(f.rgb.size() * 4, f.rgb.data());
    } else {
        f.rgb.resize(std::size_t(hd.points) * 3);
        for (std::size_t i = 0; i < hd.points; ++i)
            for (int c = 0; c < 3; ++c) f.rgb[i * 3 + std::size_t(c)] = hd.default_colour[c];
    }
    if (at > bytes.size()) throw InputError(path, "truncated HAIR data");
    return f;
}

void write_pbrt_file(AtomicFile& out, const Groom& g, int image_width, int image_height) {
    const std::string& path = out.target();
    // At least 120 bytes a hair and 20 a control point (it is text: the numbers decide the rest).
    check_free_space(path, 120 * std::uint64_t(g.size()) + 20 * std::uint64_t(g.points.size()));
    std::FILE* f = out.stream();
    const float cx = 0.5f * float(image_width), cy = 0.5f * float(image_height);
    std::fprintf(f,
                 "# Pelt %s groom: %zu hairs as pbrt-v4 flat curves, in photo pixels (x right, y down, z toward the\n"
                 "# viewer). A camera that sees them as the photo does:\n"
                 "#   LookAt %g %g 10000  %g %g 0  0 -1 0\n"
                 "#   Camera \"orthographic\" \"float screenwindow\" [%g %g %g %g]\n"
                 "#   Film \"rgb\" \"integer xresolution\" [%d] \"integer yresolution\" [%d]\n",
                 PELT_VERSION, g.size(), cx, cy, cx, cy, -cx, cx, -cy, cy, image_width, image_height);
    for (std::size_t h = 0; h < g.size(); ++h) {
        const Rgb rc = g.root_rgb(h), tc = g.tip_rgb(h);
        std::fprintf(f, "AttributeBegin\n  Material \"hair\" \"rgb reflectance\" [%.4g %.4g %.4g]\n",
                     0.5f * (rc.r + tc.r), 0.5f * (rc.g + tc.g), 0.5f * (rc.b + tc.b));
        std::fprintf(f, "  Shape \"curve\" \"string type\" \"flat\" \"point3 P\" [");
        const std::size_t n = 3u * g.segments[h] + 1u;
        for (std::size_t i = 0; i < n; ++i) {
            const HairPoint& p = g.points[g.first[h] + i];
            std::fprintf(f, "%s%.6g %.6g %.6g", i ? " " : "", p.x, p.y, p.z);
        }
        const HairPoint& root = g.points[g.first[h]];
        const HairPoint& tip = g.points[g.first[h] + n - 1];
        std::fprintf(f, "] \"float width0\" [%.5g] \"float width1\" [%.5g]\nAttributeEnd\n", 2 * root.radius, 2 * tip.radius);
        if (std::ferror(f)) break;
    }
    if (std::ferror(f)) throw ProcessingError(path + ": cannot write: write error");
}

void write_pbrt_file(const std::string& path, const Groom& groom, int image_width, int image_height) {
    AtomicFile out(path);
    write_pbrt_file(out, groom, image_width, image_height);
    out.commit();
}

}  // namespace pelt
