#!/usr/bin/env bash
# pelt-cli new, info, validate, pack, unpack end to end, and groom/render reading a .pelt.
# Usage: test_cli_project.sh PELT_CLI EXAMPLES_DIR
set -u
cli=$1; examples=$2
source "$(dirname "$0")/lib.sh"

cp "$examples/cat_chelsea.png" "$tmp/cat.png"
cat > "$tmp/doc.json" <<'JSON'
{
  "format": "pelt-document", "version": "1.0", "photo": "cat.png",
  "layers": [
    {"name": "Painted", "mode": "strokes", "defaults": {"length": 10, "density": 0.8}, "strokes": [
      {"tool": "grow", "radius": 20, "seed": 5, "points": [[100, 100, 1], [200, 120, 1], [300, 150, 0.5]]},
      {"tool": "comb", "radius": 30, "seed": 6, "points": [[150, 80, 1], [150, 200, 1]]}
    ]}
  ]
}
JSON

# new: a project with the photo and one fill layer.
expect_rc 0 "new" -- "$cli" new "$tmp/cat.png" -o "$tmp/new.pelt" --json
python3 -c "import json,sys; j=json.load(open('$tmp/out')); assert j['layers']==1 and j['hairs']>10000, j" && ok || bad "new --json: $(cat "$tmp/out")"
expect_rc 2 "new refuses to replace a project" -- "$cli" new "$tmp/cat.png" -o "$tmp/new.pelt"
grep -q "already exists" "$tmp/err" && ok || bad "new over a project: $(cat "$tmp/err")"
expect_rc 0 "new --force" -- "$cli" new "$tmp/cat.png" -o "$tmp/new.pelt" --force
expect_rc 3 "new with a missing photo" -- "$cli" new "$tmp/nope.png" -o "$tmp/x.pelt"
expect_rc 2 "new needs a .pelt output" -- "$cli" new "$tmp/cat.png" -o "$tmp/x.zip"

# pack, info, validate.
expect_rc 0 "pack" -- "$cli" pack "$tmp/doc.json" -o "$tmp/p.pelt" --depth-cache
expect_rc 0 "info" -- "$cli" info "$tmp/p.pelt" --json
python3 - "$tmp/out" <<'PY' && ok || bad "info --json: $(cat "$tmp/out")"
import json, sys
j = json.load(open(sys.argv[1]))
assert j["format"] == "pelt" and j["version"] == "2.0", j
assert j["width"] == 451 and j["height"] == 300
assert j["strokes"] == 2 and len(j["layers"]) == 1 and j["layers"][0]["name"] == "Painted"
assert j["hairs_estimate"] > 1000 and j["depth_cache"] is True
PY
expect_rc 0 "info (text)" -- "$cli" info "$tmp/p.pelt"
grep -q "format 2.0" "$tmp/out" && grep -q "Painted" "$tmp/out" && ok || bad "info text: $(cat "$tmp/out")"
expect_rc 0 "validate a good project" -- "$cli" validate "$tmp/p.pelt"
grep -q "valid" "$tmp/out" && ok || bad "validate output: $(cat "$tmp/out")"

# A broken project: validate exits 3 with the reasons; nothing crashes.
unzip -p "$tmp/p.pelt" Thumbnails/thumbnail.png >"$tmp/thumb.png"  # a picture of the wrong size
replace_entry "$tmp/p.pelt" "$tmp/bad.pelt" layers/fur-0.png "$tmp/thumb.png"
expect_rc 3 "validate a project with a wrong-size layer picture" -- "$cli" validate "$tmp/bad.pelt"
grep -q "layers/fur-0.png: is 256 x 170, the project is 451 x 300" "$tmp/err" && ok || bad "validate reasons: $(cat "$tmp/err")"
head -c 3000 "$tmp/p.pelt" > "$tmp/trunc.pelt"
expect_rc 3 "validate a truncated project" -- "$cli" validate "$tmp/trunc.pelt"
grep -q "trunc.pelt" "$tmp/err" && ok || bad "truncated: $(cat "$tmp/err")"
expect_rc 3 "render a truncated project" -- "$cli" render "$tmp/trunc.pelt" -o "$tmp/t.exr"
[ ! -e "$tmp/t.exr" ] && ok || bad "render of a broken project wrote output"

# groom and render take a .pelt, and give what the JSON gives.
expect_rc 0 "groom a project" -- "$cli" groom "$tmp/p.pelt" -o "$tmp/p.hair"
expect_rc 0 "groom the JSON" -- "$cli" groom "$tmp/doc.json" -o "$tmp/j.hair"
cmp -s "$tmp/p.hair" "$tmp/j.hair" && ok || bad "groom of the project differs from groom of the JSON"
expect_rc 0 "render a project" -- "$cli" render "$tmp/p.pelt" -o "$tmp/p.exr" --spp 2
expect_rc 0 "render the JSON" -- "$cli" render "$tmp/doc.json" -o "$tmp/j.exr" --spp 2
oiiotool "$tmp/p.exr" "$tmp/j.exr" --diff >/dev/null 2>&1 && ok || bad "render of the project differs from render of the JSON"

