#!/bin/sh
# Moving the rig by hand (rig.move / rig.home, `scanctl move DEG` / `scanctl
# home`): with no scan a move turns the object turntable and rig.status
# shows the new position; refused while a scan runs; allowed while the
# operator holds it paused, after which the scan drives the table back to
# its step's angle and completes with every capture. Synchronised on the
# daemon's events (scanctl move waits for rig.move_done); the observer's
# refusal is in daemon_cli.sh (it needs a second uid, which this user
# namespace does not map).
T_NAME=daemon_rig
. tests/integration/daemon_lib.inc
vt_enter_netns "$@"
vt_setup
vt_small_plan
vt_sim_start "$W/plans/small.json"
vt_conf "allow_no_references = yes"
vt_daemon_start
pos() { ctl rig --json | jq -r ".turntables[$1].position_deg"; }
near() { python3 -c 'import sys; sys.exit(0 if abs(float(sys.argv[1]) - float(sys.argv[2])) < 0.05 else 1)' "$1" "$2"; }

out=$(ctl home 2>&1) && ok home_idle || fail home_idle "$out"
out=$(ctl move 30 2>&1) && ok move_idle || fail move_idle "$out"
p=$(pos 0)
near "$p" 30 && ok move_changes_position || fail move_changes_position "object at $p"
out=$(ctl move 12 --lights 2>&1) && near "$(pos 1)" 12 && ok move_light_arc || fail move_light_arc "$out"
out=$(ctl move nonsense 2>&1); rc=$?
[ $rc -eq 2 ] && ok move_bad_argument || fail move_bad_argument "rc $rc: $out"
out=$(python3 - "$W/ctl.sock" <<'PY'
import json, socket, sys
s = socket.socket(socket.AF_UNIX); s.settimeout(10); s.connect(sys.argv[1]); f = s.makefile("rw")
for line in ['{"jsonrpc":"2.0","method":"rig.move","params":{"deg":"x"},"id":1}',
             '{"jsonrpc":"2.0","method":"rig.move","params":{"deg":5,"turntable":"moon"},"id":2}',
             '{"jsonrpc":"2.0","method":"rig.home","params":{"turntable":3},"id":3}']:
    f.write(line + "\n"); f.flush()
    print(json.loads(f.readline())["error"]["code"])
PY
)
[ "$(echo $out)" = "-32602 -32602 -32602" ] && ok rpc_bad_params || fail rpc_bad_params "$(echo $out)"

# a scan runs: refused; paused by the operator: allowed; resumed: completes
ctl start small >/dev/null && ok start || fail start
vt_wait_state running 60 >/dev/null || fail running
out=$(ctl move 100 2>&1); rc=$?
[ $rc -eq 1 ] && echo "$out" | grep -q "pause it first" && ok refused_while_running ||
    fail refused_while_running "rc $rc: $out"
ctl pause >/dev/null
vt_wait_state paused 60 "paused by" >/dev/null || fail paused
out=$(ctl move 200 2>&1) && near "$(pos 0)" 200 && ok move_while_paused || fail move_while_paused "$out"
ctl resume >/dev/null && ok resume_after_move || fail resume_after_move
vt_wait_state done 120 >/dev/null && ok scan_completes || fail scan_completes "$(status_field state)"
# the table went back to the plan's angles: the last position is at 45 deg
near "$(pos 0)" 45 && ok table_back_on_plan || fail table_back_on_plan "object at $(pos 0)"
vt_check_all_captures all_captures small
vt_daemon_stop
vt_sim_stop
[ "$failures" -eq 0 ]
