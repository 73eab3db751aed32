#!/usr/bin/env bash
# The fur's strands against the photo's (issue 30; docs/fidelity.md): pelt-cli orientation on a
# real photo, and an untouched `pelt-cli new` on the squirrel, whose direction, coherence, colour
# and brightness are held to margins a regression trips (measured 2026-12-24 with the field
# trusted from coherence 0.35, hairs lying in the surface and their length from the photo's
# strands (4.9 px here, 7.2 before): direction error 4.9 degrees, coherence ratio 1.14, strand
# ratio 1.17, detail 0.82, speckle ratio 1.22 (with the estimated lights of one colour; 1.67
# with each its own), noise ratio 0.17, shadow band 0.989 (its colour shift 0.16 Delta E),
# luminance 0.970, chromaticity 0.002 at 16 spp; before the photo's direction, 15.3 degrees and
# 0.77).
# Usage: test_cli_strands.sh PELT_CLI EXAMPLES_DIR
cli=$1 examples=$2
source "$(dirname "$0")/lib.sh"

# strand_checks LABEL CHECKS: the compare row in $tmp/out held to CHECKS, a Python dict of
# description -> condition on the row r; a failure names every check missed and the row.
strand_checks() {
  python3 - "$tmp/out" "$2" <<'PY' && ok || bad "$1: $(cat "$tmp/out")"
import json, sys
r = json.load(open(sys.argv[1]))["rows"][0]
checks = eval(sys.argv[2], {"r": r})
bad = [k + " (" + str({x: round(r[x], 4) for x in r if isinstance(r[x], float)}) + ")" for k, ok in checks.items() if not ok]
assert not bad, bad
PY
}

photo=$examples/animal_squirrel.jpg matte=$examples/squirrel_body.png

# The field: three float channels, coherence in [0, 1] and a unit direction inside the matte, zero
# outside; its picture; the summary.
expect_rc 0 "orientation of the squirrel" -- "$cli" orientation "$photo" --matte "$matte" -o "$tmp/field.exr" --picture "$tmp/field.png" --json
python3 - "$tmp/out" <<'PY' && ok || bad "orientation --json: $(cat "$tmp/out")"
import json, sys
j = json.load(open(sys.argv[1]))
assert j["width"] == 535 and j["height"] == 426, j
assert 15000 < j["pixels"] < 30000, j
assert 0.3 < j["mean_coherence"] < 0.8, j
# The strands' visible length (docs/fidelity.md): a squirrel small in its frame, short fur.
assert 3.0 <= j["dash_px"] <= 5.0 and 3.5 <= j["hair_length"] <= 6.5, j
PY
iinfo -v "$tmp/field.exr" | grep -q "channel list: coherence.Y, direction.X, direction.Y" && ok || bad "field channels: $(iinfo -v "$tmp/field.exr" | grep channel)"
# Channels in order coherence, direction x, y: coherence in [0, 1], the direction's components in [-1, 1].
oiiotool --stats "$tmp/field.exr" 2>&1 | python3 -c '
import re, sys
t = sys.stdin.read()
lo = [float(v) for v in re.search(r"Stats Min: ([-\d. ]+)", t).group(1).split()]
hi = [float(v) for v in re.search(r"Stats Max: ([-\d. ]+)", t).group(1).split()]
assert lo[0] >= 0 and hi[0] <= 1 and min(lo[1:]) >= -1.0001 and max(hi[1:]) <= 1.0001, (lo, hi)
' && ok || bad "the field's values out of range: $(oiiotool --stats "$tmp/field.exr" 2>&1 | grep -E "Min|Max")"
[ -s "$tmp/field.png" ] && ok || bad "no field picture"
expect_rc 2 "orientation to a PNG name" -- "$cli" orientation "$photo" -o "$tmp/field.png2.png"

