#!/bin/sh
# scannerd's worker pool in a real scan: each viewpoint's alpha, envmatte and
# pca jobs are queued when its captures.json is written, run in the forked
# workers, and their results land in <scan>/fit/p<pos>/c<cam> and in
# <scan>/jobs.journal; `scanctl status` shows the job counts. The alpha
# references come from a calibration run on the empty rig first, so every
# viewpoint's capture set loads: both alpha fits, camera 0's envmatte and
# both pca fits succeed; camera 1 takes no sweeps in this plan, so its
# envmatte fit is skipped (not queued, not failed). Every job result equals
# `scanfit` on the same capture set (same files byte for byte, or the same
# failure).
T_NAME=daemon_pool
. tests/integration/daemon_lib.inc
vt_enter_netns "$@"
vt_setup
# scanfit, the reference, beside the binaries the library may have copied
[ -x "$BIN/scanfit" ] || cp "$PWD/$BUILD/bin/scanfit" "$BIN/scanfit" || exit 1
vt_pool_plan
vt_calibrate "$W/plans/pool.json" pool
vt_sim_start "$W/plans/pool.json"
vt_conf "workers = 2"
vt_daemon_start

out=$(ctl start pool) && ok start || fail start "$out"
vt_wait_state done 300 >/dev/null && ok scan_done || fail scan_done "$(status_field state)"

# the jobs finish after the last capture: wait on the counts (bounded)
i=0
while [ $i -lt 600 ]; do
    j=$(ctl status --json | jq -c .jobs)
    [ "$(echo "$j" | jq '.queued + .running')" = 0 ] && break
    sleep 0.1; i=$((i + 1))
done
total=$(echo "$j" | jq '.done + .failed')
# alpha c0 c1, envmatte c0 (c1 has no sweeps: no envmatte job), pca c0 c1
[ "$total" = 5 ] && [ "$(echo "$j" | jq .failed)" = 0 ] && ok job_counts || fail job_counts "$j"
d=$(echo "$j" | jq .done) f=$(echo "$j" | jq .failed)
ctl status | grep -q "^jobs: *0 queued, 0 running, $d done, $f failed" && ok scanctl_status_jobs ||
    fail scanctl_status_jobs "$(ctl status | grep jobs)"
echo "    jobs: $j"

# Every job result in <scan>/jobs.journal against scanfit on the same folder:
# a job that succeeded left the files scanfit writes, byte for byte; one that
# failed failed in scanfit too (same message), or was not run because its
# viewpoint's alpha failed; camera 1 (no sweeps) fails envmatte either way.
S=$(ls -d "$W"/spool/*-pool | head -n1)
if python3 - "$S" "$BIN/scanfit" "$W/ref" > "$W/compare.out" 2>&1 <<'PY'
import filecmp, json, os, struct, subprocess, sys
scan, scanfit, refroot = sys.argv[1:4]
data, off, recs = open(os.path.join(scan, 'jobs.journal'), 'rb').read(), 0, []
while off + 24 <= len(data):
    magic, ln, seq, typ = struct.unpack_from('<4sIQH', data, off)
    assert magic == b'VTJR' and typ == 5, 'bad journal record at %d' % off
    recs.append(json.loads(data[off + 20:off + 20 + ln]))
    off += 24 + ln
assert off == len(data) and len(recs) == 5, '%d records, %d of %d bytes' % (len(recs), off, len(data))
outs = {'alpha': ['alpha.exr', 'fg.exr'], 'envmatte': ['envmatte.exr'], 'pca': ['pca.bin']}
alpha_ok = {r['input']: r['ok'] for r in recs if r['stage'] == 'alpha'}
bad = 0
for r in sorted(recs, key=lambda r: r['job']):
    inp, st = r['input'], r['stage']
    assert r['output'] == inp.replace('/captures/', '/fit/'), r['output']
    ref = os.path.join(refroot, os.path.basename(inp))
    if st != 'alpha' and not alpha_ok[inp]:
        if r['ok'] or 'not run' not in r['message']:
            print('job %d %s: should not have run: %s' % (r['job'], st, r['message'])); bad += 1
        print('job %d %s %s: not run (alpha failed)' % (r['job'], st, os.path.basename(inp)))
        continue
    p = subprocess.run([scanfit, st, inp, '--out', ref], capture_output=True, text=True)
    if r['ok'] != (p.returncode == 0):
        print('job %d %s %s: pool ok=%s, scanfit rc %d: %s / %s' % (r['job'], st, inp, r['ok'],
              p.returncode, r['message'], p.stderr.strip())); bad += 1
    elif r['ok']:
        for f in outs[st]:
            if not filecmp.cmp(os.path.join(ref, f), os.path.join(r['output'], f), shallow=False):
                print('job %d: %s differs from scanfit' % (r['job'], f)); bad += 1
    else:
        tail = r['message'].split(': ', 1)[1] if ': ' in r['message'] else r['message']
        if inp not in r['message'] or tail not in p.stderr:
            print('job %d: pool "%s" vs scanfit "%s"' % (r['job'], r['message'], p.stderr.strip())); bad += 1
    print('job %d %s %s: %s' % (r['job'], st, os.path.basename(inp), 'ok, same files as scanfit' if r['ok'] else 'failed as in scanfit: ' + r['message'][-80:]))
ev = [r for r in recs if r['stage'] == 'envmatte' and r['input'].endswith('/c1')]
assert len(ev) == 0, 'camera 1 has no sweeps: no envmatte job'
good = [r for r in recs if r['ok']]
if len(good) != 5:
    print('%d jobs succeeded, expected 5 (alpha c0 c1, envmatte c0, pca c0 c1)' % len(good)); bad += 1
sys.exit(1 if bad else 0)
PY
then ok journal_results_match_scanfit; else fail journal_results_match_scanfit "$(tail -n 4 "$W/compare.out")"; fi
sed 's/^/    /' "$W/compare.out"

# the last silhouette is in: scannerd builds the opacity hull itself (issue 6),
# <scan>/model/hull.bin, as `scanrender hull` would (bounded wait on its log line)
l=$(vt_wait_hull pool)
grep -q "the last silhouette is in; building the hull" "$W/daemon.log" && ok hull_queued || fail hull_queued
[ -s "$S/model/hull.bin" ] && echo "$l" | grep -q "points from 2 viewpoints" && ok hull_built ||
    fail hull_built "$l"
echo "    $l" | sed 's/^ *info scannerd: /    /'

exit $failures
