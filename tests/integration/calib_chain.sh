#!/bin/sh
# The whole calibration end to end (issue 15), small enough for make test:
# a three-camera rig (cameras 0, 2 and 4 of etc/rig-sim.json: the CPU time
# scales with the cameras), one calibration set shot through that TRUE rig
# with sensor noise on (scansim calib-set: board on the wedge at 3 tilts x the
# 7 turntable steps 15 deg apart that face the cameras, 4 rays a pixel side;
# the bottom-monitor pin; Gray codes on both monitors; 9-exposure ramps;
# flat-field pairs; mirror ball at 4 places), calibrated from two seeded
# nominal rigs (seeds 2 and 3) by scanfit calibrate, each judged by scansim
# calib-judge against issue 15's targets themselves (it names every quantity
# out of target). The full-size session is tests/bench/bench_calib_chain.sh.
#
# Why this set: the camera rotation target (0.03 deg = 0.58 px at f = 1100 px)
# is in effect a principal-point target, and the two trade off (a shift of the
# principal point and a turn of the camera move the central rays alike), so it
# needs ~20 board views a camera (the solver's sigma of the rotation ~0.013 deg
# here, 0.02-0.03 deg at 9 views); at 1 or 2 rays a pixel side the rendered
# corners are 0.12-0.14 px RMS off the true ones (0.06 at 4: bench_calib), which
# pulls the distortion (0.3-0.4 px) and, through the cameras, the back monitor
# (1 mm, 0.14 % of pitch at 1 ray). Ramp
# exposures step alternately 3:5 in log exposure (calib_session.c: equal steps
# leave the response a periodic null space); 14 flat-field pairs (at 10 the
# photon-transfer slope is too coarse and the read noise ~4 % low).
set -u
BUILD=${BUILD:-build}
sim=$BUILD/bin/scansim
fit=$BUILD/bin/scanfit
tmp=$(mktemp -d "${TMPDIR:-/tmp}/vt-calchain-XXXXXX")
trap 'rm -rf "$tmp"' EXIT
fails=0
ok() { echo "ok calib_chain/$1"; }
bad() { echo "FAIL calib_chain/$1"; fails=$((fails + 1)); }
check() { name=$1; shift; if "$@" >"$tmp/last.log" 2>&1; then ok "$name"; else bad "$name"; sed 's/^/  | /' "$tmp/last.log"; fi; }

jq '.cameras |= [.[0], .[2], .[4]]' etc/rig-sim.json >"$tmp/true.json"
check calib_set $sim calib-set --rig "$tmp/true.json" --out "$tmp/set" --cache "$tmp/cache" --quiet \
    --steps 24 --max-step-deg 50 --ss 4 --pin-shots 2 --bottom-angles 1 --gray-steps 4 \
    --ramp-exposures 9 --flat-pairs 14 --ball-positions 4 --arcs 2
check set_sections jq -e '(.graycode.shots | length) == 6 and (.response.shots | length) == 3 and
    (.flat.shots | length) == 42 and (.ball.shots | length) == 96 and .version == 2' "$tmp/set/set.json"
# the two frames of a flat-field pair are separate exposures (their noise differs)
a=$(jq -r '.flat.shots[3].files[0]' "$tmp/set/set.json"); b=$(jq -r '.flat.shots[3].files[1]' "$tmp/set/set.json")
if cmp -s "$tmp/set/$a" "$tmp/set/$b"; then bad flat_pair_distinct; else ok flat_pair_distinct; fi

