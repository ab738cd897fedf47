#!/bin/sh
# Why alpha (and the environment matte) depend on the rig (issue 15's downstream
# targets): one calibrated quantity at a time swapped into the true rig. Every
# viewpoint is shot once by `scansim capture-set` (the true sensor; the same
# noise draws for every rig) and HDR-merged with each rig (--merge-rig: what
# scannerd given that rig does). The fits read the rig only through the merge
# (workers/alpha_run, em_run: no geometry), so the camera response, the noise
# block and the sensitivity are the candidates:
#   cal       the calibrated rig whole;        resp      its inverse responses;
#   resp-lo   its responses below y 0.05 only (the true one above: the dark end the
#             5-95 % target leaves out);       resp-hi   its responses above y 0.05;
#   noise     its noise blocks (gain, read noise, dark level, saturation: alpha's
#             thresholds since issue 16);      dark      its dark levels only;
#   gain      its gain and read noise only;    sens      its e_per_radiance_ms (the
#             radiance scale: not calibrated, the nominal rig's value).
# Per variant, against the true rig at the same viewpoint and seed: the mean and
# SD of the alpha IoU difference (one silhouette pixel is ~1/600 of IoU at
# 96x72), per scene; and the IoU's own run-to-run spread, the SD over noise
# seeds with the true rig. --composite adds the envmatte composite PSNR (cameras
# with sweeps only; slower).
#   sh tests/bench/bench_calib_causes.sh --rig CAL.json [--scenes "beer mug"] [--seeds "1 2 3"]
#        [--views "0:0 0:4 3:0 6:4 9:2 4:1"] [--size 96x72] [--composite]
# BENCH_QUICK=1: beer and mug, seeds 1 2, four viewpoints.
. tests/bench/lib.sh
set -u
BUILD=${BUILD:-build}
CAL="" SIZE=96x72 COMP=0
SCENES="beer glass-sphere wine-glass mug" SEEDS="1 2 3" VIEWS="0:0 0:4 3:0 6:4 9:2 4:1"
if [ "${BENCH_QUICK:-0}" = 1 ]; then SCENES="beer mug" SEEDS="1 2" VIEWS="0:0 0:4 3:0 6:4"; fi
while [ $# -gt 0 ]; do
    case $1 in
    --rig) CAL=$2; shift 2 ;;
    --scenes) SCENES=$2; shift 2 ;;
    --seeds) SEEDS=$2; shift 2 ;;
    --views) VIEWS=$2; shift 2 ;;
    --size) SIZE=$2; shift 2 ;;
    --composite) COMP=1; shift ;;
    *) echo "usage: bench_calib_causes.sh --rig CAL.json [--scenes S] [--seeds N..] [--views P:C..] [--size WxH] [--composite]"; exit 2 ;;
    esac
done
[ -s "$CAL" ] || { echo "bench_calib_causes: --rig CAL.json (a calibrated rig, e.g. out/demo/calibration/rig.json)"; exit 1; }
bench_snapshot bench_calib_causes "$BUILD/bin/scansim" "$BUILD/bin/scanfit" "$BUILD/bench/bench_fit"
W=$snap
T=etc/rig-sim.json
# the true response must be the simulator's gamma-with-toe for the spliced variants
jq -e '[.cameras[].response | .kind == "gamma"] | all' "$T" >/dev/null ||
    { echo "bench_calib_causes: $T's responses are not gamma curves"; exit 1; }
sw() { jq --slurpfile c "$CAL" "$1" "$T" >"$W/$2.json" || { echo "bench_calib_causes: cannot build the $2 rig"; exit 1; }; }
cp "$T" "$W/true.json"; cp "$CAL" "$W/cal.json"
sw '.cameras |= [to_entries[] | .value.response = $c[0].cameras[.key].response | .value]' resp
sw '.cameras |= [to_entries[] | .value.noise = $c[0].cameras[.key].noise | .value]' noise
sw '.cameras |= [to_entries[] | .value.noise.dark_dn = $c[0].cameras[.key].noise.dark_dn | .value]' dark
sw '.cameras |= [to_entries[] | .value.noise.K_dn_per_e = $c[0].cameras[.key].noise.K_dn_per_e |
    .value.noise.read_noise_e = $c[0].cameras[.key].noise.read_noise_e | .value]' gain
