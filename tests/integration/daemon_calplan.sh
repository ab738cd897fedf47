#!/bin/sh
# A calibration plan through scannerd and the simulated rig (issue 15): the
# plan's operator steps (wedge tilts, clearing the turntable) pause the run
# with their prompt in `scanctl status`, `scanctl watch` and the status JSON,
# and the simulated operator (`scansim operator`) changes the simulator's
# scene and resumes, as a person would. The board and pin captures form the
# calibration set in the calibration's folder, the alpha references follow,
# and the solve (a child `scanfit calibrate`) writes solved/rig.json. Run
# twice: once straight through, once with kill -9 of scannerd mid-plan (during
# the board captures, again while paused at an operator step, amid the mirror
# ball's captures and amid the flat-field pairs) and a resume: the set, the references and the solved rig are byte-identical. Then
# a scan links the calibrated rig (its rig.json is the solved one).
# The mirror ball: an operator step per place (4 places 150 mm off the axis, the
# simulator serves the ball there when the operator confirms), each of the rig's
# lights alone at 2 light-arc angles (the arc's ends, as calib-set's demo preset);
# the solve fits the lights (printed against the truth: directions, positions).
# make test's size: three cameras (1, 3, 5 of the rig: 5 sees the pin steeply enough), 2 tilts x the 7 board
# steps within 45 deg of 0, 4 pin shots, Gray codes, 9 ramp exposures, 9 flat-field pairs
# (VT_CALPLAN_PAIRS; the solve fits the noise block from them and the test prints it
# against the simulator's truth). VT_CALPLAN_FULL=1 (make bench:
# tests/bench/bench_calplan.sh): all six cameras. For a measurement at another
# size: VT_CALPLAN_SIZE (160x120), VT_CALPLAN_ARCS (the ball's arc angles, "0,
# 240"), VT_CALPLAN_ONCE=1 (run 1 and its checks only), VT_CALPLAN_WAIT (s, 240),
# VT_CALPLAN_FRAME_MS (scannerd's frame timeout, 3000). VT_CALPLAN_PLAN=demo: the
# calibration section of etc/plans/demo-calibration.json as it is (15x11 board, 3 tilts x
# 24 steps, pin, Gray codes at 4 bottom angles, 17 ramp exposures, 18 flat pairs, the ball
# at 4 places x 11 arcs), all six cameras, the rig's own bottom monitor, at 640x480 unless
# VT_CALPLAN_SIZE says otherwise, and scansim calib-judge's whole table for the solved
# rig (tests/bench/bench_calplan.sh --demo).
T_NAME=daemon_calplan
DEMO=0
[ "${VT_CALPLAN_PLAN:-}" = demo ] && DEMO=1
[ "${VT_CALPLAN_PLAN:-demo}" = demo ] || { echo "FAIL daemon_calplan/plan: VT_CALPLAN_PLAN is demo or unset, not ${VT_CALPLAN_PLAN}"; exit 1; }
[ $DEMO = 1 ] && DEF_SIZE=640x480 || DEF_SIZE=160x120
VT_TEST_SIZE=${VT_CALPLAN_SIZE:-$DEF_SIZE}
. tests/integration/daemon_lib.inc
vt_enter_netns "$@"
vt_setup
SIZE=$VT_TEST_SIZE
cp "$BUILD/bin/scanfit" "$W/bin/scanfit" || exit 1
if [ $DEMO = 1 ]; then
    DP=etc/plans/demo-calibration.json
    CAMS=$(jq -c .calibration.cameras $DP) PICK='.' STEPS=$(jq .calibration.board.steps $DP)
    MAXDEG=$(jq .calibration.board.max_step_deg $DP) PINS=$(jq .calibration.pin.shots $DP) KILL_AT=5
    VT_CALPLAN_PAIRS=$(jq .calibration.flat.pairs $DP)
    VT_CALPLAN_ARCS=$(jq -r '.calibration.ball.arcs_deg | map(tostring) | join(", ")' $DP)
elif [ "${VT_CALPLAN_FULL:-0}" = 1 ]; then
    CAMS='[0, 1, 2, 3, 4, 5]' PICK='.' STEPS=24 MAXDEG=45 PINS=4 KILL_AT=5
else
    CAMS='[0, 1, 2]' PICK='[.[1], .[3], .[5]]' STEPS=24 MAXDEG=45 PINS=4 KILL_AT=5
