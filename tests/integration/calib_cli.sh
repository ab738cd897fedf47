#!/bin/sh
# The geometric calibration's commands end to end: scansim nominal-rig (seeded,
# deterministic), scansim calib-set (a small session: 8 steps, the steps facing
# the cameras, 1 ray a pixel), scanfit calibrate on it (rig.json that the rig
# loader reads, with uncertainties), the demo preset's ramp exposures (steps
# alternating 3:5 in log exposure), and clear errors on bad sets and presets.
# The accuracy is judged by test_calib_cameras, calib_chain.sh and bench_calib.
set -u
BUILD=${BUILD:-build}
sim=$BUILD/bin/scansim
fit=$BUILD/bin/scanfit
tmp=$(mktemp -d "${TMPDIR:-/tmp}/vt-calib-XXXXXX")
trap 'rm -rf "$tmp"' EXIT
fails=0
ok() { echo "ok calib_cli/$1"; }
bad() { echo "FAIL calib_cli/$1"; fails=$((fails + 1)); }
check() { name=$1; shift; if "$@" >"$tmp/last.log" 2>&1; then ok "$name"; else bad "$name"; sed 's/^/  | /' "$tmp/last.log"; fi; }
expect_error() {
    name=$1 pat=$2; shift 2
    "$@" >"$tmp/err.log" 2>&1; rc=$?
    if [ "$rc" -ge 1 ] && [ "$rc" -le 2 ] && grep -q -- "$pat" "$tmp/err.log"; then ok "$name"
    else bad "$name"; echo "  | exit $rc, wanted '$pat' in:"; sed 's/^/  | /' "$tmp/err.log"; fi
}

check nominal_rig $sim nominal-rig --seed 1 --out "$tmp/n1.json"
check nominal_is_checked_in cmp "$tmp/n1.json" etc/rig-nominal.json
$sim nominal-rig --seed 2 --out "$tmp/n2.json"
if cmp -s "$tmp/n1.json" "$tmp/n2.json"; then bad nominal_seeds_differ; else ok nominal_seeds_differ; fi
expect_error nominal_needs_out "out" $sim nominal-rig --seed 3

check calib_set $sim calib-set --out "$tmp/set" --sections board --steps 8 --max-step-deg 50 --ss 1 --pin-shots 2
n=$(ls "$tmp/set"/*.png 2>/dev/null | wc -l)
check calib_set_images test "$n" -eq 66
check calibrate $fit calibrate "$tmp/set" --rig etc/rig-nominal.json --out "$tmp/cal"
cp "$tmp/last.log" "$tmp/calibrate.log"
check calibrate_table grep -q "^VT-GV05 " "$tmp/calibrate.log"
# the calibrated rig loads (scansim renders with it) and carries its uncertainties
check calibrated_rig_loads $sim nominal-rig --rig "$tmp/cal/rig.json" --seed 1 --out "$tmp/again.json"
check uncertainties jq -e '.cameras[3].uncertainty.center_mm | length == 3' "$tmp/cal/rig.json"
check frame_note jq -e '.calibration.cameras.frame | test("bottom monitor")' "$tmp/cal/rig.json"

# the demo preset: 9 ramp exposures over 0.5..128 ms whose steps alternate
# (ratios 2^0.75 and 2^1.25: equal ratios leave the response a periodic null space)
check preset_demo $sim calib-set --out "$tmp/pre" --preset demo --sections response --cameras 0 --quiet
check ramp_steps_alternate jq -e '.response.shots[0].exposure_ms as $t | ($t | length) == 9 and $t[0] == 0.5 and
    $t[8] == 128 and ([range(0; 8) | ($t[. + 1] / $t[.] | log / (2 | log)) - (if . % 2 == 0 then 0.75 else 1.25 end) | fabs] | max) < 1e-9' \
    "$tmp/pre/set.json"
expect_error preset_unknown "preset bogus: unknown" $sim calib-set --out "$tmp/pre2" --preset bogus

# bad sets: named errors, never a crash
expect_error missing_set "set.json" $fit calibrate "$tmp/nowhere" --out "$tmp/x"
jq '.board.squares_y = 6' "$tmp/set/set.json" > "$tmp/even.json"
mkdir -p "$tmp/even" && cp "$tmp/set"/*.png "$tmp/even/" && cp "$tmp/even.json" "$tmp/even/set.json"
expect_error even_rows "odd" $fit calibrate "$tmp/even" --out "$tmp/x"
jq '.images[0].file = "../etc/passwd"' "$tmp/set/set.json" > "$tmp/even/set.json"
expect_error escaping_file "plain name" $fit calibrate "$tmp/even" --out "$tmp/x"
jq '.images[0].camera = 9' "$tmp/set/set.json" > "$tmp/even/set.json"
expect_error camera_out_of_range "images\[0\].camera" $fit calibrate "$tmp/even" --out "$tmp/x"
# a set without the pin's shots cannot fix the frame
jq '.images |= map(select(.tilt >= 0))' "$tmp/set/set.json" > "$tmp/even/set.json"
expect_error no_pin "not observable" $fit calibrate "$tmp/even" --out "$tmp/x"
exit $((fails > 0))
