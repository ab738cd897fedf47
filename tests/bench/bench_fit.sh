#!/bin/sh
# Fitting stages against scansim truth (issue 5, DESIGN §9): per stage and scene
# the work size, seconds per viewpoint (median of RUNS), throughput and error;
# then the envmatte speed-error trade-off. Run from the repo root:
#   BUILD=build sh tests/bench/bench_fit.sh [--quick] [--runs=N] [--size WxH]
#       [--plan FILE] [--spp N] [--truth-check N] [--noisy] [SCENE...]
# Defaults: 640x480 (the rig's camera), etc/plans/paper.json envmatte sweeps
# (100 h + 75 v + 125 diagonal, sigma 6 px); --size resamples camera 0 (the
# demo resolution: --size 160x120 --plan etc/plans/demo.json); camera 0,
# turntable 0, noiseless radiance.
# Capture sets, truth and truth composites are cached in $BENCH_FIT_CACHE
# (default $BUILD/bench/fit-cache), one folder per size, plan and sampling;
# delete it to regenerate. Held-out backdrops: three CC0 light probes cropped to
# the monitor (make probes), a smooth field and a high-frequency texture (random
# level per 4x4 check); the mean and min are over those; "noise" (a random
# level per pixel) is reported apart. PSNR over the fitted silhouette
# (alpha.exr S), all channels (DESIGN §9).
# Sampling (--spp, captures and truth alike): by default 16 rays per pixel at
# 640x480 and the same rays per unit of image area at smaller sizes
# (16 x 640 x 480 / (W x H): 256 at 160x120), frosted and mug 16 times that
# (at least 256): rough glass and a glossy coat converge slowest (their light
# images: the rough and coat vertices sample every light, so the images hold
# the whole lobe, not rare specks, and PCA's bound counts their noise). A truth must be converged, or it is the limit, not the fit: at
# 640x480 the 16-spp truth of rough glass is ~21 dB from the 256-spp one; at
# 160x120 a pixel's footprint on the monitor spans many 4x4 checks: the 16-spp
# truths are 25-48 dB from the 1024-spp ones (glass-sphere texture 26.7, beer
# city 28.4, mug apartment 25.5), the 256-spp ones 36-63 dB, except frosted:
# 256 spp 27.8-35.4 dB from 4096, 1024 spp 33.2-40.7. --truth-check N prints
# that table (truth at the bench's spp against truth at N spp, per scene and
# backdrop) and stops.
# --noisy (issue 16): the same scenes also captured with the sensor's noise
# (scansim capture-set noise on: the plan's brackets, the inverse-variance
# merge, its variance channel; the same transport), fitted by the default
# stages (which use the variance) and with --no-variance (as before), against
# the noiseless fit, in the same run: PCA mean k, envmatte composite PSNR
# (all over the noiseless fit's silhouette), the share of pixels given 2
# lobes where the true transport has one (bench_fit truelobes, cells of the
# plan's sweep sigma), and per stage the CPU seconds per viewpoint (median of
# RUNS rounds, each running every fit's stages once in turn; bench_fit cpu:
# microseconds) and their ratios, the target's against
# the same captures as the spool wrote them before the variance (bench_fit
# strip: R, G, B, flags, ZIP) fitted with --no-variance; then stops.
# Envmatte timings: wall and CPU seconds (user + sys) of the same runs,
# medians; "CPU px/s" is object pixels per CPU second (2 cores at most double it).
# Unless --quick (or BENCH_QUICK=1), at the default size and plan only: the
# 1-megapixel view, glass-sphere at 1152x864 with the camera zoomed (fx 5420)
# to ~31 % coverage, 300 sweeps, against the 15 s target; its capture set is
# cached too (~4 min to make).
. tests/bench/lib.sh
set -u
BUILD=${BUILD:-build}
B=$BUILD/bin
H=$BUILD/bench/bench_fit
CACHE=${BENCH_FIT_CACHE:-$BUILD/bench/fit-cache}
RUNS=3
quick=0
scenes=""
SIZE=640x480
PLAN=etc/plans/paper.json
SPP=""
TCHECK=""
NOISY=0
[ "${BENCH_QUICK:-0}" = 1 ] && quick=1 && RUNS=1
usage() { echo "usage: bench_fit.sh [--quick] [--runs=N] [--size WxH] [--plan FILE] [--spp N] [--truth-check N] [--noisy] [SCENE...]"; exit 2; }
while [ $# -gt 0 ]; do
    case $1 in
    --quick) quick=1; RUNS=1 ;;
    --noisy) NOISY=1 ;;
    --runs=*) RUNS=${1#--runs=} ;;
    --size|--plan|--spp|--truth-check)
        [ $# -ge 2 ] || usage
        case $1 in
        --size) SIZE=$2 ;; --plan) PLAN=$2 ;; --spp) SPP=$2 ;; --truth-check) TCHECK=$2 ;;
        esac
        shift ;;
    --size=*) SIZE=${1#--size=} ;;
    --plan=*) PLAN=${1#--plan=} ;;
    --spp=*) SPP=${1#--spp=} ;;
    --truth-check=*) TCHECK=${1#--truth-check=} ;;
    -*) usage ;;
    *) scenes="$scenes $1" ;;
    esac
    shift
