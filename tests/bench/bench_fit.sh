#!/bin/sh
# Fitting stages against scansim truth (issue 5, DESIGN §9): per stage and scene
# the work size, seconds per viewpoint (median of RUNS), throughput and error;
# then the envmatte speed-error trade-off. Run from the repo root:
#   BUILD=build sh tests/bench/bench_fit.sh [--quick] [SCENE...]
# Capture sets, truth and truth composites are cached in $BENCH_FIT_CACHE
# (default $BUILD/bench/fit-cache); delete it to regenerate. Plan: etc/plans/paper.json
# envmatte sweeps (100 h + 75 v + 125 diagonal, sigma 6 px), camera 0, turntable 0,
# noiseless radiance. Held-out backdrops: three CC0 light probes cropped to the
# monitor (make probes) and a high-frequency texture (random level per 4x4
# check); the mean and min are over those; "noise" (a random level per pixel)
# is reported apart. PSNR over the fitted silhouette (alpha.exr S), all
# channels (DESIGN §9).
# frosted is simulated at 256 samples per pixel (captures and truth alike):
# at the default 16 the truth transport of rough glass is itself ~21 dB from
# the 256-spp one, which no fit can be measured against.
# Envmatte timings: wall and CPU seconds (user + sys) of the same runs,
# medians; "CPU px/s" is object pixels per CPU second (2 cores at most double it).
# Unless --quick (or BENCH_QUICK=1): the 1-megapixel view, glass-sphere at
# 1152x864 with the camera zoomed (fx 5420) to ~31 % coverage, 300 sweeps,
# against the 15 s target; its capture set is cached too (~4 min to make).
set -u
BUILD=${BUILD:-build}
B=$BUILD/bin
H=$BUILD/bench/bench_fit
CACHE=${BENCH_FIT_CACHE:-$BUILD/bench/fit-cache}
RUNS=3
quick=0
scenes=""
[ "${BENCH_QUICK:-0}" = 1 ] && quick=1 && RUNS=1
for a in "$@"; do
    case $a in
    --quick) quick=1; RUNS=1 ;;
    --runs=*) RUNS=${a#--runs=} ;;
    *) scenes="$scenes $a" ;;
    esac
done
if [ -z "$scenes" ]; then
    if [ $quick = 1 ]; then scenes="glass-sphere mirror-ball"
    else scenes="glass-sphere mirror-ball beer wine-glass frosted mug"; fi
fi
for t in "$B/scansim" "$B/scanfit" "$H"; do
    [ -x "$t" ] || { echo "bench_fit: $t missing (make first)"; exit 1; }
