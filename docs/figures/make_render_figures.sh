#!/usr/bin/env bash
# Renders the example documents with each shading model for docs/rendering.md (every light per
# hit: the least noise), then packs each example into its project, examples/NAME.pelt, its
# layer pictures rendered alike. Samples per pixel: each document's own (render.samples_per_pixel:
# 64 for the photos' sparse strands, 16 for the dense fur ball), or SPP for all.
# Needs a Release build (scripts/build.sh).
set -euo pipefail
cd "$(dirname "$0")/../.."
cli=build/release/src/cli/pelt-cli
out=docs/images/render
mkdir -p "$out"
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
doc_spp() {  # the document's samples per pixel, or SPP
  if [ -n "${SPP:-}" ]; then echo "$SPP"; return; fi
  python3 -c 'import json, sys; print(json.load(open(sys.argv[1])).get("render", {}).get("samples_per_pixel", 16))' "$1"
}
for doc in cat_regroomed dog_cushion portrait_moustache clay_sphere_fur; do
  spp=$(doc_spp "examples/$doc.json")
  for model in kajiya-kay marschner chiang; do
    $cli render "examples/$doc.json" -o "$tmp/$doc-$model.exr" --png "$out/$doc-$model.png" --spp "$spp" --model "$model" --light-sampling all
  done
done
echo "figures written to $out"
for doc in cat_regroomed dog_cushion portrait_moustache clay_sphere_fur; do
  $cli pack "examples/$doc.json" -o "examples/$doc.pelt" --picture-spp "$(doc_spp "examples/$doc.json")" --force
done
echo "projects written to examples/"