sw '.cameras |= [to_entries[] | .value.e_per_radiance_ms = $c[0].cameras[.key].e_per_radiance_ms | .value]' sens
# the calibrated table spliced with the true curve at y 0.04..0.06 (a linear blend in y)
splice() { # $1: 1 = the calibrated curve below, 0 = above
    sw '.cameras |= [to_entries[] | .value as $t | ($c[0].cameras[.key].response.table) as $y |
        ($y | length) as $n | ($t.response.gamma) as $g | ($t.response.toe) as $e |
        (pow($e; 1 / $g)) as $a | (pow(1 + $e; 1 / $g)) as $b |
        .value.response = {kind: "table", table: [range(0; $n) as $i |
            ((pow($i / ($n - 1) + $e; 1 / $g) - $a) / ($b - $a)) as $yt |
            ([[($yt - 0.04) / 0.02, 0] | max, 1] | min) as $w |
            (if '"$1"' == 1 then (1 - $w) * $y[$i] + $w * $yt else (1 - $w) * $yt + $w * $y[$i] end)]}
        | .value]' "$2"
}
splice 1 resp-lo
splice 0 resp-hi
VARIANTS="true cal resp resp-lo resp-hi noise dark gain sens"
jq -e '[.cameras[].response.table // [] | . as $t | [range(1; length)] | all($t[.] > $t[. - 1])] | all' \
    "$W/resp-lo.json" "$W/resp-hi.json" >/dev/null || echo "bench_calib_causes: note: a spliced response is not increasing"
