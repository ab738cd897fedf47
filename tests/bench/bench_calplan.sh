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
full=1
[ "${1:-}" = --quick ] && full=0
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
