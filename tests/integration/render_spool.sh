#!/bin/sh
# Lay out a scan spool (DESIGN §3) from the simulator, for the renderer's tests
# and bench, until scannerd fills spools itself:
#   SPOOL/rig.json, SPOOL/plan.json, SPOOL/captures/pPPP/cC/ (scansim capture-set),
#   SPOOL/fit/pPPP/cC/ (scanfit all: alpha.exr, fg.exr, envmatte.exr, pca.bin).
#
#   sh tests/integration/render_spool.sh --out SPOOL [--scene glass-sphere] [--size 80x60]
#        [--positions 4] [--step 90] [--cameras "0 1 2 3 4 5"] [--cache DIR] [--skip "p:c ..."]
#        [--rotations N] [--plan FILE] [--env-monitors JSON] [--captures-only]
#
# --captures-only lays out the captures without fitting them (the spool the job
# list and the Slurm arrays start from, workers/joblist.h).
# The plan is etc/plans/demo.json (or --plan FILE) with the turntable set; --env-monitors
# sets the envmatte cameras per monitor (lib/plan.h "monitors", e.g.
# '{"back": [0, 4, 5], "bottom": [4, 5]}': cameras 4 and 5 also sweep the bottom
# monitor, fitted into envmatte-bottom.exr; the envmatte "cameras" become the
# union of the lists, so '{"back": [0, 1, 2, 3, 4, 5], ...}' sweeps every camera); --rotations sets the
# light arc's rotations (the demo plan's 3 sample only 72 degrees of azimuth;
# the paper's 11 x 24 degrees cover the upper hemisphere but for the back).
# --skip leaves viewpoints out (a spool with missing viewpoints). Runs on one
# spool take turns (flock on SPOOL/.render_spool.lock). Run with no
# arguments (as tests/run-tests.sh does) it builds a tiny spool in a temporary
# folder and checks its layout.
set -u
BUILD=${BUILD:-build}
scene=glass-sphere size=80x60 positions=4 step=90 cameras="0 1 2 3 4 5" out="" cache="" skip=""
rotations="" plan=etc/plans/demo.json envmon="" do_fit=1
selftest=0
[ $# -eq 0 ] && selftest=1
while [ $# -gt 0 ]; do
    case $1 in
    --out) out=$2; shift 2 ;;
    --scene) scene=$2; shift 2 ;;
    --size) size=$2; shift 2 ;;
    --positions) positions=$2; shift 2 ;;
    --step) step=$2; shift 2 ;;
    --cameras) cameras=$2; shift 2 ;;
    --cache) cache=$2; shift 2 ;;
    --skip) skip=$2; shift 2 ;;
    --rotations) rotations=$2; shift 2 ;;
    --plan) plan=$2; shift 2 ;;
    --env-monitors) envmon=$2; shift 2 ;;
    --captures-only) do_fit=0; shift ;;
    *) echo "render_spool: unknown option $1" >&2; exit 2 ;;
    esac
done
if [ $selftest = 1 ]; then
    tmp=$(mktemp -d "${TMPDIR:-/tmp}/vt-render-spool-XXXXXX")
    trap 'rm -rf "$tmp"' EXIT
    out=$tmp/spool positions=1 cameras="0 1 4" size=40x30 cache=$tmp/cache
    envmon='{"back": [0, 4, 5], "bottom": [4, 5]}'
fi
[ -n "$out" ] || { echo "render_spool: --out SPOOL is required" >&2; exit 2; }
[ -n "$cache" ] || cache=$out/.cache
for b in scansim scanfit; do
    i=0
    while [ ! -x "$BUILD/bin/$b" ] && [ $i -lt 60 ]; do sleep 1; i=$((i + 1)); done # being relinked
    [ -x "$BUILD/bin/$b" ] || { echo "render_spool: $BUILD/bin/$b is not built" >&2; exit 1; }
