// Meshes for the evaluation (pelt/mesh.hpp): OFF and OBJ reading with their errors, and the
// orthographic render with its ground-truth depth.
#include <catch2/catch.hpp>

#include <fstream>

#include "pelt/error.hpp"
#include "pelt/depth.hpp"
#include "pelt/evaluation.hpp"
#include "pelt/mesh.hpp"
#include "test_support.hpp"

using namespace pelt;

namespace {
std::string write_text(pelt::test::TempDir& tmp, const std::string& name, const std::string& text) {
    std::ofstream(tmp.path(name)) << text;
    return tmp.path(name);
}
// The bunny, and a small view of it for quick renders.
Mesh bunny_mesh() { return read_mesh(std::string(PELT_TEST_DATA) + "/mesh_bunny.off"); }
MeshView small_view(int size, int samples) {
    MeshView view;
    view.size = size;
    view.samples = samples;
    return view;
}

std::string refusal(const std::string& path) {
    try {
        read_mesh(path);
    } catch (const InputError& e) {
        return e.what();
    }
    return "";
}
}  // namespace

TEST_CASE("Meshes are read from OFF and OBJ, and bad ones refused with the file and line", "[mesh]") {
    const Mesh bunny = bunny_mesh();
    CHECK(bunny.vertices.size() == 1839);
    CHECK(bunny.triangles.size() == 3674);

    pelt::test::TempDir tmp;
    // A quad as two triangles, a negative (relative) index, texture and normal indices ignored.
    const Mesh obj = read_mesh(write_text(tmp, "q.obj",
                                          "# a square\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\n"
                                          "f 1/1 2/1 3/1 4/1\nf -4//1 -3//1 -2//1\n"));
    CHECK(obj.vertices.size() == 4);
    REQUIRE(obj.triangles.size() == 3);
    CHECK(obj.triangles[1] == std::array<std::uint32_t, 3>{0, 2, 3});
    CHECK(obj.triangles[2] == std::array<std::uint32_t, 3>{0, 1, 2});

    std::string why = refusal(write_text(tmp, "bad.obj", "v 0 0 0\nv 1 0 0\nf 1 2 7\n"));
    CHECK(why.find("bad.obj") != std::string::npos);
    CHECK(why.find("line 3") != std::string::npos);
    why = refusal(write_text(tmp, "nan.off", "OFF\n3 1 0\n0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n"));
    CHECK(why.find("line 4") != std::string::npos);
    CHECK(!refusal(write_text(tmp, "short.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n")).empty());
    CHECK(!refusal(write_text(tmp, "huge.off", "OFF\n3 99999999999 0\n")).empty());
    CHECK(refusal(write_text(tmp, "x.ply", "ply\n")).find("not an OFF or OBJ") != std::string::npos);
    CHECK(refusal(tmp.path("missing.off")).find("missing.off") != std::string::npos);
}

TEST_CASE("A mesh renders with its silhouette and ground-truth depth, and highlights only add light", "[mesh]") {
    const Mesh bunny = bunny_mesh();
    const MeshView view = small_view(128, 2);
    const MeshPicture lambert = render_mesh(bunny, Material::Lambert, view);
    const MeshPicture blinn = render_mesh(bunny, Material::Blinn, view);
    const MeshPicture phong = render_mesh(bunny, Material::Phong, view);
    std::size_t inside = 0, brighter_b = 0, brighter_p = 0;
    float top = 0;
    for (std::size_t i = 0; i < lambert.matte.pixel_count(); ++i) {
        if (lambert.matte.data()[i] == 0) {
            REQUIRE(lambert.depth.data()[i] == 0.0f);
            continue;
        }
        ++inside;
        top = std::max(top, lambert.depth.data()[i]);
        const float l = lambert.colour.data()[4 * i], b = blinn.colour.data()[4 * i], p = phong.colour.data()[4 * i];
        REQUIRE(b >= l - 1e-6f);
        REQUIRE(p >= l - 1e-6f);
        brighter_b += b > l + 0.05f;
        brighter_p += p > l + 0.05f;
    }
    CAPTURE(inside, top, brighter_b, brighter_p);
    CHECK(inside > 0.2 * 128 * 128);         // the bunny fills a good part of the frame
    CHECK(top > 20.0f);                      // a body, in picture pixels toward the viewer
    CHECK(top < 128.0f);
    CHECK(brighter_b > 50);                  // highlights
    CHECK(brighter_p > 50);
    CHECK(lambert.depth == render_mesh(bunny, Material::Lambert, view).depth);  // deterministic
}

