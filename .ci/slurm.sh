#!/usr/bin/env bash
# A one-node Slurm cluster on this machine, for the sweep's Slurm test: munged, slurmctld
# and slurmd started directly as root (no systemd here), the configuration written to
# /etc/slurm/slurm.conf. `start` waits until the node is idle; `stop` ends the daemons it
# started. Needs the Debian packages slurm-wlm and munge (.ci/run installs them).
set -euo pipefail
state=/var/run/lanekeep-slurm
cmd=${1:-start}

stop() {
  for d in slurmd slurmctld munged; do
    if [[ -f $state/$d.pid ]]; then
      kill "$(cat "$state/$d.pid")" 2>/dev/null || true
      rm -f "$state/$d.pid"
    fi
  done
}

if [[ $cmd == stop ]]; then
  stop
  exit 0
fi
[[ $cmd == start ]] || { echo "usage: $0 start|stop" >&2; exit 2; }
[[ $(id -u) == 0 ]] || { echo "$0: the daemons run as root" >&2; exit 1; }
command -v slurmctld >/dev/null || { echo "$0: slurm-wlm is not installed" >&2; exit 1; }
mkdir -p "$state" /var/spool/slurmctld /var/spool/slurmd /var/log/slurm /etc/slurm /run/munge
host=$(hostname -s)
cpus=$(nproc)
mem=$(awk '/MemTotal/ { printf "%d", $2 / 1024 * 0.8 }' /proc/meminfo)
cat > /etc/slurm/slurm.conf <<CONF
ClusterName=lanekeep
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
NodeName=$host CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=main Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF

stop
if [[ ! -f /etc/munge/munge.key ]]; then
  dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 status=none
fi
chown munge:munge /etc/munge/munge.key /run/munge
chmod 400 /etc/munge/munge.key
# munged drops to the munge user itself; its pid file tells us whom to stop.
runuser -u munge -- munged --force
sleep 0.5
pgrep -u munge -n munged > "$state/munged.pid"
slurmctld
sleep 1
pgrep -n slurmctld > "$state/slurmctld.pid"
slurmd
sleep 1
pgrep -n slurmd > "$state/slurmd.pid"
for _ in $(seq 60); do
  if sinfo -h -o '%T' 2>/dev/null | grep -qE '^(idle|mixed|allocated)'; then
    sinfo
    exit 0
  fi
  sleep 1
done
echo "$0: the node did not come up; the logs:" >&2
tail -n 30 /var/log/slurm/slurmctld.log /var/log/slurm/slurmd.log >&2 || true
exit 1