done
SW=${SIZE%x*}; SH=${SIZE#*x}
case "$SW$SH" in *[!0-9]*|"") echo "bench_fit: --size $SIZE: expected WxH"; exit 2 ;; esac
case "${SPP:-1}${TCHECK:-1}" in *[!0-9]*) echo "bench_fit: --spp/--truth-check: expected a number"; exit 2 ;; esac
[ -f "$PLAN" ] || { echo "bench_fit: plan $PLAN not found"; exit 2; }
# the default sampling: 16 rays per 640x480 pixel's worth of image area
[ -n "$SPP" ] || SPP=$(awk -v w="$SW" -v h="$SH" 'BEGIN {s = int(16 * 640 * 480 / (w * h) + 0.5); print s < 16 ? 16 : s}')
default_run=0
[ "$SIZE" = 640x480 ] && [ "$PLAN" = etc/plans/paper.json ] && [ "$SPP" = 16 ] && default_run=1
PLAN_NAME=$(basename "$PLAN" .json)
if [ -z "$scenes" ]; then
    if [ $quick = 1 ]; then scenes="glass-sphere mirror-ball"
    else scenes="glass-sphere mirror-ball beer wine-glass frosted mug"; fi
fi
bench_snapshot bench_fit "$B/scansim" "$B/scanfit" "$H"
B=$snap
H=$snap/bench_fit
bench_sim_cache
mkdir -p "$CACHE/backdrops"
probes=$(ls .cache/probes/*.exr 2>/dev/null | grep -v transport | head -3)
if [ ! -f "$CACHE/backdrops/texture.exr" ]; then
    [ -n "$probes" ] || echo "bench_fit: no probes in .cache/probes (make probes); texture only"
    "$H" backdrops "$CACHE/backdrops" 960 540 $probes || exit 1
fi
backdrops=$(ls "$CACHE/backdrops"/*.exr)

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
psnr_of() { # fitdir truthdir [mask.exr: default the fit's alpha.exr]
    for bd in $backdrops; do
        n=$(basename "$bd" .exr)
        "$B/scanfit" composite "$1" --backdrop "$bd" --out "$1/comp-$n.exr" >/dev/null || return 1
        "$H" psnr "$1/comp-$n.exr" "$2/comp-$n.exr" "${3:-$1/alpha.exr}" | awk -v n="$n" '{print n, $2}'
    done | tee "$1/psnr.txt" | awk '$1 == "noise" {z = $2; next}
               {s += $2; k++; if (min == "" || $2 < min) min = $2; if ($1 == "texture") t = $2}
               END {printf "%.1f %.1f %.1f %.1f\n", s / k, min, t, z}'
}

# the sampling of a scene (frosted and mug 16 x, at least 256 spp, see above)
# and its cache folder, named by size, plan file name and spp (a changed plan
# under the same name needs its folder deleted)
spp_of() {
    case $1 in frosted|mug) echo $((16 * SPP < 256 ? 256 : 16 * SPP)) ;; *) echo "$SPP" ;; esac
}
sdir() {
    if [ $default_run = 1 ]; then
        echo "$CACHE/$1-s$(spp_of "$1")"
    else
        echo "$CACHE/$SIZE-$PLAN_NAME-s$(spp_of "$1")/$1"
    fi
}
sspp() { # scansim options: the size and the sampling (spp-edge as many: no finer edge)
    [ "$SIZE" != 640x480 ] && printf -- "--size %s " "$SIZE"
    p=$(spp_of "$1")
    [ "$p" != 16 ] && printf -- "--spp %s --spp-edge %s" "$p" "$p"
    echo
}
prep() { # scene -> cached capture set, truth, truth composites
    cs=$(sdir "$1")/cs; tr=$(sdir "$1")/truth; spp=$(sspp "$1")
    mkdir -p "$(sdir "$1")"
    if [ ! -f "$cs/captures.json" ]; then
        "$B/scansim" capture-set --scene "$1" --camera 0 --turntable-deg 0 $spp \
            --plan "$PLAN" --out "$cs" --noiseless --cache "$CACHE/transport" \
            >/dev/null 2>"$(sdir "$1").log" || { echo "bench_fit: capture-set $1 failed"; return 1; }
    fi
    if [ ! -f "$tr/alpha.exr" ]; then
        "$B/scansim" truth --scene "$1" --camera 0 --turntable-deg 0 --plan "$PLAN" \
            $spp --out "$tr" --cache "$CACHE/transport" >/dev/null 2>>"$(sdir "$1").log" ||
            { echo "bench_fit: truth $1 failed"; return 1; }
    fi
    for bd in $backdrops; do
        n=$(basename "$bd" .exr)
        [ -f "$tr/comp-$n.exr" ] && continue
        "$B/scansim" render --scene "$1" --camera 0 --turntable-deg 0 --pattern "image:$bd" $spp \
            --out "$tr/comp-$n.exr" --cache "$CACHE/transport" >/dev/null 2>>"$(sdir "$1").log" ||
            { echo "bench_fit: truth composite $1 $n failed"; return 1; }
    done
}

nsweeps=$(awk '/"sweeps"/ {on = 1} on && /"count"/ {sub(/.*"count": */, ""); s += $0 + 0} END {print s + 0}' "$PLAN")

