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

# Fit once, render anywhere: prepare fits the whole picture once into a project, and every region
# task uses that fit (--require-prepared: none fits again), bit for bit the whole render.
expect_rc 0 "prepare" -- "$cli" prepare "$doc" --spp 2 -o "$tmp/prepared.pelt" --json
grep -q '"calibrated":true' "$tmp/out" && ok || bad "prepare did not calibrate: $(head -c 300 "$tmp/out")"
mkdir -p "$tmp/pparts"
bash "$scripts/farm-regions.sh" "$tmp/prepared.pelt" 2x2 "$tmp/pparts" --spp 2 --require-prepared --json >"$tmp/pjobs" 2>"$tmp/err" ||
    bad "farm-regions.sh (prepared): $(cat "$tmp/err")"
n=0
while IFS= read -r job; do
    n=$((n + 1))
    bash -c "$job" >"$tmp/out" 2>"$tmp/err" && ok || bad "prepared job $n ($job): $(cat "$tmp/err")"
    grep -q '"fit":"prepared"' "$tmp/out" && grep -q '"calibration_seconds":0.0' "$tmp/out" && ok ||
        bad "prepared job $n fitted again: $(head -c 400 "$tmp/out")"
done <"$tmp/pjobs"
assemble=$(bash "$scripts/farm-regions.sh" --assemble "$tmp/prepared.pelt" 2x2 "$tmp/pparts" "$tmp/passembled.exr") || bad "farm-regions.sh --assemble (prepared)"
bash -c "$assemble" >"$tmp/out" 2>&1 && ok || bad "assemble (prepared): $(cat "$tmp/out")"
idiff -fail 0 -warn 0 "$tmp/whole.exr" "$tmp/passembled.exr" >"$tmp/out" 2>&1 && ok ||
    bad "regions rendered from the prepared fit differ from the whole render: $(tail -n 12 "$tmp/out")"
# Without a fit, --require-prepared refuses (3, naming the document) and writes nothing.
expect_rc 3 "--require-prepared without a fit" -- "$cli" render "$doc" --spp 1 --require-prepared -o "$tmp/nofit.exr"
grep -q "dog_cushion.json" "$tmp/err" && grep -q "holds no prepared fit" "$tmp/err" && ok || bad "no fit: $(cat "$tmp/err")"
[ ! -e "$tmp/nofit.exr" ] && ok || bad "--require-prepared without a fit wrote an output"
# Other options than the fit's: refused with --require-prepared; without it, said on stderr and
# fitted again, the pixels those of the document rendered with the same options.
expect_rc 3 "--require-prepared with another model" -- "$cli" render "$tmp/prepared.pelt" --spp 1 --model chiang --require-prepared -o "$tmp/x.exr"
grep -q "made for other render options" "$tmp/err" && ok || bad "stale fit: $(cat "$tmp/err")"
expect_rc 0 "another model, fitted again" -- "$cli" render "$tmp/prepared.pelt" --spp 1 --model chiang -o "$tmp/chiang_p.exr" --json
grep -q "fitting the whole picture again" "$tmp/err" && ok || bad "a stale fit is not reported: $(cat "$tmp/err")"
grep -q '"fit":"fitted"' "$tmp/out" && ok || bad "a stale fit was used: $(head -c 300 "$tmp/out")"
expect_rc 0 "another model, the document" -- "$cli" render "$doc" --spp 1 --model chiang -o "$tmp/chiang.exr"
idiff -fail 0 -warn 0 "$tmp/chiang.exr" "$tmp/chiang_p.exr" >"$tmp/out" 2>&1 && ok || bad "refitted render differs: $(tail -n 5 "$tmp/out")"
# A damaged fit entry: refused, naming the project and the entry; the project is left as it was.
unzip -p "$tmp/prepared.pelt" data/cache/fit.bin >"$tmp/fit.bin"
head -c $(($(wc -c <"$tmp/fit.bin") / 2)) "$tmp/fit.bin" >"$tmp/half.bin"
replace_entry "$tmp/prepared.pelt" "$tmp/damaged.pelt" data/cache/fit.bin "$tmp/half.bin"
cp "$tmp/damaged.pelt" "$tmp/damaged_before.pelt"
expect_rc 3 "a damaged fit" -- "$cli" render "$tmp/damaged.pelt" --spp 1 -o "$tmp/damaged.exr"
grep -q "damaged.pelt" "$tmp/err" && grep -q "data/cache/fit.bin: " "$tmp/err" && ok || bad "damaged fit: $(cat "$tmp/err")"
cmp -s "$tmp/damaged.pelt" "$tmp/damaged_before.pelt" && ok || bad "rendering a damaged project changed it"
expect_rc 3 "validate a damaged fit" -- "$cli" validate "$tmp/damaged.pelt"
grep -q "data/cache/fit.bin" "$tmp/out" "$tmp/err" && ok || bad "validate does not name the damaged fit: $(cat "$tmp/out" "$tmp/err")"
expect_rc 0 "validate the prepared project" -- "$cli" validate "$tmp/prepared.pelt"
expect_rc 0 "info on the prepared project" -- "$cli" info "$tmp/prepared.pelt" --json
grep -q '"prepared_fit":"1-[0-9a-f]*"' "$tmp/out" && ok || bad "info does not show the fit: $(head -c 400 "$tmp/out")"
expect_rc 2 "prepare to a non-project" -- "$cli" prepare "$doc" -o "$tmp/prepared.json"
grep -q -- "--output" "$tmp/err" && ok || bad "prepare -o .json: $(cat "$tmp/err")"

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
