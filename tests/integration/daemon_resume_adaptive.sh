#!/bin/sh
# Adaptive exposure (issue 16, plan exposure.mode "adaptive"): a scan whose
# HDR steps shoot, from the second position on, the subset of the bracket
# that the same step one position before calls for. scannerd is killed
# mid-bracket (crash point capture.bracket: an exposure's trigger) at three
# places, restarted with the simulated rig each time, and the final spool —
# merged captures with their variance, and the raw exposures actually shot
# — is byte-identical to an uninterrupted run's: a resumed step meters from
# the capture file the uninterrupted run metered from in memory.
T_NAME=daemon_resume_adaptive
. tests/integration/daemon_lib.inc
vt_enter_netns "$@"
vt_setup
cat > "$W/plans/small.json" <<'EOP'
{"format": "vitrine-scan-plan", "version": 1, "name": "small",
 "turntable": {"positions": 3, "start_deg": 0, "step_deg": 30},
 "exposure": {"bracket_us": [2000, 8000, 32000, 128000], "single_us": 8000, "hdr": true,
              "mode": "adaptive", "target_rel_sd": 0.01},
 "alpha": {"cameras": [0, 1, 2, 3, 4, 5], "monitor": "all", "hdr": false,
           "backdrops": [{"wavelength_px": 37, "direction": [1, 0], "phase": 0}]},
 "envmatte": {"cameras": [0, 4, 5], "black": true, "white": true,
              "sweeps": [{"name": "h", "direction": [1, 0], "count": 3, "sigma_px": 24}]},
 "reflectance": {"cameras": [0, 1, 2, 3, 4, 5], "rotations": 1, "rotation_step_deg": 24,
                 "lights": [0, 2]},
 "keep": {"raw_exposures": true}}
EOP
mkdir -p "$W/spoolA" "$W/spoolB"
vt_calibrate "$W/plans/small.json" small "$W/spoolA"
vt_refs_copy "$W/spoolA" "$W/spoolB"
vt_sim_start "$W/plans/small.json"

# run A: uninterrupted
vt_conf "spool_dir = $W/spoolA"
vt_daemon_start
ctl start small >/dev/null || fail start_a
vt_wait_state done 300 >/dev/null && ok uninterrupted_done || fail uninterrupted_done
vt_daemon_stop

# run B: killed mid-bracket three times (the N-th exposure trigger after each start)
vt_conf "spool_dir = $W/spoolB"
first=1
for n in 9 17 13; do
    export VT_CRASHPOINT=capture.bracket:$n
    vt_daemon_start
    unset VT_CRASHPOINT
    if [ $first = 1 ]; then ctl start small >/dev/null || fail start_b; first=0; fi
    i=0
    while [ $i -lt 600 ] && kill -0 "$DAEMON_PID" 2>/dev/null; do sleep 0.1; i=$((i + 1)); done
    kill -0 "$DAEMON_PID" 2>/dev/null && fail "killed_at_trigger_$n" "still running"
    wait "$DAEMON_PID" 2>/dev/null; DAEMON_PID=
    ok "killed_at_trigger_$n"
    vt_sim_stop
    vt_sim_start "$W/plans/small.json"
done
vt_daemon_start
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
# adaptive for real: position 0 shoots whole brackets, later positions fewer raw exposures
# (alpha is single-exposure; HDR steps: 3 sweeps + black + white on 3 cameras, 2 lights on 6)
r0=$(find "$A/captures/p000" -name '*.e[0-9].exr' | wc -l)
r2=$(find "$A/captures/p002" -name '*.e[0-9].exr' | wc -l)
echo "    raw exposures shot: position 0: $r0, position 2: $r2"
[ "$r0" -eq $(( (5 * 3 + 2 * 6) * 4 + 6 )) ] && ok first_position_whole_brackets || fail first_position_whole_brackets "$r0"
[ "$r2" -lt "$r0" ] && ok later_positions_fewer_exposures || fail later_positions_fewer_exposures "$r2 of $r0"
# every merged capture carries its variance
f=$(find "$A/captures/p001" -name 'sweep-h-000.exr' | head -n1)
"$BIN/scanfit" --help >/dev/null 2>&1
python3 - "$f" <<'PY' && ok variance_channel || fail variance_channel
import sys
d = open(sys.argv[1], "rb").read(4096)
sys.exit(0 if b"variance.R" in d and b"flags" in d else 1)
PY
vt_daemon_stop
vt_sim_stop
[ "$failures" -eq 0 ]
