#!/bin/sh
# Checks a tailbeat HTML report in headless Chromium (no puppeteer: the checks
# run as a script injected into a copy of the page, which writes its verdict
# into the DOM; --dump-dom gives it back). Also writes a screenshot.
# usage: tests/report-check/run.sh REPORT.html WORKDIR [WIDTHxHEIGHT]
# Prints the verdict lines (tests/report-check/check.js) on stdout; exit 77
# when chromium is not installed, 1 when it fails.
set -eu
html=$1
work=$2
size=${3:-1280x1000}
command -v chromium >/dev/null 2>&1 || { echo "chromium not installed (Debian package 'chromium')" >&2; exit 77; }
here=$(cd "$(dirname "$0")" && pwd)
mkdir -p "$work"
base=$(basename "$html" .html)
copy="$work/$base.checked.html"
# the page's own script runs first (it adds the group filter), then the check
{ sed 's#</body></html>##' "$html"; echo '<script>'; cat "$here/check.js"; echo '</script></body></html>'; } >"$copy"
flags="--headless --no-sandbox --disable-gpu --disable-quic --no-first-run --disable-background-networking \
--disable-component-update --disable-sync --hide-scrollbars"
w=${size%x*}
h=${size#*x}
# both at once: a headless start spends most of its time waiting, not computing
timeout 120 chromium $flags --user-data-dir="$work/chr1" --window-size="$w,$h" --virtual-time-budget=5000 \
  --dump-dom "file://$copy" >"$work/$base.dom.html" 2>"$work/$base.chr1.log" &
dom=$!
timeout 120 chromium $flags --user-data-dir="$work/chr2" --window-size="$w,$h" --screenshot="$work/$base.png" \
  "file://$(cd "$(dirname "$html")" && pwd)/$(basename "$html")" >/dev/null 2>"$work/$base.chr2.log" &
shot=$!
wait $dom || { echo "chromium --dump-dom failed (log: $work/$base.chr1.log)" >&2; exit 1; }
wait $shot || { echo "chromium --screenshot failed (log: $work/$base.chr2.log)" >&2; exit 1; }
grep -q '<pre id="tb-verdict">$' "$work/$base.dom.html" || { echo "no verdict in the DOM (script error? $work/$base.chr1.log)" >&2; exit 1; }
sed -n '/<pre id="tb-verdict">$/,/^end$/p' "$work/$base.dom.html" | sed '1d;$d'

