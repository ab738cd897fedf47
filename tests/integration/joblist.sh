#!/bin/sh
# joblist — a spool's fitting jobs as a list run one by one (workers/joblist.h,
# issue 18): `scanfit jobs` lists what a captures-only spool needs, in phases
# (alpha, then the stages after it, then the hull); `scanfit run` of every job
# gives the worker pool's files byte for byte (scanpool on the same capture
# sets; envmatte.json apart from its timings) and the hull `scanrender hull`
# builds; each result is one JR_JOB_DONE record; the list empties; a job run
# twice at once runs once (the other finds it done); a run waits for a held
# lock (bounded: --wait) and goes on when its holder is killed (the kernel drops
# a dead process's flock); dependent jobs and the hull are refused before their
# alpha jobs; `scanfit complete` marks the model. One ok/FAIL line per check.
set -u
BUILD=${BUILD:-build}
B=$BUILD/bin
failed=0
ok() { echo "ok joblist/$1"; }
bad() { echo "FAIL joblist/$1: $2"; failed=1; }
W=$(mktemp -d "${TMPDIR:-/tmp}/vt-joblist-XXXXXX") || exit 1
HOLD_PID=
cleanup() {
    [ -n "$HOLD_PID" ] && kill "$HOLD_PID" 2>/dev/null && wait "$HOLD_PID" 2>/dev/null
    if [ $failed = 0 ]; then rm -rf "$W"; else echo "    (work folder kept: $W)"; fi
}
trap cleanup EXIT INT TERM
for b in scansim scanfit scanpool scanrender; do
    [ -x "$B/$b" ] || { bad binaries "$B/$b is missing (run make)"; exit 1; }
done

S=$W/spool
sh tests/integration/render_spool.sh --out "$S" --positions 2 --cameras "0 1 4" --size 40x30 \
    --cache "$W/cache" --captures-only > "$W/spool.log" 2>&1 || { bad spool "$(tail -n 3 "$W/spool.log")"; exit 1; }
cp -a "$S" "$W/pool"

# the list: 6 alpha, then 6 envmatte (the demo plan's cameras all sweep) + 6 pca, per the capture sets
"$B/scanfit" jobs "$S" > "$W/jobs.txt" 2>&1 || bad jobs_runs "$(head -n 2 "$W/jobs.txt")"
n0=$("$B/scanfit" jobs "$S" --phase 0 | wc -l) n1=$("$B/scanfit" jobs "$S" --phase 1 | wc -l)
[ "$n0" = 6 ] && [ "$n1" = 12 ] && [ "$(tail -n 1 "$W/jobs.txt")" = hull ] &&
    [ "$(head -n 1 "$W/jobs.txt")" = "alpha p000 c0" ] && ok list_in_phases ||
    bad list_in_phases "$n0 alpha, $n1 after, last '$(tail -n 1 "$W/jobs.txt")'"
"$B/scanfit" jobs "$S" --json | head -n 1 | jq -e '.stage == "alpha" and .position == 0 and .camera == 0 and
    (.input | endswith("captures/p000/c0")) and (.output | endswith("fit/p000/c0"))' > /dev/null &&
    ok list_json || bad list_json "$("$B/scanfit" jobs "$S" --json | head -n 1)"

# before their alpha job: refused, nothing recorded
out=$("$B/scanfit" run "$S" pca p000 c0 2>&1) && bad pca_before_alpha "ran: $out" ||
    { echo "$out" | grep -q "its alpha job has not run yet" && ok pca_before_alpha || bad pca_before_alpha "$out"; }
out=$("$B/scanfit" run "$S" hull 2>&1) && bad hull_before_alpha "ran: $out" ||
    { echo "$out" | grep -q "6 alpha jobs still to run" && ok hull_before_alpha || bad hull_before_alpha "$out"; }
out=$("$B/scanfit" run "$S" alpha p009 c0 2>&1) && bad missing_viewpoint "ran: $out" ||
    { echo "$out" | grep -q "captures/p009/c0: the viewpoint is not complete" && ok missing_viewpoint ||
        bad missing_viewpoint "$out"; }
"$B/scanfit" run "$S" bogus p000 c0 > /dev/null 2>&1; [ $? = 2 ] && ok usage_unknown_stage || bad usage_unknown_stage "exit not 2"