done
# A tool being relinked by a parallel `make` cannot be executed for a moment
# (exit 126/127): try such a call again, for at most a minute.
tool() {
    i=0
    while :; do
        "$@"
        rc=$?
        if [ $rc -ne 126 ] && [ $rc -ne 127 ] || [ $i -ge 60 ]; then return $rc; fi
        i=$((i + 1))
        sleep 1
    done
}
mkdir -p "$out/model" "$cache" || exit 1
# one run a spool at a time: a second run (two benches started on one spool)
# waits, then finds the viewpoints done and skips them
if command -v flock >/dev/null 2>&1; then
    exec 8>"$out/.render_spool.lock"
    if ! flock -n 8; then
        echo "render_spool: waiting for another run on $out" >&2
        flock -w 7200 8 || { echo "render_spool: $out still locked by another run after 2 h" >&2; exit 1; }
    fi
fi
cp etc/rig-sim.json "$out/rig.json" || exit 1
sed "s/\"turntable\": {[^}]*}/\"turntable\": {\"positions\": $positions, \"start_deg\": 0, \"step_deg\": $step}/" \
    "$plan" >"$out/plan.json" || exit 1
grep -q "\"positions\": $positions," "$out/plan.json" || { echo "render_spool: cannot set the plan's turntable" >&2; exit 1; }
if [ -n "$envmon" ]; then
    # the envmatte stage's "monitor": "back" or an existing "monitors" object (one line)
    printf '%s' "$envmon" | grep -q '^{[^{}]*}$' || { echo "render_spool: --env-monitors: one JSON object" >&2; exit 1; }
    esc=$(printf '%s' "$envmon" | sed 's/[&|\\]/\\&/g')
    sed -i -e "s|\"monitor\": \"back\",|\"monitors\": $esc,|" -e "s|\"monitors\": {[^}]*},|\"monitors\": $esc,|" \
        "$out/plan.json" && grep -qF "\"monitors\": $envmon," "$out/plan.json" ||
        { echo "render_spool: cannot set the plan's envmatte monitors" >&2; exit 1; }
    # the envmatte cameras: those of the monitors' lists (a camera swept on no monitor has none)
    want=$(jq -c '[.envmatte.monitors[]] | add | unique' "$out/plan.json") &&
        have=$(jq -c '.envmatte.cameras' "$out/plan.json") ||
        { echo "render_spool: cannot read the plan's envmatte cameras" >&2; exit 1; }
    if [ "$want" != "$have" ]; then
        jq ".envmatte.cameras = $want" "$out/plan.json" >"$out/plan.json.tmp" &&
            mv "$out/plan.json.tmp" "$out/plan.json" ||
            { echo "render_spool: cannot set the plan's envmatte cameras" >&2; exit 1; }
    fi
fi
if [ -n "$rotations" ]; then
    sed -i "s/\"rotations\": [0-9]*,/\"rotations\": $rotations,/" "$out/plan.json" &&
        grep -q "\"rotations\": $rotations," "$out/plan.json" ||
        { echo "render_spool: cannot set the plan's light arc rotations" >&2; exit 1; }
fi
p=0
while [ $p -lt "$positions" ]; do
    tt=$(awk -v p=$p -v s="$step" 'BEGIN { printf "%.6g", p * s }')
    pp=$(printf 'p%03d' $p)
    for c in $cameras; do
        case " $skip " in *" $p:$c "*) continue ;; esac
        cap=$out/captures/$pp/c$c fit=$out/fit/$pp/c$c
        if [ $do_fit = 0 ]; then
            [ -f "$cap/captures.json" ] ||
                tool "$BUILD/bin/scansim" capture-set --scene "$scene" --plan "$out/plan.json" --camera "$c" \
                    --turntable-deg "$tt" --size "$size" --out "$cap" --cache "$cache" >"$out/.log" 2>&1 ||
                { cat "$out/.log" >&2; echo "render_spool: capture-set $pp c$c failed" >&2; exit 1; }
        elif [ ! -f "$fit/pca.bin" ]; then
            tool "$BUILD/bin/scansim" capture-set --scene "$scene" --plan "$out/plan.json" --camera "$c" \
                --turntable-deg "$tt" --size "$size" --out "$cap" --cache "$cache" >"$out/.log" 2>&1 ||
                { cat "$out/.log" >&2; echo "render_spool: capture-set $pp c$c failed" >&2; exit 1; }
            if grep -q '"sweep"' "$cap/captures.json"; then
                tool "$BUILD/bin/scanfit" all "$cap" --out "$fit" >"$out/.log" 2>&1
            else # no environment matte on this camera (plan: envmatte cameras only)
                tool "$BUILD/bin/scanfit" alpha "$cap" --out "$fit" >"$out/.log" 2>&1 &&
                    tool "$BUILD/bin/scanfit" pca "$cap" --out "$fit" --mask "$fit/alpha.exr" >>"$out/.log" 2>&1
            fi || { cat "$out/.log" >&2; echo "render_spool: scanfit $pp c$c failed" >&2; exit 1; }
        fi
    done
    p=$((p + 1))
