#!/bin/sh
# scanrender end to end on a small simulated spool (glass sphere, 2 turntable
# positions x 6 cameras at 64x48, one viewpoint left out): the hull, an image
# at a captured viewpoint and at an orbit, an orbit animation, and the clear
# errors (missing or corrupt hull.bin, camera inside the hull, camera looking
# away, a file that is not an environment map), and (issue 17) numeric options
# that are not finite or not in range refused as usage errors (exit 2) naming
# the option, before anything is loaded.
set -u
BUILD=${BUILD:-build}
R=$BUILD/bin/scanrender
tmp=$(mktemp -d "${TMPDIR:-/tmp}/vt-render-cli-XXXXXX")
trap 'rm -rf "$tmp"' EXIT
fail=0
ok() { echo "ok render_cli/$1"; }
bad() { echo "FAIL render_cli/$1"; fail=1; }
check() { # name, then a command that must succeed
    n=$1; shift
    if "$@" >"$tmp/out" 2>&1; then ok "$n"; else bad "$n"; sed 's/^/    | /' "$tmp/out"; fi
}
expect_fail() { # name, pattern the message must contain, command
    n=$1 pat=$2; shift 2
    if "$@" >"$tmp/out" 2>&1; then
        bad "$n"; echo "    | succeeded, expected an error matching: $pat"
    elif grep -q "$pat" "$tmp/out" && ! grep -qi "segmentation\|assert\|sanitizer" "$tmp/out"; then
        ok "$n"
    else
        bad "$n"; sed 's/^/    | /' "$tmp/out"
    fi
}

expect_usage() { # name, option the message must name, command
    n=$1 pat=$2; shift 2
    "$@" >"$tmp/out" 2>&1
    st=$?
    if [ $st -eq 2 ] && grep -qF -- "$pat" "$tmp/out"; then
        ok "$n"
    else
        bad "$n"; echo "    | exit $st, expected 2 and a message naming $pat"; sed 's/^/    | /' "$tmp/out"
    fi
}
nowhere=$tmp/no-spool
expect_usage orbit-nan "--orbit nan,0,600" "$R" image "$nowhere" --envmap x.exr --orbit nan,0,600 --out x.png
expect_usage orbit-inf "--orbit 0,inf,600" "$R" image "$nowhere" --envmap x.exr --orbit 0,inf,600 --out x.png
expect_usage orbit-dist0 "--orbit 0,0,0" "$R" image "$nowhere" --envmap x.exr --orbit 0,0,0 --out x.png
expect_usage orbit-short "--orbit 30,20" "$R" image "$nowhere" --envmap x.exr --orbit 30,20 --out x.png
expect_usage orbit-garbage "--orbit 30,20,600mm" "$R" image "$nowhere" --envmap x.exr --orbit 30,20,600mm --out x.png
expect_usage size-negative "--size -1x5" "$R" image "$nowhere" --size -1x5
expect_usage size-three "--size 40x30x2" "$R" image "$nowhere" --size 40x30x2
expect_usage fov-nan "--fov nan" "$R" image "$nowhere" --fov nan
expect_usage tt-inf "--turntable-deg inf" "$R" image "$nowhere" --turntable-deg inf
expect_usage elevation-nan "--elevation nan" "$R" orbit "$nowhere" --elevation nan
expect_usage distance-neg "--distance -5" "$R" orbit "$nowhere" --distance -5
expect_usage frames-neg "--frames -1" "$R" orbit "$nowhere" --frames -1
expect_usage resolution-big "--resolution 99999999999999999999" "$R" hull "$nowhere" --resolution 99999999999999999999
expect_usage threads-text "--threads two" "$R" hull "$nowhere" --threads two

