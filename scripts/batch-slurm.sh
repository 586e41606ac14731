#!/bin/sh
# Runs a tailbeat batch as a Slurm job array: one array task per trial
# (`tailbeat batch MANIFEST -o OUTDIR --only TRIAL`), then one dependent job
# that aggregates the results into OUTDIR/summary.csv and trials.csv.
#
# usage (on the login node):  scripts/batch-slurm.sh MANIFEST OUTDIR [SBATCH-OPTIONS...]
#   submits the array (one task per usable trial of the manifest) and the
#   aggregation job (--dependency=afterany), printing both job ids.
#   e.g. scripts/batch-slurm.sh campaign/manifest.csv out --partition=short --time=00:20:00
# environment: TAILBEAT  the tailbeat binary (default: tailbeat on PATH); the
#   manifest, its sources and OUTDIR must be on a file system every node sees.
# Inside the array this same script runs one trial (SLURM_ARRAY_TASK_ID set).
set -eu
bin=${TAILBEAT:-tailbeat}
if [ -n "${SLURM_ARRAY_TASK_ID:-}" ] && [ "${TB_SLURM_ROLE:-}" = task ]; then
  manifest=$1
  outdir=$2
  id=$("$bin" batch "$manifest" --list 2>/dev/null | sed -n "${SLURM_ARRAY_TASK_ID}p")
  [ -n "$id" ] || { echo "batch-slurm: no trial number $SLURM_ARRAY_TASK_ID in $manifest" >&2; exit 1; }
  exec "$bin" batch "$manifest" -o "$outdir" --only "$id"
fi
if [ $# -lt 2 ]; then
  sed -n '2,14p' "$0" >&2
  exit 2
fi
manifest=$1
outdir=$2
shift 2
command -v sbatch >/dev/null 2>&1 || { echo "batch-slurm: sbatch not found (not a Slurm cluster?)" >&2; exit 2; }
n=$("$bin" batch "$manifest" --list 2>/dev/null | wc -l)
[ "$n" -gt 0 ] || { echo "batch-slurm: no usable trial in $manifest" >&2; exit 1; }
mkdir -p "$outdir/slurm"
array=$(TB_SLURM_ROLE=task sbatch --parsable --export=ALL,TB_SLURM_ROLE=task,TAILBEAT="$bin" \
  --array="1-$n" --job-name=tailbeat-trial --output="$outdir/slurm/trial-%a.log" "$@" "$0" "$manifest" "$outdir")
agg=$(sbatch --parsable --dependency="afterany:$array" --job-name=tailbeat-aggregate \
  --output="$outdir/slurm/aggregate.log" "$@" --wrap "'$bin' batch '$manifest' -o '$outdir'")
echo "submitted: trials array $array ($n tasks), aggregation $agg; results in $outdir (summary.csv, errors.txt)"
