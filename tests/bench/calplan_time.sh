#!/bin/sh
# The machine time of a calibration plan at real time (issue 15): the rig's
# unavoidable waits as the simulator models them (object turntable motion
# with its speed, acceleration and settle; exposures; display latency for
# the alpha references), as bench_scan.sh's denominator counts them; the
# operator steps are not machine time and are listed apart. Frame readout
# and the solve's CPU time are not in it (the solve is printed by
# `scanfit calibrate` and timed separately).
#   sh tests/bench/calplan_time.sh [PLAN (etc/plans/demo-calibration.json)] [RIG (etc/rig-sim.json)]
plan=${1:-etc/plans/demo-calibration.json} rig=${2:-etc/rig-sim.json}
python3 - "$plan" "$rig" <<'PY'
import json, math, sys
plan, rig = json.load(open(sys.argv[1])), json.load(open(sys.argv[2]))
def move_s(d, v, a):
    d = abs(d)
    if d == 0: return 0.0
    return 2 * math.sqrt(d / a) if d < v * v / a else d / v + v / a
ot = rig["turntables"]["object"]
def move(d): return move_s(d, ot["max_speed_dps"], ot["accel_dps2"]) + ot["settle_ms"] / 1000 if d else 0.0
c = plan["calibration"]; b, p = c["board"], c["pin"]
rows = []; at = 0.0
def goto(deg):
    global at
    d = abs(deg - at)  # absolute targets, no wrap assumed (345 -> 0 turns 345 deg): an upper bound
    at = deg
    return move(d)
def steps_of(n, maxd):
    out = []
    for k in range(n):
        t = 360.0 * k / n
        if maxd and min(t, 360 - t) > maxd + 1e-9: continue
        out.append(t)
    return out
board = 0.0; nb = 0
for t in b["tilts_deg"]:
    for tt in steps_of(b["steps"], b.get("max_step_deg", 0)):
        board += goto(tt) + b["exposure_us"] / 1e6; nb += 1
rows.append(("board captures", nb, board))
pin = 0.0
for tt in steps_of(p["shots"], 0):
    pin += goto(tt) + p["exposure_us"] / 1e6
mons = rig["monitors"]
lat = max(m.get("latency_frames", 2) / m.get("refresh_hz", 60) for m in mons)
pin += lat  # the pin picture appears once
rows.append(("pin captures", p["shots"], pin))
ex = plan["exposure"]; single = ex.get("single_us")
hdr = ex.get("hdr", True) and plan["alpha"].get("hdr", False)
shot = sum(ex["bracket_us"]) / 1e6 if hdr else single / 1e6
refs = 0.0; nr = 0
for k in range(plan["turntable"]["positions"]):
    refs += goto(plan["turntable"]["start_deg"] + k * plan["turntable"]["step_deg"])
    for _ in plan["alpha"]["backdrops"]:
        refs += lat + shot; nr += 1
rows.append(("alpha references", nr, refs))
total = sum(r[2] for r in rows)
print("| part | steps | rig waits s |")
print("| --- | ---: | ---: |")
for r in rows: print("| %s | %d | %.1f |" % r)
print("| **machine time** | %d | **%.1f s = %.1f min** |" % (sum(r[1] for r in rows), total, total / 60))
print("| operator steps (not machine time) | %d | - |" % (len(b["tilts_deg"]) + 1))
PY
