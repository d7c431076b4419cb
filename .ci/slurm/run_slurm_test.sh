#!/usr/bin/env bash
# A real SLURM test of the workflow: bring up a one-node SLURM cluster on this machine (Debian packages
# slurmctld, slurmd, slurm-client, munge; run as root, no systemd needed), run config/tiny.yaml through
# the SLURM profile workflow/profiles/slurm, check the outputs, and stop the daemons it started by their PIDs.
#
#   bash .ci/slurm/run_slurm_test.sh [WORKDIR]      (default: a fresh temporary folder)
#
# Environment: SLURM_TEST_TIMEOUT (seconds for the snakemake run, default 1200).
# Notes (see docs/workflow.md): without slurmdbd, sacct has no data, so job status is read with squeue, which
# needs finished jobs to stay visible: MinJobAge=300. The run is wrapped in `timeout -s KILL` because a
# snakemake that never sees its jobs finish ignores SIGTERM/SIGINT while it "waits for running jobs".
set -euo pipefail
export DEBIAN_FRONTEND=noninteractive
REPO=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
WORK=${1:-$(mktemp -d /tmp/fiberpipe-slurm.XXXXXX)}
TIMEOUT=${SLURM_TEST_TIMEOUT:-1200}
mkdir -p "$WORK"
STARTED=()   # pid files of the daemons this script started

log() { echo "[slurm-test] $*"; }

stop_daemons() {
  local f pid
  for f in "${STARTED[@]:-}"; do
    [ -n "$f" ] && [ -s "$f" ] || continue
    pid=$(cat "$f")
    if kill -0 "$pid" 2>/dev/null; then
      log "stopping $(basename "$f" .pid) (pid $pid)"
      kill "$pid" 2>/dev/null || true
    fi
  done
  for f in "${STARTED[@]:-}"; do   # wait up to 10 s for each, then give up quietly
    [ -n "$f" ] && [ -s "$f" ] || continue
    pid=$(cat "$f")
    for _ in $(seq 20); do kill -0 "$pid" 2>/dev/null || break; sleep 0.5; done
  done
}
trap stop_daemons EXIT

alive() { [ -s "$1" ] && kill -0 "$(cat "$1")" 2>/dev/null; }

# ---- packages ------------------------------------------------------------------------------------------
if ! command -v slurmctld >/dev/null || ! command -v slurmd >/dev/null || ! command -v munged >/dev/null \
   || ! command -v sbatch >/dev/null; then
  log "installing slurmctld slurmd slurm-client munge"
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends slurmctld slurmd slurm-client munge >/dev/null
fi
python -c "import snakemake_executor_plugin_slurm" 2>/dev/null || pip install -q snakemake-executor-plugin-slurm

# ---- munge ---------------------------------------------------------------------------------------------
[ -s /etc/munge/munge.key ] || dd if=/dev/urandom of=/etc/munge/munge.key bs=1 count=1024 status=none
chown munge:munge /etc/munge /etc/munge/munge.key
chmod 0700 /etc/munge
chmod 0400 /etc/munge/munge.key
mkdir -p /run/munge /var/log/munge /var/lib/munge
chown munge:munge /run/munge /var/log/munge /var/lib/munge
chmod 0755 /run/munge
if alive /run/munge/munged.pid; then
  log "munged already running (pid $(cat /run/munge/munged.pid)); leaving it alone"
else
  runuser -u munge -- /usr/sbin/munged
  STARTED+=(/run/munge/munged.pid)
fi

# ---- slurm.conf ----------------------------------------------------------------------------------------
HOST=$(hostname -s)
NCPU=$(nproc)
MEM=$(( $(awk '/MemTotal/{print int($2/1024)}' /proc/meminfo) - 512 ))
mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm /run/slurm
cat > /etc/slurm/slurm.conf <<CONF
ClusterName=fiberpipe-test
SlurmctldHost=${HOST}
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
MpiDefault=none
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
ReturnToService=2
SlurmctldPidFile=/run/slurm/slurmctld.pid
SlurmdPidFile=/run/slurm/slurmd.pid
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MinJobAge=300
NodeName=${HOST} CPUs=${NCPU} RealMemory=${MEM} State=UNKNOWN
PartitionName=debug Nodes=${HOST} Default=YES MaxTime=INFINITE State=UP
CONF

