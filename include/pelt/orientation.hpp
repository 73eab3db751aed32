// The fur's orientation field, read from the photo itself: which way the visible strands run at
// each pixel and how sure that is. A structure tensor (Bigun and Granlund 1987; Kass and Witkin
// 1987) of the photo's sRGB luma at the strands' scale: strands are thin, so across them the luma
// changes and along them it does not; the tensor's minor eigenvector runs along the strands and its
// coherence, (l1 - l2) / (l1 + l2), says how much one direction dominates (1: parallel strands, 0:
// no direction: flat colour or noise).
//
// A tensor gives an axis, not a direction: a strand seen at 30 degrees might run root to tip either
// way. The sign is resolved toward a preferred direction: gravity (down the picture), turned toward
// the matte's outward direction near its edge (fur runs off a silhouette, root inside, tip out), as
// a groomer would assume without other evidence. A stroke resolves it along its own direction
// (groom.cpp: photo_direction).
#pragma once

#include "pelt/image.hpp"

namespace pelt {

struct OrientationOptions {
    float gradient_sigma = 1.0f;  // px: the luma smoothed by this before its gradients (0: none)
    // px: the tensor averaged over a Gaussian window of this sigma; 0: 0.5 % of the photo's shorter
    // side, at least 2.5 px (2.56 px on 512 x 512: the strands' scale in a photo of a whole
    // animal; a window of 4 px or more smooths over the strands' own turns, 1.5 px follows their
    // noise: docs/fidelity.md).
    float window_sigma = 0.0f;
    // The sign's preference: gravity in image space (x right, y down) ...
    float gravity_x = 0.0f, gravity_y = 1.0f;
    // ... turned toward the matte's outward direction within this share of the picture's shorter
    // side of its edge (weight exp(-d / (edge_share * side)), twice gravity's at the edge).
    float edge_share = 0.04f;
};

struct OrientationField {
    Image direction;  // 2 channels: a unit vector along the strands, root to tip (x right, y down)
    Image coherence;  // 1 channel in [0, 1]: the confidence of that direction
};

// `photo`: linear RGB(A). `matte` (optional, one channel, the photo's size): the tensor is averaged
// over the matte's pixels only (normalized convolution), so edges of the background do not steer
// the fur, and its edge gives the outward direction. Outside the matte the field is 0.
OrientationField estimate_orientation(const Image& photo, const Image* matte = nullptr, const OrientationOptions& options = {});

// The field as a picture (linear RGBA, opaque): hue the direction (red points right, yellow-green
// down, cyan left, blue-violet up), brightness the coherence; black where the field is empty.
Image orientation_picture(const OrientationField& field);

// The structure tensor's axis and coherence of a one-channel image (no sign resolution): for the
// statistics of docs/fidelity.md. `axis` gets 2 channels (cos, sin of the strands' angle, the
// angle in [0, 180) degrees), `coherence` 1. Gradients by 3 x 3 Sobel after `gradient_sigma`.
void structure_tensor_axis(const Image& luma, float gradient_sigma, float window_sigma, Image& axis, Image& coherence,
                           const Image* mask = nullptr);

}  // namespace pelt
