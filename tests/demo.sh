#!/bin/sh
# make demo — the main job (README):
#   0. in the background (niced) while the rig scans: the ray-traced truth
#      (scansim truth-render) of a 24-frame orbit of the beer glass in three
#      environments — two real CC0 probes of npm @pmndrs/assets (`make probes`)
#      and the formula map "bands" of tests/sim/envgen.h — and every standard
#      scene through the virtual rig (capture set + truth + previews);
#   1a. calibration from the nominal rig (issue 15): scansim calib-set (every
#      calibration image through the true rig), scanfit calibrate (etc/rig-nominal.json
#      -> out/demo/calibration/rig.json), scansim calib-judge against the true rig;
#   1. the simulated scan: scansim serve + scannerd in a private network
#      namespace, the demo plan (etc/plans/demo.json: 12 turntable positions,
#      11 light-arc rotations, sweeps on the back and bottom monitors) on the
#      beer glass, `scanctl watch` showing progress (tests/demo_scan.sh); the
#      spool stays in out/demo/scan/;
#   2. the model: every viewpoint fitted (alpha, environment matte, PCA) — by
#      the daemon's worker pool when the scan spool has them, otherwise by
#      scanfit on a spool laid out from the simulator (tests/integration/render_spool.sh);
#   3. the opacity hull, the orbit rendered from the model, every frame against
#      its truth (PSNR over the object box), a plot of them (gnuplot), the
#      orbits beside the truth as one animated PNG (ffmpeg), the light-accounting
#      table of one view (bench_render --account-spool), the calibrated rig beside
#      the true rig (tests/demo_rigcmp.sh: alpha IoU and envmatte composite PSNR at
#      four viewpoints merged with each rig, the orbits again with the true rig's
#      geometry), and out/demo/report.html + report.md with the figures.
# DEMO_SIZE (96x72), DEMO_FRAME (128x128), DEMO_FRAMES (24), DEMO_SCENE_SIZE (80x60) and
# DEMO_SKIP_SCAN=1, DEMO_SKIP_CALIB=1, DEMO_SKIP_RIGCMP=1 (the calibrated rig beside the true
# rig, tests/demo_rigcmp.sh), DEMO_CALIB_OPTS (scansim calib-set options) adjust it.
set -eu
BUILD=${BUILD:-build}
OUT=${DEMO_OUT:-out/demo}
SIZE=${DEMO_SIZE:-96x72}
FRAME=${DEMO_FRAME:-128x128}
FRAMES=${DEMO_FRAMES:-24}
PLAN=etc/plans/demo.json
# the scenes section shows previews only: the small plan of the tests is enough
SCENE_PLAN=tests/plans/demo4.json
SCENE_SIZE=${DEMO_SCENE_SIZE:-80x60}
sim=$BUILD/bin/scansim
fit=$BUILD/bin/scanfit
ren=$BUILD/bin/scanrender
scenes="glass-sphere mirror-ball wine-glass beer mug frosted"
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)
cache=$OUT/.cache
md=$OUT/report.md
html=$OUT/report.html
t_start=$(date +%s)
now() { date +%s; }
say() { echo "vitrine demo: $*"; }

# ---- 0. in the background while the rig scans: the truth of every orbit frame
# (it does not depend on the scan) and every scene through the virtual rig
mkdir -p "$OUT/render" "$OUT/env"
# three environments: two CC0 probes and a formula map (saturated bands round the horizon);
# the probes come from npm on the first run (a fresh machine has none yet)
sh tests/fetch-probes.sh >/dev/null 2>&1 || true
envs=""
for e in city sunset; do
    [ -f .cache/probes/$e.exr ] && { cp .cache/probes/$e.exr "$OUT/env/$e.exr"; envs="$envs $e"; }
