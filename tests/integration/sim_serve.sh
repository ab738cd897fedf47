#!/bin/sh
# `scansim serve` end to end, through the real client libraries in other
# processes (build/bin/simclient: Aravis, libmodbus, libusb under the umockdev
# preload), inside a private network namespace: the ready file, six cameras,
# Modbus TCP and RTU (pty), the uDMX light showing in the next frame, the
# backdrop, faults from the schedule and the control socket, and that SIGTERM
# leaves nothing behind. Tiny cameras (64x48), time scale 0.02.
set -u
BUILD=${BUILD:-build}
if [ "${VT_NETNS:-}" != 1 ]; then
    sh tests/sim/netns.sh sh "$0" "$@"
    rc=$?
    if [ $rc -eq 77 ]; then
        echo "skip sim_serve/all: no user+network namespaces here"
        exit 0
    fi
    exit $rc
fi

fails=0
ok() { echo "ok sim_serve/$1"; }
fail() { echo "FAIL sim_serve/$1${2:+: $2}"; fails=$((fails + 1)); }
check() { # name, command...
    name=$1; shift
    if "$@" >"$tmp/last.out" 2>&1; then ok "$name"; else fail "$name" "$(tail -n 3 "$tmp/last.out" | tr '\n' ' ')"; fi
}
field() { # key: the first "key":"value" of the ready file
    sed -n "s/.*\"$1\":\"\([^\"]*\)\".*/\1/p" "$tmp/ready.json" | head -n 1
}

SERVE="$BUILD/bin/scansim serve"
CLIENT=$BUILD/bin/simclient
for b in $CLIENT ${SERVE% serve}; do
    [ -x "$b" ] || { echo "FAIL sim_serve/build: $b missing"; exit 1; }
