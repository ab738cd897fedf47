#!/bin/sh
# The daemon's own overhead (issue 4): wall time of a scan against the sum of
# the rig's unavoidable waits as simulated (turntable and light-arc motion
# with settling, display latency at every pattern change, every exposure of
# every bracket, lamp warm-up less what of a rotation's first lamp's warm-up
# runs while the arc turns), both from "homing -> running" to "done".
#   sh tests/bench/bench_scan.sh [--quick]
#   VT_BENCH_PLAN=etc/plans/demo.json VT_BENCH_SCALE=1 VT_BENCH_SIZE=64x48
#   VT_BENCH_POSITIONS=N: only the plan's first N turntable positions (the
#   paper plan's 72 x 347 steps take hours even time-scaled)
#   A plan with exposure.mode "adaptive" (lib/plan.h): the waits count only
#   the exposures each step shot, as its journal record says.
# Also printed: where the step time went (rig state: motion, backdrop
# rendering, lights, display latency and warm-up; capture; merge and write,
# overlapped), the capture time beyond the exposures (in all and per frame of
# the busiest camera), each camera's exposure-change / trigger / frame-wait
# time, and the CPU seconds of scannerd and of the simulator. Run it a few times on a
# shared machine and quote the median.
# VT_BENCH_PERF=DIR: also `perf record -g` scannerd and the simulator over the
# scan into DIR/scannerd.data and DIR/sim.data (perf report -i ...).
# VT_BENCH_STRACE=PREFIX: `strace -c -f` scannerd and the simulator over the
# scan (syscall counts and times into PREFIX.scannerd, PREFIX.sim; slows
# them, so the ratio of such a run is not one to quote).
# VT_BENCH_SPOOL_OUT=DIR: the scan's spool folder is moved there at the end.
# --quick: time scale 0.1. Prints one table row: plan, size, scale, steps,
# waits, wall, ratio (target <= 1.05).
T_NAME=bench_scan
PLAN=${VT_BENCH_PLAN:-etc/plans/demo.json}
VT_TEST_TIME_SCALE=${VT_BENCH_SCALE:-1}
[ "${1:-}" = --quick ] && VT_TEST_TIME_SCALE=${VT_BENCH_SCALE:-0.1}
VT_TEST_SIZE=${VT_BENCH_SIZE:-64x48}
export VT_TEST_TIME_SCALE VT_TEST_SIZE VT_BENCH_PLAN
. tests/integration/daemon_lib.inc
vt_enter_netns "$@"
vt_setup
name=$(jq -r .name "$PLAN")
if [ -n "${VT_BENCH_POSITIONS:-}" ]; then
    jq --argjson n "$VT_BENCH_POSITIONS" '.turntable.positions = $n' "$PLAN" > "$W/plans/$name.json" || exit 1
else
    cp "$PLAN" "$W/plans/$name.json"
fi
# VT_BENCH_NOISE=1: the sensor's shot and read noise on (adaptive exposure meters real noise)
if [ "${VT_BENCH_NOISE:-0}" = 1 ]; then vt_sim_start "$W/plans/$name.json"
else vt_sim_start "$W/plans/$name.json" --no-noise; fi
# the sequencing overhead only: no calibration run first, the scan goes without references
# VT_BENCH_PUBLISH_AHEAD=no: the next pattern published only after the step's frames are in
vt_conf "allow_no_references = yes" "publish_ahead = ${VT_BENCH_PUBLISH_AHEAD:-yes}"
vt_daemon_start
PERF_PIDS=
if [ -n "${VT_BENCH_PERF:-}" ]; then
    mkdir -p "$VT_BENCH_PERF"
    perf record -q ${VT_BENCH_PERF_CG:--g} -F 999 -p "$DAEMON_PID" -o "$VT_BENCH_PERF/scannerd.data" >/dev/null 2>&1 &
    PERF_PIDS="$!"
    perf record -q ${VT_BENCH_PERF_CG:--g} -F 999 -p "$SIM_PID" -o "$VT_BENCH_PERF/sim.data" >/dev/null 2>&1 &
    PERF_PIDS="$PERF_PIDS $!"
