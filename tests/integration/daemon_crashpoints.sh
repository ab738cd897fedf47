#!/bin/sh
# Crash points (issue 17): scannerd killed (SIGKILL, from inside, at a named
# point: lib/crashpoint.h) at VT_CRASH_POINTS seeded random points of a
# calibration and a scan — inside the committer's batch (files synced,
# renamed one by one, folders synced, steps journalled one by one), in the
# fsync pool, after a step's files are written but not committed, after a
# position's captures.json, before a calibration's index, between a journal
# write and its sync — restarted each time (and the simulated rig with it,
# a power cut), and the final references and captures compared byte for
# byte with an uninterrupted run's.
#   VT_CRASH_POINTS (default 4; `make bench` runs 24), VT_CRASH_SEED (printed).
# With VT_POWERCUT=1 (tests/integration/daemon_powercut.sh) each kill is a
# power cut: the tracer of tests/powercut/powercut.h runs in scannerd, and
# before the restart everything not yet made durable by an fsync (a file's
# data, a folder's names) is undone by powercut_restore.
T_NAME=${T_NAME:-daemon_crashpoints}
POWERCUT=${VT_POWERCUT:-0}
. tests/integration/daemon_lib.inc
vt_enter_netns "$@"
vt_setup
vt_small_plan
N=${VT_CRASH_POINTS:-4}
SEED=${VT_CRASH_SEED:-4711}
echo "    $N crash points, seed $SEED (VT_CRASH_SEED=$SEED to repeat)"
mkdir -p "$W/spoolA" "$W/spoolB"
: > "$W/kills"

# the daemon with a crash point armed (or counting: VT_CRASHPOINT=count);
# a power cut's tracer beside it ($2: the spool it traces)
PC_BUILD=$(cd "$BUILD" && pwd)
PC_LIB=$PC_BUILD/lib/libvtpowercut.so PC_RESTORE=$PC_BUILD/tests/powercut_restore
PC_N=0
cp_daemon_start() {
    export VT_CRASHPOINT=$1
    if [ "$POWERCUT" = 1 ] && [ -n "${2:-}" ]; then
        PC_N=$((PC_N + 1)) PC_STATE=$W/powercut.$PC_N
        saved_usb=$USB_ENV
        USB_ENV=$(echo "$USB_ENV" | sed "s|LD_PRELOAD=\([^ ]*\)|LD_PRELOAD=\1:$PC_LIB|")
        case $USB_ENV in *LD_PRELOAD=*) ;; *) USB_ENV="$USB_ENV LD_PRELOAD=$PC_LIB" ;; esac
        export VT_POWERCUT_ROOT=$2 VT_POWERCUT_STATE=$PC_STATE
        vt_daemon_start
        USB_ENV=$saved_usb
        unset VT_POWERCUT_ROOT VT_POWERCUT_STATE
    else
        vt_daemon_start
    fi
    unset VT_CRASHPOINT
}
# wait (bounded) until the daemon died or the run is in a state matching $1 (ERE)
cp_wait_end() {
    i=0
    while [ $i -lt 1200 ]; do
        kill -0 "$DAEMON_PID" 2>/dev/null || { wait "$DAEMON_PID" 2>/dev/null; DAEMON_PID=; return 0; }
        st=$(status_field state 2>/dev/null)
        echo "$st" | grep -Eqx "$1" && return 0
        sleep 0.1; i=$((i + 1))
    done
    return 1
}
# points passed by the uninterrupted run A, with how often: "NAME COUNT" lines
cp_counts() {
    grep "^crashpoint $1 " "$W/daemon.log" | awk '{ print $3, $4 }' > "$W/counts.$2"
}
# pick point k of n (seeded): "NAME:N" with N at most a 2n-th of its count in run A,
# so that n kills cannot finish the run before the last one
cp_pick() {
    awk -v seed="$SEED" -v k="$1" -v n="$3" 'BEGIN { srand(seed * 1000 + k) }
        { name[NR] = $1; cnt[NR] = $2 }
        END { i = 1 + int(rand() * NR); m = int(cnt[i] / (2 * n)); if (m < 1) m = 1
              printf "%s:%d\n", name[i], 1 + int(rand() * m) }' "$W/counts.$2"
}
# run a run of kind $1 (calib|scan) to its end through $2 kills; $3 starts it
cp_killed_run() {
    kind=$1 kills=$2 plan_file=$3 spool=$4; shift 4
    k=1
    while [ $k -le "$kills" ]; do
        pt=$(cp_pick "$k$kind" "$kind" "$kills")
        if [ $k -eq 1 ]; then cp_daemon_start "$pt" "$spool"; "$@" >/dev/null || fail "start_$kind"
        else cp_daemon_start "$pt" "$spool"; fi
        cp_wait_end 'done|aborted|faulted' || { fail "${kind}_kill_$k" "neither killed nor ended"; return; }
        if [ -z "$DAEMON_PID" ]; then
            echo "$kind $pt" >> "$W/kills"
            if [ "$POWERCUT" = 1 ]; then
                "$PC_RESTORE" "$PC_STATE" > "$W/restore.$PC_N" 2>&1 ||
                    fail "${kind}_powercut_$k" "$(tail -2 "$W/restore.$PC_N")"
                tail -n1 "$W/restore.$PC_N" | sed "s/^/    $kind $pt: /"
            fi
        else
            echo "    $kind: point $pt not reached before the end"
            vt_daemon_stop
            return
        fi
        # the rig restarts too (a power cut; see daemon_resume)
        vt_sim_stop
        vt_sim_start "$plan_file" $SIM_EXTRA
        k=$((k + 1))
    done
    vt_daemon_start
    vt_wait_state done 300 >/dev/null || fail "${kind}_done_after_kills" "$(status_field state)"
    vt_daemon_stop
}

