#!/bin/sh
# Alpha stage against scansim truth (issue 5, paper §5.1): per scene and size,
# silhouette IoU (fitted S vs true coverage > 0.05) and RMS alpha error (over
# pixels where either is > 0), on noiseless radiance and on a noisy single
# exposure (the demo plan's alpha stage: hdr false, 8 ms, seed 1). Alpha-only
# plan with etc/plans/demo.json's alpha backdrops, camera 0, turntable 0.
# Run from the repo root:
#   BUILD=build sh tests/bench/bench_alpha.sh [--quick] [SCENE...]
# --quick (or BENCH_QUICK=1): 160x120 only. Capture sets are cached under
# $BENCH_ALPHA_CACHE (default $BUILD/bench/alpha-cache), in a folder named by
# a checksum of the alpha plan, the viewpoint and BENCH_ALPHA_SIMOPTS, so an
# edited plan never reuses stale captures; truth is shared per viewpoint.
# BENCH_ALPHA_SIMOPTS: extra scansim options for the capture sets (e.g.
# "--spp 64 --spp-edge 64"). BENCH_ALPHA_PLAN: the alpha section of another
# plan file. BENCH_ALPHA_CAMERA / BENCH_ALPHA_TT: another viewpoint (default
# camera 0 at 0 degrees) for held-out checks.
. tests/bench/lib.sh
set -u
BUILD=${BUILD:-build}
B=$BUILD/bin
cam=${BENCH_ALPHA_CAMERA:-0}
tt=${BENCH_ALPHA_TT:-0}
H=$BUILD/bench/bench_fit
CACHE=${BENCH_ALPHA_CACHE:-$BUILD/bench/alpha-cache}
sizes="160x120 640x480"
[ "${BENCH_QUICK:-0}" = 1 ] && sizes="160x120"
scenes=""
for a in "$@"; do
    case $a in
    --quick) sizes="160x120" ;;
    *) scenes="$scenes $a" ;;
    esac
done
[ -n "$scenes" ] || scenes="glass-sphere mirror-ball wine-glass beer mug frosted"
bench_snapshot bench_alpha "$B/scansim" "$B/scanfit" "$H"
B=$snap
H=$snap/bench_fit
bench_sim_cache
src=${BENCH_ALPHA_PLAN:-etc/plans/demo.json}
alpha_plan=$(jq -c --argjson cam "$cam" '{format, version, name: "alpha-bench",
    turntable: {positions: 1, start_deg: 0, step_deg: 90}, exposure,
    alpha: (.alpha | .cameras = [$cam]), keep: {raw_exposures: false},
    output: {tile_px: 64}}' "$src") || { echo "bench_alpha: cannot read the alpha section of $src"; exit 1; }
key=$(printf '%s\n%s %s %s\n' "$alpha_plan" "$cam" "$tt" "${BENCH_ALPHA_SIMOPTS:-}" | cksum | cut -d' ' -f1)
TRUTH=$CACHE/truth-c$cam-t$tt
CACHE=$CACHE/$key
mkdir -p "$CACHE" "$TRUTH"
plan=$CACHE/plan-alpha.json
echo "$alpha_plan" > "$plan"

echo "Alpha vs scansim truth: camera $cam at $tt deg, $(jq ".alpha.backdrops | length" "$plan") backdrops of $src, $(nproc) cores (cache $CACHE)"
echo
echo "| scene | size | capture | object px | filled | IoU | RMS alpha | s |"
echo "| --- | --- | --- | ---: | ---: | ---: | ---: | ---: |"
worst=1
for size in $sizes; do
    for sc in $scenes; do
        d=$CACHE/$size/$sc t=$TRUTH/$size/$sc
        common="--scene $sc --camera $cam --turntable-deg $tt --size $size --cache $TRUTH/transport"
        mkdir -p "$d" "$t"
        if [ ! -f "$t/truth/alpha.exr" ]; then
            "$B/scansim" truth $common --out "$t/truth" >"$t/log" 2>&1 &&
                rm -f "$t/truth/transport.bin" ||
                { echo "bench_alpha: truth $sc $size failed"; continue; }
        fi
        for cap in noiseless noisy; do
            cs=$d/cs-$cap
            if [ ! -f "$cs/captures.json" ]; then
                flag=""; [ $cap = noiseless ] && flag=--noiseless
                "$B/scansim" capture-set $common ${BENCH_ALPHA_SIMOPTS:-} --plan "$plan" --out "$cs" $flag \
                    >>"$d/log" 2>&1 || { echo "bench_alpha: capture-set $sc $size failed"; continue; }
            fi
            s0=$(date +%s.%N)
            line=$("$B/scanfit" alpha "$cs" --out "$d/fit-$cap") ||
                { echo "bench_alpha: scanfit alpha $sc $size failed"; continue; }
            s1=$(date +%s.%N)
            ev=$("$H" alpha "$d/fit-$cap/alpha.exr" "$t/truth/alpha.exr")
            iou=$(echo "$ev" | awk '$1 == "iou" {printf "%.4f", $2}')
            rms=$(echo "$ev" | awk '$1 == "rms" {printf "%.4f", $2}')
            echo "$line" | awk -v sc="$sc" -v sz="$size" -v cap="$cap" -v iou="$iou" -v rms="$rms" \
                -v t="$(echo "$s0 $s1" | awk '{printf "%.3f", $2 - $1}')" \
                '{n = $2; f = $5; gsub(/\(/, "", f)
                  printf "| %s | %s | %s | %s | %s | %s | %s | %s |\n", sc, sz, cap, n, f, iou, rms, t}'
            worst=$(awk -v a="$worst" -v b="$iou" 'BEGIN {print (b < a) ? b : a}')
        done
    done
done
echo
echo "worst IoU $worst (target >= 0.99)"
