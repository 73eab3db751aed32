#!/usr/bin/env bash
# pelt-cli depth end to end: outputs, --json, --help and the documented exit codes.
# Usage: test_cli_depth.sh PELT_CLI EXAMPLES_DIR TEST_DATA_DIR
set -u
cli=$1; examples=$2; data=$3
source "$(dirname "$0")/lib.sh"

cat="$examples/cat_chelsea.png"
expect_rc 0 "depth of the cat" -- "$cli" depth "$cat" -o "$tmp/d.exr" --shaded "$tmp/s.png" --skewed "$tmp/k.png" --json
for f in d.exr s.png k.png; do [ -s "$tmp/$f" ] && ok || bad "missing output $f"; done
grep -q '"width":451' "$tmp/out" && grep -q '"height":300' "$tmp/out" && grep -q '"seconds":' "$tmp/out" && ok || bad "--json lacks width/height/seconds: $(cat "$tmp/out")"
python3 - "$tmp/out" <<'PY' && ok || bad "--json is not one JSON object"
import json, sys
j = json.load(open(sys.argv[1]))
assert j["width"] == 451 and j["height"] == 300 and j["seconds"] > 0
PY
# The EXR holds exactly one float channel named Z.
if command -v oiiotool >/dev/null; then
  info=$(oiiotool --info -v "$tmp/d.exr")
  echo "$info" | grep -q "channel list: Z" && echo "$info" | grep -q "451 x  300, 1 channel, float" && ok || bad "depth EXR channels: $info"
fi
# Matte, flags.
"$cli" depth "$cat" -o "$tmp/m.exr" >/dev/null 2>&1
expect_rc 0 "all flags" -- "$cli" depth "$cat" -o "$tmp/d2.exr" --sigma-spatial 2 --sigma-intensity 30 --multiplier 0.2 --reshape 2 --suppress-highlights --threads 1
# Colour highlight suppression: the coffee cup's whole picture is not one colour (left as it is,
# and said so); its red saucer alone, under a matte, is split into colour and highlight.
cup="$examples/coffee_cup.png"
expect_rc 0 "colour suppression, the whole cup" -- "$cli" depth "$cup" -o "$tmp/c1.exr" --highlight-method colour --json
python3 - "$tmp/out" <<'PY' && ok || bad "colour suppression, whole: $(cat "$tmp/out")"
import json, sys
h = json.load(open(sys.argv[1]))["highlights"]
assert h["method"] == "colour" and h["separated"] is False and h["residual"] > 0.1 and h["specular_share"] == 0, h
PY
# The saucer's matte: where red is more than 2.2 times green and blue.
oiiotool "$cup" --ch G "$cup" --ch B --max --mulc 2.2 -o "$tmp/gb.exr" >/dev/null 2>&1 &&
  oiiotool "$cup" --ch R "$tmp/gb.exr" --sub --mulc 1000 --clamp:min=0:max=1 -d uint8 -o "$tmp/saucer.png" >/dev/null 2>&1 ||
  bad "oiiotool could not make the saucer's matte"
if [ -s "$tmp/saucer.png" ]; then
  expect_rc 0 "colour suppression, the saucer" -- "$cli" depth "$cup" --matte "$tmp/saucer.png" -o "$tmp/c2.exr" --highlight-method colour --json
  python3 - "$tmp/out" <<'PY' && ok || bad "colour suppression, saucer: $(cat "$tmp/out")"
import json, sys
h = json.load(open(sys.argv[1]))["highlights"]
assert h["separated"] is True and h["residual"] < 0.1 and 0 < h["specular_share"] < 0.5, h
r, g, b = h["colour"]
assert r > 0.6 and g < 0.2 and b < 0.2, h  # red
PY
fi
expect_rc 2 "an unknown highlight method" -- "$cli" depth "$cat" -o "$tmp/x.exr" --highlight-method chroma
# Exit codes: 3 bad input file, 2 usage, 0 help.
expect_rc 3 "missing input" -- "$cli" depth "$tmp/none.png" -o "$tmp/x.exr"
grep -q "none.png: file not found" "$tmp/err" && ok || bad "missing-file message: $(cat "$tmp/err")"
head -c 3000 "$cat" > "$tmp/cut.png"
expect_rc 3 "truncated input" -- "$cli" depth "$tmp/cut.png" -o "$tmp/x.exr"
grep -q "cut.png: corrupt or truncated" "$tmp/err" && ok || bad "truncated message: $(cat "$tmp/err")"
expect_rc 3 "matte of the wrong size" -- "$cli" depth "$cat" --matte "$data/matcap_sphere_clay.exr" -o "$tmp/x.exr"
grep -q "matte is 512x512 but the photo is 451x300" "$tmp/err" && ok || bad "matte message: $(cat "$tmp/err")"
expect_rc 3 "over the pixel limit" -- "$cli" depth "$cat" -o "$tmp/x.exr" --max-megapixels 0.1
expect_rc 2 "no output" -- "$cli" depth "$cat"
expect_rc 2 "unknown flag" -- "$cli" depth "$cat" -o "$tmp/x.exr" --bogus
expect_rc 2 "negative sigma" -- "$cli" depth "$cat" -o "$tmp/x.exr" --sigma-spatial -3
expect_rc 2 "not a number" -- "$cli" depth "$cat" -o "$tmp/x.exr" --multiplier abc
expect_rc 2 "output not EXR" -- "$cli" depth "$cat" -o "$tmp/x.png"
expect_rc 2 "no subcommand" -- "$cli"
# A missing output folder is refused before any work, as a usage error.
expect_rc 2 "unwritable output" -- "$cli" depth "$cat" -o "$tmp/no/such/dir/x.exr"
grep -q "does not exist" "$tmp/err" && ok || bad "missing output folder: $(cat "$tmp/err")"
[ ! -e "$tmp/x.exr" ] && ok || bad "a failed run left an output"
expect_rc 0 "help" -- "$cli" --help
grep -q "depth" "$tmp/out" && ok || bad "--help does not list depth"
expect_rc 0 "depth help" -- "$cli" depth --help
for flag in --matte --sigma-spatial --sigma-intensity --multiplier --reshape --suppress-highlights --highlight-method --shaded --skewed --threads --json; do
  grep -q -- "$flag" "$tmp/out" && ok || bad "depth --help lacks $flag"
done
grep -q "1.2" "$tmp/out" && grep -q "16.8" "$tmp/out" && grep -q "0.35" "$tmp/out" && ok || bad "depth --help lacks defaults"
finish