fi
if [ -n "${VT_BENCH_STRACE:-}" ]; then
    strace -c -f -w -o "$VT_BENCH_STRACE.scannerd" -p "$DAEMON_PID" 2>/dev/null &
    PERF_PIDS="$PERF_PIDS $!"
    strace -c -f -w -o "$VT_BENCH_STRACE.sim" -p "$SIM_PID" 2>/dev/null &
    PERF_PIDS="$PERF_PIDS $!"
fi
python3 - "$W/ctl.sock" "$W/plans/$name.json" "$W/rig.json" "$SCALE" "$SIZE" "$W/spool" \
    "${VT_BENCH_PUBLISH_AHEAD:-yes}" "$(sed -n 's/^publish_ahead_margin_us = //p' "$W/scannerd.conf")" <<'PY'
import glob, json, math, os, socket, struct, sys, time
sock, plan_path, rig_path, scale, size = sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4]), sys.argv[5]
spool = sys.argv[6]
pa_on = sys.argv[7] == "yes"
pa_margin = float(sys.argv[8] or 1000) / 1e6  # daemon/config.c's default
plan, rig = json.load(open(plan_path)), json.load(open(rig_path))

def move_s(d, v, a):
    d = abs(d)
    if d == 0: return 0.0
    return 2 * math.sqrt(d / a) if d < v * v / a else d / v + v / a

