// USD text export of a groom (pelt/usd_export.hpp): the stage's metadata, the photo's camera and
// one BasisCurves prim per layer, written straight as .usda (no USD library is needed to write it).
#include "pelt/usd_export.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <vector>

#include "pelt/error.hpp"

namespace pelt {

namespace {

// A USD prim name: [A-Za-z_][A-Za-z0-9_]*.
std::string prim_name(std::size_t index, const std::string& layer_name) {
    std::string n = "layer_" + std::to_string(index);
    if (!layer_name.empty()) n += "_";
    for (unsigned char c : layer_name) n += std::isalnum(c) ? char(c) : '_';
    return n;
}

// A string as a USD string literal (double quotes, backslash escapes, no control characters).
std::string quoted(const std::string& s) {
    std::string out = "\"";
    for (unsigned char c : s) {
        if (c == '"' || c == '\\') out += '\\', out += char(c);
        else if (c == '\n') out += "\\n";
        else if (c < 0x20 || c == 0x7f) out += ' ';
        else out += char(c);
    }
    return out + "\"";
}

// One array attribute, its items written as they come, eight to a line.
class ArrayWriter {
public:
    ArrayWriter(std::FILE* f, const char* head) : f_(f) { std::fprintf(f_, "        %s = [", head); }
    template <class... A>
    void item(const char* fmt, A... args) {
        std::fputs(n_ == 0 ? "" : (n_ % 8 == 0 ? ",\n            " : ", "), f_);
        std::fprintf(f_, fmt, args...);
        ++n_;
    }
    // `interpolation`: the primvar's, or null for a plain attribute.
    void end(const char* interpolation = nullptr) {
        if (interpolation) std::fprintf(f_, "] (\n            interpolation = \"%s\"\n        )\n", interpolation);
        else std::fputs("]\n", f_);
    }

private:
    std::FILE* f_;
    std::size_t n_ = 0;
};

}  // namespace

void write_usd_file(AtomicFile& out, const Groom& g, const Document& doc, int W, int H, const UsdExportOptions& opt) {
    const std::string& path = out.target();
    if (!(opt.meters_per_unit > 0) || !std::isfinite(opt.meters_per_unit))
        throw UsageError(path + ": meters per unit must be a positive number");
    for (std::size_t h = 0; h < g.size(); ++h)
        if (g.layer[h] >= doc.layers.size())
            throw UsageError(path + ": hair " + std::to_string(h) + " belongs to layer " + std::to_string(g.layer[h]) +
                             ", which the document does not have");
    // About 40 bytes a control point (point, width, colour) and 60 a hair (counts, primvars).
    check_free_space(path, 4096 + 60 * std::uint64_t(g.size()) + 40 * std::uint64_t(g.points.size()));

    // The hairs of each layer, in groom order.
    std::vector<std::vector<std::uint32_t>> by_layer(doc.layers.size());
    for (std::size_t h = 0; h < g.size(); ++h) by_layer[g.layer[h]].push_back(std::uint32_t(h));
    float zmax = 0;
    for (const HairPoint& p : g.points) zmax = std::max(zmax, p.z);
    const double Hd = double(H);
    // Pelt's image space to the stage's: X = x, Y = H - y, Z = z.
    auto X = [](const HairPoint& p) { return double(p.x); };
    auto Y = [&](const HairPoint& p) { return Hd - double(p.y); };

    std::FILE* f = out.stream();
    std::fprintf(f,
                 "#usda 1.0\n(\n    defaultPrim = \"Pelt\"\n    doc = %s\n    metersPerUnit = %.9g\n    upAxis = \"Y\"\n)\n\n",
                 quoted("Pelt " PELT_VERSION " groom: " + std::to_string(g.size()) + " hairs over a " + std::to_string(W) + " x " +
                        std::to_string(H) + " photo, one unit a pixel (X right, Y up, Z toward the camera)")
                     .c_str(),
                 opt.meters_per_unit);
    std::fprintf(f, "def Xform \"Pelt\" (\n    kind = \"component\"\n)\n{\n");
    // The photo's camera: orthographic, looking down -Z from above the fur, its frustum the
    // plate (USD apertures are in tenths of a scene unit).
    const double distance = double(zmax) + 1000.0;
    std::fprintf(f,
                 "    def Camera \"PhotoCamera\"\n    {\n"
                 "        token projection = \"orthographic\"\n"
                 "        float horizontalAperture = %.9g\n"
                 "        float verticalAperture = %.9g\n"
                 "        float horizontalApertureOffset = 0\n"
                 "        float verticalApertureOffset = 0\n"
                 "        float2 clippingRange = (1, %.9g)\n"
                 "        string pelt:photo = %s\n"
                 "        int2 pelt:resolution = (%d, %d)\n"
                 "        double3 xformOp:translate = (%.9g, %.9g, %.9g)\n"
                 "        uniform token[] xformOpOrder = [\"xformOp:translate\"]\n    }\n",
                 10.0 * W, 10.0 * H, distance + 1000.0, quoted(opt.photo_name).c_str(), W, H, 0.5 * W, 0.5 * Hd, distance);

    for (std::size_t l = 0; l < doc.layers.size(); ++l) {
        const std::vector<std::uint32_t>& hairs = by_layer[l];
        if (hairs.empty()) continue;
        double lo[3] = {std::numeric_limits<double>::max(), std::numeric_limits<double>::max(), std::numeric_limits<double>::max()};
        double hi[3] = {-lo[0], -lo[1], -lo[2]};
        for (std::uint32_t h : hairs) {
            const std::size_t n = 3u * g.segments[h] + 1u;
            for (std::size_t i = 0; i < n; ++i) {
                const HairPoint& p = g.points[g.first[h] + i];
                const double v[3] = {X(p), Y(p), double(p.z)};
                for (int k = 0; k < 3; ++k) {
                    lo[k] = std::min(lo[k], v[k] - p.radius);
                    hi[k] = std::max(hi[k], v[k] + p.radius);
                }
            }
        }
        std::fprintf(f, "\n    def BasisCurves %s (\n        doc = %s\n    )\n    {\n", quoted(prim_name(l, doc.layers[l].name)).c_str(),
                     quoted("Layer " + std::to_string(l) + ": " + doc.layers[l].name).c_str());
        std::fprintf(f,
                     "        uniform token type = \"cubic\"\n        uniform token basis = \"bezier\"\n"
                     "        uniform token wrap = \"nonperiodic\"\n");
        {
            ArrayWriter a(f, "int[] curveVertexCounts");
            for (std::uint32_t h : hairs) a.item("%u", 3u * g.segments[h] + 1u);
            a.end();
        }
        std::fprintf(f, "        float3[] extent = [(%.9g, %.9g, %.9g), (%.9g, %.9g, %.9g)]\n", lo[0], lo[1], lo[2], hi[0], hi[1], hi[2]);
        // Per control point: the points, their widths (the diameter), their colour root to tip.
        {
            ArrayWriter a(f, "point3f[] points");
            for (std::uint32_t h : hairs)
                for (std::uint32_t i = 0; i < 3u * g.segments[h] + 1u; ++i) {
                    const HairPoint& p = g.points[g.first[h] + i];
                    a.item("(%.9g, %.9g, %.9g)", X(p), Y(p), double(p.z));
                }
            a.end();
        }
        {
            ArrayWriter a(f, "float[] widths");
            for (std::uint32_t h : hairs)
                for (std::uint32_t i = 0; i < 3u * g.segments[h] + 1u; ++i) a.item("%.6g", 2.0 * double(g.points[g.first[h] + i].radius));
            a.end("vertex");
        }
        {
            ArrayWriter a(f, "color3f[] primvars:displayColor");
            for (std::uint32_t h : hairs) {
                const Rgb rc = g.root_rgb(h), tc = g.tip_rgb(h);
                const std::uint32_t n = 3u * g.segments[h];
                for (std::uint32_t i = 0; i <= n; ++i) {
                    const float t = float(i) / float(n);  // the control point's share of the way to the tip
                    a.item("(%.5g, %.5g, %.5g)", double(rc.r + (tc.r - rc.r) * t), double(rc.g + (tc.g - rc.g) * t),
                           double(rc.b + (tc.b - rc.b) * t));
                }
            }
            a.end("vertex");
        }
        // Per strand.
        {
            ArrayWriter a(f, "float2[] primvars:pelt:rootPixel");
            for (std::uint32_t h : hairs) a.item("(%.9g, %.9g)", double(g.points[g.first[h]].x), double(g.points[g.first[h]].y));
            a.end("uniform");
        }
        {
            ArrayWriter a(f, "int[] primvars:pelt:layer");
            for (std::size_t i = 0; i < hairs.size(); ++i) a.item("%zu", l);
            a.end("uniform");
        }
        {
            ArrayWriter a(f, "float[] primvars:pelt:length");
            for (std::uint32_t h : hairs) a.item("%.6g", double(g.length(h)));
            a.end("uniform");
        }
        {
            ArrayWriter a(f, "int[] primvars:pelt:clumpId");
            for (std::uint32_t h : hairs) a.item("%d", int(hair_clump_id(doc, g, h)));
            a.end("uniform");
        }
        {
            ArrayWriter a(f, "int[] primvars:pelt:stroke");
            for (std::uint32_t h : hairs) a.item("%lld", g.source[h] == Groom::kFill ? -1ll : (long long)g.source[h]);
            a.end("uniform");
        }
        std::fprintf(f, "    }\n");
        if (std::ferror(f)) break;
    }
    std::fprintf(f, "}\n");
    if (std::ferror(f)) throw ProcessingError(path + ": cannot write: write error");
}

void write_usd_file(const std::string& path, const Groom& groom, const Document& doc, int width, int height,
                    const UsdExportOptions& options) {
    AtomicFile out(path);
    write_usd_file(out, groom, doc, width, height, options);
    out.commit();
}

}  // namespace pelt
