#!/bin/sh
# scansim serve: frames per second that the six simulated cameras deliver
# through Aravis (software trigger, each camera re-triggered as soon as its
# frame arrives), and the simulator's CPU time per frame, at the demo
# resolution (DEMO_SIZE, 160x120) on the beer scene.
#   sh tests/bench/bench_serve.sh [--quick]      (BENCH_SERVE_SIZE=640x480 for the full rig)
# The first run traces the transports into .cache/transport (not timed).
set -u
BUILD=${BUILD:-build}
if [ "${VT_NETNS:-}" != 1 ]; then
    exec sh tests/sim/netns.sh sh "$0" "$@"
fi
SIZE=${BENCH_SERVE_SIZE:-${DEMO_SIZE:-160x120}}
SECS=${BENCH_SERVE_SECONDS:-10}
[ "${1:-}" = --quick ] && SECS=3
SCENE=${BENCH_SERVE_SCENE:-beer}
SERVE="$BUILD/bin/scansim serve"
tmp=$(mktemp -d "${TMPDIR:-/tmp}/vt-bench-serve-XXXXXX")
$SERVE --scene "$SCENE" --size "$SIZE" --plan etc/plans/demo.json --cache .cache/transport \
    --ready-file "$tmp/ready.json" --control "$tmp/ctl.sock" --time-scale 0.001 --no-usb \
    >"$tmp/out" 2>"$tmp/err" &
pid=$!
i=0
while [ ! -s "$tmp/ready.json" ] && kill -0 $pid 2>/dev/null && [ $i -lt 1200 ]; do
    sleep 0.05; i=$((i + 1))
done
if [ ! -s "$tmp/ready.json" ]; then
    echo "bench_serve: simulator did not start: $(tail -n 3 "$tmp/err")"
    kill $pid 2>/dev/null; wait $pid 2>/dev/null; rm -rf "$tmp"; exit 1
fi
res=$("$BUILD/bin/simclient" bench --seconds "$SECS" --exposure-us 8000 --sim-pid $pid)
rc=$?
kill -TERM $pid; wait $pid
rm -rf "$tmp"
fps=$(echo "$res" | sed -n 's/.* = \([0-9.]*\) frames\/s.*/\1/p')
mbs=$(echo "$res" | sed -n 's/.*(\([0-9.]*\) MB\/s).*/\1/p')
cpu=$(echo "$res" | sed -n 's/.*simulator CPU \([0-9.]*\) ms\/frame.*/\1/p')
echo "| stage | scene | work size | time | throughput | sim CPU per frame |"
echo "|---|---|---|---:|---:|---:|"
echo "| serve: 6 cameras via Aravis, RGB8 | $SCENE | $SIZE, $SECS s | - | $fps frames/s ($mbs MB/s) | $cpu ms |"
echo "$res" >&2
exit $rc
