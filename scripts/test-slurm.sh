#!/bin/bash
# The Slurm path against a real Slurm: starts a single-node cluster on this
# machine (Debian's slurm-wlm and munge: munged, slurmctld and slurmd on
# localhost, 2 CPUs, everything in a temporary directory), and then
#   1. runs the sample campaign through scripts/batch-slurm.sh, waits for the
#      aggregation job and requires the summary.csv of `tailbeat batch -j 2`
#      (timing columns aside; there are none today) and the same trials.csv;
#   2. runs it again, kills one array task while its trial runs (and cancels
#      the aggregation job), re-submits, and requires that the re-submission
#      ran that trial alone and that nothing is lost or duplicated: the same
#      summary.csv, every trial once in trials.csv, no temporaries left;
#   3. requires that a failing sbatch (an unknown partition) makes
#      batch-slurm.sh print Slurm's own message and exit non-zero.
# Every daemon is stopped at the end, whatever happens, and the test checks
# that nothing it started is left running.
#
# usage: scripts/test-slurm.sh [--install]   (as root; `make` first: it uses build/tailbeat)
#   --install   only install slurm-wlm and munge when missing (root), then exit
# Not root, Slurm missing: says so and skips (exit 0). Root, Slurm missing:
# installs slurm-wlm and munge. Exit status 0 pass or skip, 1 fail.
# environment: TB_BIN  the tailbeat binary (default build/tailbeat)
set -eu
set -o pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
tb=${TB_BIN:-$here/build/tailbeat}
manifest=$here/sample-data/campaign/manifest.csv
say() { printf 'test-slurm: %s\n' "$*" >&2; }
fail() { say "FAIL: $*"; exit 1; }
export PATH=$PATH:/usr/sbin:/sbin

# --- is there a Slurm to start? ----------------------------------------------
have_slurm() {
  local c
  for c in munged mungekey slurmctld slurmd sbatch squeue sinfo scontrol scancel; do
    command -v "$c" >/dev/null 2>&1 || return 1
  done
}
install_slurm() {
  say "installing slurm-wlm and munge"
  # No package script may start the system's own daemons meanwhile.
  local policy=/usr/sbin/policy-rc.d added=0 rc=0
  if [ ! -e "$policy" ]; then printf '#!/bin/sh\nexit 101\n' >"$policy" && chmod 755 "$policy" && added=1; fi
  export DEBIAN_FRONTEND=noninteractive
  { apt-get install -y -qq --no-install-recommends slurm-wlm munge </dev/null ||
    { apt-get update -qq </dev/null && apt-get install -y -qq --no-install-recommends slurm-wlm munge </dev/null; }; } >&2 || rc=1
  [ "$added" = 0 ] || rm -f "$policy"
  [ "$rc" = 0 ] || fail "apt-get install slurm-wlm munge failed"
  have_slurm || fail "slurm-wlm and munge are installed, but a Slurm command is still missing"
}
if ! have_slurm; then
  if [ "$(id -u)" != 0 ]; then
    say "SKIP: Slurm is not installed (Debian packages slurm-wlm, munge) and this is not root"
    say "to run it: sudo apt-get install slurm-wlm munge && sudo scripts/test-slurm.sh"
    exit 0
  fi
  install_slurm
fi
[ "${1:-}" != --install ] || exit 0
if [ "$(id -u)" != 0 ]; then
  say "SKIP: starting slurmd needs root (Slurm is installed; run: sudo scripts/test-slurm.sh)"
  exit 0
fi
[ -x "$tb" ] || fail "$tb not found: run make first (or set TB_BIN)"
[ -r "$manifest" ] || fail "$manifest not found"

# --- a private single-node cluster in a temporary directory ------------------
tmp=$(mktemp -d /tmp/tb-slurm.XXXXXX)
chmod 755 "$tmp"   # munged requires its socket's directories to be searchable by all
mkdir -p "$tmp/munge" "$tmp/run" "$tmp/state" "$tmp/spool" "$tmp/log"
chmod 700 "$tmp/munge"
chmod 755 "$tmp/run"
# Marks every process the test starts: the daemons and, through sbatch's
# environment, the jobs (not this shell, so that its own children are not counted).
mark="TB_SLURM_TEST=$tmp"
export SLURM_CONF=$tmp/slurm.conf
node=$(uname -n | cut -d. -f1)