done
# run private copies: a rebuild in the shared tree must not pull them away mid-run
snap=$(mktemp -d "${TMPDIR:-/tmp}/vt-bench-fit-XXXXXX")
trap 'rm -rf "$snap"' EXIT
trap 'exit 1' INT TERM
cp "$B/scansim" "$B/scanfit" "$H" "$snap/" || exit 1
B=$snap
H=$snap/bench_fit
mkdir -p "$CACHE/backdrops"
probes=$(ls .cache/probes/*.exr 2>/dev/null | grep -v transport | head -3)
if [ ! -f "$CACHE/backdrops/texture.exr" ]; then
    [ -n "$probes" ] || echo "bench_fit: no probes in .cache/probes (make probes); texture only"
    "$H" backdrops "$CACHE/backdrops" 960 540 $probes || exit 1
fi
backdrops=$(ls "$CACHE/backdrops"/*.exr)

median() { sort -n | awk '{a[NR]=$1} END {print (NR % 2) ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2}'; }
secs() { # command... -> elapsed seconds
    s=$(date +%s.%N); "$@" >/dev/null 2>&1 || return 1; e=$(date +%s.%N)
    echo "$s $e" | awk '{printf "%.3f\n", $2 - $1}'
}
tsecs() { # command... -> "wall cpu" seconds of one run (cpu = user + sys)
    /usr/bin/time -f "%e %U %S" -o "$snap/time" "$@" >/dev/null 2>&1 || return 1
    awk '{printf "%.3f %.3f\n", $1, $2 + $3}' "$snap/time"
}
# envmatte timing over RUNS runs: "wall cpu" medians (each of the same runs)
em_times() { # capture-set outdir options...
    for i in $(seq $RUNS); do tsecs "$B/scanfit" envmatte "$@" || return 1; done > "$snap/runs"
    echo "$(awk '{print $1}' "$snap/runs" | median) $(awk '{print $2}' "$snap/runs" | median)"
}
rate() { awk -v n="$1" -v t="$2" 'BEGIN {printf "%.0f", (t > 0) ? n / t : 0}'; }
# PSNR of a fit folder's composites against the truth composites:
# "mean-of-natural-and-texture min texture noise" (noise is reported, not averaged)
psnr_of() { # fitdir truthdir
    for bd in $backdrops; do
        n=$(basename "$bd" .exr)
        "$B/scanfit" composite "$1" --backdrop "$bd" --out "$1/comp-$n.exr" >/dev/null || return 1
        "$H" psnr "$1/comp-$n.exr" "$2/comp-$n.exr" "$1/alpha.exr" | awk -v n="$n" '{print n, $2}'
    done | awk '$1 == "noise" {z = $2; next}
               {s += $2; k++; if (min == "" || $2 < min) min = $2; if ($1 == "texture") t = $2}
               END {printf "%.1f %.1f %.1f %.1f\n", s / k, min, t, z}'
}

# the cache folder and sampling of a scene (frosted: 256 spp, see above)
sdir() { if [ "$1" = frosted ]; then echo "$CACHE/frosted-hi"; else echo "$CACHE/$1"; fi; }
sspp() { if [ "$1" = frosted ]; then echo "--spp 256 --spp-edge 256"; fi; }
prep() { # scene -> cached capture set, truth, truth composites
    cs=$(sdir "$1")/cs; tr=$(sdir "$1")/truth; spp=$(sspp "$1")
    if [ ! -f "$cs/captures.json" ]; then
        "$B/scansim" capture-set --scene "$1" --camera 0 --turntable-deg 0 $spp \
            --plan etc/plans/paper.json --out "$cs" --noiseless --cache "$CACHE/transport" \
            >/dev/null 2>"$CACHE/$1.log" || { echo "bench_fit: capture-set $1 failed"; return 1; }
    fi
    if [ ! -f "$tr/alpha.exr" ]; then
        "$B/scansim" truth --scene "$1" --camera 0 --turntable-deg 0 --plan etc/plans/paper.json \
            $spp --out "$tr" --cache "$CACHE/transport" >/dev/null 2>>"$CACHE/$1.log" ||
            { echo "bench_fit: truth $1 failed"; return 1; }
    fi
    for bd in $backdrops; do
        n=$(basename "$bd" .exr)
        [ -f "$tr/comp-$n.exr" ] && continue
        "$B/scansim" render --scene "$1" --camera 0 --turntable-deg 0 --pattern "image:$bd" $spp \
            --out "$tr/comp-$n.exr" --cache "$CACHE/transport" >/dev/null 2>>"$CACHE/$1.log" ||
            { echo "bench_fit: truth composite $1 $n failed"; return 1; }
    done
}

echo "Fitting stages vs scansim truth: camera 0, 640x480, paper-plan sweeps (300), $RUNS run(s), $(nproc) cores"
echo "backdrops: $(for b in $backdrops; do basename "$b" .exr; done | tr '\n' ' ')"
echo
echo "| scene | stage | object px | s/viewpoint | px/s | error |"
echo "| --- | --- | ---: | ---: | ---: | --- |"
tradeoff=""
for sc in $scenes; do
    prep "$sc" || continue
    cs=$(sdir "$sc")/cs; tr=$(sdir "$sc")/truth; fit=$(sdir "$sc")/fit
    rm -rf "$fit"; mkdir -p "$fit"
    # alpha
    t=$(for i in $(seq $RUNS); do secs "$B/scanfit" alpha "$cs" --out "$fit"; done | median)
    line=$("$B/scanfit" alpha "$cs" --out "$fit")
    npx=$(echo "$line" | awk '{print $2}')
    ev=$("$H" alpha "$fit/alpha.exr" "$tr/alpha.exr" | awk '{v[$1]=$2} END {printf "IoU %.4f, RMS alpha %.4f", v["iou"], v["rms"]}')
    echo "| $sc | alpha | $npx | $t | $(awk -v n="$npx" -v t="$t" 'BEGIN {printf "%.0f", n / t}') | $ev |"
    # envmatte: wall and CPU medians of the same runs
    wc=$(em_times "$cs" --out "$fit") || { echo "| $sc | envmatte | FAILED | | | |"; continue; }
    t=${wc% *}; cpu=${wc#* }
    line=$("$B/scanfit" envmatte "$cs" --out "$fit")
    npx=$(echo "$line" | awk '{print $2}')
    lobes=$(echo "$line" | sed -n 's/.*lobes: \([0-9/]*\).*/\1/p')
    ps=$(psnr_of "$fit" "$tr")
    oob=$("$H" lobes "$fit" 2>/dev/null | awk '$1 == "out_of_bounds" {print $2}')
    echo "| $sc | envmatte | $npx | $t | $(rate "$npx" "$t") | composite PSNR mean $(echo $ps | cut -d' ' -f1) dB, min $(echo $ps | cut -d' ' -f2), texture $(echo $ps | cut -d' ' -f3), noise $(echo $ps | cut -d' ' -f4); lobes 0/1/2 $lobes, ${oob:-?} out of bounds; CPU $cpu s, $(rate "$npx" "$cpu") CPU px/s |"
    # pca
    t=$(for i in $(seq $RUNS); do secs "$B/scanfit" pca "$cs" --out "$fit"; done | median)
    line=$("$B/scanfit" pca "$cs" --out "$fit")
    echo "| $sc | pca | $(echo "$line" | awk '{print $2 * 64}') | $t | $(echo "$line" | awk -v t="$t" '{printf "%.0f", $2 * 64 / t}') | $(echo "$line" | sed -n 's/.*mean k \([0-9.]*\), RMS \([^ ]*\) (bound \([^ ]*\) .*, \([0-9]*\) blocks over.*compression \([0-9.]*x\).*/mean k \1, RMS \2 vs bound \3, \4 blocks over, compression \5/p') |"
    if [ -z "$tradeoff" ]; then tradeoff=$sc; fi
done

# speed-error trade-off on the first scene
sc=$tradeoff
[ -n "$sc" ] || exit 1
cs=$(sdir "$sc")/cs; tr=$(sdir "$sc")/truth; fit=$(sdir "$sc")/fit
echo
echo "Envmatte speed-error trade-off ($sc, 640x480, median of $RUNS):"
echo
echo "| setting | options | sweeps | s/viewpoint | CPU s | object px/s | CPU px/s | PSNR mean / min / texture / noise (dB) |"
echo "| --- | --- | ---: | ---: | ---: | ---: | ---: | --- |"
while read -r name opts; do
    d=$(sdir "$sc")/trade-$name
    rm -rf "$d"; mkdir -p "$d"; cp "$fit/alpha.exr" "$d/"
    wc=$(em_times "$cs" --out "$d" $opts) || { echo "| $name | $opts | FAILED | | | | | |"; continue; }
    t=${wc% *}; cpu=${wc#* }
    line=$("$B/scanfit" envmatte "$cs" --out "$d" $opts)
    npx=$(echo "$line" | awk '{print $2}')
    nsw=$(echo "$line" | sed -n 's/.* \([0-9]*\) sweeps.*/\1/p')
    ps=$(psnr_of "$d" "$tr" | tr ' ' '/')
    echo "| $name | ${opts:-(defaults)} | $nsw | $t | $cpu | $(rate "$npx" "$t") | $(rate "$npx" "$cpu") | $ps |"
done <<EOF
default
iter3 --max-iter 3
one-lobe --lobes 1
fastest --lobes 1 --max-iter 3
sweeps/2 --sweep-step 2
sweeps/4 --sweep-step 4 --max-iter 5
h+v --directions 3
EOF

# the 1-megapixel view (issue 5: <= 15 s at ~30 % coverage, 300 sweeps)
[ $quick = 1 ] && exit 0
mp=$CACHE/mp-glass-sphere
mkdir -p "$mp"
if [ ! -f "$mp/cs/captures.json" ]; then
    echo
    echo "bench_fit: making the 1-megapixel capture set (cached in $mp; a few minutes)"
    # camera 0 at 1152x864, zoomed so that the sphere covers ~31 % of the view
    awk '/"width": 640/ && !w {sub(/640/, "1152"); w = 1}
         /"height": 480/ && !h {sub(/480/, "864"); h = 1}
         /"fx": 1100.0/ && !fx {sub(/1100.0/, "5420.0"); fx = 1}
         /"fy": 1100.0/ && !fy {sub(/1100.0/, "5420.0"); fy = 1}
         /"cx": 320.0/ && !cx {sub(/320.0/, "576.0"); cx = 1}
         /"cy": 240.0/ && !cy {sub(/240.0/, "432.0"); cy = 1} {print}' etc/rig-sim.json > "$mp/rig.json"
    "$B/scansim" capture-set --rig "$mp/rig.json" --scene glass-sphere --camera 0 --turntable-deg 0 \
        --plan etc/plans/paper.json --out "$mp/cs" --noiseless --cache "$mp/transport" \
        >/dev/null 2>"$mp/gen.log" || { echo "bench_fit: 1-megapixel capture set failed"; exit 1; }
fi
mkdir -p "$mp/fit"
[ -f "$mp/fit/alpha.exr" ] || "$B/scanfit" alpha "$mp/cs" --out "$mp/fit" >/dev/null || exit 1
wc=$(em_times "$mp/cs" --out "$mp/fit") || { echo "bench_fit: 1-megapixel envmatte failed"; exit 1; }
t=${wc% *}; cpu=${wc#* }
line=$("$B/scanfit" envmatte "$mp/cs" --out "$mp/fit")
npx=$(echo "$line" | awk '{print $2}')
lobes=$(echo "$line" | sed -n 's/.*lobes: \([0-9/]*\).*/\1/p')
oob=$("$H" lobes "$mp/fit" 2>/dev/null | awk '$1 == "out_of_bounds" {print $2}')
verdict=$(awk -v t="$t" 'BEGIN {print t <= 15 ? "ok" : "over"}')
cverdict=$(awk -v c="$cpu" 'BEGIN {print c / 2 <= 15 ? "ok" : "over"}')
echo
echo "Envmatte, 1-megapixel view (glass-sphere 1152x864, 300 sweeps, median of $RUNS, load $(cut -d' ' -f1 /proc/loadavg)):"
echo
echo "| object px | coverage | s/viewpoint | CPU s | object px/s | CPU px/s | lobes 0/1/2 | out of bounds | <= 15 s wall | CPU / 2 cores <= 15 s |"
echo "| ---: | ---: | ---: | ---: | ---: | ---: | --- | ---: | --- | --- |"
echo "| $npx | $(awk -v n="$npx" 'BEGIN {printf "%.1f %%", 100 * n / (1152 * 864)}') | $t | $cpu | $(rate "$npx" "$t") | $(rate "$npx" "$cpu") | $lobes | ${oob:-?} | $verdict | $cverdict |"
