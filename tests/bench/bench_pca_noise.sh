#!/bin/sh
# PCA against capture noise (issue 5): is a scene's rank signal or noise?
# The light images of a scene are captured four times, by scansim with seeds
# 1 to 4 (the same spp: independent Monte Carlo realisations of the same
# radiance; seed 1 is exactly bench_fit.sh's capture set), and bench_pca
# noise fits seed 1 (mask: its alpha silhouette) and measures:
#   noise sigma   RMS of (seed1 - seed2) / sqrt 2 over the stored blocks, as a
#                 percentage of the mean radiance (the bound is 1 %);
#   k, vs data    pca's default rule (every block within 1 % of the mean);
#   vs truth      the fit's RMS error against the noise-free radiance T, from
#                 E|R - seed2|^2 = |R - T|^2 + sigma^2 (seed 2 is independent
#                 of the fit), so no converged capture is needed;
#   k = 0         the same for the block means alone;
#   floor         pca with the noise floor (pca_opts.noise_var): the per-pixel
#                 noise variance from seeds 3 and 4 (independent of the fit
#                 and of seed 2), per block;
#   median SV     components kept by a noise estimate from one capture alone
#                 (Gavish-Donoho: omega(beta) x the median singular value), on
#                 the data and on the pure noise (white noise would give 0).
# Then per scene the error of fixed-k truncations against data and truth.
# Run from the repo root:
#   BUILD=build sh tests/bench/bench_pca_noise.sh [--quick] [--size WxH] [--plan FILE] [SCENE...]
# Defaults: 160x120, etc/plans/demo.json (44 light images), scenes frosted mug
# glass-sphere (--quick or BENCH_QUICK=1: frosted only); 640x480 takes
# etc/plans/paper.json (44). Sampling as
# bench_fit.sh: 16 x 640 x 480 / (W x H) rays per pixel (at least 16), frosted
# and mug 16 times that (at least 256, at most 4096). Capture sets are cached in
# $BENCH_PCA_NOISE_CACHE (default $BUILD/bench/pca-noise-cache), in folders
# named by size, plan file name, the plan's checksum and spp (a changed plan
# gets a new folder); ~1 min per frosted capture set on 2 cores (4 per scene).
. tests/bench/lib.sh
set -u
BUILD=${BUILD:-build}
B=$BUILD/bin
H=$BUILD/bench/bench_pca
CACHE=${BENCH_PCA_NOISE_CACHE:-$BUILD/bench/pca-noise-cache}
SIZE=160x120
PLAN=""
scenes=""
quick=${BENCH_QUICK:-0}
usage() { echo "usage: bench_pca_noise.sh [--quick] [--size WxH] [--plan FILE] [SCENE...]"; exit 2; }
while [ $# -gt 0 ]; do
    case $1 in
    --quick) quick=1 ;;
    --size|--plan)
        [ $# -ge 2 ] || usage
        case $1 in --size) SIZE=$2 ;; --plan) PLAN=$2 ;; esac
        shift ;;
    --size=*) SIZE=${1#--size=} ;;
    --plan=*) PLAN=${1#--plan=} ;;
    -*) usage ;;
    *) scenes="$scenes $1" ;;
    esac
    shift
done
SW=${SIZE%x*}; SH=${SIZE#*x}
case "$SW$SH" in *[!0-9]*|"") echo "bench_pca_noise: --size $SIZE: expected WxH"; exit 2 ;; esac
if [ -z "$PLAN" ]; then
    if [ "$SIZE" = 640x480 ]; then PLAN=etc/plans/paper.json; else PLAN=etc/plans/demo.json; fi
fi
[ -f "$PLAN" ] || { echo "bench_pca_noise: plan $PLAN not found"; exit 2; }
if [ -z "$scenes" ]; then
    if [ "$quick" = 1 ]; then scenes=frosted; else scenes="frosted mug glass-sphere"; fi