# An untouched `new`: it follows the photo's strands, and the render keeps the photo's colour.
expect_rc 0 "new on the squirrel" -- "$cli" new "$photo" --matte "$matte" --holdout "$examples/squirrel_holdout.png" -o "$tmp/sq.pelt" --json
python3 -c 'import json, sys; j = json.load(open(sys.argv[1])); assert 3.5 <= j["length"] <= 6.5, j' "$tmp/out" && ok || bad "new's hair length: $(cat "$tmp/out")"
expect_rc 0 "render it" -- "$cli" render "$tmp/sq.pelt" -o "$tmp/sq.exr" --spp 16 --json
# A new document matches the plate (docs/rendering.md): the squirrel's JPEG measures edges of
# 0.61 px, no colour blur beyond them and little grain (0.001 in sRGB values).
python3 - "$tmp/out" <<'PY' && ok || bad "the squirrel's plate: $(cat "$tmp/out")"
import json, sys
p = json.load(open(sys.argv[1]))["plate"]
assert 0.45 <= p["blur_px"] <= 0.8 and p["chroma_blur_px"] < 0.4 and p["grain"] < 0.005 and p["chroma_grain"] < 0.005, p
PY
expect_rc 0 "render it without the plate's optics" -- "$cli" render "$tmp/sq.pelt" -o "$tmp/sq_raw.exr" --spp 16 --match-plate off --json
python3 -c 'import json, sys; assert "plate" not in json.load(open(sys.argv[1]))' "$tmp/out" && ok || bad "--match-plate off still matched: $(cat "$tmp/out")"
expect_rc 2 "--match-plate takes on or off" -- "$cli" render "$tmp/sq.pelt" -o "$tmp/sq_raw.exr" --match-plate maybe
# The same render at another seed, for the Monte Carlo noise (issue 30 section 4: at most 0.3 of
# the photo's fine detail at the default 16 spp; measured 0.217; 0.175 with the top coat and the
# threshold of 0.35, 2026-12-25, when its detail came to 0.855 from 0.827).
expect_rc 0 "render it at another seed" -- "$cli" render "$tmp/sq.pelt" -o "$tmp/sq_777.exr" --spp 16 --seed 777
expect_rc 0 "compare it" -- "$cli" compare "$photo" "$tmp/sq.exr" --matte "$matte" --second "$tmp/sq_777.exr" --json
strand_checks "the squirrel's strands" '{
    "direction_error_deg <= 8": r["direction_error_deg"] <= 8.0,
    "coherence_ratio >= 0.9": r["coherence_ratio"] >= 0.9,
    "strand_ratio 0.8-1.25": 0.8 <= r["strand_ratio"] <= 1.25,
    "detail_ratio 0.85-1.2": 0.85 <= r["detail_ratio"] <= 1.2,
    "speckle_ratio <= 1.5": r["speckle_ratio"] <= 1.5,
    "shadow band colour shift <= 1": r["halo_colour_shift"] <= 1.0,
    "noise_ratio <= 0.3": r["noise_ratio"] <= 0.3,
    "shadow band >= 0.9": r["halo_luminance_ratio"] >= 0.9,
    "luminance 0.93-1.07": 0.93 <= r["luminance_ratio"] <= 1.07,
    "chromaticity <= 0.01": r["chromaticity_delta"] <= 0.01,
    "far pixels unchanged": r["far_changed"] == 0.0,
}'

# The long-haired photo (the baboon, fur over most of the frame): an untouched `new` at 16 spp,
# measured 2026-12-24: direction error 5.3 degrees, coherence ratio 0.93, strand ratio 1.06, detail
# 1.05, speckle 0.55, noise 0.19, shadow band 0.95 (colour shift 0.81 Delta E), luminance 0.982,
# chromaticity 0.0003; before issue 30's sections 1-3, 15.5 degrees, 0.71, 0.96, 0.74, 0.63, 0.20;
# with the top coat (density 0.6) and the noise threshold 0.35, 2026-12-25: 5.1 degrees, 0.928,
# 1.05, 1.03, 0.54, 0.18, 0.962 (0.67), 0.981, 0.0007.
bphoto=$examples/animal_baboon.png bmatte=$examples/baboon_fur.png
expect_rc 0 "new on the baboon" -- "$cli" new "$bphoto" --matte "$bmatte" -o "$tmp/bab.pelt" --json
python3 -c 'import json, sys; j = json.load(open(sys.argv[1])); assert 4.5 <= j["length"] <= 7.0, j' "$tmp/out" && ok || bad "new's hair length on the baboon: $(cat "$tmp/out")"
expect_rc 0 "render the baboon" -- "$cli" render "$tmp/bab.pelt" -o "$tmp/bab.exr" --spp 16
expect_rc 0 "render the baboon at another seed" -- "$cli" render "$tmp/bab.pelt" -o "$tmp/bab_777.exr" --spp 16 --seed 777
expect_rc 0 "compare the baboon" -- "$cli" compare "$bphoto" "$tmp/bab.exr" --matte "$bmatte" --second "$tmp/bab_777.exr" --json
strand_checks "the baboon's strands" '{
    "direction_error_deg <= 8": r["direction_error_deg"] <= 8.0,
    "coherence_ratio >= 0.9": r["coherence_ratio"] >= 0.9,
    "strand_ratio 0.8-1.25": 0.8 <= r["strand_ratio"] <= 1.25,
    "detail_ratio 0.85-1.2": 0.85 <= r["detail_ratio"] <= 1.2,
    "speckle_ratio <= 1.0": r["speckle_ratio"] <= 1.0,
    "noise_ratio <= 0.3": r["noise_ratio"] <= 0.3,
    "shadow band >= 0.9": r["halo_luminance_ratio"] >= 0.9,
    "shadow band colour shift <= 1": r["halo_colour_shift"] <= 1.0,
    "luminance 0.95-1.05": 0.95 <= r["luminance_ratio"] <= 1.05,
    "chromaticity <= 0.01": r["chromaticity_delta"] <= 0.01,
}'

