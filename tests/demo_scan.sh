#!/bin/sh
# The scan part of `make demo` (issue 4): scansim serve and scannerd in the
# private network namespace of DESIGN §8 (no real root, no hardware, the
# host network untouched), the demo plan on the beer glass with `scanctl
# watch` showing progress, both stopped, the spool left under out/demo/.
#   sh tests/demo_scan.sh            (BUILD=build; VT_TEST_SIZE=160x120 by default)
T_NAME=demo_scan
VT_TEST_SIZE=${VT_TEST_SIZE:-160x120}
VT_TEST_TIME_SCALE=${VT_TEST_TIME_SCALE:-0.05}
. tests/integration/daemon_lib.inc
vt_enter_netns "$@"
OUT=${VT_DEMO_OUT:-$PWD/out/demo}
vt_setup
rm -rf "$OUT"; mkdir -p "$OUT"
echo "demo: calibration: the alpha references on the empty rig (scansim serve --scene none) ..."
vt_calibrate etc/plans/demo.json etc/plans/demo.json "$OUT"
echo "demo: references in $OUT/references/demo"
echo "demo: scansim serve (beer, $SIZE, time scale $SCALE) ..."
vt_sim_start etc/plans/demo.json
vt_conf "spool_dir = $OUT"
vt_daemon_start
ctl start demo || exit 1
"$BIN/scanctl" --socket "$W/ctl.sock" watch
rc=$?
# the fits of the last viewpoints finish after its captures: wait for the pool
i=0
while [ $i -lt 900 ]; do
    left=$(ctl status --json | jq '.jobs.queued + .jobs.running' 2>/dev/null)
    [ "${left:-1}" = 0 ] && break
    sleep 1
    i=$((i + 1))
done
echo "demo: fits: $(ctl status --json | jq -r '.jobs | "\(.done) done, \(.failed) failed"')"
ctl rig
vt_daemon_stop
vt_sim_stop
echo "demo: spool in $OUT ($(find "$OUT" -path '*/captures/*' -name '*.exr' ! -name '*-ref.exr' | wc -l) captures, $(find "$OUT/references" -name '*-ref.exr' | wc -l) references)"
failures=$rc
exit $rc
