#!/usr/bin/env bash
# pelt-cli against hostile input (issue 11): each block is a hole found by attacking the CLI, run
# the way the attack ran it, with the exit code and message it must give now.
# Usage: test_cli_hardening.sh PELT_CLI EXAMPLES_DIR
set -u
cli=$1; examples=$2
source "$(dirname "$0")/lib.sh"
cd "$tmp"

# capped KB COMMAND...: runs COMMAND under an address-space cap of KB, as the attack did. An
# AddressSanitizer build maps terabytes of shadow memory and cannot start under a cap: there the
# command runs uncapped (the sanitizer's own allocator still catches a runaway allocation).
asan=0
if ldd "$cli" 2>/dev/null | grep -q libasan; then
  asan=1
  capped() { shift; "$@"; }
else
  capped() { local kb=$1; shift; (ulimit -v "$kb"; exec "$@"); }
fi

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

# 4. An output equal to an input destroyed it. Now every command refuses, with exit 2 naming both
#    and before any work, an output that is an input: by name, through a symlink, a hard link.
cp "$examples/dog_chicky_512.png" dog.png
cat > dog.json <<'JSON'
{"format": "pelt-document", "version": "1.1", "photo": "dog.png",
 "layers": [{"name": "f", "mode": "fill", "defaults": {"density": 0.05, "length": 6}}]}
JSON
ln -sf dog.png dog_link.png; ln -f dog.png dog_hard.png; ln -sf dog.json dog_link.json
sum_before=$(md5sum dog.png dog.json | md5sum)
expect_rc 2 "groom -o its own document" -- "$cli" groom dog.json -o dog.json --format hair
grep -q "'dog.json' is the same file as 'dog.json'" err && ok || bad "groom onto doc: $(cat err)"
expect_rc 2 "render --png onto its photo" -- "$cli" render dog.json -o d.exr --png dog.png
grep -q -- "--png 'dog.png' is the same file as" err && ok || bad "render onto photo: $(cat err)"
expect_rc 2 "render --png onto a symlink to its photo" -- "$cli" render dog.json -o d.exr --png dog_link.png
expect_rc 2 "render --png onto a hard link to its photo" -- "$cli" render dog.json -o d.exr --png dog_hard.png
expect_rc 2 "groom --preview onto the photo" -- "$cli" groom dog.json -o d.hair --preview dog.png
expect_rc 2 "groom onto a link to the document" -- "$cli" groom dog_link.json -o dog.json --format pbrt
oiiotool dog.png -d float -o dog.exr 2>/dev/null; cp dog.exr dog_orig.exr
expect_rc 2 "depth -o its own photo" -- "$cli" depth dog.exr -o dog.exr
expect_rc 2 "depth --shaded onto the photo" -- "$cli" depth dog.png -o d.exr --shaded dog.png
expect_rc 2 "two outputs the same file" -- "$cli" depth dog.png -o d.exr --shaded s.png --skewed s.png
grep -q "are the same file" err && ok || bad "same outputs: $(cat err)"
cmp -s dog.exr dog_orig.exr && [ "$(md5sum dog.png dog.json | md5sum)" = "$sum_before" ] && ok || bad "an input was changed"
[ ! -e d.exr ] && [ ! -e d.hair ] && ok || bad "a refused command wrote an output"
chmod 555 . 2>/dev/null; mkdir -p ro && chmod 555 ro
if [ "$(id -u)" -ne 0 ]; then
  expect_rc 2 "unwritable output folder" -- "$cli" render dog.json -o ro/d.exr
fi
chmod 755 . ro
expect_rc 2 "missing output folder checked before the render" -- "$cli" render dog.json -o d.exr --png no/such/d.png
grep -q "folder 'no/such' does not exist" err && ok || bad "missing folder: $(cat err)"
[ ! -e d.exr ] && ok || bad "render wrote its EXR before finding the PNG folder missing"

