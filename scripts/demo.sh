#!/bin/sh
# make demo: the whole pipeline on sample-data/ (a SYNTHETIC campaign rendered
# from the model, truth in sample-data/campaign/truth/), written to demo-out/.
#
# usage: scripts/demo.sh BUILD/tailbeat
set -eu
TB=$1
OUT=${DEMO_OUT:-demo-out}
CAMPAIGN=sample-data/campaign
mkdir -p "$OUT"
step() { printf '\n== %s\n' "$*"; }

step "1/7 the model: the paper's Sec 3.4 thrust and Figs 4-9"
"$TB" steady --bias-deg 0 --amp-deg 15 --freq-hz 0.9 --json | grep -E '"thrust_n"|"speed_mps"'
"$TB" steady --bias-deg 0 --amp-deg 15 --freq-hz 0.9 --no-body-motion --json | grep -E '"thrust_n"|"speed_mps"'
"$TB" sweep -o "$OUT/figs"

step "2/7 batch: track every video, fit every orbit, aggregate repetitions (2 workers)"
"$TB" batch "$CAMPAIGN/manifest.csv" -j 2 -o "$OUT/batch"
cat "$OUT/batch/summary.csv"

step "3/7 compare the model variants with the measured summary"
"$TB" compare "$OUT/batch"

step "4/7 identify the coefficients as in Secs 3.2, 4.1 and 4.2"
"$TB" identify paper "$OUT/batch" --json -o "$OUT/identify.json"
grep -E '"(cd|kd|cl_beta|cd0|cd1|kd0|kd1)"' "$OUT/identify.json" | head -12 || true

step "5/7 discover what the model gets wrong (held-out check)"
# The batch directory: discover reads its manifest of the tracked trajectories.
"$TB" discover "$OUT/batch" --json --threads 2 --max-duration 45 \
  --plot "$OUT/batch/discover" --table "$OUT/batch/discover/residuals.csv" -o "$OUT/batch/discover/discover.json"
grep -E '"effect"|"reduction_pct"|"residual_signature"' "$OUT/batch/discover/discover.json" | head -4
echo "(truth: $(grep -E '^(name|vx|vy)' "$CAMPAIGN/truth/truth.ini" | tr '\n' ' '))"

step "6/7 report"
"$TB" report "$OUT/batch" -o "$OUT/report.html" --title "tailbeat demo: synthetic sample campaign"

step "7/7 done"
echo "report: $OUT/report.html; figures: $OUT/figs/; batch results: $OUT/batch/"
