#!/bin/sh
# What the variance costs each fitting stage (issue 16), A/B interleaved run
# by run so that a shared machine's load falls on both alike: CPU seconds
# (user + sys, bench_fit cpu) per viewpoint, median of N pairs, of
#   A: the noisy captures with their variance (as the spool writes them),
#      fitted by the default stages (which use it);
#   B: the same captures as the spool wrote them before the variance (R, G,
#      B, flags, ZIP; bench_fit strip), fitted with --no-variance.
# Reads the capture sets bench_fit.sh --noisy leaves in its cache (run it
# first with the same options):
#   sh tests/bench/bench_stage_ab.sh CACHE_DIR N SCENE...
#   e.g. CACHE_DIR = build/bench/fit-cache/sim4/160x120-demo-s16
set -u
BUILD=${BUILD:-build}
[ $# -ge 3 ] || { echo "usage: bench_stage_ab.sh CACHE_DIR N SCENE..."; exit 2; }
C=$1 N=$2; shift 2
F=$BUILD/bin/scanfit H=$BUILD/bench/bench_fit
out=$(mktemp -d "${TMPDIR:-/tmp}/vt-bench_stage_ab-XXXXXX")
trap 'rm -rf "$out"' EXIT
trap 'exit 1' INT TERM
med() { sort -n | awk '{a[NR] = $1} END {print (NR % 2) ? a[(NR + 1) / 2] : (a[NR / 2] + a[NR / 2 + 1]) / 2}'; }
echo "CPU s per viewpoint, median of $N interleaved pairs, $(nproc) cores, load $(cut -d' ' -f1 /proc/loadavg)"
echo
echo "| scene | alpha A | alpha B | A / B | envmatte A | envmatte B | A / B | pca A | pca B | A / B |"
echo "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"
for sc in "$@"; do
    d=$C/$sc
    [ -f "$d/cs-noisy2/captures.json" ] && [ -f "$d/cs-novar/captures.json" ] && [ -f "$d/n-clean/alpha.exr" ] ||
        { echo "| $sc | no capture sets in $d (run bench_fit.sh --noisy first) |"; continue; }
    mkdir -p "$out/A" "$out/B"
    "$F" alpha "$d/cs-noisy2" --out "$out/A" >/dev/null && "$F" alpha "$d/cs-novar" --out "$out/B" --no-variance >/dev/null || exit 1
    row="| $sc |"
    for st in alpha envmatte pca; do
        ex=""; [ $st = pca ] && ex="--mask $d/n-clean/alpha.exr"
        for i in $(seq "$N"); do
            echo "A $("$H" cpu "$F" $st "$d/cs-noisy2" --out "$out/A" $ex | cut -d' ' -f2)"
            echo "B $("$H" cpu "$F" $st "$d/cs-novar" --out "$out/B" --no-variance $ex | cut -d' ' -f2)"
        done > "$out/t"
        a=$(awk '$1 == "A" {print $2}' "$out/t" | med) b=$(awk '$1 == "B" {print $2}' "$out/t" | med)
        row="$row $(awk -v a="$a" -v b="$b" 'BEGIN {printf "%.3f | %.3f | %.2f %s |", a, b, a / b, (a / b <= 1.10) ? "ok" : "MISS"}')"
    done
    echo "$row"
done
