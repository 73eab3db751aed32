#!/usr/bin/env bash
# Renders a Pelt document on a Slurm cluster in regions (docs/rendering.md, "Slurm"). It owns
# OUTDIR/jobs/ (the job scripts it writes and submits) and the jobs' outputs in OUTDIR:
# prepared.pelt, region-R-C.exr, logs/ and the whole picture.
#
#   scripts/farm-slurm.sh [options] [--] DOC COLUMNSxROWS OUTDIR [pelt-cli render options...]
#
# submits three jobs with sbatch (SLURM_CONF and the rest of Slurm's environment as usual):
#   1. prepare   `pelt-cli prepare [render options] -o OUTDIR/prepared.pelt -- DOC`: everything
#                fitted over the whole picture, once (jobs/prepare.sh);
#   2. regions   an array of COLUMNS x ROWS tasks after prepare succeeded (afterok): task i runs
#                line i + 1 of `farm-regions.sh OUTDIR/prepared.pelt GRID OUTDIR [render options]
#                --require-prepared`, made in the task (jobs/regions.sh);
#   3. assemble  after every task succeeded: the `farm-regions.sh --assemble` script, oiiotool
#                putting the regions together into OUTDIR/whole.exr (jobs/assemble.sh).
# One log a job and a task: OUTDIR/logs/prepare-JOB.log, regions-JOB_TASK.log, assemble-JOB.log.
# A job whose dependency failed is cancelled (--kill-on-invalid-dep), never left pending.
# It prints what it submitted on stderr and, on stdout, one line: prepare=ID regions=ID assemble=ID
#
# Options (before DOC):
#   --partition P        submit to partition P (default: the cluster's default)
#   --cpus-per-task N    CPUs for the prepare job and each region task (give the render
#                        `--threads N` to match; pelt-cli's default uses every core it sees)
#   --whole PATH         the assembled picture (default OUTDIR/whole.exr)
#   --sbatch ARG         one more argument for every sbatch (repeatable: --sbatch=--time=1:00:00)
#   --wait               wait until the assembly job ends (sbatch --wait); exit 1 unless every job
#                        succeeded
# PELT_CLI names the pelt-cli the jobs run (default: pelt-cli, found on the nodes' PATH; a path is
# made absolute). The jobs need OUTDIR, DOC, pelt-cli and oiiotool on every node (a shared
# filesystem); farm-regions.sh is copied into OUTDIR/jobs/.
# Exit status: 0 submitted (with --wait: and done), 1 sbatch or a job failed, 2 usage,
# 3 DOC missing or unreadable.
set -euo pipefail

me=$(basename "$0")
here=$(cd -- "$(dirname -- "${BASH_SOURCE[0]}")" && pwd -P)
usage() {
    echo "usage: $0 [--partition P] [--cpus-per-task N] [--whole PATH] [--sbatch ARG]... [--wait]"
    echo "       [--] DOC COLUMNSxROWS OUTDIR [pelt-cli render options...]"
}
say() { echo "$me: $*" >&2; }
die() { local rc=$1; shift; say "$*"; exit "$rc"; }

partition="" cpus="" whole="" wait=0
sbatch_extra=()
while [[ $# -gt 0 ]]; do
    case "$1" in
        -h|--help) usage; exit 0 ;;
        --partition|--cpus-per-task|--whole|--sbatch)
            [[ $# -ge 2 ]] || { usage >&2; die 2 "$1 needs a value"; }
            opt=$1 val=$2; shift 2 ;;
        --partition=*|--cpus-per-task=*|--whole=*|--sbatch=*)
            opt=${1%%=*} val=${1#*=}; shift ;;
        --wait) wait=1; shift; continue ;;
        --) shift; break ;;
        -*) usage >&2; die 2 "unknown option '$1' (a DOC that starts with '-' goes after '--')" ;;
        *) break ;;
    esac
    case "$opt" in
        --partition) partition=$val ;;
        --cpus-per-task)
            [[ $val =~ ^[1-9][0-9]*$ ]] || die 2 "--cpus-per-task '$val' is not a positive number"
            cpus=$val ;;
        --whole) [[ -n $val ]] || die 2 "--whole needs a path"; whole=$val ;;
        --sbatch) sbatch_extra+=("$val") ;;
    esac