// Issue 14: a bas-relief of a mesh (MeshView::relief, pelt-cli evaluate --relief) has the same
// silhouette, its true depth scaled, and flatter shading.
TEST_CASE("A mesh's bas-relief keeps its silhouette, scales its true depth and flattens its shading", "[mesh]") {
    const Mesh bunny = bunny_mesh();
    MeshView view = small_view(128, 2);
    const MeshPicture full = render_mesh(bunny, Material::Lambert, view);
    view.relief = 0.5f;
    const MeshPicture half = render_mesh(bunny, Material::Lambert, view);
    CHECK(half.matte == full.matte);
    double worst = 0, sf = 0, sf2 = 0, sh = 0, sh2 = 0;
    std::size_t n = 0;
    for (std::size_t i = 0; i < full.matte.pixel_count(); ++i) {
        if (full.matte.data()[i] == 0) continue;
        worst = std::max(worst, double(std::fabs(half.depth.data()[i] - 0.5f * full.depth.data()[i])));
        const double f = full.colour.data()[4 * i], h = half.colour.data()[4 * i];
        sf += f, sf2 += f * f, sh += h, sh2 += h * h;
        ++n;
    }
    REQUIRE(n > 1000);
    const double var_full = sf2 / n - (sf / n) * (sf / n), var_half = sh2 / n - (sh / n) * (sh / n);
    CAPTURE(worst, var_full, var_half);
    CHECK(worst < 0.25);                 // pixels: half the depth everywhere
    CHECK(var_half < 0.8 * var_full);    // flatter normals: less variation of the shading
    view.relief = 0.0f;
    CHECK_THROWS_WITH(render_mesh(bunny, Material::Lambert, view), Catch::Contains("relief"));
}

TEST_CASE("The best depth settings fit the mesh's true depth at least as well as the paper's", "[mesh][evaluation]") {
    const MeshPicture pic = render_mesh(bunny_mesh(), Material::Lambert, small_view(96, 1));
    const DepthSettings same = paper_same_settings();
    const double e_same = masked_rmse(estimate_depth(pic.colour, &pic.matte, same).depth, pic.depth, pic.matte, true);
    double e_best = 0;
    const DepthSettings best = best_depth_settings(pic.colour, pic.matte, pic.depth, same, 1, &e_best);
    CAPTURE(e_same, e_best, best.sigma_spatial_pct, best.sigma_intensity_pct, best.multiplier, best.reshape);
    CHECK(e_best <= e_same);
    CHECK(e_best == Approx(masked_rmse(estimate_depth(pic.colour, &pic.matte, best).depth, pic.depth, pic.matte, true)));
    CHECK(masked_rmse(pic.depth, pic.depth, pic.matte) == 0.0);
    // Aligned: a constant offset (what an orthographic view cannot see) is no error; a scale is.
    Image raised = pic.depth, scaled = pic.depth;
    for (std::size_t i = 0; i < raised.pixel_count(); ++i) {
        raised.data()[i] += 40.0f;
        scaled.data()[i] *= 0.9f;
    }
    CHECK(masked_rmse(raised, pic.depth, pic.matte) == Approx(40.0).epsilon(1e-6));
    CHECK(masked_rmse(raised, pic.depth, pic.matte, true) == Approx(0.0).margin(1e-4));
    CHECK(masked_rmse(scaled, pic.depth, pic.matte, true) > 0.5);  // a 96 px bunny: relief about 60 px
}

