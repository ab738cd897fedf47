#!/bin/sh
# scansim's commands end to end: render (transport vs direct trace, sensor
# determinism), capture-set, truth, truth-render, compare, and clear errors on
# bad input. Prints one ok/FAIL line per check.
set -u
BUILD=${BUILD:-build}
sim=$BUILD/bin/scansim
tmp=$(mktemp -d "${TMPDIR:-/tmp}/vt-scansim-XXXXXX")
trap 'rm -rf "$tmp"' EXIT
fails=0
ok() { echo "ok scansim_cli/$1"; }
bad() { echo "FAIL scansim_cli/$1"; fails=$((fails + 1)); }
check() { name=$1; shift; if "$@" >"$tmp/last.log" 2>&1; then ok "$name"; else bad "$name"; sed 's/^/  | /' "$tmp/last.log"; fi; }
# expect_error NAME PATTERN CMD...: the command fails cleanly (exit 1 or 2) naming PATTERN
expect_error() {
    name=$1 pat=$2; shift 2
    "$@" >"$tmp/err.log" 2>&1; rc=$?
    if [ "$rc" -ge 1 ] && [ "$rc" -le 2 ] && grep -q -- "$pat" "$tmp/err.log"; then ok "$name"
    else bad "$name"; echo "  | exit $rc, wanted '$pat' in:"; sed 's/^/  | /' "$tmp/err.log"; fi
}
common="--size 48x36 --spp 4 --spp-edge 16 --cache $tmp/cache"

# a frame summed from transport.bin equals a direct trace of the same pattern
$sim render --scene glass-sphere --camera 0 $common --pattern sweep:dir=0.7071,0.7071:offset=600:sigma=30 \
    --out "$tmp/synth.exr" 2>/dev/null
$sim render --scene glass-sphere --camera 0 $common --pattern sweep:dir=0.7071,0.7071:offset=600:sigma=30 \
    --direct --out "$tmp/direct.exr" 2>/dev/null
$sim compare "$tmp/synth.exr" "$tmp/direct.exr" >"$tmp/cmp.txt" 2>&1
max=$(sed -n 's/.*max_abs \([^ ]*\).*/\1/p' "$tmp/cmp.txt")
check synth_equals_direct awk -v m="${max:-9}" 'BEGIN { exit !(m < 1e-5) }'

# the same capture twice is bit-identical, noise included; another exposure differs
for i in 1 2; do
    $sim render --scene beer --camera 1 $common --pattern white --exposure-ms 5 --noise --out "$tmp/n$i.exr" 2>/dev/null
done
$sim render --scene beer --camera 1 $common --pattern white --exposure-ms 6 --noise --out "$tmp/n3.exr" 2>/dev/null
check noise_seeded_by_identity cmp -s "$tmp/n1.exr" "$tmp/n2.exr"
check noise_differs_by_exposure sh -c "! cmp -s '$tmp/n1.exr' '$tmp/n3.exr'"

# a whole capture set for a demo-sized plan (the demo plan before issue 14), in the DESIGN §3 format
$sim capture-set --scene glass-sphere --camera 0 --turntable-deg 30 --plan tests/plans/demo4.json $common \
    --out "$tmp/cs" >"$tmp/cs.log" 2>&1