port_free() { ! (exec 3<>"/dev/tcp/127.0.0.1/$1") 2>/dev/null; }
port=$((20000 + $$ % 20000))
while ! port_free "$port" || ! port_free $((port + 1)); do port=$((port + 2)); done

cat >"$SLURM_CONF" <<EOF
# tailbeat test-slurm: a single-node cluster, started and stopped by the test
ClusterName=tailbeat-test
SlurmctldHost=$node(127.0.0.1)
SlurmctldPort=$port
SlurmdPort=$((port + 1))
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$tmp/run/munge.sock
StateSaveLocation=$tmp/state
SlurmdSpoolDir=$tmp/spool
SlurmctldPidFile=$tmp/run/slurmctld.pid
SlurmdPidFile=$tmp/run/slurmd.pid
SlurmctldLogFile=$tmp/log/slurmctld.log
SlurmdLogFile=$tmp/log/slurmd.log
MailProg=/bin/true
# A container: no cgroups, no accounting.
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SwitchType=switch/none
MpiDefault=none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
ReturnToService=2
SlurmdParameters=config_overrides
KillWait=5
MinJobAge=3600
NodeName=$node NodeAddr=127.0.0.1 CPUs=2 State=UNKNOWN
PartitionName=debug Nodes=$node Default=YES MaxTime=INFINITE State=UP
EOF

