#!/usr/bin/env bash
# pelt-cli compare --metric (FLIP, SSIM) and pelt-cli evaluate end to end.
# Usage: test_cli_evaluate.sh PELT_CLI EXAMPLES_DIR TEST_DATA_DIR
set -u
cli=$1; examples=$2; data=$3
source "$(dirname "$0")/lib.sh"

cat="$examples/cat_chelsea.png"
# compare --metric: a picture against itself; against a blurred copy; a mask; the error map.
expect_rc 0 "compare a picture with itself" -- "$cli" compare "$cat" "$cat" --metric all --json
python3 - "$tmp/out" <<'PY' && ok || bad "identical pictures: $(cat "$tmp/out")"
import json, sys
j = json.load(open(sys.argv[1]))
assert j["flip"]["mean"] == 0 and j["flip"]["over_0_05"] == 0 and abs(j["ssim"]["mean"] - 1) < 1e-6, j
assert j["flip"]["pixels"] == 451 * 300 and j["flip"]["pixels_per_degree"] == 67, j
PY
oiiotool "$cat" --blur 5x5 -o "$tmp/blur.png" >/dev/null 2>&1 || python3 -c "import shutil; shutil.copy('$cat', '$tmp/blur.png')"
expect_rc 0 "compare a blurred copy, with a map" -- "$cli" compare "$cat" "$tmp/blur.png" --metric flip --map "$tmp/flip.png" --json
python3 - "$tmp/out" <<'PY' && ok || bad "blurred copy: $(cat "$tmp/out")"
import json, sys
j = json.load(open(sys.argv[1]))
assert 0 < j["flip"]["mean"] < 1 and "ssim" not in j, j
PY
[ -s "$tmp/flip.png" ] && ok || bad "--map wrote no picture"
expect_rc 0 "compare text output" -- "$cli" compare "$cat" "$tmp/blur.png" --metric ssim
grep -q "SSIM over 135300 px" "$tmp/out" && ok || bad "text output: $(cat "$tmp/out")"
expect_rc 3 "a mask of another size" -- "$cli" compare "$cat" "$cat" --metric flip --mask "$examples/dog_cushion_matte.png"
grep -q "dog_cushion_matte.png" "$tmp/err" && ok || bad "mask message: $(cat "$tmp/err")"
expect_rc 2 "an unknown metric" -- "$cli" compare "$cat" "$cat" --metric psnr
expect_rc 2 "neither --matte nor --metric" -- "$cli" compare "$cat" "$cat"
grep -q "needs --matte" "$tmp/err" && ok || bad "no matte message: $(cat "$tmp/err")"
expect_rc 2 "--map without --metric" -- "$cli" compare "$cat" "$cat" --matte "$examples/squirrel_body.png" --map "$tmp/x.png"
expect_rc 3 "pictures of two sizes" -- "$cli" compare "$cat" "$examples/dog_chicky_512.png" --metric flip

# evaluate: the rows a small run makes, and its errors.
expect_rc 0 "evaluate the bunny (small)" -- "$cli" evaluate "$data/mesh_bunny.off" --materials lambert,phong --size 96 --spp 1 --json --out "$tmp/ev"
python3 - "$tmp/out" "$tmp/ev" <<'PY' && ok || bad "evaluate --json: $(head -c 600 "$tmp/out")"
import json, os, sys
j = json.load(open(sys.argv[1]))
rows = j["rows"]
assert len(rows) == 8, len(rows)
assert j["colours"] == "photo" and all(r["colours"] == "photo" for r in rows + j["noise_floor"]), j["colours"]
assert abs(sum(x * x for x in j["light"]) - 1) < 1e-2 and j["light"][2] > 0, j["light"]  # the default, the upper left
keys = {"material", "setting", "fur", "flip_mean", "flip_over_0_05", "flip_over_0_1", "flip_over_0_25", "ssim", "depth_rmse", "depth", "fur_pixels"}
for r in rows:
    assert keys <= set(r), r
    assert 0 <= r["flip_mean"] <= 1 and 0 <= r["flip_over_0_1"] <= 1 and -1 <= r["ssim"] <= 1 and r["fur_pixels"] > 500, r
