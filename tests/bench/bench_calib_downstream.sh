#!/bin/sh
# The demo's figures with the calibrated rig beside the same with the true rig
# (issue 15's downstream targets: alpha IoU within 0.002, envmatte composite
# PSNR within 0.5 dB, render PSNR within 0.5 dB). Two scans of the demo plan on
# the beer glass (tests/demo_scan.sh: scansim serve renders with the true rig
# in both), differing only in the rig scannerd is given: etc/rig-sim.json, or
# the calibrated rig.json (default: the last `make demo`'s). Per scan:
#   alpha IoU       fit/pP/cC/alpha.exr against `scansim truth`, at the viewpoints VIEWS;
#   composite PSNR  `scanfit composite` over the held-out backdrop (a CC0 probe,
#                   or the "bands" map) against `scansim render` of it, over the
#                   fitted silhouette, same viewpoints;
#   render PSNR     `scanrender orbit` (FRAMES frames, 128x128, "bands") against
#                   `scansim truth-render` over the object box.
# The two scans' captures differ only through the rig (the same simulator, the
# same seeds): the HDR merge's response and noise, the hull's cameras, the
# monitors and lights of the renderer.
# Caution (measured 2026-12-24, 96x72): through scannerd camera 0's alpha sits at
# IoU ~0.7 (false silhouette along the back/bottom monitor seam, which camera 0
# sees at a grazing angle, where the scan's capture and reference differ; scansim
# capture-set's fits of the same viewpoints reach 0.99), and there any change of
# the merge flips many pixels (p0 c0: +0.050 between the two rigs, cameras 2-4
# within +-0.001); and a loaded machine fails some viewpoints outright (camera
# timeouts: IoU ~0.13 in 8 of 72 views of one of two scans with the same rig).
# tests/bench/bench_calib_causes.sh separates the rig's own effect.
#   sh tests/bench/bench_calib_downstream.sh [--rig CAL.json] [--frames N] [--size WxH]
# Prints the table and writes it to $BUILD/bench/calib-downstream.md (the demo
# report includes it).
. tests/bench/lib.sh
set -u
BUILD=${BUILD:-build}
CAL=out/demo/calibration/rig.json
FRAMES=8
SIZE=96x72
VIEWS="0:0 0:4 3:0 6:4"   # position:camera
while [ $# -gt 0 ]; do
    case $1 in
    --rig) CAL=$2; shift 2 ;;
    --frames) FRAMES=$2; shift 2 ;;
    --size) SIZE=$2; shift 2 ;;
    *) echo "usage: bench_calib_downstream.sh [--rig CAL.json] [--frames N] [--size WxH]"; exit 2 ;;
    esac
