#!/bin/sh
# make demo — the main job (README). Today: every standard scene through the
# virtual rig — a capture set for one viewpoint of the demo plan, its truth,
# previews — then, where the stages exist, the fits and their errors, into
# out/demo/ with a summary (out/demo/report.md) printed at the end.
set -eu
BUILD=${BUILD:-build}
OUT=${DEMO_OUT:-out/demo}
SIZE=${DEMO_SIZE:-160x120}
PLAN=${DEMO_PLAN:-etc/plans/demo.json}
sim=$BUILD/bin/scansim
fit=$BUILD/bin/scanfit
scenes="glass-sphere mirror-ball wine-glass beer mug frosted"
mkdir -p "$OUT"
report=$OUT/report.md
start=$(date +%s)
{
    echo "# vitrine demo — $(date -u '+%Y-%m-%d %H:%M UTC')"
    echo
    echo "Plan \`$PLAN\`, camera 0 (horizontal, facing the back monitor) at turntable 0°, $SIZE pixels."
    echo
    echo "| scene | capture set | images | seconds | preview (diagonal sweep) | preview (sinusoid backdrop) |"
    echo "|---|---|---:|---:|---|---|"
} >"$report"
for s in $scenes; do
    d=$OUT/$s
    t0=$(date +%s)
    echo "vitrine demo: $s: tracing the virtual rig and writing a capture set"
    "$sim" capture-set --scene "$s" --camera 0 --turntable-deg 0 --plan "$PLAN" --size "$SIZE" \
        --cache "$OUT/.cache" --out "$d/captures" --preview "$d/previews" >"$d.log" 2>&1 ||
        { cat "$d.log"; exit 1; }
    "$sim" truth --scene "$s" --camera 0 --turntable-deg 0 --plan "$PLAN" --size "$SIZE" \
        --cache "$OUT/.cache" --out "$d/truth" >>"$d.log" 2>&1 || { cat "$d.log"; exit 1; }
    n=$(grep -c '"kind"' "$d/captures/captures.json")
    sweep=$(ls "$d/previews"/sweep-d-*.png | sed -n '5p')
    echo "| $s | \`$d/captures\` | $n | $(( $(date +%s) - t0 )) | \`$sweep\` | \`$d/previews/backdrop-0.png\` |" >>"$report"
done
if [ -x "$fit" ]; then
    {
        echo
        echo "## Fits of these capture sets (scanfit)"
        echo
    } >>"$report"
    for s in $scenes; do
        d=$OUT/$s
        for stage in alpha envmatte pca; do
            if "$fit" "$stage" "$d/captures" --out "$d/fit" >"$d/fit-$stage.log" 2>&1; then
                echo "- $s $stage: \`$d/fit\` ($(tail -n 1 "$d/fit-$stage.log"))" >>"$report"
            else
                echo "- $s $stage: failed: $(tail -n 1 "$d/fit-$stage.log")" >>"$report"
            fi
        done
    done
fi
echo >>"$report"
echo "Total $(( $(date +%s) - start )) s." >>"$report"
echo
cat "$report"