# 5. The hair budget now counts control points and everything resident; new and pack take
#    --max-hairs; a HAIR file larger than the free disk is refused before it is written.
expect_rc 1 "new --max-hairs" -- "$cli" new dog.png -o n.pelt --max-hairs 100
grep -q "over the budget of 100" err && ok || bad "new budget: $(cat err)"
expect_rc 1 "pack --max-hairs" -- "$cli" pack dog.json -o p.pelt --max-hairs 100
expect_rc 1 "render --max-hairs" -- "$cli" render dog.json -o r.exr --max-hairs 100
sed 's/"length": 6}/"length": 6, "curl": 3, "curl_radius": 0.1, "density": 40}/; s/"density": 0.05, //' dog.json > curly.json
# (Not under ASan: uncapped, this budget is the whole machine.)
if [ "$asan" -eq 0 ]; then
  expect_rc 1 "curly hairs budgeted at their control points" -- capped 4000000 "$cli" groom curly.json -o c.hair
  grep -q "up to 49 control points each" err && grep -q "memory budget" err && ok || bad "curly budget: $(cat err)"
fi
if [ -d /dev/shm ] && mkdir -p small && mount -t tmpfs -o size=1m tmpfs small 2>/dev/null; then
  expect_rc 1 "HAIR file larger than the disk" -- "$cli" groom dog.json -o small/d.hair
  grep -q "its folder has only" err && ok || bad "disk check: $(cat err)"
  [ -z "$(ls -A small)" ] && ok || bad "a refused HAIR left files: $(ls -A small)"
  umount small
fi

# 7. A killed command left hidden temporaries; the next run in that folder removes those whose
#    process is gone, and keeps those of a running one.
sleep 1000 & live=$!
dead=$(bash -c 'echo $$')
printf x > ".d.hair.pelt-tmp-$dead-0"; printf x > ".d.exr.pelt-tmp-$dead-3"; printf x > ".p.pelt.save-$dead-1"
printf x > ".d.hair.pelt-tmp-$live-0"
expect_rc 0 "groom after a killed one" -- "$cli" groom dog.json -o d.hair
[ ! -e ".d.hair.pelt-tmp-$dead-0" ] && [ ! -e ".d.exr.pelt-tmp-$dead-3" ] && [ ! -e ".p.pelt.save-$dead-1" ] && ok || bad "stale temporaries kept: $(ls -A | grep tmp)"
[ -e ".d.hair.pelt-tmp-$live-0" ] && ok || bad "a running process's temporary was removed"
kill $live; rm -f ".d.hair.pelt-tmp-$live-0"
# A temporary name planted as a symlink is never followed.
printf keep > victim.txt
for n in 0 1 2 3 4 5 6 7 8 9; do ln -sf victim.txt ".r.exr.pelt-tmp-99999-$n"; done
expect_rc 0 "render beside planted links" -- "$cli" render dog.json -o r.exr --spp 1
[ "$(cat victim.txt)" = keep ] && ok || bad "a planted link was written through"
# A render killed between its EXR and PNG leaves neither new: both are renamed only when both are
# complete. Kill it while it works and look for a half-written pair.
cp r.exr r_old.exr; printf old > r.png
"$cli" render dog.json -o r.exr --png r.png --spp 64 >/dev/null 2>&1 & pid=$!
sleep 0.5; kill -9 $pid 2>/dev/null; wait $pid 2>/dev/null
{ cmp -s r.exr r_old.exr && [ "$(cat r.png)" = old ]; } || { ! cmp -s r.exr r_old.exr && [ "$(cat r.png)" != old ]; } && ok || bad "a killed render left a new EXR beside an old PNG"

# 8. EXR bytes are the same on every run (OpenImageIO stamped a DateTime).
"$cli" render dog.json -o e1.exr --spp 1 >/dev/null 2>&1; sleep 1.1
"$cli" render dog.json -o e2.exr --spp 1 >/dev/null 2>&1
cmp -s e1.exr e2.exr && ok || bad "two renders of one document differ in bytes"
"$cli" depth dog.png -o z1.exr >/dev/null 2>&1; sleep 1.1; "$cli" depth dog.png -o z2.exr >/dev/null 2>&1
cmp -s z1.exr z2.exr && ok || bad "two depth maps differ in bytes"
"$cli" pack dog.json -o c1.pelt --depth-cache >/dev/null 2>&1; sleep 1.1; "$cli" pack dog.json -o c2.pelt --depth-cache >/dev/null 2>&1
cmp -s c1.pelt c2.pelt && ok || bad "two packs with a depth cache differ in bytes"
! oiiotool --info -v e1.exr 2>/dev/null | grep -q DateTime && ok || bad "the EXR has a DateTime"

