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
# Integration tests that are offline and CPU-bound (no daemon, no socket, no
# timing: the calibration chain's solves, the fits, renders and file tools of
# the command-line tests) run beside the others at nice 19, so they use
# the CPU the daemon tests leave idle while they wait on their rigs (make test
# was at its 10-minute budget); nice 19 gives the timed tests the CPU whenever
# they want it. Reported after the others, with twice the time limit. Their
# files (calib_chain: ~400 MB) go to /dev/shm, not the disk whose free space
# daemon_faults measures; without 1 GB there they run in turn with the rest.
# TEST_BACKGROUND="" runs every test in turn.
BG_TESTS=${TEST_BACKGROUND-"calib_chain calib_cli fit_scansim render_cli scansim_cli pool_fit render_spool exr_tools"}
bg_tmp=""
if [ -n "$BG_TESTS" ] && [ -d /dev/shm ] && [ -w /dev/shm ] &&
    [ "$(df -m --output=avail /dev/shm 2>/dev/null | tail -n1 | tr -d ' ')" -ge 1024 ] 2>/dev/null; then
    bg_tmp=$(mktemp -d /dev/shm/vt-tests-XXXXXX) || bg_tmp=""
    [ -n "$bg_tmp" ] && trap 'rm -rf "$bg_tmp"' EXIT
fi
[ -n "$bg_tmp" ] || BG_TESTS=""
if [ "$what" = all ] || [ "$what" = integration ]; then
    bg_pid=""
    if [ -n "$BG_TESTS" ]; then
        (
            export TMPDIR="$bg_tmp"
            for b in $BG_TESTS; do
                [ -f "tests/integration/$b.sh" ] &&
                    TEST_TIMEOUT=$((2 * TEST_TIMEOUT)) run_exec "$b" nice -n 19 sh "tests/integration/$b.sh"
            done
        ) &
        bg_pid=$!
    fi
    for t in tests/integration/*.sh; do
        [ -f "$t" ] || continue
        case " $BG_TESTS " in *" $(basename "$t" .sh) "*) continue ;; esac
        run_exec "$(basename "$t" .sh)" sh "$t"
        report_one "$(basename "$t" .sh)"
    done
    if [ -n "$bg_pid" ]; then
        wait "$bg_pid"
        for b in $BG_TESTS; do
            [ -f "tests/integration/$b.sh" ] && report_one "$b"
        done
    fi
fi
[ -n "$bg_tmp" ] && rm -rf "$bg_tmp"
[ -n "$failed_names" ] && echo "failed:$failed_names"
if [ "$skip" -gt 0 ]; then
    echo "$pass passed, $fail failed, $skip skipped"
else
    echo "$pass passed, $fail failed"
fi
[ "$fail" -eq 0 ]