assert {(r["material"], r["setting"], r["fur"]) for r in rows} == {(m, s, f) for m in ("lambert", "phong") for s in ("same", "best") for f in ("short", "long")}
for m in ("lambert", "phong"):
    same = [r for r in rows if r["material"] == m and r["setting"] == "same"][0]
    best = [r for r in rows if r["material"] == m and r["setting"] == "best"][0]
    assert best["depth_rmse"] <= same["depth_rmse"] + 1e-9, (same, best)
    assert abs(same["depth"]["sigma_spatial_pct"] - 1.2) < 1e-6 and abs(same["depth"]["multiplier"] - 0.35) < 1e-6, same
# The noise floor: the fur on the truth rendered again with other samples, one row per material and length.
floor = j["noise_floor"]
assert {(r["material"], r["fur"]) for r in floor} == {(m, f) for m in ("lambert", "phong") for f in ("short", "long")}, floor
assert all(r["setting"] == "repeat" and r["depth_rmse"] == 0 and 0 < r["flip_mean"] < 1 for r in floor), floor
for f in ("lambert_picture.png", "lambert_depth_truth.exr", "phong_best_long_flip.png", "lambert_short_fur_truth.png", "phong_repeat_short_flip.png"):
    assert os.path.getsize(os.path.join(sys.argv[2], f)) > 0, f
PY
# Issue 32: the fur coloured as the product colours it (from the picture, calibrated: the default)
# and the paper's fixed colours, each with its own rows and floor; the fixed rows are what
# --colours fixed alone gives, bit for bit.
expect_rc 0 "evaluate in both colour modes" -- "$cli" evaluate "$data/mesh_bunny.off" --materials lambert --size 96 --spp 1 --colours both --json --out "$tmp/evc"
cp "$tmp/out" "$tmp/both.json"
expect_rc 0 "evaluate with fixed colours" -- "$cli" evaluate "$data/mesh_bunny.off" --materials lambert --size 96 --spp 1 --colours fixed --json
python3 - "$tmp/both.json" "$tmp/out" "$tmp/evc" <<'PY' && ok || bad "evaluate --colours: $(head -c 600 "$tmp/both.json")"
import json, os, sys
both, fixed = json.load(open(sys.argv[1])), json.load(open(sys.argv[2]))
assert both["colours"] == "both" and fixed["colours"] == "fixed", (both["colours"], fixed["colours"])
key = lambda r: (r["material"], r["setting"], r["fur"])
for part in ("rows", "noise_floor"):
    modes = {r["colours"] for r in both[part]}
    assert modes == {"photo", "fixed"}, (part, modes)
    f = {key(r): r for r in both[part] if r["colours"] == "fixed"}
    assert f == {key(r): r for r in fixed[part]}, part
    p = {key(r): r for r in both[part] if r["colours"] == "photo"}
    assert set(p) == set(f) and any(p[k]["flip_mean"] != f[k]["flip_mean"] for k in p), part
for f in ("lambert_photo_short_fur_truth.png", "lambert_fixed_same_long_fur.png", "lambert_photo_repeat_short_flip.png"):
    assert os.path.getsize(os.path.join(sys.argv[3], f)) > 0, f
PY
expect_rc 2 "an unknown colour mode" -- "$cli" evaluate "$data/mesh_bunny.off" --colours sepia
grep -q -- "--colours" "$tmp/err" && ok || bad "--colours: the message does not name the option: $(cat "$tmp/err")"
# The ruler: the fur on the true depth made wrong by known amounts, with the comparisons' samples.
# A larger error costs more; every row also has its interior's share (never more pixels than the fur's).
expect_rc 0 "evaluate with the ruler" -- "$cli" evaluate "$data/mesh_bunny.off" --materials lambert --size 96 --spp 2 --no-floor --ruler --interior 5 --json --out "$tmp/evr"
python3 - "$tmp/out" "$tmp/evr" <<'PY' && ok || bad "evaluate --ruler: $(head -c 900 "$tmp/out")"
import json, os, sys
j = json.load(open(sys.argv[1]))
assert j["interior_pct"] == 5, j
ruler = j["ruler"]
assert {(r["ruler"], r["fur"]) for r in ruler} == {(w, f) for w in ("depth x 0.9", "depth x 0.75", "depth smoothed 1 %") for f in ("short", "long")}, ruler
assert all(r["setting"] == "ruler" and r["material"] == "lambert" for r in ruler), ruler
for r in j["rows"] + ruler:
    assert 0 < r["interior_pixels"] < r["fur_pixels"], r
    assert 0 <= r["interior_flip_mean"] <= 1 and 0 <= r["interior_flip_over_0_1"] <= 1, r
