// The artist's image edits without the app (pelt/image_edit.hpp): the brushes' effect on a plane,
// depth sculpting, GrabCut, the eyedropper and the embedded planes the document stores.
#include <catch2/catch.hpp>

#include <cmath>

#include "pelt/document.hpp"
#include "pelt/image_edit.hpp"
#include "pelt/image_io.hpp"

using namespace pelt;

TEST_CASE("Plane brushes paint, erase and move toward a value only under the brush", "[image_edit]") {
    Image m(64, 32, 1, 0.0f);
    paint_plane(m, {{10, 16}, {40, 16}}, 5.0f, PlaneBrush::Paint);
    CHECK(m.at(25, 16) == 1.0f);   // on the path
    CHECK(m.at(25, 11) == 1.0f);   // 4.5 px from it (pixel centres): inside the brush
    CHECK(m.at(25, 21) == 0.0f);   // 5.5 px: past the one-pixel soft edge
    CHECK(m.at(55, 16) == 0.0f);   // past its end
    Image soft(64, 32, 1, 0.0f);
    paint_plane(soft, {{10, 16.5f}, {40, 16.5f}}, 4.75f, PlaneBrush::Paint);
    CHECK(soft.at(25, 21) == Approx(0.25f));  // 5 px away: a quarter covered by the soft edge
    paint_plane(m, {{25, 16}}, 3.0f, PlaneBrush::Erase);
    CHECK(m.at(25, 16) == 0.0f);
    CHECK(m.at(12, 16) == 1.0f);
    Image map(64, 32, 1, 1.0f);
    paint_plane(map, {{32, 16}}, 4.0f, PlaneBrush::Toward, 0.25f);
    CHECK(map.at(32, 16) == Approx(0.25f));
    CHECK(map.at(2, 2) == 1.0f);
    // Hostile values change nothing and never crash.
    Image before = map;
    paint_plane(map, {{NAN, 3}}, 4.0f, PlaneBrush::Paint);
    paint_plane(map, {}, 4.0f, PlaneBrush::Paint);
    CHECK(map == before);
}

TEST_CASE("Sculpting raises, lowers and smooths the depth edits under the brush", "[image_edit]") {
    Image depth(80, 80, 1, 10.0f);
    Image edits;  // none yet: made the depth's size
    sculpt_depth(edits, depth, {{40, 40}}, 16.0f, SculptMode::Pull);
    REQUIRE(edits.same_size(depth));
    CHECK(edits.at(40, 40) == Approx(4.0f).margin(0.1));  // a quarter of the radius at the centre
    CHECK(edits.at(40, 60) == 0.0f);
    sculpt_depth(edits, depth, {{40, 40}}, 16.0f, SculptMode::Push);
    CHECK(std::abs(edits.at(40, 40)) < 1e-4f);
    // Smooth: a spike is pulled toward its surroundings.
    Image spiky = depth;
    spiky.at(40, 40) = 30.0f;
    Image e2;
    sculpt_depth(e2, spiky, {{40, 40}}, 12.0f, SculptMode::Smooth);
    CHECK(spiky.at(40, 40) + e2.at(40, 40) < 20.0f);
    CHECK(e2.at(5, 5) == 0.0f);
}

TEST_CASE("GrabCut cuts the object in the box out of its background", "[image_edit]") {
    const int w = 96, h = 72;
    Image photo(w, h, 4);
    auto inside = [](int x, int y) { return std::hypot(x - 48.0, y - 36.0) < 18.0; };
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            float* p = photo.pixel(x, y);
            const bool in = inside(x, y);
            const float n = 0.02f * float((x * 7 + y * 13) % 5);  // some texture
            p[0] = in ? 0.7f + n : 0.1f + n;
            p[1] = in ? 0.3f : 0.35f + n;
            p[2] = in ? 0.1f : 0.5f;
            p[3] = 1.0f;
        }
    const Image m = grabcut_matte(photo, 22, 12, 52, 48);
    REQUIRE(m.same_size(photo));
    int both = 0, either = 0;
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            const bool a = m.at(x, y) >= 0.5f, b = inside(x, y);
            both += a && b;
            either += a || b;
        }
    INFO("intersection over union " << double(both) / either);
    CHECK(double(both) / either > 0.9);
    CHECK(grabcut_matte(photo, 10, 10, 2, 2).empty());     // too small a box
    CHECK(grabcut_matte(photo, 0, 0, w, h).empty());       // the whole photo: no background to learn
    CHECK(grabcut_matte(photo, NAN, 0, 10, 10).empty());
}

TEST_CASE("The eyedropper takes the albedo the photo shows under the lights", "[image_edit]") {
    Image photo(8, 8, 4), shading(8, 8, 3, 0.8f);
    for (int y = 0; y < 8; ++y)
        for (int x = 0; x < 8; ++x) {
            float* p = photo.pixel(x, y);
            p[0] = 0.4f;
            p[1] = 0.2f;
            p[2] = 0.1f;
            p[3] = 1.0f;
        }
    const std::optional<Rgb> a = photo_albedo_at(photo, shading, 3.5f, 3.5f);
    REQUIRE(a);
    CHECK(a->r == Approx(0.5f));
    CHECK(a->g == Approx(0.25f));
    CHECK(!photo_albedo_at(photo, shading, -1, 3));
    CHECK(!photo_albedo_at(photo, shading, 3, 8));
    HairParams brush;
    brush.root_colour = {0.1f, 0.1f, 0.1f};
    brush.tip_colour = {0.2f, 0.2f, 0.2f};  // the root half as bright as the tip
    const HairParams p = with_picked_colour(brush, *a);
    CHECK(p.tip_colour.r == Approx(0.5f));
    CHECK(p.root_colour.r == Approx(0.25f));
    CHECK(p.photo_colour == 0.0f);
}

TEST_CASE("Embedded planes keep their values: 16-bit PNG mattes, float EXR depth edits", "[image_edit]") {
    Image plane(33, 17, 1);
    for (int y = 0; y < 17; ++y)
        for (int x = 0; x < 33; ++x) plane.at(x, y) = float(x * 17 + y) / float(33 * 17);
    const std::string png = embed_plane(plane, PlaneFormat::Png16);
    REQUIRE(is_embedded_image(png));
    const std::vector<unsigned char> pb = decode_embedded_image(png);
    const Image m = read_matte(ImageSource(pb, "matte.png"), 33, 17);
    float worst = 0;
    for (std::size_t i = 0; i < plane.pixel_count(); ++i) worst = std::max(worst, std::abs(m.data()[i] - plane.data()[i]));
    CHECK(worst <= 1.0f / 65535.0f);

    Image edits = plane;
    edits.at(3, 3) = -41.75f;  // depth edits go below zero and above one
    const std::string exr = embed_plane(edits, PlaneFormat::ExrZ);
    const std::vector<unsigned char> eb = decode_embedded_image(exr);
    CHECK(read_channel(ImageSource(eb, "edits.exr"), "Z") == edits);  // float: exact
}