done
[[ $# -ge 3 ]] || { usage >&2; exit 2; }
doc=$1 grid=$2 outdir=$3
shift 3
render_opts=("$@")

if ! [[ "$grid" =~ ^([1-9][0-9]{0,2})x([1-9][0-9]{0,2})$ ]]; then
    die 2 "'$grid' is not COLUMNSxROWS (e.g. 4x3, each 1 to 999)"
fi
tasks=$((BASH_REMATCH[1] * BASH_REMATCH[2]))
[[ -f $doc && -r $doc ]] || die 3 "$doc: no such document (or not readable)"
command -v sbatch >/dev/null 2>&1 || die 1 "sbatch not found: this needs a Slurm client (slurm-client; scripts/slurm-local.sh starts a one-node cluster)"

# Absolute paths throughout: the jobs run elsewhere, and no absolute path starts with '-'.
doc=$(realpath -- "$doc")
outdir=$(realpath -m -- "$outdir")
if [[ -z $whole ]]; then whole=$outdir/whole.exr; else whole=$(realpath -m -- "$whole"); fi
# oiiotool reads '%' and '#' in a file name as frame-number wildcards and {...} as an expression,
# and sbatch reads '%' in a log's name: refused here rather than after the render.
for p in "$outdir" "$whole"; do
    [[ $p == *[%#{}]* ]] && die 2 "'$p': a '%', '#', '{' or '}' in OUTDIR or WHOLE would be read by oiiotool as a wildcard"
done
mkdir -p -- "$outdir/jobs" "$outdir/logs" "$(dirname -- "$whole")"
cli=${PELT_CLI:-pelt-cli}
[[ $cli == */* ]] && cli=$(realpath -- "$cli")
prepared=$outdir/prepared.pelt
jobs=$outdir/jobs

# The assembly script now, from DOC (prepared.pelt does not exist yet; it has DOC's size): this
# also checks the grid against the picture and that pelt-cli reads DOC, before anything is sent.
cp -- "$here/farm-regions.sh" "$jobs/farm-regions.sh"
PELT_CLI=$cli bash "$jobs/farm-regions.sh" --assemble -- "$doc" "$grid" "$outdir" "$whole" >"$jobs/assemble.sh.new" && rc=0 || rc=$?
if ((rc != 0)); then
    rm -f -- "$jobs/assemble.sh.new"
    die "$rc" "nothing submitted"
fi
mv -f -- "$jobs/assemble.sh.new" "$jobs/assemble.sh"

q() { printf '%q' "$1"; }
qopts=""
for a in "${render_opts[@]}"; do qopts+=" $(q "$a")"; done

cat >"$jobs/prepare.sh" <<EOF
#!/usr/bin/env bash
# Written by scripts/farm-slurm.sh: the prepare job, everything fitted over the whole picture once.
set -euo pipefail
exec $(q "$cli") prepare${qopts} -o $(q "$prepared") -- $(q "$doc")
EOF

cat >"$jobs/regions.sh" <<EOF
#!/usr/bin/env bash
# Written by scripts/farm-slurm.sh: array task i renders line i + 1 of farm-regions.sh's commands
# for the prepared document (made by the prepare job, so the lines are made here, at run time).
set -euo pipefail
export PELT_CLI=$(q "$cli")
task=\${SLURM_ARRAY_TASK_ID:?run this as a task of a Slurm job array (sbatch --array)}
line=\$(bash $(q "$jobs/farm-regions.sh") -- $(q "$prepared") $(q "$grid") $(q "$outdir")${qopts} --require-prepared | sed -n "\$((task + 1))p")
[[ -n \$line ]] || { echo "regions.sh: no region for task \$task" >&2; exit 1; }
echo "task \$task on \$(hostname): \$line"
eval "\$line"
EOF
chmod +x -- "$jobs/prepare.sh" "$jobs/regions.sh" "$jobs/assemble.sh"

logs=$outdir/logs
common=(--parsable)
[[ -n $partition ]] && common+=(--partition="$partition")
common+=("${sbatch_extra[@]}")
work=()
[[ -n $cpus ]] && work+=(--cpus-per-task="$cpus")

submitted=()
cancel_submitted() {
    ((${#submitted[@]})) || return 0
    scancel -- "${submitted[@]}" 2>/dev/null || true
    say "cancelled the jobs already submitted: ${submitted[*]}"
}
# submit WHAT sbatch-arguments...: the job id on stdout; sbatch's message and exit 1 on failure.
submit() {
    local what=$1 out rc
    shift
    out=$(sbatch "${common[@]}" "$@" 2>"$jobs/sbatch.err") && rc=0 || rc=$?
    out=${out%%;*}
    if ((rc != 0)) || ! [[ $out =~ ^[0-9]+$ ]]; then
        cat -- "$jobs/sbatch.err" >&2
        cancel_submitted
        die 1 "sbatch failed submitting the $what job (exit $rc)"
    fi
    submitted+=("$out")
    echo "$out"
}

prepare_id=$(submit prepare --job-name=pelt-prepare --output="$logs/prepare-%j.log" "${work[@]}" -- "$jobs/prepare.sh")
submitted=("$prepare_id")
regions_id=$(submit regions --job-name=pelt-regions --array=0-$((tasks - 1)) --output="$logs/regions-%A_%a.log" \
    --dependency=afterok:"$prepare_id" --kill-on-invalid-dep=yes "${work[@]}" -- "$jobs/regions.sh")
submitted+=("$regions_id")
assemble_args=(--job-name=pelt-assemble --output="$logs/assemble-%j.log" --dependency=afterok:"$regions_id"
    --kill-on-invalid-dep=yes -- "$jobs/assemble.sh")

report() {
    say "prepare job $prepare_id: $jobs/prepare.sh -> $prepared"
    say "regions job $regions_id: $tasks tasks ($grid), $jobs/regions.sh -> $outdir/region-R-C.exr"
    say "assemble job $assemble_id: $jobs/assemble.sh -> $whole"
    say "logs: $outdir/logs/"
    echo "prepare=$prepare_id regions=$regions_id assemble=$assemble_id"
}

if ((!wait)); then
    assemble_id=$(submit assemble "${assemble_args[@]}")
    report
    exit 0
fi

# --wait: sbatch --wait prints the id at once and returns when the job has ended, with its exit
# status; the ids are printed before waiting.
rm -f -- "$jobs/assemble.id"
sbatch "${common[@]}" --wait "${assemble_args[@]}" >"$jobs/assemble.id" 2>"$jobs/sbatch.err" &
waiter=$!
assemble_id=""
while :; do
    assemble_id=$(head -n 1 -- "$jobs/assemble.id" 2>/dev/null || true)
    assemble_id=${assemble_id%%;*}
    [[ $assemble_id =~ ^[0-9]+$ ]] && break
    if ! kill -0 "$waiter" 2>/dev/null; then
        wait "$waiter" && rc=0 || rc=$?
        cat -- "$jobs/sbatch.err" >&2
        cancel_submitted
        die 1 "sbatch failed submitting the assemble job (exit $rc)"
    fi
    sleep 0.1
done
report
say "waiting for job $assemble_id"

# A job cancelled because its dependency failed never ran: sbatch --wait returns 0 for it. So the
# jobs' states decide (scontrol while the controller remembers them, sacct after that).
job_states() {  # job_states ID: one state a job or array task
    local s
    s=$(scontrol -o show job "$1" 2>/dev/null | grep -o 'JobState=[A-Z_]*' | cut -d= -f2) || true
    if [[ -z $s ]]; then s=$(sacct -n -X -P -j "$1" -o State 2>/dev/null | cut -d' ' -f1) || true; fi
    echo "$s"
}
# sbatch --wait looks every 10 s or so; a look every second at the job's state ends the wait as
# soon as the job has ended.
final=""
while kill -0 "$waiter" 2>/dev/null; do
    case "$(job_states "$assemble_id")" in
        COMPLETED|FAILED|CANCELLED|TIMEOUT|NODE_FAIL|PREEMPTED|BOOT_FAIL|DEADLINE|OUT_OF_MEMORY)
            final=$(job_states "$assemble_id")
            kill "$waiter" 2>/dev/null || true
            break ;;
    esac
    sleep 1
done
if [[ -n $final ]]; then
    wait "$waiter" || true  # killed once the job had ended: its state says how
    [[ $final == COMPLETED ]] && rc=0 || rc=1
else
    wait "$waiter" && rc=0 || rc=$?
    final=$(job_states "$assemble_id")
fi
if ((rc == 0)) && [[ $final == COMPLETED || ( -z $final && -f $whole ) ]]; then
    say "done: $whole"
    exit 0
fi
say "the farm render failed: the assembly job ended ${final:-(state unknown)}; the jobs' states:"
for id in "$prepare_id" "$regions_id" "$assemble_id"; do
    say "  job $id: $(job_states "$id" | sort | uniq -c | awk '{ printf "%s%s x%s", sep, $2, $1; sep = ", " }')"
done
say "see the logs in $outdir/logs/"
exit 1