done
"$sim" envmap bands "$OUT/env/bands.exr" && envs="$envs bands"
[ -f .cache/probes/city.exr ] || say "no light probes (npm unreachable?): the orbit shows the formula map only"
frame_az() { awk -v f="$1" -v n="$FRAMES" 'BEGIN { printf "%.6g", -90 + 360 * f / n }'; }
bgsim=$sim
background() {
    t0=$(now)
    for e in $envs; do
        d=$OUT/render/orbit-$e
        rm -rf "$d"; mkdir -p "$d"
        f=0
        while [ $f -lt "$FRAMES" ]; do
            n=$(printf '%04d' $f)
            $bgsim truth-render --scene beer --envmap "$OUT/env/$e.exr" --orbit "$(frame_az $f),15,650" \
                --size "$FRAME" --spp 16 --out "$d/truth-$n.exr" --alpha-out "$d/alpha-$n.exr" >/dev/null 2>&1 &&
                $bgsim tonemap "$d/truth-$n.exr" "$d/truth-$n.png" || { echo "truth-render $e frame $f failed"; return 1; }
            f=$((f + 1))
        done
    done
    echo "$(( $(now) - t0 ))" >"$OUT/render/truth-time"
    # every standard scene through the virtual rig (previews; the small plan of the tests)
    mkdir -p "$OUT/scenes"
    : >"$OUT/scenes/rows"
    for s in $scenes; do
        d=$OUT/scenes/$s
        t0=$(now)
        $bgsim capture-set --scene "$s" --camera 0 --turntable-deg 0 --plan "$SCENE_PLAN" --size "$SCENE_SIZE" \
            --cache "$cache" --out "$d/captures" --preview "$d/previews" >"$d.log" 2>&1 &&
            $bgsim truth --scene "$s" --camera 0 --turntable-deg 0 --plan "$SCENE_PLAN" --size "$SCENE_SIZE" \
                --cache "$cache" --out "$d/truth" >>"$d.log" 2>&1 || { cat "$d.log"; return 1; }
        echo "$s $(grep -c '"kind"' "$d/captures/captures.json") $(( $(now) - t0 ))" >>"$OUT/scenes/rows"
    done
}
say "0/3 in the background: the ray-traced truth of $FRAMES orbit frames in$envs, every scene through the rig"
( background ) >"$OUT/background.log" 2>&1 &
bg_pid=$!
# niced while the rig scans (camera frames time out on a starved machine), back to the
# demo's own priority after the scan where that is allowed (root; otherwise it stays niced)
base_nice=$(nice)
renice -n $((base_nice + 10)) -p "$bg_pid" >/dev/null 2>&1 || true
# a demo that stops early takes its background job along (the frame in hand ends by itself)
trap '[ -n "$bg_pid" ] && kill "$bg_pid" 2>/dev/null' EXIT

# ---- 1a. calibration: the rig measured from its own images, from the nominal rig
# (issue 15). scansim calib-set shoots every calibration image through the TRUE rig
# (board on the wedge, bottom-monitor pin, Gray codes, ramps, flat fields, mirror
# ball); scanfit calibrate solves the whole chain from etc/rig-nominal.json; the
# scan below gives scannerd the calibrated rig (its copy in the scan's folder is
# what the fits and scanrender read), while scansim serve renders with the true one.
# The set is calib-set's demo preset (DEMO_CALIB_OPTS overrides it): small enough
# for the demo, and within every issue 15 target; bench_calib_chain.sh judges the
# full-size session. DEMO_SKIP_CALIB=1 scans with the true rig.
CAL=$OUT/calibration
CALIB_OPTS=${DEMO_CALIB_OPTS:---preset demo}
scan_rig=etc/rig-sim.json
cal_note="skipped (DEMO_SKIP_CALIB=1): scanned with the true rig etc/rig-sim.json"
t_cal=0
judge_note=""
if [ "${DEMO_SKIP_CALIB:-0}" != 1 ]; then
    say "1/3 calibration from the nominal rig: scansim calib-set (true rig, noise on), scanfit calibrate"
    t0=$(now)
    rm -rf "$CAL"; mkdir -p "$CAL"
    # the simulator's transports of the empty rig and the ball are cached with the benches'
    mkdir -p .cache/transport-calib
    if "$sim" calib-set --out "$CAL/set" $CALIB_OPTS --cache .cache/transport-calib --quiet >"$CAL/set.log" 2>&1 &&
        "$fit" calibrate "$CAL/set" --rig etc/rig-nominal.json --out "$CAL" >"$CAL/calibrate.log" 2>"$CAL/progress.log"; then
        scan_rig=$CAL/rig.json
        n_cal=$(jq '[.images[]] + [.graycode.shots[]?.files[]] + [.response.shots[]?.files[]] + [.flat.shots[]?.files[]] + [.ball.shots[]?] | length' "$CAL/set/set.json")
        # the images themselves are large; set.json stays (DEMO_KEEP_SET=1 keeps them)
        [ "${DEMO_KEEP_SET:-0}" = 1 ] || rm -f "$CAL/set"/*.png
        "$sim" calib-judge --rig "$CAL/rig.json" >"$CAL/judge.md" 2>"$CAL/judge.log" && judge_note="every quantity within target" ||
            judge_note="$(sed 's/^scansim calib-judge: //' "$CAL/judge.log")"
        t_cal=$(( $(now) - t0 ))
        cal_note="$n_cal images shot and solved in $t_cal s; the scan uses \`$scan_rig\` (report: \`$CAL/calibration-report.md\`)"
        say "calibration: $t_cal s, $(head -n 1 "$CAL/calibrate.log" | sed 's/.*reprojection/reprojection/')"
    else
        t_cal=$(( $(now) - t0 ))
        cal_note="FAILED after $t_cal s ($(tail -n 1 "$CAL/set.log" "$CAL/progress.log" 2>/dev/null | grep -v '^==' | grep . | tail -n 1)); scanned with the true rig"
        say "calibration failed; scanning with the true rig"
        tail -n 3 "$CAL/set.log" "$CAL/progress.log" 2>/dev/null
    fi
fi

# ---- 1. the scan --------------------------------------------------------------
scan_note="skipped (DEMO_SKIP_SCAN=1)"
if [ "${DEMO_SKIP_SCAN:-0}" != 1 ]; then
    say "1/3 the simulated scan (scansim serve + scannerd + scanctl watch)"
    t0=$(now)
    if VT_RIG=$scan_rig VT_DEMO_OUT=$OUT/scan VT_TEST_SIZE=$SIZE sh tests/demo_scan.sh; then
        n=$(find "$OUT/scan" -name '*.exr' -path '*captures*' ! -name '*-ref.exr' | wc -l)
        scan_note="completed in $(( $(now) - t0 )) s: $n HDR captures in \`$OUT/scan\`"
    else
        scan_note="FAILED after $(( $(now) - t0 )) s (see the output above)"
        say "the scan failed; going on with the simulator's own capture sets"
    fi
fi

renice -n "$base_nice" -p "$bg_pid" >/dev/null 2>&1 || true

# ---- 2. the model -------------------------------------------------------------
say "2/3 the model: fitted viewpoints"
t0=$(now)
spool=""
for d in "$OUT"/scan/*/; do
    [ -d "$d/fit" ] && [ -n "$(find "$d/fit" -name alpha.exr 2>/dev/null | head -n 1)" ] && spool=${d%/}