# --truth-check N: the truth at the bench's sampling against the truth at N spp
if [ -n "$TCHECK" ]; then
    echo "Truth vs truth: camera 0, $SIZE, $SPP spp (frosted, mug $(spp_of frosted)) against $TCHECK spp, PSNR over the fitted silhouette (dB)"
    echo "backdrops: $(for b in $backdrops; do basename "$b" .exr; done | tr '\n' ' ')"
    echo
    echo "| scene | spp | $(for b in $backdrops; do printf '%s | ' "$(basename "$b" .exr)"; done)"
    echo "| --- | ---: |$(for b in $backdrops; do printf ' ---: |'; done)"
    for sc in $scenes; do
        prep "$sc" || continue
        d=$(sdir "$sc"); tr=$d/truth; hi=$d/truth-s$TCHECK
        mkdir -p "$hi" "$d/fit"
        [ -f "$d/fit/alpha.exr" ] || "$B/scanfit" alpha "$d/cs" --out "$d/fit" >/dev/null || continue
        hopt=""
        [ "$SIZE" != 640x480 ] && hopt="--size $SIZE"
        row=""
        for bd in $backdrops; do
            n=$(basename "$bd" .exr)
            [ -f "$hi/comp-$n.exr" ] ||
                "$B/scansim" render --scene "$sc" --camera 0 --turntable-deg 0 --pattern "image:$bd" \
                    $hopt --spp "$TCHECK" --spp-edge "$TCHECK" --out "$hi/comp-$n.exr" \
                    --cache "$CACHE/transport" >/dev/null 2>>"$(sdir "$sc").log" ||
                { row="$row FAILED |"; continue; }
            row="$row $("$H" psnr "$tr/comp-$n.exr" "$hi/comp-$n.exr" "$d/fit/alpha.exr" | awk '{print $2}') |"
        done
        echo "| $sc | $(spp_of "$sc") |$row"
    done
    exit 0
fi

