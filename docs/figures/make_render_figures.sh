#!/usr/bin/env bash
# Renders the example documents with each shading model for docs/rendering.md (every light per
# hit: the least noise), then packs each example into its project, examples/NAME.pelt.
# Needs a Release build (scripts/build.sh).
set -euo pipefail
cd "$(dirname "$0")/../.."
cli=build/release/src/cli/pelt-cli
out=docs/images/render
spp=${SPP:-16}
mkdir -p "$out"
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
for doc in cat_regroomed dog_cushion portrait_moustache clay_sphere_fur; do
  for model in kajiya-kay marschner chiang; do
    $cli render "examples/$doc.json" -o "$tmp/$doc-$model.exr" --png "$out/$doc-$model.png" --spp "$spp" --model "$model" --light-sampling all
  done
done
echo "figures written to $out"
for doc in cat_regroomed dog_cushion portrait_moustache clay_sphere_fur; do
  $cli pack "examples/$doc.json" -o "examples/$doc.pelt" --picture-spp "$spp" --force
done
echo "projects written to examples/"
