#!/bin/sh
# slurm_arrays — a spool fitted and rendered through Slurm job arrays on a real
# single-node cluster (issue 18; tests/integration/slurm_lib.inc starts
# munged, slurmctld and slurmd as root in the foreground with a generated
# slurm.conf, private state, loopback only). etc/slurm/fit.sbatch runs the
# spool's job list (scanfit jobs) as arrays: every task COMPLETED with its own
# log, the hull after the alpha array, the model marked complete; the fits
# and the hull are byte-identical to the local worker pool's (scanpool +
# scanrender hull on a copy); a second submission has nothing left but the
# complete job. etc/slurm/orbit.sbatch renders an orbit one frame a task, the
# same PNGs as `scanrender orbit` of the whole orbit. Skips (with why) without
# root or the packages. Every daemon it started is stopped by pid on exit.
set -u
T_NAME=slurm_arrays
BUILD=${BUILD:-build}
B=$PWD/$BUILD/bin
failed=0
ok() { echo "ok $T_NAME/$1"; }
bad() { echo "FAIL $T_NAME/$1: $2"; failed=1; }
. tests/integration/slurm_lib.inc
sl_need
for b in scansim scanfit scanpool scanrender; do
    [ -x "$B/$b" ] || { bad binaries "$B/$b is missing (run make)"; exit 1; }
done
W=$(mktemp -d "${TMPDIR:-/tmp}/vt-$T_NAME-XXXXXX") || exit 1
cleanup() {
    sl_stop
    if [ $failed = 0 ]; then rm -rf "$W"; else echo "    (work folder kept: $W)"; fi
}
trap cleanup EXIT INT TERM
# private copies: a rebuild while the cluster runs cannot pull them away
mkdir -p "$W/bin" && cp "$B/scanfit" "$B/scanrender" "$W/bin/" && B2=$W/bin

S=$W/spool
sh tests/integration/render_spool.sh --out "$S" --positions 2 --cameras "0 1 4" --size 40x30 \
    --cache "$W/cache" --captures-only > "$W/spool.log" 2>&1 || { bad spool "$(tail -n 3 "$W/spool.log")"; exit 1; }
cp -a "$S" "$W/pool"
args=""
for v in "$W"/pool/captures/p*/c*; do args="$args $v --out $W/pool/fit/${v#$W/pool/captures/}"; done
"$B/scanpool" --workers 2 $args > "$W/pool.log" 2>&1
"$B/scanrender" hull "$W/pool" > "$W/hull.log" 2>&1 || bad pool_hull "$(tail -n 1 "$W/hull.log")"

sl_start "$W/cluster" 2 || { bad cluster_up "see $W/cluster/log"; exit 1; }
ok cluster_up
out=$(sh etc/slurm/fit.sbatch "$S" --max-running 2 --bin "$B2" --time 5:00 2>&1) ||
    { bad fit_submit "$out"; exit 1; }
echo "    $out"
a=$(echo "$out" | sed -n 's/.*alpha=\([0-9]*\).*/\1/p') b=$(echo "$out" | sed -n 's/.*after=\([0-9]*\).*/\1/p')
h=$(echo "$out" | sed -n 's/.*hull=\([0-9]*\).*/\1/p') c=$(echo "$out" | sed -n 's/.*complete=\([0-9]*\).*/\1/p')
[ -n "$a" ] && [ -n "$b" ] && [ -n "$h" ] && [ -n "$c" ] && ok fit_submit || bad fit_submit "$out"
# the hull and the later array wait for the alpha array
scontrol show job -o "$h" | grep -q "Dependency=afterany:${a}_\*" && ok hull_after_alpha ||
    bad hull_after_alpha "$(scontrol show job -o "$h" | grep -o 'Dependency=[^ ]*')"
sl_wait_jobs 150 "$a" "$b" "$h" "$c" && ok arrays_finish || bad arrays_finish "$(squeue -h)"
states=$(for j in "$a" "$b" "$h" "$c"; do scontrol show job -o "$j"; done | grep -o 'JobState=[A-Z]*' | sort | uniq -c | tr -s ' ')
[ "$(echo "$states" | tr -d '\n')" = " 20 JobState=COMPLETED" ] && ok every_task_completed || bad every_task_completed "$states"
nlog=$(ls "$S/slurm/logs" | grep -c '^vt-fit[01]-[0-9]*_[0-9]*\.log$')
[ "$nlog" = 18 ] && grep -q "^alpha: " "$S/slurm/logs/vt-fit0-${a}_0.log" && ok log_per_task || bad log_per_task "$nlog task logs"

diff=0 nf=0
for f in $(cd "$W/pool/fit" && find . -name '*.exr' -o -name '*.bin' | sort); do
    nf=$((nf + 1)); cmp -s "$S/fit/$f" "$W/pool/fit/$f" || { diff=1; bad "identical_$f" "differs from the local pool's"; }
done
[ $diff = 0 ] && [ $nf -ge 20 ] && ok fits_identical_to_local_pool || bad fits_identical_to_local_pool "$nf files"
cmp -s "$S/model/hull.bin" "$W/pool/model/hull.bin" && ok hull_identical || bad hull_identical "model/hull.bin differs"
jq -e '.jobs_done == 18 and .jobs_failed == 0' "$S/model/complete.json" > /dev/null && ok model_complete ||
    bad model_complete "$(cat "$S/model/complete.json" 2>&1)"
# every result recorded by a Slurm task, its id named
n=$(python3 - "$S/jobs.journal" <<'EOF'
import json, struct, sys
data, off, n = open(sys.argv[1], 'rb').read(), 0, 0
while off + 24 <= len(data):
    magic, ln, seq, typ = struct.unpack_from('<4sIQH', data, off)
    r = json.loads(data[off + 20:off + 20 + ln]); off += 24 + ln
    n += typ == 5 and r['ok'] and r.get('backend') == 'slurm' and '_' in r.get('backend_id', '')
print(n)
EOF
)
[ "$n" = 18 ] && ok journal_records_slurm_tasks || bad journal_records_slurm_tasks "$n of 18"
# again: nothing left to fit; only the complete job is submitted
out=$(sh etc/slurm/fit.sbatch "$S" --bin "$B2" 2>&1)
echo "$out" | grep -q '^alpha=- after=- hull=- complete=[0-9]*$' && ok resubmit_nothing_left || bad resubmit_nothing_left "$out"
sl_wait_jobs 60 "${out##*complete=}"

# an orbit, one frame a task, against the whole orbit rendered here
env=.cache/probes/city.exr
if [ -f "$env" ]; then
    o=$(sh etc/slurm/orbit.sbatch "$S" --envmap "$env" --frames 3 --out "$W/orbit" --bin "$B2" --max-running 2 \
        -- --size 32x24 2>&1) || bad orbit_submit "$o"
    "$B/scanrender" orbit "$W/pool" --envmap "$env" --frames 3 --out "$W/orbit-local" --size 32x24 > "$W/orbit.log" 2>&1 ||
        bad orbit_local "$(tail -n 1 "$W/orbit.log")"
    sl_wait_jobs 120 "$o" || bad orbit_finish "$(squeue -h)"
    same=0
    for k in 0000 0001 0002; do cmp -s "$W/orbit/frame-$k.png" "$W/orbit-local/frame-$k.png" && same=$((same + 1)); done
    [ $same = 3 ] && [ "$(ls "$W/orbit/logs" | wc -l)" = 3 ] && ok orbit_frames_identical || bad orbit_frames_identical "$same of 3"
else
    echo "skip $T_NAME/orbit: no light probe in .cache/probes (make probes)"
fi
exit $failed