// Issue 14 ("beat the paper"): colour highlight suppression splits a one-coloured dielectric's
// picture into its diffuse colour and its white highlight (the dichromatic model), so Blinn's
// and Phong's pictures give Lambertian's depth, broad highlights included; a grey object, or a
// region of several colours, is left as it is.
TEST_CASE("Colour highlight suppression recovers the diffuse shading of a one-coloured glossy mesh", "[mesh][highlights]") {
    const Mesh bunny = bunny_mesh();
    MeshView view = small_view(96, 2);
    view.light = {0.0f, 0.0f, 1.0f};  // a frontal light: the highlight is broad, and local detection finds nothing
    view.relief = 0.25f;
    view.tint = {0.85f, 0.55f, 0.35f};
    view.specular = 0.6f;
    const MeshPicture lambert = render_mesh(bunny, Material::Lambert, view);
    const MeshPicture blinn = render_mesh(bunny, Material::Blinn, view);
    const DiffuseSplit split = diffuse_luminance(blinn.colour, &blinn.matte);
    REQUIRE(split.separated);
    CHECK(split.colour[0] == Approx(0.85 / 1.75).margin(1e-3));
    CHECK(split.colour[2] == Approx(0.35 / 1.75).margin(1e-3));
    CHECK(split.residual < 1e-3f);
    CHECK(split.specular_share > 0.05);  // a glossy picture
    const Image plain = luminance(lambert.colour);
    double worst = 0;
    for (std::size_t i = 0; i < plain.pixel_count(); ++i)
        if (lambert.matte.data()[i] >= 0.5f) worst = std::max(worst, double(std::fabs(split.luminance.data()[i] - plain.data()[i])));
    CHECK(worst < 2e-3);  // Lambertian's luminance, to rounding
    CHECK(diffuse_luminance(lambert.colour, &lambert.matte).specular_share < 1e-3);

    DepthSettings colour = paper_same_settings();
    colour.suppress_highlights = true;
    colour.highlights.method = HighlightMethod::Colour;
    DepthSettings local = colour;
    local.highlights.method = HighlightMethod::Local;
    const double e_lambert = masked_rmse(estimate_depth(lambert.colour, &lambert.matte, paper_same_settings()).depth, lambert.depth, lambert.matte, true);
    const double e_plain = masked_rmse(estimate_depth(blinn.colour, &blinn.matte, paper_same_settings()).depth, blinn.depth, blinn.matte, true);
    const double e_local = masked_rmse(estimate_depth(blinn.colour, &blinn.matte, local).depth, blinn.depth, blinn.matte, true);
    const double e_colour = masked_rmse(estimate_depth(blinn.colour, &blinn.matte, colour).depth, blinn.depth, blinn.matte, true);
    CAPTURE(e_lambert, e_plain, e_local, e_colour);
    CHECK(e_plain > e_lambert + 0.5);                   // the highlight costs depth
    CHECK(e_local == Approx(e_plain).margin(0.05));      // a broad highlight is not local
    CHECK(e_colour == Approx(e_lambert).margin(0.05));   // colour suppression gives it all back

    // Grey: nothing to separate by. Two colours side by side: not one object's.
    view.tint = {1.0f, 1.0f, 1.0f};
    const MeshPicture grey = render_mesh(bunny, Material::Blinn, view);
    const DiffuseSplit g = diffuse_luminance(grey.colour, &grey.matte);
    CHECK_FALSE(g.separated);
    CHECK(g.luminance == luminance(grey.colour));
    Image two = blinn.colour;
    for (int y = 0; y < two.height(); ++y)
        for (int x = 0; x < two.width() / 2; ++x) std::swap(two.at(x, y, 0), two.at(x, y, 2));
    const DiffuseSplit t = diffuse_luminance(two, &blinn.matte);
    CHECK(t.residual > kMaxResidual);
    CHECK_FALSE(t.separated);
    CHECK(t.luminance == luminance(two));
}
