#!/bin/sh
# make bench: writes the figures the benchmark printed (BENCH.txt) as the page
# docs/benchmarks.md, with the machine, the date and the commit measured.
#
# usage: scripts/bench-doc.sh BENCH.txt OUT.md
#
# A line `what: figures` is a row; a line ending in `:` heads the indented
# lines after it, each a row of its own (`label  figures`, or `label: figures`).
set -eu
IN=$1
OUT=$2
CPU=$(sed -n 's/^model name[[:space:]]*:[[:space:]]*//p' /proc/cpuinfo 2>/dev/null | head -1)
NPROC=$(nproc 2>/dev/null || echo '?')
COMMIT=$(git rev-parse --short HEAD 2>/dev/null || true)
DIRTY=
if [ -n "$COMMIT" ] && ! git diff --quiet HEAD -- 2>/dev/null; then DIRTY=' (with uncommitted changes)'; fi
TMP=$OUT.tmp.$$
trap 'rm -f "$TMP"' EXIT
{
    echo '# Benchmarks'
    echo
    echo 'Written by `make bench` (scripts/bench-doc.sh), which replaces this page on'
    echo 'every run; the programs are tests/bench_*.c. Wall times move with the load'
    echo 'of the machine; where a row gives CPU time, read that. Nothing here is'
    echo 'asserted: `make test` checks correctness, this page the speed.'
    echo
    echo "- Machine: ${CPU:-unknown CPU}, $NPROC cores (nproc)"
    echo "- Date: $(date -u '+%Y-%m-%d %H:%M UTC')"
    [ -n "$COMMIT" ] && echo "- Commit: $COMMIT$DIRTY"
    [ -n "${TB_BENCH_ONLY:-}" ] && echo "- Only the benchmarks matching: $TB_BENCH_ONLY (TB_BENCH_ONLY)"
    echo
    echo '| what | figures |'
    echo '| --- | --- |'
    awk '
        function cell(s) { gsub(/\|/, "\\|", s); gsub(/[ \t]+/, " ", s); sub(/^ /, "", s); sub(/ $/, "", s); return s }
        /^[ \t]*$/ { next }
        /^[ \t]/ {                              # an indented line under a heading:
            line = $0; sub(/^[ \t]+/, "", line) # its label ends at a colon or a gap
            if (match(line, /:?[ \t][ \t]+/) || match(line, /: /))
                print "| " cell(head ": " substr(line, 1, RSTART - 1)) " | " cell(substr(line, RSTART + RLENGTH)) " |"
            else print "| " cell(head) " | " cell(line) " |"
            next }
        /:[ \t]*$/ { head = $0; sub(/:[ \t]*$/, "", head); next }
        {   i = index($0, ": ")
            if (i) print "| " cell(substr($0, 1, i - 1)) " | " cell(substr($0, i + 2)) " |"
            else print "| " cell($0) " | |"
            head = "" }
    ' "$IN"
} > "$TMP"
mv "$TMP" "$OUT"
trap - EXIT
