#!/bin/sh
# make scorecard: discovery on campaigns drawn by seed from the independent
# generator (scorecard_gen.c), scored against what was planted; prints the
# table and writes it into docs/discovery.md between the scorecard markers.
#   SCORECARD_N (40) campaigns, SCORECARD_SEED (1), SCORECARD_JOBS (2)
#   campaigns at once (discovery with one thread each), SCORECARD_OUT
#   (build/scorecard/runs), SCORECARD_DOC (docs/discovery.md; empty: no write),
#   SCORECARD_RESUME=1 keeps the campaigns already answered in SCORECARD_OUT,
#   SCORECARD_REPORT_ONLY=1 runs nothing and reports the answered ones.
set -u
BIN=${TB_BIN:-build/tailbeat}
GEN=${SCORECARD_GEN:-build/scorecard/scorecard_gen}
OUT=${SCORECARD_OUT:-build/scorecard/runs}
N=${SCORECARD_N:-40}
SEED=${SCORECARD_SEED:-1}
JOBS=${SCORECARD_JOBS:-2}
DOC=${SCORECARD_DOC-docs/discovery.md}
# The designs, sized so that N campaigns fit in about 30 minutes on 2 cores
# (see docs/discovery.md): trials from rest of 20-22 s, moving windows of
# 8-10 s (fewer would leave discovery too few residuals per parameter).
GENOPTS=${SCORECARD_GENOPTS:---trials 10 --trials-moving 12 --rest-s 20,22 --window-s 8,10}
# Discovery as a user runs it, without the resampled stability: it names no
# step and changes no parameter (test_discover checks so) and is about 40 %
# of the time. SCORECARD_DISCOVER_OPTS= (empty) runs it too.
DISCOPTS=${SCORECARD_DISCOVER_OPTS---no-stability}

for f in "$BIN" "$GEN"; do
    [ -x "$f" ] || { echo "scorecard: $f is missing (make scorecard builds it)" >&2; exit 1; }
done
REPORT_ONLY=${SCORECARD_REPORT_ONLY:-}
RESUME=${SCORECARD_RESUME:-$REPORT_ONLY}
if [ -z "$RESUME" ]; then rm -rf "$OUT" || exit 1; fi
mkdir -p "$OUT" || exit 1

# Does this build's manifest reader know the `start` column? A campaign that
# fails at once on an empty subset tells, before any fit.
"$GEN" gen --seed 1 --index 0 --out "$OUT/probe" --trials 2 --rest-s 2,2 --truth none >/dev/null || exit 1
STARTCOL=
if "$BIN" discover "$OUT/probe/manifest.csv" --subset trial=none --quiet 2>&1 | grep -q "start"; then
    STARTCOL=--no-start-column
    echo "scorecard: this build rejects the manifest's start column; campaigns written without it" >&2
fi
rm -rf "$OUT/probe"

rm -rf "$OUT"/*.claim
run_slot() { # the next campaign no worker has claimed (mkdir is atomic), until none is left
    i=0
    while [ "$i" -lt "$N" ]; do
        d=$(printf '%s/c%02d' "$OUT" "$i")
        if { [ -n "$RESUME" ] && [ -s "$d/result.json" ] && [ -s "$d/elapsed_s" ]; } || ! mkdir "$d.claim" 2>/dev/null; then
            i=$((i + 1))
            continue
        fi
        rm -rf "$d"
        # shellcheck disable=SC2086
        "$GEN" gen --seed "$SEED" --index "$i" --out "$d" $GENOPTS $STARTCOL || echo "generator failed" > "$d.err"
        t1=$(date +%s)
        # CPU seconds too: on a machine shared with other work the wall
        # clock says little about discovery's own cost.
        if [ -x /usr/bin/time ]; then
            /usr/bin/time -f '%U %S' -o "$d/cpu_times" \
                "$BIN" discover "$d/manifest.csv" --json --threads 1 --quiet $DISCOPTS -o "$d/result.json" 2> "$d/discover.err"
            awk '{ printf "%.1f\n", $1 + $2 }' "$d/cpu_times" > "$d/cpu_s"
        else
            "$BIN" discover "$d/manifest.csv" --json --threads 1 --quiet $DISCOPTS -o "$d/result.json" 2> "$d/discover.err"
        fi
        t2=$(date +%s)
        echo $((t2 - t1)) > "$d/elapsed_s"
        echo "scorecard: campaign $i: $(sed -n 's/^kind = //p;s/^effect[12] = //p;s/^term = //p' "$d/truth.ini" | tr '\n' ' ')($((t2 - t1)) s, $(cat "$d/cpu_s" 2>/dev/null || echo '?') s CPU)" >&2
        i=$((i + 1))
    done
}
j=0
[ -z "$REPORT_ONLY" ] || j=$JOBS
while [ "$j" -lt "$JOBS" ]; do
    run_slot "$j" &
    j=$((j + 1))
done
wait
rm -rf "$OUT"/*.claim


DIRS=
for d in "$OUT"/c[0-9]*; do
    [ -s "$d/elapsed_s" ] && DIRS="$DIRS $d" # answered (or failed), not still running
done
NDONE=$(echo $DIRS | wc -w)
[ -n "$DIRS" ] || { echo "scorecard: no campaign in $OUT" >&2; exit 1; }
# shellcheck disable=SC2086
"$GEN" score $DIRS > "$OUT/campaigns.txt"
# shellcheck disable=SC2086
"$GEN" table $DIRS > "$OUT/table.md"
{
    echo "Scorecard of $(date -u +%Y-%m-%d), $(nproc) cores, seed $SEED, $NDONE of $N campaigns" \
         "answered ($JOBS at once, \`discover --json --threads 1 $DISCOPTS\`; load average $(cut -d' ' -f1-3 /proc/loadavg 2>/dev/null))."
    echo
    cat "$OUT/table.md"
    echo
    echo "Per campaign (ok: yes, yes+ with a spurious step, NO missed, FA false alarm, ERR no result):"
    echo
    echo '```'
    cat "$OUT/campaigns.txt"
    echo '```'
} > "$OUT/section.md"
cat "$OUT/section.md"

if [ -n "$DOC" ]; then
    mkdir -p "$(dirname "$DOC")"
    if [ ! -f "$DOC" ]; then
        printf '# Discovery\n\n## Scorecard\n\n<!-- scorecard:begin -->\n<!-- scorecard:end -->\n' > "$DOC"
    fi
    grep -q '^<!-- scorecard:begin -->$' "$DOC" && grep -q '^<!-- scorecard:end -->$' "$DOC" || {
        echo "scorecard: $DOC lacks the lines <!-- scorecard:begin --> and <!-- scorecard:end -->" >&2; exit 1; }
    awk -v sec="$OUT/section.md" '
        /^<!-- scorecard:begin -->$/ { print; while ((getline l < sec) > 0) print l; skip = 1; next }
        /^<!-- scorecard:end -->$/ { skip = 0 }
        !skip { print }' "$DOC" > "$DOC.tmp" && mv "$DOC.tmp" "$DOC"
    echo "scorecard: table written into $DOC" >&2
fi
