#!/bin/sh
# make bench: every benchmark, each printing speed-against-error tables (DESIGN §9).
# Tables also land in $BUILD/bench/results.md. Set BENCH_QUICK=1 for a smaller run.
set -u
BUILD=${BUILD:-build}
out=$BUILD/bench/results.md
mkdir -p "$BUILD/bench"
: >"$out"
q=""
[ "${BENCH_QUICK:-0}" = 1 ] && q=--quick
status=0
for b in "$BUILD"/bench/bench_*; do
    [ -x "$b" ] || continue
    echo "== $(basename "$b")" | tee -a "$out"
    "$b" $q | tee -a "$out" || status=1
    echo | tee -a "$out"
done
for s in tests/bench/*.sh; do
    case $(basename "$s") in run-bench.sh|lib.sh) continue ;; esac
    [ -f "$s" ] || continue
    echo "== $(basename "$s" .sh)" | tee -a "$out"
    sh "$s" $q | tee -a "$out" || status=1
    echo | tee -a "$out"
done
echo "tables written to $out"
exit $status