fi
N_CAM=$(echo "$CAMS" | jq length)
PAIRS=${VT_CALPLAN_PAIRS:-9}   # flat-field pairs, 0.02 .. 20 ms (calib_shots_flat_ms)
ARCS=${VT_CALPLAN_ARCS:-0, 240} N_PLACE=4 WAIT=${VT_CALPLAN_WAIT:-240} N_LIGHT=$(jq '.lights | length' etc/rig-sim.json)
N_ARC=$(echo "[$ARCS]" | jq length)
BALL=${VT_CALPLAN_BALL:-1}   # 0: the plan without the ball (its share of this test's time)
BALL_JSON= ARC_OPT=
[ "$BALL" = 1 ] && BALL_JSON=',
   "ball": {"radius_mm": 40, "places_mm": [[150, 0], [0, 150], [-150, 0], [0, -150]],
            "arcs_deg": ['"$ARCS"'], "exposure_us": 10}' ARC_OPT="--arcs $(echo "$ARCS" | tr -d ' ')"
# board steps within MAXDEG of the cameras, per tilt
N_STEP=$(python3 -c "import sys; n, m = int(sys.argv[1]), float(sys.argv[2]); print(sum(1 for k in range(n) if m <= 0 or min(360 * k / n, 360 - 360 * k / n) <= m + 1e-9))" $STEPS $MAXDEG)
# the board's rays a pixel side: 1 at make test's size; the demo's as calib-set's (4, jittered)
N_TILT=2 N_EXPO=9 N_GRAY=2 SS=${VT_CALPLAN_SS:-1}
[ $DEMO = 1 ] && SS=${VT_CALPLAN_SS:-4}
[ $DEMO = 1 ] && N_TILT=$(jq '.calibration.board.tilts_deg | length' $DP) N_EXPO=$(jq .calibration.response.exposures $DP) \
    N_GRAY=$((1 + $(jq .calibration.graycode.bottom_angles $DP)))
