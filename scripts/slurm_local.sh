#!/usr/bin/env bash
# A single-node Slurm on localhost, for testing `dynagoal sweep --launcher slurm` against the
# real scheduler (Debian's slurm-wlm and munge; ../shared/notes/slurm.md has what it took).
#
#   scripts/slurm_local.sh start   install if needed, configure, start munged, slurmctld, slurmd;
#                                  prints "started" or "reused" (already up) on its last line
#   scripts/slurm_local.sh stop    stops the daemons this script started, by their process ids
#
# Needs root (it writes /etc/munge and /etc/slurm and runs the daemons). Exits 2, saying why,
# where Slurm cannot be started (not root, no package); any other failure exits 1.
set -euo pipefail

state=/run/dynagoal-slurm
conf=/etc/slurm/slurm.conf

cannot() {
    echo "slurm_local.sh: cannot start Slurm: $*" >&2
    exit 2
}

pid_of() {
    [ -s "$1" ] && cat "$1"
}

alive() {
    local pid
    pid=$(pid_of "$1" 2>/dev/null) && [ -n "$pid" ] && kill -0 "$pid" 2>/dev/null
}

stop() {
    # Only what start recorded, slurmd first (it reports to slurmctld), munged last.
    for name in slurmd slurmctld munged; do
        local file="$state/$name.pid"
        if alive "$file"; then
            kill "$(pid_of "$file")"
            for _ in $(seq 50); do alive "$file" || break; sleep 0.1; done
        fi
        rm -f "$file"
    done
    echo "stopped"
}

install() {
    command -v slurmctld >/dev/null && command -v slurmd >/dev/null && command -v munged >/dev/null \
        && return
    command -v apt-get >/dev/null || cannot "slurm-wlm is not installed and there is no apt-get"
    echo "installing slurm-wlm and munge (apt-get)" >&2
    { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq slurm-wlm munge; } \
        >/dev/null || cannot "apt-get could not install slurm-wlm and munge"
}

start_munge() {
    if munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
        return
    fi
    mkdir -p /etc/munge /run/munge /var/lib/munge /var/log/munge
    if [ ! -s /etc/munge/munge.key ]; then
        dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 status=none
    fi
    chown munge:munge /etc/munge /etc/munge/munge.key /run/munge /var/lib/munge /var/log/munge
    chmod 400 /etc/munge/munge.key
    chmod 700 /etc/munge
    runuser -u munge -- /usr/sbin/munged --pid-file=/run/munge/munged.pid
    for _ in $(seq 50); do [ -s /run/munge/munged.pid ] && break; sleep 0.1; done
    cp /run/munge/munged.pid "$state/munged.pid"
    munge -n | unmunge >/dev/null || cannot "munged does not authenticate"
}

write_config() {
    local host node
    host=$(hostname -s)
    # slurmd's own view of the machine, so the node is never drained for a mismatch.
    node=$(slurmd -C | head -n 1)
    mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm
    cat >"$conf" <<EOF
# Written by dynagoal's scripts/slurm_local.sh: a single-node Slurm for tests.
ClusterName=dynagoal-local
SlurmctldHost=$host
SlurmUser=root
AuthType=auth/munge
# cgroup plugins are not usable in this kind of sandbox.
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
ReturnToService=2
JobRequeue=1
MpiDefault=none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
# Finished jobs leave squeue quickly.
MinJobAge=5
$node
PartitionName=local Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
}

start() {
    [ "$(id -u)" = 0 ] || cannot "it needs root (the daemons and /etc/slurm)"
    mkdir -p "$state"
    if alive "$state/slurmctld.pid" && alive "$state/slurmd.pid" && sinfo >/dev/null 2>&1; then
        echo "reused"
        return
    fi
    if scontrol ping 2>/dev/null | grep -q UP; then
        echo "reused"   # a Slurm this script did not start; leave it alone
        return
    fi
    install
    start_munge
    write_config
    /usr/sbin/slurmctld
    for _ in $(seq 50); do [ -s /run/slurmctld.pid ] && break; sleep 0.1; done
    cp /run/slurmctld.pid "$state/slurmctld.pid"
    /usr/sbin/slurmd
    for _ in $(seq 50); do [ -s /run/slurmd.pid ] && break; sleep 0.1; done
    cp /run/slurmd.pid "$state/slurmd.pid"
    for _ in $(seq 100); do
        if sinfo --noheader --format=%t 2>/dev/null | grep -qE '^(idle|mix|alloc)'; then
            echo "started"
            return
        fi
        sleep 0.2
    done
    echo "slurm_local.sh: the node did not come up; see /var/log/slurm/" >&2
    sinfo >&2 || true
    exit 1
}

case "${1:-}" in
    start) start ;;
    stop) stop ;;
    *) echo "usage: $0 start|stop" >&2; exit 64 ;;
esac