# the same job twice at once: one runs it, the other finds it done; one record
"$B/scanfit" run "$S" alpha p000 c0 > "$W/twice1.out" 2>&1 &
p1=$!
"$B/scanfit" run "$S" alpha p000 c0 > "$W/twice2.out" 2>&1
r2=$?
wait $p1; r1=$?
nd=$(cat "$W/twice1.out" "$W/twice2.out" | grep -c "done already")
nr=$(cat "$W/twice1.out" "$W/twice2.out" | grep -c "^alpha: ")
[ $r1 = 0 ] && [ $r2 = 0 ] && [ "$nd" = 1 ] && [ "$nr" = 1 ] && ok twice_at_once ||
    bad twice_at_once "exits $r1 $r2, $nr ran, $nd done already"

# a held lock: the run waits, bounded; the holder killed -9 frees it
lock=$S/jobs.locks/alpha-p000-c1.lock
touch "$lock"
flock -x "$lock" sleep 60 &
HOLD_PID=$!
i=0; while flock -n -x "$lock" true 2>/dev/null && [ $i -lt 100 ]; do sleep 0.05; i=$((i + 1)); done
out=$("$B/scanfit" run "$S" alpha p000 c1 --wait 1 2>&1) && bad lock_waits "ran under a held lock: $out" ||
    { echo "$out" | grep -q "held by another run for 1 s" && ok lock_waits_bounded || bad lock_waits_bounded "$out"; }
"$B/scanfit" run "$S" alpha p000 c1 --wait 30 > "$W/after-kill.out" 2>&1 &
p2=$!
sleep 0.3
pkill_list=$(pgrep -P "$HOLD_PID")
kill -9 "$HOLD_PID" $pkill_list 2>/dev/null; wait "$HOLD_PID" 2>/dev/null; HOLD_PID=
wait $p2 && grep -q "^alpha: " "$W/after-kill.out" && ok lock_freed_by_death || bad lock_freed_by_death "$(cat "$W/after-kill.out")"

# every job in list order
for ph in 0 1 2; do
    "$B/scanfit" jobs "$S" --phase $ph > "$W/phase$ph.txt"
    while read -r j; do
        "$B/scanfit" run "$S" $j >> "$W/run.log" 2>&1 || echo "$j" >> "$W/run.failed"
    done < "$W/phase$ph.txt"
done
[ ! -s "$W/run.failed" ] && ok every_job_runs || bad every_job_runs "$(cat "$W/run.failed")"
[ -z "$("$B/scanfit" jobs "$S")" ] && ok list_empties || bad list_empties "$("$B/scanfit" jobs "$S" | head -n 3)"
nrec=$(python3 - "$S/jobs.journal" <<'EOF'
import json, struct, sys
data, off, n = open(sys.argv[1], 'rb').read(), 0, 0
while off + 24 <= len(data):
    magic, ln, seq, typ = struct.unpack_from('<4sIQH', data, off)
    assert magic == b'VTJR' and typ == 5 and seq == n + 1
    r = json.loads(data[off + 20:off + 20 + ln]); off += 24 + ln
    assert r['ok'] and r['input'].startswith('/')
    n += 1
print(n if off == len(data) else -1)
EOF
)
[ "$nrec" = 18 ] && ok one_record_per_job || bad one_record_per_job "$nrec records"

# the local pool on a copy: the same files
args=""
for v in "$W"/pool/captures/p*/c*; do args="$args $v --out $W/pool/fit/${v#$W/pool/captures/}"; done
"$B/scanpool" --workers 2 $args > "$W/pool.log" 2>&1
"$B/scanrender" hull "$W/pool" > "$W/hull.log" 2>&1 || bad pool_hull "$(tail -n 1 "$W/hull.log")"
diff=0 nf=0
for f in $(cd "$S/fit" && find . -name '*.exr' -o -name '*.bin' | sort); do
    nf=$((nf + 1)); cmp -s "$S/fit/$f" "$W/pool/fit/$f" || { diff=1; bad "identical_$f" "differs from the pool's"; }
done
cmp -s "$S/model/hull.bin" "$W/pool/model/hull.bin" || { diff=1; bad identical_hull "differs from scanrender hull's"; }
[ $diff = 0 ] && [ $nf -ge 20 ] && ok identical_to_pool || bad identical_to_pool "$nf files compared"

"$B/scanfit" complete "$S" > /dev/null && jq -e '.jobs_done == 18 and .jobs_failed == 0' "$S/model/complete.json" > /dev/null &&
    ok complete || bad complete "$(cat "$S/model/complete.json" 2>&1)"
rm "$S/model/hull.bin"
out=$("$B/scanfit" complete "$S" 2>&1) && bad complete_refused "$out" ||
    { echo "$out" | grep -q "1 jobs still needed (hull" && ok complete_refused || bad complete_refused "$out"; }
exit $failed