N_IMG=$((N_CAM * (N_TILT * N_STEP + PINS)))
jq ".cameras |= $PICK" "$W/rig.json" > "$W/rig.json.new" && mv "$W/rig.json.new" "$W/rig.json"
# the scannerd side starts from the nominal rig at the test size (the simulator renders the true one)
w=${SIZE%x*} h=${SIZE#*x}
jq --argjson w "$w" --argjson h "$h" \
   '.cameras |= map((($w / .width)) as $s | .fx *= $s | .fy *= $s | .cx *= $s | .cy *= $s | .width = $w | .height = $h)' \
   etc/rig-nominal.json | jq ".cameras |= $PICK" > "$W/rig-nominal.json"
# at 160x120 the bottom monitor's pin is too small to detect: both rigs get a bottom
# monitor of 1.5x the pitch, about the same centre (the simulator renders the bigger one)
[ $DEMO = 1 ] || for f in "$W/rig.json" "$W/rig-nominal.json"; do
    python3 - "$f" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
for m in r["monitors"]:
    if m["name"] != "bottom": continue
    p, k = m["pitch_mm"], 1.5
    for i in range(3):
        m["origin_mm"][i] -= (k - 1) / 2 * p * (m["width_px"] * m["u_axis"][i] + m["height_px"] * m["v_axis"][i])
    m["pitch_mm"] = p * k
json.dump(r, open(sys.argv[1], "w"), indent=1)
PY
done
# 2 tilts x the steps within MAXDEG of the cameras, the pin shots, one alpha backdrop at
# 1 position; boards coarse enough for 160x120 cameras
cat > "$W/plans/cal.json" <<EOP
{"format": "vitrine-scan-plan", "version": 1, "name": "cal",
 "turntable": {"positions": 1, "start_deg": 0, "step_deg": 30},
 "exposure": {"bracket_us": [4000, 32000], "single_us": 8000, "hdr": false},
 "alpha": {"cameras": $CAMS, "monitor": "all", "hdr": false,
           "backdrops": [{"wavelength_px": 37, "direction": [1, 0], "phase": 0}]},
 "calibration": {
   "cameras": $CAMS,
   "board": {"squares_x": 7, "squares_y": 5, "square_mm": 50, "marker_mm": 36,
             "dictionary": 1, "tilts_deg": [45, 65], "steps": $STEPS, "max_step_deg": $MAXDEG,
             "exposure_us": 15686},
   "pin": {"squares_x": 7, "squares_y": 5, "square_px": 68, "marker_px": 52,
           "dictionary": 0, "shots": $PINS, "exposure_us": 8000},
   "graycode": {"period_px": 32, "steps": 4, "exposure_us": 12000, "bottom_angles": 1},
   "response": {"exposures": 9},
   "flat": {"pairs": $PAIRS}$BALL_JSON,
   "solve": true}}
EOP
# the demo's calibration section as it is, the test's one-backdrop alpha references
[ $DEMO = 1 ] && { jq --slurpfile d $DP '.calibration = $d[0].calibration' "$W/plans/cal.json" > "$W/plans/cal.json.new" &&
    mv "$W/plans/cal.json.new" "$W/plans/cal.json" || exit 1; }
R=$W/spool/references/cal
vt_sim_start "$W/plans/cal.json" --scene none --spp 16 --spp-edge 16 --rig "$W/rig.json" $ARC_OPT
# board frames at this size take the simulator longer than the small tests' frames (~0.1 s)
vt_conf "rig = $W/rig-nominal.json" "frame_timeout_ms = ${VT_CALPLAN_FRAME_MS:-3000}" "device_timeout_ms = 4000"
operator() {
    "$BIN/scansim" operator --daemon "$W/ctl.sock" --sim "$W/sim.sock" --ss $SS --timeout $((WAIT + 60)) \
        >> "$W/operator.log" 2>&1 &
    OP_PID=$!
}
OP_PID= WATCH_PID=
trap 'kill $OP_PID $WATCH_PID 2>/dev/null; vt_cleanup' EXIT INT TERM

# ---- run 1: straight through ----
vt_daemon_start
# the operator's view: scanctl watch from the start (its events, bounded by timeout)
timeout $((WAIT + 600)) "$BIN/scanctl" --socket "$W/ctl.sock" watch > "$W/watch1" 2>&1 &
WATCH_PID=$!
ctl calibrate cal >/dev/null && ok calibrate_started || fail calibrate_started
vt_wait_state paused $((60 + WAIT / 10)) "operator step: set the wedge to tilt 1" >/dev/null && ok paused_for_wedge ||
    fail paused_for_wedge
ctl status | grep -q "^operator:  waiting for you: operator step: set the wedge to tilt 1 of $N_TILT" &&
    ok status_shows_prompt || fail status_shows_prompt "$(ctl status)"
[ "$(ctl status --json | jq -r .operator_step.action)" = wedge ] && ok status_json_operator_step ||
    fail status_json_operator_step
operator
vt_wait_state 'done|aborted|faulted' $WAIT > "$W/state1" || fail run1_end
grep -qx done "$W/state1" && ok run1_done || fail run1_done "$(cat "$W/state1"; tail -3 "$W/daemon.log")"
wait $OP_PID && ok operator_saw_done || fail operator_saw_done "$(tail -3 "$W/operator.log")"
OP_PID=
kill $WATCH_PID 2>/dev/null; wait $WATCH_PID 2>/dev/null; WATCH_PID=
grep -q "^paused: operator step: set the wedge to tilt 1 of $N_TILT" "$W/watch1" && ok watch_shows_prompt ||
    fail watch_shows_prompt "$(head -5 "$W/watch1")"
grep -q "^resumed" "$W/watch1" && ok watch_shows_resumed || fail watch_shows_resumed
if [ "$BALL" = 1 ]; then
grep -q "^paused: operator step: place the mirror ball (radius 40 mm) at position 3 of 4 (-150, 0 mm" "$W/watch1" &&
    ok watch_shows_ball_prompt || fail watch_shows_ball_prompt "$(grep -m2 ball "$W/watch1")"
# the ball: every camera x place x arc angle x light alone, the places as planned
jq -e --argjson n $((N_CAM * N_PLACE * N_ARC * N_LIGHT)) '(.ball.shots | length) == $n and
    (.ball.places_mm | length) == 4 and .ball.radius_mm == 40 and
    ([.ball.shots[].light] | unique | length) == '$N_LIGHT "$R/set/set.json" >/dev/null &&
    ok set_ball_section || fail set_ball_section "$(jq -c '.ball | del(.shots)' "$R/set/set.json")"
fi
n=$(jq '.images | length' "$R/set/set.json")
[ "$n" = $N_IMG ] && ok set_lists_every_image || fail set_lists_every_image "$n of $N_IMG"
jq -e --argjson n $N_CAM --argjson g $N_GRAY --argjson e $N_EXPO '.version == 2 and (.graycode.shots | length) == $g * $n and
    (.response.shots | length) == $n and (.response.shots[0].files | length) == $e' "$R/set/set.json" >/dev/null &&
    ok set_empty_rig_sections || fail set_empty_rig_sections
# the flat-field pairs as calib-set writes them, with the frames' DN step (12-bit cameras
# delivering RGB8: 16); the two frames of a pair are two captures
jq -e --argjson n $N_CAM --argjson p $PAIRS '(.flat.shots | length) == $n * $p and
    (.flat.patterns == ["white", "white"]) and ([.flat.shots[].files | length] | unique) == [2] and
    ([.flat.shots[].dn_step] | unique) == [16]' \
    "$R/set/set.json" >/dev/null && ok set_flat_section || fail set_flat_section
# the ramps' and pairs' exposures as the cameras applied them (read back: whole µs for
# the simulated ones), not as asked (0.030026 ms is 30 µs)
jq -e '[(.flat.shots[].exposure_ms, .response.shots[].exposure_ms[]) * 1000 | . - round | length] | max < 1e-6' \
    "$R/set/set.json" >/dev/null && ok set_applied_exposures ||
    fail set_applied_exposures "$(jq -c '[.flat.shots[0:3][].exposure_ms]' "$R/set/set.json")"
f=$(jq -r '.flat.shots[4].files | join(" ")' "$R/set/set.json")
set -- $f
[ -n "$2" ] && ! cmp -s "$R/set/$1" "$R/set/$2" && ok flat_pair_frames_differ ||
    fail flat_pair_frames_differ "$f"
[ -s "$R/solved/rig.json" ] && ok solved_rig || fail solved_rig "$(tail -3 "$R/solved/scanfit.log")"
# the solve used them: both monitors fitted, a response per camera
jq -e --argjson n $N_CAM '(.monitors | length) == 2 and (.monitors[0].reprojection_rms_px > 0) and
    (.monitors[1].reprojection_rms_px > 0) and ([.cameras[] | select(.response | type == "object")] | length) == $n' \
    "$R/solved/calibration-report.json" >/dev/null &&
    ok solve_monitors_response || fail solve_monitors_response "$(tail -4 "$R/solved/scanfit.log")"
# the noise block measured from the pairs (not the nominal one kept): gain, read noise per camera
jq -e --argjson n $N_CAM '[.cameras[] | select((.noise | type) == "object" and .noise.K_dn_per_e > 0
    and .noise.read_noise_e > 0)] | length == $n' "$R/solved/calibration-report.json" >/dev/null &&
    ok solve_noise_measured || fail solve_noise_measured "$(grep noise "$R/solved/scanfit.log" | tail -3)"