# 6. Exit codes and messages.
sed 's/"photo": "dog.png",/"photo": "dog.png", "render": {"samples_per_pixel": 5000},/' dog.json > spp.json
for cmd in "render spp.json -o s.exr" "pack spp.json -o s.pelt" "info spp.json"; do
  expect_rc 3 "$cmd: samples_per_pixel above 4096" -- "$cli" $cmd
  grep -q "spp.json: render.samples_per_pixel: must be a whole number in \[1, 4096\] (got 5000)" err && ok || bad "$cmd spp: $(cat err)"
done
for size in 1x1 1x7 7x1; do
  oiiotool --pattern fill:color=0.5,0.5,0.5 $size 3 -d uint8 -o tiny_$size.png 2>/dev/null
  expect_rc 3 "new on a $size photo" -- "$cli" new tiny_$size.png -o tiny.pelt
  grep -q "tiny_$size.png: is .* pixels; fur needs a photo of at least 2 x 2" err && ok || bad "new $size: $(cat err)"
done
for seed in 18446744073709551616 -1 1e23 0x10 ""; do
  expect_rc 2 "--seed '$seed'" -- "$cli" render dog.json -o s.exr --seed="$seed"
  grep -q -- "--seed" err && ok || bad "seed '$seed': $(cat err)"
done
expect_rc 0 "--seed 2^64-1" -- "$cli" render dog.json -o s.exr --spp 1 --seed 18446744073709551615
ln -sf loop_a.png loop_b.png; ln -sf loop_b.png loop_a.png
expect_rc 3 "a symlink loop" -- "$cli" depth loop_a.png -o l.exr
grep -q "loop_a.png: cannot be opened: Too many levels of symbolic links" err && ok || bad "loop: $(cat err)"
oiiotool --pattern fill:color=1 3x3 1 -d uint8 -o small_matte.png 2>/dev/null
sed 's/"mode": "fill",/"mode": "fill", "matte": "small_matte.png",/' dog.json > badmatte.json
expect_rc 3 "a matte of the wrong size" -- "$cli" groom badmatte.json -o b.hair
grep -q "badmatte.json: layers\[0\].matte: .*small_matte.png: matte is 3x3 but the photo is 512x" err && ok || bad "matte message: $(cat err)"
pfm small_edits.pfm 2 2 0 0 0 0
sed 's/"photo": "dog.png",/"photo": "dog.png", "depth_edits": "small_edits.pfm",/' dog.json > badedits.json
expect_rc 3 "depth edits of the wrong size" -- "$cli" groom badedits.json -o b.hair
grep -q "badedits.json: depth_edits: is 2 x 2" err && ok || bad "edits message: $(cat err)"
# One problem (a matte two layers share) is reported once.
"$cli" pack dog.json -o v.pelt --force >/dev/null 2>&1
python3 - <<'PY'
import zipfile
src = zipfile.ZipFile("v.pelt"); out = zipfile.ZipFile("v2.pelt", "w")
for i in src.infolist():
    data = src.read(i.filename)
    if i.filename == "data/document.json":
        import json; d = json.loads(data)
        d["layers"] = [dict(d["layers"][0], matte="data/m.png"), dict(d["layers"][0], matte="data/m.png")]
        data = json.dumps(d).encode()
    out.writestr(i, data)
out.writestr("data/m.png", b"not a png")
out.close()
PY
expect_rc 3 "validate a damaged matte two layers share" -- "$cli" validate v2.pelt
[ "$(grep -c "data/m.png" err)" -eq 1 ] && ok || bad "validate repeats a problem: $(cat err)"
# stack.xml w="1000000" is in the stated range (refused only for its pixel count, with that reason).
python3 - <<'PY'
import zipfile
src = zipfile.ZipFile("v.pelt"); out = zipfile.ZipFile("w.pelt", "w")
for i in src.infolist():
    data = src.read(i.filename)
    if i.filename == "stack.xml":
        import re; data = re.sub(rb'<image([^>]*) w="\d+"', rb'<image\1 w="1000000"', data, count=1)
    out.writestr(i, data)
