#!/bin/sh
# Persistent packet loss on a camera (every packet of every frame lost): the
# scan pauses with the camera named, and stays paused -- the probes that
# follow (each a reconnect and a test shot) keep failing and must not flip
# it back to running -- until the loss ends, then resumes by itself and
# completes with every capture. Synchronised on the daemon's state events
# and its frame counters, never on sleeps.
T_NAME=daemon_loss
. tests/integration/daemon_lib.inc
vt_enter_netns "$@"
vt_setup
vt_small_plan
vt_sim_start "$W/plans/small.json"
# short frame timeouts: a lost frame is known lost in 0.2 s
vt_conf "allow_no_references = yes" "frame_timeout_ms = 200"
vt_daemon_start

vt_fault '{"device": "camera:0", "fault": "packet_loss", "ratio": 1.0}' || fail inject_loss
ctl start small >/dev/null && ok start || fail start
vt_wait_state paused 60 "camera" >/dev/null && ok loss_pauses || fail loss_pauses "$(status_field state)"
reason=$(status_field pause_reason)
echo "$reason" | grep -q "VT-GV00\|camera" && ok pause_reason_names_camera || fail pause_reason_names_camera "$reason"
# while the loss lasts: at least three more probes (each counts its lost
# frames), and no transition out of paused in between
out=$(python3 - "$W/ctl.sock" <<'PY'
import json, socket, sys, time
s = socket.socket(socket.AF_UNIX); s.settimeout(5); s.connect(sys.argv[1]); f = s.makefile("rw")
f.write('{"jsonrpc":"2.0","method":"events.subscribe","params":{"events":["state"]},"id":1}\n'); f.flush()
def rig():
    f.write('{"jsonrpc":"2.0","method":"rig.status","id":2}\n'); f.flush()
    while True:
        m = json.loads(f.readline())
        if m.get("method") == "scan.state_changed":
            changes.append(m["params"]["to"])
        elif m.get("id") == 2:
            return m["result"]["cameras"][0]["timeouts"]
changes = []
t0 = rig(); t = t0
for i in range(600):           # bounded: 600 status requests, 0.05 s apart
    t = rig()
    if t >= t0 + 12:           # three probes of four attempts each
        break
    time.sleep(0.05)
print(t - t0, " ".join(changes) or "none")
PY
)
set -- $out
[ "${1:-0}" -ge 12 ] && ok probes_counted || fail probes_counted "$out"
[ "${2:-}" = none ] && ok stays_paused || fail stays_paused "state changes during the loss: $out"
[ "$(status_field state)" = paused ] && ok still_paused || fail still_paused "$(status_field state)"
[ "$(status_field pause_reason)" = "$reason" ] && ok reason_kept || fail reason_kept "$(status_field pause_reason)"

vt_fault '{"device": "camera:0", "fault": "packet_loss", "end": true}' || fail end_loss
# resumed by itself: running, or already done when the rest of the scan is
# shorter than the wait's connection (nothing else resumes a paused scan here)
vt_wait_state 'running|done' 60 >/dev/null && ok resumes_when_loss_ends ||
    fail resumes_when_loss_ends "$(status_field state)"
vt_wait_state done 120 >/dev/null && ok scan_completes || fail scan_completes "$(status_field state)"
vt_check_all_captures all_captures small
vt_daemon_stop
vt_sim_stop
[ "$failures" -eq 0 ]
