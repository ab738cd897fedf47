#!/bin/sh
# Crash points and power cuts at bench scale (issue 17): daemon_crashpoints
# and daemon_powercut with VT_CRASH_POINTS=24 (--quick: 8) and a fresh seed
# (printed; VT_CRASH_SEED repeats a run). Prints one row per kind: points
# survived (the final spool byte-identical to an uninterrupted run's) and time.
#   sh tests/bench/bench_crash.sh [--quick]
N=${VT_CRASH_POINTS:-24}
[ "${1:-}" = --quick ] && N=${VT_CRASH_POINTS:-8}
SEED=${VT_CRASH_SEED:-$(date +%s)}
echo "| kill | points | seed | killed at | checks failed | wall s |"
echo "|---|---|---|---|---|---|"
status=0
for t in daemon_crashpoints daemon_powercut; do
    start=$(date +%s)
    VT_CRASH_POINTS=$N VT_CRASH_SEED=$SEED sh tests/integration/$t.sh > "${TMPDIR:-/tmp}/bench_crash.$t.log" 2>&1 || status=1
    log=${TMPDIR:-/tmp}/bench_crash.$t.log
    hits=$(sed -n 's/^    killed at \([0-9]*\) points.*/\1/p' "$log")
    printf '| %s | %s | %s | %s | %s | %s |\n' "${t#daemon_}" "$N" "$SEED" "${hits:-0}" \
        "$(grep -c '^FAIL' "$log")" "$(( $(date +%s) - start ))"
    grep '^FAIL' "$log" | sed 's/^/    /'
done
exit $status