done
if [ $selftest = 1 ]; then
    fail=0
    for f in rig.json plan.json captures/p000/c0/captures.json fit/p000/c0/alpha.exr \
             fit/p000/c0/envmatte.exr fit/p000/c0/pca.bin fit/p000/c1/alpha.exr; do
        if [ -f "$out/$f" ]; then echo "ok render_spool/$f"; else echo "FAIL render_spool/$f"; fail=1; fi
    done
    if [ ! -f "$out/fit/p000/c1/envmatte.exr" ]; then
        echo "ok render_spool/no-envmatte-on-camera-1"
    else
        echo "FAIL render_spool/no-envmatte-on-camera-1"; fail=1
    fi
    # camera 4 sweeps both monitors, camera 0 the back one only
    if [ -f "$out/fit/p000/c4/envmatte.exr" ] && [ -f "$out/fit/p000/c4/envmatte-bottom.exr" ] &&
       [ ! -f "$out/fit/p000/c0/envmatte-bottom.exr" ] &&
       grep -q '"file": "bottom-sweep-h-000.exr"' "$out/captures/p000/c4/captures.json" &&
       ! grep -q 'bottom-sweep' "$out/captures/p000/c0/captures.json"; then
        echo "ok render_spool/bottom-monitor-mattes"
    else
        echo "FAIL render_spool/bottom-monitor-mattes"; fail=1
    fi
    # the envmatte cameras follow the monitors' lists (a plan laid out, no viewpoint)
    sh "$0" --out "$tmp/spool2" --positions 1 --cameras "" --cache "$cache" \
        --env-monitors '{"back": [0, 1, 4, 5], "bottom": [4, 5]}' >"$tmp/spool2.log" 2>&1 &&
        [ "$(jq -c .envmatte.cameras "$tmp/spool2/plan.json")" = "[0,1,4,5]" ] &&
        [ "$(jq -c .envmatte.cameras "$out/plan.json")" = "[0,4,5]" ] &&
        echo "ok render_spool/envmatte-cameras-of-monitors" ||
        { echo "FAIL render_spool/envmatte-cameras-of-monitors"; cat "$tmp/spool2.log"; fail=1; }
    # two runs started together on one spool both succeed, one after the other
    sh "$0" --out "$tmp/spool3" --positions 1 --cameras "0" --size 40x30 --cache "$cache" >"$tmp/spool3a.log" 2>&1 &
    pa=$!
    sh "$0" --out "$tmp/spool3" --positions 1 --cameras "0" --size 40x30 --cache "$cache" >"$tmp/spool3b.log" 2>&1
    rb=$?
    wait $pa
    ra=$?
    if [ $ra -eq 0 ] && [ $rb -eq 0 ] && [ -f "$tmp/spool3/fit/p000/c0/pca.bin" ]; then
        echo "ok render_spool/two-runs-one-spool"
    else
        echo "FAIL render_spool/two-runs-one-spool ($ra, $rb)"; cat "$tmp/spool3a.log" "$tmp/spool3b.log"; fail=1
    fi
    exit $fail
fi
exit 0