# the lights fitted from the ball's highlights (not the nominal ones kept)
[ "$BALL" = 1 ] && { jq -e --argjson n $N_LIGHT '(.lights | type) == "object" and .lights.highlights > 0' \
    "$R/solved/calibration-report.json" >/dev/null && ok solve_lights_fitted ||
    fail solve_lights_fitted "$(grep lights "$R/solved/scanfit.log" | tail -2)"
[ $DEMO = 1 ] || "$BIN/scansim" calib-judge --rig "$R/solved/rig.json" --truth "$W/rig.json" 2>/dev/null |
    grep -E '^\| light (direction|position)' | sed 's/^/    /'; }
# the demo's plan: the whole table, every quantity against its target (calib-judge exits 1
# naming those out of target)
if [ $DEMO = 1 ]; then
    echo "    scansim calib-judge --rig solved/rig.json --truth rig.json ($SIZE, $N_CAM cameras):"
    "$BIN/scansim" calib-judge --rig "$R/solved/rig.json" --truth "$W/rig.json" > "$W/judge" 2> "$W/judge.err" &&
        ok calib_judge_within_targets || fail calib_judge_within_targets "$(cat "$W/judge.err")"
    grep '^|' "$W/judge" | sed 's/^/    /'
    jq -r '"    solve stages: " + (.stage_seconds | to_entries | map("\(.key) \(.value * 10 | round / 10) s") | join(", "))' \
        "$R/solved/calibration-report.json" 2>/dev/null
