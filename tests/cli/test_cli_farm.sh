#!/usr/bin/env bash
# Rendering on a farm (docs/rendering.md): regions rendered apart and put together with oiiotool
# are the whole render, bit for bit; a region's EXR places its pixels in the whole picture.
# Usage: test_cli_farm.sh PELT_CLI EXAMPLES_DIR SCRIPTS_DIR
cli=$1 examples=$2 scripts=$3
source "$(dirname "$0")/lib.sh"
export PELT_CLI=$cli

# The dog cushion: fur that takes its colour from the photo (calibrated over the whole picture),
# dual scattering fitted over the whole picture, eight lights from the background.
doc=$examples/dog_cushion.json
expect_rc 0 "the whole render" -- "$cli" render "$doc" --spp 2 -o "$tmp/whole.exr"

# Four regions, as the recipe splits them, run as a farm would run them: each line a job.
mkdir -p "$tmp/parts"
bash "$scripts/farm-regions.sh" "$doc" 2x2 "$tmp/parts" --spp 2 >"$tmp/jobs" 2>"$tmp/err" || bad "farm-regions.sh: $(cat "$tmp/err")"
[ "$(wc -l <"$tmp/jobs")" -eq 4 ] && ok || bad "farm-regions.sh printed $(wc -l <"$tmp/jobs") commands, wanted 4"
n=0
while IFS= read -r job; do
    n=$((n + 1))
    bash -c "$job" >"$tmp/out" 2>"$tmp/err" && ok || bad "job $n ($job): $(cat "$tmp/err")"
done <"$tmp/jobs"
assemble=$(bash "$scripts/farm-regions.sh" --assemble "$doc" 2x2 "$tmp/parts" "$tmp/assembled.exr") || bad "farm-regions.sh --assemble"
bash -c "$assemble" >"$tmp/out" 2>&1 && ok || bad "assemble ($assemble): $(cat "$tmp/out")"
idiff -fail 0 -warn 0 "$tmp/whole.exr" "$tmp/assembled.exr" >"$tmp/out" 2>&1 && ok || bad "assembled regions differ from the whole render: $(tail -n 12 "$tmp/out")"
# Same channels, same types, one window.
[ "$(iinfo -v "$tmp/whole.exr" | sed -n 2p)" = "$(iinfo -v "$tmp/assembled.exr" | sed -n 2p)" ] && ok || bad "channels differ: $(iinfo -v "$tmp/assembled.exr" | sed -n 2p)"

# A region that cuts the render's tiles anywhere: its data window is where it lies, its display
# window the whole picture, its pixels the whole render's.
expect_rc 0 "an odd region" -- "$cli" render "$doc" --spp 2 --region 37,51,101,77 -o "$tmp/odd.exr" --png "$tmp/odd.png" --json
grep -q '"region":{"height":77,"width":101,"x":37,"y":51}' "$tmp/out" && ok || bad "--json does not report the region: $(head -c 300 "$tmp/out")"
info=$(oiiotool --info -v "$tmp/odd.exr")
grep -q "pixel data origin: x=37, y=51" <<<"$info" && ok || bad "the odd region's data window: $info"
grep -q "full/display size: 512 x 512" <<<"$info" && ok || bad "the odd region's display window: $info"
grep -q "101 x  *77" <<<"$(iinfo "$tmp/odd.exr")" && ok || bad "the odd region's size: $(iinfo "$tmp/odd.exr")"
grep -q "101 x  *77" <<<"$(iinfo "$tmp/odd.png")" && ok || bad "the odd region's PNG: $(iinfo "$tmp/odd.png")"
oiiotool "$tmp/whole.exr" --crop 101x77+37+51 -o "$tmp/whole_cut.exr" >"$tmp/out" 2>&1 || bad "oiiotool --crop: $(cat "$tmp/out")"
idiff -fail 0 -warn 0 "$tmp/whole_cut.exr" "$tmp/odd.exr" >"$tmp/out" 2>&1 && ok || bad "the odd region differs from the whole render there: $(tail -n 12 "$tmp/out")"

# Regions that are not regions: a usage error (2) that says what is wrong, and nothing written.
for r in "1,2,3" "0,0,0,10" "-1,0,10,10" "a,b,c,d" "0,0,10,10,5" "500,0,13,10" "0,0,512,513"; do
    expect_rc 2 "--region $r" -- "$cli" render "$doc" --spp 1 --region "$r" -o "$tmp/bad.exr"
    grep -q -- "--region" "$tmp/err" && ok || bad "--region $r: the message does not name the option: $(cat "$tmp/err")"
    [ ! -e "$tmp/bad.exr" ] && ok || bad "--region $r wrote an output"
done
grep -q "512x512" "$tmp/err" && ok || bad "a region outside the photo: the message does not give its size: $(cat "$tmp/err")"
expect_rc 2 "a bad grid" -- bash "$scripts/farm-regions.sh" "$doc" 0x3 "$tmp/parts"
expect_rc 2 "more columns than pixels" -- bash "$scripts/farm-regions.sh" "$doc" 513x1 "$tmp/parts"
expect_rc 3 "a missing document" -- bash "$scripts/farm-regions.sh" "$tmp/none.json" 2x2 "$tmp/parts"
finish
