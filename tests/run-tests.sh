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

run_exec() { # name, command...: run one test into its log; its status and seconds beside it
    name=$1; shift
    start=$(date +%s)
    timeout -k 10 "$TEST_TIMEOUT" "$@" >"$logdir/$name.log" 2>&1
    echo "$? $(( $(date +%s) - start ))" >"$logdir/$name.rc"
}

report_one() { # name: count and print what run_exec left
    name=$1
    log=$logdir/$name.log
    read -r rc secs <"$logdir/$name.rc"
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

# Unit tests run in TEST_JOBS lanes (default 2: CI's cores). A lane that is
# free takes the next test nobody has taken (mkdir is the atomic claim), so one
# long test does not leave the other lane idle (fixed turns left lanes of 100 s
# and 55 s); they are reported in name order once all are done. Integration
# tests (daemons, timing) run one at a time.
if [ "$what" = all ] || [ "$what" = unit ]; then
    jobs=${TEST_JOBS:-2}
    units=""
    for t in "$BUILD"/tests/test_*; do
        [ -x "$t" ] && units="$units $t"
    done
    claims=$logdir/.claims
    rm -rf "$claims" && mkdir -p "$claims"
    lane=0
    while [ "$lane" -lt "$jobs" ]; do
        (
            for t in $units; do
                mkdir "$claims/$(basename "$t")" 2>/dev/null && run_exec "$(basename "$t")" "$t"
            done
        ) &
        lane=$((lane + 1))
    done
    wait
    rm -rf "$claims"
    for t in $units; do
        report_one "$(basename "$t")"
    done
fi
if [ "$what" = all ] || [ "$what" = integration ]; then
    for t in tests/integration/*.sh; do
        [ -f "$t" ] || continue
        run_exec "$(basename "$t" .sh)" sh "$t"
        report_one "$(basename "$t" .sh)"
    done
fi
[ -n "$failed_names" ] && echo "failed:$failed_names"
if [ "$skip" -gt 0 ]; then
    echo "$pass passed, $fail failed, $skip skipped"
else
    echo "$pass passed, $fail failed"
fi
[ "$fail" -eq 0 ]