# --noisy: noisy sensor captures against the noiseless ones (issue 16)
if [ $NOISY = 1 ]; then
    sig=$(jq '[.. | objects | select(has("sigma_px")) | .sigma_px] | min' "$PLAN")
    fits="clean:cs: var:cs-noisy2: novar:cs-noisy2:--no-variance before:cs-novar:--no-variance"
    # CPU seconds (user + sys) of each fit's stages, in RUNS rounds that run
    # every fit's alpha, envmatte and pca once in turn: the ratios compare
    # runs minutes apart at most, under the same load (in blocks of RUNS runs
    # of one fit after the other, the load's drift on a shared machine moved
    # beer's envmatte ratio between 0.75 and 1.14 for one binary)
    time_fits() { # scene folder -> "$d/cpu.txt": fit stage seconds, one run a line
        : >"$1/cpu.txt"
        for i in $(seq $RUNS); do
            for run in $fits; do
                name=${run%%:*}; rest=${run#*:}; csn=${rest%%:*}; opt=${rest#*:}
                f=$1/n-$name; [ "$i" = 1 ] && { rm -rf "$f"; mkdir -p "$f"; }
                for st in alpha envmatte pca; do
                    mo=""; [ $st = pca ] && mo="--mask $1/n-clean/alpha.exr"
                    echo "$name $st $("$H" cpu "$B/scanfit" $st "$1/$csn" --out "$f" $mo $opt | awk '{printf "%.3f", $2}')"
                done
            done
        done >>"$1/cpu.txt"
    }
    stage_t() { # fit stage -> median CPU seconds of its RUNS runs (time_fits)
        awk -v n="$1" -v s="$2" '$1 == n && $2 == s {print $3}' "$d/cpu.txt" | median
    }
    echo "Noisy sensor captures vs noiseless: camera 0, $SIZE, $PLAN_NAME plan ($nsweeps sweeps, sigma $sig px), $SPP spp (frosted, mug $(spp_of frosted)), $RUNS run(s), $(nproc) cores, load $(cut -d' ' -f1 /proc/loadavg)"
    echo "noisy: scansim capture-set noise on (the plan's brackets, inverse-variance merge, variance channel); fits: default (uses the variance) and --no-variance (as before);"
    echo "k and PSNR over the noiseless fit's silhouette; 2-lobe share: of the silhouette pixels whose true transport has one lobe (cells of $sig px), those fitted with 2,"
    echo "and of them those the noiseless fit gives 1 (added by the noise); seconds: CPU (user + sys) per viewpoint, median of $RUNS rounds that run the four fits in turn (the machine is shared)"
    echo
    echo "| scene | capture | fit | alpha CPU s | envmatte CPU s | pca CPU s | object px | PCA mean k | PSNR mean / min (dB) | lobes 0/1/2 | true 1-lobe px | 2 lobes of them | added by the noise |"
    echo "| --- | --- | --- | ---: | ---: | ---: | ---: | ---: | --- | --- | ---: | ---: | ---: |"
    summary=""
    gtable=""
    for sc in $scenes; do
        prep "$sc" || continue
        d=$(sdir "$sc"); tr=$d/truth
        # cs-noisy2: the captures with their variance written uncompressed (a
        # cs-noisy folder of an older cache holds the ZIP form: not reused).
        # They are the simulator's noise and scansim's HDR merge: made again
        # (with cs-novar) when scansim is another binary than the one that made them.
        stamp=$(sha256sum "$B/scansim" | cut -c1-16)
        if [ -f "$d/cs-noisy2/captures.json" ] && [ "$(cat "$d/cs-noisy2.scansim" 2>/dev/null)" != "$stamp" ]; then
            echo "bench_fit: $sc: the noisy captures were made by another scansim; making them again"
            rm -rf "$d/cs-noisy2" "$d/cs-novar"
        fi
        if [ ! -f "$d/cs-noisy2/captures.json" ]; then
            "$B/scansim" capture-set --scene "$sc" --camera 0 --turntable-deg 0 $(sspp "$sc") \
                --plan "$PLAN" --out "$d/cs-noisy2" --cache "$CACHE/transport" \
                >/dev/null 2>>"$d.log" || { echo "bench_fit: noisy capture-set $sc failed"; continue; }
            echo "$stamp" >"$d/cs-noisy2.scansim"
        fi
        # the same captures as the spool wrote them before the variance (R, G, B, flags, ZIP)
        if [ ! -f "$d/cs-novar/captures.json" ]; then
            rm -rf "$d/cs-novar"; mkdir -p "$d/cs-novar"
            "$H" strip "$d/cs-noisy2" "$d/cs-novar" || { echo "bench_fit: strip $sc failed"; continue; }
        fi
        mask=$d/n-clean/alpha.exr
        time_fits "$d"
        for run in $fits; do
            name=${run%%:*}; rest=${run#*:}; csn=${rest%%:*}; opt=${rest#*:}
            f=$d/n-$name; rm -rf "$f"; mkdir -p "$f"
            ta=$(stage_t $name alpha)
            "$B/scanfit" alpha "$d/$csn" --out "$f" $opt >/dev/null
            te=$(stage_t $name envmatte)
            line=$("$B/scanfit" envmatte "$d/$csn" --out "$f" $opt)
            npx=$(echo "$line" | awk '{print $2}')
            lobes=$(echo "$line" | sed -n 's/.*lobes: \([0-9/]*\).*/\1/p')
            # PCA over the noiseless silhouette, so k is compared on the same blocks
            tp=$(stage_t $name pca)
            k=$("$B/scanfit" pca "$d/$csn" --out "$f" --mask "$mask" $opt | sed -n 's/.*mean k \([0-9.]*\),.*/\1/p')
            ps=$(psnr_of "$f" "$tr" "$mask")
            if [ $name = clean ]; then tl=$("$H" truelobes "$f" "$tr/transport.bin" "$sig")
            else tl=$("$H" truelobes "$f" "$tr/transport.bin" "$sig" "$d/n-clean"); fi
            # "one lobe" as the sweeps see it: the true transport's moment Gaussian predicts
            # its sweep responses within TAU of their sum of squares (bench_fit gausslobes)
            for tau in 0.01 0.001; do
                if [ $name = clean ]; then gl=$("$H" gausslobes "$f" "$tr/transport.bin" "$d/cs" $tau)
                else gl=$("$H" gausslobes "$f" "$tr/transport.bin" "$d/cs" $tau "$d/n-clean"); fi
                gtable="$gtable| $sc | $name | $tau | $(echo "$gl" | awk '$1 == "gauss1" {g = $2} $1 == "not_gauss1" {o = $2} $1 == "two_of_gauss1" {t = $2} $1 == "share" {s = 100 * $2} $1 == "added_vs_ref" {a = $2} $1 == "share_added" {sa = 100 * $2}
                    END {printf "%d of %d | %d (%.2f %%) | %s", g, g + o, t, s, (a == "") ? "-" : sprintf("%d (%.2f %%)", a, sa)}') |
"
            done
            t1=$(echo "$tl" | awk '$1 == "truth1" {print $2}'); t21=$(echo "$tl" | awk '$1 == "two_of_truth1" {print $2}')
            share=$(echo "$tl" | awk '$1 == "share" {printf "%.2f %%", 100 * $2}')
            add=$(echo "$tl" | awk '$1 == "added_vs_ref" {n = $2} $1 == "share_added" {printf "%s (%.2f %%)", n, 100 * $2}')
            cap=noisy; [ $name = clean ] && cap=noiseless; [ $name = before ] && cap="noisy, no variance channel"
            fitn=default; [ $name = novar ] || [ $name = before ] && fitn=--no-variance
            echo "| $sc | $cap | $fitn | $ta | $te | $tp | $npx | $k | $(echo $ps | cut -d' ' -f1) / $(echo $ps | cut -d' ' -f2) | $lobes | $t1 | $t21 ($share) | ${add:--} |"
            eval "r_$name=\"$ta $te $tp $k $(echo $ps | cut -d' ' -f1) $(echo "$tl" | awk '$1 == "share" {print 100 * $2}') $(echo "$tl" | awk '$1 == "share_added" {v = 100 * $2} END {print v + 0}')\""
        done
        summary="$summary$sc $r_clean $r_var $r_novar $r_before
"
    done
    echo
    echo "Targets (noisy default fit against the noiseless fit, same run): |dk| <= 0.5, dPSNR >= -0.5 dB, 2-lobe share <= 2 %, each stage <= 1.10 x"
    echo
    echo "| scene | PCA k noiseless / noisy (dk); --no-variance | PSNR noiseless / noisy (dB); --no-variance | 2-lobe share noisy (noiseless; --no-variance) | added by the noise (--no-variance) | alpha CPU ratio vs before / vs --no-variance / vs noiseless | envmatte | pca |"
    echo "| --- | --- | --- | --- | --- | --- | --- | --- |"
    # fields: scene, then per fit (clean, var, novar): alpha envmatte pca k psnr share added
    printf "%s" "$summary" | awk 'NF == 29 {
        dk = $12 - $5; dp = $13 - $6
        ok = (dk <= 0.5 && dk >= -0.5) ? "ok" : "MISS"; okp = (dp >= -0.5) ? "ok" : "MISS"; oks = ($14 <= 2) ? "ok" : "MISS"
        r = ""
        for (i = 0; i < 3; i++) {
            c = ($(23 + i) > 0) ? $(9 + i) / $(23 + i) : 0
            a = ($(16 + i) > 0) ? $(9 + i) / $(16 + i) : 0; b = ($(2 + i) > 0) ? $(9 + i) / $(2 + i) : 0
            r = r sprintf(" %.2f %s / %.2f / %.2f |", c, (c <= 1.10) ? "ok" : "MISS", a, b)
        }
        printf "| %s | %.2f / %.2f (%+.2f %s); %.2f | %.1f / %.1f (%+.1f %s); %.1f | %.2f %% %s (%.2f %%; %.2f %%) | %.2f %% %s (%.2f %%) |%s\n",
            $1, $5, $12, dk, ok, $19, $6, $13, dp, okp, $20, $14, oks, $7, $21, $15, ($15 <= 2) ? "ok" : "MISS", $22, r}'
    echo
    echo "2-lobe share where the truth is one Gaussian as the sweeps see it (the true transport's moment Gaussian predicts its"
    echo "true responses to the back sweeps within TAU of their sum of squares; bench_fit gausslobes), target <= 2 %:"
    echo
    echo "| scene | fit | TAU | one-Gaussian truth px of silhouette px | given 2 lobes | added by the noise (vs noiseless) |"
    echo "| --- | --- | ---: | ---: | ---: | ---: |"
    printf "%s" "$gtable"
    echo
    echo "CPU ratios: the noisy default fit (captures with the variance, uncompressed) over the --no-variance fit of the same captures as the spool wrote them before the variance (R, G, B, flags, ZIP): the stage's cost of the variance, the target / over the --no-variance fit of the same files / over the noiseless fit's"
    exit 0
fi

echo "Fitting stages vs scansim truth: camera 0, $SIZE, $PLAN_NAME-plan sweeps ($nsweeps), $SPP spp (frosted, mug $(spp_of frosted)), $RUNS run(s), $(nproc) cores"
echo "backdrops: $(for b in $backdrops; do basename "$b" .exr; done | tr '\n' ' ')"
echo
echo "| scene | stage | object px | s/viewpoint | px/s | error |"
echo "| --- | --- | ---: | ---: | ---: | --- |"
tradeoff=""
pertable=""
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
    pertable="$pertable| $sc | $(awk '{printf "%s | ", $2}' "$fit/psnr.txt")$(echo $ps | cut -d' ' -f1) |
"
done

# the envmatte composites per backdrop (the table's mean is over all but noise)
if [ -n "$pertable" ]; then
    echo
    echo "Envmatte composite PSNR per held-out backdrop ($SIZE, $PLAN_NAME plan, dB):"
    echo
    echo "| scene | $(for b in $backdrops; do printf '%s | ' "$(basename "$b" .exr)"; done)mean |"
    echo "| --- |$(for b in $backdrops; do printf ' ---: |'; done) ---: |"
    printf "%s" "$pertable"
fi

# speed-error trade-off on the first scene
sc=$tradeoff
[ -n "$sc" ] || exit 1
cs=$(sdir "$sc")/cs; tr=$(sdir "$sc")/truth; fit=$(sdir "$sc")/fit
echo
echo "Envmatte speed-error trade-off ($sc, $SIZE, $PLAN_NAME plan, median of $RUNS):"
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
[ $quick = 1 ] || [ $default_run = 0 ] && exit 0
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