pid_munged="" pid_ctld="" pid_slurmd=""
# Processes carrying this test's marker (daemons, slurmstepd, job processes).
marked() {
  grep -l -s -a -z -x -F "$mark" /proc/[0-9]*/environ | sed 's|^/proc/\([0-9]*\)/environ$|\1|' |
    grep -vx "$$" || true
}
stop_pid() {   # stop_pid PID NAME: TERM, up to 15 s, then KILL
  local pid=$1 i
  [ -n "$pid" ] && kill -0 "$pid" 2>/dev/null || return 0
  kill -TERM "$pid" 2>/dev/null || true
  for i in $(seq 1 150); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
  if kill -0 "$pid" 2>/dev/null; then say "$2 (pid $pid) ignored SIGTERM: killed"; kill -KILL "$pid" 2>/dev/null || true; fi
  wait "$pid" 2>/dev/null || true
}
cleanup() {
  local rc=$? jobs left p
  trap - EXIT INT TERM
  set +e
  if [ -n "$pid_ctld" ] && kill -0 "$pid_ctld" 2>/dev/null; then
    jobs=$(squeue -h -o %A 2>/dev/null | sort -u)
    [ -z "$jobs" ] || scancel $jobs 2>/dev/null
    for p in $(seq 1 100); do [ -z "$(squeue -h -o %A 2>/dev/null)" ] && break; sleep 0.2; done
  fi
  stop_pid "$pid_slurmd" slurmd
  stop_pid "$pid_ctld" slurmctld
  stop_pid "$pid_munged" munged
  sleep 0.5
  left=$(marked)
  if [ -n "$left" ]; then
    say "FAIL: left running after the daemons stopped:"
    for p in $left; do say "  $p: $(tr '\0' ' ' 2>/dev/null <"/proc/$p/cmdline")"; kill -KILL "$p" 2>/dev/null; done
    rc=1
  fi
  if [ "$rc" = 0 ]; then rm -rf "$tmp"
  else
    for f in "$tmp"/log/*.log; do [ -s "$f" ] && { say "--- tail of $f"; tail -15 "$f" >&2; }; done
    say "logs and outputs kept in $tmp"
  fi
  exit "$rc"
}
trap cleanup EXIT
trap 'say "interrupted"; exit 1' INT TERM

# Waits (up to $2 s) until command $1 succeeds.
wait_for() {
  local i
  for i in $(seq 1 $(($2 * 5))); do eval "$1" >/dev/null 2>&1 && return 0; sleep 0.2; done
  return 1
}

say "starting munged, slurmctld, slurmd (node $node, ports $port-$((port + 1)), in $tmp)"
mungekey --create --keyfile="$tmp/munge/munge.key" >/dev/null
env "$mark" munged --foreground --socket="$tmp/run/munge.sock" --key-file="$tmp/munge/munge.key" \
  --pid-file="$tmp/run/munged.pid" --log-file="$tmp/log/munged.log" --seed-file="$tmp/munge/seed" \
  </dev/null >"$tmp/log/munged.out" 2>&1 &
pid_munged=$!
wait_for "munge -S '$tmp/run/munge.sock' -n </dev/null | unmunge -S '$tmp/run/munge.sock'" 10 ||
  { cat "$tmp/log/munged.out" >&2; fail "munged did not start"; }
env "$mark" slurmctld -D -i -f "$SLURM_CONF" </dev/null >"$tmp/log/slurmctld.out" 2>&1 &
pid_ctld=$!
wait_for "scontrol ping | grep -q UP" 30 || { tail "$tmp/log/slurmctld.out" >&2; fail "slurmctld did not start"; }
env "$mark" slurmd -D -N "$node" -f "$SLURM_CONF" </dev/null >"$tmp/log/slurmd.out" 2>&1 &
pid_slurmd=$!
wait_for "[ \"\$(sinfo -h -n '$node' -o %T)\" = idle ]" 60 ||
  { tail "$tmp/log/slurmd.out" >&2; sinfo >&2; fail "the node did not become idle"; }
say "cluster up: $(sinfo -h -o '%P %a %D node(s) %T %C(A/I/O/T) CPUs')"

# --- helpers --------------------------------------------------------------------
job_state() { scontrol -o show job "$1" 2>/dev/null | grep -o 'JobState=[A-Z_]*' | head -1 | cut -d= -f2; }
wait_job() {   # wait_job JOBID SECONDS: until the job (every task of an array) has ended
  local i
  for i in $(seq 1 $(($2 * 2))); do
    [ -z "$(squeue -h -j "$1" -o %T 2>/dev/null)" ] && return 0
    sleep 0.5
  done
  squeue >&2
  fail "job $1 still not done after $2 s"
}
submit() {   # submit OUTDIR: batch-slurm.sh; sets $array and $agg
  local out
  out=$(env "$mark" TAILBEAT="$tb" sh "$here/scripts/batch-slurm.sh" "$manifest" "$1") || fail "batch-slurm.sh failed: $out"
  say "$out"
  array=$(printf '%s\n' "$out" | sed -n 's/.*trials array \([0-9]*\).*/\1/p')
  agg=$(printf '%s\n' "$out" | sed -n 's/.*aggregation \([0-9]*\).*/\1/p')
  [ -n "$array" ] && [ -n "$agg" ] || fail "no job ids in the output of batch-slurm.sh"
}
# A CSV without its comment lines and without the columns named in $3
# (space-separated), sorted by its first column after the header.
strip_cols() {
  awk -F, -v drop=" $2 " '/^#/ { next }
    !h { for (i = 1; i <= NF; i++) keep[i] = index(drop, " " $i " ") == 0; h = 1 }
    { s = ""; for (i = 1; i <= NF; i++) if (keep[i]) s = s (s == "" ? "" : ",") $i; print s }' "$1" |
    { IFS= read -r head; printf '%s\n' "$head"; sort; }
}
TIMING="seconds elapsed_s wall_s cpu_s"   # timing columns, were there any (there are none today)
same_results() {   # same_results OUTDIR LABEL
  [ -s "$1/summary.csv" ] || fail "$2: no $1/summary.csv"
  diff <(strip_cols "$ref/summary.csv" "$TIMING") <(strip_cols "$1/summary.csv" "$TIMING") >&2 ||
    fail "$2: summary.csv differs from that of tailbeat batch -j 2 (diff above: < batch -j 2, > Slurm)"
  diff <(strip_cols "$ref/trials.csv" "$TIMING traj overlay") <(strip_cols "$1/trials.csv" "$TIMING traj overlay") >&2 ||
    fail "$2: trials.csv differs from that of tailbeat batch -j 2 (diff above)"
  local dup
  dup=$(awk -F, '/^#/ || !h++ { next } { print $1 }' "$1/trials.csv" | sort | uniq -d)
  [ -z "$dup" ] || fail "$2: trials listed twice in trials.csv: $dup"
  [ ! -s "$1/errors.txt" ] || { cat "$1/errors.txt" >&2; fail "$2: errors.txt is not empty"; }
  local temps
  temps=$(find "$1" -name '*.tmp.*')
  [ -z "$temps" ] || fail "$2: temporaries left: $temps"
}

# --- 0. the reference: tailbeat batch -j 2 ------------------------------------
ref=$tmp/ref
t0=$SECONDS
"$tb" batch "$manifest" -j 2 -o "$ref" --quiet || fail "tailbeat batch -j 2 failed"
ids=$("$tb" batch "$manifest" --list)
n=$(printf '%s\n' "$ids" | wc -l)
say "reference: tailbeat batch -j 2, $n trials, $((SECONDS - t0)) s"

