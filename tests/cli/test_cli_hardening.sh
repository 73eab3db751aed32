#!/usr/bin/env bash
# pelt-cli against hostile input (issue 11): each block is a hole found by attacking the CLI, run
# the way the attack ran it, with the exit code and message it must give now.
# Usage: test_cli_hardening.sh PELT_CLI EXAMPLES_DIR
set -u
cli=$1; examples=$2
source "$(dirname "$0")/lib.sh"
cd "$tmp"

# pfm W H VALUES...: a one-channel float image (PFM, bottom row first; rows given top first).
pfm() {
  python3 - "$@" <<'PY'
import struct, sys
out, w, h = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
v = [float(x) for x in sys.argv[4:]]
rows = [v[r * w:(r + 1) * w] for r in range(h)][::-1]
open(out, "wb").write(b"Pf\n%d %d\n-1.0\n" % (w, h) + struct.pack("<%df" % (w * h), *sum(rows, [])))
PY
}
oiiotool --pattern fill:color=0.5,0.4,0.3 4x2 3 -d uint8 -o photo.png 2>/dev/null

# 1. Depth edits whose columns step by 2^31..2^33 px: the hair counts wrapped and the groom wrote
#    past its arrays (SIGSEGV). Now loading refuses the plane, naming the entry, with exit 3.
row="0 4294966784 12884901888 12884905984"
pfm edits.pfm 4 2 $row $row
cat > steep.json <<'JSON'
{"format": "pelt-document", "version": "1.1", "photo": "photo.png", "depth_edits": "edits.pfm",
 "layers": [{"name": "f", "mode": "fill", "defaults": {"density": 1.0}}]}
JSON
for cmd in "groom steep.json -o steep.hair" "render steep.json -o steep.exr" "pack steep.json -o steep.pelt"; do
  expect_rc 3 "$cmd on absurd depth edits" -- "$cli" $cmd
  grep -q "steep.json: depth_edits ('edits.pfm'): holds a depth of 4.295e+09 px at pixel (1, 0)" err && ok || bad "$cmd: $(cat err)"
done
pfm nan.pfm 4 2 0 0 0 0 0 nan 0 0
sed 's/edits.pfm/nan.pfm/' steep.json > nan.json
expect_rc 3 "NaN in depth edits" -- "$cli" groom nan.json -o nan.hair
grep -q "not a finite number at pixel (1, 1)" err && ok || bad "NaN edits: $(cat err)"
[ ! -e steep.hair ] && [ ! -e steep.exr ] && [ ! -e steep.pelt ] && ok || bad "a refused document left outputs"

# A photo with values near 1e38 (and infinities): no NaN or Inf in any output channel.
oiiotool --pattern "checker:width=4:height=4:color1=1e38,1e38,1e38:color2=0.2,0.3,0.4" 32x32 3 -d float -o big.exr 2>/dev/null
cat > big.json <<'JSON'
{"format": "pelt-document", "version": "1.1", "photo": "big.exr",
 "layers": [{"name": "f", "mode": "fill", "defaults": {"density": 1.0, "length": 5, "photo_colour": 1.0}}]}
JSON
expect_rc 0 "render a photo of 1e38" -- "$cli" render big.json -o big_out.exr --png big_out.png --spp 4
oiiotool --stats big_out.exr 2>/dev/null | grep -E "NanCount|InfCount" > stats
[ "$(grep -c . stats)" -eq 2 ] && ! grep -qE "Count:.*[1-9]" stats && ok || bad "1e38 photo gave NaN/Inf: $(cat stats)"

# 2. Embedded images (data: URIs) and project entries were copied to predictable names in TMPDIR
#    and opened through any link planted there. Now they are decoded from memory: a render, pack,
#    validate and info with embedded images leave an empty TMPDIR empty, and work with no TMPDIR.
python3 - "$examples/dog_cushion_matte.png" <<'PY'
import base64, json, subprocess, sys
subprocess.run(["oiiotool", "--pattern", "fill:top=0.7,0.5,0.3:bottom=0.3,0.2,0.1", "64x48", "3", "-d", "uint8", "-o", "emb.png"], check=True)
subprocess.run(["oiiotool", "--pattern", "fill:left=0:right=1", "64x48", "1", "-d", "uint8", "-o", "emb_matte.png"], check=True)
uri = lambda f: "data:image/png;base64," + base64.b64encode(open(f, "rb").read()).decode()
doc = {"format": "pelt-document", "version": "1.1", "photo": uri("emb.png"),
       "layers": [{"name": "f", "mode": "fill", "matte": uri("emb_matte.png"), "defaults": {"density": 0.5, "length": 6}}]}
json.dump(doc, open("embedded.json", "w"))
PY
mkdir -p private_tmp
TMPDIR="$tmp/private_tmp" expect_rc 0 "render with embedded images" -- "$cli" render embedded.json -o emb.exr --spp 2
TMPDIR="$tmp/private_tmp" expect_rc 0 "pack with embedded images" -- "$cli" pack embedded.json -o emb.pelt --depth-cache
TMPDIR="$tmp/private_tmp" expect_rc 0 "validate a project" -- "$cli" validate emb.pelt
TMPDIR="$tmp/private_tmp" expect_rc 0 "render a project" -- "$cli" render emb.pelt -o emb2.exr --spp 2
TMPDIR="$tmp/private_tmp" expect_rc 0 "info on a project" -- "$cli" info emb.pelt
[ -z "$(ls -A private_tmp)" ] && ok || bad "TMPDIR is not empty: $(ls -A private_tmp)"
TMPDIR="$tmp/no/such/folder" expect_rc 0 "render with embedded images and no TMPDIR" -- "$cli" render embedded.json -o emb3.exr --spp 2
TMPDIR="$tmp/no/such/folder" expect_rc 0 "pack with no TMPDIR" -- "$cli" pack emb.pelt -o emb4.pelt

finish