done
tmp=$(mktemp -d "${TMPDIR:-/tmp}/vt-sim-serve-XXXXXX")
# numbers on simclient's command line (issue 17): usage (exit 2) naming the option
for a in "grab 127.0.0.2 --exposure-us nan|--exposure-us nan" "grab 127.0.0.2 --count -1|--count -1" \
    "modbus tcp:127.0.0.1:1 1 move inf|DEG inf" "modbus tcp:127.0.0.1:1 x status|UNIT x"; do
    args=${a%%|*} want=${a#*|}
    # shellcheck disable=SC2086
    $CLIENT $args >"$tmp/usage.out" 2>&1
    st=$?
    n=usage_$(echo "$want" | tr -c 'A-Za-z0-9\n' _)
    if [ $st -eq 2 ] && grep -qF -- "simclient: $want:" "$tmp/usage.out"; then ok "$n"; else fail "$n" "exit $st: $(head -n 1 "$tmp/usage.out")"; fi
done
cat >"$tmp/faults.json" <<'EOF'
{"faults": [{"at_s": 0, "device": "turntable:lights", "fault": "exception", "code": 6, "count": 1}]}
EOF

$SERVE --scene mug --size 64x48 --spp 4 --spp-edge 4 --no-noise \
    --cache "$tmp/cache" --ready-file "$tmp/ready.json" --control "$tmp/ctl.sock" \
    --time-scale 0.02 --rtu lights --faults "$tmp/faults.json" \
    >"$tmp/serve.out" 2>"$tmp/serve.err" &
pid=$!
i=0
while [ ! -s "$tmp/ready.json" ] && kill -0 $pid 2>/dev/null && [ $i -lt 600 ]; do
    sleep 0.05; i=$((i + 1))
done
if [ ! -s "$tmp/ready.json" ]; then
    fail ready "no ready file (serve: $(tail -n 3 "$tmp/serve.err" | tr '\n' ' '))"
    kill -TERM $pid 2>/dev/null; wait $pid 2>/dev/null
    rm -rf "$tmp"
    exit 1
fi
ok ready
grep -q "\"pid\":$pid" "$tmp/ready.json" && ok ready_pid || fail ready_pid
CTL=$(field control)
UDIR=$(field umockdev_dir)
OBJ=$(sed -n 's/.*"object":"\([^"]*\)".*/\1/p' "$tmp/ready.json")
LTT=$(sed -n 's/.*"turntables":{[^}]*"lights":"\([^"]*\)".*/\1/p' "$tmp/ready.json")
BACK=$(sed -n 's/.*"monitor":"back","shm":"\([^"]*\)".*/\1/p' "$tmp/ready.json")
BOTTOM=$(sed -n 's/.*"monitor":"bottom","shm":"\([^"]*\)".*/\1/p' "$tmp/ready.json")
USB="env LD_PRELOAD=libumockdev-preload.so.0 UMOCKDEV_DIR=$UDIR"

# cameras
n=$($CLIENT cameras | grep -c '^VT-GV0[0-5] 127\.0\.0\.[2-7]$')
[ "$n" = 6 ] && ok cameras_found || fail cameras_found "$n of 6"
good=0
for s in 127.0.0.2 127.0.0.3 127.0.0.4 127.0.0.5 127.0.0.6 127.0.0.7; do
    $CLIENT grab $s --exposure-us 5000 >"$tmp/g.out" 2>&1 && grep -q 'status 0 bytes 9216' "$tmp/g.out" && good=$((good + 1))
done
[ $good = 6 ] && ok frames_all_cameras || fail frames_all_cameras "$good of 6"
check frame_mono16 sh -c "$CLIENT grab 127.0.0.3 --format Mono16 | grep -q 'bytes 6144'"
check frame_bayer sh -c "$CLIENT grab 127.0.0.4 --format BayerRG8 | grep -q 'bytes 3072'"

sum() { $CLIENT grab 127.0.0.2 --exposure-us 20000 | sed -n 's/.*sum \([0-9]*\).*/\1/p'; }
hash() { $CLIENT grab 127.0.0.2 --exposure-us 20000 | sed -n 's/.*hash \([0-9a-f]*\).*/\1/p'; }

# backdrop: white on the back panel brightens the frame (latency 2/60 s x 0.02: < 1 ms)
dark=$(sum)
check backdrop_show $CLIENT show "$BACK" white
lit=$(sum)
[ -n "$dark" ] && [ -n "$lit" ] && [ "$lit" -gt "$dark" ] && ok backdrop_seen || fail backdrop_seen "$dark -> $lit"
$CLIENT show "$BACK" black >/dev/null
$CLIENT show "$BOTTOM" black >/dev/null

# the light array from another process through libusb under the preload; the next frame shows it
check usb_found $USB $CLIENT udmx find
before=$(sum)
check usb_set_channel $USB $CLIENT udmx set 1 255
check usb_set_range $USB $CLIENT udmx range 2 0 0 255
after=$(sum)
[ -n "$before" ] && [ -n "$after" ] && [ "$after" -gt "$before" ] && ok light_in_next_frame || fail light_in_next_frame "$before -> $after"
check usb_status sh -c "$CLIENT control '$CTL' '{\"cmd\":\"status\"}' | grep -q '\"channels\":\[255,0,0,255'"

# unplug / replug over the control socket
check usb_unplug $CLIENT control "$CTL" '{"device":"lights","fault":"unplug"}'
if $USB $CLIENT udmx find >/dev/null 2>&1; then fail usb_gone; else ok usb_gone; fi
check usb_replug $CLIENT control "$CTL" '{"device":"lights","fault":"unplug","end":true}'
check usb_back $USB $CLIENT udmx find

# turntables: Modbus TCP (object) and RTU on the pty (lights), homing and a move
case "$LTT" in rtu:/dev/pts/*) ok rtu_endpoint ;; *) fail rtu_endpoint "$LTT" ;; esac
# the schedule's first fault: one exception 06 (busy) on the light turntable
if $CLIENT modbus "$LTT" 2 status >"$tmp/m.out" 2>&1; then fail schedule_exception; else
    grep -q 'busy' "$tmp/m.out" && ok schedule_exception || fail schedule_exception "$(cat "$tmp/m.out")"; fi
check rtu_home sh -c "$CLIENT modbus '$LTT' 2 home && $CLIENT modbus '$LTT' 2 wait 20"
check tcp_home sh -c "$CLIENT modbus '$OBJ' 1 home && $CLIENT modbus '$OBJ' 1 wait 20"
check tcp_move sh -c "$CLIENT modbus '$OBJ' 1 move 90 && $CLIENT modbus '$OBJ' 1 wait 20 | grep -q 'position_mdeg 8999[0-9]\|position_mdeg 9000[0-9]'"
check camera_after_move $CLIENT grab VT-GV03 # by serial
check tt_stall_fault $CLIENT control "$CTL" '{"device":"turntable:object","fault":"stall"}'
if $CLIENT modbus "$OBJ" 1 move 180 >/dev/null && $CLIENT modbus "$OBJ" 1 wait 20 >"$tmp/m.out"; then
    fail tt_stall "$(cat "$tmp/m.out")"
else
    grep -q 'fault 1' "$tmp/m.out" && ok tt_stall || fail tt_stall "$(cat "$tmp/m.out")"
fi
$CLIENT control "$CTL" '{"device":"turntable:object","fault":"stall","end":true}' >/dev/null

# frozen backdrop: a new pattern is not shown until the fault ends
h0=$(hash)
check bd_freeze $CLIENT control "$CTL" '{"device":"backdrop:back","fault":"frozen"}'
$CLIENT show "$BACK" white >/dev/null
h1=$(hash)
[ -n "$h0" ] && [ "$h0" = "$h1" ] && ok bd_frozen || fail bd_frozen "$h0 vs $h1"
$CLIENT control "$CTL" '{"device":"backdrop:back","fault":"frozen","end":true}' >/dev/null
h2=$(hash)
[ -n "$h2" ] && [ "$h2" != "$h1" ] && ok bd_thawed || fail bd_thawed

# GVSP loss: every packet lost -> no frame; back to 0 -> frames again
check cam_loss $CLIENT control "$CTL" '{"device":"camera:VT-GV05","fault":"packet_loss","ratio":1}'
if $CLIENT grab 127.0.0.7 >/dev/null 2>&1; then fail cam_loss_seen; else ok cam_loss_seen; fi
$CLIENT control "$CTL" '{"device":"camera:5","fault":"packet_loss","end":true}' >/dev/null
check cam_loss_over $CLIENT grab 127.0.0.7
check cam_drop_frame $CLIENT control "$CTL" '{"device":"camera:VT-GV05","fault":"packet_loss","frames":1}'
$CLIENT grab 127.0.0.7 --count 2 --timeout-ms 500 >"$tmp/g.out" 2>&1
grep -q 'frame 0 status timeout' "$tmp/g.out" && grep -q 'frame 1 status 0 ' "$tmp/g.out" && ok cam_frame_lost || fail cam_frame_lost "$(tr '\n' ' ' <"$tmp/g.out")"
check bad_fault_refused sh -c "! $CLIENT control '$CTL' '{\"device\":\"camera:VT-GV99\",\"fault\":\"vanish\"}'"

# SIGTERM: nothing is left behind
for f in "$CTL" "$UDIR"; do [ -e "$f" ] || fail "exists_before_$(basename "$f")"; done
[ -e "/dev/shm${BACK}" ] && ok shm_exists || fail shm_exists "/dev/shm${BACK}"
kill -TERM $pid
wait $pid
rc=$?
[ $rc = 0 ] && ok sigterm_exit || fail sigterm_exit "status $rc"
kill -0 $pid 2>/dev/null && fail process_gone || ok process_gone
left=""
for f in "/dev/shm${BACK}" "/dev/shm${BOTTOM}" "$CTL" "$UDIR" "$tmp/ready.json"; do
    [ -e "$f" ] && left="$left $f"
done
[ -z "$left" ] && ok nothing_left || fail nothing_left "$left"
ls /dev/shm 2>/dev/null | grep -q "^vitrine-sim$pid-" && fail shm_prefix_left || ok shm_prefix_left
n=$($CLIENT cameras | wc -l)
[ "$n" = 0 ] && ok cameras_gone || fail cameras_gone "$n still answer"
if $CLIENT modbus "$OBJ" 1 status >/dev/null 2>&1; then fail modbus_gone; else ok modbus_gone; fi

rm -rf "$tmp"
[ $fails = 0 ]
