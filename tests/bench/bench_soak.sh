#!/bin/sh
# Soak (issue 17): scans of the paper plan at a small size under time
# scaling, back to back for VT_SOAK_MIN minutes (default 30; --quick 3),
# with a seeded random schedule of every fault kind of `scansim serve` (each
# at least VT_SOAK_EACH times, default 5) and observers that connect,
# subscribe, flood the socket and disconnect throughout. Every scan must end
# done with every image (nothing lost); a fault that waits for an operator (a
# stalled drive) is resumed by the script as an operator would. scannerd's RSS, open fds and threads
# are sampled every 10 s; their slopes per hour (least squares, after the
# warm-up: the first 10 % or 2 min) are printed.
#   sh tests/bench/bench_soak.sh [--quick]   VT_SOAK_SEED (printed), VT_SOAK_MIN,
#   VT_SOAK_SIZE (default 32x24), VT_SOAK_SCALE (default 0.01), VT_SOAK_POSITIONS (default 6)
T_NAME=bench_soak
MIN=${VT_SOAK_MIN:-30}
[ "${1:-}" = --quick ] && MIN=${VT_SOAK_MIN:-3}
EACH=${VT_SOAK_EACH:-5}
VT_SOAK_SEED=${VT_SOAK_SEED:-$(date +%s)} SEED=$VT_SOAK_SEED
VT_TEST_SIZE=${VT_SOAK_SIZE:-32x24} VT_TEST_TIME_SCALE=${VT_SOAK_SCALE:-0.01}
export VT_TEST_SIZE VT_TEST_TIME_SCALE VT_SOAK_MIN VT_SOAK_SEED VT_SOAK_EACH
. tests/integration/daemon_lib.inc
vt_enter_netns "$@"
vt_setup
echo "    soak: $MIN min, seed $SEED (VT_SOAK_SEED=$SEED to repeat), each fault kind $EACH times"
jq --argjson n "${VT_SOAK_POSITIONS:-6}" '.turntable.positions = $n' etc/plans/paper.json > "$W/plans/paper.json" || exit 1
DUR=$((MIN * 60))
# the fault schedule: every kind EACH times at seeded random times in the first 90 %
awk -v seed="$SEED" -v each="$EACH" -v dur="$DUR" 'BEGIN {
    srand(seed)
    k[1] = "\"device\": \"camera:%d\", \"fault\": \"packet_loss\", \"ratio\": 0.05"
    k[2] = "\"device\": \"camera:%d\", \"fault\": \"packet_loss\", \"frames\": 2"
    k[3] = "\"device\": \"camera:%d\", \"fault\": \"vanish\""
    k[4] = "\"device\": \"turntable:object\", \"fault\": \"stall\""
    k[5] = "\"device\": \"turntable:lights\", \"fault\": \"silent\""
    k[6] = "\"device\": \"turntable:object\", \"fault\": \"exception\", \"code\": 6, \"count\": 2"
    k[7] = "\"device\": \"lights\", \"fault\": \"unplug\""
    k[8] = "\"device\": \"backdrop:back\", \"fault\": \"frozen\""
    printf "{\"faults\": ["; n = 0
    for (i = 1; i <= 8; i++)
        for (j = 0; j < each; j++) {
            f = sprintf(k[i], int(rand() * 6))
            printf "%s{\"at_s\": %.1f, %s, \"for_s\": %.1f}", n++ ? ", " : "", 5 + rand() * dur * 0.9, f, 1 + rand() * 4
        }
    printf "]}\n"
}' > "$W/faults.json"
vt_sim_start "$W/plans/paper.json" --faults "$W/faults.json"
vt_conf "allow_no_references = yes" "workers = 1" "auto_resume = yes" "log_level = warn"
vt_daemon_start
t0=$(date +%s)
# observers: connect, subscribe, flood status requests, disconnect (bounded by the soak's end)
python3 - "$W/ctl.sock" "$DUR" "$SEED" > "$W/observers.log" 2>&1 <<'PY' &
import random, socket, sys, time
path, dur, seed = sys.argv[1], float(sys.argv[2]), int(sys.argv[3])
rnd = random.Random(seed); end = time.time() + dur; conns = []; sent = 0
while time.time() < end:
    if len(conns) < 12 and rnd.random() < 0.5:
        try:
            s = socket.socket(socket.AF_UNIX); s.settimeout(2); s.connect(path); s.setblocking(False)
            s.send(b'{"jsonrpc":"2.0","method":"events.subscribe","id":1}\n'); conns.append(s)
        except OSError: pass
    for s in list(conns):
        try:
            s.send(b''.join(b'{"jsonrpc":"2.0","method":"scan.status","id":%d}\n' % i for i in range(rnd.randint(1, 200))))
            sent += 1
            if rnd.random() < 0.3: s.recv(1 << 20)
        except BlockingIOError: pass
        except OSError: conns.remove(s); s.close()
        if rnd.random() < 0.05 and s in conns: conns.remove(s); s.close()
    time.sleep(0.2)
