#!/usr/bin/env bash
# pelt-cli groom end to end: HAIR and pbrt output, --json, and the exit codes for bad documents.
# Usage: test_cli_groom.sh PELT_CLI EXAMPLES_DIR TEST_DATA_DIR
set -u
cli=$1; examples=$2; data=$3
source "$(dirname "$0")/lib.sh"

# A small document beside a copy of the cat: a fill layer and two strokes (grow, comb).
cp "$examples/cat_chelsea.png" "$tmp/cat.png"
cat > "$tmp/doc.json" <<'JSON'
{
  "format": "pelt-document", "version": "1.0", "photo": "cat.png",
  "layers": [
    {"name": "Coat", "mode": "fill", "defaults": {"length": 8, "density": 0.2}},
    {"name": "Painted", "mode": "strokes", "strokes": [
      {"tool": "grow", "radius": 20, "seed": 5, "points": [[100, 100, 1], [200, 120, 1], [300, 150, 0.5]],
       "params": {"length": 15, "density": 1}},
      {"tool": "comb", "radius": 30, "seed": 6, "points": [[150, 80, 1], [150, 200, 1]]}
    ]}
  ]
}
JSON
expect_rc 0 "groom to HAIR" -- "$cli" groom "$tmp/doc.json" -o "$tmp/g.hair" --json
python3 - "$tmp/out" "$tmp/g.hair" <<'PY' && ok || bad "groom --json / HAIR header: $(cat "$tmp/out")"
import json, struct, sys
j = json.load(open(sys.argv[1]))
for k in ("hairs", "segments", "control_points", "bytes", "seconds"):
    assert k in j, k
assert j["hairs"] > 10000 and j["segments"] >= j["hairs"] and j["control_points"] >= 4 * j["hairs"]
head = open(sys.argv[2], "rb").read(128)
assert head[:4] == b"HAIR"
strands, points = struct.unpack("<II", head[4:12])
assert strands == j["hairs"], (strands, j["hairs"])
PY
expect_rc 0 "groom to pbrt" -- "$cli" groom "$tmp/doc.json" -o "$tmp/g.pbrt"
n=$(grep -c 'Shape "curve"' "$tmp/g.pbrt"); [ "$n" -gt 10000 ] && ok || bad "pbrt curves: $n"
expect_rc 0 "format flag over extension" -- "$cli" groom "$tmp/doc.json" -o "$tmp/g.txt" --format pbrt
# Same document, same hairs, whatever the thread count.
"$cli" groom "$tmp/doc.json" -o "$tmp/t1.hair" --threads 1 >/dev/null 2>&1
cmp -s "$tmp/g.hair" "$tmp/t1.hair" && ok || bad "HAIR differs between 1 and all threads"
# Errors.
expect_rc 3 "missing document" -- "$cli" groom "$tmp/none.json" -o "$tmp/x.hair"
grep -q "none.json" "$tmp/err" && ok || bad "missing-document message: $(cat "$tmp/err")"
for f in "$data"/documents/invalid/*.json; do
  expect_rc 3 "invalid document $(basename "$f")" -- "$cli" groom "$f" -o "$tmp/x.hair"
  grep -q "$(basename "$f")" "$tmp/err" && ok || bad "$(basename "$f"): message does not name the file: $(cat "$tmp/err")"
done
sed 's/"cat.png"/"nothere.png"/' "$tmp/doc.json" > "$tmp/nophoto.json"
expect_rc 3 "missing photo" -- "$cli" groom "$tmp/nophoto.json" -o "$tmp/x.hair"
grep -q "nothere.png: file not found" "$tmp/err" && ok || bad "missing photo message: $(cat "$tmp/err")"
expect_rc 1 "over the hair budget" -- "$cli" groom "$tmp/doc.json" -o "$tmp/x.hair" --max-hairs 1000
grep -q "over the budget of 1000" "$tmp/err" && ok || bad "budget message: $(cat "$tmp/err")"
[ ! -e "$tmp/x.hair" ] && ok || bad "a failed groom left an output"
expect_rc 2 "unknown output type" -- "$cli" groom "$tmp/doc.json" -o "$tmp/x.obj"
expect_rc 2 "bad format" -- "$cli" groom "$tmp/doc.json" -o "$tmp/x.hair" --format obj
expect_rc 0 "groom help" -- "$cli" groom --help
for flag in --output --format --threads --json --max-hairs; do grep -q -- "$flag" "$tmp/out" && ok || bad "groom --help lacks $flag"; done
# Long work shows its stages and Ctrl-C stops it cleanly: groom and new, like render.
cat > "$tmp/dense.json" <<'JSON'
{
  "format": "pelt-document", "version": "1.0", "photo": "cat.png",
  "layers": [{"name": "Coat", "mode": "fill", "defaults": {"length": 20, "density": 30}}]
}
JSON
expect_rc 0 "groom --progress" -- "$cli" groom "$tmp/doc.json" -o "$tmp/p.hair" --progress
tr '\r' '\n' <"$tmp/err" | grep -q "^depth .*100.0%" && ok || bad "groom --progress shows no depth stage: $(tail -c 300 "$tmp/err")"
tr '\r' '\n' <"$tmp/err" | grep -q "^groom .*100.0%" && ok || bad "groom --progress shows no groom stage: $(tail -c 300 "$tmp/err")"
interrupt() {  # interrupt WHAT STAGE OUTPUT -- command...: Ctrl-C once STAGE shows, then exit 1, nothing written
    local what=$1 stage=$2 output=$3; shift 4
    rm -f "$tmp/err"; : >"$tmp/err"  # an empty file before the command starts: no stale bar to match
    "$@" --progress >"$tmp/out" 2>>"$tmp/err" &
    local pid=$! waited=0
    # Until the command draws the stage's bar (its handler is in place by then), at most 60 s.
    while ! tr '\r' '\n' <"$tmp/err" | grep -q "^$stage " && [ "$waited" -lt 600 ] && kill -0 "$pid" 2>/dev/null; do
        sleep 0.1
        waited=$((waited + 1))
    done
    kill -INT "$pid"
    wait "$pid"; local rc=$?
    [ "$rc" -eq 1 ] && ok || bad "interrupted $what exited $rc, wanted 1: $(tail -c 300 "$tmp/err")"
    grep -q "$what cancelled; nothing written" "$tmp/err" && ok || bad "interrupted $what: no cancel message: $(tail -c 300 "$tmp/err")"
    [ ! -e "$output" ] && ok || bad "an interrupted $what left $output"
    ls "$tmp" | grep -q "pelt-tmp" && bad "an interrupted $what left temporary files" || ok
}
interrupt groom groom "$tmp/dense.hair" -- "$cli" groom "$tmp/dense.json" -o "$tmp/dense.hair"
interrupt new pictures "$tmp/dense.pelt" -- "$cli" new "$tmp/cat.png" -o "$tmp/dense.pelt" --picture-spp 1024
finish
