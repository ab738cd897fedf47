#!/bin/sh
# The arc turned ahead (daemon/seq_rig.c) and the light rotations between the
# sweeps (plan reflectance "between_sweeps", lib/plan.h): the arc turns to the
# next rotation while the monitors sweep, every lamp off. Run A shoots the
# plain order; run B the same plan with the rotations between the sweeps,
# scannerd killed (SIGKILL, crash point arc.turning: right after a turn has
# started, the arc still turning) twice and restarted beside the same
# simulated rig. Every capture of B is byte-identical to A's (only the order
# of the steps changed: no frame sees the turn), B's captures.json lists the
# same images, and the turns were started ahead (scan.status arc_ahead).
T_NAME=daemon_arc_ahead
VT_TEST_TIME_SCALE=${VT_TEST_TIME_SCALE:-0.05}
export VT_TEST_TIME_SCALE
. tests/integration/daemon_lib.inc
vt_enter_netns "$@"
vt_setup
plan() {
    cat <<EOP
{"format": "vitrine-scan-plan", "version": 1, "name": "$1",
 "turntable": {"positions": 2, "start_deg": 0, "step_deg": 30},
 "exposure": {"bracket_us": [2000, 16000], "single_us": 8000, "hdr": true},
 "alpha": {"cameras": [0], "monitor": "all", "hdr": false,
           "backdrops": [{"wavelength_px": 37, "direction": [1, 0], "phase": 0}]},
 "envmatte": {"cameras": [0, 4], "black": true,
              "sweeps": [{"name": "h", "direction": [1, 0], "count": 6, "sigma_px": 24}]},
 "reflectance": {"cameras": [0, 4], "rotations": 3, "rotation_step_deg": 24,
                 "lights": [0, 2], "between_sweeps": $2}}
EOP
}
plan plain false > "$W/plans/plain.json"
plan arcs true > "$W/plans/arcs.json"
mkdir -p "$W/spoolA" "$W/spoolB"
vt_sim_start "$W/plans/arcs.json"

# run A: the plain order, uninterrupted
vt_conf "spool_dir = $W/spoolA" "allow_no_references = yes"
vt_daemon_start
ctl start plain >/dev/null || fail start_a
vt_wait_state done 300 >/dev/null && ok plain_done || fail plain_done
[ "$(status_field arc_ahead.turns)" = 0 ] && ok plain_no_turn_ahead ||
    fail plain_no_turn_ahead "$(status_field arc_ahead.turns)"
vt_daemon_stop

# run B: between the sweeps, killed right after the 1st turn, then after the 2nd after the restart
vt_conf "spool_dir = $W/spoolB" "allow_no_references = yes"
first=1
for n in 1 2; do
    export VT_CRASHPOINT=arc.turning:$n
    vt_daemon_start
    unset VT_CRASHPOINT
    if [ $first = 1 ]; then ctl start arcs >/dev/null || fail start_b; first=0; fi
    i=0
    while [ $i -lt 600 ] && kill -0 "$DAEMON_PID" 2>/dev/null; do sleep 0.1; i=$((i + 1)); done
    kill -0 "$DAEMON_PID" 2>/dev/null && fail "killed_at_turn_$n" "still running"
    wait "$DAEMON_PID" 2>/dev/null; DAEMON_PID=
    ok "killed_at_turn_$n"
done
vt_daemon_start
vt_wait_state done 300 >/dev/null && ok resumed_done || fail resumed_done "$(status_field state)"
grep -q "resuming" "$W/daemon.log" && ok journal_replayed || fail journal_replayed
# the last run started its turns ahead too: 2 positions x 2 turns, less those done before
t=$(status_field arc_ahead.turns)
[ "$t" -ge 1 ] 2>/dev/null && ok turned_ahead || fail turned_ahead "turns ahead: $t"
vt_daemon_stop
vt_sim_stop

A=$(ls -d "$W"/spoolA/*-plain) B=$(ls -d "$W"/spoolB/*-arcs)
(cd "$A/captures" && find . -type f ! -name captures.json | sort) > "$W/filesA"
(cd "$B/captures" && find . -type f ! -name captures.json | sort) > "$W/filesB"
[ -s "$W/filesA" ] && cmp -s "$W/filesA" "$W/filesB" && ok same_file_list ||
    { fail same_file_list; diff "$W/filesA" "$W/filesB" | head; }
[ -z "$(find "$B/captures" -name '*.tmp')" ] && ok no_partial_files || fail no_partial_files
diffs=0
while read -r f; do cmp -s "$A/captures/$f" "$B/captures/$f" || diffs=$((diffs + 1)); done < "$W/filesA"
[ $diffs -eq 0 ] && ok byte_identical_captures || fail byte_identical_captures "$diffs files differ"
# captures.json: the same images (in the order shot)
bad=0
for j in $(cd "$A/captures" && find . -name captures.json); do
    a=$(jq -c '[.images[] | del(.file) + {f: .file}] | sort_by(.f)' "$A/captures/$j")
    b=$(jq -c '[.images[] | del(.file) + {f: .file}] | sort_by(.f)' "$B/captures/$j" 2>/dev/null)
    [ -n "$a" ] && [ "$a" = "$b" ] || bad=$((bad + 1))
done
[ $bad -eq 0 ] && ok same_captures_json || fail same_captures_json "$bad viewpoints differ"
# B shot its light rotations between the sweeps (the journal's order is the plan's)
o=$(jq -r '[.images[] | .kind] | join(" ")' "$B/captures/p000/c0/captures.json")
echo "$o" | grep -q 'light light sweep' && ok lights_between_sweeps || fail lights_between_sweeps "$o"
[ "$failures" -eq 0 ]