print("observer bursts sent:", sent)
PY
OBS_PID=$!
: > "$W/samples"
scans=0 bad=0 resumes=0 paused_at=
while :; do
    if ! ctl start paper >/dev/null 2>&1; then
        # a start answered late (a slow daemon, e.g. under a heap profiler) may
        # still have started the scan: follow it rather than retry for ever
        case $(status_field state 2>/dev/null) in
        homing|running|paused) ;;
        *)
            [ $(( $(date +%s) - t0 )) -gt $((DUR + 1800)) ] && break
            sleep 1; continue ;;
        esac
    fi
    scans=$((scans + 1))
    while :; do
        st=$(status_field state 2>/dev/null)
        now=$(date +%s)
        if [ $(( (now - t0) % 10 )) -eq 0 ] || [ ! -s "$W/samples" ]; then
            p=$DAEMON_PID
            rss=$(awk '/^VmRSS/ { print $2 }' /proc/$p/status 2>/dev/null)
            thr=$(awk '/^Threads/ { print $2 }' /proc/$p/status 2>/dev/null)
            fds=$(ls /proc/$p/fd 2>/dev/null | wc -l)
            [ -n "$rss" ] && echo "$((now - t0)) $rss $fds $thr" >> "$W/samples"
        fi
        case $st in done|aborted|faulted) break ;; esac
        # the operator: a fault that waits for one (a stalled drive) is resumed
        # once the simulator has ended it (every fault here lasts at most 5 s)
        if [ "$st" = paused ] && [ "$(status_field last_fault 2>/dev/null)" != null ]; then
            paused_at=${paused_at:-$now}
            if [ $((now - paused_at)) -ge 8 ]; then
                ctl resume >/dev/null 2>&1 && resumes=$((resumes + 1))
                paused_at=
            fi
        else
            paused_at=
        fi
        [ $((now - t0)) -gt $((DUR + 1800)) ] && break
        sleep 1
    done
    want=$(status_field images_expected)
    S=$(ls -dt "$W"/spool/*-paper* | head -n1)
    got=$(find "$S/captures" -name '*.exr' ! -name '*-ref.exr' | wc -l)
    if [ "$st" = done ] && [ "$got" -eq "$want" ]; then :; else
        bad=$((bad + 1)); echo "    scan $scans: $st, $got of $want images"; fi
    [ $(( $(date +%s) - t0 )) -ge "$DUR" ] && break
done
wait "$OBS_PID" 2>/dev/null
elapsed=$(( $(date +%s) - t0 ))
injected=$(grep -c "fault" "$W/sim.log" 2>/dev/null)
echo "| soak | minutes | scans | scans incomplete | faults scheduled | RSS slope KiB/h | fds slope /h | threads slope /h |"
echo "|---|---|---|---|---|---|---|---|"
# slopes after the warm-up (devices opened, buffers allocated): the first 10 % or 2 min
warm=$((DUR / 10)); [ $warm -lt 120 ] && warm=120
awk -v min="$(echo "scale=1; $elapsed / 60" | bc)" -v scans="$scans" -v bad="$bad" -v nf="$((EACH * 8))" -v warm="$warm" '
    $1 < warm { next }
    { n++; x += $1; xx += $1 * $1; for (k = 2; k <= 4; k++) { y[k] += $k; xy[k] += $1 * $k } }
    END { d = n * xx - x * x
          for (k = 2; k <= 4; k++) s[k] = d > 0 ? (n * xy[k] - x * y[k]) / d * 3600 : 0
          printf "| seed %s | %s | %d | %d | %d | %.0f | %.1f | %.1f |\n", ENVIRON["VT_SOAK_SEED"], min, scans, bad, nf, s[2], s[3], s[4] }' "$W/samples"
mkdir -p "$BUILD/bench" && cp "$W/samples" "$BUILD/bench/soak-samples.txt"
n=$(wc -l < "$W/samples")
echo "    samples (s, RSS KiB, fds, threads) at 0, 25, 50, 75, 100 %:" \
    $(for q in 1 $((n / 4)) $((n / 2)) $((3 * n / 4)) "$n"; do sed -n "${q}p" "$W/samples" | tr ' ' '/'; done)
echo "    all samples: $BUILD/bench/soak-samples.txt; $(cat "$W/observers.log"); operator resumes after faults: $resumes"
vt_daemon_stop
vt_sim_stop
[ $bad -eq 0 ] && ok soak_nothing_lost || fail soak_nothing_lost "$bad of $scans scans incomplete"
[ "$failures" -eq 0 ]