done
if [ -n "$spool" ]; then
    model_note="the scan's own fits (scannerd's worker pool) in \`$spool/fit\`"
else
    spool=$OUT/model
    npos=$(jq .turntable.positions "$PLAN")
    sh tests/integration/render_spool.sh --out "$spool" --scene beer --size "$SIZE" --positions "$npos" \
        --step "$(jq .turntable.step_deg "$PLAN")" --cache "$cache" --plan "$PLAN"
    model_note="scanfit on capture sets of the virtual rig ($npos positions x 6 cameras), \`$spool\`"
fi
t_model=$(( $(now) - t0 ))

# ---- 3. hull, orbit, renders against truth ------------------------------------
say "3/3 the opacity hull, the orbits, the report"
t0=$(now)
if [ "$spool" != "$OUT/model" ] && [ -s "$spool/model/hull.bin" ]; then
    # scannerd builds the hull itself once the last silhouette is in
    echo "built by scannerd when the last silhouette was in" > "$OUT/hull.log"
else
    "$ren" hull "$spool" >"$OUT/hull.log" 2>&1 || { cat "$OUT/hull.log"; exit 1; }
fi
t_hull=$(( $(now) - t0 ))
rm -f "$OUT/render/orbit-times" "$OUT/render/psnr.dat"
for e in $envs; do
    t0=$(now)
    d=$OUT/render/orbit-$e
    rm -f "$d"/frame-*
    "$ren" orbit "$spool" --envmap "$OUT/env/$e.exr" --frames "$FRAMES" --size "$FRAME" --exr \
        --out "$d" >"$d.log" 2>&1 || { cat "$d.log"; exit 1; }
    echo "$e $(( $(now) - t0 ))" >>"$OUT/render/orbit-times"
done
bg_rc=0
wait "$bg_pid" || bg_rc=$?
bg_pid=""
[ $bg_rc = 0 ] || { say "the truth renders or the scenes failed (see $OUT/background.log)"; cat "$OUT/background.log"; exit 1; }
t0=$(now)
for e in $envs; do
    d=$OUT/render/orbit-$e
    f=0
    while [ $f -lt "$FRAMES" ]; do
        n=$(printf '%04d' $f)
        az=$(frame_az $f)
        "$sim" compare "$d/frame-$n.exr" "$d/truth-$n.exr" --box "$d/alpha-$n.exr" >"$d/cmp-$n" ||
            { cat "$d/cmp-$n"; exit 1; }
        "$sim" tonemap "$d/frame-$n.exr" "$d/frame-$n.png"
        echo "$e $f $az $(sed -n 's/.*psnr_db \([^ ]*\).*ssim \([^ ]*\).*/\1 \2/p' "$d/cmp-$n")" \
            >>"$OUT/render/psnr.dat"
        f=$((f + 1))
    done