n_kinds=$(grep -c '"kind"' "$tmp/cs/captures.json" 2>/dev/null || echo 0)
n_exr=$(ls "$tmp/cs"/*.exr 2>/dev/null | wc -l)
check capture_set_entries test "$n_kinds" -eq 92   # 6 backdrops, black, white, 24+18+30 sweeps, 3x4 lights
check capture_set_files test "$n_exr" -eq 98       # plus 6 object-free references
check capture_set_exr_opens sh -c "exrheader '$tmp/cs/sweep-d-004.exr' | grep -q tiledimage"
# noise on: the merge's variance and flags beside the radiance, as in a spool (lib/capture_set.h)
check capture_set_variance sh -c "exrheader '$tmp/cs/sweep-d-004.exr' | grep -q 'variance.R, 32-bit floating-point' && exrheader '$tmp/cs/backdrop-0-ref.exr' | grep -q 'variance.B, 32-bit floating-point' && exrheader '$tmp/cs/sweep-d-004.exr' | grep -q 'flags, 16-bit'"
# --merge-rig: the true sensor, another rig's merge (scannerd given a calibrated rig);
# the true rig again changes nothing, another response changes the radiance
jq '{format, version, name: "alpha only", turntable, exposure, alpha: (.alpha | .backdrops |= .[0:2])}' \
    tests/plans/demo4.json >"$tmp/a2.json"
for r in same true gamma; do
    mr=""
    [ $r = true ] && mr="--merge-rig etc/rig-sim.json"
    [ $r = gamma ] && { jq '.cameras[0].response = {"kind": "gamma", "gamma": 2.0}' etc/rig-sim.json >"$tmp/g.json"; mr="--merge-rig $tmp/g.json"; }
    $sim capture-set --scene glass-sphere --camera 0 --turntable-deg 30 --plan "$tmp/a2.json" $common $mr \
        --out "$tmp/cs-$r" >/dev/null 2>&1
done
check merge_rig_true_same cmp -s "$tmp/cs-same/backdrop-1.exr" "$tmp/cs-true/backdrop-1.exr"
check merge_rig_other_differs sh -c "test -s '$tmp/cs-gamma/backdrop-1.exr' && ! cmp -s '$tmp/cs-same/backdrop-1.exr' '$tmp/cs-gamma/backdrop-1.exr'"
jq '.cameras[0].bits = 16' etc/rig-sim.json >"$tmp/b8.json"
expect_error merge_rig_mismatch "merge-rig" $sim capture-set --scene glass-sphere --camera 0 --plan "$tmp/a2.json" \
    $common --merge-rig "$tmp/b8.json" --out "$tmp/cs-b8"

$sim truth --scene glass-sphere --camera 0 --turntable-deg 30 $common --out "$tmp/truth" >/dev/null 2>&1
check truth_files test -s "$tmp/truth/alpha.exr" -a -s "$tmp/truth/transport.bin" -a -s "$tmp/truth/truth.json"
# the object's true alpha is the transport the captures were made from
$sim render --transport "$tmp/truth/transport.bin" --pattern black --out "$tmp/black.exr" >/dev/null 2>&1
check render_from_truth_transport test -s "$tmp/black.exr"

# the renderer's truth: the object alone in an environment map (a capture serves as a map)
$sim truth-render --scene mirror-ball --envmap "$tmp/synth.exr" --orbit 30,20,600 --size 32x32 --spp 4 \
    --out "$tmp/tr.exr" >/dev/null 2>&1
check truth_render test -s "$tmp/tr.exr"

# bad input: a clear error naming what and where, never a crash
printf '{"format": "vitrine-scene", "version": 1, "name": "x", "objects": [{"name": "s", "shape": {"type": "sphere", "center": [0,0,1], "radius": "big"}, "material": {"type": "mirror", "reflectance": [1, 1, 1]}}]}\n' >"$tmp/bad-scene.json"
expect_error bad_scene_field 'radius' $sim render --scene "$tmp/bad-scene.json" --pattern black --out "$tmp/x.exr"
printf '{"format": "vitrine-scene", \n' >"$tmp/trunc-scene.json"
expect_error truncated_scene_json 'trunc-scene.json:' $sim render --scene "$tmp/trunc-scene.json" --pattern black --out "$tmp/x.exr"
sed 's/"fy": 1100.0/"fy": 0/' etc/rig-sim.json >"$tmp/bad-rig.json"
expect_error bad_rig_field 'cameras\[0\].fy' $sim render --rig "$tmp/bad-rig.json" --scene beer --pattern black --out "$tmp/x.exr"
expect_error bad_pattern 'kind "zigzag"' $sim render --scene beer --pattern zigzag --out "$tmp/x.exr"
expect_error sweep_without_sigma 'sigma' $sim render --scene beer --pattern sweep:dir=1,0:offset=3 --out "$tmp/x.exr"
head -c 700 "$tmp/synth.exr" >"$tmp/trunc.exr"
expect_error truncated_exr_pattern 'trunc.exr' $sim render --scene beer $common --pattern "image:$tmp/trunc.exr" --out "$tmp/x.exr"
expect_error bad_camera '--camera 9' $sim render --scene beer --camera 9 --pattern black --out "$tmp/x.exr"
expect_error unknown_command 'unknown command' $sim frobnicate
head -c 1000 "$tmp/truth/transport.bin" >"$tmp/trunc.bin"
expect_error truncated_transport 'truncated' $sim render --transport "$tmp/trunc.bin" --pattern black --out "$tmp/x.exr"
# numeric options (issue 17): strict, finite, in range; a usage error naming the option
while IFS='|' read -r name pat args; do
    # shellcheck disable=SC2086
    expect_error "usage_$name" "$pat" $sim render --scene beer --pattern black --out "$tmp/x.exr" $args
done <<'EOF'
size_negative|--size -1x5:|--size -1x5
size_three|--size 40x30x2:|--size 40x30x2
tt_nan|--turntable-deg nan:|--turntable-deg nan
tt_inf|--turntable-deg inf:|--turntable-deg inf
camera_neg|--camera -1:|--camera -1
camera_text|--camera 0x1:|--camera 0x1
exposure_nan|--exposure-ms nan:|--exposure-ms nan
gain_neg|--gain -2:|--gain -2
arc_inf|--arc-deg -inf:|--arc-deg -inf
spp_huge|--spp 99999999999:|--spp 99999999999
seed_neg|--seed -1:|--seed -1
threads_frac|--threads 1.5:|--threads 1.5
orbit_nan|--orbit nan,0,600:|--orbit nan,0,600
fov_zero|--fov-deg 0:|--fov-deg 0
depth_big|--alpha-depth 99:|--alpha-depth 99
EOF
for a in "--time-scale nan" "--size 1x-1" "--arcs 0,nan" "--angle-quantum inf" "--seed 1e3"; do
    expect_error "usage_serve_${a%% *}" "${a}:" $sim serve --scene beer $a
done
expect_error usage_stops '--stops nan:' $sim tonemap "$tmp/black.exr" "$tmp/x.png" --stops nan
exit $((fails > 0))
