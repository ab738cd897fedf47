#!/bin/sh
# The opacity hull survives a restart: scannerd killed (-9) when the scan is
# done, after its last viewpoint but before <scan>/model/hull.bin, queues
# the fits that never finished again on restart and builds the hull once the
# silhouettes are in; every fit ends up done exactly once in jobs.journal. A
# second restart, with the hull in place, builds nothing.
T_NAME=daemon_hull_resume
. tests/integration/daemon_lib.inc
vt_enter_netns "$@"
vt_setup
vt_pool_plan
vt_calibrate "$W/plans/pool.json" pool
vt_sim_start "$W/plans/pool.json"
vt_conf "workers = 2"
vt_daemon_start

out=$(ctl start pool) && ok start || fail start "$out"
# killed as soon as the scan is done: its fits (and so the hull) are still to come
vt_wait_state done 300 >/dev/null && ok scan_done || fail scan_done "$(status_field state)"
vt_daemon_kill9
S=$(ls -d "$W"/spool/*-pool | head -n1)
# should the hull have won the race, this is the same state: killed before hull.bin
rm -f "$S/model/hull.bin"
[ ! -e "$S/model/hull.bin" ] && ok no_hull_after_kill || fail no_hull_after_kill

mv "$W/daemon.log" "$W/daemon.log.1"
vt_daemon_start
l=$(vt_wait_hull pool)
grep -q "is done but has no hull" "$W/daemon.log" && ok hull_requeued_on_restart ||
    fail hull_requeued_on_restart "$(tail -n 3 "$W/daemon.log")"
[ -s "$S/model/hull.bin" ] && echo "$l" | grep -q "points from 2 viewpoints" && ok hull_built_after_restart ||
    fail hull_built_after_restart "$l"
echo "    $l" | sed 's/^ *info scannerd: /    /'

# every fit done once: alpha c0 c1, envmatte c0, pca c0 c1 (bounded wait on the counts)
i=0
while [ $i -lt 600 ]; do
    j=$(ctl status --json | jq -c .jobs)
    [ "$(echo "$j" | jq '.queued + .running')" = 0 ] && break
    sleep 0.1; i=$((i + 1))
done
if python3 - "$S" > "$W/jobs.out" 2>&1 <<'PY'
import json, os, struct, sys
data, off, recs = open(os.path.join(sys.argv[1], 'jobs.journal'), 'rb').read(), 0, []
while off + 24 <= len(data):
    magic, ln, seq, typ = struct.unpack_from('<4sIQH', data, off)
    assert magic == b'VTJR' and typ == 5, 'bad journal record at %d' % off
    recs.append(json.loads(data[off + 20:off + 20 + ln]))
    off += 24 + ln
done = sorted((r['stage'], os.path.basename(r['input'])) for r in recs if r['ok'])
want = [('alpha', 'c0'), ('alpha', 'c1'), ('envmatte', 'c0'), ('pca', 'c0'), ('pca', 'c1')]
print('ok jobs:', done)
sys.exit(0 if done == want else 1)
PY
then ok every_fit_done_once; else fail every_fit_done_once "$(cat "$W/jobs.out")"; fi

# with the hull in place a restart builds nothing
vt_daemon_stop
mv "$W/daemon.log" "$W/daemon.log.2"
vt_daemon_start
ctl status > /dev/null
vt_daemon_stop
! grep -q "has no hull\|building the hull" "$W/daemon.log" && ok no_rebuild_with_hull ||
    fail no_rebuild_with_hull "$(grep hull "$W/daemon.log")"
vt_sim_stop
exit $failures