done
t_cmp=$(( $(now) - t0 ))
# the calibrated rig beside the true rig (issue 15; tests/demo_rigcmp.sh says what it covers):
# four viewpoints re-shot and merged with each rig, fitted, and the orbits again with the
# true rig's geometry; DEMO_SKIP_RIGCMP=1 leaves it out
rigcmp_note=""
t_rigcmp=0
if [ "$scan_rig" != etc/rig-sim.json ] && [ "$spool" != "$OUT/model" ] && [ "${DEMO_SKIP_RIGCMP:-0}" != 1 ]; then
    say "the calibrated rig beside the true rig (tests/demo_rigcmp.sh)"
    t0=$(now)
    bd_cmp=$OUT/env/bands.exr
    [ -f "$OUT/env/city.exr" ] && bd_cmp=$OUT/env/city.exr
    if sh tests/demo_rigcmp.sh --spool "$spool" --cal "$scan_rig" --out "$OUT/rigcmp" --size "$SIZE" \
        --render "$OUT/render" --env-dir "$OUT/env" --frames "$FRAMES" --frame-size "$FRAME" --envs "$(echo $envs)" \
        --plan "$PLAN" --backdrop "$bd_cmp" --cache "$cache" >"$OUT/rigcmp.log" 2>&1; then
        rigcmp_note=ok
    else
        rigcmp_note="tests/demo_rigcmp.sh failed: $(tail -n 1 "$OUT/rigcmp.log")"
    fi
    t_rigcmp=$(( $(now) - t0 ))
fi
# the per-frame PSNR plot (gnuplot) and the orbits, render beside truth, as one animated PNG (ffmpeg)
plot_note="no plot (gnuplot missing)"
if command -v gnuplot >/dev/null 2>&1 && [ -s "$OUT/render/psnr.dat" ]; then
    {
        echo "set terminal pngcairo size 900,420 font ',11'"
        echo "set output '$OUT/render/psnr.png'"
        echo "set title 'beer glass, $FRAMES-frame orbit (elevation 15 deg): render against scansim truth-render'"
        echo "set xlabel 'orbit azimuth (deg)'; set ylabel 'PSNR over the object box (dB)'; set grid"
        echo "set key outside right"
        printf 'plot'
        sep=""
        for e in $envs; do
            printf "%s '%s' using 3:(strcol(1) eq '%s' ? \$4 : 1/0) with linespoints title '%s'" "$sep" \
                "$OUT/render/psnr.dat" "$e" "$e"
            sep=","
        done
        echo
    } >"$OUT/render/psnr.gp.tmp"
    mv "$OUT/render/psnr.gp.tmp" "$OUT/render/psnr.gp"
    gnuplot "$OUT/render/psnr.gp" >"$OUT/render/psnr.log" 2>&1 && plot_note="\`render/psnr.png\`" ||
        plot_note="gnuplot failed: $(tail -n 1 "$OUT/render/psnr.log")"
fi
anim_note="no animation (ffmpeg missing)"
if command -v ffmpeg >/dev/null 2>&1 && [ -n "$envs" ]; then
    set --
    filt="" rows="" k=0
    for e in $envs; do
        set -- "$@" -framerate 6 -i "$OUT/render/orbit-$e/frame-%04d.png" -framerate 6 -i "$OUT/render/orbit-$e/truth-%04d.png"
        filt="$filt[$((2 * k))][$((2 * k + 1))]hstack[r$k];"
        rows="$rows[r$k]"
        k=$((k + 1))
    done
    if [ $k -gt 1 ]; then filt="$filt${rows}vstack=inputs=$k[v]"; else filt="${filt%;}"; filt=$(echo "$filt" | sed 's/\[r0\]$/[v]/'); fi
    ffmpeg -y -loglevel error "$@" -filter_complex "$filt" -map '[v]' -plays 0 -f apng "$OUT/render/orbit.png" \
        >"$OUT/render/ffmpeg.log" 2>&1 && anim_note="\`render/orbit.png\` (animated PNG; render left, truth right)" ||
        anim_note="ffmpeg failed: $(tail -n 1 "$OUT/render/ffmpeg.log")"
