#!/usr/bin/env bash
# Rendering on a Slurm farm (docs/rendering.md, "Slurm"): scripts/farm-slurm.sh's three jobs
# (prepare, the regions' array, assemble), run on a private one-node cluster on localhost
# (scripts/slurm-local.sh), give the whole render bit for bit; a failed job fails the farm render
# instead of leaving its dependants pending.
# Usage: test_cli_farm_slurm.sh PELT_CLI EXAMPLES_DIR SCRIPTS_DIR
# Needs Slurm and munge (scripts/install-deps.sh). As root it runs, and a cluster that does not
# start is a failure; not as root, a cluster that cannot start skips the test (exit 77).
cli=$1 examples=$2 scripts=$3
source "$(dirname "$0")/lib.sh"
export PELT_CLI=$cli

skip_or_fail() {  # not root: skip (77); root: fail
    if [ "$(id -u)" -ne 0 ]; then echo "SKIP: $*"; rm -rf "$tmp"; exit 77; fi
    bad "$*"; finish; exit 1
}
for tool in sbatch squeue scontrol sinfo slurmctld slurmd munged; do
    command -v "$tool" >/dev/null 2>&1 || skip_or_fail "$tool not found: install Slurm and munge (scripts/install-deps.sh)"
done

# The cluster's state: sockets live in it, so a short folder (slurm-local.sh wants at most 70
# characters). Stopped on every exit; a watchdog outside this process's tree stops it (and removes
# the scratch folders) should this test be killed (ctest's timeout), since the daemons outlive it.
state=$tmp/slurm
[ "${#state}" -le 60 ] || state=$(mktemp -d /tmp/pelt-slurm.XXXXXX)
trap 'bash "$scripts/slurm-local.sh" stop "$state" >/dev/null 2>&1; rm -rf "$tmp" "$state"' EXIT
(setsid bash -c 'while kill -0 "$1" 2>/dev/null; do sleep 5; done; bash "$2/slurm-local.sh" stop "$3" >/dev/null 2>&1; rm -rf "$3" "$4"' \
    watchdog $$ "$scripts" "$state" "$tmp" </dev/null >/dev/null 2>&1 &)
if ! bash "$scripts/slurm-local.sh" start "$state" >"$tmp/slurm.env" 2>"$tmp/slurm.err"; then
    skip_or_fail "scripts/slurm-local.sh could not start a cluster: $(tail -n 40 "$tmp/slurm.err")"
fi
source "$tmp/slurm.env"
[ -f "$SLURM_CONF" ] && ok || bad "slurm-local.sh printed no SLURM_CONF: $(cat "$tmp/slurm.env")"

doc=$examples/dog_cushion.pelt
expect_rc 0 "the whole render" -- "$cli" render "$doc" --spp 2 -o "$tmp/whole.exr"

# The farm render, from inside $tmp: a relative OUTDIR that starts with '-' and holds a space.
(cd "$tmp" && bash "$scripts/farm-slurm.sh" --wait --whole assembled.exr -- "$doc" 2x2 "-farm out" --spp 2) >"$tmp/ids" 2>"$tmp/farm.err"
rc=$?
out="$tmp/-farm out"
[ "$rc" -eq 0 ] && ok || bad "farm-slurm.sh --wait: exit $rc: $(cat "$tmp/farm.err") $(tail -n 5 "$out"/logs/* 2>/dev/null)"
ids=$(grep -E '^prepare=[0-9]+ regions=[0-9]+ assemble=[0-9]+$' "$tmp/ids")
[ -n "$ids" ] && ok || bad "farm-slurm.sh printed no 'prepare=ID regions=ID assemble=ID' line: $(cat "$tmp/ids")"
prepare=$(sed -n 's/^prepare=\([0-9]*\) .*/\1/p' <<<"$ids")
regions=$(sed -n 's/.* regions=\([0-9]*\) .*/\1/p' <<<"$ids")
assemble=$(sed -n 's/.* assemble=\([0-9]*\)$/\1/p' <<<"$ids")
[ -n "$prepare" ] && [ "$prepare" != "$regions" ] && [ "$regions" != "$assemble" ] && [ "$prepare" != "$assemble" ] && ok ||
    bad "three jobs, three ids: $ids"

