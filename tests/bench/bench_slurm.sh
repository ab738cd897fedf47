#!/bin/sh
# bench_slurm — fitting on a Slurm cluster against the local worker pool (issue 18).
#
#   sh tests/bench/bench_slurm.sh [--quick]
#
# Table 1, the demo spool (the demo plan: 4 positions x 6 cameras, beer, 64x48,
# laid out by tests/integration/render_spool.sh --captures-only; 60 fitting jobs
# + the hull): wall time from the first job to the hull, jobs per minute, for
# the local pool (scanpool, 1 and 2 workers, then scanrender hull) and for
# etc/slurm/fit.sbatch on a real one-node cluster (tests/integration/slurm_lib.inc)
# with 1 and 2 slurmd CPUs; Slurm's overhead per job as
# (wall_slurm - wall_local) x CPUs / jobs, same concurrency, same run, and as the
# wall time of an array of 20 empty tasks x CPUs / 20 (the scheduler alone).
# Medians of 3 runs (--quick: 1).
#
# Table 2, a paper-density scan (etc/plans/paper.json: 72 positions, 6 cameras,
# 300 sweeps on the back monitor for cameras 0, 4, 5 and 300 more on the bottom
# one for 4 and 5, 44 light images) at 640x480: per-job times measured with one
# thread on capture sets of camera 0 (back sweeps), 1 (none) and 4 (back and
# bottom) at two sizes, extrapolated to 640x480 as a fixed cost plus a cost per
# pixel, both solved from the two sizes (printed: s and us/pixel; a power law
# fitted to small sizes, where the fixed cost dominates, would underestimate);
# cameras 2, 3 are timed as 1, and 5 as 4. Fitting work in CPU-hours, and the cores at which fitting keeps pace with
# capture: CPU-seconds per position (+ the measured Slurm overhead per job) over
# the capture time of one position, the paper's 47.8 h / 72 (the simulated rig's
# waits are time-scaled, so the real rig's pace is the paper's anchor).
# Needs root and slurm-wlm + munge, as the Slurm tests (skips otherwise).
set -u
BUILD=${BUILD:-build}
quick=0
[ "${1:-}" = --quick ] && quick=1
T_NAME=bench_slurm
. tests/bench/lib.sh
. tests/integration/slurm_lib.inc
sl_need
bench_snapshot bench_slurm "$BUILD/bin/scansim" "$BUILD/bin/scanfit" "$BUILD/bin/scanpool" "$BUILD/bin/scanrender"
trap 'sl_stop; rm -rf "$snap"' EXIT
runs=3 sizes="80x60 160x120"
[ $quick = 1 ] && runs=1 sizes="40x30 80x60"
CACHE=${VT_CACHE:-$snap/cache}
now() { date +%s.%N; }

# ---- table 1: the demo spool ----
demo=$snap/demo
BUILD=$BUILD sh tests/integration/render_spool.sh --out "$demo" --scene beer --size 64x48 --positions 4 \
    --step 90 --captures-only --cache "$CACHE" > "$snap/spool.log" 2>&1 ||
    { echo "bench_slurm: the demo spool: $(tail -n 2 "$snap/spool.log")"; exit 1; }
njobs=$("$snap/scanfit" jobs "$demo" | grep -vc '^hull$')

local_run() { # WORKERS -> wall seconds
    rm -rf "$snap/run" && cp -a "$demo" "$snap/run"
    args=""
    for v in "$snap"/run/captures/p*/c*; do args="$args $v --out $snap/run/fit/${v#$snap/run/captures/}"; done
    t0=$(now)
    "$snap/scanpool" --workers "$1" --threads 1 $args > /dev/null 2>&1
    "$snap/scanrender" hull "$snap/run" --threads 1 > /dev/null 2>&1
    t1=$(now)
    echo "$t1 - $t0" | bc
}

slurm_run() { # -> wall seconds (submission to the complete job's end)
    rm -rf "$snap/run" && cp -a "$demo" "$snap/run"
    t0=$(now)
    out=$(sh etc/slurm/fit.sbatch "$snap/run" --max-running 1000 --bin "$snap" --time 10:00) || return 1
    sl_wait_jobs 1800 "${out##*complete=}" || return 1
    t1=$(now)
    echo "$t1 - $t0" | bc
}

empty_array() { # CPUS -> seconds per task slot
    t0=$(now)
    id=$(sbatch --parsable --array=0-19 --output=/dev/null --wrap=true) || return 1
    sl_wait_jobs 600 "${id%%;*}"
    t1=$(now)
    echo "($t1 - $t0) * $1 / 20" | bc -l
}

for w in 1 2; do
    for r in $(seq $runs); do local_run $w; done | median > "$snap/local$w"
done
for c in 1 2; do
    sl_start "$snap/cluster$c" "$c" || { echo "bench_slurm: the cluster did not start"; exit 1; }
    for r in $(seq $runs); do slurm_run; done | median > "$snap/slurm$c"
    for r in $(seq $runs); do empty_array "$c"; done | median > "$snap/empty$c"
    sl_stop
