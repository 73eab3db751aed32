#!/usr/bin/env bash
# Splits a Pelt render into regions for a render farm (docs/rendering.md, "Rendering on a farm").
#
#   scripts/farm-regions.sh DOC COLUMNSxROWS OUTDIR [pelt-cli render options...]
#       prints one `pelt-cli render --region=X,Y,W,H --output=OUTDIR/region-R-C.exr ... -- DOC` command a
#       line, one line per region (job array task N runs line N: sed -n "${N}p")
#   scripts/farm-regions.sh --assemble DOC COLUMNSxROWS OUTDIR WHOLE.exr
#       prints a script (#!/usr/bin/env bash, set -euo pipefail, then the oiiotool command) that
#       puts the regions together into WHOLE.exr: run it with bash, bash -c or hand it to sbatch
#
# The regions tile the picture exactly (no overlap, no gap): column c spans
# floor(c W / COLUMNS) .. floor((c + 1) W / COLUMNS), rows alike. Each region's EXR holds its pixels
# as its data window inside the whole picture's display window, bit for bit the whole render's, so
# adding them (oiiotool --add: zero outside each data window) gives the whole render exactly.
# PELT_CLI names the pelt-cli to print (default: pelt-cli).
set -euo pipefail

usage() {
    echo "usage: $0 [--] DOC COLUMNSxROWS OUTDIR [pelt-cli render options...]"
    echo "       $0 --assemble [--] DOC COLUMNSxROWS OUTDIR WHOLE.exr"
    echo "A DOC or OUTDIR may start with '-' (after '--' here; the commands printed pass it safely)."
}

assemble=0
case "${1:-}" in
    -h|--help) usage; exit 0 ;;
    --assemble) assemble=1; shift ;;
esac
[[ "${1:-}" == "--" ]] && shift
[[ $# -ge 3 ]] || { usage >&2; exit 2; }
doc=$1 grid=$2 outdir=$3
# oiiotool reads an argument that starts with '-' as one of its commands: such a relative folder
# is written ./-NAME, the same folder.
[[ "$outdir" == -* ]] && outdir=./$outdir
shift 3
cli=${PELT_CLI:-pelt-cli}

if ! [[ "$grid" =~ ^([1-9][0-9]{0,2})x([1-9][0-9]{0,2})$ ]]; then
    echo "$0: '$grid' is not COLUMNSxROWS (e.g. 4x3, each 1 to 999)" >&2
    exit 2
fi
cols=${BASH_REMATCH[1]} rows=${BASH_REMATCH[2]}

# The whole picture's size, from the document itself ('--': a name that starts with '-' is a name).
info=$("$cli" info --json -- "$doc") || { echo "$0: $doc: pelt-cli info failed" >&2; exit 3; }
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

# Every name is quoted once for the shell (printf %q); the lines are then made in one pass of awk,
# which reads the quoted names from its environment (awk -v would undo their backslashes).
qcli=$(printf '%q' "$cli") qdoc=$(printf '%q' "$doc") qout=$(printf '%q' "$outdir")

if ((assemble)); then
    [[ $# -eq 1 ]] || { usage >&2; exit 2; }
    whole=$1
    [[ "$whole" == -* ]] && whole=./$whole
    # The data window back to the whole picture; colour channels half, data (depth, shadow) float,
    # as pelt-cli render writes them.
    # A whole script, so that a farm can run it as a job (sbatch wants a #! line).
    printf '#!/usr/bin/env bash\nset -euo pipefail\n'
    QOUT=$qout QWHOLE=$(printf '%q' "$whole") awk -v cols="$cols" -v rows="$rows" 'BEGIN {
        line = "oiiotool"
        n = 0
        for (r = 0; r < rows; ++r)
            for (c = 0; c < cols; ++c) {
                line = line " " ENVIRON["QOUT"] "/region-" r "-" c ".exr"
                if (n++ > 0) line = line " --add"
            }
        print line " --croptofull -d half -d depth.Z=float -d shadow.Y=float -o " ENVIRON["QWHOLE"]
    }'
    exit 0
fi

extra=""
for a in "$@"; do extra+=" $(printf '%q' "$a")"; done
# Options first, the document after '--': nothing in a name is read as an option.
QCLI=$qcli QDOC=$qdoc QOUT=$qout EXTRA=$extra awk -v cols="$cols" -v rows="$rows" -v W="$width" -v H="$height" 'BEGIN {
    for (r = 0; r < rows; ++r) {
        y0 = int(r * H / rows); y1 = int((r + 1) * H / rows)
        for (c = 0; c < cols; ++c) {
            x0 = int(c * W / cols); x1 = int((c + 1) * W / cols)
            printf "%s render --region=%d,%d,%d,%d --output=%s/region-%d-%d.exr%s -- %s\n", ENVIRON["QCLI"], x0, y0, x1 - x0, y1 - y0,
                   ENVIRON["QOUT"], r, c, ENVIRON["EXTRA"], ENVIRON["QDOC"]
        }
    }
}'
