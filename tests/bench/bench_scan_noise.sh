#!/bin/sh
# Rig time against radiance error through the daemon (issue 16): a plan
# scanned twice by scannerd on `scansim serve` with the sensor's noise on
# (tests/bench/bench_scan.sh), exposure "fixed" and "adaptive" (the rest of
# the plan unchanged), then
#  - the rig's waits per position and step kind of both (bench_scan's table;
#    adaptive meters from the previous position, so position 0 shoots the
#    whole bracket) and the plan's total in hours: fixed positions x the
#    fixed waits, adaptive position 0 fixed + the others at the last
#    position's waits;
#  - the merged captures of the last position against the true radiance of
#    the same steps (scansim capture-set --noiseless of the same scene,
#    camera, angle, size and rays): rel RMS and nRMSE per step kind (bench_fit
#    radiance: truth >= 1 % of the frame's brightest and >= 1e-3, pixels the
#    full bracket does not flag saturated), camera 0 (back sweeps, lights)
#    and camera 4 (bottom sweeps), every BENCH_EVERY-th step.
#   sh tests/bench/bench_scan_noise.sh [PLAN]   (default etc/plans/paper.json)
#   The plan's exposure target is kept: e.g. the equal-error chooser with
#   jq '.exposure.vs_fixed = 1 | .exposure.mask_frac = 0.01 | .exposure.mask_min = 0.001'
#   (no pixel that matters to the error below noisier than the whole bracket).
#   Both scans publish each step's patterns during the last exposure before it
#   (scannerd.conf publish_ahead; VT_BENCH_PUBLISH_AHEAD=no for the old order):
#   the latency hidden and the steps shot again after an overlap are printed.
#   VT_BENCH_SIZE (160x120), VT_BENCH_SCALE (0.1), VT_BENCH_POSITIONS (2),
#   BENCH_EVERY (5); the scene is bench_scan's (beer, 4 rays a pixel).
set -u
BUILD=${BUILD:-build}
PLAN=${1:-etc/plans/paper.json}
SIZE=${VT_BENCH_SIZE:-160x120}
POS=${VT_BENCH_POSITIONS:-2}
EVERY=${BENCH_EVERY:-5}
[ -f "$PLAN" ] || { echo "bench_scan_noise: no plan $PLAN"; exit 2; }
[ "$POS" -ge 2 ] 2>/dev/null || { echo "bench_scan_noise: VT_BENCH_POSITIONS >= 2 (adaptive meters from the position before)"; exit 2; }
out=$(mktemp -d "${TMPDIR:-/tmp}/vt-bench_scan_noise-XXXXXX")
trap 'rm -rf "$out"' EXIT
trap 'exit 1' INT TERM
jq '.name = "fixed" | .exposure.mode = "fixed"' "$PLAN" > "$out/fixed.json" &&
jq '.name = "adaptive" | .exposure.mode = "adaptive"' "$PLAN" > "$out/adaptive.json" || exit 1
echo "## Fixed against adaptive exposure through scannerd: $(jq -r .name "$PLAN") plan, $SIZE, $POS positions, noise on, time scale ${VT_BENCH_SCALE:-0.1}"
for m in fixed adaptive; do
    VT_CACHE=$out/cache VT_BENCH_PLAN=$out/$m.json VT_BENCH_SIZE=$SIZE VT_BENCH_POSITIONS=$POS \
        VT_BENCH_NOISE=1 VT_BENCH_SCALE=${VT_BENCH_SCALE:-0.1} VT_BENCH_SPOOL_OUT=$out/spool-$m \
        BUILD=$BUILD sh tests/bench/bench_scan.sh > "$out/$m.txt" 2>&1 ||
        { echo "bench_scan_noise: the $m scan failed:"; tail -20 "$out/$m.txt"; exit 1; }
    echo
    sed -n '/^rig waits per position/,/per position\*\*/p' "$out/$m.txt"
    grep "^| [a-z]* | $SIZE" "$out/$m.txt" | sed 's/^/scan: /'
    # publish ahead (scannerd.conf publish_ahead): the latency hidden, the steps shot again
    # after an overlap, and the simulator's own count of frames that saw the rig change
    grep '^published ahead\|^(the .* shot again' "$out/$m.txt"
    grep '^scansim: camera' "$out/$m.txt" | awk '{ n += $(NF - 5) } END { printf "scansim: %d frames exposed while the rig changed (all cameras)\n", n }'
done
last=$((POS - 1))
tot() { sed -n 's/^| \*\*per position\*\* | [0-9]* | //p' "$out/$1.txt" | tr -d '*' | tr '|' ' '; }
npos=$(jq .turntable.positions "$PLAN")
echo
# both at the last position (the object's move before it counted); the plan's total:
# position 0 (no move before it; adaptive shoots the whole bracket there) + the others
tot fixed | awk -v a="$(tot adaptive)" -v n="$npos" '{
    f0 = $1; f = $NF; split(a, s, " "); ad = s[length(s)]
    printf "per position: fixed %.1f s, adaptive %.1f s (the last position; %.1f %% less)\n", f, ad, 100 * (1 - ad / f)
    printf "%d positions: fixed %.2f h, adaptive %.2f h (position 0 with the whole bracket); paper: 47.8 h\n", n, (f0 + (n - 1) * f) / 3600, (f0 + (n - 1) * ad) / 3600 }'

# the true radiance of the last position's steps
tt=$(jq --argjson p "$last" '.turntable.start_deg + $p * .turntable.step_deg' "$PLAN")
for c in 0 4; do
    "$BUILD/bin/scansim" capture-set --scene beer --camera $c --turntable-deg "$tt" --size "$SIZE" \
        --spp 4 --spp-edge 4 --plan "$out/fixed.json" --out "$out/truth-c$c" --noiseless \
        --cache "$out/cache" --no-reference >/dev/null 2>>"$out/truth.log" ||
        { echo "bench_scan_noise: truth for camera $c failed"; tail -3 "$out/truth.log"; exit 1; }
done
p=$(printf "p%03d" "$last")
echo
echo "radiance against truth, position $last, every $EVERY-th step (camera 0; bottom sweeps camera 4):"
echo
echo "| kind | captures | fixed rel RMS | adaptive rel RMS | ratio | fixed nRMSE | adaptive nRMSE | ratio |"
echo "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"
for kind in sweep-back sweep-bottom light; do
    case $kind in sweep-back) c=0; pat='sweep-*' ;; sweep-bottom) c=4; pat='bottom-sweep-*' ;; light) c=0; pat='light-*' ;; esac
    i=0
    for f in "$out/spool-fixed/captures/$p/c$c"/$pat; do
        [ -f "$f" ] || continue
        i=$((i + 1)); [ $((i % EVERY)) -eq 1 ] || [ "$EVERY" -eq 1 ] || continue
        s=$(basename "$f")
        "$BUILD/bench/bench_fit" radiance "$out/truth-c$c/$s" "$f" "$out/spool-adaptive/captures/$p/c$c/$s" || exit 1
    done | awk -v k="$kind" '{ r[$2] += $3; n[$2] += $4; d[$2] += $5; t[$2] += $6; if ($2 == 0) m++ }
        END { if (!m) { printf "| %s | 0 | | | | | | |\n", k; exit }
              a = sqrt(r[0] / n[0]); b = sqrt(r[1] / n[1]); x = sqrt(d[0] / t[0]); y = sqrt(d[1] / t[1])
              printf "| %s | %d | %.4f | %.4f | %.2f | %.4f | %.4f | %.2f |\n", k, m, a, b, b / a, x, y, y / x }'
done
