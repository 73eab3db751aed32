// Specular-highlight detection, so highlights stop becoming depth spikes (the extension the fur
// paper proposes for its depth stage).
#pragma once

#include "pelt/image.hpp"

namespace pelt {

struct HighlightSettings {
    // A pixel is compared with the local geometric mean luminance around it (a masked Gaussian
    // of log luminance). Ratios below `ratio_start` are not highlights; above `ratio_full` they
    // are entirely; in between the confidence falls smoothly.
    float ratio_start = 1.6f;
    float ratio_full = 2.6f;
    float scale_pct = 4.0f;  // sigma of the local reference, percent of image width
    float grow_pct = 0.4f;   // highlights are grown by this much (percent of width) to take their halo
    // Highlights must also be bright in absolute terms: at least this multiple of the log-average.
    float min_over_average = 1.2f;
};

// Per-pixel confidence in [0, 1]: 1 where luminance can be trusted as shape, 0 on highlights.
// `luminance` is linear luminance; `matte` (optional) limits the local reference to the region.
Image highlight_confidence(const Image& luminance, const Image* matte, const HighlightSettings& settings = {});

}  // namespace pelt
