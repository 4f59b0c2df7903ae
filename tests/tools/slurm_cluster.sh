#!/usr/bin/env bash
# A Slurm cluster of one node - this machine - for the batch tests: munged, slurmctld and slurmd,
# with slurm.conf, state, spool, logs and pid files in one scratch folder (nothing under /etc/slurm).
#   tests/tools/slurm_cluster.sh start DIR   start the daemons (munged only when no munge daemon
#                                            answers); waits until the node is idle, then prints
#                                            SLURM_CONF=DIR/slurm.conf
#   tests/tools/slurm_cluster.sh stop DIR    cancel the cluster's jobs, stop the daemons started
#                                            in DIR by the pids in their own pid files
#   tests/tools/slurm_cluster.sh status DIR  exit 0 when the cluster answers
# Needs root (the daemons run as root: SlurmUser=root) and the Debian packages slurmctld, slurmd,
# slurm-client and munge. Ports: LEMAN_SLURM_PORT (default 6817) and the one after it.
set -euo pipefail

usage() {
  echo "usage: $0 start|stop|status DIR" >&2
  exit 2
}
[ $# -eq 2 ] || usage
action=$1
mkdir -p "$2"
dir=$(cd "$2" && pwd)
conf=$dir/slurm.conf
port=${LEMAN_SLURM_PORT:-6817}
export SLURM_CONF=$conf

say() { echo "slurm_cluster: $*" >&2; }

# Waits up to $1 seconds for the command after it to succeed.
wait_for() {
  local seconds=$1
  shift
  local end=$((SECONDS + seconds))
  until "$@" >/dev/null 2>&1; do
    [ $SECONDS -lt $end ] || return 1
    sleep 0.5
  done
}

munge_answers() { munge -n </dev/null 2>/dev/null | unmunge >/dev/null 2>&1; }
node_idle() { sinfo -h -o %T 2>/dev/null | grep -Eq '^idle'; }
pid_alive() { [ -f "$1" ] && kill -0 "$(cat "$1")" 2>/dev/null; }

# Stops the daemon whose pid file is $1: SIGTERM, then SIGKILL after 15 s.
stop_by_pid_file() {
  local file=$1
  [ -f "$file" ] || return 0
  local pid
  pid=$(cat "$file")
  if kill -0 "$pid" 2>/dev/null; then
    kill "$pid" 2>/dev/null || true
    local end=$((SECONDS + 15))
    while kill -0 "$pid" 2>/dev/null && [ $SECONDS -lt $end ]; do sleep 0.2; done
    if kill -0 "$pid" 2>/dev/null; then
      say "pid $pid ($file) did not stop on SIGTERM; killing it"
      kill -9 "$pid" 2>/dev/null || true
    fi
  fi
  rm -f "$file"
}

write_conf() {
  local host cpus mem_mb
  host=$(hostname -s)
  cpus=$(nproc)
  # Slurm drains a node that reports less memory than configured: claim 90 % of it.
  mem_mb=$(awk '/^MemTotal:/ {print int($2 / 1024 * 0.9)}' /proc/meminfo)
  mkdir -p "$dir/state" "$dir/spool"
  cat >"$conf" <<EOF
# A one-node cluster for the LEMAN batch tests (written by tests/tools/slurm_cluster.sh).
ClusterName=leman
# Addresses given, so a container whose host name does not resolve works too.
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$port
SlurmdPort=$((port + 1))
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
MpiDefault=none
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/slurmctld.log
SlurmdLogFile=$dir/slurmd.log
SlurmUser=root
SlurmdUser=root
ReturnToService=2
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
# A task asked to stop (requeue, preemption, time limit) gets SIGTERM, then SIGKILL this much later.
KillWait=30
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem_mb State=UNKNOWN
PartitionName=main Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
}

start() {
  [ "$(id -u)" -eq 0 ] || { say "needs root (the daemons run as SlurmUser=root)"; exit 1; }
  local c
  for c in munged munge unmunge slurmctld slurmd sinfo sbatch; do
    command -v "$c" >/dev/null || { say "'$c' is not installed (Debian: slurmctld slurmd slurm-client munge)"; exit 1; }
  done
  if pid_alive "$dir/slurmctld.pid" && node_idle; then
    say "already running in $dir"
    echo "SLURM_CONF=$conf"
    return 0
  fi
  # Another controller on our port would answer for us (and be stopped by us): refuse.
  if (exec 3<>"/dev/tcp/127.0.0.1/$port") 2>/dev/null; then
    say "port $port is in use (another Slurm?); set LEMAN_SLURM_PORT to another port"
    exit 1
  fi
  if ! munge_answers; then
    [ -f /etc/munge/munge.key ] || mungekey -c
    mkdir -p /run/munge "$dir/munge"
    chown munge:munge /run/munge "$dir/munge"
    chmod 0755 /run/munge
    runuser -u munge -- munged --pid-file="$dir/munge/munged.pid" --log-file="$dir/munge/munged.log"
    wait_for 10 munge_answers || { say "munged does not answer (see $dir/munge/munged.log)"; exit 1; }
  fi
  write_conf
  slurmctld -c
  slurmd
  if ! wait_for 30 node_idle; then
    say "the node did not become idle within 30 s (see $dir/slurmctld.log and $dir/slurmd.log)"
    sinfo >&2 || true
    stop
    exit 1
  fi
  echo "SLURM_CONF=$conf"
}

stop() {
  if pid_alive "$dir/slurmctld.pid"; then
    scancel --quiet --full -u "$(id -un)" 2>/dev/null || true
    wait_for 15 test -z "$(squeue -h -o %i 2>/dev/null)" || say "jobs were still listed after 15 s"
  fi
  stop_by_pid_file "$dir/slurmd.pid"
  stop_by_pid_file "$dir/slurmctld.pid"
  stop_by_pid_file "$dir/munge/munged.pid"
}

case "$action" in
  start) start ;;
  stop) stop ;;
  status) pid_alive "$dir/slurmctld.pid" && node_idle ;;
  *) usage ;;
esac
