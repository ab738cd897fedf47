#!/bin/sh
# The demo's figures with the calibrated rig beside the true rig (issue 15), cheaply,
# for make demo (tests/demo.sh); tests/bench/bench_calib_downstream.sh is the full
# comparison (two whole scans).
#   alpha IoU, envmatte composite PSNR: at the viewpoints VIEWS (position:camera),
#     the viewpoint re-shot by `scansim capture-set` (the true rig's sensor, the same
#     noise draws) and merged twice: with the calibrated rig's response and noise
#     (--merge-rig CAL: what scannerd was given) and with the true rig's; each
#     fitted by `scanfit alpha` and `scanfit envmatte`, against `scansim truth`
#     and `scansim render` of the backdrop. The two columns differ only through
#     the rig, pixel for pixel the same sensor noise. The fits read no geometry:
#     the rig reaches alpha and the mattes through the HDR merge only.
#   render PSNR: the scan's own spool rendered again with the true rig.json (its
#     opacity hull rebuilt from the same silhouettes with the true cameras; the
#     renderer's cameras, monitors and lights the true ones) against the demo's
#     calibrated frames: the rig's geometry in the render. The spool's fits stay
#     those of the calibrated merge (the radiometric part is in the rows above).
#   sh tests/demo_rigcmp.sh --spool SPOOL --cal CAL.json --out DIR --size WxH
#        --render RENDER_DIR --env-dir DIR --frames N --frame-size WxH --envs "city bands"
#        [--plan PLAN] [--views "0:0 0:4 3:0 6:4"] [--backdrop IMAGE] [--cache DIR]
# RENDER_DIR is the demo's out/demo/render: orbit-E/truth-NNNN.exr, alpha-NNNN.exr
# (the truth) and psnr.dat (environment, frame, azimuth, PSNR of the calibrated
# frames); the env dir holds E.exr. Writes DIR/table.md.
set -u
BUILD=${BUILD:-build}
spool="" cal="" out="" size=96x72 render="" frames=24 envs="" plan=etc/plans/demo.json envdir="" fsize=128x128
views="0:0 0:4 3:0 6:4" bd="" cache=""
while [ $# -gt 0 ]; do
    case $1 in
    --spool) spool=$2; shift 2 ;;
    --cal) cal=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    --size) size=$2; shift 2 ;;
    --render) render=$2; shift 2 ;;
    --frames) frames=$2; shift 2 ;;
    --frame-size) fsize=$2; shift 2 ;;
    --env-dir) envdir=$2; shift 2 ;;
    --envs) envs=$2; shift 2 ;;
    --plan) plan=$2; shift 2 ;;
    --views) views=$2; shift 2 ;;
    --backdrop) bd=$2; shift 2 ;;
    --cache) cache=$2; shift 2 ;;
    *) echo "demo_rigcmp: unknown option $1" >&2; exit 2 ;;
    esac
done
[ -n "$spool" ] && [ -s "$cal" ] && [ -n "$out" ] && [ -n "$render" ] ||
    { echo "demo_rigcmp: --spool, --cal, --out and --render are required" >&2; exit 2; }
[ -s "$spool/rig.json" ] || { echo "demo_rigcmp: $spool: no rig.json" >&2; exit 1; }
sim=$BUILD/bin/scansim fit=$BUILD/bin/scanfit ren=$BUILD/bin/scanrender bfit=$BUILD/bench/bench_fit
for b in "$sim" "$fit" "$ren" "$bfit"; do
    [ -x "$b" ] || { echo "demo_rigcmp: $b is not built" >&2; exit 1; }
done
rm -rf "$out"; mkdir -p "$out"
[ -n "$cache" ] || cache=$out/.cache
if [ -z "$bd" ]; then
    "$sim" envmap bands "$out/bands.exr" >/dev/null || exit 1
    bd=$out/bands.exr
