#!/usr/bin/env bash
# Splits a Pelt render into regions for a render farm (docs/rendering.md, "Rendering on a farm").
#
#   scripts/farm-regions.sh DOC COLUMNSxROWS OUTDIR [pelt-cli render options...]
#       prints one `pelt-cli render DOC --region X,Y,W,H -o OUTDIR/region-R-C.exr ...` command a
#       line, one line per region (job array task N runs line N: sed -n "${N}p")
#   scripts/farm-regions.sh --assemble DOC COLUMNSxROWS OUTDIR WHOLE.exr
#       prints the oiiotool command that puts the regions together into WHOLE.exr
#
# The regions tile the picture exactly (no overlap, no gap): column c spans
# floor(c W / COLUMNS) .. floor((c + 1) W / COLUMNS), rows alike. Each region's EXR holds its pixels
# as its data window inside the whole picture's display window, bit for bit the whole render's, so
# adding them (oiiotool --add: zero outside each data window) gives the whole render exactly.
# PELT_CLI names the pelt-cli to print (default: pelt-cli).
set -euo pipefail

usage() {
    echo "usage: $0 DOC COLUMNSxROWS OUTDIR [pelt-cli render options...]" >&2
    echo "       $0 --assemble DOC COLUMNSxROWS OUTDIR WHOLE.exr" >&2
    exit 2
}

assemble=0
if [[ "${1:-}" == "--assemble" ]]; then
    assemble=1
    shift
fi
[[ $# -ge 3 ]] || usage
doc=$1 grid=$2 outdir=$3
shift 3
cli=${PELT_CLI:-pelt-cli}

if ! [[ "$grid" =~ ^([1-9][0-9]{0,2})x([1-9][0-9]{0,2})$ ]]; then
    echo "$0: '$grid' is not COLUMNSxROWS (e.g. 4x3, each 1 to 999)" >&2
    exit 2
fi
cols=${BASH_REMATCH[1]} rows=${BASH_REMATCH[2]}

# The whole picture's size, from the document itself.
info=$("$cli" info "$doc" --json) || { echo "$0: $doc: pelt-cli info failed" >&2; exit 3; }
width=$(grep -o '"width":[0-9]*' <<<"$info" | head -n 1 | cut -d: -f2)
height=$(grep -o '"height":[0-9]*' <<<"$info" | head -n 1 | cut -d: -f2)
if [[ -z "$width" || -z "$height" ]]; then
    echo "$0: $doc: pelt-cli info gave no picture size" >&2
    exit 3
fi
if ((cols > width || rows > height)); then
    echo "$0: $doc is ${width}x${height}: at most $width columns and $height rows" >&2
    exit 2
fi

q() { printf '%q' "$1"; }

if ((assemble)); then
    [[ $# -eq 1 ]] || usage
    whole=$1
    line="oiiotool"
    n=0
    for ((r = 0; r < rows; ++r)); do
        for ((c = 0; c < cols; ++c)); do
            line+=" $(q "$outdir/region-$r-$c.exr")"
            if ((n > 0)); then line+=" --add"; fi
            n=$((n + 1))
        done
    done
    # The data window back to the whole picture; colour channels half, data (depth, shadow) float,
    # as pelt-cli render writes them.
    line+=" --croptofull -d half -d depth.Z=float -d shadow.Y=float -o $(q "$whole")"
    echo "$line"
    exit 0
fi

extra=""
for a in "$@"; do extra+=" $(q "$a")"; done
for ((r = 0; r < rows; ++r)); do
    y0=$((r * height / rows)) y1=$(((r + 1) * height / rows))
    for ((c = 0; c < cols; ++c)); do
        x0=$((c * width / cols)) x1=$(((c + 1) * width / cols))
        echo "$(q "$cli") render $(q "$doc") --region $x0,$y0,$((x1 - x0)),$((y1 - y0)) -o $(q "$outdir/region-$r-$c.exr")$extra"
    done
done
