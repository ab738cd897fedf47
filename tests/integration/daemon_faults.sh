#!/bin/sh
# Every scansim fault during one scan, each synchronised on the daemon's own
# state events: lost packets (frames retried and counted), a camera that
# vanishes (paused -> resumed by itself), a stalled turntable (paused with
# the reason -> `scanctl resume`), the light array unplugged (paused ->
# resumed on replug), the spool disk nearly full (paused before a write,
# resumed when space is back). The scan completes with every capture.
T_NAME=daemon_faults
. tests/integration/daemon_lib.inc
vt_enter_netns "$@"
vt_setup
vt_small_plan
# six positions, so moves remain for the turntable fault whatever the machine's speed
sed -i 's/"positions": 2,/"positions": 6,/' "$W/plans/small.json"
grep -q '"positions": 6,' "$W/plans/small.json" || fail plan_positions
vt_calibrate "$W/plans/small.json" small   # the alpha references, on the empty rig
vt_sim_start "$W/plans/small.json"
# min_free_mb 2 GiB below the free space (half of it on a small disk): other
# writers on a shared disk (a bench beside the tests) must not reach it before
# the filler below does (300 MiB was crossed by a judge writing its spools:
# stall_pauses saw "disk")
avail() { df -m --output=avail "$W/spool" | tail -n1 | tr -d ' '; }
free=$(avail)
min_free=$((free - (free / 2 < 2048 ? free / 2 : 2048)))
vt_conf "min_free_mb = $min_free"
vt_daemon_start

rig() { ctl rig --json | jq -r "$1"; }
# Faults are injected while the operator holds the scan paused at a step
# boundary, so each meets the next device call whatever the machine's speed.
held() { vt_wait_state paused 60 "paused by" >/dev/null; }

vt_fault '{"device": "camera:0", "fault": "packet_loss", "ratio": 0.03}' || fail inject_loss
ctl start small >/dev/null && ok start || fail start
vt_wait_steps 3 60 && ok progress_under_packet_loss || fail progress_under_packet_loss
ctl pause >/dev/null; held || fail hold_1
vt_fault '{"device": "camera:0", "fault": "packet_loss", "end": true}' || fail end_loss
r=$(rig '.cameras[0].retries')
[ "${r:-0}" -gt 0 ] && ok lost_packets_retried || fail lost_packets_retried "retries ${r:-none}"

# a camera vanishes: paused with the reason; it comes back: resumed by itself.
# It stays away until told, so a slow machine's retries cannot outlast it.
vt_fault '{"device": "camera:4", "fault": "vanish"}' || fail inject_vanish
ctl resume >/dev/null
vt_wait_state paused 60 camera >/dev/null && ok camera_gone_pauses || fail camera_gone_pauses
vt_fault '{"device": "camera:4", "fault": "vanish", "end": true}' || fail end_vanish
vt_wait_state running 60 >/dev/null || fail camera_resume_seen
ctl pause >/dev/null
held && ok camera_back_resumes || fail camera_back_resumes
r=$(ctl status --json | jq -r '.last_fault.active')
[ "$r" = false ] && ok fault_cleared || fail fault_cleared "$r"
r=$(rig '.cameras[4].reconnects')
[ "${r:-0}" -ge 1 ] && ok camera_reconnect_counted || fail camera_reconnect_counted "${r:-none}"

# the object turntable stalls on the next move: paused until the operator resumes
vt_fault '{"device": "turntable:object", "fault": "stall"}' || fail inject_stall
ctl resume >/dev/null
vt_wait_state paused 60 stall >/dev/null && ok stall_pauses || fail stall_pauses "$(status_field pause_reason)"
vt_fault '{"device": "turntable:object", "fault": "stall", "end": true}' || fail end_stall
ctl resume >/dev/null && ok operator_resume || fail operator_resume
ctl pause >/dev/null
held && ok stall_resumed || fail stall_resumed

# the light array is unplugged: paused; replugged: resumed by itself
vt_fault '{"device": "lights", "fault": "unplug"}' || fail inject_unplug
ctl resume >/dev/null
vt_wait_state paused 60 lights >/dev/null && ok unplug_pauses || fail unplug_pauses "$(status_field pause_reason)"
ctl pause >/dev/null
vt_fault '{"device": "lights", "fault": "unplug", "end": true}' || fail end_unplug
held && ok replug_resumes || fail replug_resumes
r=$(rig '.lights.reopens')
[ "${r:-0}" -ge 1 ] && ok lights_reopen_counted || fail lights_reopen_counted "${r:-none}"

# the spool disk nearly full before the next write: a filler that leaves
# 300 MiB less than min_free_mb, whatever the disk holds now
fill=$(($(avail) - min_free + 300))
[ "$fill" -gt 0 ] || fail filler_size "$fill"
fallocate -l "${fill}M" "$W/spool/filler" 2>/dev/null || dd if=/dev/zero of="$W/spool/filler" bs=1M count="$fill" 2>/dev/null
ctl resume >/dev/null
vt_wait_state paused 60 disk >/dev/null && ok low_disk_pauses || fail low_disk_pauses "$(status_field pause_reason)"
rm -f "$W/spool/filler"

vt_wait_state done 120 >/dev/null && ok scan_completes || fail scan_completes "$(status_field state)"
vt_check_all_captures all_captures_after_faults small
# (the captures: the fitting jobs may still be writing under fit/)
[ -z "$(find "$S/captures" "$W/spool/references" -name '*.tmp')" ] && ok nothing_partial || fail nothing_partial
vt_daemon_stop
vt_sim_stop
[ "$failures" -eq 0 ]
