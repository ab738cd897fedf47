# Shared by tests/integration/daemon_*.sh (sourced, not a test itself).
# Starts `scansim serve` and scannerd inside the private network namespace
# of DESIGN §8 (tests/sim/netns.sh), synchronising on readiness (the
# simulator's ready line on a fifo, the daemon's socket), never on fixed
# sleeps; every wait is bounded. Kills only the pids it started.
BUILD=${BUILD:-build}
BIN=$PWD/$BUILD/bin
SIZE=${VT_TEST_SIZE:-64x48}
SCALE=${VT_TEST_TIME_SCALE:-0.01}
failures=0

ok() { echo "ok $T_NAME/$1"; }
fail() { echo "FAIL $T_NAME/$1${2:+: $2}"; failures=$((failures + 1)); }
check() { # name, command...
    n=$1; shift
    if "$@"; then ok "$n"; else fail "$n"; fi
}

# Re-run the calling script inside the namespace (77 from netns.sh = skip).
vt_enter_netns() {
    if [ "${VT_NETNS:-}" != 1 ]; then
        sh tests/sim/netns.sh sh "$0" "$@"
        rc=$?
        if [ $rc -eq 77 ]; then
            echo "skip $T_NAME/all: user + network namespaces are not available"
            exit 0
        fi
        exit $rc
    fi
}

