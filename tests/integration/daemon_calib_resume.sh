#!/bin/sh
# An interrupted calibration resumes from its journal instead of starting
# over: kill -9 of scannerd mid-calibration; `scanctl list` shows it
# unfinished; `scanctl calibrate` of the same plan carries on with the steps
# it had (the references taken before the kill are not taken again); killed
# once more, a restart resumes it by itself; it completes with every
# reference and its index, and `scanctl list` shows it done. Synchronised on
# the daemon's progress and state events.
T_NAME=daemon_calib_resume
. tests/integration/daemon_lib.inc
vt_enter_netns "$@"
vt_setup
vt_small_plan
# six positions, two backdrops: 12 calibration steps, 72 references
jq '.turntable.positions = 6 | .alpha.backdrops += [{"wavelength_px": 61, "direction": [0.6, 0.8], "phase": 1.0472}]' \
    "$W/plans/small.json" > "$W/plans/small.json.new" && mv "$W/plans/small.json.new" "$W/plans/small.json"
R=$W/spool/references/small
vt_sim_start "$W/plans/small.json" --scene none
vt_conf
vt_daemon_start
ctl calibrate small >/dev/null && ok calibrate_started || fail calibrate_started
vt_wait_steps 3 120 || fail reach_step_3
vt_daemon_kill9
first=$R/p000/c0/backdrop-0-ref.exr
[ -f "$first" ] && t0=$(stat -c %Y.%i "$first") || fail first_reference
vt_daemon_start --no-resume
l=$(ctl list --json | jq -r '.calibrations[] | select(.plan == "small") | "\(.state) \(.steps_done) \(.steps_total)"')
set -- $l
[ "${1:-}" = unfinished ] && [ "${2:-0}" -ge 3 ] && [ "${3:-}" = 12 ] && ok list_shows_unfinished ||
    fail list_shows_unfinished "$l"
out=$(ctl calibrate small 2>&1) && ok calibrate_again || fail calibrate_again "$out"
d=$(status_field steps_done)
[ "${d:-0}" -ge 3 ] && ok resumed_with_journal_steps || fail resumed_with_journal_steps "steps_done ${d:-none}"
grep -q "resuming from its journal" "$W/daemon.log" && ok resume_logged || fail resume_logged
n0=$(status_field steps_done)
vt_wait_steps $((n0 + 2)) 120 || fail reach_more_steps
vt_daemon_kill9
vt_daemon_start      # resume_on_start: the unfinished calibration goes on by itself
vt_wait_state 'done|aborted|faulted' 300 > "$W/state" || fail calib_end_seen
grep -qx done "$W/state" && ok restart_resumes_to_done || fail restart_resumes_to_done "$(cat "$W/state")"
[ "$(status_field kind)" = calibration ] && ok resumed_as_calibration || fail resumed_as_calibration
n=$(find "$R" -name 'backdrop-*-ref.exr' | wc -l)
[ "$n" -eq 72 ] && ok every_reference || fail every_reference "$n of 72"
[ "$(jq -r .files "$R/references.json")" = 72 ] && ok references_index || fail references_index
[ "$(stat -c %Y.%i "$first")" = "$t0" ] && ok first_reference_not_retaken || fail first_reference_not_retaken
[ -z "$(find "$R" -name '*.tmp')" ] && ok no_partial_files || fail no_partial_files
l=$(ctl list --json | jq -r '.calibrations[] | select(.plan == "small") | .state')
[ "$l" = done ] && ok list_shows_done || fail list_shows_done "$l"
ctl list | grep -q "^calibrations:" && ok scanctl_list_calibrations || fail scanctl_list_calibrations
vt_daemon_stop
vt_sim_stop
[ "$failures" -eq 0 ]
