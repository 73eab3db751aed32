// The artist's edits of a document's images, as the app's tools make them and as the CLI and tests
// can make them: painting a matte, holdout or modulation map along a path, sculpting the depth,
// cutting a matte out of the photo with GrabCut, picking a colour from the photo, and encoding a
// plane as the image a document field embeds. No Qt, no files: images in, images (or bytes) out.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "pelt/document.hpp"
#include "pelt/image.hpp"

namespace pelt {

struct Point2 {
    float x = 0, y = 0;
};

// What a brush does to a one-channel plane where it covers it (coverage c in [0, 1], a round brush
// with a one-pixel soft edge): Paint raises the plane to at least c (a matte or holdout brush),
// Erase lowers it to at most 1 - c (their erasers), Toward moves it toward `value` by c (the
// length and density map brushes).
enum class PlaneBrush { Paint, Erase, Toward };

// The plane (1 channel) painted along the polyline through `points` (pixels) with a brush of
// `radius` pixels. Only the pixels within the brush change.
void paint_plane(Image& plane, const std::vector<Point2>& points, float radius, PlaneBrush mode, float value = 1.0f);

// Depth sculpting where the luminance assumption fails: Pull raises the surface under the brush (a
// quarter of the radius at its centre, per stroke, falling off as (1 - d^2/r^2)^2), Push lowers it,
// Smooth moves it 80 % of the way toward the depth averaged over half the brush (three box blurs).
// `edits` is the document's depth edits (an offset in pixels, the photo's size; zeros when there
// are none), changed in place; `depth` is the depth shown, with those edits in.
enum class SculptMode { Pull, Push, Smooth };
void sculpt_depth(Image& edits, const Image& depth, const std::vector<Point2>& points, float radius, SculptMode mode);

// The object inside the box (pixels, clipped to the photo) cut from its background by GrabCut
// (OpenCV's grabCut on the photo's sRGB values, `iterations` rounds), with a soft edge of about a
// pixel: a matte of the photo's size in [0, 1]. Empty when the box is under 4 x 4 pixels, covers
// the whole photo, or nothing in it was found to be foreground.
Image grabcut_matte(const Image& photo, float x, float y, float width, float height, int iterations = 5);

// The albedo the photo shows around pixel (x, y) (averaged over 3 x 3 pixels): the photo's colour
// (un-premultiplied) divided, per channel, by `shading` (the lights' diffuse shading, 3 or more
// channels), scaled down to keep its hue when above 1. Nothing off the photo.
std::optional<Rgb> photo_albedo_at(const Image& photo, const Image& shading, float x, float y);
// The eyedropper: `brush` with its tip colour `albedo`, its root as much darker than its tip as it
// was, and no colour taken from the photo (photo_colour 0).
HairParams with_picked_colour(const HairParams& brush, const Rgb& albedo);

// A one-channel plane as the image a document field embeds (a data: URI): a 16-bit grey PNG of
// the values as stored (mattes, holdouts, maps), or an EXR with one float channel Z (depth edits).
// Encoded in memory.
enum class PlaneFormat { Png16, ExrZ };
std::string embed_plane(const Image& plane, PlaneFormat format);

}  // namespace pelt