out.close()
PY
expect_rc 3 "stack.xml w=1000000" -- "$cli" info w.pelt
! grep -q "out of range" err && grep -q "1000000 x" err && ok || bad "w=1000000: $(cat err)"
# unpack onto a full disk: the reason, and no partial folder.
if mkdir -p full && mount -t tmpfs -o size=64k tmpfs full 2>/dev/null; then
  expect_rc 1 "unpack onto a full disk" -- "$cli" unpack v.pelt -o full/out
  grep -q "No space left on device" err && ok || bad "unpack full disk: $(cat err)"
  [ ! -e full/out ] && ok || bad "unpack left a partial folder: $(ls -R full | head)"
  umount full
fi

# Library messages: PNGs with a malformed iCCP profile, a bad ancillary CRC and an out-of-range gAMA
# read with nothing from libpng on stderr (OpenImageIO's handlers take its warnings).
python3 - <<'PY'
import struct, zlib
def chunk(t, d, bad=False): return struct.pack(">I", len(d)) + t + d + struct.pack(">I", (zlib.crc32(t + d) ^ bad) & 0xffffffff)
raw = b"".join(b"\x00" + bytes([128, 100, 80]) * 4 for _ in range(4))
prof = bytearray(132); struct.pack_into(">I", prof, 0, 132); prof[36:40] = b"acsp"; prof[16:20] = b"RGB "
png = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 4, 4, 8, 2, 0, 0, 0)) +
       chunk(b"iCCP", b"bogus\x00\x00" + zlib.compress(bytes(prof))) + chunk(b"tEXt", b"Comment\x00hi", True) +
       chunk(b"gAMA", struct.pack(">I", 0)) + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))
open("warn.png", "wb").write(png)
PY
expect_rc 0 "depth of a PNG with odd chunks" -- "$cli" depth warn.png -o warn.exr
[ ! -s err ] && ok || bad "library messages on stderr: $(cat err)"

# A PNG whose image data is damaged (its CRC fixed up): one message, Pelt's, naming the file.
python3 - "$examples/dog_chicky_512.png" <<'PY'
import struct, sys, zlib
d = bytearray(open(sys.argv[1], "rb").read()); i = 8
while i < len(d):
    n = struct.unpack(">I", d[i:i + 4])[0]
    if d[i + 4:i + 8] == b"IDAT":
        for k in range(i + 108, i + 408): d[k] ^= 0x55
        d[i + 8 + n:i + 12 + n] = struct.pack(">I", zlib.crc32(bytes(d[i + 4:i + 8 + n])) & 0xffffffff)
        break
    i += 12 + n
open("badidat.png", "wb").write(d)
# A 300-byte PNG whose text chunk declares 1.8 GB: libpng allocated it all before finding the end.
d = open(sys.argv[1], "rb").read()
open("bigchunk.png", "wb").write(d[:33] + struct.pack(">I", 1785750874) + b"tEXt" + b"Exif:ImageHistory" + b"\0" * 200)
PY
expect_rc 3 "a PNG with damaged image data" -- "$cli" depth badidat.png -o bad.exr
[ "$(grep -c . err)" -eq 1 ] && grep -q "^pelt-cli: error: badidat.png: corrupt" err && ok || bad "damaged PNG messages: $(cat err)"
expect_rc 3 "a PNG chunk longer than the file" -- capped 1500000 "$cli" depth bigchunk.png -o big.exr
grep -q "bigchunk.png: corrupt or truncated image: PNG chunk 'tEXt' declares 1785750874 bytes" err && [ "$(grep -c . err)" -eq 1 ] && ok || bad "long chunk: $(cat err)"

