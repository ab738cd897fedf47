#!/bin/sh
# Run vitrine's tests and print "N passed, N failed[, N skipped]" last.
#   tests/run-tests.sh all | unit | integration
# Unit tests are build/tests/test_*; integration tests are tests/integration/*.sh.
# Every test prints "ok NAME", "FAIL NAME" or "skip NAME: why"; a binary that
# exits non-zero without a FAIL line (a crash, a timeout) counts as one failure.
set -u
what=${1:-all}
BUILD=${BUILD:-build}
export BUILD
TEST_TIMEOUT=${TEST_TIMEOUT:-300}
logdir=$BUILD/test-logs
mkdir -p "$logdir"
pass=0 fail=0 skip=0 failed_names=""

run_one() { # name, command...
    name=$1; shift
    log=$logdir/$name.log
    start=$(date +%s)
    timeout -k 10 "$TEST_TIMEOUT" "$@" >"$log" 2>&1
    rc=$?
    secs=$(( $(date +%s) - start ))
    p=$(grep -c '^ok ' "$log")
    f=$(grep -c '^FAIL ' "$log")
    s=$(grep -c '^skip ' "$log")
    if [ "$rc" -ne 0 ] && [ "$f" -eq 0 ]; then
        f=1
        echo "FAIL $name: exited with status $rc (124 = timed out after ${TEST_TIMEOUT}s)" >>"$log"
    fi
    pass=$((pass + p)); fail=$((fail + f)); skip=$((skip + s))
    printf '%-40s %3d ok %3d failed %3d skipped  %4ds\n' "$name" "$p" "$f" "$s" "$secs"
    grep '^skip ' "$log" | sed 's/^/    /'
    if [ "$f" -ne 0 ]; then
        failed_names="$failed_names $name"
        sed 's/^/    | /' "$log" | tail -n 40
    fi
}

if [ "$what" = all ] || [ "$what" = unit ]; then
    for t in "$BUILD"/tests/test_*; do
        [ -x "$t" ] || continue
        run_one "$(basename "$t")" "$t"
    done
fi
if [ "$what" = all ] || [ "$what" = integration ]; then
    for t in tests/integration/*.sh; do
        [ -f "$t" ] || continue
        run_one "$(basename "$t" .sh)" sh "$t"
    done
fi
[ -n "$failed_names" ] && echo "failed:$failed_names"
if [ "$skip" -gt 0 ]; then
    echo "$pass passed, $fail failed, $skip skipped"
else
    echo "$pass passed, $fail failed"
fi
[ "$fail" -eq 0 ]
