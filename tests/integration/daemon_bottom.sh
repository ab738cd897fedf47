#!/bin/sh
# Environment-matte sweeps on the bottom monitor through the real daemon
# (lib/plan.h "monitors"): scansim serve + scannerd in a private network
# namespace run a one-position plan whose envmatte cameras 0, 4, 5 sweep the
# back monitor and 4, 5 also the bottom one. The spool holds exactly the
# images the plan names (bottom sweeps on cameras 4 and 5 only, listed with
# "monitor": "bottom"), a bottom sweep's HDR capture matches scansim's truth
# for that rig state (back monitor black, the stripe on the bottom monitor at
# the turntable's angle), and scanfit fits it into envmatte-bottom.exr.
T_NAME=daemon_bottom
. tests/integration/daemon_lib.inc
vt_enter_netns "$@"
vt_setup
cat > "$W/plans/bottom.json" <<'EOP'
{"format": "vitrine-scan-plan", "version": 1, "name": "bottom",
 "turntable": {"positions": 1, "start_deg": 30, "step_deg": 45},
 "exposure": {"bracket_us": [2000, 8000, 32000, 128000], "single_us": 8000, "hdr": true},
 "envmatte": {"cameras": [0, 4, 5], "monitors": {"back": [0, 4, 5], "bottom": [4, 5]},
              "black": true,
              "sweeps": [{"name": "h", "direction": [1, 0], "count": 3, "sigma_px": 48},
                         {"name": "v", "direction": [0, 1], "count": 2, "sigma_px": 48}]}}
EOP
vt_sim_start "$W/plans/bottom.json"
vt_conf
vt_daemon_start

out=$(ctl start bottom) && ok start || fail start "$out"
st=$(vt_wait_state 'done|aborted|faulted|paused' 300)
[ "$st" = done ] && ok scan_done || { fail scan_done "$st $(status_field pause_reason)"; tail -5 "$W/daemon.log"; }
# black on 3 cameras, 5 back sweeps on 3, 5 bottom sweeps on 2
vt_check_all_captures all_captures bottom 28
n4=$(jq '[.images[] | select(.monitor == "bottom" and .kind == "sweep")] | length' "$S/captures/p000/c4/captures.json")
n0=$(jq '[.images[] | select(.monitor == "bottom")] | length' "$S/captures/p000/c0/captures.json")
[ "$n4" = 5 ] && [ "$n0" = 0 ] && [ -f "$S/captures/p000/c5/bottom-sweep-v-001.exr" ] &&
    [ ! -e "$S/captures/p000/c0/bottom-sweep-h-000.exr" ] && ok bottom_sweeps_on_upper_cameras ||
    fail bottom_sweeps_on_upper_cameras "camera 4: $n4 bottom sweeps, camera 0: $n0"
off=$(jq -r '.images[] | select(.file == "bottom-sweep-h-001.exr") | .offset_px' "$S/captures/p000/c4/captures.json")
[ "$off" = 320 ] || [ "$off" = 320.0 ] && ok bottom_sweep_over_bottom_monitor || fail bottom_sweep_over_bottom_monitor "offset $off"
# the capture against the simulator's truth for the same state
"$BIN/scansim" render --scene beer --size "$SIZE" --spp 4 --spp-edge 4 --cache "$W/cache" \
    --camera 4 --turntable-deg 30 --pattern black --pattern-bottom "sweep:dir=1,0:offset=320:sigma=48" \
    --out "$W/truth-bottom.exr" >/dev/null 2>&1
p=$("$BIN/scansim" compare "$S/captures/p000/c4/bottom-sweep-h-001.exr" "$W/truth-bottom.exr" | sed -n 's/.*psnr_db \([0-9.]*\).*/\1/p')
echo "    bottom sweep capture vs truth: PSNR $p dB"
[ -n "$p" ] && [ "$(echo "$p > 35" | bc)" = 1 ] && ok bottom_sweep_matches_truth || fail bottom_sweep_matches_truth "psnr $p"
# and not the same stripe on the back monitor (the capture says which monitor lit)
"$BIN/scansim" render --scene beer --size "$SIZE" --spp 4 --spp-edge 4 --cache "$W/cache" \
    --camera 4 --turntable-deg 30 --pattern "sweep:dir=1,0:offset=320:sigma=48" \
    --out "$W/truth-back.exr" >/dev/null 2>&1
q=$("$BIN/scansim" compare "$S/captures/p000/c4/bottom-sweep-h-001.exr" "$W/truth-back.exr" | sed -n 's/.*psnr_db \([0-9.]*\).*/\1/p')
[ -n "$q" ] && [ "$(echo "$q < $p - 10" | bc)" = 1 ] && ok not_the_back_monitor || fail not_the_back_monitor "psnr $q vs $p"
# the fit of that viewpoint: both monitors' mattes
cp "$PWD/$BUILD/bin/scanfit" "$BIN/scanfit"
"$BIN/scanfit" envmatte "$S/captures/p000/c4" --out "$W/fit" > "$W/fit.out" 2>&1 &&
    [ -f "$W/fit/envmatte.exr" ] && [ -f "$W/fit/envmatte-bottom.exr" ] &&
    [ "$(jq .monitor.width_px "$W/fit/envmatte-bottom.json")" = 640 ] &&
    [ "$(jq '.counts.sweeps' "$W/fit/envmatte-bottom.json")" = 5 ] && ok fit_bottom_matte ||
    fail fit_bottom_matte "$(tail -2 "$W/fit.out")"
vt_daemon_stop
vt_sim_stop
[ "$failures" -eq 0 ]