# A 590-byte EXR whose attribute declares 540 MB: OpenEXR allocated it before finding the end
# (2.8 s, 520 MB; found by fuzzing). A data window past the pixel limit is refused before OpenEXR
# allocates its offset table.
python3 - <<'PY'
import struct
head = b"v/1\x01" + struct.pack("<I", 2)
attr = lambda name, typ, data: name + b"\0" + typ + b"\0" + struct.pack("<i", len(data)) + data
open("longattr.exr", "wb").write(head + b"Software\0string\0" + struct.pack("<i", 540422520) + b"x" * 500)
open("bigwindow.exr", "wb").write(head + attr(b"channels", b"chlist", b"Y\0" + struct.pack("<iBBBBii", 1, 0, 0, 0, 0, 1, 1) + b"\0") +
    attr(b"compression", b"compression", b"\0") + attr(b"dataWindow", b"box2i", struct.pack("<4i", 0, 0, 0, 199999999)) +
    attr(b"displayWindow", b"box2i", struct.pack("<4i", 0, 0, 0, 199999999)) + attr(b"lineOrder", b"lineOrder", b"\0") +
    attr(b"pixelAspectRatio", b"float", struct.pack("<f", 1)) + attr(b"screenWindowCenter", b"v2f", struct.pack("<2f", 0, 0)) +
    attr(b"screenWindowWidth", b"float", struct.pack("<f", 1)) + b"\0" + b"\0" * 64)
PY
expect_rc 3 "an EXR attribute longer than the file" -- capped 1500000 "$cli" depth longattr.exr -o la.exr
grep -q "longattr.exr: corrupt or truncated image: EXR attribute 'Software' declares 540422520 bytes" err && ok || bad "long attribute: $(cat err)"
expect_rc 3 "an EXR data window past the pixel limit" -- "$cli" depth bigwindow.exr -o bw.exr
grep -q "bigwindow.exr: image data window is 1 x 200000000 (200 megapixels), over the limit of 100 megapixels" err && ok || bad "big window: $(cat err)"
expect_rc 3 "an EXR data window the file cannot hold" -- "$cli" depth bigwindow.exr -o bw.exr --max-megapixels 1000
grep -q "needs 1600000000 bytes of line offsets" err && ok || bad "offset table: $(cat err)"

# --- Issue 29: outputs that replaced devices and inputs, unbounded compare and evaluate, NaN, ---
# --- outputs published together, exit codes, farm-regions.sh. ---
scripts=$(cd "$examples/../scripts" && pwd)
oiiotool --pattern noise:type=uniform:seed=1 48x32 3 -d uint8 -o na.png 2>/dev/null
oiiotool --pattern noise:type=uniform:seed=2 48x32 3 -d uint8 -o nb.png 2>/dev/null
oiiotool --pattern fill:color=1 48x32 1 -d uint8 -o nm.png 2>/dev/null

# 1. compare --map naming one of its own inputs: refused (2), the input as it was.
for victim in na.png nb.png nm.png; do
  sum=$(md5sum < "$victim")
  expect_rc 2 "compare --map $victim (an input)" -- "$cli" compare na.png nb.png --metric flip --mask nm.png --map "$victim"
  grep -q "is the same file as" err && [ "$(md5sum < "$victim")" = "$sum" ] && ok || bad "--map $victim: $(cat err)"
done

# 2. Outputs at names that hold a FIFO, a device node or a symbolic link: refused (2), left as they are.
mkfifo pipe.png pipe.exr
ln -s na.png link.png
specials="pipe.png link.png"
if [ "$(id -u)" -eq 0 ] && mknod null.png c 1 3 2>/dev/null && mknod null.exr c 1 3 2>/dev/null; then specials="$specials null.png"; fi
cat > tiny.json <<'JSON'
{"format": "pelt-document", "version": "1.1", "photo": "na.png",
 "layers": [{"name": "f", "mode": "fill", "defaults": {"density": 1.0, "length": 4}}]}
JSON
for name in $specials; do
  expect_rc 2 "compare --map $name" -- "$cli" compare na.png nb.png --metric flip --map "$name"
  grep -q -- "--map '$name' is a" err && ok || bad "--map $name: $(cat err)"
  expect_rc 2 "render --png $name" -- "$cli" render tiny.json -o t.exr --png "$name" --spp 1
  grep -q -- "--png '$name' is a" err && ok || bad "--png $name: $(cat err)"
