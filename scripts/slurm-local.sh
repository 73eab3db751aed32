#!/usr/bin/env bash
# A private one-node Slurm cluster on localhost, for trying and testing scripts/farm-slurm.sh
# (docs/rendering.md, "Slurm"). It owns STATE_DIR and nothing outside it: its munge key and munged
# (own socket, pid, log and seed files), its slurm.conf, slurmctld's state, slurmd's spool, the
# daemons' logs and pid files. /etc/slurm, /etc/munge and any system munged are never touched.
#
#   scripts/slurm-local.sh start STATE_DIR
#       starts munged, slurmctld and slurmd (as the calling user; root in a container without
#       systemd works), waits until sinfo shows the node idle and prints, on stdout, the one line
#           export SLURM_CONF=STATE_DIR/slurm.conf
#       so `eval "$(scripts/slurm-local.sh start DIR)"` points sbatch, sinfo and squeue at it.
#       Already running: prints the line again and starts nothing. Exits 1 with the daemons' logs
#       when the node is not idle within SLURM_LOCAL_TIMEOUT seconds (default 60).
#   scripts/slurm-local.sh stop STATE_DIR
#       cancels the cluster's jobs and stops exactly the daemons it started (their pid files, each
#       checked to be that daemon with this STATE_DIR's files); leaves STATE_DIR in place.
#   scripts/slurm-local.sh status STATE_DIR
#       exits 0 when all three daemons run and the node answers, printing sinfo's line.
#
# The node is `localhost`, with the CPUs and memory slurmd finds (slurmd -C); one partition,
# `local`, the default; no accounting; proctrack/linuxproc and task/none (no cgroups needed). The
# two ports (slurmctld's, slurmd's) are picked free from 20000-29999 at each start. Keep STATE_DIR
# short (under about 70 characters): munged's and slurmd's sockets live in it, and a socket's path
# is limited to 107 bytes.
set -euo pipefail

me=$(basename "$0")
usage() { echo "usage: $0 start|stop|status STATE_DIR"; }
say() { echo "$me: $*" >&2; }
die() { say "$*"; exit 1; }

[[ $# -eq 2 ]] || { usage >&2; exit 2; }
action=$1
case "$action" in start|stop|status) ;; -h|--help) usage; exit 0 ;; *) usage >&2; exit 2 ;; esac
if [[ ! -d $2 ]]; then
    [[ $action == start ]] || { say "no cluster in '$2' (no such folder)"; [[ $action == stop ]]; exit; }
    mkdir -p -- "$2"
fi
state=$(cd -- "$2" && pwd -P)
conf=$state/slurm.conf
mdir=$state/munge
socket=$mdir/munged.socket
timeout=${SLURM_LOCAL_TIMEOUT:-60}

# pid_of NAME: the pid in run/NAME.pid when that process is alive and is NAME started with this
# STATE_DIR's files (a pid file left behind by a killed daemon may name another process by now).
pid_of() {
    local f=$state/run/$1.pid pid
    [[ -s $f ]] || return 1
    pid=$(tr -dc 0-9 <"$f")
    [[ -n $pid && -r /proc/$pid/cmdline ]] || return 1
    local cmd
    cmd=$(tr '\0' ' ' <"/proc/$pid/cmdline")
    [[ $cmd == *"$1"* && $cmd == *" "*"$state/"* ]] || return 1
    echo "$pid"
}

stop_one() {  # stop_one NAME
    local pid i
    pid=$(pid_of "$1") || { rm -f -- "$state/run/$1.pid"; return 0; }
    kill -TERM "$pid" 2>/dev/null || true
    for ((i = 0; i < 100; ++i)); do
        kill -0 "$pid" 2>/dev/null || break
        sleep 0.1
    done
    if kill -0 "$pid" 2>/dev/null; then
        say "$1 ($pid) did not stop in 10 s: killing it"
        kill -KILL "$pid" 2>/dev/null || true
    fi
    rm -f -- "$state/run/$1.pid"
    say "stopped $1 ($pid)"
}

stop_all() {
    # The cluster's own jobs first (SLURM_CONF is this cluster's: nothing else is cancelled), so
    # no job step outlives its slurmd.
    if pid_of slurmctld >/dev/null && [[ -f $conf ]]; then
        SLURM_CONF=$conf timeout 10 scancel --user="$(id -un)" 2>/dev/null || true
        local i
        for ((i = 0; i < 50; ++i)); do
            [[ -z $(SLURM_CONF=$conf timeout 5 squeue -h -t running,completing -o %i 2>/dev/null) ]] && break
            sleep 0.2
        done
    fi
    stop_one slurmd
    stop_one slurmctld
    stop_one munged
}

show_logs() {
    local f
    for f in "$mdir/munged.log" "$state/log/slurmctld.log" "$state/log/slurmd.log"; do
        [[ -f $f ]] || continue
        echo "--- $f (last 25 lines)" >&2
        tail -n 25 -- "$f" >&2
    done
}

node_state() { SLURM_CONF=$conf timeout 10 sinfo -h -N -n localhost -o %t 2>/dev/null | head -n 1; }

export_line() { printf 'export SLURM_CONF=%q\n' "$conf"; }

running() { pid_of munged >/dev/null && pid_of slurmctld >/dev/null && pid_of slurmd >/dev/null; }

case "$action" in
stop)
    stop_all
    exit 0
    ;;
status)
    running || { say "not running (state in $state)"; exit 1; }
    s=$(node_state)
    [[ -n $s ]] || { say "the daemons run but sinfo gets no answer"; exit 1; }
    echo "localhost $s"
    exit 0
    ;;
esac