fi
bench_snapshot bench_pca_noise "$B/scansim" "$B/scanfit" "$H"
B=$snap
H=$snap/bench_pca
bench_sim_cache
SPP=$(awk -v w="$SW" -v h="$SH" 'BEGIN {s = int(16 * 640 * 480 / (w * h) + 0.5); print s < 16 ? 16 : s}')
spp_of() {
    if [ "$1" = frosted ] || [ "$1" = mug ]; then
        awk -v s="$SPP" 'BEGIN {f = 16 * s; if (f < 256) f = 256; if (f > 4096) f = 4096; print f}'
    else echo "$SPP"; fi
}
PSUM=$(cksum < "$PLAN" | cut -d' ' -f1)
PNAME=$(basename "$PLAN" .json)
capture() { # scene seed dir
    spp=$(spp_of "$1")
    opt=""
    [ "$SIZE" != 640x480 ] && opt="--size $SIZE"
    [ "$spp" != 16 ] && opt="$opt --spp $spp --spp-edge $spp"
    [ -f "$3/cs/captures.json" ] && return 0
    mkdir -p "$3"
    "$B/scansim" capture-set --scene "$1" --camera 0 --turntable-deg 0 $opt --seed "$2" \
        --plan "$PLAN" --out "$3/cs" --noiseless --cache "$CACHE/transport" >"$3/log" 2>&1 ||
        { echo "bench_pca_noise: capture-set $1 seed $2 failed (see $3/log)"; return 1; }
}

echo "PCA against capture noise: camera 0, $SIZE, $PNAME plan, bound 1 % of the mean radiance;"
echo "seed 1 fitted, seed 2 the independent realisation (RMS as % of the mean radiance of the stored blocks)"
echo
echo "| scene | spp | images | blocks | noise sigma | k (bound) | RMS vs data | RMS vs truth | k = 0 vs truth | floor k | floor: blocks over | floor vs data | floor vs truth | median-SV k data / pure noise |"
echo "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |"
details=""
for sc in $scenes; do
    d=$CACHE/$SIZE-$PNAME-$PSUM-s$(spp_of "$sc")/$sc
    capture "$sc" 1 "$d/seed1" && capture "$sc" 2 "$d/seed2" && capture "$sc" 3 "$d/seed3" &&
        capture "$sc" 4 "$d/seed4" || continue
    if [ ! -f "$d/seed1/fit/alpha.exr" ]; then
        mkdir -p "$d/seed1/fit"
        "$B/scanfit" alpha "$d/seed1/cs" --out "$d/seed1/fit" >/dev/null ||
            { echo "bench_pca_noise: alpha $sc failed"; continue; }
    fi
    PCA_SHOW=${PCA_SHOW:-2} "$H" noise "$d/seed1/cs" "$d/seed1/fit/alpha.exr" "$d/seed2/cs" \
        "$d/seed3/cs" "$d/seed4/cs" >"$d/noise.txt" ||
        { echo "bench_pca_noise: bench_pca noise $sc failed"; continue; }
    awk -v sc="$sc" -v spp="$(spp_of "$sc")" '$1 == "summary" {for (i = 2; i < NF; i += 2) v[$i] = $(i + 1)}
        END {printf "| %s | %s | %s | %s | %.3g %% | %.2f | %.3g %% | %.3g %% | %.3g %% | %.2f | %s of %s | %.3g %% | %.3g %% | %.2f / %.2f |\n",
             sc, spp, v["images"], v["blocks"], v["sigma_pct"], v["k"], v["data_pct"], v["truth_pct"],
             v["k0_truth_pct"], v["floor_k"], v["floor_over"], v["blocks"], v["floor_data_pct"],
             v["floor_truth_pct"], v["gd_k_data"], v["gd_k_noise"]}' "$d/noise.txt"
    details="$details $sc:$d/noise.txt"
done
for x in $details; do
    echo
    echo "${x%%:*}, $SIZE: fixed-k truncations of the seed-1 fit (the same k in every block):"
    echo
    sed -n '/^| k |/,/^bound rule/p' "${x#*:}" | grep -v '^bound rule'
done
echo
echo "floor: pca_opts.noise_var = the per-pixel variance of seeds 3 and 4 (per-block rule). Spectra and the signal's"
echo "cross spectrum (seed1 x seed2) of the blocks with the largest k: the noise.txt files under $CACHE."
