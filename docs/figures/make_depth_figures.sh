#!/usr/bin/env bash
# Regenerates the pictures of docs/depth.md and the README from the bundled examples.
# Needs a Release build (scripts/build.sh) and ImageMagick's montage (apt-get install imagemagick).
set -euo pipefail
cd "$(dirname "$0")/../.."
cli=build/release/src/cli/pelt-cli
out=docs/images
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
mkdir -p "$out"

# The cat with the default settings (README).
$cli depth examples/cat_chelsea.png -o "$tmp/cat.exr" --shaded "$out/cat_shaded.png" --skewed "$out/cat_skewed.png"

# One parameter at a time, shaded views.
sweep() {  # sweep NAME FLAG VALUE...
  local name=$1 flag=$2; shift 2
  local tiles=()
  for v in "$@"; do
    $cli depth examples/cat_chelsea.png -o "$tmp/x.exr" "$flag" "$v" --shaded "$tmp/$name-$v.png" >/dev/null
    tiles+=(-label "$flag $v" "$tmp/$name-$v.png")
  done
  montage "${tiles[@]}" -tile "$#x1" -geometry 300x200+4+4 -pointsize 16 -depth 8 -background '#202020' -fill white "$out/cat_$name.png"
}
sweep spatial --sigma-spatial 0.4 1.2 4
sweep intensity --sigma-intensity 5 16.8 60
sweep reshape --reshape 0 1 3

# Relief in the skewed view: multiplier.
tiles=()
for m in 0.15 0.35 0.7; do
  $cli depth examples/cat_chelsea.png -o "$tmp/x.exr" --multiplier $m --skewed "$tmp/m-$m.png" >/dev/null
  tiles+=(-label "--multiplier $m" "$tmp/m-$m.png")
done
montage "${tiles[@]}" -tile 3x1 -geometry 300x200+4+4 -pointsize 16 -depth 8 -background '#202020' -fill white "$out/cat_multiplier.png"

# Specular highlights: the coffee cup without and with suppression.
$cli depth examples/coffee_cup.png -o "$tmp/c0.exr" --shaded "$tmp/c0s.png" --skewed "$tmp/c0k.png" >/dev/null
$cli depth examples/coffee_cup.png -o "$tmp/c1.exr" --suppress-highlights --shaded "$tmp/c1s.png" --skewed "$tmp/c1k.png" >/dev/null
montage -label photo examples/coffee_cup.png -label "shaded, off" "$tmp/c0s.png" -label "skewed, off" "$tmp/c0k.png" \
        -label "" null: -label "shaded, --suppress-highlights" "$tmp/c1s.png" -label "skewed, --suppress-highlights" "$tmp/c1k.png" \
        -tile 3x2 -geometry 300x200+4+4 -pointsize 16 -depth 8 -background '#202020' -fill white "$out/coffee_highlights.png"

# The clay matcap sphere: a real render lit from the upper left.
oiiotool tests/data/matcap_sphere_clay.exr --colorconvert linear sRGB -o "$tmp/clay.png"
$cli depth tests/data/matcap_sphere_clay.exr -o "$tmp/clay.exr" --shaded "$tmp/clay_s.png" --skewed "$tmp/clay_k.png" >/dev/null
$cli depth tests/data/matcap_sphere_clay.exr -o "$tmp/clay25.exr" --boundary 25 --shaded "$tmp/clay25_s.png" >/dev/null
montage -label "render" "$tmp/clay.png" -label "shaded depth" "$tmp/clay_s.png" -label "skewed depth" "$tmp/clay_k.png" \
        -tile 3x1 -geometry 256x256+4+4 -pointsize 16 -depth 8 -background '#202020' -fill white "$out/clay_sphere.png"
echo "figures written to $out"