vt_setup() {
    W=$(mktemp -d "${TMPDIR:-/tmp}/vt-$T_NAME-XXXXXX")
    SIM_PID= DAEMON_PID=
    trap vt_cleanup EXIT INT TERM
    # the rig scannerd is given (VT_RIG: a calibrated rig.json; by default the
    # simulator's true rig), at the test size (intrinsics scaled with the image);
    # scansim serve always renders with the true rig
    w=${SIZE%x*} h=${SIZE#*x}
    jq --argjson w "$w" --argjson h "$h" \
       '.cameras |= map((($w / .width)) as $s | .fx *= $s | .fy *= $s | .cx *= $s | .cy *= $s | .width = $w | .height = $h)' \
       "${VT_RIG:-etc/rig-sim.json}" > "$W/rig.json" || { echo "FAIL $T_NAME/rig: cannot read ${VT_RIG:-etc/rig-sim.json}"; exit 1; }
    mkdir -p "$W/spool" "$W/plans" "$W/bin"
    cp etc/plans/*.json "$W/plans/"
    # private copies: a rebuild of the tree while the test runs cannot pull them away
    for b in scannerd scanctl scansim; do cp "$BIN/$b" "$W/bin/$b" || exit 1; done
    BIN=$W/bin
}

vt_cleanup() {
    [ -n "$DAEMON_PID" ] && kill "$DAEMON_PID" 2>/dev/null && wait "$DAEMON_PID" 2>/dev/null
    [ -n "$SIM_PID" ] && kill "$SIM_PID" 2>/dev/null && wait "$SIM_PID" 2>/dev/null
    if [ "$failures" -ne 0 ] || [ -n "${VT_KEEP:-}" ]; then
        echo "    (work folder kept: $W)"
    else
        rm -rf "$W"
    fi
}

# vt_sim_start PLAN [extra `scansim serve` options]: waits for the ready line.
vt_sim_start() {
    plan=$1; shift
    rm -f "$W/ready.fifo"; mkfifo "$W/ready.fifo"
    "$BIN/scansim" serve --scene beer --size "$SIZE" --time-scale "$SCALE" --plan "$plan" \
        --shm-prefix "/vt-$T_NAME-$$" --spp 4 --spp-edge 4 --cache "${VT_CACHE:-$W/cache}" \
        --control "$W/sim.sock" --ready-file "$W/ready.json" "$@" \
        > "$W/ready.fifo" 2>>"$W/sim.log" &
    SIM_PID=$!
    if ! timeout 300 head -n1 "$W/ready.fifo" > "$W/ready.line" || [ ! -s "$W/ready.line" ]; then
        fail sim_ready "scansim serve did not become ready (see $W/sim.log)"
        tail -5 "$W/sim.log"
        exit 1
    fi
    USB_ENV=$(jq -r '.light_array.env // ""' "$W/ready.json")
}

vt_sim_stop() {
    [ -n "$SIM_PID" ] && kill "$SIM_PID" 2>/dev/null && wait "$SIM_PID" 2>/dev/null
    SIM_PID=
}

# Inject a fault through the simulator's control socket: vt_fault JSON
vt_fault() {
    python3 -c 'import socket,sys
s=socket.socket(socket.AF_UNIX); s.settimeout(10); s.connect(sys.argv[1])
s.sendall((sys.argv[2]+"\n").encode()); r=s.makefile().readline()
sys.exit(0 if "\"ok\": true" in r or "\"ok\":true" in r else (print(r) or 1))' "$W/sim.sock" "$1"
}

# vt_conf [extra "key = value" lines]
vt_conf() {
    cat > "$W/scannerd.conf" <<EOC
control_socket = $W/ctl.sock
spool_dir = $W/spool
plan_dir = $W/plans
rig = $W/rig.json
backdrop = shm:/vt-$T_NAME-$$
time_scale = $SCALE
log_level = info
min_free_mb = 10
retry_max = 3
retry_backoff_ms = 20
retry_backoff_max_ms = 200
reconnect_poll_ms = 100
device_timeout_ms = 500
frame_timeout_ms = 1500
EOC
    for l in "$@"; do
        k=${l%% =*}
        grep -v "^$k =" "$W/scannerd.conf" > "$W/scannerd.conf.new"
        echo "$l" >> "$W/scannerd.conf.new"
        mv "$W/scannerd.conf.new" "$W/scannerd.conf"
    done
}

vt_daemon_start() {
    rm -f "$W/ctl.sock"
    # VT_DAEMON_ENV: extra environment for scannerd only; VT_DAEMON_PRELOAD: a
    # library added to its LD_PRELOAD (e.g. a heap profiler), after the
    # simulated USB bus's own
    denv=$USB_ENV
    if [ -n "${VT_DAEMON_PRELOAD:-}" ]; then
        case " $denv" in
        *" LD_PRELOAD="*) denv=$(echo "$denv" | sed "s|LD_PRELOAD=\([^ ]*\)|LD_PRELOAD=\1:$VT_DAEMON_PRELOAD|") ;;
        *) denv="$denv LD_PRELOAD=$VT_DAEMON_PRELOAD" ;;
        esac
    fi
    env $denv ${VT_DAEMON_ENV:-} "$BIN/scannerd" --config "$W/scannerd.conf" "$@" 2>>"$W/daemon.log" &
    DAEMON_PID=$!
    i=0
    while [ ! -S "$W/ctl.sock" ] && [ $i -lt 400 ] && kill -0 "$DAEMON_PID" 2>/dev/null; do
        sleep 0.05; i=$((i + 1))
    done
    [ -S "$W/ctl.sock" ] || { fail daemon_ready "no socket (see $W/daemon.log)"; tail -5 "$W/daemon.log"; exit 1; }
}

vt_daemon_stop() {
    [ -n "$DAEMON_PID" ] && kill "$DAEMON_PID" 2>/dev/null && wait "$DAEMON_PID" 2>/dev/null
    DAEMON_PID=
}

vt_daemon_kill9() {
    [ -n "$DAEMON_PID" ] && kill -9 "$DAEMON_PID" 2>/dev/null && wait "$DAEMON_PID" 2>/dev/null
    DAEMON_PID=
}

ctl() { "$BIN/scanctl" --socket "$W/ctl.sock" "$@"; }
status_field() { ctl status --json | jq -r ".$1"; }

# Wait (bounded, on the daemon's own events) until the state is one of $1
# (regex) and, if $3 is given, its reason matches $3 (regex, searched).
vt_wait_state() {
    want=$1 limit=${2:-120} why=${3:-}
    python3 - "$W/ctl.sock" "$want" "$limit" "$why" <<'PY'
import json, re, socket, sys, time
path, want, limit = sys.argv[1], re.compile(sys.argv[2]), float(sys.argv[3])
why = re.compile(sys.argv[4]) if sys.argv[4] else None
s = socket.socket(socket.AF_UNIX); s.settimeout(limit); s.connect(path)
f = s.makefile("rw")
f.write('{"jsonrpc":"2.0","method":"events.subscribe","params":{"events":["state"]},"id":1}\n')
f.write('{"jsonrpc":"2.0","method":"scan.status","id":2}\n'); f.flush()
end = time.time() + limit
while time.time() < end:
    m = json.loads(f.readline())
    if m.get("id") == 2:
        st, r = m["result"].get("state"), m["result"].get("pause_reason") or ""
    elif m.get("method") == "scan.state_changed":
        st, r = m["params"].get("to"), m["params"].get("reason") or ""
    else:
        continue
    if st and want.fullmatch(st) and (not why or why.search(r)):
        print(st); sys.exit(0)
sys.exit(1)
PY
}

# vt_wait_hull SPOOL_SUFFIX: wait (bounded) until scannerd has logged the end
# of the opacity hull of the scan *-SUFFIX (built, or failed: "scannerd: hull
# of scan ID: ..."; it writes model/hull.bin through a .tmp until then); prints
# that line. Only scannerd's own line: the Slurm backend's "slurm: hull of scan
# ID: Slurm job N" says the hull was submitted, not that it is done.
vt_wait_hull() {
    i=0
    while ! grep -q "scannerd: hull of scan .*-$1: " "$W/daemon.log" && [ $i -lt 1200 ]; do
        sleep 0.1; i=$((i + 1))
    done
    grep "scannerd: hull of scan .*-$1: " "$W/daemon.log" | tail -n1
}

# Wait until at least N steps are done (bounded, on progress events).
vt_wait_steps() {
    n=$1 limit=${2:-120}
    python3 - "$W/ctl.sock" "$n" "$limit" <<'PY'
import json, socket, sys, time
path, n, limit = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
s = socket.socket(socket.AF_UNIX); s.settimeout(limit); s.connect(path)
f = s.makefile("rw")
f.write('{"jsonrpc":"2.0","method":"events.subscribe","params":{"events":["progress"]},"id":1}\n')
f.write('{"jsonrpc":"2.0","method":"scan.status","id":2}\n'); f.flush()
end = time.time() + limit
while time.time() < end:
    m = json.loads(f.readline())
    p = m.get("result") if m.get("id") == 2 else m.get("params") if m.get("method") == "scan.progress" else None
    if p and p.get("steps_done", 0) >= n:
        sys.exit(0)
sys.exit(1)
PY
}

# vt_calibrate PLAN_FILE [PLAN_ARG [SPOOL]]: the alpha references of a plan
# (paper §5: once after calibration, with the turntable empty): `scansim
# serve --scene none`, a daemon on SPOOL (default $W/spool), `scanctl
# calibrate PLAN_ARG` (default PLAN_FILE), followed to its end; both stopped
# after, so the caller starts the simulator with the object and its own
# daemon. Copy the result to other spools with vt_refs_copy.
vt_calibrate() {
    c_plan=$1 c_arg=${2:-$1} c_spool=${3:-$W/spool}
    vt_sim_start "$c_plan" --scene none
    vt_conf "spool_dir = $c_spool"
    vt_daemon_start
    out=$(ctl calibrate "$c_arg" 2>&1) || { fail calibrate "$out"; exit 1; }
    vt_wait_state 'done|aborted|faulted' 300 > "$W/calib.state"
    grep -qx done "$W/calib.state" ||
        { fail calibrate_done "$(cat "$W/calib.state") $(status_field pause_reason)"; tail -5 "$W/daemon.log"; exit 1; }
    vt_daemon_stop
    vt_sim_stop
}

# vt_refs_copy FROM_SPOOL TO_SPOOL: the same references in another spool.
vt_refs_copy() {
    mkdir -p "$2" && cp -a "$1/references" "$2/" || { fail refs_copy; exit 1; }
}

# A small plan for fault and restart tests: 2 positions, 11 steps each.
vt_small_plan() {
    cat > "$W/plans/small.json" <<'EOP'
{"format": "vitrine-scan-plan", "version": 1, "name": "small",
 "turntable": {"positions": 2, "start_deg": 0, "step_deg": 45},
 "exposure": {"bracket_us": [4000, 32000], "single_us": 8000, "hdr": true},
 "alpha": {"cameras": [0, 1, 2, 3, 4, 5], "monitor": "all", "hdr": false,
           "backdrops": [{"wavelength_px": 37, "direction": [1, 0], "phase": 0}]},
 "envmatte": {"cameras": [0, 4, 5], "black": true, "white": true,
              "sweeps": [{"name": "h", "direction": [1, 0], "count": 3, "sigma_px": 24},
                         {"name": "v", "direction": [0, 1], "count": 2, "sigma_px": 24}]},
 "reflectance": {"cameras": [0, 1, 2, 3, 4, 5], "rotations": 2, "rotation_step_deg": 24,
                 "lights": [0, 2]}}
EOP
}

# vt_check_all_captures CHECK_NAME SPOOL_SUFFIX [EXPECTED]: the finished
# spool ($W/spool/*-SUFFIX) holds exactly the captures the daemon expected
# (reference images excluded), and EXPECTED of them when that is given.
vt_check_all_captures() {
    S=$(ls -d "$W"/spool/*-"$2" | head -n1)
    n=$(find "$S/captures" -name '*.exr' ! -name '*-ref.exr' | wc -l)
    want=$(status_field images_expected)
    if [ "$n" -eq "$want" ] && [ "$n" -eq "${3:-$want}" ]; then ok "$1"
    else fail "$1" "$n of $want${3:+ (plan: $3)}"; fi
}

# A one-position plan with every stage on two cameras, for the pool tests:
# $W/plans/pool.json.
vt_pool_plan() {
    cat > "$W/plans/pool.json" <<'EOP'
{"format": "vitrine-scan-plan", "version": 1, "name": "pool",
 "turntable": {"positions": 1, "start_deg": 0, "step_deg": 90},
 "exposure": {"bracket_us": [4000, 32000], "single_us": 8000, "hdr": true},
 "alpha": {"cameras": [0, 1], "monitor": "all", "hdr": false,
           "backdrops": [{"wavelength_px": 37, "direction": [1, 0], "phase": 0},
                         {"wavelength_px": 61, "direction": [0.6, 0.8], "phase": 1.0472},
                         {"wavelength_px": 97, "direction": [0, 1], "phase": 2.0944}]},
 "envmatte": {"cameras": [0], "black": true, "white": true,
              "sweeps": [{"name": "h", "direction": [1, 0], "count": 6, "sigma_px": 24},
                         {"name": "v", "direction": [0, 1], "count": 5, "sigma_px": 24}]},
 "reflectance": {"cameras": [0, 1], "rotations": 1, "rotation_step_deg": 24,
                 "lights": [0, 2]}}
EOP
}
