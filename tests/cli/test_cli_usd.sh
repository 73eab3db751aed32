#!/usr/bin/env bash
# USD grooms (docs/file-format.md, "USD grooms"): pelt-cli groom --usd writes BasisCurves that
# keep every count rule of the schema, read back by an independent reader (check_usda.py), and a
# camera that puts every root on its photo pixel.
# Usage: test_cli_usd.sh PELT_CLI EXAMPLES_DIR
cli=$1 examples=$2
here=$(cd "$(dirname "$0")" && pwd)
source "$here/lib.sh"
check="python3 $here/check_usda.py"

# The cat: the groom as USD beside the same groom as HAIR, whose strands give the roots.
expect_rc 0 "groom --usd" -- "$cli" groom "$examples/cat_regroomed.pelt" -o "$tmp/cat.hair" --usd "$tmp/cat.usda" --json
grep -q '"usd":' "$tmp/out" && ok || bad "--json does not name the USD output: $(cat "$tmp/out")"
$check "$tmp/cat.usda" --roots "$tmp/cat.hair" >"$tmp/check" 2>&1 && ok || bad "the cat's USD: $(tail -n 5 "$tmp/check")"
grep -q "farthest [0-9.e+-]* px" "$tmp/check" && ok || bad "no roots were checked: $(cat "$tmp/check")"
head -n 1 "$tmp/cat.usda" | grep -qx "#usda 1.0" && ok || bad "not a USD text layer"
for want in 'defaultPrim = "Pelt"' 'upAxis = "Y"' 'metersPerUnit = 0.001' 'def Camera "PhotoCamera"' 'uniform token basis = "bezier"' \
    'primvars:pelt:rootPixel' 'primvars:pelt:length' 'primvars:pelt:clumpId' 'primvars:pelt:layer'; do
    grep -qF "$want" "$tmp/cat.usda" && ok || bad "the cat's USD lacks $want"
done

# A document of two layers whose names USD cannot take as they are: one prim each, named safely,
# the clumps of the clumped fur counted. -o FILE.usda picks the format by its extension.
python3 - "$examples/dog_cushion.json" "$tmp/two.json" "$examples" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
for k in ("photo",):
    d[k] = sys.argv[3] + "/" + d[k]
layer = d["layers"][0]
for k in ("matte", "holdout"):
    if k in layer:
        layer[k] = sys.argv[3] + "/" + layer[k]
second = json.loads(json.dumps(layer))
second["name"] = 'Fur / "second" é'
second["seed"] = 11
second["defaults"]["clumping"] = 0
d["layers"].append(second)
json.dump(d, open(sys.argv[2], "w"))
PY
expect_rc 0 "groom -o two.usda" -- "$cli" groom "$tmp/two.json" -o "$tmp/two.usda" --meters-per-unit 0.01
expect_rc 0 "groom -o two.hair" -- "$cli" groom "$tmp/two.json" -o "$tmp/two.hair"
$check "$tmp/two.usda" --roots "$tmp/two.hair" >"$tmp/check" 2>&1 && ok || bad "two layers: $(tail -n 5 "$tmp/check")"
grep -q "2 BasisCurves prims" "$tmp/check" && ok || bad "two layers, not two prims: $(tail -n 1 "$tmp/check")"
grep -qF 'def BasisCurves "layer_1_Fur____second____"' "$tmp/two.usda" && ok || bad "the second layer's prim name: $(grep 'def BasisCurves' "$tmp/two.usda")"
grep -qF 'metersPerUnit = 0.01' "$tmp/two.usda" && ok || bad "--meters-per-unit was not written"
python3 - "$tmp/two.usda" <<'PY' >"$tmp/clumps" 2>&1 && ok || bad "clump ids: $(cat "$tmp/clumps")"
import re, sys
text = open(sys.argv[1]).read()
ids = [[int(x) for x in re.findall(r"-?\d+", block)] for block in re.findall(r"primvars:pelt:clumpId = \[([^\]]*)\]", text)]
assert len(ids) == 2, "two clumpId arrays"
clumped, loose = ids
assert min(clumped) >= 0 and 1 < len(set(clumped)) < len(clumped) / 5, "the clumped layer: hairs share clumps"
assert set(loose) == {-1}, "the unclumped layer: no clump"
print(len(set(clumped)), "clumps")
PY

# The reader fails on what breaks the schema: a count that is no cubic Bezier, a width too few.
sed '0,/int\[\] curveVertexCounts = \[4/s//int[] curveVertexCounts = [5/' "$tmp/cat.usda" >"$tmp/badcount.usda"
$check "$tmp/badcount.usda" >"$tmp/check" 2>&1 && bad "a 5-vertex Bezier curve passed" || ok
grep -q "4 + 3 k" "$tmp/check" && ok || bad "the bad count is not named: $(cat "$tmp/check")"
sed '0,/float\[\] widths = \[[0-9.e+-]*, /s//float[] widths = [/' "$tmp/cat.usda" >"$tmp/badwidth.usda"
$check "$tmp/badwidth.usda" >"$tmp/check" 2>&1 && bad "a missing width passed" || ok
grep -q "widths has" "$tmp/check" && ok || bad "the missing width is not named: $(cat "$tmp/check")"

# Refused: no output at all, an output that is no .usda, an output over an input.
expect_rc 2 "no output" -- "$cli" groom "$examples/cat_regroomed.pelt"
grep -q -- "--usd" "$tmp/err" && ok || bad "no output: $(cat "$tmp/err")"
expect_rc 2 "--usd x.txt" -- "$cli" groom "$examples/cat_regroomed.pelt" --usd "$tmp/x.txt"
grep -q -- "--usd" "$tmp/err" && ok || bad "--usd x.txt: $(cat "$tmp/err")"
[ ! -e "$tmp/x.txt" ] && ok || bad "--usd x.txt wrote a file"
expect_rc 2 "--format usd with a .hair name" -- "$cli" groom "$examples/cat_regroomed.pelt" --format usd -o "$tmp/y.hair"
finish
