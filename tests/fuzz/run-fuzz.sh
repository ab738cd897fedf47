#!/bin/sh
# Run every libFuzzer harness (or the ones named) for SECONDS each, one at a
# time, from its seed corpus, and print one table line per harness:
#   harness, wall and CPU seconds, execs/s, coverage (cov, ft: libFuzzer's
#   final counters), corpus units, crashes.
#   tests/fuzz/run-fuzz.sh SECONDS [NAME...]      (make fuzz / make fuzz-ci)
# With FUZZ_CLOCK=cpu, SECONDS is a CPU-time budget instead of wall time: on a
# shared machine the figure that matters is CPU time (make fuzz FUZZ_CLOCK=cpu);
# the harness is stopped with SIGINT when it has used that much (wall cap 20x).
# Seeds are read from tests/fuzz/corpus/NAME/ (never written); new units go
# to $FUZZ_BUILD/corpus/NAME/, kept between runs. A crash leaves its input
# in $FUZZ_BUILD/artifacts/NAME/ and the log in $FUZZ_BUILD/logs/NAME.log;
# the script then goes on with the next harness and exits 1 at the end.
set -u
secs=${1:?usage: run-fuzz.sh SECONDS [NAME...]}
shift
FUZZ_BUILD=${FUZZ_BUILD:-build-fuzz}
names=$*
if [ -z "$names" ]; then
    for b in "$FUZZ_BUILD"/bin/fuzz_*; do
        names="$names ${b##*/fuzz_}"
    done
fi
mkdir -p "$FUZZ_BUILD/logs"

# run_cpu_budget BIN CPU_SECONDS LOG ARTIFACTS WORK SEEDS: run BIN until it has
# used CPU_SECONDS of CPU (user + system, polled every 5 s from /proc), then
# interrupt it; libFuzzer prints its final stats on SIGINT. A nice-19 run on
# a busy machine can wait seconds for a CPU, so the hang limit is 120 s of wall
# time here (libFuzzer has no CPU-time limit per input).
run_cpu_budget() {
    tick=$(getconf CLK_TCK)
    /usr/bin/time -f 'cpu_seconds %U %S' -o "$3.time" \
        "$1" -max_total_time=$(( $2 * 20 )) -print_final_stats=1 -timeout=120 -report_slow_units=120 \
        -rss_limit_mb=2048 -artifact_prefix="$4/" "$5" "$6" >"$3" 2>&1 &
    tpid=$!
    sleep 1
    fpid=$(pgrep -P "$tpid" | head -n 1)
    while [ -n "$fpid" ] && [ -r "/proc/$fpid/stat" ]; do
        used=$(awk -v t="$tick" '{ sub(/.*\) /, ""); printf "%d", ($12 + $13) / t }' \
            "/proc/$fpid/stat" 2>/dev/null)
        if [ "${used:-0}" -ge "$2" ]; then
            kill -INT "$fpid" 2>/dev/null
            break
        fi
        sleep 5
    done
    wait "$tpid"
    rc=$?
    # our own SIGINT: libFuzzer exits non-zero after printing its stats
    if [ "$rc" -ne 0 ] && grep -aq 'libFuzzer: run interrupted' "$3"; then
        rc=0
    fi
    return "$rc"
}
failed=""
printf '%-14s %6s %6s %9s %6s %7s %6s %7s\n' harness wall_s cpu_s execs/s cov ft corpus crashes
for n in $names; do
    bin=$FUZZ_BUILD/bin/fuzz_$n
    seeds=tests/fuzz/corpus/$n
    work=$FUZZ_BUILD/corpus/$n
    art=$FUZZ_BUILD/artifacts/$n
    log=$FUZZ_BUILD/logs/$n.log
    if [ ! -x "$bin" ]; then
        echo "run-fuzz: no harness $bin" >&2
        failed="$failed $n"
        continue
    fi
    mkdir -p "$work" "$art"
    before=$(ls "$art" | wc -l)
    start=$(date +%s)
    # -timeout: one input taking 10 s is a hang; -rss_limit_mb: the machine is shared
    if [ "${FUZZ_CLOCK:-wall}" = cpu ]; then
        run_cpu_budget "$bin" "$secs" "$log" "$art" "$work" "$seeds"
        rc=$?
    else
        /usr/bin/time -f 'cpu_seconds %U %S' -o "$log.time" \
            "$bin" -max_total_time="$secs" -print_final_stats=1 -timeout=10 \
            -rss_limit_mb=2048 -artifact_prefix="$art/" "$work" "$seeds" >"$log" 2>&1
        rc=$?
    fi
    wall=$(( $(date +%s) - start ))
    cpu=$(awk '/^cpu_seconds/ { printf "%.0f", $2 + $3 }' "$log.time")
    eps=$(awk '/^stat::average_exec_per_sec/ { print $2 }' "$log" | tail -n 1)
    # the status line up to its mutation list: a dictionary entry after "DE:" is raw bytes,
    # which a UTF-8 sed would not match with "."
    last=$(grep -aE '^#[0-9]+[[:space:]].*cov: [0-9]+ ft: [0-9]+' "$log" | tail -n 1 |
        LC_ALL=C sed 's/ MS: .*//')
    cov=$(echo "$last" | LC_ALL=C sed -n 's/.* cov: \([0-9]*\).*/\1/p')
    ft=$(echo "$last" | LC_ALL=C sed -n 's/.* ft: \([0-9]*\).*/\1/p')
    corp=$(echo "$last" | LC_ALL=C sed -n 's/.* corp: \([0-9]*\).*/\1/p')
    crashes=$(( $(ls "$art" | wc -l) - before ))
    if [ "$rc" -ne 0 ] && [ "$crashes" -eq 0 ]; then
        crashes=1 # died without an artifact (e.g. the harness did not start)
    fi
    printf '%-14s %6s %6s %9s %6s %7s %6s %7s\n' "$n" "$wall" "${cpu:-?}" "${eps:-?}" \
        "${cov:-?}" "${ft:-?}" "${corp:-?}" "$crashes"
    if [ "$crashes" -ne 0 ]; then
        failed="$failed $n"
        grep -E 'ERROR: |SUMMARY: |Test unit written|assert|runtime error' "$log" | head -n 8 |
            sed 's/^/    | /'
    fi
done
if [ -n "$failed" ]; then
    echo "run-fuzz: failed:$failed (logs in $FUZZ_BUILD/logs/)"
    exit 1
fi
echo "run-fuzz: no crash in $(echo $names | wc -w) harnesses, ${secs} s each"