done
[ -p pipe.png ] && [ -L link.png ] && ok || bad "a FIFO or link was replaced"
if [ -e null.exr ]; then
  expect_rc 2 "render -o a device" -- "$cli" render tiny.json -o null.exr --spp 1
  expect_rc 2 "depth -o a device" -- "$cli" depth na.png -o null.exr
  [ -c null.png ] && [ -c null.exr ] && ok || bad "a device node became a regular file"
fi
expect_rc 2 "depth -o a FIFO" -- "$cli" depth na.png -o pipe.exr
grep -q "is a FIFO" err && [ -p pipe.exr ] && ok || bad "depth -o FIFO: $(cat err)"
[ ! -e t.exr ] && ok || bad "a refused render wrote its EXR"

# evaluate --out: a file is not a folder (2); a picture name in it that holds a FIFO (2), before any work.
D=$examples/../tests/data
touch outfile
expect_rc 2 "evaluate --out FILE" -- "$cli" evaluate "$D/mesh_bunny.off" --out outfile
grep -q "is not a folder" err && ok || bad "evaluate --out FILE: $(cat err)"
mkdir -p evout && mkfifo evout/lambert_picture.png
expect_rc 2 "evaluate --out with a FIFO in it" -- timeout 60 "$cli" evaluate "$D/mesh_bunny.off" --out evout
grep -q "lambert_picture.png' is a FIFO" err && ok || bad "evaluate --out FIFO: $(cat err)"

# 4. compare's memory budget, from the headers before the pictures are read: a 3000 x 3000 pair
#    under a 1.2 GB address space is refused with the numbers (it ended in OpenCV's "u != 0").
if [ "$asan" -eq 0 ]; then
  oiiotool --pattern noise:type=uniform 3000x3000 3 -d uint8 -o huge.png 2>/dev/null
  expect_rc 1 "compare over the memory budget" -- capped 1200000 "$cli" compare huge.png huge.png --metric all
  grep -q "huge.png: 3000 x 3000: comparing it by all would need about 1.22 GB, over the memory budget" err && ok || bad "compare budget: $(cat err)"
fi

# 5. evaluate's meshes: stacked copies of one triangle, counts the file cannot hold, a polygon of
#    millions of vertices, absurd depth: refused (3) at once, naming the mesh.
python3 - <<'PY'
open("stack.obj", "w").write("v 0 0 0\nv 1 0 0\nv 0 1 0\n" + "f 1 2 3\n" * 20000)
open("counts.off", "w").write("OFF\n3 90000000 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")
open("poly.obj", "w").write("v 0 0 0\nv 1 0 0\nv 0 1 0\nf " + " ".join(["1 2 3"] * 400000) + "\n")
open("deep.obj", "w").write("v 0 0 -1e12\nv 1 0 1e12\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\n")
PY
expect_rc 3 "stacked faces" -- timeout 60 "$cli" evaluate stack.obj
grep -q "stack.obj: seen from the front its faces cover the picture 10000 times over" err && ok || bad "stacked: $(cat err)"
expect_rc 3 "counts the file cannot hold" -- capped 1500000 "$cli" evaluate counts.off
grep -q "counts.off: line 2: declares 3 vertices and 90000000 faces, more than its" err && ok || bad "counts: $(cat err)"
expect_rc 3 "a polygon of a million vertices" -- capped 1500000 "$cli" evaluate poly.obj
grep -q "poly.obj: line 4: a face has more than 1000 vertices" err && ok || bad "polygon: $(cat err)"
expect_rc 3 "a mesh 1e12 deep" -- timeout 60 "$cli" evaluate deep.obj
grep -q "deep.obj: is 2e+12 times deeper" err && ok || bad "deep: $(cat err)"