fi
# the light accounting of one view: the captured viewpoint p0 c0 in the first environment
acc_env=$(echo $envs | cut -d' ' -f1)
t0=$(now)
acc_note="no light accounting"
if [ -n "$acc_env" ] && [ -x "$BUILD/bench/bench_render" ]; then
    "$BUILD/bench/bench_render" --account-spool "$spool" --scene beer --env "$acc_env" --views 0 \
        >"$OUT/render/accounting.md" 2>"$OUT/render/accounting.log" && acc_note="ok" ||
        acc_note="bench_render --account-spool failed: $(tail -n 1 "$OUT/render/accounting.md")"
fi
t_acc=$(( $(now) - t0 ))

# ---- the report ---------------------------------------------------------------
t_total=$(( $(now) - t_start ))
# per environment: mean, min and max PSNR over the orbit's frames
psnr_rows=""
[ -s "$OUT/render/psnr.dat" ] && psnr_rows=$(awk '{ n[$1]++; s[$1] += $4; q[$1] += $5
    if (!($1 in lo) || $4 < lo[$1]) lo[$1] = $4; if (!($1 in hi) || $4 > hi[$1]) hi[$1] = $4 }
    END { for (e in n) printf "| %s | %d | %.2f | %.2f | %.2f | %.4f |\n", e, n[e], s[e] / n[e], lo[e], hi[e], q[e] / n[e] }' \
    "$OUT/render/psnr.dat" | sort)
{
    echo "# vitrine demo"
    echo
    echo "$(date -u '+%Y-%m-%d %H:%M UTC'), $t_total s in all; camera images $SIZE, renders $FRAME."
    echo
    echo "- plan: \`$PLAN\`: $(jq -r '"\(.turntable.positions) turntable positions \(.turntable.step_deg) deg apart, \(.reflectance.rotations) light-arc rotations x \(.reflectance.lights | length) lights, envmatte sweeps (\([.envmatte.sweeps[].count] | add) stripes) on the back monitor for cameras \(.envmatte.monitors.back) and the bottom monitor for cameras \(.envmatte.monitors.bottom)"' "$PLAN")"
    echo "- calibration (issue 15): $cal_note"
    echo "- scan: $scan_note"
    echo "- model: $model_note ($t_model s)"
    echo "- opacity hull: \`$spool/model/hull.bin\` in $t_hull s ($(tail -n 1 "$OUT/hull.log"))"
    if [ -f "$OUT/render/orbit-times" ]; then
        while read -r e t; do
            echo "- orbit in $e: $FRAMES frames in $t s, \`$OUT/render/orbit-$e/\`"
        done <"$OUT/render/orbit-times"
    fi
    echo "- truth of every frame (scansim truth-render, 16 spp; in the background during the scan): $(cat "$OUT/render/truth-time") s; comparisons: $t_cmp s"
    echo "- PSNR plot: $plot_note; animation: $anim_note"
    echo
    if [ -n "$psnr_rows" ]; then
        echo "## The orbit against the ray-traced truth (PSNR over the object box, DESIGN §9)"
        echo
        echo "Orbit at elevation 15 deg, 650 mm, azimuth -90 deg + 360 deg k / $FRAMES; the rig's cameras sit at"
        echo "elevations 0 to 50 deg and the plan turns the object in $(jq .turntable.step_deg "$PLAN") deg steps, so most frames are novel views."
        echo
        echo "| environment | frames | mean PSNR dB | min | max | mean SSIM |"
        echo "|---|---:|---:|---:|---:|---:|"
        echo "$psnr_rows"
        echo
        echo "Per frame: \`$OUT/render/psnr.dat\` (environment, frame, azimuth, PSNR dB, SSIM)."
        echo
    fi
    if [ -n "$judge_note" ] && [ -s "$CAL/judge.md" ]; then
        echo "## Calibration against the true rig (the demo's small set: $CALIB_OPTS)"
        echo
        echo "scanfit calibrate from \`etc/rig-nominal.json\`, judged by \`scansim calib-judge\` against issue 15's"
        echo "targets (set for the full-size session; \`sh tests/bench/bench_calib_chain.sh\` prints that one): $judge_note."
        echo
        grep '^|' "$CAL/judge.md"
        echo
    fi
    if [ "$rigcmp_note" = ok ]; then
        echo "## Downstream: the calibrated rig beside the true rig ($t_rigcmp s)"
        echo
        echo "Alpha IoU and envmatte composite PSNR (backdrop $(basename "$bd_cmp" .exr)) at four viewpoints, each re-shot by"
        echo "\`scansim capture-set\` and HDR-merged with the calibrated rig's response and noise and with the true"
        echo "rig's (the same sensor draws; the fits read the rig through the merge only), fitted by scanfit."
        echo "Render PSNR: the scan's spool rendered again with the true rig.json (hull rebuilt with the true"
        echo "cameras; the renderer's monitors and lights) beside the orbits above: the rig's geometry in the render"
        echo "(the fits are the calibrated merge's). Two whole scans: \`sh tests/bench/bench_calib_downstream.sh\`."
        echo
        grep -v '^Per viewpoint' "$OUT/rigcmp/table.md"
        echo
        grep '^Per viewpoint' "$OUT/rigcmp/table.md"
        echo
    elif [ -n "$rigcmp_note" ]; then
        echo "Calibrated rig beside the true rig: $rigcmp_note"
        echo
    fi
    if [ -f "$BUILD/bench/calib-downstream.md" ]; then
        echo "## Downstream: calibrated rig against the true rig (from the last \`sh tests/bench/bench_calib_downstream.sh\`)"
        echo
        cat "$BUILD/bench/calib-downstream.md"
        echo
    fi
    if [ "$acc_note" = ok ]; then
        echo "## Light accounting of one view ($t_acc s)"
        echo
        echo "Where the truth's light comes from, part by part of the map (render/coverage.h: the back"
        echo "monitor's solid angle, the bottom monitor's, the light arc's cells, and none), and the render's"
        echo "terms in each part (bench_render --account-spool; README \"Light accounting\")."
        echo
        grep '^|' "$OUT/render/accounting.md"
        echo
    else
        echo "Light accounting: $acc_note"
        echo
    fi
    echo "## Every scene through the virtual rig (camera 0, turntable 0°, $SCENE_SIZE, plan \`$SCENE_PLAN\`)"
    echo
    echo "| scene | images | seconds | previews |"
    echo "|---|---:|---:|---|"
    while read -r s n t; do
        echo "| $s | $n | $t | \`$OUT/scenes/$s/previews/\` |"
    done <"$OUT/scenes/rows"
    echo
    if [ -f "$BUILD/bench/results.md" ]; then
        echo "## Speed against error (from the last \`make bench\`, $BUILD/bench/results.md)"
        echo
        cat "$BUILD/bench/results.md"
    else
        echo "Speed-against-error tables: run \`make bench\` (they are then included here)."
    fi
} >"$md"