# unpack and pack again: the same document.
expect_rc 0 "unpack" -- "$cli" unpack "$tmp/p.pelt" -o "$tmp/un"
[ -f "$tmp/un/document.json" ] && [ -f "$tmp/un/data/photo.png" ] && [ -f "$tmp/un/stack.xml" ] && ok || bad "unpack files"
cmp -s "$tmp/un/data/photo.png" "$tmp/cat.png" && ok || bad "the photo's bytes changed"
expect_rc 2 "unpack never overwrites" -- "$cli" unpack "$tmp/p.pelt" -o "$tmp/un"
expect_rc 0 "pack the unpacked document" -- "$cli" pack "$tmp/un/document.json" -o "$tmp/re.pelt"
"$cli" unpack "$tmp/re.pelt" -o "$tmp/un2" >/dev/null 2>&1
cmp -s "$tmp/un/data/document.json" "$tmp/un2/data/document.json" && cmp -s "$tmp/un/data/layers/0/strokes.json" "$tmp/un2/data/layers/0/strokes.json" \
  && ok || bad "pack(unpack(p)) changed the document"
# The example projects are valid and hold the same document as their JSON beside them.
for name in cat_regroomed dog_cushion portrait_moustache clay_sphere_fur; do
  expect_rc 0 "validate examples/$name.pelt" -- "$cli" validate "$examples/$name.pelt"
  mkdir -p "$tmp/ex/$name"
  "$cli" pack "$examples/$name.json" -o "$tmp/ex/$name/fresh.pelt" --picture-spp 1 >/dev/null 2>&1
  python3 - "$examples/$name.pelt" "$tmp/ex/$name/fresh.pelt" <<'PY' && ok || bad "examples/$name.pelt is out of date with $name.json"
import sys, zipfile
a, b = zipfile.ZipFile(sys.argv[1]), zipfile.ZipFile(sys.argv[2])
names = [n for n in a.namelist() if n.startswith("data/") and not n.startswith("data/cache/")]
assert names == [n for n in b.namelist() if n.startswith("data/") and not n.startswith("data/cache/")], names
for n in names:
    assert a.read(n) == b.read(n), n
PY
done
# The portrait's moustache is painted grey (photo_colour 0), and stays so: a document that says
# version 1.2 or later without it takes its colour from the skin (R / B over 5, where the grey
# hairs under the warm key light give 1.4).
if command -v oiiotool >/dev/null; then
  expect_rc 0 "render the moustache example" -- "$cli" render "$examples/portrait_moustache.pelt" -o "$tmp/moustache.exr" --spp 2
  avg=$(oiiotool "$tmp/moustache.exr" --ch fur.R,fur.G,fur.B --printstats 2>/dev/null | sed -n 's/.*Stats Avg: \([0-9.e-]*\) [0-9.e-]* \([0-9.e-]*\).*/\1 \2/p')
  python3 -c 'import sys; r, b = map(float, sys.argv[1:3]); assert r > 0 and b > 0 and r / b < 2.0, (r, b)' $avg \
    && ok || bad "the moustache is not grey: mean fur R, B = $avg"
fi
# A holdout (issue 12 section 4): what lies in front of the fur (the squirrel's eye, the branch
# stub) is a project entry; over it the render is the photo (no fur, no shadow); a holdout of the
# wrong size is refused naming the field.
expect_rc 0 "new --holdout" -- "$cli" new "$examples/animal_squirrel.jpg" --matte "$examples/squirrel_body.png" \
  --holdout "$examples/squirrel_holdout.png" -o "$tmp/sq.pelt"
python3 - "$tmp/sq.pelt" <<'PY' && ok || bad "the holdout's project entry"
import json, sys, zipfile
z = zipfile.ZipFile(sys.argv[1])
doc = json.loads(z.read("data/document.json"))
assert doc["layers"][0]["holdout"] == "data/layers/0/holdout.png", doc["layers"][0]
assert "data/layers/0/holdout.png" in z.namelist()
PY
expect_rc 0 "validate a project with a holdout" -- "$cli" validate "$tmp/sq.pelt"
expect_rc 0 "render with a holdout" -- "$cli" render "$tmp/sq.pelt" -o "$tmp/sq.exr" --spp 2
expect_rc 0 "compare over the holdout" -- "$cli" compare "$examples/animal_squirrel.jpg" "$tmp/sq.exr" \
  --matte "$examples/squirrel_holdout.png" --erode 1 --json
python3 - "$tmp/out" <<'PY' && ok || bad "over the holdout the render is the photo: $(cat "$tmp/out")"
import json, sys
r = json.load(open(sys.argv[1]))["rows"][0]
# The photo through a half-float EXR: equal to 1e-3.
assert abs(r["luminance_ratio"] - 1) < 1e-3 and r["chromaticity_delta"] < 1e-4 and abs(r["detail_ratio"] - 1) < 5e-3, r
PY
expect_rc 3 "a holdout of the wrong size" -- "$cli" new "$examples/animal_squirrel.jpg" --holdout "$examples/cat_chelsea.png" -o "$tmp/bad_holdout.pelt"
grep -q "layers\[0\].holdout: .*cat_chelsea.png: matte is 451x300 but the photo is 535x426" "$tmp/err" && ok || bad "wrong-size holdout: $(cat "$tmp/err")"
[ ! -e "$tmp/bad_holdout.pelt" ] && ok || bad "a refused holdout left a project behind"

finish
