#!/bin/sh
# make demo — the main job (README):
#   1. the simulated scan: scansim serve + scannerd in a private network
#      namespace, the demo plan on the beer glass, `scanctl watch` showing
#      progress (tests/demo_scan.sh); the spool stays in out/demo/scan/;
#   2. the model: every viewpoint fitted (alpha, environment matte, PCA) — by
#      the daemon's worker pool when the scan spool has them, otherwise by
#      scanfit on a spool laid out from the simulator (tests/integration/render_spool.sh);
#   3. the opacity hull, an 8-frame orbit of the beer glass in two real CC0
#      environments (npm @pmndrs/assets, `make probes`), and renders beside
#      the ray-traced truth with difference images;
#   4. every standard scene through the virtual rig (capture set + truth +
#      previews), and out/demo/report.html + report.md with the figures.
# DEMO_SIZE (160x120), DEMO_FRAME (256x256) and DEMO_SKIP_SCAN=1 adjust it.
set -eu
BUILD=${BUILD:-build}
OUT=${DEMO_OUT:-out/demo}
SIZE=${DEMO_SIZE:-160x120}
FRAME=${DEMO_FRAME:-256x256}
PLAN=etc/plans/demo.json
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

# ---- 1. the scan --------------------------------------------------------------
scan_note="skipped (DEMO_SKIP_SCAN=1)"
if [ "${DEMO_SKIP_SCAN:-0}" != 1 ]; then
    say "1/4 the simulated scan (scansim serve + scannerd + scanctl watch)"
    t0=$(now)
    if VT_DEMO_OUT=$OUT/scan VT_TEST_SIZE=$SIZE sh tests/demo_scan.sh; then
        n=$(find "$OUT/scan" -name '*.exr' -path '*captures*' ! -name '*-ref.exr' | wc -l)
        scan_note="completed in $(( $(now) - t0 )) s: $n HDR captures in \`$OUT/scan\`"
    else
        scan_note="FAILED after $(( $(now) - t0 )) s (see the output above)"
        say "the scan failed; going on with the simulator's own capture sets"
    fi
fi