{
    echo "<!doctype html><meta charset=utf-8><title>vitrine demo</title>"
    echo "<style>body{font:14px sans-serif;max-width:1100px;margin:2em auto}img{image-rendering:pixelated;margin:1px}table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:2px 6px}pre{background:#f4f4f4;padding:8px;overflow:auto}</style>"
    echo "<h1>vitrine demo</h1>"
    if [ -f "$OUT/render/orbit.png" ]; then
        echo "<h2>The beer glass orbiting in $(echo $envs | sed 's/ /, /g'): render | ray-traced truth</h2>"
        echo "<p><img src=\"render/orbit.png\" width=512 alt=\"animated orbit: render left, truth right\"></p>"
    fi
    [ -f "$OUT/render/psnr.png" ] && echo "<h2>PSNR of every frame</h2><p><img src=\"render/psnr.png\"></p>"
    echo "<pre>"
    sed 's/&/\&amp;/g; s/</\&lt;/g' "$md"
    echo "</pre>"
    for e in $envs; do
        echo "<h2>Every frame in $e: render above, truth below</h2><p>"
        for f in "$OUT/render/orbit-$e"/frame-*.png; do
            echo "<img src=\"render/orbit-$e/$(basename "$f")\" width=80>"
        done
        echo "<br>"
        for f in "$OUT/render/orbit-$e"/truth-*.png; do
            echo "<img src=\"render/orbit-$e/$(basename "$f")\" width=80>"
        done
        echo "</p>"
    done
    echo "<h2>The virtual rig: previews (diagonal sweep, sinusoid backdrop)</h2>"
    for s in $scenes; do
        echo "<p>$s<br><img src=\"scenes/$s/previews/sweep-d-004.png\" width=320><img src=\"scenes/$s/previews/backdrop-0.png\" width=320></p>"
    done
} >"$html"

echo
sed -n '1,60p' "$md"
echo
say "report: $html"
