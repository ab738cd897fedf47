#!/bin/sh
# kill -9 of scannerd at several points of a scan (early, mid-sweep, around
# the turntable move), each time restarted with the simulated rig (a power
# cut: devices come back in their power-up state): the scan resumes from its
# journal and completes; no capture is missing or duplicated, nothing
# partial is left, and — the simulator being deterministic — the final spool
# is byte-identical to an uninterrupted run's.
T_NAME=daemon_resume
. tests/integration/daemon_lib.inc
vt_enter_netns "$@"
vt_setup
vt_small_plan
# the alpha references, taken once on the empty rig and shared by both runs
mkdir -p "$W/spoolA" "$W/spoolB"
vt_calibrate "$W/plans/small.json" small "$W/spoolA"
vt_refs_copy "$W/spoolA" "$W/spoolB"
vt_sim_start "$W/plans/small.json" --no-noise

# run A: uninterrupted
vt_conf "spool_dir = $W/spoolA"
vt_daemon_start
ctl start small >/dev/null || fail start_a
vt_wait_state done 300 >/dev/null && ok uninterrupted_done || fail uninterrupted_done
vt_daemon_stop

# run B: killed three times
vt_conf "spool_dir = $W/spoolB"
vt_daemon_start
ctl start small >/dev/null || fail start_b
kills=0
for n in 2 6 11; do
    vt_wait_steps $n 120 || fail "reach_step_$n"
    vt_daemon_kill9
    kills=$((kills + 1))
    # The rig restarts too (a power cut): umockdev's ioctl handler can stay
    # wedged when its client dies mid-transfer (reported to the simulator's side).
    vt_sim_stop
    vt_sim_start "$W/plans/small.json" --no-noise
    vt_daemon_start
    st=$(status_field state)
    case $st in homing|running|paused|done) ok "resumed_after_kill_at_$n" ;; *) fail "resumed_after_kill_at_$n" "$st" ;; esac
done
vt_wait_state done 300 >/dev/null && ok killed_run_done || fail killed_run_done "$(status_field state)"
grep -q "resuming" "$W/daemon.log" && ok journal_replayed || fail journal_replayed

A=$(ls -d "$W"/spoolA/*-small) B=$(ls -d "$W"/spoolB/*-small)
(cd "$A/captures" && find . -type f | sort) > "$W/filesA"
(cd "$B/captures" && find . -type f | sort) > "$W/filesB"
cmp -s "$W/filesA" "$W/filesB" && ok same_file_list || { fail same_file_list; diff "$W/filesA" "$W/filesB" | head; }
[ -z "$(find "$B/captures" -name '*.tmp')" ] && ok no_partial_files || fail no_partial_files
diffs=0
while read -r f; do cmp -s "$A/captures/$f" "$B/captures/$f" || diffs=$((diffs + 1)); done < "$W/filesA"
[ $diffs -eq 0 ] && ok byte_identical_spool || fail byte_identical_spool "$diffs files differ"
# the journal holds each step exactly once
steps=$(ctl list --json | jq -r '.scans[0] | "\(.steps_done) \(.steps_total)"')
set -- $steps
[ "$1" = "$2" ] && [ "$1" -eq 24 ] && ok every_step_once || fail every_step_once "$steps"
vt_daemon_stop
vt_sim_stop
[ "$failures" -eq 0 ]
