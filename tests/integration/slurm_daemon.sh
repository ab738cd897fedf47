#!/bin/sh
# slurm_daemon — scannerd with `pool = slurm` (daemon/slurm.h, issue 18) on a
# short scan, against a real single-node Slurm cluster (slurm_lib.inc) in the
# test's private network namespace. The node is drained first, so the scan's
# alpha jobs sit PENDING: scannerd has submitted them (one journaled
# submission each) and `scanctl status` shows them queued (slurm); scannerd
# is then killed -9 and restarted: it follows the jobs in flight under their
# recorded ids instead of submitting them again. One pending job is
# cancelled: it leaves the queue without a result and is resubmitted
# (attempt 2). The node resumed, every job completes, the hull follows the
# alpha jobs, `scanctl jobs` shows the spool's counts, and the fits are
# byte-identical to the local pool's (scanpool on the same capture sets).
# Skips (with why) without root, the packages or namespaces. Every daemon it
# started is stopped by pid on exit.
T_NAME=slurm_daemon
. tests/integration/slurm_lib.inc
sl_need
sl_enter_netns "$@"
. tests/integration/daemon_lib.inc
vt_setup
cp "$PWD/$BUILD/bin/scanfit" "$PWD/$BUILD/bin/scanpool" "$BIN/" || exit 1
vt_cleanup_slurm() { sl_stop; vt_cleanup; }
trap vt_cleanup_slurm EXIT INT TERM
vt_pool_plan
vt_calibrate "$W/plans/pool.json" pool
sl_start "$W/cluster" 2 || { fail cluster_up "$(tail -n 3 "$W"/cluster/log/*.log)"; exit 1; }
ok cluster_up
scontrol update NodeName=vtnode State=DRAIN Reason=vitrine-test || fail drain
vt_sim_start "$W/plans/pool.json"
vt_conf "pool = slurm" "slurm_poll_ms = 200" "slurm_time_limit = 5:00" "job_attempts = 3"
vt_daemon_start
grep -q "fitting jobs go to Slurm" "$W/daemon.log" && ok backend_slurm || fail backend_slurm

