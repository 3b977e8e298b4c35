#!/usr/bin/env bash
# A one-node Slurm cluster on this machine, for the end-to-end test and for
# measuring shards locally (as root, on Debian: slurm-wlm and munge):
#
#   perf/slurm/local.sh start DIR   # configuration, state and logs under DIR
#   perf/slurm/local.sh stop DIR    # stop the daemons this script started
#
# `start` writes DIR/slurm.conf: one node (this host at 127.0.0.1, its
# CPUs, at most STRAHL_SLURM_CPUS, 2 by default), no cgroups
# (proctrack/linuxproc, task/none: containers often have no writable
# cgroup tree), jobacct_gather/linux, no accounting database (Debian's
# Slurm 22.05 has no flat-file accounting storage; slurmdbd needs MySQL) but
# the job completion log, jobcomp/filetxt, which `sacct --completion`
# reads. It starts munged (unless one already answers), slurmctld and
# slurmd, and waits for the node to be idle. Clients need
# SLURM_CONF=DIR/slurm.conf. Ports: STRAHL_SLURM_PORT (6817) and the next.
set -euo pipefail
cmd=${1:-} dir=${2:-}
[ -n "$cmd" ] && [ -n "$dir" ] || { sed -n '2,17p' "$0" >&2; exit 2; }
mkdir -p "$dir"
dir=$(cd "$dir" && pwd)
conf="$dir/slurm.conf"
say() { echo "slurm-local: $*"; }

stop() {
  for d in slurmd slurmctld munged; do
    f="$dir/$d.pid"
    [ -s "$f" ] || continue
    pid=$(cat "$f")
    if kill -0 "$pid" 2>/dev/null; then
      kill "$pid" 2>/dev/null || true
      for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
      kill -0 "$pid" 2>/dev/null && kill -9 "$pid" 2>/dev/null || true
      say "stopped $d ($pid)"
    fi
    rm -f "$f"
  done
}

case "$cmd" in
stop) stop; exit 0 ;;
start) ;;
*) echo "local.sh: start or stop, not '$cmd'" >&2; exit 2 ;;
esac

for b in munged slurmctld slurmd sbatch; do
  command -v "$b" >/dev/null || { say "cannot start: $b is not installed (apt-get install slurm-wlm munge)"; exit 1; }
done
host=$(hostname -s)
cpus=$(nproc)
max=${STRAHL_SLURM_CPUS:-2}
[ "$cpus" -le "$max" ] || cpus=$max
port=${STRAHL_SLURM_PORT:-6817}
mkdir -p "$dir/state" "$dir/spool"
cat >"$conf" <<CONF
# Written by perf/slurm/local.sh: one node, this host, no cgroups.
ClusterName=strahl
SlurmctldHost=$host(127.0.0.1)
SlurmUser=root
SlurmdUser=root
SlurmctldPort=$port
SlurmdPort=$((port + 1))
AuthType=auth/munge
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/slurmctld.log
SlurmdLogFile=$dir/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/linux
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/filetxt
JobCompLoc=$dir/jobcomp.log
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
MpiDefault=none
SlurmctldTimeout=30
SlurmdTimeout=30
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus State=UNKNOWN
PartitionName=local Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF=$conf

# munge: the system's daemon if one answers, else one of ours.
if munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
  say "munged already running"
else
  [ -s /etc/munge/munge.key ] || { say "cannot start: /etc/munge/munge.key is missing (the munge package makes it)"; exit 1; }
  mkdir -p /run/munge /var/lib/munge /var/log/munge
  chown munge:munge /run/munge /var/lib/munge /var/log/munge 2>/dev/null || true
  chmod 0755 /run/munge
  if ! runuser -u munge -- munged 2>"$dir/munged.err"; then
    say "cannot start munged: $(cat "$dir/munged.err")"; exit 1
  fi
  for _ in $(seq 50); do [ -s /run/munge/munged.pid ] && break; sleep 0.1; done
  cp /run/munge/munged.pid "$dir/munged.pid" 2>/dev/null || true
  munge -n | unmunge >/dev/null || { say "munged started but does not answer"; exit 1; }
  say "started munged"
fi
if ! slurmctld 2>"$dir/slurmctld.err"; then
  say "cannot start slurmctld: $(cat "$dir/slurmctld.err")"; tail -n 20 "$dir/slurmctld.log" 2>/dev/null; stop; exit 1
fi
if ! slurmd 2>"$dir/slurmd.err"; then
  say "cannot start slurmd: $(cat "$dir/slurmd.err")"; tail -n 20 "$dir/slurmd.log" 2>/dev/null; stop; exit 1
fi
for _ in $(seq 150); do
  if sinfo -h -o %t 2>/dev/null | grep -qx idle; then
    say "node $host idle ($cpus CPUs), SLURM_CONF=$conf"
    exit 0
  fi
  sleep 0.2
done
say "the node did not come up within 30 s:"
sinfo 2>&1 || true
tail -n 20 "$dir/slurmctld.log" "$dir/slurmd.log" 2>/dev/null || true
stop
exit 1
