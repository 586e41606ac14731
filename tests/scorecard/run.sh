#!/bin/sh
# make scorecard: discovery on campaigns drawn by seed from the independent
# generator (scorecard_gen.c), scored against what was planted; prints the
# table and writes it into docs/discovery.md between the scorecard markers.
#   SCORECARD_N (40) campaigns, SCORECARD_SEED (1), SCORECARD_JOBS (2)
#   campaigns at once (discovery with one thread each), SCORECARD_OUT
#   (build/scorecard/runs), SCORECARD_DOC (docs/discovery.md; empty: no write).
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

for f in "$BIN" "$GEN"; do
    [ -x "$f" ] || { echo "scorecard: $f is missing (make scorecard builds it)" >&2; exit 1; }
done
rm -rf "$OUT" && mkdir -p "$OUT" || exit 1

# Does this build's manifest reader know the `start` column? A campaign that
# fails at once on an empty subset tells, before any fit.
"$GEN" gen --seed 1 --index 0 --out "$OUT/probe" --trials 2 --rest-s 2,2 --truth none >/dev/null || exit 1
STARTCOL=
if "$BIN" discover "$OUT/probe/manifest.csv" --subset trial=none --quiet 2>&1 | grep -q "start"; then
    STARTCOL=--no-start-column
    echo "scorecard: this build rejects the manifest's start column; campaigns written without it" >&2
fi
rm -rf "$OUT/probe"

T0=$(date +%s)
run_slot() { # campaigns slot, slot + JOBS, ...
    i=$1
    while [ "$i" -lt "$N" ]; do
        d=$(printf '%s/c%02d' "$OUT" "$i")
        # shellcheck disable=SC2086
        "$GEN" gen --seed "$SEED" --index "$i" --out "$d" $GENOPTS $STARTCOL || echo "generator failed" > "$d.err"
        t1=$(date +%s)
        "$BIN" discover "$d/manifest.csv" --json --threads 1 --quiet -o "$d/result.json" 2> "$d/discover.err"
        t2=$(date +%s)
        echo $((t2 - t1)) > "$d/elapsed_s"
        echo "scorecard: campaign $i: $(sed -n 's/^kind = //p;s/^effect[12] = //p;s/^term = //p' "$d/truth.ini" | tr '\n' ' ')($((t2 - t1)) s)" >&2
        i=$((i + JOBS))
    done
}
j=0
while [ "$j" -lt "$JOBS" ]; do
    run_slot "$j" &
    j=$((j + 1))
done
wait
T1=$(date +%s)

DIRS=$(ls -d "$OUT"/c[0-9]* | sort)
# shellcheck disable=SC2086
"$GEN" score $DIRS > "$OUT/campaigns.txt"
# shellcheck disable=SC2086
"$GEN" table $DIRS > "$OUT/table.md"
COMMIT=$(git rev-parse --short HEAD 2>/dev/null || echo unknown)
{
    echo "Scorecard of $(date -u +%Y-%m-%d), commit $COMMIT, $(nproc) cores, seed $SEED, $N campaigns" \
         "($JOBS at once, one discovery thread each): $(( (T1 - T0) / 60 )) min $(( (T1 - T0) % 60 )) s in all."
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