by = {(r["ruler"], r["fur"]): r for r in ruler}
for f in ("short", "long"):
    a, b = by[("depth x 0.9", f)], by[("depth x 0.75", f)]
    assert 0 < a["depth_rmse"] < b["depth_rmse"], (a, b)
    assert a["flip_mean"] < b["flip_mean"] and a["ssim"] > b["ssim"], (a, b)
    # and the recovered depths, further from the truth than a tenth of its relief, cost more
    same = [r for r in j["rows"] if r["setting"] == "same" and r["fur"] == f][0]
    assert same["flip_mean"] > a["flip_mean"], (same, a)
for f in ("lambert_ruler_x0.9_short_flip.png", "lambert_ruler_smoothed_long_fur.png"):
    assert os.path.getsize(os.path.join(sys.argv[2], f)) > 0, f
PY
expect_rc 0 "evaluate text output with the ruler" -- "$cli" evaluate "$data/mesh_bunny.off" --materials lambert --size 64 --spp 1 --ruler
grep -q "ruler  short .*depth x 0.75" "$tmp/out" && grep -q "inner>0.1" "$tmp/out" && ok || bad "text output: $(cat "$tmp/out")"
expect_rc 2 "an interior out of range" -- "$cli" evaluate "$data/mesh_bunny.off" --interior 60
grep -q -- "--interior" "$tmp/err" && ok || bad "--interior: the message does not name the option: $(cat "$tmp/err")"
# A coloured mesh with colour highlight suppression: Blinn's and Phong's pictures are split into
# the diffuse colour and the white highlight, and give Lambertian's depth (issue 14: "beat the
# paper"); without it their highlight costs depth.
for hm in "" "--highlight-method colour"; do
  expect_rc 0 "evaluate a tinted mesh ${hm:-without suppression}" -- "$cli" evaluate "$data/mesh_bunny.off" --size 96 --spp 1 --no-floor --relief 0.25 --light 0,0,1 --tint 0.85,0.55,0.35 $hm --json
  python3 - "$tmp/out" "$hm" <<'PY' && ok || bad "evaluate --tint $hm: $(head -c 600 "$tmp/out")"
import json, sys
j = json.load(open(sys.argv[1]))
colour = sys.argv[2] != ""
assert all(abs(a - b) < 1e-6 for a, b in zip(j["tint"], (0.85, 0.55, 0.35))) and j["highlight_method"] == ("colour" if colour else "local") and j["suppress_highlights"] == colour, j
e = {r["material"]: r["depth_rmse"] for r in j["rows"] if r["setting"] == "same" and r["fur"] == "short"}
if colour:
    assert abs(e["blinn"] - e["lambert"]) < 0.05 and abs(e["phong"] - e["lambert"]) < 0.05, e
else:
    assert e["blinn"] > e["lambert"] + 0.3 and e["phong"] > e["lambert"] + 0.3, e
