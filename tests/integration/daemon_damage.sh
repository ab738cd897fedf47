#!/bin/sh
# What a damaged or tampered spool, and a hostile plan path, must not do
# (issue 17 E, D, F and smaller findings), each check failing without its fix:
# - a flipped bit in the middle of a finished scan's journal: on restart
#   (resume_on_start = yes) the scan is listed "damaged" with the offset,
#   nothing is re-shot, the journal and the captures keep every byte;
# - a scan whose plan.json was swapped for another valid plan is not resumed;
# - a scan whose journal was deleted stays in scan.list as "damaged";
# - a failed scan.resume of an unknown id leaves the status alone;
# - a FIFO as the plan path is refused at once (the daemon never blocks);
# - a non-JSON plan's content is never echoed;
# - elapsed_s stops when the scan is done;
# - scans are not world-readable (spool_access = group).
T_NAME=daemon_damage
. tests/integration/daemon_lib.inc
vt_enter_netns "$@"
vt_setup
vt_small_plan
vt_calibrate "$W/plans/small.json" small
vt_sim_start "$W/plans/small.json" --no-noise
vt_conf "resume_on_start = yes"
vt_daemon_start
ctl start small >/dev/null || fail start
vt_wait_state done 300 >/dev/null && ok scan_done || fail scan_done "$(status_field state)"
S=$(ls -d "$W"/spool/*-small | head -n1)
ID=$(basename "$S")

# spool_access = group (the default): nothing of a scan is readable by others
f=$(find "$S/captures" -name '*.exr' | head -n1)
case $(stat -c %a "$S") in *750) true ;; *) false ;; esac && [ "$(stat -c %a "$f")" = 640 ] && [ "$(stat -c %a "$S/journal")" = 640 ] &&
    ok spool_not_world_readable || fail spool_not_world_readable "$(stat -c '%a %n' "$S" "$f" "$S/journal")"

# elapsed_s is frozen once the scan is done
e1=$(status_field elapsed_s); sleep 1.2; e2=$(status_field elapsed_s)
[ "$e1" = "$e2" ] && ok elapsed_stops_when_done || fail elapsed_stops_when_done "$e1 then $e2"

# D: a failed resume of an unknown id does not rewrite the status
out=$(ctl resume 20990101-000000-nosuchscan 2>&1) && fail resume_unknown_refused "$out" || ok resume_unknown_refused
[ "$(status_field scan_id)" = "$ID" ] && [ "$(status_field state)" = done ] &&
    ok status_kept_after_failed_resume ||
    fail status_kept_after_failed_resume "$(status_field scan_id) $(status_field state)"

# F: a FIFO as the plan path: refused at once, the daemon answers on
mkfifo "$W/plan.fifo"
out=$(timeout 10 "$BIN/scanctl" --socket "$W/ctl.sock" start "$W/plan.fifo" 2>&1); rc=$?
[ $rc -ne 0 ] && [ $rc -ne 124 ] && echo "$out" | grep -q "not a regular file" &&
    ok fifo_plan_refused || fail fifo_plan_refused "rc $rc: $out"
timeout 10 "$BIN/scanctl" --socket "$W/ctl.sock" status >/dev/null && ok responsive_after_fifo ||
    fail responsive_after_fifo

# a file that is not JSON: named, its content never echoed
printf 'root:$6$topsecrethash:19000:0:99999:7:::\n' > "$W/shadow"
out=$(ctl start "$W/shadow" 2>&1) && fail nonjson_refused || ok nonjson_refused
echo "$out" | grep -q "$W/shadow" && ! echo "$out" | grep -q "topsecret\|root" &&
    ok content_not_echoed || fail content_not_echoed "$out"
vt_daemon_stop

# E: flip one bit in a middle record of the finished scan's journal
cp "$S/journal" "$W/journal.orig"
size=$(stat -c %s "$S/journal")
python3 - "$S/journal" <<'PY'
import sys
p = sys.argv[1]; b = bytearray(open(p, "rb").read())
b[len(b) // 2] ^= 0x10
open(p, "wb").write(b)
PY
cp "$S/journal" "$W/journal.flipped"
(cd "$S" && find captures -type f -exec md5sum {} + | sort) > "$W/captures.before"
vt_daemon_start
# bounded: give a wrongful resume time to start homing
i=0; while [ $i -lt 20 ] && ! grep -q "not resumed" "$W/daemon.log"; do sleep 0.1; i=$((i + 1)); done
st=$(status_field state)
case $st in homing|running|paused) fail flip_not_resumed "$st" ;; *) ok flip_not_resumed ;; esac
cmp -s "$S/journal" "$W/journal.flipped" && ok flip_journal_kept_every_byte ||
    fail flip_journal_kept_every_byte "$(stat -c %s "$S/journal") of $size bytes"
(cd "$S" && find captures -type f -exec md5sum {} + | sort) > "$W/captures.after"
cmp -s "$W/captures.before" "$W/captures.after" && ok flip_captures_untouched || fail flip_captures_untouched
ctl list --json > "$W/list.json"
[ "$(jq -r --arg id "$ID" '.scans[] | select(.scan_id == $id) | .state' "$W/list.json")" = damaged ] &&
    jq -r --arg id "$ID" '.scans[] | select(.scan_id == $id) | .problem' "$W/list.json" | grep -q "offset [0-9]" &&
    ok flip_listed_damaged_with_offset || fail flip_listed_damaged_with_offset "$(cat "$W/list.json")"
out=$(ctl resume "$ID" 2>&1) && fail flip_resume_refused "$out" ||
    { echo "$out" | grep -q "offset" && ok flip_resume_refused || fail flip_resume_refused "$out"; }
cmp -s "$S/journal" "$W/journal.flipped" && ok flip_journal_kept_after_resume || fail flip_journal_kept_after_resume
vt_daemon_stop
cp "$W/journal.orig" "$S/journal"

# the plan bound to the journal: an unfinished scan whose plan.json was swapped
vt_daemon_start
ctl start small >/dev/null || fail start_second
vt_wait_steps 3 120 || fail reach_step_3
vt_daemon_kill9
S2=$(ls -d "$W"/spool/*-small* | grep -v "^$S\$" | head -n1)
cp "$S2/journal" "$W/journal2.orig"
jq '.reflectance.rotations = 1' "$S2/plan.json" > "$W/plan.swapped" && cp "$W/plan.swapped" "$S2/plan.json"
vt_sim_stop
vt_sim_start "$W/plans/small.json" --no-noise
vt_daemon_start
i=0; while [ $i -lt 50 ] && ! grep -q "not the file the scan began with" "$W/daemon.log"; do sleep 0.1; i=$((i + 1)); done
grep -q "plan.json is not the file the scan began with" "$W/daemon.log" && ok swapped_plan_refused ||
    fail swapped_plan_refused "$(tail -3 "$W/daemon.log")"
st=$(status_field state)
case $st in homing|running|paused|done) fail swapped_plan_not_run "$st" ;; *) ok swapped_plan_not_run ;; esac
cmp -s "$S2/journal" "$W/journal2.orig" && ok swapped_plan_journal_kept || fail swapped_plan_journal_kept

# a deleted journal: the scan stays listed, as damaged
rm "$S2/journal"
ctl list --json > "$W/list2.json"
[ "$(jq -r --arg id "$(basename "$S2")" '.scans[] | select(.scan_id == $id) | .state' "$W/list2.json")" = damaged ] &&
    ok deleted_journal_listed || fail deleted_journal_listed "$(cat "$W/list2.json")"
vt_daemon_stop
vt_sim_stop
[ "$failures" -eq 0 ]