NC=$(( N / 4 )); [ $NC -lt 1 ] && NC=1
NS=$(( N - NC ))

# calibration: A uninterrupted (counting the points), B killed NC times
SIM_EXTRA="--scene none"
vt_sim_start "$W/plans/small.json" $SIM_EXTRA
vt_conf "spool_dir = $W/spoolA"
cp_daemon_start count
ctl calibrate small >/dev/null || fail calibrate_a
vt_wait_state done 300 >/dev/null || fail calibrate_a_done
APID=$DAEMON_PID
vt_daemon_stop
cp_counts "$APID" calib
vt_conf "spool_dir = $W/spoolB" "resume_on_start = yes"
cp_killed_run calib "$NC" "$W/plans/small.json" "$W/spoolB" ctl calibrate small
vt_sim_stop
cmp -s "$W/spoolA/references/small/references.json" "$W/spoolB/references/small/references.json" 2>/dev/null
(cd "$W/spoolA/references/small" && find . -name '*.exr' | sort) > "$W/refsA"
(cd "$W/spoolB/references/small" && find . -name '*.exr' | sort) > "$W/refsB"
d=0; while read -r f; do cmp -s "$W/spoolA/references/small/$f" "$W/spoolB/references/small/$f" || d=$((d + 1)); done < "$W/refsA"
[ -s "$W/refsA" ] && cmp -s "$W/refsA" "$W/refsB" && [ $d -eq 0 ] && [ -s "$W/spoolB/references/small/references.json" ] &&
    ok calibration_identical || fail calibration_identical "$d files differ; $(diff "$W/refsA" "$W/refsB" | head -3)"

# scan: A uninterrupted, B killed NS times
SIM_EXTRA=--no-noise
vt_sim_start "$W/plans/small.json" $SIM_EXTRA
vt_conf "spool_dir = $W/spoolA"
cp_daemon_start count
ctl start small >/dev/null || fail start_a
vt_wait_state done 300 >/dev/null || fail scan_a_done
APID=$DAEMON_PID
vt_daemon_stop
cp_counts "$APID" scan
vt_conf "spool_dir = $W/spoolB" "resume_on_start = yes"
cp_killed_run scan "$NS" "$W/plans/small.json" "$W/spoolB" ctl start small
vt_sim_stop

hits=$(wc -l < "$W/kills")
echo "    killed at $hits points:" $(awk '{ print $2 }' "$W/kills" | sed 's/:[0-9]*$//' | sort | uniq -c | awk '{ printf "%s x%s, ", $2, $1 }')
[ "$hits" -ge "$N" ] && ok "killed_at_${N}_points" || fail "killed_at_${N}_points" "only $hits"
A=$(ls -d "$W"/spoolA/*-small) B=$(ls -d "$W"/spoolB/*-small)
(cd "$A/captures" && find . -type f | sort) > "$W/filesA"
(cd "$B/captures" && find . -type f | sort) > "$W/filesB"
cmp -s "$W/filesA" "$W/filesB" && ok same_file_list || { fail same_file_list; diff "$W/filesA" "$W/filesB" | head; }
d=0; while read -r f; do cmp -s "$A/captures/$f" "$B/captures/$f" || d=$((d + 1)); done < "$W/filesA"
[ $d -eq 0 ] && ok captures_byte_identical || fail captures_byte_identical "$d files differ"
[ -z "$(find "$B" "$W/spoolB/references" -name '*.tmp')" ] && ok no_partial_files || fail no_partial_files
[ "$failures" -eq 0 ]
