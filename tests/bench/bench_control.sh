#!/bin/sh
# The control socket under hostile but fair load (issue 17 A/B), no simulator:
#   1. flood: N connections stream JSON-RPC notifications (scan.status without
#      an id) as fast as the daemon takes them; scannerd's RSS before, at the
#      end, and its peak (sampled every 0.5 s);
#   2. blank lines: one connection streams '\n' as fast as it can while a
#      second one calls scan.status every 20 ms; the status round trip (median,
#      max) and scannerd's CPU share over the run;
#   3. pipelining: 100 requests in one write, how many are answered (5 s).
#   sh tests/bench/bench_control.sh [--quick]
#   BENCH_CTRL_CLIENTS=32 BENCH_CTRL_SECONDS=20 SCANNERD=path/to/scannerd
set -u
BUILD=${BUILD:-build}
N=${BENCH_CTRL_CLIENTS:-32}
SECS=${BENCH_CTRL_SECONDS:-20}
[ "${1:-}" = --quick ] && SECS=5
SCANNERD=${SCANNERD:-$BUILD/bin/scannerd}
W=$(mktemp -d "${TMPDIR:-/tmp}/vt-bench-control-XXXXXX")
pid=
cleanup() {
    [ -n "$pid" ] && kill "$pid" 2>/dev/null && wait "$pid" 2>/dev/null
    rm -rf "$W"
}
trap cleanup EXIT INT TERM
mkdir -p "$W/spool"
cat >"$W/s.conf" <<EOC
control_socket = $W/ctl.sock
spool_dir = $W/spool
plan_dir = $PWD/etc/plans
rig = $PWD/etc/rig-sim.json
backdrop = shm:/vt-bench-control-none
log_level = warn
workers = 1
EOC
"$SCANNERD" --config "$W/s.conf" 2>"$W/daemon.log" &
pid=$!
i=0
while [ ! -S "$W/ctl.sock" ] && [ $i -lt 200 ]; do sleep 0.05; i=$((i + 1)); done
[ -S "$W/ctl.sock" ] || { echo "scannerd did not start:"; cat "$W/daemon.log"; exit 1; }
python3 - "$W/ctl.sock" "$pid" "$N" "$SECS" <<'PY'
import os, select, socket, sys, time
path, pid, n, secs = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4])
tick = os.sysconf("SC_CLK_TCK")

def rss_mb():
    with open(f"/proc/{pid}/status") as f:
        for l in f:
            if l.startswith("VmRSS:"):
                return int(l.split()[1]) / 1024
    return 0.0

def cpu_s():
    with open(f"/proc/{pid}/stat") as f:
        v = f.read().rsplit(")", 1)[1].split()
    return (int(v[11]) + int(v[12])) / tick

def conn():
    s = socket.socket(socket.AF_UNIX)
    s.settimeout(10)
    s.connect(path)
    return s

# 1. N notification streams
line = b'{"jsonrpc":"2.0","method":"scan.status"}\n'
chunk = line * (65536 // len(line))
socks = [conn() for _ in range(n)]
for s in socks:
    s.setblocking(False)
rss0, peak, sent = rss_mb(), 0.0, 0
c0 = cpu_s(); t0 = time.monotonic(); nxt = t0
while time.monotonic() - t0 < secs:
    _, w, _ = select.select([], socks, [], 0.1)
    for s in w:
        try:
            sent += s.send(chunk)
        except (BlockingIOError, BrokenPipeError, ConnectionResetError):
            pass
    if time.monotonic() >= nxt:
        peak = max(peak, rss_mb()); nxt += 0.5
        if peak > 1500:
            break
rss1 = rss_mb(); peak = max(peak, rss1)
wall = time.monotonic() - t0; cpu = cpu_s() - c0
for s in socks:
    s.close()
print(f"flood: {n} clients x {wall:.0f} s of notifications ({sent / 1e6:.0f} MB taken by the "
      f"sockets): scannerd RSS {rss0:.1f} MB before, {rss1:.1f} MB at the end, peak {peak:.1f} MB; "
      f"CPU {100 * cpu / wall:.0f} %")
# the closed connections' requests still in their sockets are served first
for _ in range(120):
    c1 = cpu_s(); time.sleep(0.5)
    if cpu_s() - c1 < 0.05:
        break

def status_latency(secs):
    c = conn(); f = c.makefile("rb"); lat = []; k = 0; t0 = time.monotonic()
    while time.monotonic() - t0 < secs:
        k += 1
        a = time.monotonic()
        c.sendall(b'{"jsonrpc":"2.0","method":"scan.status","id":%d}\n' % k)
        f.readline()
        lat.append(time.monotonic() - a)
        time.sleep(0.02)
    c.close(); lat.sort()
    return (f"median {lat[len(lat) // 2] * 1e3:.2f} ms, p99 {lat[len(lat) * 99 // 100] * 1e3:.1f} ms, "
            f"max {lat[-1] * 1e3:.1f} ms over {len(lat)} calls")

print(f"idle: status round trip {status_latency(min(secs, 5))} (this machine's baseline)")

# 2. one blank-line flooder, status latency
# the flooder in a process of its own (no GIL shared with the timed client)
import subprocess
fl = subprocess.Popen([sys.executable, "-c", """
import socket, sys
s = socket.socket(socket.AF_UNIX); s.connect(sys.argv[1]); blank = b"\\n" * 65536; n = 0
try:
    while True:
        s.sendall(blank); n += len(blank)
except (OSError, KeyboardInterrupt):
    print(n, flush=True)
""", path], stdout=subprocess.PIPE, text=True)
time.sleep(0.2)
c0 = cpu_s(); t0 = time.monotonic()
lat_text = status_latency(secs)
wall = time.monotonic() - t0; cpu = cpu_s() - c0
fl.send_signal(2); out = fl.communicate(timeout=10)[0].split()
blank_sent = int(out[-1]) if out else 0
print(f"blank lines: status round trip {lat_text}; scannerd CPU {100 * cpu / wall:.0f} %, "
      f"{blank_sent / 1e6:.0f} MB of blank lines taken ({1e9 * cpu / max(blank_sent, 1):.1f} ns CPU per byte)")

# 3. pipelining
c = conn(); c.settimeout(5)
c.sendall(b"".join(b'{"jsonrpc":"2.0","method":"rpc.methods","id":%d}\n' % i for i in range(100)))
got = 0; buf = b""
try:
    while got < 100:
        d = c.recv(65536)
        if not d:
            break
        got += d.count(b"\n")
except socket.timeout:
    pass
c.close()
print(f"pipelining: 100 requests in one write, {got} answered")
PY
