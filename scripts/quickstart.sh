#!/usr/bin/env bash
# Quick start: installs the dependencies, builds Release and runs Pelt on a bundled example project.
# With a display it opens the project in the app; without one it renders it (EXR and PNG).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
bash scripts/build.sh
example=examples/cat_regroomed.pelt
if [ -n "${DISPLAY:-}${WAYLAND_DISPLAY:-}" ]; then
  echo "pelt: opening $example in the app"
  exec build/release/src/app/pelt "$example"
fi
mkdir -p out
build/release/src/cli/pelt-cli render "$example" -o out/cat_regroomed.exr --png out/cat_regroomed.png --progress
echo "pelt: no display, so $example was rendered to:"
echo "  out/cat_regroomed.exr  composite R,G,B,A, fur.R/G/B/A, depth.Z, shadow.Y (linear light)"
echo "  out/cat_regroomed.png  the composite, sRGB"
