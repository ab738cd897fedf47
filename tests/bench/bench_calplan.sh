#!/bin/sh
# The calibration plan through scannerd at its bigger size (issue 15):
# tests/integration/daemon_calplan.sh with all six cameras (make test runs
# three), the same checks (operator pauses and prompts, kill -9 mid-plan and
# resume, byte-identical set and solved rig, a scan on the calibrated rig),
# and its wall time. Then the machine time of the demo's calibration plan at
# real time per step kind (tests/bench/calplan_time.sh), as it runs (board,
# mirror ball, pin, Gray codes, ramps, flats, references) and with --full (which
# models only sections a plan lacks: the demo's has them all).
#   sh tests/bench/bench_calplan.sh [--quick]   (--quick: the make test size)
# --demo: etc/plans/demo-calibration.json's calibration section as it is through
# scannerd at 640x480 (VT_CALPLAN_SIZE), all six cameras, run once to the end, and
# scansim calib-judge's whole table for the daemon's solved rig against the true rig
# (every quantity against issue 15's target; exit 1 if one is out). Long: about
# 3000 frames at 640x480 (transports kept in $BUILD/bench/calplan-cache, VT_CACHE);
# run it at nice -n 5. VT_KEEP=1 keeps the work folder (its set/ and solved/, and
# daemon.log with Aravis's stream warnings: VT_DAEMON_ENV, ARV_DEBUG=stream-thread:1 by
# default, names every frame Aravis gave up). Measured 2026-12-24: 1117 s at load ~17,
# 186 s at load ~5, every target met, the same solved rig.
#   nice -n 5 sh tests/bench/bench_calplan.sh --demo
full=1
[ "${1:-}" = --quick ] && full=0
if [ "${1:-}" = --demo ]; then
    BUILD=${BUILD:-build}
    mkdir -p "$BUILD/bench/calplan-cache"
    log=${TMPDIR:-/tmp}/bench_calplan_demo.$$.log
    t0=$(date +%s)
    VT_DAEMON_ENV=${VT_DAEMON_ENV:-ARV_DEBUG=stream-thread:1} VT_CALPLAN_PLAN=demo VT_CALPLAN_ONCE=1 VT_CALPLAN_WAIT=${VT_CALPLAN_WAIT:-21600} \
        VT_CALPLAN_FRAME_MS=${VT_CALPLAN_FRAME_MS:-60000} VT_CACHE=${VT_CACHE:-$PWD/$BUILD/bench/calplan-cache} \
        sh tests/integration/daemon_calplan.sh > "$log" 2>&1
    rc=$?
    t1=$(date +%s)
    grep -E '^(FAIL|    )' "$log"
    echo
    echo "| calibration plan through scannerd | size | cameras | checks ok | failed | wall s |"
    echo "| --- | --- | ---: | ---: | ---: | ---: |"
    echo "| demo-calibration.json's calibration section | ${VT_CALPLAN_SIZE:-640x480} | 6 | $(grep -c '^ok' "$log") | $(grep -c '^FAIL' "$log") | $((t1 - t0)) |"
    rm -f "$log"
    exit $rc
fi
t0=$(date +%s)
VT_CALPLAN_FULL=$full sh tests/integration/daemon_calplan.sh > "${TMPDIR:-/tmp}/bench_calplan.$$.log" 2>&1
rc=$?
t1=$(date +%s)
n_ok=$(grep -c '^ok' "${TMPDIR:-/tmp}/bench_calplan.$$.log")
n_fail=$(grep -c '^FAIL' "${TMPDIR:-/tmp}/bench_calplan.$$.log")
grep '^FAIL' "${TMPDIR:-/tmp}/bench_calplan.$$.log"
rm -f "${TMPDIR:-/tmp}/bench_calplan.$$.log"
echo "| calibration plan through scannerd | cameras | checks ok | failed | wall s |"
echo "| --- | ---: | ---: | ---: | ---: |"
echo "| daemon_calplan$([ $full = 1 ] && echo ' (VT_CALPLAN_FULL=1)') | $([ $full = 1 ] && echo 6 || echo 3) | $n_ok | $n_fail | $((t1 - t0)) |"
echo
sh tests/bench/calplan_time.sh || rc=1
echo
sh tests/bench/calplan_time.sh --full || rc=1
exit $rc