for seed in 2 3; do
    check nominal_$seed $sim nominal-rig --rig "$tmp/true.json" --seed $seed --out "$tmp/n$seed.json"
    check calibrate_$seed $fit calibrate "$tmp/set" --rig "$tmp/n$seed.json" --out "$tmp/cal$seed" --quiet
    check report_$seed jq -e '(.cameras | length) == 3 and (.monitors | length) == 2 and
        (.monitors[0].reprojection_rms_px > 0) and (.lights.rms_mrad > 0) and (.cameras[2].noise.K_dn_per_e > 0)' \
        "$tmp/cal$seed/calibration-report.json"
    check report_md_$seed grep -q "^## Monitors" "$tmp/cal$seed/calibration-report.md"
    check uncertainty_$seed jq -e '.monitors[1].uncertainty.pitch_mm > 0 and (.lights[0].uncertainty.position_mm | length) == 3
        and .cameras[0].noise.source == "emva1288"' "$tmp/cal$seed/rig.json"
    # every target of issue 15, as it is
    if $sim calib-judge --truth "$tmp/true.json" --rig "$tmp/cal$seed/rig.json" >"$tmp/judge$seed.md" 2>"$tmp/judge$seed.err"; then
        ok targets_$seed
        grep '^|' "$tmp/judge$seed.md" | sed 's/^/  | /'
        echo "  | scanfit calibrate stages (s): $(jq -c '.stage_seconds | map_values(. * 10 | round / 10)' "$tmp/cal$seed/calibration-report.json")"
    else
        bad "targets_$seed: $(cat "$tmp/judge$seed.err")"
        sed 's/^/  | /' "$tmp/judge$seed.md"
    fi
done

# degenerate sets: clear errors naming the part, or the documented prior
expect_error() {
    name=$1 pat=$2; shift 2
    "$@" >"$tmp/err.log" 2>&1; rc=$?
    if [ "$rc" -ge 1 ] && [ "$rc" -le 2 ] && grep -q -- "$pat" "$tmp/err.log"; then ok "$name"
    else bad "$name"; echo "  | exit $rc, wanted '$pat' in:"; sed 's/^/  | /' "$tmp/err.log"; fi
}
mkdir -p "$tmp/deg"
for f in "$tmp/set"/*.png; do ln -s "$f" "$tmp/deg/"; done
# the degenerate sets need working cameras, not accurate ones: the board at 3 of
# its turntable steps is enough, and detected in a third of the time
few='.images |= map(select(.tilt < 0 or .turntable_deg == 0 or .turntable_deg == 15 or .turntable_deg == 345))'

# the back monitor seen by one camera only: its pitch is unobservable
jq "$few"' | .graycode.shots |= map(select(.monitor == 1 or .camera == 0)) | del(.ball) | del(.flat)' \
    "$tmp/set/set.json" >"$tmp/deg/set.json"
expect_error monitor_one_camera "seen by camera VT-GV00 only" \
    $fit calibrate "$tmp/deg" --rig "$tmp/n2.json" --out "$tmp/deg-out" --quiet
check monitor_pitch_prior $fit calibrate "$tmp/deg" --rig "$tmp/n2.json" --out "$tmp/deg-out" --quiet --pitch-prior 1.0
check monitor_prior_reported jq -e '.monitors[0].pitch_fixed == 1 or .monitors[0].pitch_fixed == true' \
    "$tmp/deg-out/calibration-report.json"
# three mirror-ball places: the lights' distances are unobservable
jq "$few"' | .ball.positions_deg |= .[0:3] | .ball.shots |= map(select(.position < 3)) | del(.flat) | del(.graycode)' \
    "$tmp/set/set.json" >"$tmp/deg/set.json"
expect_error ball_three_places "mirror-ball places" \
    $fit calibrate "$tmp/deg" --rig "$tmp/n2.json" --out "$tmp/deg-out" --quiet
# a flat-field pair of one frame
jq "$few"' | .flat.shots[0].files |= .[0:1] | del(.ball) | del(.graycode)' "$tmp/set/set.json" >"$tmp/deg/set.json"
expect_error flat_pair_of_one "a pair is 2 frames" \
    $fit calibrate "$tmp/deg" --rig "$tmp/n2.json" --out "$tmp/deg-out" --quiet
exit $((fails > 0))