done
[ -s "$CAL" ] || { echo "bench_calib_downstream: no calibrated rig $CAL (run make demo, or --rig)"; exit 1; }
bench_snapshot bench_calib_downstream "$BUILD/bin/scansim" "$BUILD/bin/scanfit" "$BUILD/bin/scanrender" "$BUILD/bench/bench_fit"
W=$snap
PLAN=etc/plans/demo.json
step=$(jq .turntable.step_deg "$PLAN")
"$snap/scansim" envmap bands "$W/bands.exr" >/dev/null || exit 1
bd=$W/bands.exr
[ -f .cache/probes/city.exr ] && bd=.cache/probes/city.exr
# the truth, shared by both scans
for v in $VIEWS; do
    p=${v%:*} c=${v#*:} tt=$((p * step))
    "$snap/scansim" truth --scene beer --camera "$c" --turntable-deg "$tt" --plan "$PLAN" --size "$SIZE" \
        --out "$W/truth-$p-$c" --cache "$W/cache" >/dev/null 2>&1 &&
        "$snap/scansim" render --scene beer --camera "$c" --turntable-deg "$tt" --pattern "image:$bd" \
            --size "$SIZE" --out "$W/truth-$p-$c/comp.exr" --cache "$W/cache" >/dev/null 2>&1 ||
        { echo "bench_calib_downstream: truth of p$p c$c failed"; exit 1; }
done
f=0
mkdir -p "$W/orbit-truth"
while [ $f -lt "$FRAMES" ]; do
    n=$(printf '%04d' $f)
    az=$(awk -v f=$f -v n="$FRAMES" 'BEGIN { printf "%.6g", -90 + 360 * f / n }')
    "$snap/scansim" truth-render --scene beer --envmap "$W/bands.exr" --orbit "$az,15,650" --size 128x128 --spp 16 \
        --out "$W/orbit-truth/truth-$n.exr" --alpha-out "$W/orbit-truth/alpha-$n.exr" >/dev/null 2>&1 ||
        { echo "bench_calib_downstream: truth-render $f failed"; exit 1; }
    f=$((f + 1))
done
for which in true calibrated; do
    rig=etc/rig-sim.json
    [ $which = calibrated ] && rig=$CAL
    t0=$(date +%s)
    VT_RIG=$rig VT_DEMO_OUT=$W/$which/scan VT_TEST_SIZE=$SIZE sh tests/demo_scan.sh >"$W/$which.log" 2>&1 ||
        { echo "bench_calib_downstream: the scan with $rig failed:"; tail -n 5 "$W/$which.log"; exit 1; }
    spool=$(ls -d "$W/$which/scan"/*-demo | tail -n 1)
    echo "$which $(( $(date +%s) - t0 ))" >>"$W/times"
    : >"$W/$which.views"
    for v in $VIEWS; do
        p=${v%:*} c=${v#*:}
        fd=$spool/fit/$(printf 'p%03d' "$p")/c$c
        iou=$("$snap/bench_fit" alpha "$fd/alpha.exr" "$W/truth-$p-$c/alpha.exr" | awk '$1 == "iou" {print $2}')
        "$snap/scanfit" composite "$fd" --backdrop "$bd" --out "$W/$which-comp-$p-$c.exr" >/dev/null 2>&1 ||
            { echo "bench_calib_downstream: composite $which p$p c$c failed"; exit 1; }
        ps=$("$snap/bench_fit" psnr "$W/$which-comp-$p-$c.exr" "$W/truth-$p-$c/comp.exr" "$fd/alpha.exr" | awk '{print $2}')
        echo "$v $iou $ps" >>"$W/$which.views"
    done
    [ -s "$spool/model/hull.bin" ] || "$snap/scanrender" hull "$spool" >/dev/null 2>&1 ||
        { echo "bench_calib_downstream: hull $which failed"; exit 1; }
    "$snap/scanrender" orbit "$spool" --envmap "$W/bands.exr" --frames "$FRAMES" --size 128x128 --exr \
        --out "$W/$which-orbit" >/dev/null 2>&1 || { echo "bench_calib_downstream: orbit $which failed"; exit 1; }
    : >"$W/$which.psnr"
    f=0
    while [ $f -lt "$FRAMES" ]; do
        n=$(printf '%04d' $f)
        "$snap/scansim" compare "$W/$which-orbit/frame-$n.exr" "$W/orbit-truth/truth-$n.exr" \
            --box "$W/orbit-truth/alpha-$n.exr" | sed -n 's/.*psnr_db \([^ ]*\).*/\1/p' >>"$W/$which.psnr"
        f=$((f + 1))
    done
done
mean() { awk -v k="$2" '{s += $k; n++} END {printf "%.4f", n ? s / n : 0}' "$1"; }
{
    echo "Demo plan, beer glass, $SIZE; scannerd given the true rig (etc/rig-sim.json) or the calibrated one (\`$CAL\`);"
    echo "alpha and composite at the viewpoints (position:camera) $VIEWS, backdrop $(basename "$bd" .exr); render: $FRAMES orbit frames, 128x128, bands."
    echo
    echo "| figure | true rig | calibrated rig | difference | target | within |"
    echo "|---|---:|---:|---:|---|---|"
    for k in 2:alpha\ IoU:0.002 3:envmatte\ composite\ PSNR\ dB:0.5; do
        col=${k%%:*} rest=${k#*:} name=${rest%:*} tgt=${rest##*:}
        a=$(mean "$W/true.views" "$col") b=$(mean "$W/calibrated.views" "$col")
        awk -v n="$name" -v a="$a" -v b="$b" -v t="$tgt" 'BEGIN { d = b - a; printf "| %s (mean) | %.4f | %.4f | %+.4f | within %s | %s |\n", n, a, b, d, t, (d <= t && d >= -t) ? "yes" : "**NO**" }'
    done
    a=$(awk '{s += $1; n++} END {printf "%.3f", s / n}' "$W/true.psnr") b=$(awk '{s += $1; n++} END {printf "%.3f", s / n}' "$W/calibrated.psnr")
    awk -v a="$a" -v b="$b" 'BEGIN { d = b - a; printf "| render PSNR dB (mean over the orbit) | %.3f | %.3f | %+.3f | within 0.5 | %s |\n", a, b, d, (d <= 0.5 && d >= -0.5) ? "yes" : "**NO**" }'
    echo
    echo "Scan wall times: $(tr '\n' ' ' <"$W/times")s. Per viewpoint (position:camera IoU PSNR): true $(tr '\n' ';' <"$W/true.views") calibrated $(tr '\n' ';' <"$W/calibrated.views")"
} >"$W/table.md"
cat "$W/table.md"
mkdir -p "$BUILD/bench"
cp "$W/table.md" "$BUILD/bench/calib-downstream.md"