tt = rig["turntables"]; ot, lt = tt["object"], tt["lights"]
mons = rig["monitors"]
lat = max(m.get("latency_frames", 2) / m.get("refresh_hz", 60) for m in mons)
warm = [l.get("warmup_ms", 0) / 1000 for l in rig["lights"]]
ex = plan["exposure"]; br = ex["bracket_us"]; single = ex.get("single_us", br[len(br) // 2])
hdr_all = ex.get("hdr", True)
pos = plan["turntable"]["positions"]; step_deg = plan["turntable"]["step_deg"]
# the steps of a position in lib/plan.c plan_step's order: (kind, rotation, lamp)
nb = len(plan["alpha"]["backdrops"]) if "alpha" in plan else 0
e = plan.get("envmatte", {})
n_bw = int(e.get("black", False)) + int(e.get("white", False)) if "envmatte" in plan else 0
nsw = sum(s_["count"] for s_ in e.get("sweeps", []))
em_mons = e.get("monitors", {"back": []})
n_back = nsw if "envmatte" in plan and "back" in em_mons else 0
n_bottom = nsw if "envmatte" in plan and "bottom" in em_mons else 0
r = plan.get("reflectance", {})
n_rot = r.get("rotations", 0) if "reflectance" in plan else 0
lamps = r.get("lights", []) if "reflectance" in plan else []
sweeps = [("sweep back", 0, 0)] * n_back + [("sweep bottom", 0, 0)] * n_bottom
lights = [[("light", k, i) for i in range(len(lamps))] for k in range(n_rot)]
order = [("alpha", 0, 0)] * nb + [("black, white", 0, 0)] * n_bw
between = r.get("between_sweeps", False) and n_rot > 1 and sweeps and lamps
if between:  # plan.h: each rotation's lights, then a chunk of the sweeps (R - 1 chunks)
    for k in range(n_rot):
        order += lights[k]
        if k + 1 < n_rot:
            order += sweeps[k * len(sweeps) // (n_rot - 1):(k + 1) * len(sweeps) // (n_rot - 1)]
else:
    order += sweeps + [x for rot in lights for x in rot]
steps_pp = len(order); steps = steps_pp * pos
kinds = ["alpha", "black, white", "sweep back", "sweep bottom", "light"]
kn = {k: sum(1 for o_ in order if o_[0] == k) for k in kinds}
s = socket.socket(socket.AF_UNIX); s.settimeout(7200); s.connect(sock)
f = s.makefile("rw")
f.write('{"jsonrpc":"2.0","method":"events.subscribe","params":{"events":["state"]},"id":1}\n')
f.write('{"jsonrpc":"2.0","method":"scan.start","params":{"plan":"%s"},"id":2}\n' % plan["name"]); f.flush()
t_run = t_done = None
while t_done is None:
    m = json.loads(f.readline())
    if m.get("method") == "scan.state_changed":
        to = m["params"]["to"]
        if to == "running" and t_run is None: t_run = time.monotonic()
        if to in ("done", "aborted", "faulted"):
            t_done = time.monotonic()
            if to != "done": print("scan ended", to, m["params"]); sys.exit(1)
    if m.get("id") == 2 and "error" in m: print(m); sys.exit(1)
wall = t_done - t_run
f.write('{"jsonrpc":"2.0","method":"scan.status","id":3}\n'); f.flush()
while True:
    m = json.loads(f.readline())
    if m.get("id") == 3: ts = m["result"].get("time_s", {}); pa = m["result"].get("publish_ahead", {}); arc_ahead = m["result"].get("arc_ahead", {}); break
# adaptive exposure: each step record says which bracket entries it shot (byte 18 of
# JR_STEP_DONE, 0 = all; daemon/journal.h); the exposures not shot are no wait
masks = {}
if os.path.exists(spool):
    for jp in sorted(glob.glob("%s/*-%s/journal" % (spool, plan["name"])))[-1:]:
        d2 = open(jp, "rb").read(); o = 0
        while o + 24 <= len(d2):
            magic, n, seq, typ = struct.unpack_from("<4sIQH", d2, o)
            if magic != b"VTJR": break
            pl = d2[o + 20:o + 20 + n]
            if typ == 2 and n >= 20:
                masks[struct.unpack_from("<Q", pl, 0)[0]] = pl[18]
            o += 24 + n
adaptive = ex.get("mode", "fixed") == "adaptive"
def hdr_of(kind):
    st = {"alpha": "alpha", "light": "reflectance"}.get(kind, "envmatte")
    return plan[st].get("hdr", kind != "alpha") and hdr_all
def shot_list(sid, kind):
    if not hdr_of(kind): return [single / 1e6]
    mk = masks.get(sid, 0) if adaptive else 0
    return [br[i] / 1e6 for i in range(len(br)) if not mk or mk >> i & 1]
# The rig's waits, step by step (time scale 1), as the sequencer runs them (daemon/seq_rig.c):
#  - a step other than a light: the display latency, then its exposures. Published ahead (a
#    step after one at the same angle with every lamp off, not the scan's first): its
#    patterns light up at the last exposure's close + the margin, so max(margin, latency -
#    that exposure) is left of the latency;
#  - a light step: the monitors' latency if they had a pattern; a rotation's first lamp is
#    switched on before the arc's turn is waited for, so it warms up during the turn. The
#    turn itself: in the plain order between two light steps (max(turn, warm-up)); with the
#    rotations between the sweeps it starts at the chunk's first step, and only what of it
#    outlasts the chunk's waits is left (max(left + latency, warm-up));
#  - the object turntable's move and settling before each position but the first.
# A step shot again after an overlap costs the latency and its exposures once more.
mv_arc = move_s(r.get("rotation_step_deg", 0), lt["max_speed_dps"], lt["accel_dps2"]) + lt["settle_ms"] / 1000 if n_rot else 0
mv_obj = move_s(step_deg, ot["max_speed_dps"], ot["accel_dps2"]) + ot["settle_ms"] / 1000
kind_w = {}; other = {}; saved_kind = {}; hidden_kind = {}
waits = expo = saved = hidden = 0.0; adaptive_steps = 0
for p_ in range(pos):
    other[p_] = mv_obj if p_ else 0.0
    prev = None; chunk = 0.0
    for k, (kind, rot, lamp) in enumerate(order):
        sid = p_ * steps_pp + k
        sh = shot_list(sid, kind); t = sum(sh)
        full = sum(br) / 1e6 if hdr_of(kind) else t
        if full > t:
            adaptive_steps += 1; saved += full - t
            saved_kind[(p_, kind)] = saved_kind.get((p_, kind), 0) + full - t
        if kind == "light":
            lat_w = lat if prev is None or prev[0] != "light" else 0.0
            warm_l = warm[lamps[lamp]]
            if lamp == 0 and rot > 0:
                left = max(0.0, mv_arc - chunk) if between else mv_arc
                w = max(left + lat_w, warm_l) - left
                other[p_] += left
            else:
                w = lat_w + warm_l
            chunk = 0.0
        else:
            lw = lat
            if pa_on and prev is not None and prev[0] != "light" and kind != "light" and sid > 1:
                lw = max(pa_margin, lat - max(shot_list(sid - 1, prev[0])))
                hidden += lat - lw
                hidden_kind[(p_, kind)] = hidden_kind.get((p_, kind), 0) + lat - lw
            w = lw
            chunk += lw + t
        kind_w[(p_, kind)] = kind_w.get((p_, kind), 0) + w + t
        expo += t
        prev = (kind, rot, lamp)
    waits += other[p_] + sum(v for (q, _), v in kind_w.items() if q == p_)
redo = pa.get("overlaps", 0) * (lat + sum(br) / 1e6) if pa_on else 0.0
waits += redo
waits *= scale; expo *= scale
if adaptive:
    print("adaptive exposure: %d steps shot part of the bracket, %.2f s of exposure not shot (time scale %g)" %
          (adaptive_steps, saved * scale, scale))
    for p_ in range(pos):
        sv = sum(v for (q, _), v in saved_kind.items() if q == p_)
        tot_p = other[p_] + sum(v for (q, _), v in kind_w.items() if q == p_)
        print("  position %d: waits %.1f s of the fixed bracket's %.1f s (%.1f %% less; time scale 1)" %
              (p_, tot_p, tot_p + sv, 100 * sv / (tot_p + sv)))
if pa_on:
    print("published ahead: %.2f s of display latency hidden (time scale 1), less %.2f s for %d steps shot again" %
          (hidden, redo, pa.get("overlaps", 0)))
aa = arc_ahead
print("arc turned ahead (during steps with every lamp off): %d turns, the light steps waited %.2f s for them%s" %
      (aa.get("turns", 0), aa.get("wait_s", 0), " (rotations between the sweeps)" if between else ""))
print("rig waits per position and step kind (s, time scale 1; %s exposure%s%s):" %
      (ex.get("mode", "fixed"), ", published ahead" if pa_on else "", ", rotations between the sweeps" if between else ""))
print("| part | steps | " + " | ".join("position %d" % p_ for p_ in range(pos)) + " |")
print("| --- | ---: |" + " ---: |" * pos)
for k in kinds:
    if kn[k]:
        print("| %s | %d | " % (k, kn[k]) + " | ".join("%.1f" % kind_w.get((p_, k), 0) for p_ in range(pos)) + " |")
print("| motion, settling outside steps | | " + " | ".join("%.1f" % other[p_] for p_ in range(pos)) + " |")
print("| **per position** | %d | " % steps_pp + " | ".join("**%.1f**" % (other[p_] + sum(v for (q, _), v in kind_w.items() if q == p_)) for p_ in range(pos)) + " |")
if redo:
    print("(the %.1f s of the %d steps shot again are in the total below, not in the table)" % (redo, pa.get("overlaps", 0)))
print("| plan | size | time scale | steps | unavoidable waits s | wall s | ratio |")
print("| --- | --- | --- | --- | --- | --- | --- |")
print("| %s | %s | %g | %d | %.2f | %.2f | %.3f |" % (plan["name"], size, scale, steps, waits, wall, wall / waits))
print("step time split (s): rig state %.2f, capture %.2f, merge+write %.2f, of %.2f in steps" %
      (ts.get("rig_state", 0), ts.get("capture", 0), ts.get("merge_write", 0), ts.get("steps", 0)))
if "commit" in ts:
    print("overlapped: commit (fsyncs, renames, journal) %.2f s in %d batches (%.1f steps each)" %
          (ts["commit"], ts.get("commit_batches", 0), steps / max(ts.get("commit_batches", 0), 1)))
print("published ahead (the next pattern during the last exposure): %d steps, %d shot again (overlap seen by a frame's timestamp)" %
      (pa.get("steps", 0), pa.get("overlaps", 0)))
rp = ts.get("rig_state_parts", {})
print("rig state parts (s): motion %.2f, backdrop render+publish %.2f, lights %.2f, display latency+warm-up %.2f" %
      (rp.get("motion", 0), rp.get("backdrop", 0), rp.get("lights", 0), rp.get("display_and_warmup", 0)))
f.write('{"jsonrpc":"2.0","method":"rig.status","id":4}\n'); f.flush()
while True:
    m = json.loads(f.readline())
    if m.get("id") == 4: cams = m["result"].get("cameras", []); break
nf = max([c["frames"] for c in cams] or [0])
if nf:
    print("capture beyond the exposures: %.2f s, %.2f ms per frame of the busiest camera (%d frames)" %
          (ts.get("capture", 0) - expo, (ts.get("capture", 0) - expo) * 1e3 / nf, nf))
for c in cams:
    t = c.get("time_s", {})
    print("camera %d: %d frames, %d retries; set exposure %.2f s, trigger %.2f s, frame wait %.2f s" %
          (c["index"], c["frames"], c["retries"], t.get("set_exposure", 0), t.get("trigger", 0), t.get("wait", 0)))
PY
rc=$?
# CPU seconds (user + system, all threads) of scannerd and of the simulator over the run
cpu_s() { awk -v hz="$(getconf CLK_TCK)" '{ sub(/.*\) /, ""); printf "%.1f", ($12 + $13) / hz }' "/proc/$1/stat" 2>/dev/null; }
for p in $PERF_PIDS; do kill -INT "$p" 2>/dev/null; done
for p in $PERF_PIDS; do wait "$p" 2>/dev/null; done
echo "cpu s: scannerd $(cpu_s "$DAEMON_PID") (its pool workers not included), scansim serve $(cpu_s "$SIM_PID")"
# user / system split, and by thread name (threads still alive at the end)
cpu_us() { awk -v hz="$(getconf CLK_TCK)" '{ sub(/.*\) /, ""); printf "user %.2f sys %.2f", $12 / hz, $13 / hz }' "/proc/$1/stat" 2>/dev/null; }
cpu_threads() {
    for t in /proc/$1/task/*; do
        awk -v hz="$(getconf CLK_TCK)" -v n="$(cat "$t/comm" 2>/dev/null)" '{ sub(/.*\) /, ""); print n, ($12 + $13) / hz }' "$t/stat" 2>/dev/null
    done | awk '{ c[$1] += $2 } END { for (k in c) if (c[k] >= 0.05) printf " %s %.2f", k, c[k] }'
}
echo "pids: scannerd $DAEMON_PID, scansim serve $SIM_PID"
echo "cpu s: scannerd $(cpu_us "$DAEMON_PID"); threads:$(cpu_threads "$DAEMON_PID")"
echo "cpu s: scansim serve $(cpu_us "$SIM_PID"); threads:$(cpu_threads "$SIM_PID")"
vt_daemon_stop
vt_sim_stop
# the simulator's count of frames whose exposure saw the rig change (a wrong overlap)
awk '/exposed while the rig changed/ { sub(/.*camera /, "camera "); print "scansim: " $0 }' "$W/sim.log"
# VT_BENCH_SPOOL_OUT=DIR: keep the scan's spool folder there (bench_scan_noise.sh compares them)
if [ -n "${VT_BENCH_SPOOL_OUT:-}" ]; then
    rm -rf "$VT_BENCH_SPOOL_OUT" && mv "$(ls -d "$W"/spool/*-"$name" | tail -1)" "$VT_BENCH_SPOOL_OUT" || rc=1
fi
[ $rc -eq 0 ] || failures=1
[ "$failures" -eq 0 ]
