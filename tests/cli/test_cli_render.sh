#!/usr/bin/env bash
# pelt-cli render end to end: EXR layers, PNG, --json, Ctrl-C, and exit codes.
# Usage: test_cli_render.sh PELT_CLI EXAMPLES_DIR
set -u
cli=$1; examples=$2
source "$(dirname "$0")/lib.sh"

cp "$examples/cat_chelsea.png" "$tmp/cat.png"
cat > "$tmp/doc.json" <<'JSON'
{
  "format": "pelt-document", "version": "1.0", "photo": "cat.png",
  "layers": [{"name": "Painted", "mode": "strokes", "strokes": [
    {"tool": "grow", "radius": 14, "seed": 5, "points": [[100, 100, 1], [200, 120, 1]], "params": {"length": 10, "density": 0.5}}
  ]}]
}
JSON
expect_rc 0 "render to EXR and PNG" -- "$cli" render "$tmp/doc.json" -o "$tmp/r.exr" --png "$tmp/r.png" --spp 2 --json
python3 - "$tmp/out" <<'PY' && ok || bad "render --json: $(cat "$tmp/out")"
import json, sys
j = json.load(open(sys.argv[1]))
for k in ("width", "height", "spp", "hairs", "seconds", "rays", "rays_per_second", "peak_memory_bytes"):
    assert k in j, k
assert j["width"] == 451 and j["height"] == 300 and j["spp"] == 2 and j["hairs"] > 100 and j["rays"] > 0
PY
[ -s "$tmp/r.png" ] && ok || bad "no PNG"
if command -v oiiotool >/dev/null; then
  info=$(oiiotool --info -v "$tmp/r.exr")
  for ch in R G B A fur.R fur.G fur.B fur.A depth.Z shadow.Y; do
    echo "$info" | grep "channel list" | grep -qw -- "$ch" && ok || bad "EXR lacks channel $ch: $(echo "$info" | grep 'channel list')"
  done
fi
# Same seed, same pixels whatever the thread count.
"$cli" render "$tmp/doc.json" -o "$tmp/t1.exr" --spp 2 --threads 1 >/dev/null 2>&1
if command -v oiiotool >/dev/null; then
  oiiotool "$tmp/r.exr" "$tmp/t1.exr" --diff >/dev/null 2>&1 && ok || bad "render differs between 1 and all threads"
fi
# Ctrl-C stops the render and leaves nothing under the output name.
: >"$tmp/err"  # empty before the render starts: no stale bar to match
"$cli" render "$tmp/doc.json" -o "$tmp/stopped.exr" --png "$tmp/stopped.png" --spp 4000 --progress >"$tmp/out" 2>>"$tmp/err" &
pid=$! waited=0
# Once the render's own bar shows (its Ctrl-C handler is in place by then), at most 60 s.
while ! tr '\r' '\n' <"$tmp/err" | grep -q "^render " && [ "$waited" -lt 600 ] && kill -0 "$pid" 2>/dev/null; do
  sleep 0.1
  waited=$((waited + 1))
done
kill -INT "$pid"
wait "$pid"; rc=$?
[ "$rc" -eq 1 ] && ok || bad "interrupted render exited $rc, wanted 1"
grep -q "cancelled; nothing written" "$tmp/err" && ok || bad "no cancel message: $(tail -c 300 "$tmp/err")"
[ ! -e "$tmp/stopped.exr" ] && [ ! -e "$tmp/stopped.png" ] && ok || bad "an interrupted render left output"
ls "$tmp" | grep -q "pelt-tmp" && bad "temporary files left behind" || ok
# Errors.
expect_rc 3 "missing document" -- "$cli" render "$tmp/none.json" -o "$tmp/x.exr"
expect_rc 2 "output not EXR" -- "$cli" render "$tmp/doc.json" -o "$tmp/x.png"
expect_rc 2 "unknown model" -- "$cli" render "$tmp/doc.json" -o "$tmp/x.exr" --model phong
expect_rc 2 "bad spp" -- "$cli" render "$tmp/doc.json" -o "$tmp/x.exr" --spp 0

# The colour calibration's pixel lattice: every pixel on a picture this small unless asked, and
# the step asked for reported; out of range refused, naming the option.
sed -e 's/"version": "1.0"/"version": "1.2"/' -e 's/"density": 0.5}/"density": 0.5, "photo_colour": 1.0}/' "$tmp/doc.json" > "$tmp/cal.json"
for step in 0 3; do
  expect_rc 0 "calibrated render, --calibration-step $step" -- "$cli" render "$tmp/cal.json" -o "$tmp/c$step.exr" --spp 1 --calibration-step $step --json
  python3 - "$tmp/out" $step <<'PY' && ok || bad "render --calibration-step $step: $(cat "$tmp/out")"
import json, sys
c = json.load(open(sys.argv[1]))["calibration"]
assert c["passes"] > 0 and c["hairs"] > 100, c
assert c["pixel_step"] == (1 if sys.argv[2] == "0" else 3), c
PY
done
expect_rc 2 "calibration step out of range" -- "$cli" render "$tmp/cal.json" -o "$tmp/x.exr" --calibration-step 65
grep -q -- "--calibration-step" "$tmp/err" && ok || bad "the refusal does not name --calibration-step: $(cat "$tmp/err")"
expect_rc 0 "render help" -- "$cli" render --help
for flag in --png --spp --model --lights --threads --seed --progress --json; do grep -q -- "$flag" "$tmp/out" && ok || bad "render --help lacks $flag"; done
finish