fi
# the plan without the light arc: the alpha backdrops and the envmatte sweeps
jq 'del(.reflectance)' "$plan" >"$out/plan.json" || exit 1
step=$(jq .turntable.step_deg "$plan")
fail() { echo "demo_rigcmp: $*" >&2; exit 1; }
: >"$out/views"
for v in $views; do
    p=${v%:*} c=${v#*:} tt=$((p * step))
    d=$out/p$p-c$c
    "$sim" truth --scene beer --camera "$c" --turntable-deg "$tt" --plan "$out/plan.json" --size "$size" \
        --cache "$cache" --out "$d/truth" >"$d.log" 2>&1 &&
        "$sim" render --scene beer --camera "$c" --turntable-deg "$tt" --pattern "image:$bd" --size "$size" \
            --cache "$cache" --out "$d/truth/comp.exr" >>"$d.log" 2>&1 || fail "the truth of p$p c$c (see $d.log)"
    row="$v"
    for which in true calibrated; do
        mr=etc/rig-sim.json
        [ $which = calibrated ] && mr=$cal
        "$sim" capture-set --scene beer --camera "$c" --turntable-deg "$tt" --plan "$out/plan.json" --size "$size" \
            --cache "$cache" --merge-rig "$mr" --out "$d/$which/cs" >>"$d.log" 2>&1 &&
            "$fit" alpha "$d/$which/cs" --out "$d/$which/fit" >>"$d.log" 2>&1 &&
            "$fit" envmatte "$d/$which/cs" --alpha "$d/$which/fit/alpha.exr" --out "$d/$which/fit" >>"$d.log" 2>&1 &&
            "$fit" composite "$d/$which/fit" --backdrop "$bd" --out "$d/$which/comp.exr" >>"$d.log" 2>&1 ||
            fail "p$p c$c with the $which rig (see $d.log)"
        iou=$("$bfit" alpha "$d/$which/fit/alpha.exr" "$d/truth/alpha.exr" | awk '$1 == "iou" {print $2}')
        ps=$("$bfit" psnr "$d/$which/comp.exr" "$d/truth/comp.exr" "$d/$which/fit/alpha.exr" | awk '{print $2}')
        [ -n "$iou" ] && [ -n "$ps" ] || fail "p$p c$c: no IoU or PSNR"
        row="$row $iou $ps"
        rm -rf "$d/$which/cs" # the captures are large; the fits stay
    done
    echo "$row" >>"$out/views"
done
# the render: the scan's spool with the true rig (links to its fits), the hull rebuilt
ts=$out/spool-true
mkdir -p "$ts/model"
cp etc/rig-sim.json "$ts/rig.json" && cp "$spool/plan.json" "$ts/plan.json" && ln -s "$(cd "$spool" && pwd)/fit" "$ts/fit" ||
    fail "cannot lay out $ts"
"$ren" hull "$ts" >"$out/hull.log" 2>&1 || fail "the hull with the true rig (see $out/hull.log)"
: >"$out/psnr.dat"
for e in $envs; do
    od=$out/orbit-$e
    "$ren" orbit "$ts" --envmap "$envdir/$e.exr" --frames "$frames" --size "$fsize" \
        --exr --out "$od" >"$od.log" 2>&1 || fail "the orbit in $e with the true rig (see $od.log)"
    f=0
    while [ $f -lt "$frames" ]; do
        n=$(printf '%04d' $f)
        ps=$("$sim" compare "$od/frame-$n.exr" "$render/orbit-$e/truth-$n.exr" --box "$render/orbit-$e/alpha-$n.exr" |
            sed -n 's/.*psnr_db \([^ ]*\).*/\1/p')
        echo "$e $f $ps" >>"$out/psnr.dat"
        f=$((f + 1))
    done
    rm -f "$od"/frame-*.exr
done
mean() { awk -v k="$2" '{s += $k; n++} END {printf "%.4f", n ? s / n : 0}' "$1"; }
row() { # name, true, calibrated, target
    awk -v n="$1" -v a="$2" -v b="$3" -v t="$4" 'BEGIN { d = b - a
        printf "| %s | %.4f | %.4f | %+.4f | within %s | %s |\n", n, a, b, d, t, (d <= t && d >= -t) ? "yes" : "**NO**" }'
}
nv=$(wc -l <"$out/views")
{
    echo "| figure | true rig | calibrated rig | difference | target | within |"
    echo "|---|---:|---:|---:|---|---|"
    row "alpha IoU (mean of $nv viewpoints)" "$(mean "$out/views" 2)" "$(mean "$out/views" 4)" 0.002
    row "envmatte composite PSNR dB (mean of $nv)" "$(mean "$out/views" 3)" "$(mean "$out/views" 5)" 0.5
    for e in $envs; do
        a=$(awk -v e="$e" '$1 == e {s += $3; n++} END {if (n) printf "%.4f", s / n}' "$out/psnr.dat")
        b=$(awk -v e="$e" -v n="$frames" '$1 == e {s += $4; k++} END {if (k) printf "%.4f", s / k}' "$render/psnr.dat")
        [ -n "$a" ] && [ -n "$b" ] && row "render PSNR dB, $e ($frames frames)" "$a" "$b" 0.5
    done
    echo
    echo "Per viewpoint (position:camera, IoU and composite PSNR true, then calibrated): $(tr '\n' ';' <"$out/views")"
} >"$out/table.md"
cat "$out/table.md"
