#!/bin/sh
# exr_tools — EXR files written by lib/exrio open in the reference tools.
#
# build/tests/test_exrio --write-samples writes scanline and tiled files (half
# and float; NONE, ZIP, PIZ; 1, 3 and 4 channels) with their pixels as raw
# float32. Each must open in `exrheader` (package openexr) with the right size,
# compression and tiling, and OpenCV (Debian's /usr/bin/python3 with cv2, package
# python3-opencv) must read exactly the same pixel values. If the light probes
# are in .cache/probes (`make probes`), our decoding of a DWAB probe must equal
# OpenCV's too. One ok/FAIL/skip line per check; exits non-zero on a failure.
set -u
BUILD=${BUILD:-build}
bin=$BUILD/tests/test_exrio
PY=/usr/bin/python3
failed=0
ok() { echo "ok exr_tools/$1"; }
bad() { echo "FAIL exr_tools/$1: $2"; failed=1; }
skip() { echo "skip exr_tools/$1: $2"; }

dir=$(mktemp -d "${TMPDIR:-/tmp}/vt-exr-tools-XXXXXX") || exit 1
trap 'rm -rf "$dir"' EXIT INT TERM
if [ ! -x "$bin" ]; then
    bad samples "$bin is missing (run make)"
    exit 1
fi
if ! "$bin" --write-samples "$dir" >"$dir/write.log" 2>&1; then
    bad samples "$bin --write-samples failed: $(tail -n 1 "$dir/write.log")"
    exit 1
fi
ok samples

if ! command -v exrheader >/dev/null 2>&1; then
    bad exrheader "exrheader not installed (package openexr in etc/debian-packages)"
else
    while read -r name w h c chans; do
        hdr=$dir/$name.hdr
        if ! exrheader "$dir/$name.exr" >"$hdr" 2>&1; then
            bad "exrheader_$name" "exrheader failed: $(tail -n 1 "$hdr")"
            continue
        fi
        why=""
        grep -q "dataWindow (type box2i): (0 0) - ($((w - 1)) $((h - 1)))" "$hdr" ||
            why="dataWindow is not (0 0) - ($((w - 1)) $((h - 1)))"
        case $name in
            *_zip_*) comp="zip, multi-scanline blocks" ;;
            *_piz_*) comp="piz" ;;
            *_none_*) comp="none" ;;
        esac
        grep -q "compression (type compression): $comp" "$hdr" || why="$why; compression is not $comp"
        case $name in
            tiled_*) grep -q "tiles (type tiledesc)" "$hdr" || why="$why; no tile description" ;;
            *) grep -q "tiles (type tiledesc)" "$hdr" && why="$why; tiled but should be scanline" ;;
        esac
        case $name in
            *_half_*) ty="16-bit floating-point" ;;
            *) ty="32-bit floating-point" ;;
        esac
        n=$(grep -c "$ty" "$hdr")
        [ "$n" -eq "$c" ] || why="$why; $n of $c channels are $ty"
        if [ -z "$why" ]; then ok "exrheader_$name"; else bad "exrheader_$name" "${why#; }"; fi
    done <"$dir/manifest.txt"
fi

if ! "$PY" -c 'import cv2, numpy' >/dev/null 2>&1; then
    skip opencv "python3-opencv is not installed for $PY (etc/debian-packages; make deps)"
else
    probe=.cache/probes/city.exr
    if [ -f "$probe" ] && "$bin" --dump-rgb "$probe" "$dir/probe.f32" >"$dir/probe.size" 2>&1; then
        echo "probe_city $(cat "$dir/probe.size") R,G,B $probe" >>"$dir/manifest.txt"
        cp "$probe" "$dir/probe_city.exr"
        mv "$dir/probe.f32" "$dir/probe_city.f32"
    elif [ -f "$probe" ]; then
        bad opencv_probe_city "test_exrio --dump-rgb $probe failed: $(tail -n 1 "$dir/probe.size")"
    else
        skip opencv_probe_city "no $probe (run make probes)"
    fi
    OPENCV_IO_ENABLE_OPENEXR=1 "$PY" - "$dir" <<'PYEOF' || failed=1
import sys, numpy as np, cv2
d = sys.argv[1]
bad = 0
for line in open(d + "/manifest.txt"):
    f = line.split()
    name, w, h, c, chans = f[0], int(f[1]), int(f[2]), int(f[3]), f[4].split(",")
    img = cv2.imread("%s/%s.exr" % (d, name), cv2.IMREAD_UNCHANGED)
    ref = np.fromfile("%s/%s.f32" % (d, name), dtype="<f4").reshape(h, w, c)
    if img is None:
        print("FAIL exr_tools/opencv_%s: cv2.imread returned None" % name); bad = 1; continue
    # OpenCV orders colour channels B,G,R(,A); our samples are R,G,B(,A) or Y
    order = {"R": 2, "G": 1, "B": 0, "A": 3, "Y": 0}
    want = np.zeros((h, w, c), np.float32)
    for k, ch in enumerate(chans):
        want[:, :, order[ch]] = ref[:, :, k]
    got = img.reshape(h, w, -1) if img.ndim == 3 or c == 1 else None
    if got is None or got.shape != want.shape or got.dtype != np.float32:
        print("FAIL exr_tools/opencv_%s: OpenCV read shape %s %s, want %s float32"
              % (name, img.shape, img.dtype, want.shape)); bad = 1; continue
    diff = np.abs(got.astype(np.float64) - want)
    if np.array_equal(got, want):
        print("ok exr_tools/opencv_%s" % name)
    else:
        print("FAIL exr_tools/opencv_%s: %d of %d values differ, max |diff| %.3g"
              % (name, int((diff > 0).sum()), diff.size, diff.max())); bad = 1
sys.exit(bad)
PYEOF
fi
exit $failed