# 6. NaN through every number option: usage errors (2), not a guard switched off.
expect_rc 2 "--max-megapixels nan" -- "$cli" compare na.png nb.png --metric flip --max-megapixels nan
grep -q "'nan' is not a finite number" err && ok || bad "max-megapixels nan: $(cat err)"
expect_rc 2 "new --max-megapixels nan" -- "$cli" new na.png -o nan.pelt --max-megapixels nan
for opt in --albedo --interior --relief --ppd; do
  expect_rc 2 "evaluate $opt nan" -- "$cli" evaluate "$D/mesh_bunny.off" "$opt" nan
done
expect_rc 2 "depth --multiplier inf" -- "$cli" depth na.png -o d.exr --multiplier inf

# 8. Exit codes and silent no-ops: all usage errors now, with what is wrong.
expect_rc 2 "a light of no length" -- "$cli" evaluate "$D/mesh_bunny.off" --light 0,0,1e-40
grep -q -- "--light: expected X,Y,Z with Z > 0" err && ! grep -q "lights.manual" err && ok || bad "light: $(cat err)"
expect_rc 2 "--metric ssim --map" -- "$cli" compare na.png nb.png --metric ssim --map m.png
grep -q "goes with --metric flip or all" err && [ ! -e m.png ] && ok || bad "ssim --map: $(cat err)"
expect_rc 2 "--metric all --matte" -- "$cli" compare na.png nb.png --metric all --matte nm.png
grep -q "use --mask" err && ok || bad "all --matte: $(cat err)"
expect_rc 2 "--map x.exr" -- "$cli" compare na.png nb.png --metric flip --map x.exr
grep -q "must end in .png" err && [ ! -e x.exr ] && ok || bad "--map x.exr: $(cat err)"
expect_rc 2 "groom --format against the name" -- "$cli" groom tiny.json -o t.pbrt --format hair
grep -q "disagree" err && ok || bad "groom format: $(cat err)"

# 7. Outputs published together: two renders to the same names at once both finish, and every time
#    the EXR and PNG are one set (their tags agree, 'pelt-cli outputs' says so); a set mixed by
#    hand is told apart (3).
for round in 1 2 3; do
  "$cli" render tiny.json -o same.exr --png same.png --spp 2 --seed 1 >/dev/null 2>r1 & p1=$!
  "$cli" render tiny.json -o same.exr --png same.png --spp 2 --seed 2 >/dev/null 2>r2 & p2=$!
  wait $p1 && wait $p2 && ok || bad "round $round: a concurrent render failed: $(cat r1 r2)"
  expect_rc 0 "round $round: one set" -- "$cli" outputs same.exr same.png
done
"$cli" render tiny.json -o other.exr --png other.png --spp 2 --seed 3 >/dev/null 2>&1
cp other.exr same.exr
expect_rc 3 "a half-published set" -- "$cli" outputs same.exr same.png
grep -q "same.png: from another run than same.exr" err && ok || bad "mixed set: $(cat err)"
ls -a | grep -q "^\.same\..*pelt-tmp" && bad "temporaries left: $(ls -a | grep "^\.same")" || ok

# 9. farm-regions.sh: any name, and a large grid in one pass.
cp tiny.json ./-tiny.json
PELT_CLI=$cli bash "$scripts/farm-regions.sh" -- -tiny.json 2x2 "-parts" --spp 1 >jobs 2>err && ok || bad "farm-regions.sh on -tiny.json: $(cat err)"
mkdir -p ./-parts
job=$(sed -n 1p jobs)
bash -c "$job" >out 2>err && [ -f ./-parts/region-0-0.exr ] && ok || bad "the job for -tiny.json ($job): $(cat err)"
PELT_CLI=$cli bash "$scripts/farm-regions.sh" --help >out 2>&1 && grep -q "^usage:" out && ok || bad "farm-regions.sh --help: $(cat out)"
oiiotool --pattern fill:color=0.5 999x999 3 -d uint8 -o wide.png 2>/dev/null
sed 's/na.png/wide.png/' tiny.json > wide.json
PELT_CLI=$cli timeout 60 bash "$scripts/farm-regions.sh" wide.json 999x999 parts >jobs 2>err && [ "$(wc -l <jobs)" -eq 998001 ] && ok ||
  bad "farm-regions.sh 999x999: $(wc -l <jobs) lines, $(cat err)"

finish
