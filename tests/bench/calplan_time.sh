#!/bin/sh
# The machine time of a calibration plan at real time (issue 15), per step
# kind: the rig's unavoidable waits as the simulator models them (object and
# light turntable motion with their speed, acceleration and settle; exposures;
# the monitors' display latency wherever a new picture is shown), as
# bench_scan.sh's denominator counts them; the operator steps are not machine
# time and are listed apart. Frame readout, light switching and the solve's
# CPU time are not in it (the solve is printed by `scanfit calibrate`).
#   sh tests/bench/calplan_time.sh [--full] [PLAN (etc/plans/demo-calibration.json)] [RIG (etc/rig-sim.json)]
# The plan's own "graycode", "response", "flat" and "ball" sections are counted as it
# runs them (the ball: each light alone, so each capture waits out the lamp's
# warm-up). --full adds what the plan does not run, as `scansim calib-set`
# shoots it at its defaults (tests/sim/calib_session.h): 18 flat-field pairs
# 0.02 .. 20 ms if the plan has none, the mirror ball at 4 places x 11 arc angles
# over 240 deg x each light alone at 0.01 ms if it has none (one more operator step: place the
# ball), and the Gray codes (period 32, 8 steps, 12 ms; back at 0, bottom at 4
# angles) and the 17-exposure ramp stack if the plan has none. Those rows are
# marked "(modelled)".
full=0
[ "${1:-}" = --full ] && { full=1; shift; }
[ "${1:-}" = --quick ] && shift
plan=${1:-etc/plans/demo-calibration.json} rig=${2:-etc/rig-sim.json}
python3 - "$plan" "$rig" "$full" <<'PY'
import json, math, sys
plan, rig, full = json.load(open(sys.argv[1])), json.load(open(sys.argv[2])), sys.argv[3] == "1"
def move_s(d, v, a):
    d = abs(d)
    if d == 0: return 0.0
    return 2 * math.sqrt(d / a) if d < v * v / a else d / v + v / a
tts = rig["turntables"]
def mover(t):
    return lambda d: move_s(d, t["max_speed_dps"], t["accel_dps2"]) + t["settle_ms"] / 1000 if d else 0.0
move, lmove = mover(tts["object"]), mover(tts["lights"])
mons = rig["monitors"]
lat = max(m.get("latency_frames", 2) / m.get("refresh_hz", 60) for m in mons)
c = plan["calibration"]; b, p = c["board"], c["pin"]
rows = []; at = [0.0]
def goto(deg):
    d = abs(deg - at[0])  # absolute targets, no wrap assumed (345 -> 0 turns 345 deg): an upper bound
    at[0] = deg
    return move(d)
def steps_of(n, maxd):
    out = []
    for k in range(n):
        t = 360.0 * k / n
        if maxd and min(t, 360 - t) > maxd + 1e-9: continue
        out.append(t)
    return out
def row(kind, n, s, modelled=False):
    rows.append((kind + (" (modelled)" if modelled else ""), n, s))
board = 0.0; nb = 0
for t in b["tilts_deg"]:
    for tt in steps_of(b["steps"], b.get("max_step_deg", 0)):
        board += goto(tt) + b["exposure_us"] / 1e6; nb += 1
row("board captures", nb, board)
n_op = len(b["tilts_deg"]) + 1
lights = rig.get("lights", [])
warm = max([l.get("warmup_ms", 0) for l in lights] or [0]) / 1000
bl = c.get("ball")
if bl:
    # as it runs (seq_calplan.h): per place an operator step (the ball set down, the
    # turntable at 0), per arc angle (turned with the lamps off; backwards at odd
    # places) each light alone:
    # its warm-up, then the exposure
    ball = 0.0; nball = 0; arc = [0.0]
    for k in range(len(bl["places_mm"])):
        ball += goto(0.0)
        for a in (bl["arcs_deg"] if k % 2 == 0 else bl["arcs_deg"][::-1]):
            ball += lmove(abs(a - arc[0])); arc[0] = a
            ball += len(lights) * (warm + bl["exposure_us"] / 1e6); nball += len(lights)
    row("mirror ball captures", nball, ball)
    n_op += len(bl["places_mm"])
elif full:
    # the ball before the turntable is cleared: 4 places x 11 arc angles x each light
    # alone (its warm-up, then 0.01 ms)
    npos, narc, span, ms = 4, 11, 240.0, 0.01
    nl = len(lights) or 4
    ball = 0.0; nball = 0
    for k in range(npos):
        ball += goto(360.0 * k / npos)
        for a in range(narc):
            ball += lmove(span / (narc - 1)) if a else 0.0
            ball += nl * (warm + ms / 1000); nball += nl
        ball += lmove(span)  # the arc back to 0 for the next place
    row("mirror ball captures", nball, ball, True)
    n_op += 1
pin = 0.0
for tt in steps_of(p["shots"], 0):
    pin += goto(tt) + p["exposure_us"] / 1e6
pin += lat  # the pin picture appears once
row("pin captures", p["shots"], pin)
def ceil_log2(n): return max(0, math.ceil(math.log2(n)))
def gray_frames(w, h, period, steps):
    lo = ceil_log2(period) - 1; n = 2
    for s in (w, h):
        hi = max(ceil_log2(s) - 1, lo); n += 2 * (hi - lo + 1) + steps
    return n
g = c.get("graycode")
if g or full:
    gm = not g
    g = g or {"period_px": 32, "steps": 8, "exposure_us": 12000, "bottom_angles": 4}
    back, bottom = mons[0], mons[1]
    nback = gray_frames(back["width_px"], back["height_px"], g["period_px"], g["steps"])
    nbot = gray_frames(bottom["width_px"], bottom["height_px"], g["period_px"], g["steps"])
    na = max(1, g["bottom_angles"])
    gray = 0.0; ng = 0
    for a in range(na):
        gray += goto(360.0 * a / na)
        n = (nback if a == 0 else 0) + (nbot if g["bottom_angles"] else 0)
        gray += n * (lat + g["exposure_us"] / 1e6); ng += n
    row("Gray codes + phase shifts", ng, gray, gm)
r = c.get("response")
if r or full:
    n = r["exposures"] if r else 17
    ramp = [0.5 * 256 ** (k / (n - 1)) for k in range(n)]
    row("response ramp stack", len(ramp), goto(0.0) + lat + sum(ramp) / 1000, not r)
f = c.get("flat")
if f or full:
    n = f["pairs"] if f else 18
    flat = [0.02 * 1000 ** (k / (n - 1)) for k in range(n)]
    # every frame its own shot tag: the white republished, one display latency a frame
    row("flat-field pairs", 2 * len(flat), 2 * n * lat + 2 * sum(flat) / 1000, not f)
ex = plan["exposure"]; single = ex.get("single_us")
hdr = ex.get("hdr", True) and plan["alpha"].get("hdr", False)
shot = sum(ex["bracket_us"]) / 1e6 if hdr else single / 1e6
refs = 0.0; nr = 0
for k in range(plan["turntable"]["positions"]):
    refs += goto(plan["turntable"]["start_deg"] + k * plan["turntable"]["step_deg"])
    for _ in plan["alpha"]["backdrops"]:
        refs += lat + shot; nr += 1
row("alpha references", nr, refs)
total = sum(r[2] for r in rows)
print("| step kind | captures | rig waits s |")
print("| --- | ---: | ---: |")
for r in rows: print("| %s | %d | %.1f |" % r)
print("| **machine time** | %d | **%.1f s = %.1f min** |" % (sum(r[1] for r in rows), total, total / 60))
print("| operator steps (not machine time) | %d | - |" % n_op)
PY