done
echo "demo spool: $njobs fitting jobs + the hull (4 positions x 6 cameras, beer, 64x48), median of $runs"
printf '%-24s %6s %10s %10s %16s\n' backend slots "wall s" "jobs/min" "overhead s/job"
for c in 1 2; do
    lw=$(cat "$snap/local$c") sw=$(cat "$snap/slurm$c")
    printf '%-24s %6d %10.2f %10.1f %16s\n' "local pool" "$c" "$lw" "$(echo "($njobs + 1) * 60 / $lw" | bc -l)" "-"
    printf '%-24s %6d %10.2f %10.1f %16.3f\n' "slurm (fit.sbatch)" "$c" "$sw" \
        "$(echo "($njobs + 1) * 60 / $sw" | bc -l)" "$(echo "($sw - $lw) * $c / ($njobs + 1)" | bc -l)"
    printf '%-24s %6d %10s %10s %16.3f\n' "slurm, empty tasks" "$c" "-" "-" "$(cat "$snap/empty$c")"
done
sl_overhead=$(cat "$snap/empty1")

# ---- table 2: paper density ----
echo
echo "paper density (etc/plans/paper.json), per-job times with 1 thread, median of $runs"
printf '%-10s %-9s' stage camera
for s in $sizes; do printf ' %10s' "$s s"; done
printf ' %8s %10s %12s\n' "fixed s" "us/pixel" "640x480 s"
: > "$snap/per_job"
for cam in 0 1 4; do
    for s in $sizes; do
        cs=$snap/paper-c$cam-$s
        "$snap/scansim" capture-set --scene beer --plan etc/plans/paper.json --camera $cam --turntable-deg 0 \
            --size "$s" --out "$cs" --cache "$CACHE" > "$snap/cs.log" 2>&1 ||
            { echo "bench_slurm: capture set c$cam $s: $(tail -n 1 "$snap/cs.log")"; exit 1; }
        for st in alpha envmatte pca; do
            [ $st = envmatte ] && [ $cam = 1 ] && continue
            for r in $(seq $runs); do
                rm -rf "$snap/fit" && mkdir -p "$snap/fit"
                [ $st != alpha ] && "$snap/scanfit" alpha "$cs" --out "$snap/fit" > /dev/null 2>&1
                t0=$(now)
                "$snap/scanfit" $st "$cs" --out "$snap/fit" --threads 1 > /dev/null 2>&1 ||
                    { echo "bench_slurm: scanfit $st c$cam $s failed"; exit 1; }
                t1=$(now)
                echo "$t1 - $t0" | bc
            done | median > "$snap/t-$st-$cam-$s"
        done
        rm -rf "$cs"
    done
    for st in alpha envmatte pca; do
        [ $st = envmatte ] && [ $cam = 1 ] && continue
        s1=${sizes% *} s2=${sizes#* }
        p1=$(echo "${s1%x*} * ${s1#*x}" | bc) p2=$(echo "${s2%x*} * ${s2#*x}" | bc)
        t1=$(cat "$snap/t-$st-$cam-$s1") t2=$(cat "$snap/t-$st-$cam-$s2")
        b=$(echo "($t2 - $t1) / ($p2 - $p1)" | bc -l)
        a=$(echo "$t1 - $b * $p1" | bc -l)
        t640=$(echo "$a + $b * 640 * 480" | bc -l)
        awk -v t="$t640" -v t2="$t2" 'BEGIN { exit !(t < t2) }' && t640=$t2 # never below the larger size's
        printf '%-10s %-9s %10.3f %10.3f %8.3f %10.2f %12.1f\n' $st "c$cam" "$t1" "$t2" "$a" \
            "$(echo "$b * 1000000" | bc -l)" "$t640"
        echo "$st $cam $t640" >> "$snap/per_job"
    done
done
t() { awk -v s="$1" -v c="$2" '$1 == s && $2 == c {print $3}' "$snap/per_job"; }
# one position: c0; c1, c2, c3 as c1; c4, c5 as c4 (envmatte: 0, 4, 5)
pos=$(echo "$(t alpha 0) + $(t pca 0) + $(t envmatte 0) + 3 * ($(t alpha 1) + $(t pca 1)) + \
    2 * ($(t alpha 4) + $(t pca 4) + $(t envmatte 4))" | bc -l)
jobs_pos=15
capture=$(echo "47.8 * 3600 / 72" | bc -l)
cpuh=$(echo "72 * $pos / 3600" | bc -l)
cores=$(echo "($pos + $jobs_pos * $sl_overhead) / $capture" | bc -l)
echo
printf 'one position: %d jobs, %.0f CPU-s of fitting (+ %.1f s of Slurm overhead)\n' $jobs_pos "$pos" \
    "$(echo "$jobs_pos * $sl_overhead" | bc -l)"
printf 'whole scan: %d jobs, %.1f CPU-hours of fitting (paper: env matte 72 h, PCA 20-40 h)\n' \
    $((72 * jobs_pos)) "$cpuh"
printf 'capture of one position: %.0f s (paper: 47.8 h / 72)\n' "$capture"
printf 'cores for fitting to keep pace with capture: %.2f -> %d\n' "$cores" \
    "$(echo "$cores" | awk '{c = int($1); if (c < $1) c++; if (c < 1) c = 1; print c}')"
