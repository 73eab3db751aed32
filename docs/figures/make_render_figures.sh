#!/usr/bin/env bash
# Renders the example documents with each shading model for docs/rendering.md.
# Needs a Release build (scripts/build.sh) and ImageMagick's convert for the side-by-side strips.
set -euo pipefail
cd "$(dirname "$0")/../.."
cli=build/release/src/cli/pelt-cli
out=docs/images/render
spp=${SPP:-16}
mkdir -p "$out"
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
for doc in cat_regroomed dog_cushion portrait_moustache clay_sphere_fur; do
  for model in kajiya-kay marschner chiang; do
    $cli render "examples/$doc.json" -o "$tmp/$doc-$model.exr" --png "$out/$doc-$model.png" --spp "$spp" --model "$model"
  done
done
echo "figures written to $out"
