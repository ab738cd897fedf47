#!/bin/sh
# scannerd's configuration and control socket through scanctl and raw
# clients, no simulator needed: a bad config line is named with file:line;
# clear messages when the daemon is not running or the caller may not
# connect; an observer (uid 65534 in the socket's group) reads but cannot
# start or abort; bad requests get JSON-RPC errors and the daemon goes on;
# 100 pipelined requests are all answered; an observer holding every slot it
# may does not lock operators out (issue 17 A, C).
T_NAME=daemon_cli
BUILD=${BUILD:-build}
BIN=$PWD/$BUILD/bin
failures=0
ok() { echo "ok $T_NAME/$1"; }
fail() { echo "FAIL $T_NAME/$1${2:+: $2}"; failures=$((failures + 1)); }
W=$(mktemp -d "${TMPDIR:-/tmp}/vt-$T_NAME-XXXXXX")
chmod 0755 "$W"
DAEMON_PID= HOLDER_PID=
cleanup() {
    [ -n "$HOLDER_PID" ] && kill "$HOLDER_PID" 2>/dev/null
    [ -n "$DAEMON_PID" ] && kill "$DAEMON_PID" 2>/dev/null && wait "$DAEMON_PID" 2>/dev/null
    [ "$failures" -eq 0 ] && rm -rf "$W" || echo "    (work folder kept: $W)"
}
trap cleanup EXIT INT TERM
ctl() { "$BIN/scanctl" --socket "$W/ctl.sock" "$@"; }

# config errors name file, line and why
printf 'spool_dir = %s\nmax_clients = 0\n' "$W" > "$W/bad.conf"
out=$("$BIN/scannerd" --config "$W/bad.conf" 2>&1); rc=$?
[ $rc -ne 0 ] && echo "$out" | grep -q "bad.conf:2: max_clients: 0 is outside \[1, 4096\]" &&
    ok bad_config_line_named || fail bad_config_line_named "$out"
"$BIN/scannerd" --describe-config | grep -q "^min_free_mb (integer" && ok describe_config || fail describe_config

# not running
out=$(ctl status 2>&1); rc=$?
[ $rc -eq 3 ] && echo "$out" | grep -q "scannerd is not running" && ok not_running_message || fail not_running_message "$out"