fi
# how far from the simulator's truth (printed, not judged: README "Calibration plans")
jq -r --slurpfile t "$W/rig.json" '.cameras | to_entries[] | .key as $i | .value.noise as $n |
    ($t[0].cameras[$i].noise // {}) as $r | "    noise camera \($i): K \($n.K_dn_per_e * 1e5 | round / 1e5) DN/e (truth \($r.K_dn_per_e)), read noise \($n.read_noise_e * 100 | round / 100) e (truth \($r.read_noise_e))"' \
    "$R/solved/calibration-report.json" 2>/dev/null
# without a done first run the rest only waits out its bounds
[ "$failures" -eq 0 ] || exit 1
[ -s "$R/references.json" ] && ok references_index || fail references_index
# references.json names its calibration's id (another run, another id): compared without it
sums() { (cd "$R" && find set solved/rig.json p000 -type f | sort | xargs sha256sum &&
          jq -S 'del(.calibration_id)' references.json | sha256sum); }
sums > "$W/run1.sums"
vt_daemon_stop
[ "${VT_CALPLAN_ONCE:-0}" = 1 ] && { vt_sim_stop; exit $((failures != 0)); }

# ---- run 2: kill -9 during the board, and again at an operator step ----
vt_fault '{"cmd": "scene", "scene": "empty"}' || fail scene_reset
vt_daemon_start
ctl calibrate cal >/dev/null && ok calibrate_again || fail calibrate_again
operator
# until N steps are done (N < 0: all but -N of them)
wait_steps() {
    python3 - "$W/ctl.sock" "$1" <<'PY'
import json, socket, sys, time
s = socket.socket(socket.AF_UNIX); s.settimeout(120); s.connect(sys.argv[1])
f = s.makefile("rw")
end = time.time() + 120
while time.time() < end:
    f.write('{"jsonrpc":"2.0","method":"scan.status","id":1}\n'); f.flush()
    m = json.loads(f.readline())
    c = (m.get("result") or {}).get("calibration") or {}
    n = int(sys.argv[2])
    if n < 0: n += c.get("steps", 1 << 30)
    if c.get("steps_done", 0) >= n: sys.exit(0)
    time.sleep(0.05)
sys.exit(1)
PY
}
wait_steps $KILL_AT || fail reach_board_step
vt_daemon_kill9
kill $OP_PID 2>/dev/null; wait $OP_PID 2>/dev/null; OP_PID=
vt_daemon_start      # resume_on_start: the calibration goes on by itself, to the next operator step
vt_wait_state paused 120 "operator step: set the wedge to tilt 2" >/dev/null && ok resumed_to_wedge_2 ||
    fail resumed_to_wedge_2
grep -q "resuming from its journal" "$W/daemon.log" && ok resume_logged || fail resume_logged
vt_daemon_kill9      # killed while paused: the unconfirmed operator step asks again
vt_daemon_start
vt_wait_state paused 120 "operator step: set the wedge to tilt 2" >/dev/null && ok asks_again_after_kill ||
    fail asks_again_after_kill
operator
# amid the ball's captures at its second place (the simulator still shows it there)
if [ "$BALL" = 1 ]; then
wait_steps $((2 + 2 * N_STEP + 1 + N_ARC * N_LIGHT + 1 + N_ARC * N_LIGHT / 2)) || fail reach_ball_step
vt_daemon_kill9
kill $OP_PID 2>/dev/null; wait $OP_PID 2>/dev/null; OP_PID=
vt_daemon_start
operator
fi
# and once more amid the flat-field pairs (pair 1's frame a journalled, b not yet or
# being shot): the re-shot frames get the same draws, their shot tags being the same
wait_steps $((3 - 2 * PAIRS)) || fail reach_flat_step
vt_daemon_kill9
kill $OP_PID 2>/dev/null; wait $OP_PID 2>/dev/null; OP_PID=
vt_daemon_start
vt_wait_state 'done|aborted|faulted' 240 > "$W/state2" || fail run2_end
grep -qx done "$W/state2" && ok run2_done || fail run2_done "$(cat "$W/state2")"
sums > "$W/run2.sums"
cmp -s "$W/run1.sums" "$W/run2.sums" && ok byte_identical_after_kill9 ||
    fail byte_identical_after_kill9 "$(diff "$W/run1.sums" "$W/run2.sums" | head -5)"
[ -z "$(find "$R" -name '*.tmp')" ] && ok no_partial_files || fail no_partial_files

# ---- a scan links the calibrated rig ----
id=$(ctl start cal | sed -n 's/^started scan \([^ :]*\).*/\1/p')
vt_wait_state 'done|aborted|faulted' 120 > "$W/state3" || fail scan_end
cmp -s "$W/spool/$id/rig.json" "$R/solved/rig.json" && ok scan_uses_calibrated_rig ||
    fail scan_uses_calibrated_rig "scan ${id:-?}"
[ "$(ctl status --json | jq -r .rig_source)" = calibrated ] && ok status_rig_calibrated ||
    fail status_rig_calibrated "$(ctl status --json | jq -c .rig_source)"
vt_daemon_stop
vt_sim_stop
[ "$failures" -eq 0 ]
