#!/usr/bin/env bash
# Quick start: installs the dependencies, builds Release and runs Pelt on a bundled example photo.
# With a display it opens the app on the photo; without one it writes the photo's depth outputs.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
bash scripts/build.sh
example=examples/cat_chelsea.png
if [ -n "${DISPLAY:-}${WAYLAND_DISPLAY:-}" ]; then
  echo "pelt: opening $example in the app"
  exec build/release/src/app/pelt "$example"
fi
mkdir -p out
build/release/src/cli/pelt-cli depth "$example" -o out/cat_depth.exr \
  --shaded out/cat_depth_shaded.png --skewed out/cat_depth_skewed.png
echo "pelt: no display, so the depth of $example was written to:"
echo "  out/cat_depth.exr         depth map (one float channel Z, pixels)"
echo "  out/cat_depth_shaded.png  the depth as a lit surface"
echo "  out/cat_depth_skewed.png  the surface seen from a skewed angle"