# numbers on the command line (issue 17): strict and in range, usage (exit 2) naming the option
for a in "move nan:move DEG nan" "move inf:move DEG inf" "move 0x10:move DEG 0x10" \
    "move 1e7:move DEG 1e7" "--timeout abc status:--timeout abc" "--timeout -5 status:--timeout -5"; do
    args=${a%%:*} want=${a#*:}
    # shellcheck disable=SC2086
    out=$(ctl $args 2>&1); rc=$?
    name=usage_$(echo "$args" | tr -c 'a-z0-9\n' _)
    [ $rc -eq 2 ] && echo "$out" | grep -qF -- "scanctl: $want:" && ok "$name" || fail "$name" "rc $rc: $out"
done

# a daemon whose socket belongs to group 64400; operators: group 64401
mkdir -p "$W/spool"
cat > "$W/s.conf" <<EOC
control_socket = $W/ctl.sock
control_group = 64400
operator_group = 64401
spool_dir = $W/spool
plan_dir = $PWD/etc/plans
rig = $PWD/etc/rig-sim.json
backdrop = shm:/vt-cli-none
max_clients = 8
EOC
"$BIN/scannerd" --config "$W/s.conf" 2>"$W/daemon.log" &
DAEMON_PID=$!
i=0; while [ ! -S "$W/ctl.sock" ] && [ $i -lt 200 ]; do sleep 0.05; i=$((i + 1)); done
[ -S "$W/ctl.sock" ] && ok daemon_listens || { fail daemon_listens; cat "$W/daemon.log"; exit 1; }
[ "$(stat -c '%a %g' "$W/ctl.sock")" = "660 64400" ] && ok socket_mode_group || fail socket_mode_group "$(stat -c '%a %g' "$W/ctl.sock")"

if [ "$(id -u)" = 0 ] && command -v setpriv >/dev/null; then
    as() { groups=$1; shift; setpriv --reuid 65534 --regid 65534 --groups "$groups" "$@"; }
    out=$(as 64399 "$BIN/scanctl" --socket "$W/ctl.sock" status 2>&1); rc=$?
    [ $rc -eq 3 ] && echo "$out" | grep -q "permission denied" && echo "$out" | grep -q "group" &&
        ok no_group_permission_message || fail no_group_permission_message "$out"
    out=$(as 64400 "$BIN/scanctl" --socket "$W/ctl.sock" status 2>&1)
    echo "$out" | grep -q "state:     idle" && ok observer_reads_status || fail observer_reads_status "$out"
    out=$(as 64400 "$BIN/scanctl" --socket "$W/ctl.sock" start demo 2>&1); rc=$?
    [ $rc -eq 1 ] && echo "$out" | grep -q "permission denied: scan.start needs an operator" &&
        ok observer_cannot_start || fail observer_cannot_start "$out"
    out=$(as 64400 "$BIN/scanctl" --socket "$W/ctl.sock" abort 2>&1); rc=$?
    [ $rc -eq 1 ] && echo "$out" | grep -q "permission denied" && ok observer_cannot_abort || fail observer_cannot_abort "$out"
    out=$(as 64400 "$BIN/scanctl" --socket "$W/ctl.sock" move 10 2>&1); rc=$?
    [ $rc -eq 1 ] && echo "$out" | grep -q "permission denied: rig.move needs an operator" &&
        ok observer_cannot_move || fail observer_cannot_move "$out"
    out=$(as 64400 "$BIN/scanctl" --socket "$W/ctl.sock" home 2>&1); rc=$?
    [ $rc -eq 1 ] && echo "$out" | grep -q "permission denied: rig.home needs an operator" &&
        ok observer_cannot_home || fail observer_cannot_home "$out"
    out=$(as 64400,64401 "$BIN/scanctl" --socket "$W/ctl.sock" abort 2>&1); rc=$?
    [ $rc -eq 1 ] && echo "$out" | grep -q "no scan to abort" && ok operator_group_may_abort || fail operator_group_may_abort "$out"

    # issue 17 C: an observer opening 70 connections gets the 4 that are not
    # kept for operators (max_clients 8, operator_slots 4); operators still get in
    as 64400 /usr/bin/python3 - "$W/ctl.sock" 70 >"$W/holder.out" 2>&1 <<'PY' &
import json, socket, sys, time
held, refused, why = [], 0, ""
for i in range(int(sys.argv[2])):
    s = socket.socket(socket.AF_UNIX); s.settimeout(10); s.connect(sys.argv[1])
    try:
        s.sendall(b'{"jsonrpc":"2.0","method":"rpc.methods","id":1}\n')
    except OSError:
        pass
    r = json.loads(s.makefile("rb").readline())
    if "result" in r:
        held.append(s)
    else:
        refused += 1; why = why or r["error"]["message"]; s.close()
print(len(held), refused, why, flush=True)
time.sleep(60)
PY
    HOLDER_PID=$!
    i=0; while [ ! -s "$W/holder.out" ] && [ $i -lt 200 ]; do sleep 0.05; i=$((i + 1)); done
    out=$(cat "$W/holder.out")
    echo "$out" | grep -q "^4 66 too many clients connected: the last 4 of 8 connections are kept for operators" &&
        ok observer_capped || fail observer_capped "$out"
    out=$(ctl status 2>&1)
    echo "$out" | grep -q "state:     idle" && ok operator_status_beside_observers || fail operator_status_beside_observers "$out"
    out=$(as 64400,64401 "$BIN/scanctl" --socket "$W/ctl.sock" pause 2>&1); rc=$?
    [ $rc -eq 1 ] && echo "$out" | grep -q "no scan is running" && ok operator_pause_beside_observers ||
        fail operator_pause_beside_observers "$out"
    out=$(as 64400 "$BIN/scanctl" --socket "$W/ctl.sock" status 2>&1); rc=$?
    [ $rc -ne 0 ] && echo "$out" | grep -q "kept for operators (operator_slots)" && ok observer_told_why ||
        fail observer_told_why "rc $rc: $out"
    kill "$HOLDER_PID"; wait "$HOLDER_PID" 2>/dev/null
else
    echo "skip $T_NAME/observer: needs root and setpriv"
fi

# bad requests over a raw connection: errors, and the daemon goes on
out=$(python3 - "$W/ctl.sock" <<'PY'
import json, socket, sys
s = socket.socket(socket.AF_UNIX); s.settimeout(10); s.connect(sys.argv[1]); f = s.makefile("rw")
for line in ['{"jsonrpc":"2.0","method":"scan.status"', '{"jsonrpc":"2.0","method":"scan.fly","id":1}',
             '{"jsonrpc":"2.0","method":"scan.start","params":{"plan":7},"id":2}',
             '{"jsonrpc":"2.0","method":"scan.start","params":{"plan":"demo","extra":1},"id":3}',
             '{"jsonrpc":"2.0","method":"scan.start","params":{"plan":"no-such-plan"},"id":4}',
             '{"jsonrpc":"2.0","method":"scan.pause","id":5}']:
    f.write(line + "\n"); f.flush()
    print(json.loads(f.readline())["error"]["code"])
PY
)
[ "$(echo $out)" = "-32700 -32601 -32602 -32602 -32004 -32002" ] && ok rpc_errors || fail rpc_errors "$(echo $out)"
# issue 17 A: 100 requests in one write, 100 answers without writing again
out=$(python3 - "$W/ctl.sock" <<'PY'
import socket, sys
s = socket.socket(socket.AF_UNIX); s.settimeout(10); s.connect(sys.argv[1])
s.sendall(b"".join(b'{"jsonrpc":"2.0","method":"scan.status","id":%d}\n' % i for i in range(100)))
f = s.makefile("rb"); n = 0
try:
    while n < 100 and f.readline():
        n += 1
except socket.timeout:
    pass
print(n)
PY
)
[ "$out" = 100 ] && ok pipelined_100 || fail pipelined_100 "$out of 100 answered"
out=$(ctl start no-such-plan 2>&1)
echo "$out" | grep -q "no-such-plan.json" && ok bad_plan_named || fail bad_plan_named "$out"
[ "$(ctl status --json | jq -r .state)" = idle ] && ok daemon_unaffected || fail daemon_unaffected
ctl list | grep -q "plans: paper demo\|plans: demo paper" && ok list_plans || fail list_plans "$(ctl list)"

kill "$DAEMON_PID"; wait "$DAEMON_PID"; rc=$?; DAEMON_PID=
[ $rc -eq 0 ] && [ ! -e "$W/ctl.sock" ] && ok clean_stop || fail clean_stop "rc $rc"
[ "$failures" -eq 0 ]