for d in slurmctld slurmd; do
  if alive /run/slurm/$d.pid; then
    log "$d already running (pid $(cat /run/slurm/$d.pid)); leaving it alone"
  else
    /usr/sbin/$d
    STARTED+=(/run/slurm/$d.pid)
  fi
done
for _ in $(seq 30); do
  sinfo -h -o %t 2>/dev/null | grep -qE '^(idle|mix|alloc)' && break
  sleep 1
done
sinfo
sinfo -h -o %t | grep -qE '^(idle|mix|alloc)' || { log "the node did not come up"; tail -n 20 /var/log/slurm/*.log; exit 1; }

# ---- the workflow through SLURM ------------------------------------------------------------------------
cd "$WORK"
# a subset of tiny.yaml's figures (every kind of job, 30 of them): the whole tiny set is ~110 jobs, over 20 min of
# SLURM round trips on this machine; SLURM_TEST_FIGURES names the figure entries to keep
python - "$REPO/config/tiny.yaml" "$WORK/slurm.yaml" ${SLURM_TEST_FIGURES:-fig3_2 fig3_6 fig3_8 figA_1} <<'PY'
import sys, yaml
cfg = yaml.safe_load(open(sys.argv[1]))
cfg["figures"] = {k: v for k, v in cfg["figures"].items() if k in sys.argv[3:]}
cfg["label"] = "tiny-slurm"
yaml.safe_dump(cfg, open(sys.argv[2], "w"), sort_keys=False)
PY
log "running config/tiny.yaml (figures: ${SLURM_TEST_FIGURES:-fig3_2 fig3_6 fig3_8 figA_1}) through workflow/profiles/slurm in $WORK (timeout ${TIMEOUT} s)"
T0=$(date +%s)
set +e
timeout -s KILL "$TIMEOUT" snakemake -s "$REPO/Snakefile" --configfile "$WORK/slurm.yaml" \
  --workflow-profile "$REPO/workflow/profiles/slurm" --jobs 2 \
  --default-resources slurm_partition=debug runtime=10 mem_mb=1000 cpus_per_task=1 \
  --slurm-status-command squeue --slurm-no-account --slurm-keep-successful-logs \
  --slurm-init-seconds-before-status-checks 2 --seconds-between-status-checks 2 --latency-wait 10 \
  > snakemake.out 2>&1
RC=$?
set -e
T1=$(date +%s)
tail -n 15 snakemake.out
log "snakemake exit status $RC after $((T1 - T0)) s"
[ "$RC" -eq 0 ] || { log "FAILED"; exit 1; }

# ---- checks --------------------------------------------------------------------------------------------
python - "$WORK" "$REPO" <<'PY'
import glob, os, sys
work, repo = sys.argv[1], sys.argv[2]
sys.path.insert(0, os.path.join(repo, "workflow", "scripts"))
import yaml, fiberplan
plan = fiberplan.build(yaml.safe_load(open(os.path.join(work, "slurm.yaml"))))
missing = [f"results/figures/{f}.{e}" for f in plan.figures for e in ("png", "pdf", "csv")
           if not os.path.getsize(os.path.join(work, "results", "figures", f"{f}.{e}"))]
trajs = [os.path.join(work, plan.traj(s)) for s in plan.sims]
missing += [t for t in trajs if not os.path.exists(t)]
log_dir = os.path.join(work, ".snakemake", "slurm_logs")
slurm_logs = glob.glob(os.path.join(log_dir, "**", "*.log"), recursive=True)
rules = {os.path.relpath(p, log_dir).split(os.sep)[0].replace("rule_", "") for p in slurm_logs}
print(f"[slurm-test] {len(plan.figures)} figures, {len(trajs)} trajectories; SLURM job logs: {len(slurm_logs)} "
      f"(rules: {sorted(rules)})")
if missing:
    sys.exit(f"[slurm-test] missing outputs: {missing}")
if not {"simulate", "analyze"} <= rules or not any(r.startswith("figure_fig") for r in rules):
    sys.exit("[slurm-test] simulate, analyze and figure jobs did not all run as SLURM jobs")
if len(slurm_logs) < len(plan.sims) + len(plan.analyses) + len(plan.figures):
    sys.exit(f"[slurm-test] expected a SLURM job per simulation, analysis and figure, found {len(slurm_logs)} logs")
PY
log "PASSED"