# Issue 31: strokes on a layer without a matte (two cheeks and the beard below the lip, as an
# artist paints them in the app, whose new photo has the calm relief of `new`) hold the figures of
# matte layers (the untouched `new` above): their shadow stays near their fur (the pixels far from
# it exactly the photo; 2.3 % of them changed before, the shadow cast over the whole face), falls
# only from the hairs past where they root (the photo shows that fur's shading already: the band
# 0.878 before, 0.958 after), and the fur keeps the photo's brightness and colour over where it
# covers (measured 2026-12-25 at 8 spp: luminance 0.971, chromaticity 0.003, band colour shift
# 0.88 Delta E, far 0; the beard's tips over the lip take their roots' colour).
python3 - "$tmp/strokes.json" "$bphoto" <<'PY'
import json, sys
def stroke(a, b, seed, n=12):
    pts = [[a[0] + (b[0] - a[0]) * i / n, a[1] + (b[1] - a[1]) * i / n, 1.0] for i in range(n + 1)]
    return {"tool": "grow", "radius": 18, "seed": seed, "points": pts, "params": {"length": 25, "density": 3, "photo_colour": 1.0}}
json.dump({"format": "pelt-document", "version": "1.7", "photo": sys.argv[2], "depth": {"multiplier": 0.15},
           "layers": [{"mode": "strokes", "defaults": {"length": 25, "density": 3, "photo_colour": 1.0},
                       "strokes": [stroke((95, 250), (95, 410), 11), stroke((425, 250), (425, 410), 12), stroke((200, 468), (312, 468), 13)]}]},
          open(sys.argv[1], "w"))
PY
expect_rc 0 "render the baboon's strokes" -- "$cli" render "$tmp/strokes.json" -o "$tmp/strokes.exr" --spp 8
oiiotool "$tmp/strokes.exr" --ch fur.A --cadd -0.9 --cmul 1000 --clamp:min=0:max=1 -o "$tmp/strokes_fur.png" && ok || bad "the strokes' fur matte"
expect_rc 0 "compare the strokes" -- "$cli" compare "$bphoto" "$tmp/strokes.exr" --matte "$tmp/strokes_fur.png" --erode 0 --json
strokes_checks() {
    strand_checks "$1" '{
    "nothing changed far from the fur": r["far_changed"] == 0.0,
    "luminance 0.95-1.05": 0.95 <= r["luminance_ratio"] <= 1.05,
    "chromaticity <= 0.01": r["chromaticity_delta"] <= 0.01,
    "shadow band >= 0.9": r["halo_luminance_ratio"] >= 0.9,
    "shadow band colour shift <= 1": r["halo_colour_shift"] <= 1.0,
}'
}
strokes_checks "the baboon's strokes without a matte"
# The same on the cat: the bundled re-groomed face (eight strokes, no matte, a holdout over the
# eyes; measured 2026-12-25 at 8 spp: luminance 1.018, chromaticity 0.001, band 0.98, colour shift
# 0.25 Delta E, far 0).
expect_rc 0 "render the cat's strokes" -- "$cli" render "$examples/cat_regroomed.json" -o "$tmp/cat_strokes.exr" --spp 8
oiiotool "$tmp/cat_strokes.exr" --ch fur.A --cadd -0.9 --cmul 1000 --clamp:min=0:max=1 -o "$tmp/cat_strokes_fur.png" && ok || bad "the cat strokes' fur matte"
expect_rc 0 "compare the cat's strokes" -- "$cli" compare "$examples/cat_chelsea.png" "$tmp/cat_strokes.exr" --matte "$tmp/cat_strokes_fur.png" --erode 0 --json
strokes_checks "the cat's strokes without a matte"
finish
