#!/bin/sh
# The whole calibration against the simulator's true rig (issue 15's targets
# table), at the rig's camera resolution (640x480), sensor noise on: the full
# session of `scansim calib-set` (board: 3 tilts x 24 steps, 4 pin shots, 4
# rays a pixel side; Gray codes with inverses + 8 phase shifts on the back
# monitor and on the bottom monitor at 4 turntable angles; 17-exposure ramp
# stacks; 18 flat-field pairs; mirror ball at 4 places x 11 arc angles x 4
# lights), solved by `scanfit calibrate` from the seeded nominal rigs 2 and 3,
# each judged by `scansim calib-judge` (exits 1 naming every quantity out of
# target). The corner error against the true corners is bench_calib's, on the
# same set (--set). Run from the repo root:
#   nice -n 5 sh tests/bench/bench_calib_chain.sh [--seeds 2,3] [--set DIR]
# The set (~1 GB of 16-bit PNGs) is kept in $BUILD/bench/calib-set-full and
# reused (delete it to reshoot); transports are cached in .cache/transport-calib.
. tests/bench/lib.sh
set -u
BUILD=${BUILD:-build}
SEEDS=2,3
SET=$BUILD/bench/calib-set-full
while [ $# -gt 0 ]; do
    case $1 in
    --seeds) SEEDS=$2; shift 2 ;;
    --set) SET=$2; shift 2 ;;
    *) echo "usage: bench_calib_chain.sh [--seeds A,B] [--set DIR]"; exit 2 ;;
    esac
done
bench_snapshot bench_calib_chain "$BUILD/bin/scansim" "$BUILD/bin/scanfit" "$BUILD/bench/bench_calib"
now() { date +%s; }
mkdir -p .cache/transport-calib
if [ ! -s "$SET/set.json" ]; then
    t0=$(now)
    rm -rf "$SET"
    "$snap/scansim" calib-set --out "$SET" --cache .cache/transport-calib --quiet || exit 1
    echo "shot the full set in $(( $(now) - t0 )) s (wall; transports from the cache where present)"
fi
echo "## Calibration chain against the true rig (issue 15), set \`$SET\`: $(ls "$SET" | grep -c '\.png$') images"
echo
status=0
for seed in $(echo "$SEEDS" | tr , ' '); do
    w=$snap/seed$seed
    mkdir -p "$w"
    "$snap/scansim" nominal-rig --seed "$seed" --out "$w/nominal.json" || exit 1
    t0=$(now)
    if ! "$snap/scanfit" calibrate "$SET" --rig "$w/nominal.json" --out "$w/cal" --quiet >"$w/log" 2>&1; then
        echo "FAIL nominal seed $seed: $(tail -n 1 "$w/log")"; status=1; continue
    fi
    t=$(( $(now) - t0 ))
    echo "### nominal rig seed $seed: scanfit calibrate in $t s (wall; stages: $(jq -r '.stage_seconds | to_entries | map("\(.key) \(.value * 10 | round / 10) s") | join(", ")' "$w/cal/calibration-report.json"))"
    echo
    "$snap/scansim" calib-judge --rig "$w/cal/rig.json" >"$w/judge" 2>"$w/judge.err" || { status=1; echo "FAIL nominal seed $seed: $(cat "$w/judge.err")"; }
    grep '^|' "$w/judge"
    echo
done
echo "### corner error against the true corners (bench_calib on the same set)"
echo
"$snap/bench_calib" --set "$SET" --seeds "$SEEDS" 2>&1 | sed -n '/corner error against truth/,/views the solver uses/p'
exit $status