# ---- 2. the model -------------------------------------------------------------
say "2/4 the model: fitted viewpoints"
t0=$(now)
spool=""
for d in "$OUT"/scan/*/; do
    [ -d "$d/fit" ] && [ -n "$(find "$d/fit" -name alpha.exr 2>/dev/null | head -n 1)" ] && spool=${d%/}
done
if [ -n "$spool" ]; then
    model_note="the scan's own fits (scannerd's worker pool) in \`$spool/fit\`"
else
    spool=$OUT/model
    sh tests/integration/render_spool.sh --out "$spool" --scene beer --size "$SIZE" --positions 4 \
        --step 90 --cache "$cache"
    model_note="scanfit on capture sets of the virtual rig (4 positions x 6 cameras), \`$spool\`"
fi
t_model=$(( $(now) - t0 ))

# ---- 3. hull, orbit, renders against truth ------------------------------------
say "3/4 the opacity hull and renders"
sh tests/fetch-probes.sh >/dev/null 2>&1 || true
t0=$(now)
if [ "$spool" != "$OUT/model" ] && [ -s "$spool/model/hull.bin" ]; then
    # scannerd builds the hull itself once the last silhouette is in
    echo "built by scannerd when the last silhouette was in" > "$OUT/hull.log"
else
    "$ren" hull "$spool" >"$OUT/hull.log" 2>&1 || { cat "$OUT/hull.log"; exit 1; }
fi
t_hull=$(( $(now) - t0 ))
renders=""
envs=""
for e in city sunset; do
    [ -f .cache/probes/$e.exr ] && envs="$envs $e"
done
[ -n "$envs" ] || say "no light probes (npm unreachable?): renders skipped"
mkdir -p "$OUT/render"
rm -f "$OUT/render/orbit-times"
for e in $envs; do
    t0=$(now)
    "$ren" orbit "$spool" --envmap .cache/probes/$e.exr --frames 8 --size "$FRAME" \
        --out "$OUT/render/orbit-$e" >"$OUT/render/orbit-$e.log" 2>&1 || { cat "$OUT/render/orbit-$e.log"; exit 1; }
    t_orbit=$(( $(now) - t0 ))
    for az in -90 -45 0; do
        tag=$e-az$az
        "$ren" image "$spool" --envmap .cache/probes/$e.exr --orbit "$az,15,650" --size "$FRAME" \
            --out "$OUT/render/$tag.exr" >/dev/null 2>&1
        "$sim" truth-render --scene beer --envmap .cache/probes/$e.exr --orbit "$az,15,650" --size "$FRAME" \
            --spp 16 --out "$OUT/render/$tag-truth.exr" >/dev/null 2>&1
        "$sim" compare "$OUT/render/$tag.exr" "$OUT/render/$tag-truth.exr" --diff "$OUT/render/$tag-diff.png" \
            >"$OUT/render/$tag.cmp"
        for f in "$tag" "$tag-truth"; do
            "$sim" tonemap "$OUT/render/$f.exr" "$OUT/render/$f.png"
        done
        renders="$renders $tag"
    done
    echo "$e $t_orbit" >>"$OUT/render/orbit-times"
done

# ---- 4. every scene through the virtual rig ----------------------------------
say "4/4 every standard scene through the virtual rig"
scene_rows=""
mkdir -p "$OUT/scenes"
for s in $scenes; do
    d=$OUT/scenes/$s
    t0=$(now)
    "$sim" capture-set --scene "$s" --camera 0 --turntable-deg 0 --plan "$PLAN" --size "$SIZE" \
        --cache "$cache" --out "$d/captures" --preview "$d/previews" >"$d.log" 2>&1 ||
        { cat "$d.log"; exit 1; }
    "$sim" truth --scene "$s" --camera 0 --turntable-deg 0 --plan "$PLAN" --size "$SIZE" \
        --cache "$cache" --out "$d/truth" >>"$d.log" 2>&1 || { cat "$d.log"; exit 1; }
    n=$(grep -c '"kind"' "$d/captures/captures.json")
    scene_rows="$scene_rows$s $n $(( $(now) - t0 ))
"
done

# ---- the report ---------------------------------------------------------------
t_total=$(( $(now) - t_start ))
{
    echo "# vitrine demo"
    echo
    echo "$(date -u '+%Y-%m-%d %H:%M UTC'), $t_total s in all; camera images $SIZE, renders $FRAME."
    echo
    echo "- scan: $scan_note"
    echo "- model: $model_note ($t_model s)"
    echo "- opacity hull: \`$spool/model/hull.bin\` in $t_hull s ($(tail -n 1 "$OUT/hull.log"))"
    if [ -f "$OUT/render/orbit-times" ]; then
        while read -r e t; do
            echo "- orbit in $e: 8 frames in $t s, \`$OUT/render/orbit-$e/\`"
        done <"$OUT/render/orbit-times"
    fi
    echo
    if [ -n "$renders" ]; then
        echo "## Renders against the ray-traced truth (whole frame, DESIGN §9 PSNR)"
        echo
        echo "| environment, view | PSNR dB | SSIM |"
        echo "|---|---:|---:|"
        for t in $renders; do
            p=$(sed -n 's/.*psnr_db \([^ ]*\).*/\1/p' "$OUT/render/$t.cmp")
            q=$(sed -n 's/.*ssim \([^ ]*\).*/\1/p' "$OUT/render/$t.cmp")
            echo "| $t | $p | $q |"
        done
        echo
    fi
    echo "## Every scene through the virtual rig (camera 0, turntable 0°)"
    echo
    echo "| scene | images | seconds | previews |"
    echo "|---|---:|---:|---|"
    printf '%s' "$scene_rows" | while read -r s n t; do
        echo "| $s | $n | $t | \`$OUT/scenes/$s/previews/\` |"
    done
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
    echo "<style>body{font:14px sans-serif;max-width:1100px;margin:2em auto}img{image-rendering:pixelated;margin:2px}table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:2px 6px}pre{background:#f4f4f4;padding:8px;overflow:auto}</style>"
    echo "<h1>vitrine demo</h1><pre>"
    sed 's/&/\&amp;/g; s/</\&lt;/g' "$md"
    echo "</pre>"
    for e in $envs; do
        echo "<h2>Orbit of the beer glass in $e</h2><p>"
        for f in "$OUT/render/orbit-$e"/frame-*.png; do
            echo "<img src=\"render/orbit-$e/$(basename "$f")\" width=192>"
        done
        echo "</p>"
    done
    if [ -n "$renders" ]; then
        echo "<h2>Render | ray-traced truth | difference ×10</h2>"
        for t in $renders; do
            [ -f "$OUT/render/$t.png" ] || continue
            echo "<p>$t<br><img src=\"render/$t.png\" width=256><img src=\"render/$t-truth.png\" width=256><img src=\"render/$t-diff.png\" width=256></p>"
        done
    fi
    echo "<h2>The virtual rig: previews (diagonal sweep, sinusoid backdrop)</h2>"
    for s in $scenes; do
        echo "<p>$s<br><img src=\"scenes/$s/previews/sweep-d-004.png\" width=320><img src=\"scenes/$s/previews/backdrop-0.png\" width=320></p>"
    done
} >"$html"

echo
cat "$md" | sed -n '1,40p'
echo
say "report: $html"
