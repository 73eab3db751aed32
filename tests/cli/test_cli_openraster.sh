#!/usr/bin/env bash
# An OpenRaster file from another program (Krita, GIMP, MyPaint: no Pelt namespace in its stack)
# opens as a new document on its merged image, instead of being refused; one without a merged
# image, or that is no OpenRaster file, is refused naming the file and what is wrong.
# Usage: test_cli_openraster.sh PELT_CLI EXAMPLES_DIR
cli=$1 examples=$2
source "$(dirname "$0")/lib.sh"

# An .ora as Krita writes one: mimetype first and stored, stack.xml, a layer, the merged image and
# a thumbnail. MERGED=0 leaves the merged image out; MIME sets the mimetype.
make_ora() {  # make_ora OUT [MERGED] [MIME]
    python3 - "$1" "$examples/cat_chelsea.png" "${2:-1}" "${3:-image/openraster}" <<'PY'
import sys, zipfile
out, photo, merged, mime = sys.argv[1], sys.argv[2], sys.argv[3] == "1", sys.argv[4]
png = open(photo, "rb").read()
stack = ('<?xml version="1.0" encoding="UTF-8"?>\n<image version="0.0.5" w="451" h="300" xres="72" yres="72">'
         '<stack><layer name="Background" src="data/layer0.png" x="0" y="0" opacity="1" visibility="visible"/></stack></image>\n')
with zipfile.ZipFile(out, "w") as z:
    z.writestr(zipfile.ZipInfo("mimetype"), mime, compress_type=zipfile.ZIP_STORED)
    z.writestr("stack.xml", stack, compress_type=zipfile.ZIP_DEFLATED)
    z.writestr("data/layer0.png", png)
    if merged:
        z.writestr("mergedimage.png", png)
    z.writestr("Thumbnails/thumbnail.png", png)
PY
}
make_ora "$tmp/krita.ora"
expect_rc 0 "new on an OpenRaster file" -- "$cli" new "$tmp/krita.ora" -o "$tmp/from_ora.pelt" --picture-spp 1 --json
grep -q '"width":451' "$tmp/out" && grep -q '"height":300' "$tmp/out" && ok || bad "the new document's size: $(head -c 300 "$tmp/out")"
# The project keeps the merged image's bytes as its photo.
unzip -p "$tmp/from_ora.pelt" data/photo.png >"$tmp/photo.png" 2>"$tmp/err" && cmp -s "$tmp/photo.png" "$examples/cat_chelsea.png" && ok ||
    bad "the project's photo is not the merged image: $(cat "$tmp/err")"
expect_rc 0 "the new project validates" -- "$cli" validate "$tmp/from_ora.pelt"
expect_rc 0 "and renders" -- "$cli" render "$tmp/from_ora.pelt" --spp 1 -o "$tmp/r.exr"

make_ora "$tmp/nomerged.ora" 0
expect_rc 3 "an OpenRaster file without its merged image" -- "$cli" new "$tmp/nomerged.ora" -o "$tmp/x.pelt"
grep -q "nomerged.ora" "$tmp/err" && grep -q "mergedimage.png" "$tmp/err" && ok || bad "no merged image: $(cat "$tmp/err")"
[ ! -e "$tmp/x.pelt" ] && ok || bad "a refused .ora wrote a project"
make_ora "$tmp/mime.ora" 1 "image/png"
expect_rc 3 "a zip that says it is something else" -- "$cli" new "$tmp/mime.ora" -o "$tmp/x.pelt"
grep -q "mime.ora" "$tmp/err" && grep -q "image/openraster" "$tmp/err" && ok || bad "wrong mimetype: $(cat "$tmp/err")"
printf 'not a zip at all' >"$tmp/junk.ora"
expect_rc 3 "an .ora that is no zip" -- "$cli" new "$tmp/junk.ora" -o "$tmp/x.pelt"
grep -q "junk.ora" "$tmp/err" && ok || bad "junk: $(cat "$tmp/err")"
finish