PY
done
expect_rc 2 "a tint out of range" -- "$cli" evaluate "$data/mesh_bunny.off" --tint 1.5,0,0
grep -q -- "--tint" "$tmp/err" && ok || bad "--tint: the message does not name the option: $(cat "$tmp/err")"
# The mesh's material: with no highlight Phong's picture is Lambert's, so is its recovered depth.
expect_rc 0 "evaluate with --specular 0" -- "$cli" evaluate "$data/mesh_bunny.off" --materials lambert,phong --size 96 --spp 1 --no-floor --albedo 0.5 --specular 0 --json
python3 - "$tmp/out" <<'PY' && ok || bad "evaluate --specular 0: $(head -c 600 "$tmp/out")"
import json, sys
j = json.load(open(sys.argv[1]))
assert j["albedo"] == 0.5 and j["specular"] == 0 and j["noise_floor"] == [], j
for s in ("same", "best"):
    l, p = ([r for r in j["rows"] if r["material"] == m and r["setting"] == s and r["fur"] == "short"][0] for m in ("lambert", "phong"))
    assert l["depth_rmse"] == p["depth_rmse"] and l["depth"] == p["depth"], (l, p)
PY
expect_rc 2 "a specular strength out of range" -- "$cli" evaluate "$data/mesh_bunny.off" --specular 9
grep -q -- "--specular" "$tmp/err" && ok || bad "--specular: the message does not name the option: $(cat "$tmp/err")"
# A bas-relief: the JSON says so, and its truth is shallower than the whole mesh's (its depth
# error with the same settings differs).
expect_rc 0 "evaluate a bas-relief" -- "$cli" evaluate "$data/mesh_bunny.off" --materials lambert --size 96 --spp 1 --no-floor --relief 0.25 --json
python3 - "$tmp/out" <<'PY' && ok || bad "evaluate --relief 0.25: $(head -c 600 "$tmp/out")"
import json, sys
j = json.load(open(sys.argv[1]))
assert j["relief"] == 0.25, j
assert all(r["depth_rmse"] > 0 for r in j["rows"]), j
PY
expect_rc 2 "a relief out of range" -- "$cli" evaluate "$data/mesh_bunny.off" --relief 0
grep -q -- "--relief" "$tmp/err" && ok || bad "--relief: the message does not name the option: $(cat "$tmp/err")"
expect_rc 2 "a light from behind" -- "$cli" evaluate "$data/mesh_bunny.off" --light 0,0,-1
grep -q -- "--light" "$tmp/err" && ok || bad "--light: the message does not name the option: $(cat "$tmp/err")"
expect_rc 2 "a light that is not a direction" -- "$cli" evaluate "$data/mesh_bunny.off" --light 1,2
expect_rc 2 "an unknown material" -- "$cli" evaluate "$data/mesh_bunny.off" --materials velvet
expect_rc 2 "a material named twice" -- "$cli" evaluate "$data/mesh_bunny.off" --materials lambert,phong,lambert
grep -q "'lambert' is named twice" "$tmp/err" && ok || bad "material named twice: $(cat "$tmp/err")"
expect_rc 3 "a missing mesh" -- "$cli" evaluate "$tmp/none.off"
grep -q "none.off" "$tmp/err" && ok || bad "missing mesh message: $(cat "$tmp/err")"
printf 'OFF\n3 1 0\n0 0 0\n1 0 0\n' > "$tmp/short.off"
expect_rc 3 "a truncated mesh" -- "$cli" evaluate "$tmp/short.off"
grep -q "short.off" "$tmp/err" && ok || bad "truncated mesh message: $(cat "$tmp/err")"
# A mesh that shows the camera no surface (every vertex at one point; a square seen edge-on)
# would give rows of zeros: it is refused, naming the file.
printf 'OFF\n3 1 0\n0 0 0\n0 0 0\n0 0 0\n3 0 1 2\n' > "$tmp/point.off"
expect_rc 3 "a mesh of one point" -- "$cli" evaluate "$tmp/point.off" --size 64 --spp 1
grep -q "point.off: seen from the front" "$tmp/err" && ok || bad "degenerate mesh message: $(cat "$tmp/err")"
printf 'v 0 0 0\nv 1 0 0\nv 1 0 1\nv 0 0 1\nf 1 2 3 4\n' > "$tmp/edge_on.obj"
expect_rc 3 "a square seen edge-on" -- "$cli" evaluate "$tmp/edge_on.obj" --size 64 --spp 1
grep -q "edge_on.obj: seen from the front" "$tmp/err" && ok || bad "edge-on mesh message: $(cat "$tmp/err")"
finish