# start
for tool in munged slurmctld slurmd sinfo scancel squeue; do
    command -v "$tool" >/dev/null 2>&1 ||
        die "$tool not found: install Slurm and munge (scripts/install-deps.sh, or apt-get install slurmctld slurmd slurm-client munge)"
done

if running && [[ $(node_state) == idle* ]]; then
    say "already running (state in $state)"
    export_line
    exit 0
fi
stop_all  # whatever half of it a failed start left

# A socket's path holds at most 107 bytes; slurmd's step sockets are SPOOL/localhost_JOB.STEP.
((${#state} <= 70)) || die "STATE_DIR '$state' is ${#state} characters long: at most 70 (the daemons' sockets live in it)"

user=$(id -un)
mkdir -p -- "$state/run" "$state/log" "$state/ctld" "$state/spool" "$mdir"
chmod 0711 -- "$mdir"  # the socket reachable, the key (0600) not

# munge: a key of our own (munged wants it 0600 or stricter, owned by its user), its own socket.
if [[ ! -s $mdir/munge.key ]]; then
    (umask 077; dd if=/dev/urandom of="$mdir/munge.key" bs=1024 count=1 status=none)
fi
chmod 0600 -- "$mdir/munge.key"
rm -f -- "$socket" "$socket.lock"
# munged refuses group- or world-writable directories above its files unless sticky (/tmp is);
# --force lets it run in containers whose folders are more open than that.
if ! munged --force --socket="$socket" --key-file="$mdir/munge.key" --pid-file="$state/run/munged.pid" \
        --log-file="$mdir/munged.log" --seed-file="$mdir/munged.seed" 2>"$state/log/munged.err"; then
    cat -- "$state/log/munged.err" >&2
    show_logs
    die "munged did not start"
fi
for ((i = 0; i < 50; ++i)); do [[ -S $socket ]] && break; sleep 0.1; done
[[ -S $socket ]] || { show_logs; stop_all; die "munged made no socket at $socket"; }

# Two free TCP ports: nothing listening on them now (ss when there, else a connection attempt).
port_busy() {
    if command -v ss >/dev/null 2>&1; then
        ss -Hltn "sport = :$1" 2>/dev/null | grep -q . && return 0
    fi
    (exec 3<>"/dev/tcp/127.0.0.1/$1") 2>/dev/null
}
ports=()
p=$((20000 + (RANDOM * 32768 + RANDOM) % 9990))
for ((n = 0; n < 10000 && ${#ports[@]} < 2; ++n)); do
    port_busy "$p" || ports+=("$p")
    p=$((p >= 29999 ? 20000 : p + 1))
done
((${#ports[@]} == 2)) || { stop_all; die "no two free TCP ports in 20000-29999"; }

# The node as slurmd sees it; CPUs from nproc and memory from /proc/meminfo where slurmd -C fails.
node=$(slurmd -C 2>/dev/null | grep -m 1 '^NodeName=' | sed -e 's/^NodeName=[^ ]* //' -e 's/ *UpTime=.*//') || node=""
if [[ -z $node ]]; then
    node="CPUs=$(nproc) RealMemory=$(awk '/^MemTotal:/ { print int($2 / 1024) }' /proc/meminfo)"
fi

cat >"$conf" <<EOF
# Written by scripts/slurm-local.sh: a private one-node cluster, every file under $state.
ClusterName=pelt-local
SlurmctldHost=localhost
SlurmUser=$user
SlurmdUser=$user
SlurmctldPort=${ports[0]}
SlurmdPort=${ports[1]}
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$socket
StateSaveLocation=$state/ctld
SlurmdSpoolDir=$state/spool
SlurmctldPidFile=$state/run/slurmctld.pid
SlurmdPidFile=$state/run/slurmd.pid
SlurmctldLogFile=$state/log/slurmctld.log
SlurmdLogFile=$state/log/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
SwitchType=switch/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SlurmdParameters=config_overrides
DependencyParameters=kill_invalid_depend
ReturnToService=2
SlurmdTimeout=300
InactiveLimit=0
MinJobAge=300
KillWait=10
MailProg=/bin/true
MaxArraySize=100001
NodeName=localhost NodeAddr=127.0.0.1 $node State=UNKNOWN
PartitionName=local Nodes=localhost Default=YES MaxTime=INFINITE State=UP
EOF

export SLURM_CONF=$conf
# Both daemonise and write their pid files; -N: this node is `localhost` whatever the host's name.
slurmctld -f "$conf" 2>"$state/log/slurmctld.err" || { cat -- "$state/log/slurmctld.err" >&2; show_logs; stop_all; die "slurmctld did not start"; }
slurmd -f "$conf" -N localhost 2>"$state/log/slurmd.err" || { cat -- "$state/log/slurmd.err" >&2; show_logs; stop_all; die "slurmd did not start"; }

s=""
for ((i = 0; i < timeout * 4; ++i)); do
    s=$(node_state)
    [[ $s == idle ]] && break
    if [[ $s == drain* || $s == inval* || $s == down ]] && ((i > 20)); then break; fi
    if ((i > 8)) && ! { pid_of slurmctld >/dev/null && pid_of slurmd >/dev/null; }; then s="(a daemon died)"; break; fi
    sleep 0.25
done
if [[ $s != idle ]]; then
    say "the node is not idle after ${timeout} s: sinfo says '${s:-nothing}'"
    SLURM_CONF=$conf timeout 5 sinfo -R >&2 2>/dev/null || true
    show_logs
    stop_all
    die "the cluster did not start (state in $state)"
fi
say "one-node cluster up: slurmctld on port ${ports[0]}, slurmd on ${ports[1]}, state in $state"
export_line