# --- 1. the campaign through Slurm ----------------------------------------------
t0=$SECONDS
submit "$tmp/out1"
wait_job "$array" 300
wait_job "$agg" 120
[ "$(job_state "$agg")" = COMPLETED ] || fail "aggregation job $agg: $(job_state "$agg") (log: $tmp/out1/slurm/)"
bad=$(squeue -h -t all -j "$array" -o '%i %T' 2>/dev/null | grep -v COMPLETED || true)
[ -z "$bad" ] || fail "array tasks that did not complete: $bad"
same_results "$tmp/out1" "Slurm run"
say "ok: $n array tasks + aggregation, same summary.csv and trials.csv as batch -j 2 ($((SECONDS - t0)) s)"

# --- 2. kill one array task mid-run, re-submit ------------------------------------
t0=$SECONDS
out2=$tmp/out2
submit "$out2"
killed=""
# The first task whose trial's process is caught running is cancelled; a trial
# that finishes before the signal lands does not count, the next one is tried.
for k in $(seq 1 $((n - 2))); do
  id=$(printf '%s\n' "$ids" | sed -n "${k}p")
  caught=0
  for i in $(seq 1 600); do
    # a process with the arguments OUTDIR --only ID
    for f in $(grep -l -s -a -z -x -F -- "$id" /proc/[0-9]*/cmdline); do
      grep -q -s -a -z -x -F -- "$out2" "$f" && { caught=1; break; }
    done
    [ "$caught" = 1 ] && break
    [ -f "$out2/trials/$id.csv" ] && break
    sleep 0.05
  done
  [ "$caught" = 1 ] || continue
  scancel "${array}_$k"
  wait_for "[ -z \"\$(squeue -h -j ${array}_$k -o %T)\" ]" 30 || fail "task ${array}_$k did not end after scancel"
  if [ ! -f "$out2/trials/$id.csv" ]; then killed=$k; break; fi
  say "(trial $id finished before scancel landed; trying the next task)"
done
[ -n "$killed" ] || fail "could not cancel an array task while its trial ran"
kid=$(printf '%s\n' "$ids" | sed -n "${killed}p")
scancel "$agg"   # the user cancels the rest of the run and re-submits
wait_job "$array" 300
wait_job "$agg" 30
[ "$(job_state "${array}_$killed")" = CANCELLED ] || fail "task ${array}_$killed: $(job_state "${array}_$killed"), not CANCELLED"
[ ! -f "$out2/trials/$kid.csv" ] || fail "trial $kid has a result although its task was cancelled"
say "task ${array}_$killed (trial $kid) cancelled mid-run; aggregation $agg cancelled; re-submitting"
submit "$out2"
wait_job "$array" 300
wait_job "$agg" 120
[ "$(job_state "$agg")" = COMPLETED ] || fail "aggregation job $agg after the re-submission: $(job_state "$agg")"
# The re-submission ran the cancelled trial, and only that one.
ran=$(cat "$out2"/slurm/trial-"$array"_*.log | sed -n 's/^batch: \(.*\): ok$/\1/p' | sort | tr '\n' ' ')
[ "$ran" = "$kid " ] || fail "the re-submission ran trials [$ran], expected [$kid]"
grep -q "0 run, $n up to date" "$out2/slurm/aggregate-$agg.log" ||
  { cat "$out2/slurm/aggregate-$agg.log" >&2; fail "the aggregation after the re-submission re-ran trials"; }
same_results "$out2" "killed and re-submitted run"
say "ok: re-submission ran trial $kid only; nothing lost or duplicated ($((SECONDS - t0)) s)"

# --- 3. sbatch fails: Slurm's own message, non-zero exit ----------------------------
set +e
msg=$(env "$mark" TAILBEAT="$tb" sh "$here/scripts/batch-slurm.sh" "$manifest" "$tmp/out3" --partition=no-such-partition 2>&1)
rc=$?
set -e
[ "$rc" != 0 ] || fail "batch-slurm.sh with an unknown partition exited 0: $msg"
printf '%s\n' "$msg" | grep -q 'sbatch: error:.*[Pp]artition' || fail "batch-slurm.sh did not print Slurm's message: $msg"
[ -z "$(squeue -h -o %A)" ] || fail "jobs left queued after the failed submission: $(squeue -h -o %A | tr '\n' ' ')"
say "ok: sbatch failure reported (exit $rc): $(printf '%s\n' "$msg" | grep 'sbatch: error' | head -1)"
say "PASS"