out=$(ctl start pool) && ok start || fail start "$out"
vt_wait_state 'done|aborted|faulted' 300 | grep -qx done && ok scan_done || fail scan_done
S=$(ls -d "$W"/spool/*-pool | head -n 1)
# the two alpha jobs are submitted and pending on the drained node
i=0
while [ "$(squeue -h -t PD -o %i | wc -l)" -lt 2 ] && [ $i -lt 200 ]; do sleep 0.1; i=$((i + 1)); done
[ "$(squeue -h -t PD -o %j | grep -c '^vt-alpha-p000-c[01]$')" = 2 ] && ok alpha_pending || fail alpha_pending "$(squeue -h)"
i=0
while ! ctl status | grep -q "^jobs: .* 5 queued, 0 running, 0 done, 0 failed (slurm)" && [ $i -lt 100 ]; do sleep 0.1; i=$((i + 1)); done
ctl status | grep -q "^jobs: .* 5 queued, 0 running, 0 done, 0 failed (slurm)" && ok status_shows_slurm ||
    fail status_shows_slurm "$(ctl status | grep jobs)"

# killed and restarted: the jobs in flight are followed, not submitted again
vt_daemon_kill9
vt_daemon_start
i=0
while ! grep -q "followed under their Slurm job ids" "$W/daemon.log" && [ $i -lt 100 ]; do sleep 0.1; i=$((i + 1)); done
grep "fitting jobs taken up" "$W/daemon.log" | tail -n 1 | grep -q "5 unfinished fitting jobs taken up (2 followed under their Slurm job ids, 3 to submit)" &&
    ok restart_follows || fail restart_follows "$(grep 'fitting jobs taken up' "$W/daemon.log" | tail -n 1)"
# one of them cancelled while pending: gone without a result, resubmitted
victim=$(squeue -h -t PD -n vt-alpha-p000-c1 -o %i | head -n 1)
scancel "$victim"
i=0
while ! grep -q "Slurm job $victim ended .*resubmitting (attempt 2 of 3)" "$W/daemon.log" && [ $i -lt 100 ]; do
    sleep 0.1; i=$((i + 1))
done
grep -q "Slurm job $victim ended .*resubmitting (attempt 2 of 3)" "$W/daemon.log" && ok cancelled_resubmitted ||
    fail cancelled_resubmitted "$(grep "$victim" "$W/daemon.log" | tail -n 2)"

# the hull's end is notified as the local builder's (scan.hull_done), bounded
python3 - "$W/ctl.sock" > "$W/hull_done.json" 2>&1 <<'PY' &
import json, socket, sys, time
s = socket.socket(socket.AF_UNIX); s.settimeout(240); s.connect(sys.argv[1])
f = s.makefile("rw")
f.write('{"jsonrpc":"2.0","method":"events.subscribe","params":{"events":["state"]},"id":1}\n'); f.flush()
end = time.time() + 240
while time.time() < end:
    m = json.loads(f.readline())
    if m.get("method") == "scan.hull_done":
        print(json.dumps(m["params"])); sys.exit(0)
sys.exit(1)
PY
LISTEN_PID=$!
sleep 0.5
scontrol update NodeName=vtnode State=RESUME || fail resume_node
i=0
while [ $i -lt 1200 ]; do
    j=$(ctl status --json | jq -c .jobs)
    [ "$(echo "$j" | jq '.queued + .running')" = 0 ] && break
    sleep 0.1; i=$((i + 1))
done
echo "    jobs: $j"
[ "$(echo "$j" | jq '.done')" = 5 ] && [ "$(echo "$j" | jq '.failed')" = 0 ] &&
    [ "$(echo "$j" | jq '.resubmitted')" = 1 ] && ok every_job_done || fail every_job_done "$j"
l=$(vt_wait_hull pool)
[ -s "$S/model/hull.bin" ] && echo "$l" | grep -q "built by Slurm job" && ok hull_by_slurm || fail hull_by_slurm "$l"
wait $LISTEN_PID
jq -e '.ok and .points > 0 and .views == 2 and .backend == "slurm"' "$W/hull_done.json" > /dev/null &&
    ok hull_done_notified || fail hull_done_notified "$(cat "$W/hull_done.json")"
ctl jobs "$(basename "$S")" | grep -q "^jobs: .* 0 queued, 0 running, 5 done, 0 failed (spool)" && ok scanctl_jobs ||
    fail scanctl_jobs "$(ctl jobs "$(basename "$S")" 2>&1)"
# submissions journaled: one for every job but the cancelled one, which has two
notes=$(python3 - "$S/jobs.journal" <<'EOF'
import json, struct, sys, collections
data, off, c = open(sys.argv[1], 'rb').read(), 0, collections.Counter()
while off + 24 <= len(data):
    magic, ln, seq, typ = struct.unpack_from('<4sIQH', data, off)
    r = json.loads(data[off + 20:off + 20 + ln]); off += 24 + ln
    if typ == 6 and r.get('event') == 'slurm.submitted':
        c[r['job']] += 1
print(' '.join('%s=%d' % (k.replace(' ', '/'), v) for k, v in sorted(c.items())))
EOF
)
[ "$notes" = "alpha/p000/c0=1 alpha/p000/c1=2 envmatte/p000/c0=1 hull=1 pca/p000/c0=1 pca/p000/c1=1" ] &&
    ok submissions_journaled || fail submissions_journaled "$notes"

# the local pool on the same capture sets: the same files
for c in 0 1; do
    mkdir -p "$W/pool/c$c"
    "$BIN/scanpool" --workers 2 "$S/captures/p000/c$c" --out "$W/pool/c$c" > "$W/pool-c$c.log" 2>&1
done
same=0 nf=0
for c in 0 1; do
    for f in $(cd "$W/pool/c$c" && ls *.exr *.bin); do
        nf=$((nf + 1)); cmp -s "$W/pool/c$c/$f" "$S/fit/p000/c$c/$f" && same=$((same + 1))
    done
done
[ $nf -ge 7 ] && [ $same = $nf ] && ok fits_identical_to_local_pool || fail fits_identical_to_local_pool "$same of $nf"
vt_daemon_stop
sl_stop
[ -z "$(ps -eo pid,cmd | grep -E 'slurm(ctld|d) |munged ' | grep -F "$W" | grep -v grep)" ] && ok daemons_stopped ||
    fail daemons_stopped "$(ps -eo pid,cmd | grep -F "$W" | grep -v grep)"
exit $failures
