#!/bin/sh
# PCA stage on a 1-megapixel view of 44 light images (issue 5, paper §5.4,
# §6.1): scansim capture set at 1184x888 (1.05 MP; camera 0, turntable 0, the
# paper plan's 4 lights x 11 arc rotations, noiseless radiance), every block
# stored (no mask) and then only the blocks of the object (alpha silhouette);
# per run the blocks over the bound (must be 0), mean k, compression ratio,
# seconds (median of RUNS) and the peak resident memory of scanfit; then
# bench_pca's check that relighting in coefficient space equals
# reconstruct-then-relight to 1e-6 relative. Run from the repo root:
#   BUILD=build sh tests/bench/bench_pca.sh [--quick] [SCENE...]   (default: mug glass-sphere)
# --quick (or BENCH_QUICK=1): 1 run, 640x480, one scene. The capture sets are
# cached in $BENCH_PCA_CACHE (default $BUILD/bench/pca-cache).
. tests/bench/lib.sh
set -u
BUILD=${BUILD:-build}
B=$BUILD/bin
H=$BUILD/bench/bench_pca
CACHE=${BENCH_PCA_CACHE:-$BUILD/bench/pca-cache}
RUNS=3
SIZE=1184x888
quick=${BENCH_QUICK:-0}
scenes=""
for a in "$@"; do
    case $a in
    --quick) quick=1 ;;
    *) scenes="$scenes $a" ;;
    esac
done
if [ "$quick" = 1 ]; then RUNS=1; SIZE=640x480; fi
[ -n "$scenes" ] || scenes="mug glass-sphere"
bench_snapshot bench_pca "$B/scansim" "$B/scanfit" "$H"
B=$snap
H=$snap/bench_pca
bench_sim_cache
mkdir -p "$CACHE"
plan=$CACHE/plan-pca.json
cat >"$plan" <<'EOF'
{"format": "vitrine-scan-plan", "version": 1, "name": "pca-bench",
 "turntable": {"positions": 1, "start_deg": 0, "step_deg": 90},
 "exposure": {"bracket_us": [2000, 8000, 32000, 128000], "single_us": 8000, "hdr": true, "gain_db": 0},
 "alpha": {"cameras": [0], "monitor": "all", "hdr": false, "backdrops": [
   {"wavelength_px": 37, "direction": [1, 0], "phase": 0, "colors": [[0, 0, 0], [1, 1, 1]]},
   {"wavelength_px": 61, "direction": [0.6, 0.8], "phase": 1.0472, "colors": [[0, 0, 0], [1, 1, 1]]},
   {"wavelength_px": 97, "direction": [0, 1], "phase": 2.0944, "colors": [[0, 0, 0], [1, 1, 1]]}]},
 "reflectance": {"cameras": [0], "hdr": true, "rotations": 11, "rotation_step_deg": 24,
                 "lights": [0, 1, 2, 3]},
 "keep": {"raw_exposures": false}, "output": {"tile_px": 64}}
EOF

echo "PCA: $SIZE, 44 light images, noiseless, bound 1 % of the mean radiance, $RUNS run(s), $(nproc) cores, load $(cut -d' ' -f1 /proc/loadavg)"
echo
echo "| scene | mask | blocks | over bound | mean k | RMS / bound | compression | scanfit s (median) | CPU s | peak RSS MiB | band rows / MiB (whole images MiB) | bands read | redone | relight rel. diff |"
echo "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"
for sc in $scenes; do
    cs=$CACHE/$SIZE/$sc/cs
    if [ ! -f "$cs/captures.json" ]; then
        mkdir -p "$CACHE/$SIZE/$sc"
        "$B/scansim" capture-set --scene "$sc" --camera 0 --turntable-deg 0 --size "$SIZE" \
            --plan "$plan" --out "$cs" --noiseless --cache "$CACHE/transport" \
            >"$CACHE/$SIZE/$sc/log" 2>&1 || { echo "bench_pca: capture-set $sc failed"; continue; }
    fi
    for mask in silhouette none; do
        fit=$CACHE/$SIZE/$sc/fit-$mask
        rm -rf "$fit"; mkdir -p "$fit"
        aexr=""
        if [ $mask = silhouette ]; then
            "$B/scanfit" alpha "$cs" --out "$fit" >/dev/null || { echo "bench_pca: alpha failed"; continue; }
            aexr=$fit/alpha.exr
        fi
        for i in $(seq $RUNS); do
            /usr/bin/time -f "%e %M %U %S" -o "$fit/time.$i" "$B/scanfit" pca "$cs" --out "$fit" >"$fit/line" ||
                { echo "bench_pca: scanfit pca $sc failed"; continue 2; }
        done
        t=$(cat "$fit"/time.* | awk '{print $1}' | median)
        rss=$(cat "$fit"/time.* | awk '{if ($2 > m) m = $2} END {printf "%.0f", m / 1024}')
        cpu=$(cat "$fit"/time.* | awk '{print $3 + $4}' | median)
        "$H" fit "$cs" $aexr >"$fit/detail" || { echo "bench_pca: bench_pca fit failed"; continue; }
        awk -v sc="$sc" -v m="$mask" -v t="$t" -v cpu="$cpu" -v rss="$rss" '{v[$1] = $2}
            END {printf "| %s | %s | %s | %s | %.2f | %.3g / %.3g | %.1fx | %s | %s | %s | %s / %s (%s) | %s | %s | %s |\n",
                 sc, m, v["blocks"], v["over"], v["mean_k"], v["rms"], v["bound"], v["compression"], t, cpu, rss,
                 v["band_rows"], v["band_mib"], v["whole_images_mib"], v["band_reads"], v["redone"], v["relight"]}' "$fit/detail"
    done
done
echo
echo "scanfit s: wall time of \`scanfit pca\` (read + fit + write), median; CPU s: its user + system"
echo "seconds (median; on an otherwise idle 2-core machine the wall time is about CPU s / 2); peak RSS of that process."
