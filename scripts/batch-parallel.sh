#!/bin/sh
# Runs a tailbeat batch with GNU parallel: every trial is one independent
# command (`tailbeat batch MANIFEST -o OUTDIR --only TRIAL`), then one final
# `tailbeat batch` aggregates (the trials are up to date, so it only reads
# their results) and reports bad manifest rows and failed trials.
#
# usage: scripts/batch-parallel.sh MANIFEST OUTDIR [JOBS] [-- PARALLEL-OPTIONS...]
#   JOBS               parallel jobs on this host (default: number of CPUs)
#   PARALLEL-OPTIONS   passed to GNU parallel, e.g. to spread over hosts by ssh:
#                      -- --sshloginfile hosts.txt --workdir .    (tailbeat and the
#                      data must be at the same paths on every host, e.g. on NFS)
# environment: TAILBEAT  the tailbeat binary (default: tailbeat on PATH)
# exit status: 0 when every trial succeeded and no manifest row was skipped, else 1.
set -eu
if [ $# -lt 2 ]; then
  sed -n '2,15p' "$0" >&2
  exit 2
fi
manifest=$1
outdir=$2
shift 2
jobs=0   # GNU parallel: one job per CPU
if [ $# -gt 0 ] && [ "$1" != "--" ]; then jobs=$1; shift; fi
[ $# -gt 0 ] && [ "$1" = "--" ] && shift
bin=${TAILBEAT:-tailbeat}
command -v parallel >/dev/null 2>&1 || { echo "batch-parallel: GNU parallel not found (Debian package 'parallel')" >&2; exit 2; }
mkdir -p "$outdir"
# The trial list; bad rows are reported by the final aggregation run.
ids=$("$bin" batch "$manifest" --list 2>/dev/null || true)
status=0
if [ -n "$ids" ]; then
  printf '%s\n' "$ids" | parallel --will-cite --halt never -j "$jobs" "$@" \
    "$bin" batch "$manifest" -o "$outdir" --quiet --only {} || status=1
fi
"$bin" batch "$manifest" -o "$outdir" || status=1
exit $status