# One log a job and a task.
for log in "prepare-$prepare" "regions-${regions}_0" "regions-${regions}_1" "regions-${regions}_2" "regions-${regions}_3" "assemble-$assemble"; do
    [ -f "$out/logs/$log.log" ] && ok || bad "no log $log.log: $(ls "$out/logs" 2>&1)"
done
grep -q -- "--require-prepared" "$out/logs/regions-${regions}_0.log" && ok ||
    bad "a region task did not render the prepared document: $(cat "$out/logs/regions-${regions}_0.log")"

# The job scripts are scripts sbatch takes (a #! line), the regions came after prepare.
for job in prepare regions assemble; do
    [ "$(head -n 1 "$out/jobs/$job.sh")" = "#!/usr/bin/env bash" ] && ok || bad "jobs/$job.sh does not start with #!: $(head -n 2 "$out/jobs/$job.sh")"
done
grep -qx "set -euo pipefail" "$out/jobs/assemble.sh" && ok || bad "jobs/assemble.sh lacks set -euo pipefail"
[ -f "$out/prepared.pelt" ] && ok || bad "the prepare job wrote no prepared.pelt"
for r in 0-0 0-1 1-0 1-1; do
    [ ! "$out/prepared.pelt" -nt "$out/region-$r.exr" ] && [ ! "$out/region-$r.exr" -nt "$tmp/assembled.exr" ] && ok ||
        bad "region-$r.exr is not between prepared.pelt and the assembly"
done

idiff -fail 0 -warn 0 "$tmp/whole.exr" "$tmp/assembled.exr" >"$tmp/out" 2>&1 && ok ||
    bad "the farm's picture differs from the whole render: $(tail -n 12 "$tmp/out")"
[ "$(iinfo -v "$tmp/whole.exr" | sed -n 2p)" = "$(iinfo -v "$tmp/assembled.exr" | sed -n 2p)" ] && ok ||
    bad "channels differ: $(iinfo -v "$tmp/assembled.exr" | sed -n 2p)"

# A prepare that fails: the regions and the assembly are cancelled, --wait returns non-zero, and
# nothing is left in the queue.
printf '#!/usr/bin/env bash\n[ "$1" = prepare ] && { echo "failing on purpose" >&2; exit 7; }\nexec %q "$@"\n' "$cli" >"$tmp/failing-cli"
chmod +x "$tmp/failing-cli"
PELT_CLI=$tmp/failing-cli expect_rc 1 "a failed prepare" -- bash "$scripts/farm-slurm.sh" --wait "$doc" 2x1 "$tmp/failed" --spp 1
grep -q "failed" "$tmp/err" && ok || bad "a failed prepare: no message saying so: $(cat "$tmp/err")"
[ ! -e "$tmp/failed/whole.exr" ] && ok || bad "a failed prepare still assembled a picture"
[ -z "$(squeue -h -o %i 2>&1)" ] && ok || bad "jobs left in the queue: $(squeue 2>&1)"

# Refused before anything is submitted.
expect_rc 3 "a missing document" -- bash "$scripts/farm-slurm.sh" "$tmp/none.pelt" 2x2 "$tmp/none"
grep -q "none.pelt" "$tmp/err" && ok || bad "a missing document: the message does not name it: $(cat "$tmp/err")"
expect_rc 2 "a bad grid" -- bash "$scripts/farm-slurm.sh" "$doc" 2x0 "$tmp/none"
expect_rc 1 "an unknown partition" -- bash "$scripts/farm-slurm.sh" --partition no-such-partition "$doc" 2x2 "$tmp/none"
grep -q "sbatch" "$tmp/err" && ok || bad "sbatch's failure: no message saying so: $(cat "$tmp/err")"
[ -z "$(squeue -h -o %i 2>&1)" ] && ok || bad "jobs left in the queue: $(squeue 2>&1)"
finish
