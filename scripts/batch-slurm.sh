#!/bin/sh
# Runs a tailbeat batch as a Slurm job array: one array task per trial
# (`tailbeat batch MANIFEST -o OUTDIR --only TRIAL`), then one dependent job
# (--dependency=afterany) that aggregates into OUTDIR/summary.csv, trials.csv
# and errors.txt. That job also runs any trial a task did not finish; a
# re-submission re-runs only what is missing (the rest is up to date).
#
# usage (on the login node):  scripts/batch-slurm.sh MANIFEST OUTDIR [SBATCH-OPTIONS...]
#   submits both and prints their job ids; the options go to both sbatch calls,
#   e.g. scripts/batch-slurm.sh campaign/manifest.csv out --partition=short --time=00:20:00
# environment: TAILBEAT  the tailbeat binary (default: tailbeat on PATH); the
#   binary, the manifest, its sources and OUTDIR must be at the same paths on
#   every node. Logs: OUTDIR/slurm/trial-JOB_TASK.log, aggregate-JOB.log.
# exit status: 0 submitted; 1 no usable trial, or sbatch failed (its message is
#   printed; nothing is left queued); 2 bad usage or no sbatch.
# Inside the jobs this same script runs one trial or the aggregation.
set -eu
case "${1:-}" in
--slurm-task)
  # BIN MANIFEST OUTDIR LIST: LIST is the trial list written at submission
  # (line N: array task N).
  id=$(sed -n "${SLURM_ARRAY_TASK_ID:?not an array task}p" "$5")
  [ -n "$id" ] || { echo "batch-slurm: no trial number $SLURM_ARRAY_TASK_ID in $5" >&2; exit 1; }
  exec "$2" batch "$3" -o "$4" --only "$id"
  ;;
--slurm-aggregate)
  exec "$2" batch "$3" -o "$4"
  ;;
esac
bin=${TAILBEAT:-tailbeat}
if [ $# -lt 2 ]; then
  sed -n '2,16p' "$0" >&2
  exit 2
fi
command -v sbatch >/dev/null 2>&1 || { echo "batch-slurm: sbatch not found (not a Slurm cluster?)" >&2; exit 2; }
abspath() { case "$1" in /*) printf '%s\n' "$1" ;; *) printf '%s/%s\n' "$(pwd)" "$1" ;; esac; }
case "$bin" in
*/*) bin=$(abspath "$bin") ;;
*) bin=$(command -v "$bin") || { echo "batch-slurm: $bin not found on PATH (set TAILBEAT)" >&2; exit 2; } ;;
esac
[ -x "$bin" ] || { echo "batch-slurm: $bin is not an executable (TAILBEAT)" >&2; exit 2; }
manifest=$(abspath "$1")
outdir=$(abspath "$2")
shift 2
script=$(abspath "$0")
mkdir -p "$outdir/slurm"
# The trials, in task order, as they are now (bad rows are named on stderr
# here and in errors.txt by the aggregation).
list=$(mktemp "$outdir/slurm/trials.XXXXXX")
"$bin" batch "$manifest" --list >"$list" || true
n=$(wc -l <"$list")
[ "$n" -gt 0 ] || { rm -f "$list"; echo "batch-slurm: no usable trial in $manifest" >&2; exit 1; }
# sbatch prints its own error message on stderr; --parsable prints JOBID[;CLUSTER].
array=$(sbatch --parsable --array="1-$n" --job-name=tailbeat-trial --output="$outdir/slurm/trial-%A_%a.log" \
  "$@" "$script" --slurm-task "$bin" "$manifest" "$outdir" "$list") ||
  { echo "batch-slurm: sbatch failed (Slurm's message above); nothing submitted" >&2; exit 1; }
array=${array%%;*}
agg=$(sbatch --parsable --dependency="afterany:$array" --job-name=tailbeat-aggregate \
  --output="$outdir/slurm/aggregate-%j.log" "$@" "$script" --slurm-aggregate "$bin" "$manifest" "$outdir") || {
  echo "batch-slurm: sbatch failed for the aggregation job (Slurm's message above); cancelling the trials array $array" >&2
  scancel "$array" || true
  exit 1
}
agg=${agg%%;*}
echo "submitted: trials array $array ($n tasks), aggregation $agg; results in $outdir (summary.csv, errors.txt)"