probe=.cache/probes/park.exr
if [ ! -f "$probe" ]; then
    probe=$(ls .cache/probes/*.exr 2>/dev/null | head -n 1)
fi
if [ -z "$probe" ]; then
    echo "skip render_cli/all: no light probe in .cache/probes (make probes)"
    exit 0
fi
spool=$tmp/spool
check spool sh tests/integration/render_spool.sh --out "$spool" --positions 2 --step 180 --plan tests/plans/demo4.json \
    --size 64x48 --skip "1:3" --cache "$tmp/cache"
[ $fail = 0 ] || exit 1

expect_fail hull-missing "scanrender hull" "$R" image "$spool" --envmap "$probe" --orbit 0,10,650 \
    --size 32x32 --out "$tmp/x.png"
check hull "$R" hull "$spool" --resolution 64
[ -s "$spool/model/hull.bin" ] && ok hull-file || bad hull-file

echo '{"camera": 0, "turntable_deg": 0}' >"$tmp/pose.json"
check image-captured "$R" image "$spool" --envmap "$probe" --pose "$tmp/pose.json" --size 64x48 \
    --out "$tmp/cap.exr" --alpha-out "$tmp/cap-alpha.exr"
grep -q "object pixels" "$tmp/out" && ! grep -q " 0 object pixels" "$tmp/out" && ok image-sees-object ||
    bad image-sees-object
[ -s "$tmp/cap.exr" ] && [ -s "$tmp/cap-alpha.exr" ] && ok image-files || bad image-files
check image-orbit-png "$R" image "$spool" --envmap "$probe" --orbit 30,20,600 --size 96x64 \
    --terms envmatte --out "$tmp/orbit.png"
check image-exact "$R" image "$spool" --envmap "$probe" --orbit 30,20,600 --size 48x32 \
    --terms reflect --fill-tol 0 --out "$tmp/exact.png"
expect_fail fill-tol-range "fill-tol 2: expected a number in \[0, 1\]" "$R" image "$spool" --envmap "$probe" \
    --orbit 30,20,600 --fill-tol 2 --out "$tmp/x.png"
expect_fail bg-tol-range "bg-tol -1: expected a number in \[0, 1\]" "$R" image "$spool" --envmap "$probe" \
    --orbit 30,20,600 --bg-tol -1 --out "$tmp/x.png"
check orbit "$R" orbit "$spool" --envmap "$probe" --frames 2 --size 48x48 --out "$tmp/anim"
[ -s "$tmp/anim/frame-0000.png" ] && [ -s "$tmp/anim/frame-0001.png" ] && ok orbit-frames ||
    bad orbit-frames

# a camera inside the hull: a pose at the sphere's centre
cat >"$tmp/inside.json" <<EOF
{"turntable_deg": 0, "camera_model": {"width": 32, "height": 24, "fx": 40, "fy": 40, "cx": 16,
 "cy": 12, "distortion": [0, 0, 0, 0, 0], "center_mm": [0, 0, 45],
 "rotation": [1, 0, 0, 0, 0, -1, 0, 1, 0]}}
EOF
expect_fail camera-inside "inside the object's hull" "$R" image "$spool" --envmap "$probe" \
    --pose "$tmp/inside.json" --out "$tmp/in.png"
# looking away: camera 0's position, turned round
cat >"$tmp/away.json" <<EOF
{"turntable_deg": 0, "camera_model": {"width": 32, "height": 24, "fx": 40, "fy": 40, "cx": 16,
 "cy": 12, "distortion": [0, 0, 0, 0, 0], "center_mm": [0, -650, 70],
 "rotation": [-1, 0, 0, 0, 0, -1, 0, -1, 0]}}
EOF
check camera-away "$R" image "$spool" --envmap "$probe" --pose "$tmp/away.json" --out "$tmp/away.png"
grep -q "not in view" "$tmp/out" && grep -q " 0 object pixels" "$tmp/out" && ok camera-away-says-so ||
    bad camera-away-says-so

echo "not an exr" >"$tmp/bad.exr"
expect_fail envmap-not-exr "environment map" "$R" image "$spool" --envmap "$tmp/bad.exr" \
    --orbit 0,10,650 --size 32x32 --out "$tmp/x.png"
expect_fail usage "one of --pose or --orbit" "$R" image "$spool" --envmap "$probe" --out "$tmp/x.png"

# corrupt and truncated hull.bin
cp "$spool/model/hull.bin" "$tmp/hull.good"
printf '\377\377\377\377' | dd of="$spool/model/hull.bin" bs=1 seek=300 conv=notrunc 2>/dev/null
expect_fail hull-corrupt "CRC mismatch" "$R" image "$spool" --envmap "$probe" --orbit 0,10,650 \
    --size 32x32 --out "$tmp/x.png"
head -c 1000 "$tmp/hull.good" >"$spool/model/hull.bin"
expect_fail hull-truncated "truncated" "$R" image "$spool" --envmap "$probe" --orbit 0,10,650 \
    --size 32x32 --out "$tmp/x.png"
exit $fail