bd=$W/bands.exr
"$snap/scansim" envmap bands "$bd" >/dev/null || exit 1
[ -f .cache/probes/city.exr ] && bd=.cache/probes/city.exr
plan=$W/plan.json
if [ $COMP = 1 ]; then jq 'del(.reflectance)' etc/plans/demo.json >"$plan"; else jq 'del(.reflectance, .envmatte)' etc/plans/demo.json >"$plan"; fi
step=$(jq .turntable.step_deg "$plan")
: >"$W/rows"
t0=$(date +%s)
for s in $SCENES; do
    for v in $VIEWS; do
        p=${v%:*} c=${v#*:} tt=$((p * step))
        td=$W/truth-$s-$p-$c
        "$snap/scansim" truth --scene "$s" --camera "$c" --turntable-deg "$tt" --plan "$plan" --size "$SIZE" \
            --cache "$W/cache" --out "$td" >/dev/null 2>&1 || { echo "bench_calib_causes: truth $s $v failed"; exit 1; }
        em=0
        [ $COMP = 1 ] && jq -e --argjson c "$c" '.envmatte.cameras | index($c)' "$plan" >/dev/null && em=1
        [ $em = 1 ] && { "$snap/scansim" render --scene "$s" --camera "$c" --turntable-deg "$tt" --pattern "image:$bd" \
            --size "$SIZE" --cache "$W/cache" --out "$td/comp.exr" >/dev/null 2>&1 ||
            { echo "bench_calib_causes: composite truth $s $v failed"; exit 1; }; }
        for seed in $SEEDS; do
            for r in $VARIANTS; do
                d=$W/w
                rm -rf "$d"
                "$snap/scansim" capture-set --scene "$s" --camera "$c" --turntable-deg "$tt" --plan "$plan" --size "$SIZE" \
                    --cache "$W/cache" --seed "$seed" --merge-rig "$W/$r.json" --out "$d/cs" >/dev/null 2>&1 &&
                    "$snap/scanfit" alpha "$d/cs" --out "$d/fit" >/dev/null 2>&1 ||
                    { echo "bench_calib_causes: $s $v seed $seed rig $r failed"; exit 1; }
                iou=$("$snap/bench_fit" alpha "$d/fit/alpha.exr" "$td/alpha.exr" | awk '$1 == "iou" {print $2}')
                ps=-
                if [ $em = 1 ]; then
                    "$snap/scanfit" envmatte "$d/cs" --alpha "$d/fit/alpha.exr" --out "$d/fit" >/dev/null 2>&1 &&
                        "$snap/scanfit" composite "$d/fit" --backdrop "$bd" --out "$d/comp.exr" >/dev/null 2>&1 ||
                        { echo "bench_calib_causes: envmatte $s $v seed $seed rig $r failed"; exit 1; }
                    ps=$("$snap/bench_fit" psnr "$d/comp.exr" "$td/comp.exr" "$d/fit/alpha.exr" | awk '{print $2}')
                fi
                echo "$s $v $seed $r $iou $ps" >>"$W/rows"
            done
        done
    done
done
secs=$(( $(date +%s) - t0 ))
{
    echo "Calibrated rig \`$CAL\` swapped into the true rig one quantity at a time; scenes $SCENES;"
    echo "viewpoints (position:camera) $VIEWS; noise seeds $SEEDS; $SIZE; $(wc -l <"$W/rows") fits in $secs s."
    echo "Differences against the true rig at the same viewpoint and seed (the same sensor draws)."
    echo
    printf '| rig | alpha IoU diff, mean | SD | views changed | min | max |'
    for s in $SCENES; do printf ' %s |' "$s"; done
    [ $COMP = 1 ] && printf ' composite PSNR diff dB (mean) |'
    echo
    printf '|---|---:|---:|---:|---:|---:|'
    for s in $SCENES; do printf -- '---:|'; done
    [ $COMP = 1 ] && printf -- '---:|'
    echo
    for r in $VARIANTS; do
        [ $r = true ] && continue
        awk -v r="$r" -v scenes="$SCENES" -v comp=$COMP '
            { k = $1 " " $2 " " $3; iou[k, $4] = $5; ps[k, $4] = $6; keys[k] = $1 }
            END { n = 0; s = 0; q = 0; ch = 0; lo = 1; hi = -1; np = 0; sp = 0
                for (k in keys) { d = iou[k, r] - iou[k, "true"]; n++; s += d; q += d * d; ch += d != 0
                    if (d < lo) lo = d; if (d > hi) hi = d; ss[keys[k]] += d; sn[keys[k]]++
                    if (ps[k, r] != "-") { np++; sp += ps[k, r] - ps[k, "true"] } }
                m = s / n; printf "| %s | %+.5f | %.5f | %d of %d | %+.5f | %+.5f |", r, m, sqrt(q / n - m * m), ch, n, lo, hi
                ns = split(scenes, sc, " "); for (i = 1; i <= ns; i++) printf " %+.5f |", ss[sc[i]] / sn[sc[i]]
                if (comp) printf " %+.3f (%d views) |", np ? sp / np : 0, np
                printf "\n" }' "$W/rows"
    done
    echo
    # the IoU's own run-to-run spread: SD over the seeds of one viewpoint, true rig, pooled
    awk -v nv="$(echo $VIEWS | wc -w)" '$4 == "true" { k = $1 " " $2; s[k] += $5; q[k] += $5 * $5; n[k]++ }
        END { for (k in s) if (n[k] > 1) { m = s[k] / n[k]; v += (q[k] - n[k] * m * m) / (n[k] - 1); c++ }
            if (c) printf "Run to run (the true rig, SD over noise seeds of one viewpoint, pooled over %d): %.5f; of a mean over %d viewpoints: %.5f.\n", c, sqrt(v / c), nv, sqrt(v / c) / sqrt(nv)
            else print "Run to run: one seed only." }' "$W/rows"
} >"$W/table.md"
cat "$W/table.md"
mkdir -p "$BUILD/bench"
cp "$W/table.md" "$BUILD/bench/calib-causes.md"
