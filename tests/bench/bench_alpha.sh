#!/bin/sh
# Alpha stage against scansim truth (issue 5, paper §5.1): per scene and size,
# silhouette IoU (fitted S vs true coverage > 0.05) and RMS alpha error (over
# pixels where either is > 0), on noiseless radiance and on a noisy single
# exposure (the demo plan's alpha stage: hdr false, 8 ms, seed 1). Alpha-only
# plan with etc/plans/demo.json's three sinusoid backdrops, camera 0,
# turntable 0. Run from the repo root:
#   BUILD=build sh tests/bench/bench_alpha.sh [--quick] [SCENE...]
# --quick (or BENCH_QUICK=1): 160x120 only. Capture sets and truth are cached
# in $BENCH_ALPHA_CACHE (default $BUILD/bench/alpha-cache); delete to regenerate.
# BENCH_ALPHA_SIMOPTS: extra scansim options for the capture sets (e.g.
# "--spp 64 --spp-edge 64"; use a cache of its own). BENCH_ALPHA_PLAN: a plan
# file instead of the demo plan's backdrops (a cache of its own, too).
# BENCH_ALPHA_CAMERA / BENCH_ALPHA_TT: another viewpoint (default camera 0 at
# 0 degrees; a cache of its own) for held-out checks.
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
for t in "$B/scansim" "$B/scanfit" "$H"; do
    [ -x "$t" ] || { echo "bench_alpha: $t missing (make first)"; exit 1; }
done
snap=$(mktemp -d "${TMPDIR:-/tmp}/vt-bench-alpha-XXXXXX")
trap 'rm -rf "$snap"' EXIT INT TERM
cp "$B/scansim" "$B/scanfit" "$H" "$snap/" || exit 1
B=$snap
H=$snap/bench_fit
mkdir -p "$CACHE"
plan=$CACHE/plan-alpha.json
cat >"$plan" <<'EOF'
{"format": "vitrine-scan-plan", "version": 1, "name": "alpha-bench",
 "turntable": {"positions": 1, "start_deg": 0, "step_deg": 90},
 "exposure": {"bracket_us": [2000, 8000, 32000, 128000], "single_us": 8000, "hdr": true, "gain_db": 0},
 "alpha": {"cameras": [0], "monitor": "all", "hdr": false, "backdrops": [
   {"wavelength_px": 37, "direction": [1, 0], "phase": 0, "colors": [[0, 0, 0], [1, 1, 1]]},
   {"wavelength_px": 61, "direction": [0.6, 0.8], "phase": 1.0472, "colors": [[0, 0, 0], [1, 1, 1]]},
   {"wavelength_px": 97, "direction": [0, 1], "phase": 2.0944, "colors": [[0, 0, 0], [1, 1, 1]]}]},
 "keep": {"raw_exposures": false}, "output": {"tile_px": 64}}
EOF
[ -n "${BENCH_ALPHA_PLAN:-}" ] && { cp "$BENCH_ALPHA_PLAN" "$plan" || exit 1; }
sed -i "s/\"cameras\": \[0\]/\"cameras\": [$cam]/" "$plan"

echo "Alpha vs scansim truth: camera $cam at $tt deg, backdrops of $(basename "${BENCH_ALPHA_PLAN:-the demo plan}"), $(nproc) cores"
echo
echo "| scene | size | capture | object px | filled | IoU | RMS alpha | s |"
echo "| --- | --- | --- | ---: | ---: | ---: | ---: | ---: |"
worst=1
for size in $sizes; do
    for sc in $scenes; do
        d=$CACHE/$size/$sc
        common="--scene $sc --camera $cam --turntable-deg $tt --size $size --cache $CACHE/transport"
        if [ ! -f "$d/truth/alpha.exr" ]; then
            mkdir -p "$d"
            "$B/scansim" truth $common --out "$d/truth" >"$d/log" 2>&1 &&
                rm -f "$d/truth/transport.bin" ||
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
            ev=$("$H" alpha "$d/fit-$cap/alpha.exr" "$d/truth/alpha.exr")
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
