# Sourced by the bench scripts (not a bench itself): what they all do first.

# bench_snapshot NAME TOOL...: private copies of the tools in $snap (a rebuild
# of the shared tree must not pull them away mid-run), removed at exit; a
# missing tool ends the bench with a message.
bench_snapshot() {
    bs_name=$1; shift
    for t in "$@"; do
        [ -x "$t" ] || { echo "$bs_name: $t missing (make first)"; exit 1; }
    done
    snap=$(mktemp -d "${TMPDIR:-/tmp}/vt-$bs_name-XXXXXX")
    trap 'rm -rf "$snap"' EXIT
    trap 'exit 1' INT TERM
    cp "$@" "$snap/" || exit 1
}

# bench_sim_cache: caches hold the simulator's output, one folder per
# simulator version (`scansim version`): CACHE becomes $CACHE/sim<version>.
bench_sim_cache() {
    CACHE=$CACHE/sim$("$snap/scansim" version | awk '{print $NF}')
}

# median: the median of the numbers on stdin, one a line.
median() { sort -n | awk '{a[NR]=$1} END {print (NR % 2) ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2}'; }
